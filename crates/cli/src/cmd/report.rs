//! `baseboost report RUN [--out DIR]`: an HTML page of a training run (`DIR/index.html`, default
//! `RUN/report/`): the validation scores per epoch and the end-of-run test as tables, the
//! training-curve and curriculum figures (drawn afresh from `metrics.jsonl`), and a few
//! validation images with each epoch's prediction: the maps the trainer saved at validation
//! (`val_previews/`), or for older runs the end-of-epoch checkpoints still in the run
//! (`checkpoints/epoch-NNN/`; epochs with neither are listed as missing).

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use data::{Dataset, DatasetConfig, FrameId, FrameRequest};
use eval::{Cell, DepthMap, EigenMetrics, MetricsTable};
use train::metrics::RunLog;
use train::{Networks, RunFolder, ScoreRules};

use crate::backend::Backend;
use crate::predictor::DepthPredictor;
use crate::report::{Example, HtmlReport, rgb8_to_image};

/// Arguments of `baseboost report`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run folder (holding `config.toml` and `metrics.jsonl`).
    pub run: PathBuf,
    /// Report folder (default: `RUN/report`); an existing report is kept unless `--overwrite`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the report already in the folder (its `index.html` and images only).
    #[arg(long)]
    pub overwrite: bool,
    /// Validation images shown per epoch (the trainer saves the first 3; more are predicted
    /// from the end-of-epoch checkpoints, where they are still there).
    #[arg(long, default_value_t = 2)]
    pub images: usize,
    /// Backend to run the checkpoints on.
    #[arg(long, value_enum, default_value = "flex")]
    pub backend: Backend,
}

/// The validation records as a table: one row per epoch, the network's metrics and the
/// constant floor's AbsRel.
fn validation_table(log: &RunLog) -> MetricsTable {
    let mut t = MetricsTable::new(
        "Validation after each epoch (mean per image; the floor is the best constant prediction)",
        &[EigenMetrics::headers("Epoch"), vec!["Floor Abs Rel"]].concat(),
    );
    for v in &log.validations {
        let mut row = v.score.model.row(Cell::Count(v.epoch));
        row.push(Cell::num(v.score.constant_floor.abs_rel, 3));
        t.rows.push(row);
    }
    t
}

/// The end-of-run test of `results.json` (`baseboost train`), when it has one.
fn test_table(results: &serde_json::Value) -> Option<MetricsTable> {
    let test = results.get("test").filter(|t| !t.is_null())?;
    let mut t = MetricsTable::new(
        format!(
            "End-of-run test: {} images, {} ground truth, protocol: {}",
            test["images"],
            results["test_ground_truth"].as_str().unwrap_or("?"),
            test["protocol"].as_str().unwrap_or("?")
        ),
        &EigenMetrics::headers("Prediction"),
    );
    for (name, key) in [("network", "model"), ("constant floor", "constant_floor")] {
        let m: EigenMetrics = serde_json::from_value(test[key].clone()).ok()?;
        let row = m.row(Cell::Text(name.into()));
        t.rows.push(row);
    }
    Some(t)
}

fn figure(fig: &eval::plot::Figure) -> anyhow::Result<image::RgbImage> {
    let r = fig.render()?;
    image::RgbImage::from_raw(r.width, r.height, r.rgb).context("plot buffer has the wrong size")
}

/// The run's `results.json`, when the run has finished.
fn read_results(run: &RunFolder) -> anyhow::Result<Option<serde_json::Value>> {
    let results = run.results_path();
    Ok(if results.is_file() {
        let text = std::fs::read_to_string(&results)
            .with_context(|| format!("reading {}", results.display()))?;
        Some(
            serde_json::from_str(&text)
                .with_context(|| format!("parsing {}", results.display()))?,
        )
    } else {
        None
    })
}

/// The run's warnings and, for a finished run, who trained it where and how.
fn run_notes(log: &RunLog, results: Option<&serde_json::Value>, h: &mut HtmlReport) {
    // A finished run's warnings (validation and test) are in results.json; a run still going
    // has only its validations.
    let warnings: Vec<String> = match results.and_then(|v| v["warnings"].as_array()) {
        Some(w) => w
            .iter()
            .filter_map(|x| x.as_str().map(String::from))
            .collect(),
        None => log.collapse_warning().into_iter().collect(),
    };
    for w in &warnings {
        h.paragraph(&format!("Warning: {w}."));
    }
    if let Some(p) = results.map(|v| &v["provenance"])
        && let (Some(version), Some(host), Some(at)) = (
            p["version"].as_str(),
            p["host"].as_str(),
            p["started_utc"].as_str(),
        )
    {
        let command: Vec<&str> = p["command_line"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_str()).collect())
            .unwrap_or_default();
        h.paragraph(&format!(
            "Trained by baseboost {version} on {host}, invoked {at}: {}",
            command.join(" ")
        ));
    }
}

/// Runs `baseboost report`.
pub fn run(a: Args) -> anyhow::Result<()> {
    let run = RunFolder::new(&a.run);
    if !run.holds_run() {
        bail!("{}: not a run folder (no config.toml)", a.run.display());
    }
    let config = run.read_config()?;
    let log = RunLog::read(&run.metrics_path())
        .with_context(|| format!("reading {}", run.metrics_path().display()))?;
    let out = a.out.clone().unwrap_or_else(|| run.dir().join("report"));
    crate::output::check_dir(&out, &[])?;
    let mut h = HtmlReport::create(&out, &format!("Training run {}", config.name), a.overwrite)?;
    h.paragraph(&format!(
        "{} steps logged over {} epochs; {} validations.",
        log.steps.len(),
        log.steps.last().map_or(0, |s| s.epoch + 1),
        log.validations.len()
    ));
    let results = read_results(&run)?;
    run_notes(&log, results.as_ref(), &mut h);
    h.heading("Scores");
    h.table(&validation_table(&log));
    if let Some(t) = results.as_ref().and_then(test_table) {
        h.table(&t);
    }
    h.heading("Training curves");
    h.figure(
        &figure(&log.training_figure())?,
        "loss per step (total and per scale), automask share and pixels at a depth limit per step, \
         validation per epoch, loss terms (moving average) and learning rate per step; a dark \
         dashed line marks the start of the boosting stage",
    )?;
    h.heading("Curriculum");
    h.figure(
        &figure(&log.curriculum_figure())?,
        "τ per step and the share of samples per selected offset k in each epoch",
    )?;
    h.heading("Configuration");
    h.paragraph("The run's config.toml (every key, defaults included):");
    h.preformatted(
        &std::fs::read_to_string(run.config_path())
            .with_context(|| format!("reading {}", run.config_path().display()))?,
    );
    h.heading("Validation predictions per epoch");
    validation_rows(&run, &config, a.images, a.backend, &mut h)?;
    test_images(&run, &mut h)?;
    let index = h.finish()?;
    println!("report: {}", index.display());
    Ok(())
}

/// The end-of-run test predictions `baseboost train` left in `RUN/depth/` (each image above its
/// disparity in magma), when there are any; an unreadable one is listed, not fatal.
fn test_images(run: &RunFolder, h: &mut HtmlReport) -> anyhow::Result<()> {
    let dir = run.previews_dir();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(());
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    if files.is_empty() {
        return Ok(());
    }
    files.sort();
    h.heading("Test split predictions (end of run)");
    for f in files {
        let name = f.file_name().map(|n| n.to_string_lossy().into_owned());
        match image::open(&f) {
            Ok(img) => h.figure(&img.to_rgb8(), &name.unwrap_or_default())?,
            Err(e) => h.paragraph(&format!("{}: unreadable ({e})", f.display())),
        }
    }
    Ok(())
}

/// Where an epoch's validation predictions come from.
enum EpochSource {
    /// The maps the trainer saved when it validated the epoch (`val_previews/`).
    Saved,
    /// An end-of-epoch checkpoint still in the run folder (runs from before the previews).
    Checkpoint(PathBuf),
}

/// The first `n` validation images with each epoch's prediction: the maps saved at validation
/// time where there are enough, else the end-of-epoch checkpoint's.
fn validation_rows(
    run: &RunFolder,
    config: &train::TrainConfig,
    n: usize,
    backend: Backend,
    h: &mut HtmlReport,
) -> anyhow::Result<()> {
    let epochs = config.schedule.epochs;
    let checkpoints = run.checkpoints();
    let saved = |e: usize| (0..n).all(|i| run.val_preview_path(e, i).is_file());
    let kept: Vec<(usize, EpochSource)> = (0..epochs)
        .filter_map(|e| {
            let dir = checkpoints.end_of_epoch(e);
            if saved(e) {
                Some((e, EpochSource::Saved))
            } else if train::checkpoint::Checkpoints::has_networks(&dir) {
                Some((e, EpochSource::Checkpoint(dir)))
            } else {
                None
            }
        })
        .collect();
    let missing: Vec<String> = (0..epochs)
        .filter(|e| !kept.iter().any(|(k, _)| k == e))
        .map(|e| e.to_string())
        .collect();
    if !missing.is_empty() {
        h.paragraph(&format!(
            "No saved predictions or end-of-epoch checkpoint (not reached, or pruned) for \
             epoch(s) {}.",
            missing.join(", ")
        ));
    }
    if kept.is_empty() || n == 0 {
        return Ok(());
    }
    let c = &config.data;
    let rules = ScoreRules::for_run(config, false);
    let dataset = Dataset::new(
        &c.root,
        &c.val_split,
        DatasetConfig::eval(c.width, c.height),
    )?;
    let gt = data::gt_export::collect_gt(&c.root, &c.val_split, rules.gt)
        .with_context(|| format!("collecting the ground truth of {}", c.val_split.display()))?;
    let device = backend.device()?;
    let ctx = EpochRows {
        run,
        config,
        dataset: &dataset,
        gt: &gt,
        protocol: &rules.protocol,
        n: n.min(dataset.len()),
        device: &device,
    };
    // Every epoch's rows on one page call, so their error maps share one colour scale. An
    // epoch whose checkpoint or saved maps cannot be read is listed, not fatal to the page.
    let mut examples = Vec::new();
    let mut unreadable = Vec::new();
    for (epoch, source) in kept {
        match ctx.rows(epoch, source) {
            Ok(rows) => examples.extend(rows),
            Err(e) => {
                tracing::warn!(epoch, "skipped in the report: {e:#}");
                unreadable.push(format!("epoch {epoch}: {e:#}"));
            }
        }
    }
    if !unreadable.is_empty() {
        h.paragraph(&format!(
            "Unreadable, so not shown: {}.",
            unreadable.join("; ")
        ));
    }
    h.examples(&examples)
}

/// What every epoch's validation rows share.
struct EpochRows<'a> {
    run: &'a RunFolder,
    config: &'a train::TrainConfig,
    dataset: &'a Dataset,
    gt: &'a data::gt_export::GtDepths,
    protocol: &'a eval::KittiProtocol,
    n: usize,
    device: &'a burn::prelude::Device,
}

impl EpochRows<'_> {
    /// The first `n` validation rows of `epoch`, predicted by `source`.
    fn rows(&self, epoch: usize, source: EpochSource) -> anyhow::Result<Vec<Example>> {
        let c = &self.config.data;
        let p = self.protocol;
        let pred = match source {
            EpochSource::Saved => None,
            EpochSource::Checkpoint(dir) => {
                let mut nets = Networks::init(&self.config.model, self.device);
                train::checkpoint::Checkpoints::load_networks(&dir, &mut nets)?;
                Some(DepthPredictor::from_model(
                    nets.depth,
                    self.device.clone(),
                    c.width,
                    c.height,
                ))
            }
        };
        let request = FrameRequest {
            offsets: vec![0],
            stereo: false,
        };
        let mut rows = Vec::with_capacity(self.n);
        for (i, g) in self.gt.depths.iter().enumerate().take(self.n) {
            let sample = self.dataset.sample(i, &request, 0)?;
            let frame = sample
                .frame(FrameId::Offset(0))
                .with_context(|| format!("{}: target frame missing", sample.line))?;
            let disp = match &pred {
                Some(pred) => pred.predict(&[&frame.color[0]])?.swap_remove(0),
                None => saved_preview(&self.run.val_preview_path(epoch, i), c.width, c.height)?,
            };
            let l = &sample.line;
            let path = self.dataset.kitti().image_path(&l.folder, l.frame, l.side);
            let rgb = data::Rgb8::load(&path)?;
            let id = format!("epoch {epoch}: {}", sample.line);
            let gt_map = g;
            let result = eval::evaluate_kitti_image(&id, &disp, gt_map, p)?;
            let factor = result.scale_factor(p.scaling);
            let depth = eval::kitti::scaled_depth(
                &disp,
                g.width,
                g.height,
                factor,
                (p.min_depth, p.max_depth),
            );
            let id = format!("{id} (AbsRel {:.3})", result.metrics.abs_rel);
            rows.push(Example::new(
                id,
                rgb8_to_image(&rgb)?,
                &depth,
                gt_map,
                (p.min_depth, p.max_depth),
            )?);
        }
        Ok(rows)
    }
}

/// A scaled disparity the trainer saved (`[height, width]` float32 `.npy`).
fn saved_preview(path: &Path, width: usize, height: usize) -> anyhow::Result<DepthMap> {
    let a = data::npy::read(path)?;
    if a.shape != [height, width] {
        bail!(
            "{}: shape {:?}, the run's images are {height} x {width}",
            path.display(),
            a.shape
        );
    }
    let v = a
        .into_f32()
        .with_context(|| format!("{}: not a numeric array", path.display()))?;
    Ok(DepthMap::new(
        &path.display().to_string(),
        width,
        height,
        v,
    )?)
}
