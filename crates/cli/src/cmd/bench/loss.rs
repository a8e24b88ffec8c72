//! `baseboost bench loss`: times BaseBoost's full per-target loss at 1x3x192x640 with six sources,
//! as tri-minimization uses them for k ≥ 3 (`±k, ±(k−1), ±(k−2)`):
//!
//! - disparity (sigmoid output at full resolution) → depth (`disp_to_depth`, 0.1..100 m),
//!   back-projected once;
//! - 6 pose parameter pairs → `T` (negative frames inverted), 6 reprojections and 6 error-induced
//!   reprojections (`T` with translation / 5.5, detached): 12 inverse warps;
//! - 18 photometric errors (SSIM + L1): 12 reconstructions + 6 identity (unwarped) terms with the
//!   auto-masking noise;
//! - per-pixel minimum over the 18 candidates, mean, plus the edge-aware smoothness term.
//!
//! Forward runs on the device without autodiff; forward + backward on the autodiff device (the
//! gradient reaches the disparity and the pose parameters). Each is warmed up once, then the
//! median of `reps` runs is printed.

use std::time::{Duration, Instant};

use anyhow::{Context, ensure};
use burn::prelude::*;
use burn::tensor::Distribution;
use losses::{
    CandidateStack, DISPARITY_SMOOTHNESS, InverseWarp, NoiseSource, POSE_ERROR_ALPHA,
    PhotometricTarget, error_induced, intrinsics_inverse, pinhole_intrinsics, smooth_loss,
    transformation_from_parameters,
};

const HEIGHT: usize = 192;
const WIDTH: usize = 640;
/// Source offsets of one tri-minimization target with k = 3.
const SOURCES: [i32; 6] = [3, -3, 2, -2, 1, -1];
const MIN_DEPTH: f64 = 0.1;
const MAX_DEPTH: f64 = 100.0;

/// Inputs of one loss evaluation (images fixed, disparity and poses are the trainable leaves).
struct Inputs {
    target: Tensor<4>,
    sources: Vec<Tensor<4>>,
    disp: Tensor<4>,
    poses: Vec<(Tensor<2>, Tensor<2>)>,
}

fn inputs(device: &Device, grad: bool) -> Inputs {
    let rand =
        |shape: [usize; 4]| Tensor::<4>::random(shape, Distribution::Uniform(0.0, 1.0), device);
    let track2 = |t: Tensor<2>| if grad { t.require_grad() } else { t };
    let disp = rand([1, 1, HEIGHT, WIDTH]) * 0.5 + 0.05;
    Inputs {
        target: rand([1, 3, HEIGHT, WIDTH]),
        sources: SOURCES
            .iter()
            .map(|_| rand([1, 3, HEIGHT, WIDTH]))
            .collect(),
        disp: if grad { disp.require_grad() } else { disp },
        poses: SOURCES
            .iter()
            .map(|_| {
                let aa = Tensor::<2>::random([1, 3], Distribution::Uniform(-0.01, 0.01), device);
                let tr = Tensor::<2>::random([1, 3], Distribution::Uniform(-0.1, 0.1), device);
                (track2(aa), track2(tr))
            })
            .collect(),
    }
}

/// The loss of one target; returns the scalar loss `[1]`.
fn loss(inp: &Inputs, warper: &InverseWarp, seed: u64) -> anyhow::Result<Tensor<1>> {
    let device = inp.target.device();
    let k = pinhole_intrinsics(
        0.58 * WIDTH as f64,
        1.92 * HEIGHT as f64,
        0.5 * WIDTH as f64,
        0.5 * HEIGHT as f64,
        1,
        &device,
    );
    let inv_k = intrinsics_inverse(k.clone())?;
    // disp_to_depth (Monodepth2).
    let (min_disp, max_disp) = (1.0 / MAX_DEPTH, 1.0 / MIN_DEPTH);
    let depth = (inp.disp.clone() * (max_disp - min_disp) + min_disp).recip();
    let points = warper.points(depth, inv_k)?;
    let mut stack = CandidateStack::new();
    // The target's SSIM statistics once for all 18 comparisons, as the trainer does.
    let target = PhotometricTarget::new(inp.target.clone())?;
    for (noise_map, ((offset, source), (aa, tr))) in
        SOURCES.iter().zip(&inp.sources).zip(&inp.poses).enumerate()
    {
        let t = transformation_from_parameters(aa.clone(), tr.clone(), *offset < 0)?;
        let t_err = error_induced(t.clone(), POSE_ERROR_ALPHA)?;
        let warped = warper.warp_points(source.clone(), points.clone(), t, k.clone())?;
        let warped_err = warper.warp_points(source.clone(), points.clone(), t_err, k.clone())?;
        stack.push(target.error(warped)?, &[true])?;
        stack.push(target.error(warped_err)?, &[true])?;
        // Monodepth2's independent noise per identity term.
        stack.push_identity(noise_map, target.error(source.clone())?, &[true])?;
    }
    ensure!(
        stack.len() == 18,
        "expected 18 candidates, built {}",
        stack.len()
    );
    let noise = NoiseSource::Seeded { seed };
    let min = stack.minimum(&noise)?.min;
    let smooth = smooth_loss(inp.disp.clone(), inp.target.clone())?;
    Ok(min.mean() + smooth * DISPARITY_SMOOTHNESS)
}

fn median(v: Vec<Duration>) -> Duration {
    let ms: Vec<f64> = v.iter().map(|d| d.as_secs_f64() * 1e3).collect();
    Duration::from_secs_f64(eval::bench::median_ms(&ms) / 1e3)
}

fn time(reps: usize, mut f: impl FnMut(u64) -> anyhow::Result<()>) -> anyhow::Result<Duration> {
    f(0)?; // warm-up (kernel compilation and autotune on GPU backends)
    let mut times = Vec::with_capacity(reps);
    for i in 0..reps {
        let start = Instant::now();
        f(i as u64 + 1)?;
        times.push(start.elapsed());
    }
    Ok(median(times))
}

/// Times the loss forward (on `device` without autodiff) and forward + backward (on `device`,
/// which must be an autodiff device); returns both medians in milliseconds.
pub fn run(device: &Device, reps: usize) -> anyhow::Result<(f64, f64)> {
    ensure!(reps > 0, "bench loss: reps must be at least 1");
    ensure!(
        device.is_autodiff(),
        "bench loss: `device` must be an autodiff device"
    );
    let plain = device.clone().without_autodiff();
    let warper = InverseWarp::new(HEIGHT, WIDTH, &plain).context("building the warper")?;
    let inp = inputs(&plain, false);
    let fwd = time(reps, |seed| {
        let l = loss(&inp, &warper, seed)?;
        let v: f32 = l.into_scalar();
        ensure!(v.is_finite(), "loss is not finite: {v}");
        Ok(())
    })?;

    let warper = InverseWarp::new(HEIGHT, WIDTH, device).context("building the warper")?;
    let inp = inputs(device, true);
    let fwd_bwd = time(reps, |seed| {
        let l = loss(&inp, &warper, seed)?;
        let grads = l.backward();
        let g = inp
            .disp
            .grad(&grads)
            .context("no gradient reached the disparity")?;
        let s: f32 = g.abs().sum().into_scalar();
        ensure!(
            s.is_finite() && s > 0.0,
            "disparity gradient is degenerate: {s}"
        );
        Ok(())
    })?;
    Ok((fwd.as_secs_f64() * 1e3, fwd_bwd.as_secs_f64() * 1e3))
}
