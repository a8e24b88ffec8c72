//! `baseboost eval kitti|syns|pose`: runs the networks over a test set and hands their outputs to
//! the `eval` crate, which computes every metric (KITTI Eigen, SYNS image/edge/point-cloud, pose
//! ATE).
//!
//! Weights (`--weights`) are one of: a Monodepth2 / BaseBoostDepth folder (`encoder.pth`,
//! `depth.pth`, and for pose `pose_encoder.pth`, `pose.pth`; the network size is read from
//! `encoder.pth`), one of our run folders (`config.toml`, `depth.bpk`, `pose.bpk`) or a single
//! depth `.bpk` file (with `config.toml` beside it, or `--base-width`). The networks are loaded by
//! `crate::predictor`, shared with `baseboost infer`.
//!
//! One module per benchmark: `kitti`, `syns`, `pose`; this one holds the subcommand and what they
//! share (the scaling flag, JSON and HTML report writing).

mod kitti;
mod pose;
mod syns;

use std::path::{Path, PathBuf};

use crate::output;
use crate::predictor::WeightsArgs;
use crate::report::{Example, HtmlReport};

/// Arguments of `baseboost eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// What to evaluate.
    #[command(subcommand)]
    pub which: Which,
}

/// The evaluations.
#[derive(clap::Subcommand, Debug)]
pub enum Which {
    /// KITTI Eigen / Eigen-benchmark depth metrics.
    Kitti(kitti::Args),
    /// SYNS image, edge and point-cloud metrics.
    Syns(syns::Args),
    /// Pose ATE on KITTI odometry snippets against frame separation.
    Pose(pose::Args),
}

/// Runs `baseboost eval`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.which {
        Which::Kitti(a) => kitti::run(a),
        Which::Syns(a) => syns::run(a),
        Which::Pose(a) => pose::run(a),
    }
}

/// The method's name in the result tables: the weights' file or folder name.
fn method_name(w: &WeightsArgs) -> String {
    w.weights
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| w.weights.display().to_string())
}

/// The output flags every evaluation shares.
#[derive(clap::Args, Debug)]
pub struct Outputs {
    /// Write the report (mean and per-image values) as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace existing output files (`--json`, `eval pose --plot`, the `--report` page).
    #[arg(long)]
    pub overwrite: bool,
    /// Write an HTML report (tables, figures, example rows) into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

impl Outputs {
    /// Checks, before any work, that `--json`, `--report` and the command's `more` outputs may
    /// be written: none may replace or lie under the weights or the given `inputs` (the data
    /// root among them), nor replace an existing file without `--overwrite`.
    fn check(
        &self,
        w: &WeightsArgs,
        inputs: &[Option<&Path>],
        more: &[Option<&Path>],
    ) -> anyhow::Result<()> {
        let protected: Vec<&Path> = std::iter::once(w.weights.as_path())
            .chain(inputs.iter().flatten().copied())
            .collect();
        for out in std::iter::once(self.json.as_deref()).chain(more.iter().copied()) {
            output::check_opt(out, self.overwrite, &protected)?;
        }
        if let Some(dir) = &self.report {
            output::check_dir(dir, &protected)?;
        }
        Ok(())
    }

    /// Writes `value` to `--json`, when given.
    fn write_json<T: serde::Serialize>(&self, value: &T) -> anyhow::Result<()> {
        let Some(path) = &self.json else {
            return Ok(());
        };
        let text = serde_json::to_string_pretty(value)?;
        output::write(path, text.as_bytes())?;
        tracing::info!(out = %path.display(), "JSON report written");
        Ok(())
    }

    /// The HTML report in `--report`, when given.
    fn open_report(&self, title: &str) -> anyhow::Result<Option<HtmlReport>> {
        self.report
            .as_deref()
            .map(|d| HtmlReport::create(d, title, self.overwrite))
            .transpose()
    }
}

/// Writes a depth report: the metric table, then the example rows.
fn finish_depth_report(
    html: Option<HtmlReport>,
    table: &eval::MetricsTable,
    examples: &[Example],
) -> anyhow::Result<()> {
    let Some(mut h) = html else {
        return Ok(());
    };
    h.heading("Metrics");
    h.table(table);
    h.heading("Examples");
    h.examples(examples)?;
    h.finish()?;
    Ok(())
}
