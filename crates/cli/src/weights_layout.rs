//! How a `--weights` path is laid out: a Monodepth2 / BaseBoostDepth folder (`encoder.pth`,
//! `depth.pth`, `pose_encoder.pth`, `pose.pth`, or the same names in `.safetensors`), one of
//! our run folders (`config.toml`, `depth.bpk`, `pose.bpk`, read through `train::RunFolder`) or
//! a single `.bpk` file.

use std::path::{Path, PathBuf};

use anyhow::bail;
use burn::store::pytorch_reader::{PickleValue, PytorchReader};

/// How a `--weights` path is laid out.
// Built once per command; the size difference between variants does not matter.
#[allow(clippy::large_enum_variant)]
pub(crate) enum WeightsLayout {
    /// Monodepth2 folder.
    Md2(PathBuf),
    /// Our burnpack files: the file (depth or pose) and the run config, when there is one.
    Burnpack {
        /// The folder of the files (the path itself, or a file's parent), read as a run folder.
        run: train::RunFolder,
        /// The file named by the path, when it names a file rather than a folder.
        file: Option<PathBuf>,
        /// The run's `config.toml`, when there is one.
        config: Option<train::TrainConfig>,
    },
}

/// The layout of the `--weights` path `p`; an error for a missing path or a lone `.pth` file.
pub(crate) fn layout(p: &Path) -> anyhow::Result<WeightsLayout> {
    if !p.exists() {
        bail!(
            "{}: weights not found (no such file or directory)",
            p.display()
        );
    }
    if p.is_dir() && model::weights::md2_file(p, "encoder").is_file() {
        return Ok(WeightsLayout::Md2(p.to_path_buf()));
    }
    if p.is_file() && p.extension().is_some_and(|e| e == "pth") {
        bail!(
            "{}: a single .pth file; --weights takes the Monodepth2 / BaseBoostDepth folder that \
             holds encoder.pth and depth.pth (pose_encoder.pth and pose.pth for pose), a run \
             folder, or a depth .bpk",
            p.display()
        );
    }
    if p.is_dir() {
        // Part of a Monodepth2 folder: say what is missing rather than look for our own files.
        let md2: Vec<String> = ["depth", "pose_encoder", "pose"]
            .into_iter()
            .map(|stem| model::weights::md2_file(p, stem))
            .filter(|f| f.is_file())
            .filter_map(|f| Some(f.file_name()?.to_string_lossy().into_owned()))
            .collect();
        if !md2.is_empty() && !p.join("config.toml").is_file() {
            bail!(
                "{}: holds {} but no encoder.pth (or encoder.safetensors); a Monodepth2 / \
                 BaseBoostDepth weights folder needs encoder.pth with depth.pth (and \
                 pose_encoder.pth with pose.pth for pose)",
                p.display(),
                md2.join(", ")
            );
        }
    }
    let (dir, file) = if p.is_dir() {
        (p.to_path_buf(), None)
    } else {
        let dir = p.parent().map(Path::to_path_buf).unwrap_or_default();
        (dir, Some(p.to_path_buf()))
    };
    let run = train::RunFolder::new(dir);
    let config = if run.holds_run() {
        Some(run.read_config()?)
    } else {
        None
    };
    Ok(WeightsLayout::Burnpack { run, file, config })
}

/// What a Monodepth2 `encoder.pth` records beside its tensors (as its trainer saves them), or
/// the same keys in a safetensors header's metadata (as `baseboost export` writes them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Md2Extras {
    /// `(width, height)`, the network input size it was trained at.
    pub size: Option<(usize, usize)>,
    /// `use_stereo`: trained with stereo pairs, so its depth is metric after × 5.4.
    pub stereo: Option<bool>,
}

/// The extras of an encoder file; missing or unreadable ones are `None`.
pub(crate) fn md2_extras(encoder: &Path) -> Md2Extras {
    if encoder.extension().is_some_and(|e| e == "safetensors") {
        let Ok(bytes) = std::fs::read(encoder) else {
            return Md2Extras::default();
        };
        let Ok((_, meta)) = safetensors::SafeTensors::read_metadata(&bytes) else {
            return Md2Extras::default();
        };
        let Some(m) = meta.metadata().as_ref() else {
            return Md2Extras::default();
        };
        let get = |k: &str| m.get(k)?.parse::<usize>().ok().filter(|&v| v > 0);
        return Md2Extras {
            size: get("width").zip(get("height")),
            stereo: m.get("use_stereo").and_then(|v| v.parse().ok()),
        };
    }
    let Ok(PickleValue::Dict(d)) = PytorchReader::read_pickle_data(encoder, None) else {
        return Md2Extras::default();
    };
    let size = match (d.get("width"), d.get("height")) {
        (Some(PickleValue::Int(w)), Some(PickleValue::Int(h))) if *w > 0 && *h > 0 => {
            Some((*w as usize, *h as usize))
        }
        _ => None,
    };
    let stereo = match d.get("use_stereo") {
        Some(PickleValue::Bool(b)) => Some(*b),
        _ => None,
    };
    Md2Extras { size, stereo }
}
