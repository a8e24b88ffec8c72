//! Direct 3x3 convolution to one output channel: the depth decoder's disparity heads
//! (`dispconv`, 16 to 128 channels -> 1, reflection padding), forward and weight gradient.
//!
//! As im2col + gemm these are a product with `m = 1`: the col matrix (nine rows per input
//! channel) is written and read once for a single row of weights, which ran at 3-6% of the
//! product rate (`bench layers`, docs/benchmarks.md). Here each output row adds nine shifted
//! input rows per channel in vector loops, reading the input once; the weight gradient sums
//! `dy · x` shifted, per channel, into nine accumulator rows. The input gradient keeps its
//! path (a convolution of `dy`'s one channel, cheap already).
//!
//! The sums run over channels, then kernel rows, then kernel columns, as im2col's `K` index does,
//! but without fused multiply-adds and with the weight gradient's sum split by lanes, so the
//! results match im2col + gemm to rounding (tested), not to the bit.

use rayon::prelude::*;

use crate::conv_cpu::{Geometry, Padding};
use crate::simd::with_simd;

/// Whether `g` takes this path: one output channel, 3x3, stride 1, undilated, padding 1 on every
/// side, at least two rows and columns (reflection needs them), while the 3x3 fast paths are on
/// (`BASEBOOST_CONV=im2col` turns this one off with Winograd).
pub(crate) fn applies(g: &Geometry) -> bool {
    g.c_out == 1
        && g.kernel == [3, 3]
        && g.stride == [1, 1]
        && g.dilation == [1, 1]
        && g.padding == [(1, 1), (1, 1)]
        && g.in_hw[0] >= 2
        && g.in_hw[1] >= 2
        && crate::winograd::enabled()
}

/// The input row read at padded row `y + 1` (`y` from −1 to `h`), or `None` for a zero row.
fn source_row(y: isize, h: usize, mode: Padding) -> Option<usize> {
    let h = h as isize;
    let r = match (y, mode) {
        (y, _) if (0..h).contains(&y) => y,
        (_, Padding::Zeros) => return None,
        (-1, Padding::Reflect) => 1,
        (_, Padding::Reflect) => h - 2,
    };
    Some(r as usize)
}

/// `row` with one padded column on each side: `pad` `[w + 2]`.
fn pad_row(row: &[f32], mode: Padding, pad: &mut [f32]) {
    let w = row.len();
    pad[1..=w].copy_from_slice(row);
    (pad[0], pad[w + 1]) = match mode {
        Padding::Zeros => (0.0, 0.0),
        Padding::Reflect => (row[1], row[w - 2]),
    };
}

/// Forward convolution of a geometry that [`applies`], parallel over output rows.
///
/// # Shapes
/// `x` `[B, c_in, H, W]`, `weight` `[1, c_in, 3, 3]`, `bias` `[1]` -> `[B, 1, H, W]`.
pub(crate) fn forward(g: &Geometry, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    let [h, w] = g.in_hw;
    let plane = h * w;
    let b0 = bias.map_or(0.0, |b| b[0]);
    let mut out = vec![0.0f32; g.batch * plane];
    out.par_chunks_mut(w).enumerate().for_each_init(
        || vec![0.0f32; w + 2],
        |pad, (i, out_row)| {
            let (b, y) = (i / h, i % h);
            for c in 0..g.c_in {
                let src = &x[(b * g.c_in + c) * plane..][..plane];
                for ky in 0..3 {
                    let Some(r) = source_row(y as isize + ky as isize - 1, h, g.mode) else {
                        continue;
                    };
                    pad_row(&src[r * w..][..w], g.mode, pad);
                    let taps = &weight[c * 9 + ky * 3..][..3];
                    add_taps(out_row, pad, [taps[0], taps[1], taps[2]]);
                }
            }
            out_row.iter_mut().for_each(|v| *v += b0);
        },
    );
    out
}

with_simd! {
    /// `acc[x] += t0·pad[x] + t1·pad[x + 1] + t2·pad[x + 2]`, one tap at a time.
    fn add_taps(acc: &mut [f32], pad: &[f32], taps: [f32; 3]) {
        let n = acc.len();
        for (k, &t) in taps.iter().enumerate() {
            for (a, &v) in acc.iter_mut().zip(&pad[k..k + n]) {
                *a += t * v;
            }
        }
    }
}

/// Weight gradient of a geometry that [`applies`], parallel over input channels: per channel,
/// nine lane-wise accumulator rows over every image and row, summed at the end.
///
/// # Shapes
/// `x` `[B, c_in, H, W]`, `dy` `[B, 1, H, W]` -> `[1, c_in, 3, 3]`.
pub(crate) fn weight_grad(g: &Geometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let [h, w] = g.in_hw;
    let plane = h * w;
    let mut dw = vec![0.0f32; g.c_in * 9];
    dw.par_chunks_mut(9).enumerate().for_each(|(c, dw_c)| {
        let mut pad = vec![0.0f32; w + 2];
        let mut acc = vec![0.0f32; 9 * w];
        for b in 0..g.batch {
            let src = &x[(b * g.c_in + c) * plane..][..plane];
            let grad = &dy[b * plane..][..plane];
            for y in 0..h {
                let dy_row = &grad[y * w..][..w];
                for ky in 0..3 {
                    let Some(r) = source_row(y as isize + ky as isize - 1, h, g.mode) else {
                        continue;
                    };
                    pad_row(&src[r * w..][..w], g.mode, &mut pad);
                    add_products(&mut acc[ky * 3 * w..][..3 * w], dy_row, &pad);
                }
            }
        }
        for (d, row) in dw_c.iter_mut().zip(acc.chunks_exact(w)) {
            *d = row.iter().map(|&v| v as f64).sum::<f64>() as f32;
        }
    });
    dw
}

with_simd! {
    /// `acc[k·w + x] += dy[x]·pad[x + k]` for the three taps `k` of one kernel row.
    fn add_products(acc: &mut [f32], dy: &[f32], pad: &[f32]) {
        let w = dy.len();
        for k in 0..3 {
            let a = &mut acc[k * w..][..w];
            for ((a, &d), &v) in a.iter_mut().zip(dy).zip(&pad[k..k + w]) {
                *a += d * v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv_cpu::tests::values;
    use crate::conv_cpu::{forward_im2col, weight_grad_im2col};

    fn geometry(batch: usize, c_in: usize, in_hw: [usize; 2], mode: Padding) -> Geometry {
        Geometry {
            batch,
            c_in,
            in_hw,
            c_out: 1,
            kernel: [3, 3],
            stride: [1, 1],
            padding: [(1, 1), (1, 1)],
            dilation: [1, 1],
            mode,
        }
    }

    fn cases() -> Vec<Geometry> {
        let mut v = Vec::new();
        for mode in [Padding::Zeros, Padding::Reflect] {
            for (b, c, hw) in [
                (1, 1, [2, 2]),
                (2, 16, [5, 7]),
                (3, 32, [12, 40]),
                (1, 3, [33, 2]),
            ] {
                v.push(geometry(b, c, hw, mode));
            }
        }
        v
    }

    /// `|got − want| ≤ tol · (1 + |want|)` everywhere.
    fn assert_close(got: &[f32], want: &[f32], tol: f32, what: &str) {
        assert_eq!(got.len(), want.len(), "{what}");
        for (i, (a, b)) in got.iter().zip(want).enumerate() {
            assert!(
                (a - b).abs() <= tol * (1.0 + b.abs()),
                "{what} at {i}: {a} vs {b}"
            );
        }
    }

    #[test]
    fn forward_matches_im2col() {
        for g in cases() {
            let x = values(g.batch * g.c_in * g.in_hw[0] * g.in_hw[1], 1);
            let w = values(g.c_in * 9, 2);
            let bias = [0.3f32];
            let got = forward(&g, &x, &w, Some(&bias));
            let want = forward_im2col(&g, &x, &w, Some(&bias));
            // Sums of up to 288 products of values in [-0.5, 0.5), reordered roundings.
            assert_close(&got, &want, 1e-5, &format!("{g:?}"));
        }
    }

    #[test]
    fn weight_grad_matches_im2col() {
        for g in cases() {
            let n = g.batch * g.in_hw[0] * g.in_hw[1];
            let x = values(n * g.c_in, 3);
            let dy = values(n, 4);
            let got = weight_grad(&g, &x, &dy);
            let want = weight_grad_im2col(&g, &x, &dy);
            // Sums over up to 1440 positions; ours adds lane sums in f64.
            assert_close(&got, &want, 1e-5, &format!("{g:?}"));
        }
    }

    #[test]
    fn every_simd_version_gives_the_same_bits() {
        use crate::simd::tests::{avx2_only, baseline, bits, dispatched};
        let g = geometry(2, 16, [9, 37], Padding::Reflect);
        let x = values(2 * 16 * 9 * 37, 5);
        let w = values(16 * 9, 6);
        let dy = values(2 * 9 * 37, 7);
        let run = || {
            let y = forward(&g, &x, &w, Some(&[0.1]));
            (bits(&y), bits(&weight_grad(&g, &x, &dy)))
        };
        let base = baseline(run);
        assert_eq!(dispatched(run), base);
        assert_eq!(avx2_only(run), base);
    }
}
