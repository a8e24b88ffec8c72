//! `cli eval kitti|syns|pose`: runs the networks over a test set and hands their outputs to the
//! `eval` crate, which computes every metric (KITTI Eigen, SYNS image/edge/point-cloud, pose ATE).
//!
//! Weights (`--weights`) are one of: a Monodepth2 / BaseBoostDepth folder (`encoder.pth`,
//! `depth.pth`, and for pose `pose_encoder.pth`, `pose.pth`; the network size is read from
//! `encoder.pth`), one of our run folders (`config.toml`, `depth.bpk`, `pose.bpk`) or a single
//! depth `.bpk` file (with `config.toml` beside it, or `--base-width`). The small predictor here is
//! shared with `cli infer`.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use burn::prelude::*;
use burn::store::pytorch_reader::{PickleValue, PytorchReader};
use burn::tensor::TensorData;
use data::gt_export::{GtSource, collect_gt, read_gt};
use data::odometry::KittiOdometry;
use data::syns::{SynsLayout, read_syns_split};
use data::{Dataset, DatasetConfig, FrameId, FrameRequest, Image, Rgb8};
use eval::{
    DepthMap, EdgeMap, EdgeRecipe, KittiProtocol, KittiSplit, Scaling, SynsProtocol,
    evaluate_kitti_image, evaluate_syns_image, summarize_kitti, summarize_syns,
};
use model::{Backbone, DepthModel, PoseNet, PoseNetConfig};

use crate::backend::Backend;
use crate::cmd::{infer, report};
use crate::output;

/// Network input size when neither the weights nor the flags give one (Monodepth2's 640 x 192).
const DEFAULT_SIZE: (usize, usize) = (640, 192);
/// Default ResNet width of a bare `.bpk` file with no `config.toml` beside it.
const DEFAULT_BASE_WIDTH: usize = 64;

/// Arguments of `cli eval`.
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
    Kitti(KittiArgs),
    /// SYNS image, edge and point-cloud metrics.
    Syns(SynsArgs),
    /// Pose ATE on KITTI odometry snippets against frame separation.
    Pose(PoseArgs),
}

/// Where the weights are and how to run them (shared by `eval` and `infer`).
#[derive(clap::Args, Debug, Clone)]
pub struct WeightsArgs {
    /// MD2/BBD weights folder, run folder (`config.toml` + `depth.bpk`) or a depth `.bpk` file.
    #[arg(long)]
    pub weights: PathBuf,
    /// Network input height (default: the weights' own size, else 192).
    #[arg(long)]
    pub height: Option<usize>,
    /// Network input width (default: the weights' own size, else 640).
    #[arg(long)]
    pub width: Option<usize>,
    /// ResNet width of a bare `.bpk` file (default: `config.toml` beside it, else 64).
    #[arg(long)]
    pub base_width: Option<usize>,
    /// Backend to run on.
    #[arg(long, value_enum, default_value = "flex")]
    pub backend: Backend,
}

/// Arguments of `cli eval kitti`.
#[derive(clap::Args, Debug)]
pub struct KittiArgs {
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// KITTI raw root (synthetic world: `<DIR>/kitti`).
    #[arg(long)]
    pub data: PathBuf,
    /// `eigen` (velodyne GT) or `eigen_benchmark` (improved GT).
    #[arg(long, default_value = "eigen")]
    pub split: String,
    /// Protocol preset: `md2` or `bbd`.
    #[arg(long, default_value = "md2")]
    pub protocol: String,
    /// Scale alignment: `median`, `stereo` or `none`.
    #[arg(long, default_value = "median")]
    pub scaling: String,
    /// Split file (default: `<data>/../splits/<split>/test_files.txt`).
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Ground truth exported by `cli export-gt` (default: computed from the tree).
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Garg crop on or off, whatever the preset says (`md2` crops the Eigen split only, `bbd`
    /// both; `--garg-crop true` with `--split eigen_benchmark --protocol md2` is the improved
    /// ground truth with the crop).
    #[arg(long)]
    pub garg_crop: Option<bool>,
    /// Write the report (mean and per-image values) as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace an existing `--json` file.
    #[arg(long)]
    pub overwrite: bool,
    /// Write an HTML report (tables, example input | prediction | GT rows) into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// Arguments of `cli eval syns`.
#[derive(clap::Args, Debug)]
pub struct SynsArgs {
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// SYNS root: BBD layout (has `images/`) or SYNS-Patches devkit layout.
    #[arg(long)]
    pub data: PathBuf,
    /// Split file (default: `<data>/splits/test_files.txt`).
    #[arg(long)]
    pub split_file: Option<PathBuf>,
    /// Edge recipe: `bbd-sobel` or `mdb-canny` (which uses the devkit's GT edges when present).
    #[arg(long, default_value = "bbd-sobel")]
    pub edges: String,
    /// Depth cap in metres: 125 (BaseBoostDepth) or 100 (monodepth_benchmark).
    #[arg(long, default_value_t = eval::syns::SYNS_MAX_DEPTH_BBD)]
    pub cap: f32,
    /// Scale alignment: `median`, `stereo` or `none`.
    #[arg(long, default_value = "median")]
    pub scaling: String,
    /// Skip the (expensive) point-cloud metrics.
    #[arg(long)]
    pub no_point_cloud: bool,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace existing `--json` / `--plot` files.
    #[arg(long)]
    pub overwrite: bool,
    /// Write an HTML report (tables, example input | prediction | GT rows) into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// Arguments of `cli eval pose`.
#[derive(clap::Args, Debug)]
pub struct PoseArgs {
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// KITTI odometry root (holding `sequences/` and `poses/`; synthetic: `<DIR>/odometry`).
    #[arg(long)]
    pub data: PathBuf,
    /// Sequence number (9 or 10 in the paper).
    #[arg(long)]
    pub seq: u32,
    /// Largest frame separation in the table.
    #[arg(long, default_value_t = 4)]
    pub max_separation: usize,
    /// Frames per snippet.
    #[arg(long, default_value_t = eval::pose::SNIPPET_FRAMES)]
    pub snippet_frames: usize,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace existing `--json` / `--plot` files.
    #[arg(long)]
    pub overwrite: bool,
    /// Write the ATE-against-separation plot as a PNG here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write an HTML report (table and plot) into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// Runs `cli eval`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.which {
        Which::Kitti(a) => run_kitti(a),
        Which::Syns(a) => run_syns(a),
        Which::Pose(a) => run_pose(a),
    }
}

/// A loaded depth network and its input size.
pub(crate) struct DepthPredictor {
    net: DepthModel,
    device: Device,
    /// Network input width.
    pub width: usize,
    /// Network input height.
    pub height: usize,
}

/// The weights' own network size, if they record one.
fn md2_stored_size(encoder: &Path) -> Option<(usize, usize)> {
    let PickleValue::Dict(d) = PytorchReader::read_pickle_data(encoder, None).ok()? else {
        return None;
    };
    match (d.get("width"), d.get("height")) {
        (Some(PickleValue::Int(w)), Some(PickleValue::Int(h))) if *w > 0 && *h > 0 => {
            Some((*w as usize, *h as usize))
        }
        _ => None,
    }
}

/// How a `--weights` path is laid out.
// Built once per command; the size difference between variants does not matter.
#[allow(clippy::large_enum_variant)]
enum WeightsLayout {
    /// Monodepth2 folder.
    Md2(PathBuf),
    /// Our burnpack files: the file (depth or pose) and the run config, when there is one.
    Burnpack {
        dir: PathBuf,
        file: Option<PathBuf>,
        config: Option<curriculum::TrainConfig>,
    },
}

fn layout(w: &WeightsArgs) -> anyhow::Result<WeightsLayout> {
    let p = &w.weights;
    if !p.exists() {
        bail!(
            "{}: weights not found (no such file or directory)",
            p.display()
        );
    }
    if p.is_dir() && p.join("encoder.pth").is_file() {
        return Ok(WeightsLayout::Md2(p.clone()));
    }
    if p.is_file() && p.extension().is_some_and(|e| e == "pth") {
        bail!(
            "{}: a single .pth file; --weights takes the Monodepth2 / BaseBoostDepth folder that \
             holds encoder.pth and depth.pth (pose_encoder.pth and pose.pth for pose), a run \
             folder, or a depth .bpk",
            p.display()
        );
    }
    let (dir, file) = if p.is_dir() {
        (p.clone(), None)
    } else {
        let dir = p.parent().map(Path::to_path_buf).unwrap_or_default();
        (dir, Some(p.clone()))
    };
    let cfg_path = dir.join("config.toml");
    let config = if cfg_path.is_file() {
        Some(curriculum::TrainConfig::load(&cfg_path)?)
    } else {
        None
    };
    Ok(WeightsLayout::Burnpack { dir, file, config })
}

/// Refuses ground truth whose `(width, height)` is not the image's: a transposed or wrongly sized
/// map would otherwise be scored after the prediction is resized to it.
fn same_size(image: &Path, gt: (usize, usize), gt_name: &str) -> anyhow::Result<()> {
    let (w, h) = image::image_dimensions(image)
        .with_context(|| format!("reading the size of {}", image.display()))?;
    if (w as usize, h as usize) != gt {
        bail!(
            "{gt_name}: ground truth is {}x{} (width x height) but the image {} is {w}x{h}",
            gt.0,
            gt.1,
            image.display()
        );
    }
    Ok(())
}

fn checked_size(w: &WeightsArgs, stored: Option<(usize, usize)>) -> anyhow::Result<(usize, usize)> {
    let (sw, sh) = stored.unwrap_or(DEFAULT_SIZE);
    let (width, height) = (w.width.unwrap_or(sw), w.height.unwrap_or(sh));
    for (side, name) in [(width, "width"), (height, "height")] {
        if let Some(problem) = curriculum::config::input_side_problem(side) {
            bail!("network {name} {problem}");
        }
    }
    Ok((width, height))
}

impl DepthPredictor {
    /// Loads the depth network named by `w`.
    pub(crate) fn load(w: &WeightsArgs) -> anyhow::Result<Self> {
        let device = w.backend.device()?;
        let (net, stored) = match layout(w)? {
            WeightsLayout::Md2(dir) => {
                let net = DepthModel::load_folder(&dir, &device)?;
                (net, md2_stored_size(&dir.join("encoder.pth")))
            }
            WeightsLayout::Burnpack { dir, file, config } => {
                let file = file.unwrap_or_else(|| dir.join("depth.bpk"));
                let base = w
                    .base_width
                    .or(config.as_ref().map(|c| c.model.base_width))
                    .unwrap_or(DEFAULT_BASE_WIDTH);
                let backbone = config.as_ref().map_or(Backbone::Resnet18, |c| {
                    train::networks::backbone(c.model.backbone)
                });
                let mut net = DepthModel::init(backbone, base, &device);
                model::weights::load_burnpack(&mut net, &file, "depth network")?;
                (net, config.map(|c| (c.data.width, c.data.height)))
            }
        };
        let (width, height) = checked_size(w, stored)?;
        Ok(Self {
            net,
            device,
            width,
            height,
        })
    }

    /// The image at the network size (PIL-exact Lanczos, as Monodepth2 resizes).
    pub(crate) fn prepare(&self, rgb: &Rgb8) -> Image {
        if rgb.width == self.width && rgb.height == self.height {
            rgb.to_image()
        } else {
            data::lanczos::resize_lanczos(rgb, self.width, self.height).to_image()
        }
    }

    /// Scaled disparity (Monodepth2 `disp_to_depth` with depth range 0.1..100) of each image.
    ///
    /// # Shapes
    /// Each image `[3, height, width]` in [0, 1] -> each map `[height, width]`.
    pub(crate) fn predict(&self, images: &[&Image]) -> anyhow::Result<Vec<DepthMap>> {
        let (w, h) = (self.width, self.height);
        let mut buf = Vec::with_capacity(images.len() * 3 * w * h);
        for im in images {
            if im.width != w || im.height != h {
                bail!(
                    "image is {} x {}, the network takes {w} x {h}",
                    im.width,
                    im.height
                );
            }
            buf.extend_from_slice(&im.data);
        }
        let x = Tensor::<4>::from_data(TensorData::new(buf, [images.len(), 3, h, w]), &self.device);
        let disp = self.net.forward(x).swap_remove(0);
        let (scaled, _) = model::disp_to_depth(disp, model::MIN_DEPTH, model::MAX_DEPTH);
        let v = scaled
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("reading the prediction: {e:?}"))?;
        v.chunks(w * h)
            .map(|c| Ok(DepthMap::new("prediction", w, h, c.to_vec())?))
            .collect()
    }
}

pub(crate) fn progress(n: usize, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(n as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

fn method_name(w: &WeightsArgs) -> String {
    w.weights
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| w.weights.display().to_string())
}

/// The inputs an evaluation output must not replace: the weights and the given files.
fn json_inputs<'a>(w: &'a WeightsArgs, files: &[Option<&'a Path>]) -> Vec<&'a Path> {
    std::iter::once(w.weights.as_path())
        .chain(files.iter().flatten().copied())
        .collect()
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    output::write(path, text.as_bytes())?;
    tracing::info!(out = %path.display(), "JSON report written");
    Ok(())
}

fn parse_scaling(s: &str) -> anyhow::Result<Scaling> {
    Scaling::parse(s)
        .with_context(|| format!("--scaling must be median, stereo or none, got {s:?}"))
}

fn run_kitti(a: KittiArgs) -> anyhow::Result<()> {
    output::check_opt(
        a.json.as_deref(),
        a.overwrite,
        &json_inputs(&a.weights, &[a.gt.as_deref(), a.split_file.as_deref()]),
    )?;
    let (split, source) = match a.split.as_str() {
        "eigen" => (KittiSplit::Eigen, GtSource::Velodyne),
        "eigen_benchmark" => (KittiSplit::EigenBenchmark, GtSource::Improved),
        other => bail!("--split must be eigen or eigen_benchmark, got {other:?}"),
    };
    let scaling = parse_scaling(&a.scaling)?;
    let mut protocol = KittiProtocol::from_name(&a.protocol, split, scaling)
        .with_context(|| format!("--protocol must be md2 or bbd, got {:?}", a.protocol))?;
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
    let gt = match &a.gt {
        Some(f) => read_gt(f).with_context(|| format!("reading ground truth {}", f.display()))?,
        None => collect_gt(&a.data, &split_file, source).with_context(|| {
            format!(
                "collecting {} ground truth of {}",
                source.as_str(),
                split_file.display()
            )
        })?,
    };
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
    let html = open_report(a.report.as_deref(), "KITTI evaluation")?;
    let mut examples = Vec::new();
    let pb = progress(dataset.len(), "kitti");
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
        let gt_map = DepthMap::new(&format!("{id} gt"), g.width, g.height, g.data.clone())?;
        results.push(evaluate_kitti_image(&id, &disp, &gt_map, &protocol)?);
        if html.is_some() && examples.len() < report::EXAMPLE_ROWS {
            examples.push(Example {
                id,
                input: report::image_to_rgb(&frame.color[0]),
                prediction: infer::colorize(&disp),
                gt: report::colorize_gt(&gt_map)?,
            });
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let report = summarize_kitti(&protocol, results);
    let md = report.markdown(&method_name(&a.weights));
    println!("{md}");
    if let Some(p) = &a.json {
        write_json(p, &report)?;
    }
    finish_depth_report(html, &md, &examples)
}

fn run_syns(a: SynsArgs) -> anyhow::Result<()> {
    output::check_opt(
        a.json.as_deref(),
        a.overwrite,
        &json_inputs(&a.weights, &[]),
    )?;
    let edges = EdgeRecipe::parse(&a.edges)
        .with_context(|| format!("--edges must be bbd-sobel or mdb-canny, got {:?}", a.edges))?;
    if a.cap.is_nan() || a.cap <= eval::syns::SYNS_MIN_DEPTH {
        bail!(
            "--cap must be above {} m, got {}",
            eval::syns::SYNS_MIN_DEPTH,
            a.cap
        );
    }
    let protocol = SynsProtocol {
        scaling: parse_scaling(&a.scaling)?,
        max_depth: a.cap,
        edges,
        point_cloud: !a.no_point_cloud,
        ..SynsProtocol::default()
    };
    let scenes = SynsScenes::open(&a.data, a.split_file.as_deref())?;
    let pred = DepthPredictor::load(&a.weights)?;
    let html = open_report(a.report.as_deref(), "SYNS evaluation")?;
    let keep = if html.is_some() {
        report::EXAMPLE_ROWS
    } else {
        0
    };
    let (report, examples) = scenes.score(&pred, &protocol, keep)?;
    let md = report.markdown(&method_name(&a.weights));
    println!("{md}");
    if let Some(p) = &a.json {
        write_json(p, &report)?;
    }
    finish_depth_report(html, &md, &examples)
}

/// A SYNS test set: its layout and the split's items.
pub(crate) struct SynsScenes {
    layout: SynsLayout,
    items: Vec<data::syns::SynsItem>,
}

impl SynsScenes {
    /// The scenes under `data` (BBD layout if it has `images/`, else the SYNS-Patches devkit
    /// layout) listed by `split_file` (default `<data>/splits/test_files.txt`); an empty split is
    /// an error.
    pub(crate) fn open(data: &Path, split_file: Option<&Path>) -> anyhow::Result<Self> {
        let layout = if data.join("images").is_dir() {
            SynsLayout::Bbd {
                syns_path: data.to_path_buf(),
                data_path: data.to_path_buf(),
            }
        } else {
            SynsLayout::Patches {
                root: data.to_path_buf(),
            }
        };
        let split_file = split_file.map_or_else(
            || data.join("splits").join("test_files.txt"),
            Path::to_path_buf,
        );
        let items = read_syns_split(&split_file)?;
        if items.is_empty() {
            bail!("{}: the split is empty", split_file.display());
        }
        Ok(Self { layout, items })
    }

    /// SYNS metrics of `pred`, with the first `keep_examples` input | prediction | GT rows for a
    /// report.
    pub(crate) fn score(
        &self,
        pred: &DepthPredictor,
        protocol: &SynsProtocol,
        keep_examples: usize,
    ) -> anyhow::Result<(eval::SynsReport, Vec<Example>)> {
        let (layout, items) = (&self.layout, &self.items);
        let mut examples = Vec::new();
        let pb = progress(items.len(), "syns");
        let mut results = Vec::with_capacity(items.len());
        for it in items {
            let id = format!("{} {}", it.scene, it.item);
            let rgb = layout.load_image(it)?;
            let disp = pred.predict(&[&pred.prepare(&rgb)])?.swap_remove(0);
            let g = layout.load_depth(it)?;
            let depth_file = layout.depth_path(it).display().to_string();
            same_size(&layout.image_path(it), (g.width, g.height), &depth_file)?;
            let gt = DepthMap::new(&format!("{id} gt"), g.width, g.height, g.data)?;
            let gt_edges = match (protocol.edges, layout.load_edges(it)?) {
                (EdgeRecipe::MdbCanny, Some(e)) => Some(EdgeMap::new(
                    &format!("{id} gt edges"),
                    g.width,
                    g.height,
                    e,
                )?),
                _ => None,
            };
            results.push(evaluate_syns_image(
                &id,
                &disp,
                &gt,
                gt_edges.as_ref(),
                protocol,
                None,
            )?);
            if examples.len() < keep_examples {
                examples.push(Example {
                    id,
                    input: report::rgb8_to_image(&rgb)?,
                    prediction: infer::colorize(&disp),
                    gt: report::colorize_gt(&gt)?,
                });
            }
            pb.inc(1);
        }
        pb.finish_and_clear();
        Ok((summarize_syns(protocol, results), examples))
    }
}

/// Loads the pose network of `w` and the depth network's input size.
pub(crate) fn load_pose(
    w: &WeightsArgs,
    device: &Device,
) -> anyhow::Result<(PoseNet, (usize, usize))> {
    let (net, stored) = match layout(w)? {
        WeightsLayout::Md2(dir) => (
            model::weights::load_md2_pose(&dir, device)?,
            md2_stored_size(&dir.join("encoder.pth")),
        ),
        WeightsLayout::Burnpack { dir, file, config } => {
            let file = match file {
                Some(f) if f.file_name().is_some_and(|n| n == "depth.bpk") => dir.join("pose.bpk"),
                Some(f) => f,
                None => dir.join("pose.bpk"),
            };
            let base = w
                .base_width
                .or(config.as_ref().map(|c| c.model.base_width))
                .unwrap_or(DEFAULT_BASE_WIDTH);
            let mut net = PoseNetConfig::new().with_base_width(base).init(device);
            model::weights::load_burnpack(&mut net, &file, "pose network")?;
            (net, config.map(|c| (c.data.width, c.data.height)))
        }
    };
    Ok((net, checked_size(w, stored)?))
}

/// Network-size images as one batch.
///
/// # Shapes
/// `N` images `[3, H, W]` (all the same size) -> `[N, 3, H, W]`.
pub(crate) fn stack_images(images: &[&Image], device: &Device) -> Tensor<4> {
    let (w, h) = (images[0].width, images[0].height);
    let mut buf = Vec::with_capacity(images.len() * 3 * w * h);
    for im in images {
        buf.extend_from_slice(&im.data);
    }
    Tensor::<4>::from_data(TensorData::new(buf, [images.len(), 3, h, w]), device)
}

/// `P(i → j)` for frame `i` and each later frame `js` (Monodepth2 `evaluate_pose.py`: the pair in
/// temporal order, `transformation_from_parameters` of the first output).
fn pair_poses(
    net: &PoseNet,
    first: &Image,
    later: &[&Image],
    device: &Device,
) -> anyhow::Result<Vec<eval::Pose>> {
    let n = later.len();
    let a = stack_images(&vec![first; n], device);
    let b = stack_images(later, device);
    let (axisangle, translation) = net.forward_pair(a, b);
    let m = losses::geometry::transformation_from_parameters(axisangle, translation, false)?;
    let v = m
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading the poses: {e:?}"))?;
    Ok(v.chunks(16)
        .map(|c| std::array::from_fn(|r| std::array::from_fn(|col| f64::from(c[r * 4 + col]))))
        .collect())
}

fn run_pose(a: PoseArgs) -> anyhow::Result<()> {
    for out in [a.json.as_deref(), a.plot.as_deref()] {
        output::check_opt(out, a.overwrite, &json_inputs(&a.weights, &[]))?;
    }
    if a.max_separation == 0 {
        bail!("--max-separation must be at least 1");
    }
    let device = a.weights.backend.device()?;
    let (net, (w, h)) = load_pose(&a.weights, &device)?;
    let odo = KittiOdometry::new(&a.data);
    let gt = odo.poses(a.seq)?;
    let n = odo.num_frames(a.seq, 2)?;
    if n != gt.len() {
        bail!(
            "sequence {:02}: {} images in image_2 but {} poses in {}",
            a.seq,
            n,
            gt.len(),
            odo.poses_path(a.seq).display()
        );
    }
    let load = |i: usize| -> anyhow::Result<Image> {
        let p = odo.find_image(a.seq, 2, i as u32)?;
        let rgb = Rgb8::load(&p)?;
        Ok(data::lanczos::resize_lanczos(&rgb, w, h).to_image())
    };
    let k_max = a.max_separation;
    // direct[k-1][i] = P(i -> i+k); steps = direct[0].
    let mut direct: Vec<Vec<eval::Pose>> = vec![Vec::new(); k_max];
    let mut window: VecDeque<Image> = VecDeque::new();
    for j in 0..n.min(k_max + 1) {
        window.push_back(load(j)?);
    }
    let pb = progress(n.saturating_sub(1), "pose");
    for i in 0..n.saturating_sub(1) {
        let later: Vec<&Image> = window.iter().skip(1).collect();
        let poses = pair_poses(&net, &window[0], &later, &device)?;
        for (k, p) in poses.into_iter().enumerate() {
            direct[k].push(p);
        }
        window.pop_front();
        if i + k_max + 1 < n {
            window.push_back(load(i + k_max + 1)?);
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let steps = direct[0].clone();
    let direct: Vec<Option<Vec<eval::Pose>>> = direct.into_iter().map(Some).collect();
    let report = eval::separation_table(
        &format!("{:02}", a.seq),
        &steps,
        &direct,
        &gt,
        k_max,
        a.snippet_frames,
    )?;
    let md = report.markdown();
    println!("{md}");
    if let Some(p) = &a.json {
        write_json(p, &report)?;
    }
    let mut html = open_report(a.report.as_deref(), "Pose evaluation")?;
    if a.plot.is_some() || html.is_some() {
        let (img, caption) = pose_plot(&report)?;
        if let Some(p) = &a.plot {
            if p.exists() {
                bail!("{}: already exists; not overwriting", p.display());
            }
            img.save(p)
                .with_context(|| format!("writing {}", p.display()))?;
        }
        if let Some(h) = html.as_mut() {
            h.heading(&format!("Sequence {}", report.sequence));
            h.markdown(&md);
            h.figure(&img, &caption)?;
        }
    }
    if let Some(h) = html {
        h.finish()?;
    }
    Ok(())
}

/// One input | prediction | ground truth row of a depth report.
pub(crate) struct Example {
    id: String,
    input: image::RgbImage,
    prediction: image::RgbImage,
    gt: image::RgbImage,
}

fn open_report(dir: Option<&Path>, title: &str) -> anyhow::Result<Option<report::HtmlReport>> {
    dir.map(|d| report::HtmlReport::create(d, title))
        .transpose()
}

fn finish_depth_report(
    html: Option<report::HtmlReport>,
    md: &str,
    examples: &[Example],
) -> anyhow::Result<()> {
    let Some(mut h) = html else {
        return Ok(());
    };
    h.heading("Metrics");
    h.markdown(md);
    h.heading("Examples");
    for e in examples {
        h.image_row(
            &e.id,
            &[
                ("input", &e.input),
                ("prediction (disparity)", &e.prediction),
                ("ground truth (disparity)", &e.gt),
            ],
        )?;
    }
    h.finish()?;
    Ok(())
}

/// Mean ATE against frame separation: incremental (blue) and direct (orange) pose.
fn pose_plot(report: &eval::PoseReport) -> anyhow::Result<(image::RgbImage, String)> {
    use eval::plot::{Plot, Series};
    let inc: Vec<(f64, f64)> = report
        .rows
        .iter()
        .map(|r| (r.separation as f64, r.incremental_mean))
        .collect();
    let direct: Vec<(f64, f64)> = report
        .rows
        .iter()
        .map(|r| (r.separation as f64, r.direct_mean.unwrap_or(f64::NAN)))
        .collect();
    let plot = Plot {
        width: 640,
        height: 360,
        series: vec![
            Series {
                points: inc,
                color: [31, 119, 180],
                marker: 3,
            },
            Series {
                points: direct,
                color: [255, 127, 14],
                marker: 3,
            },
        ],
        vlines: vec![],
        y_from_zero: true,
    };
    let r = plot.render();
    let caption = match plot.ranges() {
        Some(((x0, x1), (y0, y1))) => format!(
            "mean ATE (y, {y0:.4} to {y1:.4} m) against frame separation (x, {x0} to {x1}); \
             blue: incremental pose, orange: direct pose"
        ),
        None => "no finite ATE values".into(),
    };
    let img = image::RgbImage::from_raw(r.width, r.height, r.rgb)
        .context("plot buffer has the wrong size")?;
    Ok((img, caption))
}
