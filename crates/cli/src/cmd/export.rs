//! `baseboost export RUN --out DIR`: a run's trained networks as a Monodepth2 weights folder
//! (`encoder.pth`, `depth.pth`, `pose_encoder.pth`, `pose.pth`, and/or the same as
//! `.safetensors`), which Monodepth2's own `test_simple.py` / `evaluate_depth.py` /
//! `evaluate_pose.py` load, as does `--weights` of this command line.
//!
//! The entries and key names are those of Monodepth2's `state_dict()`s (see `model::md2_export`);
//! the files are written by `model::torch_pth` without PyTorch.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use model::md2_export::{
    Md2EncoderInfo, md2_depth_decoder_state_dict, md2_encoder_state_dict,
    md2_pose_decoder_state_dict, safetensors_bytes,
};
use model::torch_pth::{StateDict, pth_bytes};
use model::{Backbone, DepthModel, DepthNet, PoseNet, PoseNetConfig};
use train::{Net, RunFolder, TrainConfig, WeightsFormat};

use crate::backend::Backend;

/// Arguments of `baseboost export`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run folder of `baseboost train` (`config.toml`, `depth.bpk`, `pose.bpk`).
    pub run: PathBuf,
    /// Output folder (created if missing; files in it are replaced only with `--overwrite`).
    #[arg(long)]
    pub out: PathBuf,
    /// Which files to write.
    #[arg(long, value_enum, default_value = "both")]
    pub format: Format,
    /// Replace existing files in `--out`.
    #[arg(long)]
    pub overwrite: bool,
}

/// `--format`: PyTorch `.pth`, safetensors, or both.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `torch.save`'s zip format (what Monodepth2 loads with `torch.load`).
    Pth,
    /// safetensors with the same keys (`height`, `width`, `use_stereo` in the header metadata).
    Safetensors,
    /// Both.
    Both,
}

impl Format {
    fn extensions(self) -> &'static [&'static str] {
        match self {
            Format::Pth => &["pth"],
            Format::Safetensors => &["safetensors"],
            Format::Both => &["pth", "safetensors"],
        }
    }
}

/// The four files of a Monodepth2 folder, in the order they are written.
const FILES: [&str; 4] = ["encoder", "depth", "pose_encoder", "pose"];

/// The run's final depth and pose networks, their checksums verified.
fn load_networks(run: &RunFolder, config: &TrainConfig) -> anyhow::Result<(DepthNet, PoseNet)> {
    let device = Backend::Flex.device()?;
    let base_width = config.model.base_width;
    let depth_path = run.weights(Net::Depth, WeightsFormat::Burnpack);
    let mut depth = DepthModel::init(config.model.backbone, base_width, &device);
    run.verify_weights(&depth_path)?;
    model::weights::load_burnpack(&mut depth, &depth_path, "depth network")?;
    let DepthModel::Resnet(depth) = depth else {
        bail!("{}: not a ResNet-18 depth network", depth_path.display());
    };
    let pose_path = run.weights(Net::Pose, WeightsFormat::Burnpack);
    let mut pose = PoseNetConfig::new()
        .with_base_width(base_width)
        .init(&device);
    run.verify_weights(&pose_path)?;
    model::weights::load_burnpack(&mut pose, &pose_path, "pose network")?;
    Ok((depth, pose))
}

/// Runs `baseboost export`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let run = RunFolder::new(&args.run);
    if !run.holds_run() {
        bail!(
            "{}: not a run folder (no config.toml); export takes the --out folder of \
             `baseboost train`",
            args.run.display()
        );
    }
    let config = run
        .read_config()
        .with_context(|| format!("reading {}", run.config_path().display()))?;
    if config.model.backbone == Backbone::Monovit {
        bail!(
            "{}: a MonoViT run; export writes Monodepth2's ResNet-18 layout only (MonoViT's \
             release layout needs the alias entries of its shared modules, which are not \
             written yet); its depth.safetensors holds the weights with PyTorch parameter names",
            args.run.display()
        );
    }

    // Every output is checked before any work (the output policy of `crate::output`).
    crate::output::check_dir(&args.out, &[run.dir()])?;
    let mut targets: Vec<(&str, &str, PathBuf)> = Vec::new();
    for name in FILES {
        for ext in args.format.extensions() {
            targets.push((name, ext, args.out.join(format!("{name}.{ext}"))));
        }
    }
    for (_, _, path) in &targets {
        crate::output::check(path, args.overwrite, &[run.dir()])?;
    }

    let (depth, pose) = load_networks(&run, &config)?;

    // What Monodepth2's trainer appends to encoder.pth (`opt.height`, `opt.width`,
    // `opt.use_stereo`); the pose encoder gets no extras, as there.
    let info = Md2EncoderInfo {
        height: config.data.height,
        width: config.data.width,
        use_stereo: config.method.stereo,
    };
    let dicts: [(&str, StateDict); 4] = [
        (
            "encoder",
            md2_encoder_state_dict(&depth.encoder, Some(info))?,
        ),
        ("depth", md2_depth_decoder_state_dict(&depth.decoder)?),
        ("pose_encoder", md2_encoder_state_dict(&pose.encoder, None)?),
        ("pose", md2_pose_decoder_state_dict(&pose.decoder)?),
    ];

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut files = Vec::with_capacity(targets.len());
    for (name, ext, path) in &targets {
        let dict = &dicts
            .iter()
            .find(|(n, _)| n == name)
            .with_context(|| format!("no state dict for {name}"))?
            .1;
        let bytes = match *ext {
            "pth" => pth_bytes(name, dict)?,
            _ => safetensors_bytes(dict)?,
        };
        files.push((path.as_path(), bytes));
    }
    // All or nothing: a full disk leaves no half export.
    crate::output::write_many(&files)?;
    tracing::info!(
        run = %args.run.display(),
        out = %args.out.display(),
        files = targets.len(),
        height = info.height,
        width = info.width,
        use_stereo = info.use_stereo,
        "exported as a Monodepth2 weights folder"
    );
    Ok(())
}
