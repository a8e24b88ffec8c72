//! `baseboost train`: with no arguments, makes (or reuses) the synthetic dataset, trains
//! `configs/default.toml`, scores the synthetic test split and writes a run folder (weights,
//! config, metrics, loss curve, depth PNGs, results).

use std::path::{Path, PathBuf};

use anyhow::Context;
use burn::prelude::*;
use burn::tensor::TensorData;
use data::{Dataset, DatasetConfig, FrameId, FrameRequest};
use train::TrainConfig;
use train::config::DatasetKind;

use crate::backend::Backend;
use crate::run_setup::{DEFAULT_CONFIG, resolve_data, test_score};

/// Arguments of `train`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Training configuration (TOML); default: `configs/default.toml` (embedded).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Dataset root: the synthetic world's folder (made if missing) or a KITTI raw root.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Backend to train on.
    #[arg(long, value_enum, default_value_t = Backend::Flex)]
    pub backend: Backend,
    /// Run folder; default `runs/<config name>`. Never reused unless `--resume` names it.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in this folder from its latest checkpoint, with the configuration it
    /// was started with (its `config.toml`; `--config` is refused beside it).
    #[arg(long, conflicts_with_all = ["out", "config", "set", "data"])]
    pub resume: Option<PathBuf>,
    /// Override one configuration key, typed and checked like the file:
    /// `--set schedule.learning_rate=1e-4 --set run.seed=7` (repeatable; later ones win).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub set: Vec<train::Override>,
    /// Print the configuration this command would train (file, defaults and `--set` resolved)
    /// as TOML, and exit.
    #[arg(long, conflicts_with = "resume")]
    pub print_config: bool,
}

fn load_config(args: &Args) -> anyhow::Result<TrainConfig> {
    Ok(match &args.config {
        Some(path) => TrainConfig::load_with(path, &args.set)?,
        None => TrainConfig::from_toml_str_with(
            DEFAULT_CONFIG,
            Path::new("configs/default.toml"),
            &args.set,
        )?,
    })
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.print_config {
        print!("{}", load_config(&args)?.to_toml()?);
        return Ok(());
    }
    crate::progress::capture_run_log();
    // The invocation that finishes the run (a resumed run: the last resume).
    let provenance = crate::provenance::Provenance::now();
    let (config, run_dir, resume) = resolve_run(&args)?;
    let device = args.backend.autodiff_device()?;
    stop_on_signals();
    tracing::info!(config = %config.name, run = %run_dir.display(), backend = args.backend.name(), "training");
    let opts = train::TrainOptions {
        run_dir: run_dir.clone(),
        resume,
        device: device.clone(),
        start_from: None,
        stop_after_steps: None,
        stop_after_epochs: None,
        validate: true,
    };
    let started = std::time::Instant::now();
    let bar = crate::progress::TrainBar::default();
    let log_path = train::RunFolder::new(&run_dir).log_path();
    let mut attached = false;
    let summary = train::train(&config, &opts, &mut |p| {
        // The first report comes once the run folder exists.
        if !std::mem::replace(&mut attached, true)
            && let Err(e) = crate::progress::attach_run_log(&log_path)
        {
            tracing::warn!("{}: not kept: {e}", log_path.display());
        }
        bar.update(p)
    });
    bar.finish();
    let summary = summary?;
    let folder = train::RunFolder::new(&run_dir);
    let minutes = started.elapsed().as_secs_f64() / 60.0;
    let plain = device.clone().inner();
    let net = summary.networks.depth.valid();
    let rules = train::ScoreRules::for_run(&config, true);
    let score = test_score(&config, &net, &plain)?;
    if score.is_none() {
        tracing::info!("no data.test_split: the end-of-run test is skipped");
    }
    let warnings = collapse_warnings(&folder, score.as_ref())?;
    for w in &warnings {
        tracing::warn!("{w}");
    }
    let results = serde_json::json!({
        "config": config.name,
        "steps": summary.steps,
        "train_minutes": minutes,
        "test_split": config.data.test_split,
        "test_ground_truth": rules.gt.as_str(),
        "test": score,
        "collapsed": !warnings.is_empty(),
        "warnings": warnings,
        "provenance": provenance,
    });
    let results_path = folder.results_path();
    crate::output::write(
        &results_path,
        serde_json::to_string_pretty(&results)?.as_bytes(),
    )?;
    let shown = config
        .data
        .test_split
        .as_ref()
        .unwrap_or(&config.data.val_split);
    write_depth_pngs(&net, &config, shown, &folder.previews_dir(), &plain)?;
    println!(
        "run: {} ({} steps, {minutes:.1} min)",
        run_dir.display(),
        summary.steps
    );
    if let Some(score) = &score {
        print_test(&config, score, rules.gt.as_str());
    }
    Ok(())
}

/// The end-of-run test as a Markdown table: the network and the constant floor.
fn print_test(config: &TrainConfig, score: &train::SplitScore, gt: &str) {
    println!(
        "test split: {} images, {gt} ground truth, protocol: {}",
        score.images, score.protocol
    );
    println!("| prediction | AbsRel | SqRel | RMSE | RMSE log | δ<1.25 | δ<1.25² | δ<1.25³ |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, m) in [
        (config.name.as_str(), &score.model),
        ("constant (median-scaled)", &score.constant_floor),
    ] {
        println!(
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            m.abs_rel, m.sq_rel, m.rmse, m.rmse_log, m.a1, m.a2, m.a3
        );
    }
}

/// The configuration, run folder and whether it is a resume: a resumed run's own
/// `config.toml` (its synthetic dataset must still be there), or the file / embedded default
/// with `--set` and `--data` applied and the output folder checked.
fn resolve_run(args: &Args) -> anyhow::Result<(TrainConfig, PathBuf, bool)> {
    let (config, run_dir, resume) = match &args.resume {
        Some(run) => (
            train::RunFolder::new(run)
                .read_config()
                .with_context(|| format!("resuming {}", run.display()))?,
            run.clone(),
            true,
        ),
        None => {
            let mut config = load_config(args)?;
            resolve_data(&mut config, args.data.as_deref())?;
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("runs").join(&config.name));
            // The run folder is an output: never a link, never inside the data.
            crate::output::check_dir(&out, &[&config.data.root])?;
            (config, out, false)
        }
    };
    if resume && matches!(config.data.dataset, DatasetKind::Synthetic) {
        // The dataset must still be there, finished, in this format.
        let dir = config
            .data
            .root
            .parent()
            .map(Path::to_path_buf)
            .context("dataset root has no parent")?;
        data::read_manifest(&dir)?.with_context(|| {
            format!(
                "{}: the synthetic dataset of this run is gone (no manifest.json)",
                dir.display()
            )
        })?;
    }
    Ok((config, run_dir, resume))
}

/// Ctrl-C / SIGTERM: the first asks the loop to stop after its step and checkpoint
/// ([`train::interrupt`]); a second one ends the process at once (exit status 130).
fn stop_on_signals() {
    let installed = ctrlc::set_handler(|| {
        if train::interrupt::request_stop() {
            eprintln!("interrupted again: stopping now, without a checkpoint of this step");
            std::process::exit(130);
        }
        eprintln!(
            "interrupted: finishing this step and writing a checkpoint (Ctrl-C again to stop at once)"
        );
    });
    if let Err(e) = installed {
        tracing::warn!("Ctrl-C will end the run without a checkpoint: {e}");
    }
}

/// The run's collapse warnings: its validations' ([`train::metrics::RunLog::collapse_warning`])
/// and a test score at the constant floor.
fn collapse_warnings(
    folder: &train::RunFolder,
    test: Option<&train::SplitScore>,
) -> anyhow::Result<Vec<String>> {
    let log = train::metrics::RunLog::read(&folder.metrics_path())
        .with_context(|| format!("reading {}", folder.metrics_path().display()))?;
    let mut warnings: Vec<String> = log.collapse_warning().into_iter().collect();
    if let Some(t) = test.filter(|t| t.at_floor()) {
        warnings.push(format!(
            "collapsed: test AbsRel {:.3} is at the constant prediction's floor {:.3} \
             ({:.0}% of the test pixels at a depth limit)",
            t.model.abs_rel,
            t.constant_floor.abs_rel,
            100.0 * t.signals.depth_limit_share
        ));
    }
    Ok(warnings)
}

/// A few test images, each above its predicted disparity in magma (normalised per image as
/// `infer` does) and a colour-bar strip.
fn write_depth_pngs(
    net: &model::DepthModel,
    config: &TrainConfig,
    split: &Path,
    out: &Path,
    device: &Device,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (w, h) = (config.data.width, config.data.height);
    let dataset = Dataset::new(&config.data.root, split, DatasetConfig::eval(w, h))?;
    let request = FrameRequest {
        offsets: vec![0],
        stereo: false,
    };
    let n = dataset.len().min(4);
    for i in 0..n {
        let idx = i * dataset.len() / n;
        let sample = dataset.sample(idx, &request, 0)?;
        let img = &sample
            .frame(FrameId::Offset(0))
            .context("target frame")?
            .color[0];
        let x = Tensor::<4>::from_data(TensorData::new(img.data.clone(), [1, 3, h, w]), device);
        let disp: Vec<f32> = net
            .forward(x)
            .swap_remove(0)
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        // Disparity in magma as `infer` colours it (min .. 95th percentile per image), above a
        // strip of the colour bar (far, dark, on the left; near, bright, on the right).
        let disp = eval::DepthMap::new("disparity", w, h, disp)?;
        let coloured = eval::colormap::colorize(&disp);
        let bar_h = (h / 16).max(4);
        let bar = eval::colormap::magma_bar(w as u32, bar_h as u32);
        let mut canvas = image::RgbImage::new(w as u32, (2 * h + bar_h) as u32);
        for y in 0..h {
            for x in 0..w {
                let px = |c: usize| (img.data[c * h * w + y * w + x].clamp(0.0, 1.0) * 255.0) as u8;
                canvas.put_pixel(x as u32, y as u32, image::Rgb([px(0), px(1), px(2)]));
            }
        }
        image::imageops::replace(&mut canvas, &coloured, 0, h as i64);
        image::imageops::replace(&mut canvas, &bar, 0, 2 * h as i64);
        let path = out.join(format!(
            "{i:02}_{}.png",
            sample.line.to_string().replace(['/', ' '], "_")
        ));
        crate::output::write_with(&path, |tmp| {
            canvas
                .save_with_format(tmp, image::ImageFormat::Png)
                .with_context(|| format!("writing {}", path.display()))
        })?;
    }
    Ok(())
}
