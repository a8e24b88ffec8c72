//! Loading and saving weights: Monodepth2 weight folders and torchvision ResNet-18 state dicts
//! (`.pth`, read by burn-store's pure-Rust PyTorch reader, or the same keys in `.safetensors`
//! as `baseboost export` writes them), our own checkpoints (burnpack) and safetensors.
//!
//! # Key table (PyTorch -> this crate)
//! | file | PyTorch key | burn path |
//! |---|---|---|
//! | `encoder.pth`, `pose_encoder.pth` | `encoder.layerK.M.downsample.0.*` | `encoder.layerK.M.downsample.conv.*` |
//! | | `encoder.layerK.M.downsample.1.*` | `encoder.layerK.M.downsample.bn.*` |
//! | | `encoder.fc.*`, `*.num_batches_tracked`, `height`, `width`, `use_stereo` | ignored |
//! | torchvision `resnet18.pth` | `conv1.weight`, `layer1.0.conv1.weight`, ... | `encoder.` + key (downsample as above) |
//! | `depth.pth` | `decoder.0..9.conv.conv.*` (upconv (4,0), (4,1), ..., (0,1)) | `upconvs.0..9.conv.conv.*` |
//! | | `decoder.10..13.conv.*` (dispconv 0..3) | `dispconvs.0..3.conv.*` |
//! | `pose.pth` | `net.0..3.*` | `net.0..3.*` |
//!
//! BN `weight`/`bias` become burn's `gamma`/`beta` through burn-store's PyTorch adapter.
//! A 2-image (pose) encoder initialised from a 3-channel checkpoint gets conv1 repeated along
//! the input channels and divided by 2, as Monodepth2 does.

use std::path::{Path, PathBuf};

use burn::module::Param;
use burn::prelude::*;
use burn::store::pytorch_reader::PytorchReader;
use burn::store::{
    ApplyError, ApplyResult, BurnpackStore, ModuleSnapshot, PyTorchToBurnAdapter, PytorchStore,
    SafetensorsStore,
};
use burn::tensor::TensorData;

use crate::depth_decoder::DepthDecoder;
use crate::depth_net::{DepthNet, DepthNetConfig};
use crate::pose_decoder::PoseDecoder;
use crate::pose_net::{PoseNet, PoseNetConfig};
use crate::resnet_encoder::ResnetEncoder;

/// Errors of weight loading and saving; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file or folder does not exist.
    #[error("{path}: no such file or directory")]
    NotFound {
        /// The path asked for.
        path: PathBuf,
    },
    /// The file could not be parsed as a PyTorch checkpoint.
    #[error("{path}: not a readable PyTorch checkpoint: {message}")]
    Pytorch {
        /// The file.
        path: PathBuf,
        /// The reader's message.
        message: String,
    },
    /// A safetensors or burnpack file could not be read or written.
    #[error("{path}: {message}")]
    Store {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// Keys or shapes of the file do not fit the module.
    #[error(
        "{path}: weights do not fit the {module}: {} missing, {} unexpected, {} with the wrong shape{}",
        missing.len(), unexpected.len(), mismatched.len(), list_problems(missing, unexpected, mismatched)
    )]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// Which module was being loaded.
        module: &'static str,
        /// Module parameters the file lacks.
        missing: Vec<String>,
        /// File tensors the module has no place for.
        unexpected: Vec<String>,
        /// `key: expected [..], found [..]`.
        mismatched: Vec<String>,
    },
}

/// At most this many keys of each kind are spelled out in an error message.
const MAX_LISTED: usize = 20;

fn list_problems(missing: &[String], unexpected: &[String], mismatched: &[String]) -> String {
    let mut s = String::new();
    for (label, items) in [
        ("missing", missing),
        ("unexpected", unexpected),
        ("wrong shape", mismatched),
    ] {
        for item in items.iter().take(MAX_LISTED) {
            s.push_str(&format!("\n  {label}: {item}"));
        }
        if items.len() > MAX_LISTED {
            s.push_str(&format!(
                "\n  ... and {} more {label}",
                items.len() - MAX_LISTED
            ));
        }
    }
    s
}

/// Result alias of this module.
pub type Result<T> = std::result::Result<T, WeightsError>;

/// torchvision's positional `downsample.0/1` -> our named fields.
const DOWNSAMPLE_REMAP: [(&str, &str); 2] = [
    (r"\.downsample\.0\.", ".downsample.conv."),
    (r"\.downsample\.1\.", ".downsample.bn."),
];
/// `depth.pth`: the positional decoder list -> `upconvs` / `dispconvs`.
const DEPTH_DECODER_REMAP: [(&str, &str); 2] = [
    (r"^decoder\.([0-9])\.conv\.", "upconvs.$1.conv."),
    (r"^decoder\.1([0-3])\.conv\.", "dispconvs.$1.conv."),
];
/// Where the loader parks a file tensor it handles by hand (conv1 of a 2-image encoder).
const PARKED_PREFIX: &str = "parked.";
/// Entries of Monodepth2 files that carry no parameter of ours.
const IGNORED_KEYS: [&str; 5] = [
    "num_batches_tracked",
    "fc.",
    "height",
    "width",
    "use_stereo",
];

fn is_ignored(key: &str) -> bool {
    key.starts_with(PARKED_PREFIX)
        || key.ends_with("num_batches_tracked")
        || key.starts_with("encoder.fc.")
        || key.starts_with("fc.")
        || IGNORED_KEYS[2..].contains(&key)
}

pub(crate) fn must_exist(path: &Path) -> Result<()> {
    if path.exists() {
        Ok(())
    } else {
        Err(WeightsError::NotFound {
            path: path.to_path_buf(),
        })
    }
}

/// One tensor of a weights file, as `inspect-weights` prints it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorInfo {
    /// Key in the file.
    pub key: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Element type as the file names it.
    pub dtype: String,
}

/// Lists the tensors of a `.pth` or `.safetensors` file, sorted by key.
pub fn inspect(path: &Path) -> Result<Vec<TensorInfo>> {
    must_exist(path)?;
    let mut out: Vec<TensorInfo> = if path.extension().is_some_and(|e| e == "safetensors") {
        let bytes = std::fs::read(path).map_err(|e| store_err(path, e))?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| store_err(path, e))?;
        st.tensors()
            .into_iter()
            .map(|(k, v)| TensorInfo {
                key: k,
                shape: v.shape().to_vec(),
                dtype: format!("{:?}", v.dtype()),
            })
            .collect()
    } else {
        read_pth(path)?
            .tensors()
            .iter()
            .map(|(k, t)| TensorInfo {
                key: k.clone(),
                shape: t.shape().to_vec(),
                dtype: format!("{:?}", t.dtype()),
            })
            .collect()
    };
    out.sort_by(|a, b| a.key.cmp(&b.key));
    Ok(out)
}

/// Whether `path` is a safetensors file (by its extension); anything else is read as `.pth`.
fn is_safetensors(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "safetensors")
}

/// The file of a Monodepth2-style folder for `stem` (`encoder`, `depth`, `pose_encoder`,
/// `pose`): `stem.pth`, else `stem.safetensors` (what `baseboost export --format safetensors`
/// writes, with the same keys), else `stem.pth` (so a missing file is named as Monodepth2
/// names it).
pub fn md2_file(folder: &Path, stem: &str) -> PathBuf {
    let pth = folder.join(format!("{stem}.pth"));
    let st = folder.join(format!("{stem}.safetensors"));
    if !pth.exists() && st.is_file() {
        st
    } else {
        pth
    }
}

/// Key and shape of every tensor of a `.pth` or `.safetensors` file.
fn shapes(path: &Path) -> Result<std::collections::HashMap<String, Vec<usize>>> {
    Ok(inspect(path)?
        .into_iter()
        .map(|t| (t.key, t.shape))
        .collect())
}

/// The values of the float32 tensor `key` of a `.pth` or `.safetensors` file.
fn read_f32(path: &Path, key: &str) -> Result<Vec<f32>> {
    let bytes = if is_safetensors(path) {
        let file = std::fs::read(path).map_err(|e| store_err(path, e))?;
        let st = safetensors::SafeTensors::deserialize(&file).map_err(|e| store_err(path, e))?;
        let view = st.tensor(key).map_err(|e| store_err(path, e))?;
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(store_err(
                path,
                format!("{key}: {:?}, expected F32", view.dtype()),
            ));
        }
        view.data().to_vec()
    } else {
        let reader = read_pth(path)?;
        let t = reader.get(key).ok_or_else(|| WeightsError::Pytorch {
            path: path.to_path_buf(),
            message: format!("{key}: not in the file"),
        })?;
        t.read().map_err(|e| WeightsError::Pytorch {
            path: path.to_path_buf(),
            message: format!("{key}: {e}"),
        })?
    };
    Ok(bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

fn read_pth(path: &Path) -> Result<PytorchReader> {
    must_exist(path)?;
    PytorchReader::new(path).map_err(|e| WeightsError::Pytorch {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn store_err(path: &Path, e: impl std::fmt::Display) -> WeightsError {
    let mut message = e.to_string();
    // burn-store reports a file that ends early as the raw I/O error.
    if message.contains("failed to fill whole buffer") {
        message = "the file ends early (truncated or corrupt)".into();
    }
    WeightsError::Store {
        path: path.to_path_buf(),
        message,
    }
}

/// Turns an [`ApplyResult`] into `Ok` or one [`WeightsError::Mismatch`] listing every problem.
fn check_applied(path: &Path, module: &'static str, res: ApplyResult, skip: &[&str]) -> Result<()> {
    let missing: Vec<String> = res
        .missing
        .iter()
        .map(|(k, _)| k.clone())
        .filter(|k| !skip.iter().any(|s| k.starts_with(s)))
        .collect();
    let unexpected: Vec<String> = res.unused.into_iter().filter(|k| !is_ignored(k)).collect();
    // A tensor whose data cannot be read (truncated storage) is damage, not a shape mismatch.
    let (shapes, damaged): (Vec<&ApplyError>, Vec<&ApplyError>) = res
        .errors
        .iter()
        .partition(|e| matches!(e, ApplyError::ShapeMismatch { .. }));
    if !damaged.is_empty() {
        let list: Vec<String> = damaged.iter().map(|e| e.to_string()).collect();
        return Err(store_err(
            path,
            format!(
                "the file is damaged (truncated or corrupt tensor data): {}",
                list.join("; ")
            ),
        ));
    }
    let mismatched: Vec<String> = shapes
        .iter()
        .filter_map(|e| match e {
            ApplyError::ShapeMismatch {
                path,
                expected,
                found,
            } => Some(format!(
                "{path}: expected {:?}, found {:?}",
                expected.to_vec(),
                found.to_vec()
            )),
            _ => None,
        })
        .collect();
    if missing.is_empty() && unexpected.is_empty() && mismatched.is_empty() {
        Ok(())
    } else {
        Err(WeightsError::Mismatch {
            path: path.to_path_buf(),
            module,
            missing,
            unexpected,
            mismatched,
        })
    }
}

fn pth_store(path: &Path, remaps: &[(&str, &str)]) -> PytorchStore {
    let mut store = PytorchStore::from_file(path)
        .allow_partial(true)
        .validate(false)
        .map_indices_contiguous(false);
    for (from, to) in remaps {
        store = store.with_key_remapping(*from, *to);
    }
    store
}

/// Loads a Monodepth2-keyed `.pth` or `.safetensors` file into `module` through `remaps`;
/// `skip` lists module paths that may stay unloaded.
fn load_pth<M: ModuleSnapshot>(
    module: &mut M,
    path: &Path,
    name: &'static str,
    remaps: &[(&str, &str)],
    skip: &[&str],
) -> Result<()> {
    must_exist(path)?;
    let res = if is_safetensors(path) {
        // Parse once up front so a corrupt file gives the reader's message.
        inspect(path)?;
        let mut store = SafetensorsStore::from_file(path)
            .with_from_adapter(PyTorchToBurnAdapter)
            .allow_partial(true)
            .validate(false)
            .map_indices_contiguous(false);
        for (from, to) in remaps {
            store = store.with_key_remapping(*from, *to);
        }
        module
            .load_from(&mut store)
            .map_err(|e| store_err(path, e))?
    } else {
        // Parse once up front so a corrupt file gives the reader's message, not a module
        // mismatch.
        read_pth(path)?;
        let mut store = pth_store(path, remaps);
        module
            .load_from(&mut store)
            .map_err(|e| WeightsError::Pytorch {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?
    };
    check_applied(path, name, res, skip)
}

/// Loads a ResNet encoder from a Monodepth2 `encoder.pth` / `pose_encoder.pth` (keys under
/// `encoder.`) or a torchvision state dict (keys at the top level, e.g. ImageNet weights).
///
/// A 2-image encoder loaded from a 3-channel file gets conv1 = concat(w, w) / 2.
pub fn load_resnet_encoder(encoder: &mut ResnetEncoder, path: &Path) -> Result<()> {
    let shapes = shapes(path)?;
    let prefixed = shapes.keys().any(|k| k.starts_with("encoder."));
    let conv1_key = if prefixed {
        "encoder.conv1.weight"
    } else {
        "conv1.weight"
    };
    let file_conv1 = shapes.get(conv1_key);
    let want_in = 3 * encoder.num_input_images();
    let file_in = file_conv1.and_then(|s| s.get(1).copied());
    // Without conv1 in the file, the full load below reports every missing key at once.
    let expand_conv1 = file_in == Some(3) && want_in > 3;

    let mut remaps: Vec<(&str, &str)> = DOWNSAMPLE_REMAP.to_vec();
    if !prefixed {
        remaps.push((r"^", "encoder."));
    }
    let mut skip: Vec<&str> = vec![];
    if expand_conv1 {
        remaps.push((r"^encoder\.conv1\.weight$", "parked.conv1.weight"));
        skip.push("encoder.conv1.weight");
    }
    load_pth(encoder, path, "ResNet encoder", &remaps, &skip)?;

    if let (true, Some(file_conv1)) = (expand_conv1, file_conv1) {
        let values = read_f32(path, conv1_key)?;
        let shape = file_conv1.clone();
        let device = encoder.encoder.conv1.weight.device();
        let w: Tensor<4> = Tensor::from_data(TensorData::new(values, shape), &device);
        let n = encoder.num_input_images();
        let expanded = Tensor::cat(vec![w; n], 1) / n as f32;
        let expected = encoder.encoder.conv1.weight.dims();
        if expanded.dims() != expected {
            return Err(WeightsError::Mismatch {
                path: path.to_path_buf(),
                module: "ResNet encoder",
                missing: vec![],
                unexpected: vec![],
                mismatched: vec![format!(
                    "{conv1_key}: expected {expected:?} after repeating, found {file_conv1:?}"
                )],
            });
        }
        encoder.encoder.conv1.weight = Param::from_tensor(expanded);
    }
    Ok(())
}

/// Loads a depth decoder from a Monodepth2 `depth.pth`.
pub fn load_depth_decoder(decoder: &mut DepthDecoder, path: &Path) -> Result<()> {
    load_pth(decoder, path, "depth decoder", &DEPTH_DECODER_REMAP, &[])
}

/// Loads a pose decoder from a Monodepth2 `pose.pth`.
pub fn load_pose_decoder(decoder: &mut PoseDecoder, path: &Path) -> Result<()> {
    load_pth(decoder, path, "pose decoder", &[], &[])
}

/// The `base_width` of a Monodepth2 encoder file (conv1's output channels).
pub fn pth_base_width(path: &Path) -> Result<usize> {
    let shapes = shapes(path)?;
    ["encoder.conv1.weight", "conv1.weight"]
        .iter()
        .find_map(|k| shapes.get(*k).and_then(|s| s.first().copied()))
        .ok_or_else(|| WeightsError::Mismatch {
            path: path.to_path_buf(),
            module: "ResNet encoder",
            missing: vec!["encoder.conv1.weight".into()],
            unexpected: vec![],
            mismatched: vec![],
        })
}

/// Builds a [`DepthNet`] from a Monodepth2 weights folder (`encoder.pth`, `depth.pth`); the width
/// is read from the file.
pub fn load_md2_depth(folder: &Path, device: &Device) -> Result<DepthNet> {
    must_exist(folder)?;
    let enc_path = md2_file(folder, "encoder");
    let mut net = DepthNetConfig::new()
        .with_base_width(pth_base_width(&enc_path)?)
        .init(device);
    load_resnet_encoder(&mut net.encoder, &enc_path)?;
    load_depth_decoder(&mut net.decoder, &md2_file(folder, "depth"))?;
    Ok(net)
}

/// Builds a [`PoseNet`] from a Monodepth2 weights folder (`pose_encoder.pth`, `pose.pth`).
pub fn load_md2_pose(folder: &Path, device: &Device) -> Result<PoseNet> {
    must_exist(folder)?;
    let enc_path = md2_file(folder, "pose_encoder");
    let mut net = PoseNetConfig::new()
        .with_base_width(pth_base_width(&enc_path)?)
        .init(device);
    load_resnet_encoder(&mut net.encoder, &enc_path)?;
    load_pose_decoder(&mut net.decoder, &md2_file(folder, "pose"))?;
    Ok(net)
}

/// Saves a module as safetensors with PyTorch-style names (BN `weight`/`bias`); refuses to
/// overwrite an existing file.
pub fn save_safetensors<M: ModuleSnapshot>(module: &M, path: &Path) -> Result<()> {
    if path.exists() {
        return Err(store_err(path, "already exists; not overwriting"));
    }
    let mut store =
        SafetensorsStore::from_file(path).with_to_adapter(burn::store::BurnToPyTorchAdapter);
    // The running statistics' latest update, as in `save_burnpack`.
    let _ = module.valid();
    module.save_into(&mut store).map_err(|e| store_err(path, e))
}

/// Loads a module from safetensors written by [`save_safetensors`] (or by PyTorch with the same
/// key names).
pub fn load_safetensors<M: ModuleSnapshot>(
    module: &mut M,
    path: &Path,
    name: &'static str,
) -> Result<()> {
    must_exist(path)?;
    let mut store = SafetensorsStore::from_file(path)
        .with_from_adapter(PyTorchToBurnAdapter)
        .allow_partial(true)
        .validate(false);
    let res = module
        .load_from(&mut store)
        .map_err(|e| store_err(path, e))?;
    check_applied(path, name, res, &[])
}

/// Saves a module in burn's own format (burnpack). `overwrite` is for atomic checkpoint
/// writers that save to a temporary name first.
pub fn save_burnpack<M: ModuleSnapshot>(module: &M, path: &Path, overwrite: bool) -> Result<()> {
    if path.exists() && !overwrite {
        return Err(store_err(path, "already exists; not overwriting"));
    }
    let mut store = BurnpackStore::from_file(path)
        .auto_extension(false)
        .overwrite(overwrite);
    // burn's BatchNorm running statistics keep their latest update aside until synced, and a
    // snapshot reads the synced value: without this a checkpoint holds the statistics of one
    // step before, and a resumed run drifts from the uninterrupted one. `valid()` syncs them in
    // place (the states are shared with the module).
    let _ = module.valid();
    module.save_into(&mut store).map_err(|e| store_err(path, e))
}

/// Loads a module saved by [`save_burnpack`].
pub fn load_burnpack<M: ModuleSnapshot>(
    module: &mut M,
    path: &Path,
    name: &'static str,
) -> Result<()> {
    must_exist(path)?;
    let mut store = BurnpackStore::from_file(path)
        .auto_extension(false)
        .allow_partial(true)
        .validate(false);
    let res = module
        .load_from(&mut store)
        .map_err(|e| store_err(path, e))?;
    check_applied(path, name, res, &[])
}

/// Which of our modules a Monodepth2-style `.pth` file fits, judged by keys and shapes (for
/// `inspect-weights`): one of "ResNet encoder (1 image)", "ResNet encoder (2 images)",
/// "depth decoder", "pose decoder", "MonoViT encoder (MPViT-small)", "MonoViT depth decoder",
/// or `None`.
pub fn identify_pth(path: &Path, device: &Device) -> Result<Option<String>> {
    let width = pth_base_width(path).ok();
    if let Some(w) = width {
        for n in [1, 2] {
            let mut enc = crate::ResnetEncoderConfig::new()
                .with_base_width(w)
                .with_num_input_images(n)
                .init(device);
            let file_in = read_pth(path)?
                .tensors()
                .iter()
                .find(|(k, _)| k.ends_with("conv1.weight") && !k.contains("layer"))
                .map(|(_, t)| t.shape()[1]);
            if file_in == Some(3 * n) && load_resnet_encoder(&mut enc, path).is_ok() {
                return Ok(Some(format!(
                    "ResNet encoder ({n} image{}, base_width {w})",
                    if n == 2 { "s" } else { "" }
                )));
            }
        }
        return Ok(None);
    }
    let keys: Vec<String> = read_pth(path)?.keys();
    let nested = keys
        .iter()
        .any(|k| k.starts_with("model.patch_embed_stages."));
    if nested || keys.iter().any(|k| k.starts_with("patch_embed_stages.")) {
        let mut enc = crate::monovit::MpvitConfig::small().init(device);
        let fits = if nested {
            crate::monovit::load_mpvit_imagenet(&mut enc, path).is_ok()
        } else {
            crate::monovit::load_monovit_encoder(&mut enc, path).is_ok()
        };
        return Ok(fits.then(|| "MonoViT encoder (MPViT-small)".to_string()));
    }
    if keys.iter().any(|k| k.starts_with("convs.X_")) {
        let mut dec = crate::monovit::HrDecoderConfig::monovit().init(device);
        let fits = crate::monovit::load_monovit_decoder(&mut dec, path).is_ok();
        return Ok(fits.then(|| "MonoViT depth decoder".to_string()));
    }
    if keys.iter().any(|k| k.starts_with("decoder.")) {
        // The first decoder conv consumes the encoder's last feature: 8w channels.
        let r = read_pth(path)?;
        if let Some(t) = r.get("decoder.0.conv.conv.weight") {
            let (c_out, c_in) = (t.shape()[0], t.shape()[1]);
            let w = c_in / 8;
            let mut dec = crate::DepthDecoderConfig::new(
                crate::ResnetEncoderConfig::new()
                    .with_base_width(w)
                    .num_ch_enc(),
            )
            .with_base_width(c_out * 64 / 256)
            .init(device);
            if load_depth_decoder(&mut dec, path).is_ok() {
                return Ok(Some(format!("depth decoder (encoder base_width {w})")));
            }
        }
    }
    if keys.iter().any(|k| k.starts_with("net.")) {
        let r = read_pth(path)?;
        if let Some(t) = r.get("net.0.weight") {
            let (h, c_in) = (t.shape()[0], t.shape()[1]);
            let mut dec = crate::PoseDecoderConfig::new(c_in)
                .with_base_width(h * 64 / 256)
                .init(device);
            if load_pose_decoder(&mut dec, path).is_ok() {
                return Ok(Some(format!("pose decoder (hidden {h})")));
            }
        }
    }
    Ok(None)
}

/// The Monodepth2 checkpoint file a module corresponds to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Md2File {
    /// `encoder.pth` or `pose_encoder.pth`.
    Encoder,
    /// `depth.pth`.
    Depth,
    /// `pose.pth`.
    Pose,
}

/// The PyTorch keys and shapes a module would have in its Monodepth2 file (the inverse of the
/// key table above), in the module's order. Used to check that our modules map onto the
/// reference checkpoints exactly.
pub fn md2_keys<M: ModuleSnapshot>(module: &M, file: Md2File) -> Vec<(String, Vec<usize>)> {
    module
        .collect(
            None,
            Some(Box::new(burn::store::BurnToPyTorchAdapter)),
            true,
        )
        .into_iter()
        .map(|t| (to_md2_key(&t.name, file), t.shape.to_vec()))
        .collect()
}

pub(crate) fn to_md2_key(path: &str, file: Md2File) -> String {
    match file {
        Md2File::Encoder => path
            .replace(".downsample.conv.", ".downsample.0.")
            .replace(".downsample.bn.", ".downsample.1."),
        Md2File::Depth => {
            if let Some(rest) = path.strip_prefix("upconvs.") {
                format!("decoder.{rest}")
            } else if let Some((i, tail)) = path
                .strip_prefix("dispconvs.")
                .and_then(|rest| rest.split_once('.'))
            {
                let i: usize = i.parse().unwrap_or(0);
                format!("decoder.{}.{tail}", 10 + i)
            } else {
                path.to_string()
            }
        }
        Md2File::Pose => path.to_string(),
    }
}

/// Number of trainable parameters (what PyTorch's `parameters()` counts): burn's
/// `num_params` also counts BatchNorm running statistics, which PyTorch keeps as buffers.
pub fn trainable_params<M: ModuleSnapshot>(module: &M) -> usize {
    module
        .collect(None, None, true)
        .iter()
        .filter(|t| !t.name.ends_with("running_mean") && !t.name.ends_with("running_var"))
        .map(|t| t.shape.num_elements())
        .sum()
}
