//! f32 training-mode batch normalisation (optionally followed by ReLU) and ELU on contiguous
//! NCHW slices, forward and backward, each a fixed small number of passes.
//!
//! Why: burn composes training batch norm from about eight tensor passes (swap, mean, centre,
//! square, mean, normalise, scale, shift) and its backward from as many again, ReLU and ELU
//! from several more; each pass here reads and writes the activation once per channel, in
//! parallel over channels.
//!
//! Batch norm forward: per channel (and per group of samples, when the batch joins several
//! independent passes), the mean and the centred variance (two reading passes, f32
//! lanes summed in f64), then `y = (x − μ)·γ/σ + β` with
//! `σ = sqrt(var + eps)` and `var` biased (as burn's running statistics use it), ReLU fused.
//! Backward (`N` values per channel, `x̂ = (x − μ)/σ`, `g = dy · [y > 0]` with ReLU):
//! `dβ = Σ g`, `dγ = Σ g·x̂`, `dx = γ/(σN) · (N·g − dβ − x̂·dγ)`.

use rayon::prelude::*;

use crate::simd::with_simd;

/// Per-channel statistics of one batch-norm call.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelStats {
    /// Mean per channel.
    pub mean: Vec<f32>,
    /// Biased variance per channel.
    pub var: Vec<f32>,
}

/// The `[B, C, HW]` planes of channel `c`: `x[b·C·HW + c·HW ..][..HW]` for every b.
#[inline(always)]
fn planes(x: &[f32], c: usize, channels: usize, hw: usize) -> impl Iterator<Item = &[f32]> {
    x.chunks(channels * hw)
        .map(move |img| &img[c * hw..(c + 1) * hw])
}

/// `Σ f(v)` over a slice with eight independent f32 lanes (which the compiler vectorises; one
/// sequential f32 accumulator would not be), added up in f64.
#[inline(always)]
fn lane_sum(p: &[f32], f: impl Fn(f32) -> f32) -> f64 {
    let mut acc = [0.0f32; 8];
    let chunks = p.chunks_exact(8);
    let tail: f64 = chunks.remainder().iter().map(|&v| f64::from(f(v))).sum();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += f(v);
        }
    }
    tail + acc.iter().map(|&a| f64::from(a)).sum::<f64>()
}

/// `(Σ g, Σ g·x̂)` over paired slices with eight f32 lanes each, added up in f64.
#[inline(always)]
fn lane_sum2(x: &[f32], d: &[f32], f: impl Fn(f32, f32) -> (f32, f32)) -> (f64, f64) {
    let (mut a, mut b) = ([0.0f32; 8], [0.0f32; 8]);
    let (xc, dc) = (x.chunks_exact(8), d.chunks_exact(8));
    let (mut ta, mut tb) = (0.0f64, 0.0f64);
    for (&v, &g) in xc.remainder().iter().zip(dc.remainder()) {
        let (p, q) = f(v, g);
        ta += f64::from(p);
        tb += f64::from(q);
    }
    for (cx, cd) in xc.zip(dc) {
        for l in 0..8 {
            let (p, q) = f(cx[l], cd[l]);
            a[l] += p;
            b[l] += q;
        }
    }
    let total = |v: [f32; 8]| v.iter().map(|&e| f64::from(e)).sum::<f64>();
    (ta + total(a), tb + total(b))
}

/// A raw pointer shared by tasks that write disjoint channels.
#[derive(Clone, Copy)]
struct Planes(*mut f32);
// SAFETY: every task writes only the planes of its own channel.
unsafe impl Send for Planes {}
// SAFETY: as for Send: no two tasks write the same plane through it.
unsafe impl Sync for Planes {}

impl Planes {
    /// The plane of image `b`, channel `c`.
    ///
    /// # Safety
    /// The buffer holds `[B, C, HW]` floats and no other task touches channel `c`.
    unsafe fn plane<'a>(self, b: usize, c: usize, channels: usize, hw: usize) -> &'a mut [f32] {
        // SAFETY: as documented; the range lies inside image b's block.
        unsafe { std::slice::from_raw_parts_mut(self.0.add((b * channels + c) * hw), hw) }
    }
}

/// Inference batch norm (running statistics folded into a per-channel `scale` and `shift`),
/// optionally followed by ReLU: `y = x·scale + shift`, one pass where burn takes five.
///
/// # Shapes
/// `x` `[B, C, HW]` (flat), `scale`, `shift` `[C]` -> `[B, C, HW]`.
pub fn scale_shift(
    x: &[f32],
    [_, channels, hw]: [usize; 3],
    scale: &[f32],
    shift: &[f32],
    relu: bool,
) -> Vec<f32> {
    let mut y = vec![0.0f32; x.len()];
    y.par_chunks_mut(hw)
        .zip(x.par_chunks(hw))
        .enumerate()
        .for_each(|(i, (dst, src))| {
            let (a, b) = (scale[i % channels], shift[i % channels]);
            affine(dst, src, a, b, relu);
        });
    y
}

with_simd! {
    /// `dst = src·a + b`, then ReLU when `relu`.
    fn affine(dst: &mut [f32], src: &[f32], a: f32, b: f32, relu: bool) {
        if relu {
            for (d, &v) in dst.iter_mut().zip(src) {
                *d = (v * a + b).max(0.0);
            }
        } else {
            for (d, &v) in dst.iter_mut().zip(src) {
                *d = v * a + b;
            }
        }
    }
}

/// Batch norm with batch statistics, optionally followed by ReLU, the statistics taken over each
/// group of consecutive samples on its own: `groups` holds the samples per group and sums to
/// `B`, and `&[B]` is ordinary batch norm. Every group gives the bits a call on its samples
/// alone would give (one network pass over several groups equals one pass per group).
///
/// # Shapes
/// `x` `[B, C, HW]` (flat), `gamma`, `beta` `[C]` -> (`y` `[B, C, HW]`, statistics
/// `[G, C]` flat, group-major).
pub fn batch_norm_train(
    x: &[f32],
    dims: [usize; 3],
    groups: &[usize],
    gamma: &[f32],
    beta: &[f32],
    epsilon: f64,
    relu: bool,
) -> (Vec<f32>, ChannelStats) {
    let channels = dims[1];
    let starts = group_starts(groups, dims[0]);
    let mut y = vec![0.0f32; x.len()];
    let out = Planes(y.as_mut_ptr());
    let stats: Vec<(f32, f32)> = (0..groups.len() * channels)
        .into_par_iter()
        .map(|i| {
            let (g, c) = (i / channels, i % channels);
            let samples = starts[g]..starts[g] + groups[g];
            bn_channel(x, c, samples, dims, gamma[c], beta[c], epsilon, relu, out)
        })
        .collect();
    let (mean, var) = stats.into_iter().unzip();
    (y, ChannelStats { mean, var })
}

/// The first sample of each group.
///
/// # Panics
/// If `groups` is empty, holds an empty group or does not sum to `batch` (a caller's bug).
fn group_starts(groups: &[usize], batch: usize) -> Vec<usize> {
    assert!(
        !groups.is_empty() && groups.iter().all(|&n| n > 0),
        "batch-norm groups {groups:?}: each needs a sample"
    );
    let starts: Vec<usize> = groups
        .iter()
        .scan(0, |acc, &n| {
            let s = *acc;
            *acc += n;
            Some(s)
        })
        .collect();
    assert_eq!(
        groups.iter().sum::<usize>(),
        batch,
        "batch-norm groups {groups:?} do not cover the batch of {batch}"
    );
    starts
}

with_simd! {
    /// One channel `c` of one group (its `samples`) of [`batch_norm_train`]: its mean and
    /// variance, and its planes of `y` written through `out`.
    #[allow(clippy::too_many_arguments)]
    fn bn_channel(
        x: &[f32],
        c: usize,
        samples: std::ops::Range<usize>,
        dims: [usize; 3],
        gamma: f32,
        beta: f32,
        epsilon: f64,
        relu: bool,
        out: Planes,
    ) -> (f32, f32) {
        let [_, channels, hw] = dims;
        let n = (samples.len() * hw) as f64;
        let first = samples.start;
        let x = &x[samples.start * channels * hw..samples.end * channels * hw];
        // Two passes (mean, then centred squares): no cancellation when |mean| >> std.
        // Plain loops rather than `map(..).sum()`, whose fold stayed out of line (baseline code).
        let mut sum = 0.0f64;
        for p in planes(x, c, channels, hw) {
            sum += lane_sum(p, |v| v);
        }
        let mean = sum / n;
        let m = mean as f32;
        let mut squares = 0.0f64;
        for p in planes(x, c, channels, hw) {
            squares += lane_sum(p, |v| (v - m) * (v - m));
        }
        let var = squares / n;
        let scale = f64::from(gamma) / (var + epsilon).sqrt();
        let (scale, shift) = (scale as f32, (f64::from(beta) - mean * scale) as f32);
        for (b, p) in planes(x, c, channels, hw).enumerate() {
            // SAFETY: this task alone writes channel c of these samples.
            let dst = unsafe { out.plane(first + b, c, channels, hw) };
            affine(dst, p, scale, shift, relu);
        }
        (mean as f32, var as f32)
    }
}

/// Gradients of [`batch_norm_train`] with respect to `x`, `gamma` and `beta`, for the same
/// `groups`; `dgamma` and `dbeta` are summed over the groups in order.
///
/// # Shapes
/// `x`, `dy` `[B, C, HW]`, `gamma`, `beta` `[C]`, the statistics `[G, C]` ->
/// (`dx` `[B, C, HW]`, `dgamma` `[C]`, `dbeta` `[C]`).
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_train_backward(
    x: &[f32],
    dy: &[f32],
    dims: [usize; 3],
    groups: &[usize],
    gamma: &[f32],
    beta: &[f32],
    stats: &ChannelStats,
    epsilon: f64,
    relu: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let channels = dims[1];
    let starts = group_starts(groups, dims[0]);
    let mut dx = vec![0.0f32; x.len()];
    let out = Planes(dx.as_mut_ptr());
    let grads: Vec<(f32, f32)> = (0..groups.len() * channels)
        .into_par_iter()
        .map(|i| {
            let (g, c) = (i / channels, i % channels);
            let samples = starts[g]..starts[g] + groups[g];
            bn_backward_channel(
                x,
                dy,
                c,
                samples,
                dims,
                (gamma[c], beta[c]),
                (stats.mean[i], stats.var[i]),
                epsilon,
                relu,
                out,
            )
        })
        .collect();
    let (mut dgamma, mut dbeta) = (vec![0.0f32; channels], vec![0.0f32; channels]);
    for (i, (dg, db)) in grads.into_iter().enumerate() {
        dgamma[i % channels] += dg;
        dbeta[i % channels] += db;
    }
    (dx, dgamma, dbeta)
}

with_simd! {
    /// One channel `c` of one group (its `samples`) of [`batch_norm_train_backward`]:
    /// `(dγ, dβ)`, and its planes of `dx` written through `out`.
    #[allow(clippy::too_many_arguments)]
    fn bn_backward_channel(
        x: &[f32],
        dy: &[f32],
        c: usize,
        samples: std::ops::Range<usize>,
        dims: [usize; 3],
        gamma_beta: (f32, f32),
        mean_var: (f32, f32),
        epsilon: f64,
        relu: bool,
        out: Planes,
    ) -> (f32, f32) {
        let [_, channels, hw] = dims;
        let ((g_c, b_c), (mean, var)) = (gamma_beta, mean_var);
        let n = (samples.len() * hw) as f32;
        let first = samples.start;
        let range = samples.start * channels * hw..samples.end * channels * hw;
        let (x, dy) = (&x[range.clone()], &dy[range]);
        let inv_std = (1.0 / (f64::from(var) + epsilon).sqrt()) as f32;
        // The ReLU mask is recomputed from x (y > 0 <=> x̂·γ + β > 0), so y is not kept.
        let gate = |xh: f32, d: f32| {
            if relu && xh * g_c + b_c <= 0.0 {
                0.0
            } else {
                d
            }
        };
        let (mut sum_g, mut sum_gx) = (0.0f64, 0.0f64);
        for (px, pd) in planes(x, c, channels, hw).zip(planes(dy, c, channels, hw)) {
            let (a, b) = lane_sum2(px, pd, |v, d| {
                let xh = (v - mean) * inv_std;
                let g = gate(xh, d);
                (g, g * xh)
            });
            sum_g += a;
            sum_gx += b;
        }
        let (dbeta, dgamma) = (sum_g as f32, sum_gx as f32);
        let k = g_c * inv_std / n;
        for (b, (px, pd)) in planes(x, c, channels, hw)
            .zip(planes(dy, c, channels, hw))
            .enumerate()
        {
            // SAFETY: this task alone writes channel c of these samples.
            let dst = unsafe { out.plane(first + b, c, channels, hw) };
            for ((o, &v), &d) in dst.iter_mut().zip(px).zip(pd) {
                let xh = (v - mean) * inv_std;
                *o = k * (n * gate(xh, d) - dbeta - xh * dgamma);
            }
        }
        (dgamma, dbeta)
    }
}

/// Elements per parallel chunk of the element-wise ops.
const CHUNK: usize = 1 << 15;

/// ELU with α = 1: `x` if `x > 0`, else `exp(x) − 1`.
///
/// # Shapes
/// any -> the same.
pub fn elu(x: &[f32]) -> Vec<f32> {
    let mut y = vec![0.0f32; x.len()];
    y.par_chunks_mut(CHUNK)
        .zip(x.par_chunks(CHUNK))
        .for_each(|(d, s)| elu_chunk(d, s));
    y
}

with_simd! {
    fn elu_chunk(d: &mut [f32], s: &[f32]) {
        for (o, &v) in d.iter_mut().zip(s) {
            // `v <= 0` is false for NaN, which passes through as it does in PyTorch.
            *o = if v <= 0.0 { expm1_nonpositive(v) } else { v };
        }
    }
}

/// `e^x − 1` for `x ≤ 0` (ELU's negative side) in plain arithmetic, so that the ELU loop
/// vectorises where a libm `expm1f` call per element would not (it was 4% of a forward pass).
/// Near 0, where `e^x − 1` would cancel, the Taylor series to `x⁹/9!`; below −0.5,
/// `2ⁿ·e^r − 1` with `x = n·ln 2 + r`, `|r| ≤ ln 2 / 2` and `e^r` to `r⁷/7!`. Relative error
/// under 1e-6 against f64 (`expm1_matches_f64_everywhere`); below −87 the result is −1 in f32.
#[inline(always)]
fn expm1_nonpositive(x: f32) -> f32 {
    let x = x.clamp(-87.0, 0.0);
    let small = x
        * (1.0
            + x * (1.0 / 2.0
                + x * (1.0 / 6.0
                    + x * (1.0 / 24.0
                        + x * (1.0 / 120.0
                            + x * (1.0 / 720.0
                                + x * (1.0 / 5040.0 + x * (1.0 / 40320.0 + x / 362_880.0))))))));
    // n = round(x / ln 2) by adding 1.5·2²³, which leaves n in the low mantissa bits (SSE2, the
    // baseline target, has no vector rounding instruction; the AVX2 and AVX-512 versions keep the
    // trick so that all give the same bits).
    const ROUND: f32 = 12_582_912.0;
    let t = x * std::f32::consts::LOG2_E + ROUND;
    let n = t - ROUND;
    // ln 2 in two parts (Cody and Waite) so that `n·ln 2` is exact enough for the remainder.
    let r = (x - n * 0.693_359_4) - n * -2.121_944_4e-4;
    let er = 1.0
        + r * (1.0
            + r * (1.0 / 2.0
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r / 5040.0))))));
    let exponent = (t.to_bits() as i32 - 0x4B40_0000 + 127) << 23;
    let large = er * f32::from_bits(exponent as u32) - 1.0;
    if x > -0.5 { small } else { large }
}

/// Gradient of [`elu`] from its output: `dy` where `y > 0`, else `dy · (y + 1)`.
///
/// # Shapes
/// `y`, `dy` any (equal) -> the same.
pub fn elu_backward(y: &[f32], dy: &[f32]) -> Vec<f32> {
    let mut dx = vec![0.0f32; y.len()];
    dx.par_chunks_mut(CHUNK)
        .zip(y.par_chunks(CHUNK).zip(dy.par_chunks(CHUNK)))
        .for_each(|(d, (ys, ds))| elu_backward_chunk(d, ys, ds));
    dx
}

with_simd! {
    fn elu_backward_chunk(d: &mut [f32], ys: &[f32], ds: &[f32]) {
        for ((o, &v), &g) in d.iter_mut().zip(ys).zip(ds) {
            *o = if v > 0.0 { g } else { g * (v + 1.0) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (s >> 8) as f32 / (1u32 << 24) as f32 * 4.0 - 1.5
            })
            .collect()
    }

    /// The AVX-512, AVX2 and baseline (SSE2) versions give the same bits (on a CPU without an
    /// extension, its run takes the next narrower version).
    #[test]
    fn both_versions_give_the_same_bits() {
        use crate::simd::tests::{avx2_only, baseline, bits, dispatched};
        // Odd plane: vector body and scalar tail; values across both ELU branches, and NaN.
        let dims = [2, 3, 683];
        let mut x = values(2 * 3 * 683, 3);
        let d = values(x.len(), 4);
        let (gamma, beta) = (vec![0.7, 1.3, -0.9], vec![0.1, -0.2, 0.3]);
        for relu in [false, true] {
            let run = || {
                let (y, stats) = batch_norm_train(&x, dims, &[dims[0]], &gamma, &beta, 1e-5, relu);
                let (dx, dg, db) = batch_norm_train_backward(
                    &x,
                    &d,
                    dims,
                    &[dims[0]],
                    &gamma,
                    &beta,
                    &stats,
                    1e-5,
                    relu,
                );
                let s = scale_shift(&x, dims, &gamma, &beta, relu);
                [y, stats.mean, stats.var, dx, dg, db, s].map(|v| bits(&v))
            };
            let base = baseline(run);
            assert_eq!(dispatched(run), base, "batch norm, relu {relu}");
            assert_eq!(avx2_only(run), base, "batch norm, relu {relu}");
        }
        x[17] = f32::NAN;
        x[18] = -90.0;
        let run = || [elu(&x), elu_backward(&x, &d)].map(|v| bits(&v));
        let base = baseline(run);
        assert_eq!(dispatched(run), base, "elu");
        assert_eq!(avx2_only(run), base, "elu");
    }

    /// Batch norm over groups of samples gives the bits of one call per group: the outputs and
    /// statistics of each group's samples, and dγ, dβ the sum of the groups' in group order.
    #[test]
    fn groups_give_the_bits_of_one_call_per_group() {
        use crate::simd::tests::bits;
        let (channels, hw, groups) = (3, 37, [2usize, 1, 3]);
        let per_image = channels * hw;
        let x = values(6 * per_image, 5);
        let d = values(x.len(), 6);
        let (gamma, beta) = (vec![0.7, 1.3, -0.9], vec![0.1, -0.2, 0.3]);
        for relu in [false, true] {
            let dims = [6, channels, hw];
            let (y, stats) = batch_norm_train(&x, dims, &groups, &gamma, &beta, 1e-5, relu);
            let (dx, dg, db) =
                batch_norm_train_backward(&x, &d, dims, &groups, &gamma, &beta, &stats, 1e-5, relu);
            let (mut dg_sum, mut db_sum) = (vec![0.0f32; channels], vec![0.0f32; channels]);
            let mut first = 0;
            for (g, &n) in groups.iter().enumerate() {
                let r = first * per_image..(first + n) * per_image;
                let dims_g = [n, channels, hw];
                let (yg, sg) =
                    batch_norm_train(&x[r.clone()], dims_g, &[n], &gamma, &beta, 1e-5, relu);
                let (dxg, dgg, dbg) = batch_norm_train_backward(
                    &x[r.clone()],
                    &d[r.clone()],
                    dims_g,
                    &[n],
                    &gamma,
                    &beta,
                    &sg,
                    1e-5,
                    relu,
                );
                let c = g * channels..(g + 1) * channels;
                assert_eq!(bits(&y[r.clone()]), bits(&yg), "y, group {g}, relu {relu}");
                assert_eq!(bits(&dx[r]), bits(&dxg), "dx, group {g}, relu {relu}");
                assert_eq!(
                    bits(&stats.mean[c.clone()]),
                    bits(&sg.mean),
                    "mean, group {g}"
                );
                assert_eq!(bits(&stats.var[c]), bits(&sg.var), "var, group {g}");
                for k in 0..channels {
                    dg_sum[k] += dgg[k];
                    db_sum[k] += dbg[k];
                }
                first += n;
            }
            assert_eq!(bits(&dg), bits(&dg_sum), "dgamma, relu {relu}");
            assert_eq!(bits(&db), bits(&db_sum), "dbeta, relu {relu}");
        }
    }

    #[test]
    #[should_panic(expected = "do not cover the batch")]
    fn groups_must_cover_the_batch() {
        let x = values(2 * 3 * 4, 1);
        let _ = batch_norm_train(&x, [2, 3, 4], &[1], &[1.0; 3], &[0.0; 3], 1e-5, false);
    }

    /// Central differences of `sum(y · w)` against the analytic gradients, with and without ReLU.
    #[test]
    fn batch_norm_gradients_match_finite_differences() {
        let dims = [3, 4, 10];
        let x = values(120, 1);
        let w = values(120, 2);
        let (gamma, beta) = (vec![0.7, 1.3, -0.9, 1.1], vec![0.1, -0.2, 0.3, 0.0]);
        for relu in [false, true] {
            let loss = |x: &[f32], g: &[f32], b: &[f32]| {
                let (y, _) = batch_norm_train(x, dims, &[dims[0]], g, b, 1e-5, relu);
                y.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
            };
            let (_, stats) = batch_norm_train(&x, dims, &[dims[0]], &gamma, &beta, 1e-5, relu);
            let (dx, dg, db) = batch_norm_train_backward(
                &x,
                &w,
                dims,
                &[dims[0]],
                &gamma,
                &beta,
                &stats,
                1e-5,
                relu,
            );
            let h = 1e-2f32;
            for i in [0, 7, 33, 61, 119] {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let fd = (loss(&xp, &gamma, &beta) - loss(&xm, &gamma, &beta)) / f64::from(2.0 * h);
                assert!(
                    (fd - f64::from(dx[i])).abs() < 2e-2,
                    "dx[{i}] relu {relu}: {fd} vs {}",
                    dx[i]
                );
            }
            for c in 0..4 {
                let (mut gp, mut gm) = (gamma.clone(), gamma.clone());
                gp[c] += h;
                gm[c] -= h;
                let fd = (loss(&x, &gp, &beta) - loss(&x, &gm, &beta)) / f64::from(2.0 * h);
                assert!(
                    (fd - f64::from(dg[c])).abs() < 2e-2,
                    "dgamma[{c}] relu {relu}"
                );
                let (mut bp, mut bm) = (beta.clone(), beta.clone());
                bp[c] += h;
                bm[c] -= h;
                let fd = (loss(&x, &gamma, &bp) - loss(&x, &gamma, &bm)) / f64::from(2.0 * h);
                assert!(
                    (fd - f64::from(db[c])).abs() < 2e-2,
                    "dbeta[{c}] relu {relu}"
                );
            }
        }
    }

    #[test]
    fn expm1_matches_f64_everywhere() {
        // Every 2⁻¹⁴ from −100 to 0, and tiny magnitudes down to 1e-30.
        let grid = (0..=100 << 14).map(|i| -(i as f32) / (1 << 14) as f32);
        let tiny = (0..=60).map(|e| -(10f32).powf(-(e as f32) / 2.0));
        for x in grid.chain(tiny) {
            let got = f64::from(expm1_nonpositive(x));
            let want = f64::from(x).exp_m1();
            let err = (got - want).abs() / want.abs().max(f64::MIN_POSITIVE);
            assert!(
                err < 1e-6,
                "expm1({x}) = {got}, want {want} (relative error {err:e})"
            );
        }
        assert_eq!(expm1_nonpositive(-1e4), -1.0);
        assert!(elu(&[f32::NAN])[0].is_nan());
    }

    #[test]
    fn elu_gradient_matches_finite_differences() {
        let x = values(50, 3);
        let y = elu(&x);
        let dx = elu_backward(&y, &[1.0; 50]);
        for (i, &v) in x.iter().enumerate() {
            let fd = ((v + 1e-3).max(0.0) + (v + 1e-3).min(0.0).exp_m1()
                - (v - 1e-3).max(0.0)
                - (v - 1e-3).min(0.0).exp_m1())
                / 2e-3;
            assert!((fd - dx[i]).abs() < 1e-2, "elu'({v}) = {} vs {fd}", dx[i]);
        }
    }
}
