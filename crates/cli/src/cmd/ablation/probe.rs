//! `baseboost ablation --probe`: does a training recipe collapse? Each seed trains the
//! configuration from scratch, as its own schedule says, for a fixed number of steps; the
//! validation split is then scored and a seed whose AbsRel sits at the constant prediction's
//! floor (`train::at_floor`) counts as collapsed. The table gives, per seed, the validation
//! AbsRel against the floor and the collapse signals (`train::collapse`), and the count.
//!
//! Layout of `--out`: `plan.json`, `seed-<s>/` (an ordinary run folder plus `probe.json`),
//! `probe.md` and `probe.json`. `--resume` keeps every finished seed.

use std::path::Path;

use anyhow::{Context as _, bail};
use burn::module::Module as _;
use serde::{Deserialize, Serialize};
use train::TrainConfig;

use super::Args;
use crate::run_setup::{DEFAULT_CONFIG, resolve_data};

/// What a probe was asked to do; `--resume` refuses a different one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ProbePlan {
    probe: bool,
    config: String,
    seeds: Vec<u64>,
    steps: usize,
}

/// One seed's outcome (`probe.json` of its run folder).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct SeedResult {
    seed: u64,
    steps: usize,
    minutes: f64,
    val_images: usize,
    val_abs_rel: f64,
    floor_abs_rel: f64,
    val_a1: f64,
    /// Validation predictions' pixels at a depth limit.
    depth_limit_share: f64,
    /// Validation predictions' disparity spread.
    disp_spread: f64,
    /// Mean automask share of the last 10 steps.
    automask_share: f64,
    collapsed: bool,
}

fn load(args: &Args) -> anyhow::Result<TrainConfig> {
    Ok(match &args.config {
        Some(p) => TrainConfig::load(p)?,
        None => TrainConfig::from_toml_str(DEFAULT_CONFIG, Path::new("configs/default.toml"))?,
    })
}

/// Trains (or resumes) one seed for `steps` steps and scores it.
fn probe_seed(
    base: &TrainConfig,
    seed: u64,
    steps: usize,
    args: &Args,
) -> anyhow::Result<SeedResult> {
    let dir = args.out.join(format!("seed-{seed}"));
    let result_path = dir.join("probe.json");
    if result_path.exists() {
        let text = std::fs::read_to_string(&result_path)
            .with_context(|| format!("reading {}", result_path.display()))?;
        return serde_json::from_str(&text)
            .with_context(|| format!("{}: not a probe result", result_path.display()));
    }
    let mut config = base.clone();
    config.name = format!("probe-seed{seed}");
    config.run.seed = seed;
    let resume = train::RunFolder::new(&dir).holds_run();
    let opts = train::TrainOptions {
        run_dir: dir.clone(),
        resume,
        device: args.backend.autodiff_device()?,
        start_from: None,
        stop_after_steps: Some(steps),
        stop_after_epochs: None,
        validate: false,
    };
    tracing::info!(seed, steps, run = %dir.display(), resume, "probe");
    let started = std::time::Instant::now();
    let bar = crate::progress::TrainBar::default();
    let summary = train::train(&config, &opts, &mut |p| bar.update(p));
    bar.finish();
    let summary = summary?;
    let minutes = started.elapsed().as_secs_f64() / 60.0;
    let c = &config;
    let score = train::score_split(
        &summary.networks.depth.valid(),
        &train::Scoring::validation(c),
        &args.backend.device()?,
    )?;
    let log = train::metrics::RunLog::read(&train::RunFolder::new(&dir).metrics_path())?;
    let last: Vec<f64> = log
        .steps
        .iter()
        .rev()
        .take(10)
        .map(|s| f64::from(s.automask_share))
        .collect();
    let result = SeedResult {
        seed,
        steps: summary.steps,
        minutes,
        val_images: score.images,
        val_abs_rel: score.model.abs_rel,
        floor_abs_rel: score.constant_floor.abs_rel,
        val_a1: score.model.a1,
        depth_limit_share: score.signals.depth_limit_share,
        disp_spread: score.signals.disp_spread,
        automask_share: last.iter().sum::<f64>() / last.len().max(1) as f64,
        collapsed: score.at_floor(),
    };
    crate::output::write(
        &result_path,
        serde_json::to_string_pretty(&result)?.as_bytes(),
    )?;
    Ok(result)
}

/// The probe's table in Markdown.
fn markdown(config: &TrainConfig, steps: usize, results: &[SeedResult]) -> String {
    let collapsed = results.iter().filter(|r| r.collapsed).count();
    let s = &config.schedule;
    let mut md = format!(
        "Collapse probe of `{}`: {} steps from scratch per seed (width {}, {}x{}, batch {}, \
         learning rate {:e}, ramp {} steps); validation split, median scaling. A seed is collapsed \
         when its validation AbsRel is within 1% of the constant prediction's (or worse).\n\n\
         **Collapsed: {collapsed} of {} seeds.**\n\n",
        config.name,
        steps,
        config.model.base_width,
        config.data.width,
        config.data.height,
        config.run.batch_size,
        s.learning_rate,
        s.lr_ramp_steps,
        results.len()
    );
    md += "| seed | val AbsRel | floor | δ<1.25 | pixels at a depth limit | disp spread | automask (last 10 steps) | collapsed | minutes |\n";
    md += "|---|---|---|---|---|---|---|---|---|\n";
    for r in results {
        md += &format!(
            "| {} | {:.3} | {:.3} | {:.3} | {:.1}% | {:.3} | {:.1}% | {} | {:.1} |\n",
            r.seed,
            r.val_abs_rel,
            r.floor_abs_rel,
            r.val_a1,
            100.0 * r.depth_limit_share,
            r.disp_spread,
            100.0 * r.automask_share,
            if r.collapsed { "yes" } else { "no" },
            r.minutes
        );
    }
    md
}

/// Runs the probe (see the module docs).
pub(super) fn run(args: &Args) -> anyhow::Result<()> {
    if args.seeds.is_empty() {
        bail!("--seeds needs at least one value");
    }
    let mut config = load(args)?;
    resolve_data(&mut config, args.data.as_deref())?;
    config.validate()?;
    let steps_per_epoch = {
        let lines = data::split::read_split(&config.data.train_split)?.len();
        let full = lines / config.run.batch_size;
        config
            .schedule
            .max_steps_per_epoch
            .map_or(full, |m| m.min(full))
    };
    let total = steps_per_epoch * (config.schedule.epochs - config.schedule.start_epoch);
    let steps = args.probe_steps.unwrap_or(steps_per_epoch);
    if steps == 0 || steps > total {
        bail!("--probe-steps must be in 1..={total} (the configuration's steps), got {steps}");
    }
    let plan = ProbePlan {
        probe: true,
        config: config.to_toml()?,
        seeds: args.seeds.clone(),
        steps,
    };
    super::open_out(args, &plan)?;
    let mut results = Vec::with_capacity(args.seeds.len());
    for &seed in &args.seeds {
        let r = probe_seed(&config, seed, steps, args)?;
        tracing::info!(
            seed,
            val_abs_rel = r.val_abs_rel,
            floor = r.floor_abs_rel,
            collapsed = r.collapsed,
            "probe seed done"
        );
        results.push(r);
    }
    let md = markdown(&config, steps, &results);
    println!("{md}");
    crate::output::write(&args.out.join("probe.md"), md.as_bytes())?;
    crate::output::write(
        &args.out.join("probe.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "plan": plan,
            "collapsed": results.iter().filter(|r| r.collapsed).count(),
            "results": results,
        }))?
        .as_bytes(),
    )
}
