//! `baseboost bench <what>`: speed measurements on each compiled backend (warm-up, then the
//! median).
//!
//! A benchmark measures speed only; correctness lives in the tests.

mod eval;
mod layers;
// The loss benchmark stays at `cmd/bench_loss.rs`: `crates/losses/examples/bench_loss.rs`
// compiles the same file by that path.
#[path = "../bench_loss.rs"]
mod loss;
mod reference;
mod train;

use std::time::Instant;

use burn::prelude::*;
use model::{Backbone, DepthModel};

use self::reference::Reference;
use crate::backend::Backend;

/// What to measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum What {
    /// Depth network forward (eval) and forward + backward at 192x640 and 96x320.
    Forward,
    /// SYNS metrics (edges + point clouds) of one 376x1242 image, beside the Python reference.
    Eval,
    /// One training step (MD2 mono at 96x320 and 192x640, BBD boosting with k = 7) at batch 1.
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
    /// Only the `train` cases whose name contains this text (e.g. `MD2 mono step, 1x3x192x640`).
    #[arg(long)]
    pub only: Option<String>,
    /// Batch sizes of the `train` cases (repeatable); `layers` uses the first.
    #[arg(long = "batch", default_values_t = [1, 4])]
    pub batches: Vec<usize>,
    /// `layers` at a 96x320 network input (every layer at half the side) instead of 192x640.
    #[arg(long)]
    pub half: bool,
}

/// Runs `f` `warmup` times untimed, then `reps` times, and returns the median in milliseconds.
pub fn median_ms(warmup: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..warmup {
        f();
    }
    let mut times: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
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

/// `--reps R --warmup W` for the reference script.
pub fn reference_reps(args: &Args) -> Vec<String> {
    vec![
        "--reps".into(),
        args.reps.to_string(),
        "--warmup".into(),
        args.warmup.to_string(),
    ]
}

fn loss(backends: &[Backend], args: &Args) -> anyhow::Result<()> {
    let reference = Reference::run("loss", &reference_reps(args))?;
    println!(
        "full loss of one 1x3x192x640 target, 6 sources, 18 candidates; median of {}",
        args.reps
    );
    println!("| backend | case | BaseBoost ms | PyTorch ms | ratio |");
    println!("|---|---|---|---|---|");
    for &b in backends {
        let (fwd, fb) = loss::run(&b.autodiff_device()?, args.reps)?;
        for (case, ms) in [("loss_fwd_192x640", fwd), ("loss_fwd_bwd_192x640", fb)] {
            println!(
                "| {} | {case} | {ms:.0} | {} |",
                b.name(),
                reference.cells(case, ms)
            );
        }
    }
    if let Some(note) = reference.note() {
        println!("{note}");
    }
    Ok(())
}

/// Sizes of the forward cases.
const FORWARD_SIZES: [(usize, usize); 2] = [(192, 640), (96, 320)];

/// The rows `(label, kernels on)` to time on `b`: flex twice with `--compare-burn`.
/// Without it the process's setting (`BASEBOOST_KERNELS`) stands.
pub fn variants(b: Backend, compare_burn: bool) -> Vec<(String, bool)> {
    if !(compare_burn && b == Backend::Flex) {
        return vec![(b.name().to_string(), kernels::enabled())];
    }
    vec![
        (b.name().to_string(), true),
        ("flex, burn's ops (no kernels)".into(), false),
    ]
}

fn forward(backends: &[Backend], args: &Args) -> anyhow::Result<()> {
    println!(
        "depth network ({:?}), batch 1, median of {} after {} warm-up",
        args.backbone, args.reps, args.warmup
    );
    println!("| backend | case | BaseBoost ms | PyTorch ms | ratio |");
    println!("|---|---|---|---|---|");
    let mut skipped = None;
    // Size by size, the reference right before ours: the machine's speed drifts over minutes.
    for (h, w) in FORWARD_SIZES {
        let reference = match args.backbone {
            Backbone::Resnet18 => {
                let mut a = vec!["--sizes".to_string(), format!("{h}x{w}")];
                a.extend(reference_reps(args));
                Reference::run("forward", &a)?
            }
            // The reference script has Monodepth2's networks only.
            Backbone::Monovit => Reference::default(),
        };
        skipped = skipped.or(reference.note());
        for &b in backends {
            for (label, on) in variants(b, args.compare_burn) {
                kernels::set_enabled(on);
                let (fwd, fb) = forward_depth_net(b, h, w, args)?;
                for (case, ms) in [
                    (format!("depth_fwd_{h}x{w}"), fwd),
                    (format!("depth_fwd_bwd_{h}x{w}"), fb),
                ] {
                    println!(
                        "| {label} | {case} | {ms:.0} | {} |",
                        reference.cells(&case, ms)
                    );
                }
            }
        }
    }
    if let Some(note) = skipped {
        println!("{note}");
    }
    Ok(())
}

/// Forward (eval) and forward + backward of the depth network on one backend.
fn forward_depth_net(b: Backend, h: usize, w: usize, args: &Args) -> anyhow::Result<(f64, f64)> {
    let device = b.device()?;
    let net = DepthModel::init(args.backbone, 64, &device).valid();
    let x = Tensor::<4>::random(
        [1, 3, h, w],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &device,
    );
    let fwd = median_ms(args.warmup, args.reps, || {
        let disps = net.forward(x.clone());
        let total = disps
            .into_iter()
            .map(|d| d.sum())
            .reduce(|a, b| a + b)
            .expect("four scales");
        let _ = total.into_scalar::<f32>();
    });

    let ad = b.autodiff_device()?;
    let net = DepthModel::init(args.backbone, 64, &ad);
    let x = Tensor::<4>::random(
        [1, 3, h, w],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &ad,
    );
    let fb = median_ms(args.warmup, args.reps, || {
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
    });
    Ok((fwd, fb))
}
