//! `cli bench <what>`: speed measurements on each compiled backend (warm-up, then the median).
//!
//! A benchmark measures speed only; correctness lives in the tests.

use std::time::Instant;

use burn::prelude::*;
use model::DepthModel;

use crate::backend::Backend;

/// Reference figures measured with PyTorch 2.15 on this machine's CPU (2 threads), from
/// `shared/reference/pytorch-harness.md`: (H, W, forward eval ms, forward + backward ms).
const PYTORCH_DEPTH_NET_MS: [(usize, usize, f64, f64); 2] =
    [(192, 640, 108.0, 329.0), (96, 320, 32.0, 98.0)];

/// MonoViT forward at 1x3x192x640 in PyTorch 2.15 on this machine's CPU (2 threads, eval):
/// `make_monovit_fixtures.py --bench`, median of 8 runs, measured 2026-12-16 on an idle machine.
const PYTORCH_MONOVIT_FWD_MS: Option<f64> = Some(358.0);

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
}

/// Depth backbone to measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backbone {
    /// Monodepth2 ResNet-18 encoder + depth decoder.
    Resnet18,
    /// MonoViT: MPViT-small encoder + HR-Depth-style decoder.
    Monovit,
}

impl Backbone {
    fn model(self) -> model::Backbone {
        match self {
            Self::Resnet18 => model::Backbone::Resnet18,
            Self::Monovit => model::Backbone::Monovit,
        }
    }

    /// PyTorch 2.15 reference (H, W, forward eval ms, forward + backward ms) on this machine's
    /// CPU: ResNet-18 from `pytorch-harness.md`, MonoViT from
    /// `make_monovit_fixtures.py --bench` (forward only).
    fn pytorch_ms(self) -> Vec<(usize, usize, Option<f64>, Option<f64>)> {
        match self {
            Self::Resnet18 => PYTORCH_DEPTH_NET_MS
                .iter()
                .map(|&(h, w, f, b)| (h, w, Some(f), Some(b)))
                .collect(),
            Self::Monovit => vec![(192, 640, PYTORCH_MONOVIT_FWD_MS, None)],
        }
    }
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
        What::Eval => super::bench_eval::run(args.reps)?,
        What::Train => {
            super::bench_train::run(&backends, args.warmup, args.reps, args.data.as_deref())?
        }
        What::Loss => {
            for b in backends {
                super::bench_loss::run(&b.autodiff_device()?, b.name(), args.reps)?;
            }
        }
        What::Forward => {
            println!(
                "depth network ({:?}), batch 1, median of {} after {} warm-up",
                args.backbone, args.reps, args.warmup
            );
            println!(
                "| backend | input | forward (eval) ms | forward+backward ms | PyTorch fwd / fwd+bwd ms |"
            );
            println!("|---|---|---|---|---|");
            for b in backends {
                for (h, w, pt_fwd, pt_fb) in args.backbone.pytorch_ms() {
                    let (fwd, fb) = forward_depth_net(b, h, w, &args)?;
                    let ms =
                        |v: Option<f64>| v.map_or("not measured".into(), |v| format!("{v:.0}"));
                    println!(
                        "| {} | 1x3x{h}x{w} | {fwd:.0} | {fb:.0} | {} / {} |",
                        b.name(),
                        ms(pt_fwd),
                        ms(pt_fb)
                    );
                }
            }
        }
    }
    Ok(())
}

/// Forward (eval) and forward + backward of the depth network on one backend.
fn forward_depth_net(b: Backend, h: usize, w: usize, args: &Args) -> anyhow::Result<(f64, f64)> {
    let device = b.device()?;
    let net = DepthModel::init(args.backbone.model(), 64, &device).valid();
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
    let net = DepthModel::init(args.backbone.model(), 64, &ad);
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
