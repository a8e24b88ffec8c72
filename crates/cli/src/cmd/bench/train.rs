//! `baseboost bench train`: the time of one training step (data already prefetched, forward of
//! depth and pose networks, the loss, backward, Adam) as the trainer itself records it in
//! `metrics.jsonl`. Each case runs the real trainer on the synthetic world for a few steps.
//!
//! Cases: the Monodepth2 monocular step (frames −1, +1; four scales) at 192x640 and 96x320, at
//! each `--batch` (default 1 and 4), beside Monodepth2's own trainer step in PyTorch, and a
//! BaseBoost boosting step with `k = 7` (tri-minimisation over ±7, ±6, ±5, error-induced
//! reconstructions, partial incremental pose; scale 0) at 192x640, and the same step with
//! default.toml's method at its image size and batch (what the default run's boosting epochs pay),
//! beside default.toml's warm-up step at its largest offset (k = 2), and their ratio. For the
//! boosting and warm-up cases the split's baselines are set to 0.01 units so the curriculum
//! reaches the stage's largest offset; only steps whose samples all got it are timed.
//!
//! The trainer is stepped by hand so that each of our steps follows one of PyTorch's on the same
//! shapes (the reference script keeps its trainer between steps): both meet the machine in the
//! same state, which drifts by tens of percent within minutes.
//!
//! Memory: each side's resident size before a case and its peak over the case's steps (Linux
//! `/proc/self`, [`super::memory`]), each process measuring itself.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use curriculum::SourcesName;
use train::TrainConfig;

use super::reference::{self, Paired, Reference, Sample};
use super::{Args, layers, memory, variants};
use crate::backend::Backend;
use crate::run_setup::{DEFAULT_CONFIG, resolve_data};

/// Image sizes of the Monodepth2 cases (H, W).
const MD2_SIZES: [(usize, usize); 2] = [(192, 640), (96, 320)];
/// Baseline written into the k = 7 case's split (pose-net units; small enough for τ's minimum).
const TINY_BASELINE: f64 = 0.01;
/// Offset of the boosting case.
const BOOST_K: usize = 7;
/// Largest offset of the warm-up stage (τ ≤ 0.5).
const WARMUP_K: usize = 2;

struct Case {
    name: String,
    config: TrainConfig,
    only_k: Option<usize>,
    /// The reference script's case, where PyTorch has the same step.
    reference: Option<String>,
    /// FLOPs of the step's convolutions (forward + backward), where counted.
    conv_flops: Option<f64>,
    /// Which stage of default.toml's run the case is, for the boosting / warm-up ratio.
    default_stage: Option<Stage>,
}

/// A stage of default.toml's run.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Stage {
    WarmUp,
    Boosting,
}

fn base_config(
    h: usize,
    w: usize,
    batch: usize,
    data: Option<&Path>,
) -> anyhow::Result<TrainConfig> {
    let mut c = TrainConfig::from_toml_str(DEFAULT_CONFIG, Path::new("configs/default.toml"))?;
    resolve_data(&mut c, data)?;
    c.data.height = h;
    c.data.width = w;
    c.run.batch_size = batch;
    // The real networks (the default run trains a narrower ResNet).
    c.model.base_width = 64;
    c.run.checkpoint_every_steps = None;
    c.schedule.max_steps_per_epoch = None;
    Ok(c)
}

fn md2_mono(h: usize, w: usize, batch: usize, data: Option<&Path>) -> anyhow::Result<TrainConfig> {
    let mut c = base_config(h, w, batch, data)?;
    c.name = format!("bench-md2-mono-b{batch}-{h}x{w}");
    let m = &mut c.method;
    m.sources = SourcesName::Md2Skip1;
    m.stereo = false;
    m.trimin = false;
    m.incremental = false;
    m.partial_incremental = false;
    m.error_induced = false;
    c.schedule.epochs = 1;
    c.schedule.warmup_epochs = 1;
    Ok(c)
}

/// default.toml's warm-up step at `batch x 3 x h x w` at its largest offset, `k = 2` (the
/// same tiny baselines as [`boosting`]): what its later warm-up epochs pay.
fn warm_up(
    h: usize,
    w: usize,
    batch: usize,
    data: Option<&Path>,
    scratch: &Path,
) -> anyhow::Result<TrainConfig> {
    let mut c = boosting(h, w, batch, false, data, scratch)?;
    c.name = format!("bench-bbd-warmup-k{WARMUP_K}-b{batch}-{h}x{w}");
    let d = TrainConfig::from_toml_str(DEFAULT_CONFIG, Path::new("configs/default.toml"))?;
    c.method.error_induced = d.method.error_induced && d.method.error_induced_in_warmup;
    c.schedule.warmup_epochs = 1;
    Ok(c)
}

/// The boosting step at `batch x 3 x h x w`; `full` adds the error-induced reconstructions that
/// default.toml leaves off.
fn boosting(
    h: usize,
    w: usize,
    batch: usize,
    full: bool,
    data: Option<&Path>,
    scratch: &Path,
) -> anyhow::Result<TrainConfig> {
    let mut c = base_config(h, w, batch, data)?;
    c.name = format!("bench-bbd-boost-k{BOOST_K}-b{batch}-{h}x{w}-{full}");
    c.method.error_induced = full;
    c.method.random_cap = false;
    c.schedule.epochs = 1;
    c.schedule.warmup_epochs = 0;
    let src = &c.data.train_split;
    let mut lines = data::split::read_split(src)?;
    for l in &mut lines {
        l.baseline = Some(TINY_BASELINE);
    }
    let split = scratch.join("train_files_tiny_baselines.txt");
    data::split::write_split(&split, &lines)?;
    c.data.train_split = split;
    Ok(c)
}

/// The phases of `metrics.jsonl`'s `phase_ms`, in the order a step runs them.
const PHASES: [&str; 7] = train::metrics::PhaseTimes::NAMES;

/// Step time (ms) and the time of each of [`PHASES`] of the steps that pass `only_k`, after the
/// first `warmup` steps.
fn step_times(
    metrics: &Path,
    warmup: usize,
    only_k: Option<usize>,
) -> anyhow::Result<Vec<(f64, [f64; PHASES.len()])>> {
    let log = train::metrics::RunLog::read(metrics)
        .with_context(|| format!("reading {}", metrics.display()))?;
    let mut out = Vec::new();
    for r in log.steps.iter().filter(|r| r.step > warmup) {
        if let Some(k) = only_k {
            let samples: usize = r.k_histogram.iter().sum();
            if r.k_histogram.get(k) != Some(&samples) {
                continue;
            }
        }
        out.push((r.step_ms, r.phase_ms.values()));
    }
    Ok(out)
}

/// Trains `steps` steps of `case`, each right after one step of the case's PyTorch reference
/// (when it has one and the reference runs); returns the reference's steps in order. With
/// `record_after`, the kernels' times are recorded from that step on.
fn alternate(
    case: &Case,
    opts: &train::TrainOptions,
    steps: usize,
    record_after: Option<usize>,
    reference: &mut Reference,
) -> anyhow::Result<Vec<Sample>> {
    let mut trainer = train::Trainer::new(&case.config, opts)
        .with_context(|| format!("bench case {}", case.name))?;
    let mut pytorch = Vec::new();
    for i in 0..steps {
        if Some(i) == record_after {
            kernels::op_clock::set_recording(true);
        }
        if let Some(r) = &case.reference {
            pytorch.extend(reference.run(r, 1)?.into_iter().flatten());
        }
        if trainer
            .step()
            .with_context(|| format!("bench case {}", case.name))?
            .is_none()
        {
            bail!("{}: the epoch ended before {steps} steps", case.name);
        }
    }
    kernels::op_clock::set_recording(false);
    // Ends the run's log, so that every step is in `metrics.jsonl`.
    drop(trainer.into_summary());
    Ok(pytorch)
}

/// FLOPs of the convolutions of one Monodepth2 mono step at input sides 192x640 divided by `div`
/// and batch `batch`: the depth network on the target and the pose network on two frame pairs,
/// each forward + backward (three products of the forward's size, as `bench layers` counts).
fn md2_step_conv_flops(div: usize, batch: usize) -> f64 {
    3.0 * batch as f64 * (layers::depth_conv_flops(div) + 2.0 * layers::pose_conv_flops(div))
}

/// The cases to time: the Monodepth2 steps at each size and batch, then the two boosting
/// steps; only those whose name holds `--only`, when given.
fn cases(args: &Args, scratch: &Path) -> anyhow::Result<Vec<Case>> {
    let data = args.data.as_deref();
    let mut cases = Vec::new();
    for (h, w) in MD2_SIZES {
        for &batch in &args.batches {
            cases.push(Case {
                name: format!("MD2 mono step, {batch}x3x{h}x{w}"),
                config: md2_mono(h, w, batch, data)?,
                only_k: None,
                reference: Some(format!("md2_train_b{batch}_{h}x{w}")),
                conv_flops: Some(md2_step_conv_flops(640 / w, batch)),
                default_stage: None,
            });
        }
    }
    cases.push(Case {
        name: format!("BBD boosting step k={BOOST_K} (tri-min + error-induced), 1x3x192x640"),
        config: boosting(192, 640, 1, true, data, scratch)?,
        only_k: Some(BOOST_K),
        reference: None,
        conv_flops: None,
        default_stage: None,
    });
    // What the default run's warm-up and boosting epochs pay per step.
    let d = TrainConfig::from_toml_str(DEFAULT_CONFIG, Path::new("configs/default.toml"))?;
    let (h, w, b) = (d.data.height, d.data.width, d.run.batch_size);
    cases.push(Case {
        name: format!("BBD warm-up step k={WARMUP_K} (default.toml's method), {b}x3x{h}x{w}"),
        config: warm_up(h, w, b, data, scratch)?,
        only_k: Some(WARMUP_K),
        reference: None,
        conv_flops: None,
        default_stage: Some(Stage::WarmUp),
    });
    cases.push(Case {
        name: format!("BBD boosting step k={BOOST_K} (default.toml's method), {b}x3x{h}x{w}"),
        config: boosting(h, w, b, d.method.error_induced, data, scratch)?,
        only_k: Some(BOOST_K),
        reference: None,
        conv_flops: None,
        default_stage: Some(Stage::Boosting),
    });
    if let Some(only) = &args.only {
        cases.retain(|c| c.name.contains(only.as_str()));
        if cases.is_empty() {
            bail!("no training case matches `{only}`");
        }
    }
    Ok(cases)
}

/// What one case on one backend variant gives: its line of the main table, its rows of the
/// phase table (ours, then PyTorch's where it ran) and, with `--ops`, its op table.
struct Timed {
    /// Our median step time.
    ms: f64,
    line: String,
    phase_rows: Vec<String>,
    op_table: Option<String>,
    memory_row: String,
}

/// PyTorch's median over its timed steps `timed`: of the whole step (`phase` `None`) or of
/// one phase; `None` when no step has it.
fn pytorch_median(timed: &[Sample], phase: Option<&str>) -> Option<f64> {
    let v: Vec<f64> = timed
        .iter()
        .filter_map(|s| phase.map_or(Some(s.ms), |p| s.phases.get(p).copied()))
        .collect();
    (!v.is_empty()).then(|| reference::median(v))
}

/// PyTorch's row of the phase table, where its steps report phases.
fn pytorch_phase_row(case: &str, timed: &[Sample]) -> Option<String> {
    let fwd = pytorch_median(timed, Some("forward"))?;
    let cell = |p| pytorch_median(timed, Some(p)).map_or("-".to_string(), |v| format!("{v:.0}"));
    // PyTorch's process_batch is depth + pose + loss together.
    Some(format!(
        "| PyTorch | {case} | - | - | {fwd:.0} (depth + pose + loss) | | | {} | {} |",
        cell("backward"),
        cell("optimizer")
    ))
}

/// Times `case` on `device` as variant `label`, stepping PyTorch's trainer beside it.
fn time_case(
    case: &Case,
    label: &str,
    device: &burn::tensor::Device,
    args: &Args,
    scratch: &Path,
    reference: &mut Reference,
) -> anyhow::Result<Timed> {
    let (warmup, reps) = (args.warmup, args.reps);
    let run_dir = scratch.join(format!("{label}-{}", case.config.name));
    // The k = 7 case skips samples near the sequence ends; run more steps to time `reps`.
    let steps = warmup
        + if case.only_k.is_some() {
            2 * reps
        } else {
            reps
        };
    let opts = train::TrainOptions {
        run_dir: run_dir.clone(),
        resume: false,
        device: device.clone(),
        start_from: None,
        stop_after_steps: None,
        stop_after_epochs: None,
        validate: false,
    };
    let record = args.ops.then_some(warmup);
    let rss_before = memory::start();
    let pytorch = alternate(case, &opts, steps, record, reference)?;
    let ours_rss = rss_before.zip(memory::peak());
    let metrics = train::RunFolder::new(&run_dir).metrics_path();
    let times = step_times(&metrics, warmup, case.only_k)?;
    if times.is_empty() {
        bail!("{}: no step qualified for timing", case.name);
    }
    let ms = reference::median(times.iter().map(|t| t.0).collect());
    let phases: Vec<String> = (0..PHASES.len())
        .map(|i| {
            format!(
                "{:.0}",
                reference::median(times.iter().map(|t| t.1[i]).collect())
            )
        })
        .collect();
    let mut phase_rows = vec![format!(
        "| {label} | {} | {} |",
        case.name,
        phases.join(" | ")
    )];
    let op_table = if args.ops {
        // Every step after the warm-up is recorded, the k = 7 filter aside.
        let all = step_times(&metrics, warmup, None)?;
        let step_ms: Vec<f64> = all.iter().map(|s| s.0).collect();
        Some(super::op_table(label, &case.name, "step", &step_ms))
    } else {
        None
    };
    let timed = pytorch.get(warmup..).unwrap_or_default();
    phase_rows.extend(pytorch_phase_row(&case.name, timed));
    let cells = if case.reference.is_some() {
        Paired {
            ours: ms,
            pytorch: pytorch_median(timed, None),
        }
        .cells(0)
    } else {
        "- | -".into()
    };
    let pytorch_rss = pytorch.last().and_then(|s| s.rss);
    let growth_ratio = match (ours_rss, pytorch_rss) {
        (Some((a, b)), Some((c, d))) if d > c => format!("{:.2}", (b - a) / (d - c)),
        _ => "-".into(),
    };
    let memory_row = format!(
        "| {label} | {} | {} | {} | {growth_ratio} |",
        case.name,
        memory::cells(ours_rss),
        memory::cells(pytorch_rss)
    );
    let rate = case
        .conv_flops
        .map_or("-".into(), |f| format!("{:.0}", layers::gflops(f, ms)));
    Ok(Timed {
        ms,
        memory_row,
        line: format!(
            "| {label} | {} | {} | {ms:.0} | {cells} | {rate} |",
            case.name,
            times.len()
        ),
        phase_rows,
        op_table,
    })
}

/// Runs the training-step benchmark on each backend, beside the PyTorch reference.
pub fn run(backends: &[Backend], args: &Args) -> anyhow::Result<()> {
    let scratch: PathBuf =
        std::env::temp_dir().join(format!("baseboost-bench-train-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).with_context(|| format!("creating {}", scratch.display()))?;
    let cases = cases(args, &scratch)?;
    println!("training step, median after {} warm-up steps", args.warmup);
    println!(
        "conv GFLOP/s: the convolutions' FLOPs (depth network and two pose passes, forward + \
         backward) over our step's time, Monodepth2 steps only"
    );
    println!("| backend | case | steps timed | BaseBoost ms | PyTorch ms | ratio | conv GFLOP/s |");
    println!("|---|---|---|---|---|---|---|");
    let mut reference = Reference::start()?;
    let mut phase_rows = Vec::new();
    let mut op_tables = Vec::new();
    let mut memory_rows = Vec::new();
    // (variant, stage, ms) of default.toml's two cases.
    let mut stages: Vec<(String, Stage, f64)> = Vec::new();
    for case in &cases {
        for &b in backends {
            let device = b.autodiff_device()?;
            for v in variants(b, args) {
                v.apply();
                let label = &v.label;
                let t = time_case(case, label, &device, args, &scratch, &mut reference)?;
                println!("{}", t.line);
                if let Some(stage) = case.default_stage {
                    stages.push((label.clone(), stage, t.ms));
                }
                phase_rows.extend(t.phase_rows);
                op_tables.extend(t.op_table);
                memory_rows.push(t.memory_row);
            }
        }
    }
    if let Some(note) = reference.note() {
        println!("{note}");
    }
    for (label, stage, boost) in &stages {
        let warm = stages
            .iter()
            .find(|(l, s, _)| l == label && *s == Stage::WarmUp);
        if let (Stage::Boosting, Some((_, _, warm))) = (stage, warm) {
            println!(
                "{label}: default.toml's boosting step (k = {BOOST_K}) costs {:.2}x its warm-up \
                 step (k = {WARMUP_K})",
                boost / warm
            );
        }
    }
    println!("\nwhere the time goes (median ms per phase, `phase_ms` of metrics.jsonl)");
    println!("| backend | case | {} |", PHASES.join(" | "));
    println!("|---|---|{}", "---|".repeat(PHASES.len()));
    for row in phase_rows {
        println!("{row}");
    }
    println!(
        "\nresident memory per case (MB): the process before the case (its network not built \
         yet), its peak over the case's steps, and the growth between them; PyTorch's script \
         the same in its own process (it keeps earlier cases' networks, so its `before` grows)"
    );
    println!(
        "| backend | case | before | peak | growth | PyTorch before | PyTorch peak | PyTorch \
         growth | growth ratio |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for row in memory_rows {
        println!("{row}");
    }
    for table in op_tables {
        println!("\n{table}");
    }
    std::fs::remove_dir_all(&scratch).with_context(|| format!("removing {}", scratch.display()))?;
    Ok(())
}
