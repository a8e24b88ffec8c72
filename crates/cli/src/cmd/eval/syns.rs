//! `baseboost eval syns`: SYNS image, edge and point-cloud metrics of a depth network.

use std::path::PathBuf;

use anyhow::bail;
use eval::{EdgeRecipe, SynsProtocol};

use super::{Outputs, finish_depth_report, method_name};
use crate::depth_eval::SynsScenes;
use crate::predictor::{DepthPredictor, WeightsArgs};
use crate::report::EXAMPLE_ROWS;

/// Arguments of `baseboost eval syns`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// SYNS root: BBD layout (has `images/`) or SYNS-Patches devkit layout.
    #[arg(long)]
    pub data: PathBuf,
    /// Split file (default: `<data>/splits/test_files.txt`).
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Edge recipe: `bbd-sobel` or `mdb-canny` (which uses the devkit's GT edges when present).
    #[arg(long, value_enum, default_value = "bbd-sobel")]
    pub edges: EdgeRecipe,
    /// Depth cap in metres: 125 (BaseBoostDepth) or 100 (monodepth_benchmark).
    #[arg(long, default_value_t = eval::syns::SYNS_MAX_DEPTH_BBD)]
    pub cap: f32,
    /// Scale alignment: `median`, `stereo` or `none`.
    #[arg(long, value_enum, default_value = "median")]
    pub scaling: eval::Scaling,
    /// Skip the (expensive) point-cloud metrics.
    #[arg(long)]
    pub no_point_cloud: bool,
    #[command(flatten)]
    pub out: Outputs,
}

/// Runs `baseboost eval syns`.
pub fn run(a: Args) -> anyhow::Result<()> {
    a.out
        .check(&a.weights, &[Some(&a.data), a.split_file.as_deref()], &[])?;
    let edges = a.edges;
    if a.cap.is_nan() || a.cap <= eval::syns::SYNS_MIN_DEPTH {
        bail!(
            "--cap must be above {} m, got {}",
            eval::syns::SYNS_MIN_DEPTH,
            a.cap
        );
    }
    let protocol = SynsProtocol {
        scaling: a.scaling,
        max_depth: a.cap,
        edges,
        point_cloud: !a.no_point_cloud,
        ..SynsProtocol::default()
    };
    let scenes = SynsScenes::open(&a.data, a.split_file.as_deref())?;
    let pred = DepthPredictor::load(&a.weights)?;
    let html = a.out.open_report("SYNS evaluation")?;
    let keep = if html.is_some() { EXAMPLE_ROWS } else { 0 };
    let (report, examples) = scenes.score(&pred, &protocol, keep)?;
    let table = report.table(&method_name(&a.weights));
    println!("{}", table.markdown());
    a.out.write_json(&report)?;
    finish_depth_report(html, &table, &examples)
}
