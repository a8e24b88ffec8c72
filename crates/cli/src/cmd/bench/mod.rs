//! `baseboost bench <what>`: speed measurements on each compiled backend (warm-up, then the
//! median).
//!
//! A benchmark measures speed only; correctness lives in the tests.

mod eval;
mod layers;
mod loss;
mod memory;
mod reference;
mod train;

use burn::prelude::*;
use model::{Backbone, DepthModel};

use self::reference::{Paired, Reference};
use crate::backend::Backend;

/// What to measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum What {
    /// Depth network forward (eval) and forward + backward at 192x640 and 96x320.
    Forward,
    /// SYNS metrics (edges + point clouds) of one 376x1242 image, beside the Python reference.
    Eval,
    /// One training step (MD2 mono at 96x320 and 192x640, BBD boosting with k = 7) at batch 1,
    /// with the peak resident memory of each case.
    Train,
    /// The full loss of one 1x3x192x640 target with 6 sources (18 candidates), fwd and fwd+bwd.
    Loss,
    /// Each convolution of the depth network at 192x640, fwd and fwd+bwd, beside PyTorch.
    Layers,
}

/// Arguments of `bench`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// What to measure.
    pub what: What,
    /// Backends to measure (repeatable); default: every compiled backend.
    #[arg(long = "backend")]
    pub backends: Vec<Backend>,
    /// Timed repetitions after warm-up (the median is reported).
    #[arg(long, default_value_t = 7)]
    pub reps: usize,
    /// Untimed warm-up repetitions (kernel compilation, autotune, allocator).
    #[arg(long, default_value_t = 2)]
    pub warmup: usize,
    /// Depth backbone.
    #[arg(long, value_enum, default_value_t = Backbone::Resnet18)]
    pub backbone: Backbone,
    /// Synthetic world folder for `train` (made if missing; default `data/synthetic`).
    #[arg(long)]
    pub data: Option<std::path::PathBuf>,
    /// Also time flex with burn's own ops (the project's kernels switched off: convolution,
    /// batch norm, ELU), the "before" of the kernels in the same run.
    #[arg(long)]
    pub compare_burn: bool,
    /// Also time flex with the 3x3 stride-1 convolutions as im2col + gemm instead of Winograd
    /// F(2x2, 3x3), the "before" of Winograd in the same run.
    #[arg(long)]
    pub compare_conv: bool,
    /// Only the `train` cases whose name contains this text (e.g. `MD2 mono step, 1x3x192x640`).
    #[arg(long)]
    pub only: Option<String>,
    /// Batch sizes of the `train` cases (repeatable); `layers` uses the first.
    #[arg(long = "batch", default_values_t = [1, 4])]
    pub batches: Vec<usize>,
    /// `layers` at a 96x320 network input (every layer at half the side) instead of 192x640.
    #[arg(long)]
    pub half: bool,
    /// `train` and `forward`: also print the time of each of the project's kernels per step or
    /// repetition (convolution forward, input and weight gradients, batch norm, ...), the
    /// profile by operation.
    #[arg(long)]
    pub ops: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let backends = if args.backends.is_empty() {
        Backend::compiled()
    } else {
        args.backends.clone()
    };
    match args.what {
        What::Eval => eval::run(args.reps)?,
        What::Train => train::run(&backends, &args)?,
        What::Loss => loss(&backends, &args)?,
        What::Layers => layers::run(&backends, &args)?,
        What::Forward => forward(&backends, &args)?,
    }
    Ok(())
}

fn loss(backends: &[Backend], args: &Args) -> anyhow::Result<()> {
    // The loss case times its repetitions itself (each with its own noise seed), so PyTorch's
    // repetitions run as one block right before ours instead of alternating.
    let mut reference = Reference::start()?;
    let mut pytorch = |case: &str| -> anyhow::Result<Option<f64>> {
        // The script runs at least one repetition per request, so a zero warm-up asks nothing.
        if args.warmup > 0 {
            reference.run(case, args.warmup)?;
        }
        let samples = reference.run(case, args.reps.max(1))?;
        Ok(samples.map(|s| reference::median(s.iter().map(|s| s.ms).collect())))
    };
    let cases = ["loss_fwd_192x640", "loss_fwd_bwd_192x640"];
    let pt = [pytorch(cases[0])?, pytorch(cases[1])?];
    println!(
        "full loss of one 1x3x192x640 target, 6 sources, 18 candidates; median of {}",
        args.reps
    );
    println!("| backend | case | BaseBoost ms | PyTorch ms | ratio |");
    println!("|---|---|---|---|---|");
    for &b in backends {
        let (fwd, fb) = loss::run(&b.autodiff_device()?, args.reps)?;
        for ((case, ours), pytorch) in cases.into_iter().zip([fwd, fb]).zip(pt) {
            let p = Paired { ours, pytorch };
            println!("| {} | {case} | {ours:.0} | {} |", b.name(), p.cells(0));
        }
    }
    if let Some(note) = reference.note() {
        println!("{note}");
    }
    Ok(())
}

/// The profile by operation of one case: each kernel's recorded time per `unit` (a training
/// step, a repetition) beside the mean of `unit_ms`, and what is left (burn's own ops:
/// element-wise arithmetic, reductions, slices and concatenations, the autodiff graph; data).
fn op_table(label: &str, case: &str, unit: &str, unit_ms: &[f64]) -> String {
    let n = unit_ms.len().max(1) as f64;
    let mean = unit_ms.iter().sum::<f64>() / n;
    let mut out = format!(
        "time per operation, {label}, {case} (mean of {} {unit}s, {mean:.0} ms each)\n\
         | operation | calls per {unit} | ms per {unit} | share of the {unit} |\n|---|---|---|---|\n",
        unit_ms.len()
    );
    let mut kernels_ms = 0.0;
    for (op, calls, time) in kernels::op_clock::recorded() {
        let ms = time.as_secs_f64() * 1e3 / n;
        kernels_ms += ms;
        out += &format!(
            "| {op} | {:.0} | {ms:.1} | {:.1}% |\n",
            calls as f64 / n,
            100.0 * ms / mean
        );
    }
    let rest = mean - kernels_ms;
    out += &format!(
        "| everything else (burn's own ops: element-wise, reductions, slices, cat, autodiff; data) | | {rest:.1} | {:.1}% |",
        100.0 * rest / mean
    );
    out
}

/// Sizes of the forward cases.
const FORWARD_SIZES: [(usize, usize); 2] = [(192, 640), (96, 320)];

/// One way of running a backend that a benchmark row names: the project's kernels on or off
/// (`--compare-burn`), and within them Winograd 3x3 convolutions on or off (`--compare-conv`).
pub struct Variant {
    /// The row's backend label.
    pub label: String,
    kernels: bool,
    winograd: bool,
}

impl Variant {
    /// Switches the process to this variant.
    pub fn apply(&self) {
        kernels::set_enabled(self.kernels);
        kernels::winograd::set_enabled(self.winograd);
    }
}

/// The rows to time on `b`: first the process's settings (`BASEBOOST_KERNELS`,
/// `BASEBOOST_CONV`), then on flex one more row for each of `--compare-conv` and
/// `--compare-burn`.
pub fn variants(b: Backend, args: &Args) -> Vec<Variant> {
    let mut rows = vec![Variant {
        label: b.name().to_string(),
        kernels: kernels::enabled(),
        winograd: kernels::winograd::enabled(),
    }];
    if b == Backend::Flex && args.compare_conv {
        rows.push(Variant {
            label: "flex, 3x3 as im2col + gemm".into(),
            kernels: true,
            winograd: false,
        });
    }
    if b == Backend::Flex && args.compare_burn {
        rows.push(Variant {
            label: "flex, burn's ops (no kernels)".into(),
            kernels: false,
            winograd: false,
        });
    }
    rows
}

fn forward(backends: &[Backend], args: &Args) -> anyhow::Result<()> {
    // The reference script has Monodepth2's networks only.
    let mut reference = match args.backbone {
        Backbone::Resnet18 => Reference::start()?,
        Backbone::Monovit => Reference::skipped("MonoViT has no PyTorch case"),
    };
    println!(
        "depth network ({:?}), batch 1, median of {} after {} warm-up, each repetition beside one of PyTorch's",
        args.backbone, args.reps, args.warmup
    );
    println!(
        "conv GFLOP/s: the convolutions' FLOPs (forward + backward: three times the forward's) \
         over the whole pass's time, ResNet-18 only"
    );
    println!("| backend | case | BaseBoost ms | PyTorch ms | ratio | conv GFLOP/s |");
    println!("|---|---|---|---|---|---|");
    let mut op_tables = Vec::new();
    for (h, w) in FORWARD_SIZES {
        let flops = layers::depth_conv_flops(640 / w);
        for &b in backends {
            for v in variants(b, args) {
                v.apply();
                let label = &v.label;
                for backward in [false, true] {
                    let case =
                        format!("depth_{}_{h}x{w}", if backward { "fwd_bwd" } else { "fwd" });
                    let (p, ops) = depth_net_case(b, h, w, backward, &case, &mut reference, args)?;
                    let rate = match args.backbone {
                        Backbone::Resnet18 => {
                            let passes = if backward { 3.0 } else { 1.0 };
                            format!("{:.0}", layers::gflops(passes * flops, p.ours))
                        }
                        Backbone::Monovit => "-".into(),
                    };
                    println!(
                        "| {label} | {case} | {:.0} | {} | {rate} |",
                        p.ours,
                        p.cells(0)
                    );
                    op_tables.extend(ops.map(|ms| op_table(label, &case, "repetition", &ms)));
                }
            }
        }
    }
    if let Some(note) = reference.note() {
        println!("{note}");
    }
    for table in op_tables {
        println!("\n{table}");
    }
    Ok(())
}

/// `reps` more repetitions of `ours` alone with the kernels' clock on (after the paired ones):
/// their times (ms), for [`op_table`].
fn recorded_reps(reps: usize, ours: &mut impl FnMut()) -> Vec<f64> {
    kernels::op_clock::set_recording(true);
    let times = (0..reps.max(1))
        .map(|_| {
            let t = std::time::Instant::now();
            ours();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    kernels::op_clock::set_recording(false);
    times
}

/// The depth network on one backend, forward (eval) or forward + backward, beside `case` of the
/// reference; with `--ops`, also the times of as many repetitions again with the kernels' clock on.
fn depth_net_case(
    b: Backend,
    h: usize,
    w: usize,
    backward: bool,
    case: &str,
    reference: &mut Reference,
    args: &Args,
) -> anyhow::Result<(Paired, Option<Vec<f64>>)> {
    let input = |device: &Device| {
        Tensor::<4>::random(
            [1, 3, h, w],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            device,
        )
    };
    if !backward {
        let device = b.device()?;
        let net = DepthModel::init(args.backbone, 64, &device).valid();
        let x = input(&device);
        let mut ours = || {
            let disps = net.forward(x.clone());
            let total = disps
                .into_iter()
                .map(|d| d.sum())
                .reduce(|a, b| a + b)
                .expect("four scales");
            let _ = total.into_scalar::<f32>();
        };
        let p = reference.paired(case, args.warmup, args.reps, &mut ours)?;
        return Ok((p, args.ops.then(|| recorded_reps(args.reps, &mut ours))));
    }
    let ad = b.autodiff_device()?;
    let net = DepthModel::init(args.backbone, 64, &ad);
    let x = input(&ad);
    let mut ours = || {
        let disps = net.forward(x.clone());
        let loss = disps
            .into_iter()
            .map(|d| d.mean())
            .reduce(|a, b| a + b)
            .expect("four scales");
        let grads = loss.backward();
        // Reading the first layer's gradient waits for the whole backward pass.
        let g = match &net {
            DepthModel::Resnet(n) => n.encoder.encoder.conv1.weight.grad(&grads),
            DepthModel::Monovit(n) => n.encoder.stem[0].conv.weight.grad(&grads),
        }
        .expect("gradient reaches the first layer");
        let _ = g.sum().into_scalar::<f32>();
    };
    let p = reference.paired(case, args.warmup, args.reps, &mut ours)?;
    Ok((p, args.ops.then(|| recorded_reps(args.reps, &mut ours))))
}
