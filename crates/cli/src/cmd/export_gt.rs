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
    /// Split: a split file, or a name resolved as `<splits-dir>/<name>/test_files.txt`.
    #[arg(long)]
    pub split: String,
    /// Directory holding split folders (default: `<data>/../splits`, where `baseboost synth` puts
    /// them).
    #[arg(long)]
    pub splits_dir: Option<PathBuf>,
    /// Ground-truth source: `velodyne` (Eigen) or `improved` (Eigen benchmark PNGs). Default:
    /// `improved` for split names containing "benchmark", `velodyne` otherwise.
    #[arg(long, value_enum)]
    pub gt: Option<GtArg>,
    /// Output file (`.safetensors`).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing `--out` file.
    #[arg(long)]
    pub overwrite: bool,
}

/// `--gt`: where the ground truth comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GtArg {
    /// Projected velodyne scans (Eigen split).
    Velodyne,
    /// KITTI's improved ground-truth PNGs (Eigen benchmark split).
    Improved,
}

/// Runs `baseboost export-gt`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let as_file = PathBuf::from(&args.split);
    let split_file = if as_file.is_file() {
        as_file
    } else {
        let dir = args
            .splits_dir
            .clone()
            .unwrap_or_else(|| args.data.join("..").join("splits"));
        dir.join(&args.split).join("test_files.txt")
    };
    let source = match args.gt {
        Some(GtArg::Velodyne) => GtSource::Velodyne,
        Some(GtArg::Improved) => GtSource::Improved,
        None if args.split.contains("benchmark") => GtSource::Improved,
        None => GtSource::Velodyne,
    };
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
