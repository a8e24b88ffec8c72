//! `baseboost eval kitti`: KITTI Eigen / Eigen-benchmark depth metrics of a depth network.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use data::gt_export::{GtDepths, GtSource, collect_gt, read_gt_for_split};
use data::{Dataset, DatasetConfig, FrameId, FrameRequest};
use eval::{KittiSplit, evaluate_kitti_image, summarize_kitti};

use super::{Outputs, finish_depth_report, method_name};
use crate::depth_eval::same_size;
use crate::predictor::{DepthPredictor, WeightsArgs};
use crate::progress;
use crate::report::{EXAMPLE_ROWS, Example, rgb8_to_image};

/// Arguments of `baseboost eval kitti`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// KITTI raw root (synthetic world: `<DIR>/kitti`).
    #[arg(long)]
    pub data: PathBuf,
    /// `eigen` (velodyne GT) or `eigen_benchmark` (improved GT).
    #[arg(long, value_enum, default_value = "eigen")]
    pub split: KittiSplit,
    /// Protocol preset: `md2` or `bbd`.
    #[arg(long, value_enum, default_value = "md2")]
    pub protocol: eval::kitti::Preset,
    /// Scale alignment: `median`, `stereo` or `none`.
    #[arg(long, value_enum, default_value = "median")]
    pub scaling: eval::Scaling,
    /// Split file (default: `<data>/../splits/<split>/test_files.txt`).
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Ground truth file (default: computed from the tree): the safetensors of `baseboost
    /// export-gt`, or a `gt_depths.npz` of Monodepth2's or BaseBoostDepth's
    /// `export_gt_depth.py`, whose maps are matched to the split file's lines in order.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Garg crop on or off, whatever the preset says (`md2` crops the Eigen split only, `bbd`
    /// both; `--garg-crop true` with `--split eigen_benchmark --protocol md2` is the improved
    /// ground truth with the crop).
    #[arg(long)]
    pub garg_crop: Option<bool>,
    #[command(flatten)]
    pub out: Outputs,
}

/// The split's ground truth: read from `--gt`, else computed from the data.
fn load_gt(a: &Args, split_file: &Path, source: GtSource) -> anyhow::Result<GtDepths> {
    Ok(match &a.gt {
        Some(f) => read_gt_for_split(f, split_file, source)
            .with_context(|| format!("reading ground truth {}", f.display()))?,
        None => collect_gt(&a.data, split_file, source).with_context(|| {
            format!(
                "collecting {} ground truth of {}",
                source.as_str(),
                split_file.display()
            )
        })?,
    })
}

/// Runs `baseboost eval kitti`.
pub fn run(a: Args) -> anyhow::Result<()> {
    a.out.check(
        &a.weights,
        &[Some(&a.data), a.gt.as_deref(), a.split_file.as_deref()],
        &[],
    )?;
    let (split_file, source, protocol) = resolve_protocol(&a)?;
    let gt = load_gt(&a, &split_file, source)?;
    let pred = DepthPredictor::load(&a.weights)?;
    let dataset = Dataset::new(
        &a.data,
        &split_file,
        DatasetConfig::eval(pred.width, pred.height),
    )?;
    if dataset.is_empty() {
        // Metrics of nothing would print as zeros and pass for a result.
        bail!("{}: the split lists no images", split_file.display());
    }
    if gt.lines.as_slice() != dataset.lines() {
        bail!(
            "ground truth ({} images) does not list the images of {} ({})",
            gt.lines.len(),
            split_file.display(),
            dataset.len()
        );
    }
    let request = FrameRequest {
        offsets: vec![0],
        stereo: false,
    };
    let html = a.out.open_report("KITTI evaluation")?;
    let mut examples = Vec::new();
    let pb = progress::bar(dataset.len(), "kitti");
    let mut results = Vec::with_capacity(dataset.len());
    for (i, g) in gt.depths.iter().enumerate() {
        let sample = dataset.sample(i, &request, 0)?;
        let frame = sample
            .frame(FrameId::Offset(0))
            .with_context(|| format!("{}: target frame missing", sample.line))?;
        let disp = pred.predict(&[&frame.color[0]])?.swap_remove(0);
        let id = sample.line.to_string();
        let l = &sample.line;
        let image = dataset.kitti().image_path(&l.folder, l.frame, l.side);
        let gt_file =
            a.gt.as_deref()
                .map_or("the computed ground truth".into(), |f| {
                    f.display().to_string()
                });
        same_size(&image, (g.width, g.height), &format!("{gt_file} ({id})"))?;
        let gt_map = g;
        let result = evaluate_kitti_image(&id, &disp, gt_map, &protocol)?;
        if html.is_some() && examples.len() < EXAMPLE_ROWS {
            // The input at its own size, and the prediction as the metrics scored it.
            let input = rgb8_to_image(&data::Rgb8::load(&image)?)?;
            let depth = eval::kitti::scaled_depth(
                &disp,
                g.width,
                g.height,
                result.scale_factor(protocol.scaling),
                (protocol.min_depth, protocol.max_depth),
            );
            examples.push(Example::new(
                id,
                input,
                &depth,
                gt_map,
                (protocol.min_depth, protocol.max_depth),
            )?);
        }
        results.push(result);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let report = summarize_kitti(&protocol, results);
    let table = report.table(&method_name(&a.weights));
    println!("{}", table.markdown());
    a.out.write_json(&report)?;
    finish_depth_report(html, &table, &examples)
}

/// The split file (the flag, else `<data>/../splits/<split>/test_files.txt`, which must
/// exist), the ground truth the split is scored on and the protocol with `--garg-crop` applied.
fn resolve_protocol(a: &Args) -> anyhow::Result<(PathBuf, GtSource, eval::KittiProtocol)> {
    let split = a.split;
    // Each split is scored on its own ground truth.
    let source = match split {
        KittiSplit::Eigen => GtSource::Velodyne,
        KittiSplit::EigenBenchmark => GtSource::Improved,
    };
    let mut protocol = a.protocol.protocol(split, a.scaling);
    if let Some(crop) = a.garg_crop {
        protocol.garg_crop = crop;
    }
    let split_file = a.split_file.clone().unwrap_or_else(|| {
        a.data
            .join("..")
            .join("splits")
            .join(split.name())
            .join("test_files.txt")
    });
    if a.split_file.is_none() && !split_file.is_file() {
        bail!("{}", missing_split_hint(&split_file));
    }
    Ok((split_file, source, protocol))
}

/// The message for a default split file that is not there: the splits beside it, so a
/// synthetic world (whose split is `synth`) points at `--split-file`.
fn missing_split_hint(split_file: &Path) -> String {
    let splits_dir = split_file.parent().and_then(Path::parent);
    let mut found: Vec<String> = splits_dir
        .and_then(|d| std::fs::read_dir(d).ok())
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("test_files.txt").is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    found.sort();
    let mut msg = format!("{}: no such split file", split_file.display());
    if let Some(dir) = splits_dir {
        if found.is_empty() {
            msg.push_str(&format!(
                "; {} holds no split with a test_files.txt",
                dir.display()
            ));
        } else {
            let first = dir.join(&found[0]).join("test_files.txt");
            msg.push_str(&format!(
                "; {} holds {}: pass --split-file {} (a synthetic world's test split is \
                 `synth`)",
                dir.display(),
                found.join(", "),
                first.display()
            ));
        }
    }
    msg
}
