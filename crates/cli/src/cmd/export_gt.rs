//! `baseboost export-gt`: ground-truth depth of a test split into one safetensors file
//! (format documented in `data::gt_export`).

use std::path::PathBuf;

use anyhow::Context as _;
use data::gt_export::{GtSource, collect_gt, write_gt};

/// Arguments of `baseboost export-gt`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// KITTI raw root (for a synthetic dataset: `<DIR>/kitti`).
    #[arg(long)]
    pub data: PathBuf,
    /// `eigen` or `eigen_benchmark`: names the default split file and ground truth.
    #[arg(long, value_enum, default_value = "eigen")]
    pub split: eval::KittiSplit,
    /// Split file (default: `<splits-dir>/<split>/test_files.txt`; a synthetic world's is
    /// `<DIR>/splits/synth/test_files.txt`).
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Directory holding split folders (default: `<data>/../splits`, where `baseboost synth` puts
    /// them).
    #[arg(long)]
    pub splits_dir: Option<PathBuf>,
    /// Ground-truth source (default: `velodyne` for `eigen`, `improved` for `eigen_benchmark`).
    #[arg(long, value_enum)]
    pub gt: Option<GtSource>,
    /// Output file (`.safetensors`).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing `--out` file.
    #[arg(long)]
    pub overwrite: bool,
}

/// Runs `baseboost export-gt`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let split_file = args.split_file.clone().unwrap_or_else(|| {
        args.splits_dir
            .clone()
            .unwrap_or_else(|| args.data.join("..").join("splits"))
            .join(args.split.name())
            .join("test_files.txt")
    });
    let source = args.gt.unwrap_or(match args.split {
        eval::KittiSplit::Eigen => GtSource::Velodyne,
        eval::KittiSplit::EigenBenchmark => GtSource::Improved,
    });
    crate::output::check(&args.out, args.overwrite, &[&split_file, &args.data])?;
    let gt = collect_gt(&args.data, &split_file, source).with_context(|| {
        format!(
            "collecting {} ground truth of {}",
            source.as_str(),
            split_file.display()
        )
    })?;
    crate::output::write_with(&args.out, |tmp| {
        write_gt(tmp, &split_file, &gt).with_context(|| format!("writing {}", args.out.display()))
    })?;
    let valid: usize = gt
        .depths
        .iter()
        .map(|d| d.data.iter().filter(|&&v| v > 0.0).count())
        .sum();
    tracing::info!(images = gt.depths.len(), valid_pixels = valid, out = %args.out.display(), "ground truth exported");
    Ok(())
}
