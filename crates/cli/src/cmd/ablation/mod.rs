//! `baseboost ablation`: paired comparisons of Table 1 rows on the synthetic world.
//!
//! Runs this short and from scratch are chaotic (one reordering of float sums moved a run by 0.1
//! AbsRel), so rows are compared in pairs: for each seed one warm-up stage is trained with the
//! base configuration's method (BaseBoostDepth's warm-up in the default), and every chosen row
//! trains its boosting epochs as a new run started from that warm-up's last checkpoint
//! (networks, Adam state and position). The Monodepth2 rows continue from the same checkpoint
//! for the same number of steps with their own sources and all four scales. The table gives
//! mean ± standard deviation over seeds and, per row, the paired difference to the first
//! Monodepth2 row, which is what the seed-to-seed spread must be measured against.
//!
//! Layout of `--out`: `plan.json` (what was asked), `seed-<s>/warmup/`, `seed-<s>/row<r>-<name>/`
//! (each an ordinary run folder plus `result.json`), and `ablation.md`, `ablation.json`,
//! `ablation.png` and `ablation_paired.png`. `--resume` keeps every finished piece and resumes the interrupted one.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use burn::prelude::*;
use curriculum::SourcesName;
use serde::{Deserialize, Serialize};
use train::TrainConfig;
use train::config::DatasetKind;

use crate::backend::Backend;
use crate::depth_eval::SynsScenes;
use crate::predictor::{DepthPredictor, WeightsArgs};
use crate::run_setup::{DEFAULT_CONFIG, resolve_data, test_score};

mod probe;

/// Table 1's rows, each defined by its configuration file (method and stages at paper scale).
const ROWS: [(u8, &str, &str); 8] = [
    (
        1,
        "md2_skip1",
        include_str!("../../../../../configs/md2_skip1.toml"),
    ),
    (
        2,
        "md2_skip4",
        include_str!("../../../../../configs/md2_skip4.toml"),
    ),
    (
        3,
        "md2_wide4",
        include_str!("../../../../../configs/md2_wide4.toml"),
    ),
    (
        4,
        "bbd_c",
        include_str!("../../../../../configs/bbd_c.toml"),
    ),
    (
        5,
        "bbd_c_tri",
        include_str!("../../../../../configs/bbd_c_tri.toml"),
    ),
    (
        6,
        "bbd_c_tri_incr",
        include_str!("../../../../../configs/bbd_c_tri_incr.toml"),
    ),
    (
        7,
        "bbd_c_tri_partial",
        include_str!("../../../../../configs/bbd_c_tri_partial.toml"),
    ),
    (
        8,
        "bbd_full",
        include_str!("../../../../../configs/bbd_full.toml"),
    ),
];

/// Arguments of `ablation`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Base configuration: the world, networks and schedule every row shares, and the method of
    /// the shared warm-up (default: `configs/default.toml`, embedded). It must have a warm-up
    /// and a boosting stage.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The synthetic world's folder (made if missing; default: the configuration's).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Table 1 rows to compare (1-8); the first Monodepth2 row (1-3) is the paired reference.
    #[arg(long, value_delimiter = ',', default_value = "1,3,7,8")]
    pub rows: Vec<u8>,
    /// Seeds; each gets its own warm-up.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Warm-up epochs (default: the configuration's).
    #[arg(long)]
    pub warmup_epochs: Option<usize>,
    /// Boosting epochs (default: the configuration's). LR milestones keep their distance from
    /// the end of the warm-up.
    #[arg(long)]
    pub boosting_epochs: Option<usize>,
    /// Steps per epoch (at most a full pass over the training split).
    #[arg(long, default_value_t = 60)]
    pub steps_per_epoch: usize,
    /// Output folder: new or empty, unless `--resume`.
    #[arg(long, default_value = "runs/ablation")]
    pub out: PathBuf,
    /// Continue an interrupted ablation in `--out` (same flags): finished pieces are kept.
    #[arg(long)]
    pub resume: bool,
    /// Backend to train on.
    #[arg(long, value_enum, default_value_t = Backend::Flex)]
    pub backend: Backend,
    /// Instead of the ablation, the collapse probe: train the configuration as it is (its own
    /// schedule, no ablation remapping) from scratch for `--probe-steps` steps per seed, score
    /// the validation split and count the seeds that sit at the constant floor (a benchmark of
    /// the recipe, not a test; `probe.md` in `--out`).
    #[arg(long)]
    pub probe: bool,
    /// Steps of each probe run (default: one epoch of the configuration).
    #[arg(long, requires = "probe")]
    pub probe_steps: Option<usize>,
}

/// What an ablation was asked to do; `--resume` refuses a different one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Plan {
    base: String,
    rows: Vec<u8>,
    seeds: Vec<u64>,
    warmup_epochs: usize,
    epochs: usize,
    steps_per_epoch: usize,
}

/// The scores of one row for one seed (`result.json` of its run folder).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RowResult {
    row: u8,
    name: String,
    seed: u64,
    steps: usize,
    minutes: f64,
    test_images: usize,
    abs_rel: f64,
    sq_rel: f64,
    rmse: f64,
    a1: f64,
    /// The constant prediction's test AbsRel (median-scaled).
    #[serde(default)]
    floor_abs_rel: f64,
    /// Whether the test AbsRel sits at that floor (`train::at_floor`).
    #[serde(default)]
    collapsed: bool,
    syns_images: usize,
    syns_abs_rel: f64,
    edge_acc: f64,
    edge_comp: f64,
    f_score: Option<f64>,
}

/// The metrics of the table: (name, higher is better, value).
fn metrics(r: &RowResult) -> [(&'static str, bool, f64); 7] {
    [
        ("AbsRel", false, r.abs_rel),
        ("SqRel", false, r.sq_rel),
        ("RMSE", false, r.rmse),
        ("δ<1.25", true, r.a1),
        ("SYNS edge Acc", false, r.edge_acc),
        ("SYNS edge Comp", false, r.edge_comp),
        ("SYNS F-score", true, r.f_score.unwrap_or(f64::NAN)),
    ]
}

fn row_entry(row: u8) -> anyhow::Result<(u8, &'static str, &'static str)> {
    ROWS.iter()
        .find(|r| r.0 == row)
        .copied()
        .with_context(|| format!("--rows: Table 1 has rows 1-8 here, got {row}"))
}

fn is_monodepth2(sources: SourcesName) -> bool {
    !matches!(sources, SourcesName::Curriculum)
}

/// The base configuration at the ablation's schedule.
fn base_config(args: &Args) -> anyhow::Result<TrainConfig> {
    let mut c = match &args.config {
        Some(p) => TrainConfig::load(p)?,
        None => TrainConfig::from_toml_str(DEFAULT_CONFIG, Path::new("configs/default.toml"))?,
    };
    if !matches!(c.data.dataset, DatasetKind::Synthetic) {
        bail!("the ablation runs on the synthetic world (data.dataset = \"synthetic\")");
    }
    let s = &mut c.schedule;
    if s.start_epoch != 0 || s.warmup_epochs == 0 || s.warmup_epochs >= s.epochs {
        bail!(
            "the base configuration needs a warm-up and a boosting stage from epoch 0 \
             (start_epoch {}, warmup_epochs {}, epochs {})",
            s.start_epoch,
            s.warmup_epochs,
            s.epochs
        );
    }
    let warmup = args.warmup_epochs.unwrap_or(s.warmup_epochs);
    let boosting = args.boosting_epochs.unwrap_or(s.epochs - s.warmup_epochs);
    if warmup == 0 || boosting == 0 {
        bail!("--warmup-epochs and --boosting-epochs must be at least 1");
    }
    if args.steps_per_epoch == 0 {
        bail!("--steps-per-epoch must be at least 1");
    }
    // Milestones keep their place relative to the end of the warm-up.
    let old_warmup = s.warmup_epochs;
    s.lr_milestones = s
        .lr_milestones
        .iter()
        .filter_map(|&m| (m + warmup).checked_sub(old_warmup))
        .filter(|&m| m > 0 && m <= warmup + boosting)
        .collect();
    s.warmup_epochs = warmup;
    s.epochs = warmup + boosting;
    s.max_steps_per_epoch = Some(args.steps_per_epoch);
    // Each piece validates once, at the end; per-epoch validation would only cost time.
    c.validate()?;
    Ok(c)
}

/// Row `row`'s configuration for `seed`: the base with the row's method; the Monodepth2 rows
/// keep one stage (all scales) to the end.
fn row_config(base: &TrainConfig, row: u8, seed: u64) -> anyhow::Result<TrainConfig> {
    let (_, file, text) = row_entry(row)?;
    let paper = TrainConfig::from_toml_str(text, Path::new(&format!("configs/{file}.toml")))?;
    let mut c = base.clone();
    c.name = format!("row{row}-{file}-seed{seed}");
    c.method = paper.method.clone();
    c.run.seed = seed;
    if is_monodepth2(paper.method.sources) {
        c.schedule.warmup_epochs = c.schedule.epochs;
        c.schedule.boosting_scales = c.schedule.scales.clone();
    }
    c.validate()?;
    Ok(c)
}

fn warmup_config(base: &TrainConfig, seed: u64) -> TrainConfig {
    let mut c = base.clone();
    c.name = format!("warmup-seed{seed}");
    c.run.seed = seed;
    c
}

/// The checkpoint a finished warm-up leaves: the end of its last epoch.
fn warmup_checkpoint(dir: &Path, warmup_epochs: usize) -> PathBuf {
    train::RunFolder::new(dir)
        .checkpoints()
        .end_of_epoch(warmup_epochs - 1)
}

fn train_piece(
    config: &TrainConfig,
    run_dir: &Path,
    start_from: Option<PathBuf>,
    stop_after_epochs: Option<usize>,
    args: &Args,
) -> anyhow::Result<train::TrainSummary> {
    let resume = train::RunFolder::new(run_dir).holds_run();
    let opts = train::TrainOptions {
        run_dir: run_dir.to_path_buf(),
        resume,
        device: args.backend.autodiff_device()?,
        start_from: if resume { None } else { start_from },
        stop_after_steps: None,
        stop_after_epochs,
        validate: false,
    };
    tracing::info!(run = %run_dir.display(), resume, "training");
    let bar = crate::progress::TrainBar::default();
    let summary = train::train(config, &opts, &mut |p| bar.update(p));
    bar.finish();
    Ok(summary?)
}

/// Trains (or resumes) and scores one row for one seed.
fn run_row(
    config: &TrainConfig,
    row: u8,
    dir: &Path,
    warmup: &Path,
    syns: &SynsScenes,
    args: &Args,
) -> anyhow::Result<RowResult> {
    let result_path = dir.join("result.json");
    if result_path.exists() {
        let text = std::fs::read_to_string(&result_path)
            .with_context(|| format!("reading {}", result_path.display()))?;
        return serde_json::from_str(&text)
            .with_context(|| format!("{}: not a row result", result_path.display()));
    }
    let started = std::time::Instant::now();
    let summary = train_piece(config, dir, Some(warmup.to_path_buf()), None, args)?;
    let minutes = started.elapsed().as_secs_f64() / 60.0;
    let plain = args.backend.device()?;
    let test = test_score(config, &summary.networks.depth.valid(), &plain)?
        .context("the synthetic world has a test split")?;
    let pred = DepthPredictor::load(&WeightsArgs {
        weights: dir.to_path_buf(),
        height: None,
        width: None,
        base_width: None,
        backend: args.backend,
    })?;
    let (syns_report, _) = syns.score(&pred, &eval::SynsProtocol::default(), 0)?;
    let m = &test.model;
    let s = &syns_report.mean;
    let result = RowResult {
        row,
        name: row_entry(row)?.1.to_string(),
        seed: config.run.seed,
        steps: summary.steps,
        minutes,
        test_images: test.images,
        abs_rel: m.abs_rel,
        sq_rel: m.sq_rel,
        rmse: m.rmse,
        a1: m.a1,
        floor_abs_rel: test.constant_floor.abs_rel,
        collapsed: test.at_floor(),
        syns_images: syns_report.images.len(),
        syns_abs_rel: s.abs_rel,
        edge_acc: s.edge_acc,
        edge_comp: s.edge_comp,
        f_score: s.f_score,
    };
    crate::output::write(
        &result_path,
        serde_json::to_string_pretty(&result)?.as_bytes(),
    )?;
    Ok(result)
}

/// Checks `--out` before any work: a new ablation (or probe) needs a new or empty folder,
/// `--resume` the same plan.
fn open_out<P>(args: &Args, plan: &P) -> anyhow::Result<()>
where
    P: Serialize + serde::de::DeserializeOwned + PartialEq,
{
    let plan_path = args.out.join("plan.json");
    if args.resume {
        let text = std::fs::read_to_string(&plan_path).with_context(|| {
            format!(
                "--resume: {} (is this an ablation folder?)",
                plan_path.display()
            )
        })?;
        let saved: P = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a plan of this kind", plan_path.display()))?;
        if &saved != plan {
            bail!(
                "{}: the ablation was started with other rows, seeds, schedule or base \
                 configuration; resume it with the same flags",
                plan_path.display()
            );
        }
        return Ok(());
    }
    crate::output::check_dir(&args.out, &[])?;
    if args.out.exists()
        && std::fs::read_dir(&args.out)
            .with_context(|| format!("reading {}", args.out.display()))?
            .next()
            .is_some()
    {
        bail!(
            "{}: the folder is not empty; choose a new --out, or --resume an ablation there",
            args.out.display()
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    crate::output::write(&plan_path, serde_json::to_string_pretty(plan)?.as_bytes())
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.probe {
        return probe::run(&args);
    }
    if args.rows.is_empty() || args.seeds.is_empty() {
        bail!("--rows and --seeds each need at least one value");
    }
    let mut rows = args.rows.clone();
    rows.dedup();
    let configs = {
        let mut base = base_config(&args)?;
        let world = resolve_data(&mut base, args.data.as_deref())?
            .context("the synthetic world was not made")?;
        (base, world)
    };
    let (base, (world_dir, manifest)) = configs;
    for &r in &rows {
        row_entry(r)?;
    }
    let reference = rows
        .iter()
        .copied()
        .find(|&r| row_config(&base, r, 0).is_ok_and(|c| is_monodepth2(c.method.sources)));
    let plan = Plan {
        base: base.to_toml()?,
        rows: rows.clone(),
        seeds: args.seeds.clone(),
        warmup_epochs: base.schedule.warmup_epochs,
        epochs: base.schedule.epochs,
        steps_per_epoch: args.steps_per_epoch,
    };
    open_out(&args, &plan)?;
    let syns = SynsScenes::open(&world_dir.join(&manifest.syns_bbd_root), None)?;
    let mut results = Vec::new();
    for &seed in &args.seeds {
        let seed_dir = args.out.join(format!("seed-{seed}"));
        let warm_dir = seed_dir.join("warmup");
        let w = base.schedule.warmup_epochs;
        let ckpt = warmup_checkpoint(&warm_dir, w);
        let row_dir = |row: u8| -> anyhow::Result<PathBuf> {
            Ok(seed_dir.join(format!("row{row}-{}", row_entry(row)?.1)))
        };
        // A seed whose rows all have their results needs no warm-up, even if its checkpoints
        // were deleted since (they are the bulk of an ablation's disk).
        let mut finished = true;
        for &row in &rows {
            finished &= row_dir(row)?.join("result.json").exists();
        }
        if !finished && !ckpt.join("state.json").exists() {
            train_piece(&warmup_config(&base, seed), &warm_dir, None, Some(w), &args)?;
        }
        for &row in &rows {
            let config = row_config(&base, row, seed)?;
            let dir = row_dir(row)?;
            let r = run_row(&config, row, &dir, &ckpt, &syns, &args)?;
            tracing::info!(row, seed, abs_rel = r.abs_rel, a1 = r.a1, "row done");
            results.push(r);
        }
    }
    let table = Table::new(&rows, &results, reference);
    let md = table.markdown(&plan);
    println!("{md}");
    let out = &args.out;
    crate::output::write(&out.join("ablation.md"), md.as_bytes())?;
    crate::output::write(
        &out.join("ablation.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "plan": plan,
            "reference_row": reference,
            "summary": table.rows,
            "results": results,
        }))?
        .as_bytes(),
    )?;
    table.plot(&results, out)?;
    Ok(())
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom (1-30; the normal's beyond).
fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    T.get(df.wrapping_sub(1)).copied().unwrap_or(1.960)
}

/// The paired t interval of 95% of the mean of `d`: `mean ± t(n−1) · std / √n` (none below two
/// values).
fn ci95(d: &[f64]) -> Option<(f64, f64)> {
    if d.len() < 2 {
        return None;
    }
    let (mean, std) = mean_std(d);
    let half = t975(d.len() - 1) * std / (d.len() as f64).sqrt();
    Some((mean - half, mean + half))
}

/// Mean and sample standard deviation (NaN below two values).
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, if v.len() > 1 { var.sqrt() } else { f64::NAN })
}

/// One row of the summary: per metric the mean ± std over seeds and the paired difference to
/// the reference row (mean ± std of the per-seed differences).
#[derive(Debug, Clone, Serialize)]
struct SummaryRow {
    row: u8,
    name: String,
    seeds: usize,
    /// Seeds whose test AbsRel sat at the constant floor.
    collapsed: usize,
    metrics: Vec<SummaryMetric>,
}

#[derive(Debug, Clone, Serialize)]
struct SummaryMetric {
    metric: &'static str,
    higher_is_better: bool,
    mean: f64,
    std: f64,
    paired_diff_mean: Option<f64>,
    paired_diff_std: Option<f64>,
    /// The paired t interval of 95% of the mean difference.
    paired_diff_ci95: Option<(f64, f64)>,
}

struct Table {
    rows: Vec<SummaryRow>,
    reference: Option<u8>,
}

impl Table {
    fn new(rows: &[u8], results: &[RowResult], reference: Option<u8>) -> Self {
        let of = |row: u8| -> Vec<&RowResult> { results.iter().filter(|r| r.row == row).collect() };
        let summary = rows
            .iter()
            .map(|&row| {
                let mine = of(row);
                let reference_results = reference.map(of);
                let names = metrics(mine[0]);
                let metrics = (0..names.len())
                    .map(|i| {
                        let vals: Vec<f64> = mine.iter().map(|r| metrics(r)[i].2).collect();
                        let (mean, std) = mean_std(&vals);
                        let diffs: Option<Vec<f64>> = reference_results.as_ref().map(|refs| {
                            mine.iter()
                                .filter_map(|r| {
                                    refs.iter()
                                        .find(|q| q.seed == r.seed)
                                        .map(|q| metrics(r)[i].2 - metrics(q)[i].2)
                                })
                                .collect()
                        });
                        let diffs = diffs.filter(|d| !d.is_empty());
                        let paired = diffs.as_ref().map(|d| mean_std(d));
                        SummaryMetric {
                            metric: names[i].0,
                            higher_is_better: names[i].1,
                            mean,
                            std,
                            paired_diff_mean: paired.map(|p| p.0),
                            paired_diff_std: paired.map(|p| p.1),
                            paired_diff_ci95: diffs.as_ref().and_then(|d| ci95(d)),
                        }
                    })
                    .collect();
                SummaryRow {
                    row,
                    name: mine[0].name.clone(),
                    seeds: mine.len(),
                    collapsed: mine.iter().filter(|r| r.collapsed).count(),
                    metrics,
                }
            })
            .collect();
        Self {
            rows: summary,
            reference,
        }
    }

    fn markdown(&self, plan: &Plan) -> String {
        let mut s = format!(
            "Paired ablation on the synthetic world: seeds {:?}; {} warm-up + {} boosting epochs of \
             {} steps; every row started from its seed's warm-up checkpoint. Mean ± std over \
             seeds (test split: AbsRel..δ<1.25, median-scaled; SYNS scenes: edges and F-score).\n\n",
            plan.seeds,
            plan.warmup_epochs,
            plan.epochs - plan.warmup_epochs,
            plan.steps_per_epoch
        );
        let names: Vec<&str> = self.rows[0].metrics.iter().map(|m| m.metric).collect();
        s += &format!("| row | method | collapsed | {} |\n", names.join(" | "));
        s += &format!("|---|---|---|{}\n", "---|".repeat(names.len()));
        let pm = |m: f64, d: f64| {
            if d.is_nan() {
                format!("{m:.4}")
            } else {
                format!("{m:.4} ± {d:.4}")
            }
        };
        for r in &self.rows {
            let cells: Vec<String> = r.metrics.iter().map(|m| pm(m.mean, m.std)).collect();
            s += &format!(
                "| {} | {} | {} of {} | {} |\n",
                r.row,
                r.name,
                r.collapsed,
                r.seeds,
                cells.join(" | ")
            );
        }
        if let Some(reference) = self.reference {
            s += &format!(
                "\nPaired difference to row {reference} (row minus row {reference}, per seed; \
                 mean ± std of the differences and the paired t interval of 95% of their mean; \
                 negative is better for all but δ and F-score; an interval that excludes 0 is a \
                 difference this many seeds can resolve):\n\n"
            );
            s += &format!("| row | {} |\n", names.join(" | "));
            s += &format!("|---|{}\n", "---|".repeat(names.len()));
            for r in self.rows.iter().filter(|r| r.row != reference) {
                let cells: Vec<String> = r
                    .metrics
                    .iter()
                    .map(
                        |m| match (m.paired_diff_mean, m.paired_diff_std, m.paired_diff_ci95) {
                            (Some(a), Some(b), Some((lo, hi))) => {
                                format!("{a:+.4} ± {b:.4} [{lo:+.4}, {hi:+.4}]")
                            }
                            (Some(a), _, _) => format!("{a:+.4}"),
                            _ => "–".into(),
                        },
                    )
                    .collect();
                s += &format!("| {} | {} |\n", r.row, cells.join(" | "));
            }
        }
        s
    }

    /// Bar charts of the test AbsRel: per row (mean, ± std whiskers, one dot per seed) in
    /// `ablation.png`, and each row's paired difference to the reference row in
    /// `ablation_paired.png`.
    fn plot(&self, results: &[RowResult], out: &Path) -> anyhow::Result<()> {
        let seeds_of = |row: u8| results.iter().filter(move |q| q.row == row);
        let bars: Vec<eval::chart::Bar> = self
            .rows
            .iter()
            .map(|r| eval::chart::Bar {
                label: format!("{} {}", r.row, r.name),
                value: r.metrics[0].mean,
                error: r.metrics[0].std,
                points: seeds_of(r.row).map(|q| q.abs_rel).collect(),
            })
            .collect();
        write_chart(
            &out.join("ablation.png"),
            "Test AbsRel per row (dots: seeds)",
            "AbsRel, mean ± std (lower is better)",
            &bars,
        )?;
        let Some(reference) = self.reference else {
            return Ok(());
        };
        let base: Vec<&RowResult> = seeds_of(reference).collect();
        let paired: Vec<eval::chart::Bar> = self
            .rows
            .iter()
            .filter(|r| r.row != reference)
            .map(|r| eval::chart::Bar {
                label: format!("{} {}", r.row, r.name),
                value: r.metrics[0].paired_diff_mean.unwrap_or(f64::NAN),
                error: r.metrics[0].paired_diff_std.unwrap_or(f64::NAN),
                points: seeds_of(r.row)
                    .filter_map(|q| {
                        let b = base.iter().find(|b| b.seed == q.seed)?;
                        Some(q.abs_rel - b.abs_rel)
                    })
                    .collect(),
            })
            .collect();
        write_chart(
            &out.join("ablation_paired.png"),
            &format!("Test AbsRel minus row {reference}'s, per seed (dots)"),
            "paired difference, mean ± std (below 0: better)",
            &paired,
        )
    }
}

fn write_chart(
    path: &Path,
    title: &str,
    y_label: &str,
    bars: &[eval::chart::Bar],
) -> anyhow::Result<()> {
    let raster = eval::chart::BarChart {
        title,
        y_label,
        bars,
        size: (640.max(160 + 170 * bars.len() as u32), 480),
    }
    .render()?;
    crate::output::write_with(path, |tmp| {
        image::RgbImage::from_raw(raster.width, raster.height, raster.rgb)
            .context("chart buffer has the wrong size")?
            .save_with_format(tmp, image::ImageFormat::Png)
            .with_context(|| format!("writing {}", tmp.display()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paired_interval_is_students_t_of_the_differences() {
        // mean 3, std √2.5, t(4) = 2.776: 3 ± 2.776 · 1.5811 / √5.
        let (lo, hi) = ci95(&[1.0, 2.0, 3.0, 4.0, 5.0]).expect("five values");
        let half = 2.776 * 2.5f64.sqrt() / 5f64.sqrt();
        assert!((lo - (3.0 - half)).abs() < 1e-12 && (hi - (3.0 + half)).abs() < 1e-12);
        assert_eq!(ci95(&[1.0]), None);
        assert_eq!((t975(1), t975(30), t975(31)), (12.706, 2.042, 1.960));
    }
}
