//! Max pooling and the depth decoder's "upsample x2 + concatenate", on contiguous f32 slices.
//!
//! burn-flex's max pool with its backward took about 37 ms on the ResNet stem's `[1, 64, 96, 320]`
//! (PyTorch: a few), and the decoder's nearest upsampling followed by `cat` makes two full copies
//! forward and two backward (a slice of a zero tensor per input). Here each is one pass each way,
//! parallel over `(image, channel)` planes.

use rayon::prelude::*;

use crate::simd::with_simd;

/// A max pool's window: kernel, stride and symmetric zero-free padding (padded taps are skipped,
/// as PyTorch's `-inf` padding does), dilation 1, floor mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolWindow {
    /// Kernel (rows, columns).
    pub kernel: [usize; 2],
    /// Stride (rows, columns).
    pub stride: [usize; 2],
    /// Padding on each side (rows, columns).
    pub padding: [usize; 2],
}

impl PoolWindow {
    /// Output size of an `[h, w]` plane, or `None` when the window does not fit or the padding is
    /// at least the kernel's half (PyTorch refuses that too: a window could be all padding).
    pub fn out_hw(&self, [h, w]: [usize; 2]) -> Option<[usize; 2]> {
        let axis = |n: usize, k: usize, s: usize, p: usize| {
            (k > 0 && s > 0 && 2 * p <= k && n + 2 * p >= k).then(|| (n + 2 * p - k) / s + 1)
        };
        Some([
            axis(h, self.kernel[0], self.stride[0], self.padding[0])?,
            axis(w, self.kernel[1], self.stride[1], self.padding[1])?,
        ])
    }

    /// Each output column's window `[start, end)` of input columns, clipped to the plane.
    fn col_windows(&self, w: usize, ow: usize) -> Vec<(usize, usize)> {
        (0..ow)
            .map(|ox| {
                let x0 = (ox * self.stride[1]) as isize - self.padding[1] as isize;
                let end = ((x0 + self.kernel[1] as isize) as usize).min(w);
                (x0.max(0) as usize, end)
            })
            .collect()
    }

    /// Input rows `[start, end)` of output row `oy`'s windows, clipped to the plane.
    fn row_window(&self, h: usize, oy: usize) -> (usize, usize) {
        let y0 = (oy * self.stride[0]) as isize - self.padding[0] as isize;
        let end = ((y0 + self.kernel[0] as isize) as usize).min(h);
        (y0.max(0) as usize, end)
    }

    /// The in-plane index of the first element (row-major window order, PyTorch's choice on
    /// ties) of window `(rows, cols)` that equals its maximum `max` (NaN matches NaN). Taps are
    /// compared independently and the last match in reverse order is kept, with selects: which
    /// tap wins is unpredictable on real feature maps, so a branch would mostly mispredict.
    #[inline]
    fn first_max(
        plane: &[f32],
        w: usize,
        rows: (usize, usize),
        cols: (usize, usize),
        max: f32,
    ) -> usize {
        let mut at = rows.0 * w + cols.0;
        for y in (rows.0..rows.1).rev() {
            for x in (cols.0..cols.1).rev() {
                let v = plane[y * w + x];
                let hit = v == max || (v.is_nan() && max.is_nan());
                at = if hit { y * w + x } else { at };
            }
        }
        at
    }
}

/// `a` if it is larger or NaN, else `b`: a max that propagates NaN like PyTorch's pool.
#[inline]
fn max_nan(a: f32, b: f32) -> f32 {
    if a > b || a.is_nan() { a } else { b }
}

/// Max pooling forward.
///
/// # Shapes
/// `x` `[planes, H, W]` (flat, `planes = B·C`) -> `[planes, out_h, out_w]`.
///
/// # Panics
/// If the window does not fit (`out_hw` is `None`).
pub fn max_pool(win: &PoolWindow, x: &[f32], hw: [usize; 2]) -> Vec<f32> {
    let [oh, ow] = win.out_hw(hw).expect("pool window fits the plane");
    let plane_len = hw[0] * hw[1];
    let mut out = vec![0.0; x.len() / plane_len * oh * ow];
    let w = hw[1];
    let cols = win.col_windows(w, ow);
    out.par_chunks_mut(oh * ow)
        .zip(x.par_chunks(plane_len))
        .for_each_init(
            || vec![0.0f32; w],
            |column_max, (dst, plane)| {
                for (oy, dst_row) in dst.chunks_mut(ow).enumerate() {
                    // The maximum over the window's rows first (vectorises), then along the row.
                    let (r0, r1) = win.row_window(hw[0], oy);
                    column_max.copy_from_slice(&plane[r0 * w..(r0 + 1) * w]);
                    for y in r0 + 1..r1 {
                        for (m, &v) in column_max.iter_mut().zip(&plane[y * w..(y + 1) * w]) {
                            *m = max_nan(v, *m);
                        }
                    }
                    for (d, &(c0, c1)) in dst_row.iter_mut().zip(&cols) {
                        *d = column_max[c0 + 1..c1]
                            .iter()
                            .fold(column_max[c0], |m, &v| max_nan(v, m));
                    }
                }
            },
        );
    out
}

/// Max pooling backward: each output gradient goes to the first maximum of its window in `x`.
///
/// # Shapes
/// `x` `[planes, H, W]`, the forward's output `y` and `grad` `[planes, out_h, out_w]` ->
/// `[planes, H, W]`.
pub fn max_pool_backward(
    win: &PoolWindow,
    x: &[f32],
    hw: [usize; 2],
    y: &[f32],
    grad: &[f32],
) -> Vec<f32> {
    let [oh, ow] = win.out_hw(hw).expect("pool window fits the plane");
    let (plane_len, w) = (hw[0] * hw[1], hw[1]);
    let cols = win.col_windows(w, ow);
    let stem = win.kernel == [3, 3] && win.stride == [2, 2] && win.padding == [1, 1];
    // Each task zeroes its own planes just before adding into them, while they are in cache:
    // zeroed up front (one thread, tens of MB) they were cold again by the time of the adds.
    let mut dx: Vec<f32> = Vec::with_capacity(x.len());
    dx.spare_capacity_mut()[..x.len()]
        .par_chunks_mut(plane_len)
        .zip(x.par_chunks(plane_len))
        .zip(y.par_chunks(oh * ow).zip(grad.par_chunks(oh * ow)))
        .for_each_init(StemRows::default, |rows, ((dst, plane), (y, g))| {
            let dst = zeroed(dst);
            if stem {
                // Outputs in row-major order, as below, so the sums are the same.
                for (&i, &gv) in rows.first_max(plane, hw, y, ow).iter().zip(g) {
                    dst[i as usize] += gv;
                }
                return;
            }
            for (oy, (y_row, g_row)) in y.chunks(ow).zip(g.chunks(ow)).enumerate() {
                let window = win.row_window(hw[0], oy);
                for ((&max, &gv), &c) in y_row.iter().zip(g_row).zip(&cols) {
                    dst[PoolWindow::first_max(plane, w, window, c, max)] += gv;
                }
            }
        });
    // SAFETY: the planes cover the whole length, and every task zeroed its planes (a task that
    // panicked would not get here).
    unsafe { dx.set_len(x.len()) };
    dx
}

/// `buf` set to zeros, as the initialised slice it then is.
fn zeroed(buf: &mut [std::mem::MaybeUninit<f32>]) -> &mut [f32] {
    for v in buf.iter_mut() {
        v.write(0.0);
    }
    // SAFETY: every element was just written, and `MaybeUninit<f32>` has `f32`'s layout.
    unsafe { &mut *(buf as *mut [std::mem::MaybeUninit<f32>] as *mut [f32]) }
}

/// [`PoolWindow::first_max`] of every output of one plane for the ResNet stem's window (3x3,
/// stride 2, padding 1), in vector loops: the plane is split into its even and odd columns, so
/// that the taps of consecutive outputs are consecutive (output `ox` reads columns `2ox − 1`,
/// `2ox` and `2ox + 1`: odd `ox − 1`, even `ox`, odd `ox`). The taps are visited in the same
/// reverse order with the same test, so the same maximum is found. Buffers kept between planes.
#[derive(Default)]
struct StemRows {
    even: Vec<f32>,
    odd: Vec<f32>,
    at: Vec<u32>,
}

impl StemRows {
    /// The in-plane index of each output's first maximum: `plane` `[h, w]`, `max` the outputs
    /// `[oh, ow]` -> one index per output, `[oh, ow]`.
    fn first_max(&mut self, plane: &[f32], [h, w]: [usize; 2], max: &[f32], ow: usize) -> &[u32] {
        let (we, wo) = (w.div_ceil(2), w / 2);
        self.even.resize(h * we, 0.0);
        self.odd.resize(h * wo, 0.0);
        self.at.resize(max.len(), 0);
        split_columns(plane, w, &mut self.even, &mut self.odd);
        stem_first_max(&self.even, &self.odd, [h, w], max, ow, &mut self.at);
        &self.at
    }
}

with_simd! {
    /// `plane` `[h, w]` -> its even columns `[h, ⌈w/2⌉]` and odd columns `[h, ⌊w/2⌋]`.
    fn split_columns(plane: &[f32], w: usize, even: &mut [f32], odd: &mut [f32]) {
        let (we, wo) = (w.div_ceil(2), w / 2);
        for (r, row) in plane.chunks_exact(w).enumerate() {
            let (e, o) = (&mut even[r * we..][..we], &mut odd[r * wo..][..wo]);
            for (j, (e, o)) in e.iter_mut().zip(o.iter_mut()).enumerate() {
                *e = row[2 * j];
                *o = row[2 * j + 1];
            }
            if we > wo {
                e[wo] = row[2 * wo];
            }
        }
    }
}

with_simd! {
    /// The first maximum's index of every output (see [`StemRows`]): `at[oy·ow + ox]`.
    fn stem_first_max(even: &[f32], odd: &[f32], hw: [usize; 2], max: &[f32], ow: usize, at: &mut [u32]) {
        let [h, w] = hw;
        let (we, wo) = (w.div_ceil(2), w / 2);
        for (oy, (at, max)) in at.chunks_exact_mut(ow).zip(max.chunks_exact(ow)).enumerate() {
            let (r0, r1) = ((2 * oy).saturating_sub(1), (2 * oy + 2).min(h));
            for r in (r0..r1).rev() {
                let (e, o) = (&even[r * we..][..we], &odd[r * wo..][..wo]);
                let base = (r * w) as u32;
                // Columns 2ox + 1, then 2ox, then 2ox − 1.
                let n = wo.min(ow);
                select_hits(&mut at[..n], &o[..n], &max[..n], base + 1);
                select_hits(at, &e[..ow], max, base);
                let n = (ow - 1).min(wo);
                select_hits(&mut at[1..][..n], &o[..n], &max[1..][..n], base + 1);
            }
        }
    }
}

/// `at[i] = first + 2i` where `taps[i]` equals `max[i]` (NaN matches NaN), else unchanged.
#[inline(always)]
fn select_hits(at: &mut [u32], taps: &[f32], max: &[f32], first: u32) {
    for (i, ((a, &v), &m)) in at.iter_mut().zip(taps).zip(max).enumerate() {
        let hit = v == m || (v.is_nan() && m.is_nan());
        *a = if hit { first + 2 * i as u32 } else { *a };
    }
}

/// `cat([upsample_nearest_x2(x), skip], dim = 1)` in one pass.
///
/// # Shapes
/// `x` `[B, c_x, H, W]`, `skip` `[B, c_skip, 2H, 2W]` (`c_skip` may be 0) ->
/// `[B, c_x + c_skip, 2H, 2W]`.
pub fn upsample_cat(
    x: &[f32],
    skip: &[f32],
    [b, c_x, h, w]: [usize; 4],
    c_skip: usize,
) -> Vec<f32> {
    let (plane, up) = (h * w, 4 * h * w);
    let mut out = vec![0.0; b * (c_x + c_skip) * up];
    out.par_chunks_mut(up).enumerate().for_each(|(i, dst)| {
        let (bi, c) = (i / (c_x + c_skip), i % (c_x + c_skip));
        if c < c_x {
            let src = &x[(bi * c_x + c) * plane..][..plane];
            for (y, row) in src.chunks(w).enumerate() {
                let (top, bottom) = dst[2 * y * 2 * w..(2 * y + 2) * 2 * w].split_at_mut(2 * w);
                for (pair, &v) in top.chunks_exact_mut(2).zip(row) {
                    pair[0] = v;
                    pair[1] = v;
                }
                bottom.copy_from_slice(top);
            }
        } else {
            dst.copy_from_slice(&skip[(bi * c_skip + c - c_x) * up..][..up]);
        }
    });
    out
}

/// Gradients of [`upsample_cat`]: each `x` element gets the sum of its 2x2 block, `skip` its
/// channels' slice.
///
/// # Shapes
/// `grad` `[B, c_x + c_skip, 2H, 2W]` -> (`[B, c_x, H, W]`, `[B, c_skip, 2H, 2W]`).
pub fn upsample_cat_backward(
    grad: &[f32],
    [b, c_x, h, w]: [usize; 4],
    c_skip: usize,
) -> (Vec<f32>, Vec<f32>) {
    let (plane, up) = (h * w, 4 * h * w);
    let mut dx = vec![0.0; b * c_x * plane];
    let mut dskip = vec![0.0; b * c_skip * up];
    let channels = c_x + c_skip;
    dx.par_chunks_mut(plane).enumerate().for_each(|(i, dst)| {
        let (bi, c) = (i / c_x, i % c_x);
        let src = &grad[(bi * channels + c) * up..][..up];
        for (y, row) in dst.chunks_mut(w).enumerate() {
            let top = &src[2 * y * 2 * w..][..2 * w];
            let bottom = &src[(2 * y + 1) * 2 * w..][..2 * w];
            for (x, d) in row.iter_mut().enumerate() {
                *d = (top[2 * x] + top[2 * x + 1]) + (bottom[2 * x] + bottom[2 * x + 1]);
            }
        }
    });
    dskip.par_chunks_mut(up).enumerate().for_each(|(i, dst)| {
        let (bi, c) = (i / c_skip, i % c_skip);
        dst.copy_from_slice(&grad[(bi * channels + c_x + c) * up..][..up]);
    });
    (dx, dskip)
}

#[cfg(test)]
mod tests {
    use super::*;

    const STEM: PoolWindow = PoolWindow {
        kernel: [3, 3],
        stride: [2, 2],
        padding: [1, 1],
    };

    #[test]
    fn max_pool_takes_the_window_maximum_and_skips_padding() {
        // A 1x4x5 plane of negative values: zero padding would win everywhere on the border.
        let x: Vec<f32> = (0..20).map(|i| -((i * 7 % 11) as f32) - 1.0).collect();
        let out = max_pool(&STEM, &x, [4, 5]);
        assert_eq!(STEM.out_hw([4, 5]), Some([2, 3]));
        for oy in 0..2usize {
            for ox in 0..3usize {
                let mut want = f32::NEG_INFINITY;
                for y in (2 * oy).saturating_sub(1)..(2 * oy + 2).min(4) {
                    for x_ in (2 * ox).saturating_sub(1)..(2 * ox + 2).min(5) {
                        want = want.max(x[y * 5 + x_]);
                    }
                }
                assert_eq!(out[oy * 3 + ox], want, "output ({oy}, {ox})");
            }
        }
    }

    #[test]
    fn max_pool_backward_routes_to_the_first_maximum() {
        // All equal: every window's gradient goes to its first (top-left in-plane) element.
        let x = vec![1.0f32; 16];
        let g: Vec<f32> = (1..=4).map(|v| v as f32).collect();
        let dx = max_pool_backward(&STEM, &x, [4, 4], &max_pool(&STEM, &x, [4, 4]), &g);
        let mut want = vec![0.0f32; 16];
        // Windows start at rows/cols -1, 1 -> first in-plane element (0 or 1).
        want[0] = 1.0;
        want[1] = 2.0;
        want[4] = 3.0;
        want[5] = 4.0;
        assert_eq!(dx, want);
    }

    /// The stem's vector path against the per-window search it replaces, on planes with ties,
    /// NaNs, signed zeros and odd and even sides, in every SIMD version.
    #[test]
    fn the_stem_path_routes_like_the_window_search() {
        use crate::simd::tests::{avx2_only, baseline, bits, dispatched};
        for hw in [[4, 4], [5, 7], [7, 6], [1, 1], [2, 9], [32, 96]] {
            let planes = 3;
            let n = hw[0] * hw[1];
            let x: Vec<f32> = (0..planes * n)
                .map(|i| match i % 13 {
                    0 => f32::NAN,
                    1 => -0.0,
                    2 => 0.0,
                    k => ((i * 7 + k) % 5) as f32 - 2.0,
                })
                .collect();
            let y = max_pool(&STEM, &x, hw);
            let g: Vec<f32> = (0..y.len()).map(|i| 1.0 + (i % 7) as f32 * 0.25).collect();
            let [oh, ow] = STEM.out_hw(hw).unwrap();
            let cols = STEM.col_windows(hw[1], ow);
            let mut want = vec![0.0f32; x.len()];
            for p in 0..planes {
                let plane = &x[p * n..][..n];
                for oy in 0..oh {
                    let rows = STEM.row_window(hw[0], oy);
                    for (ox, &c) in cols.iter().enumerate() {
                        let o = (p * oh + oy) * ow + ox;
                        let at = PoolWindow::first_max(plane, hw[1], rows, c, y[o]);
                        want[p * n + at] += g[o];
                    }
                }
            }
            let run = || max_pool_backward(&STEM, &x, hw, &y, &g);
            for got in [baseline(run), avx2_only(run), dispatched(run)] {
                assert_eq!(bits(&got), bits(&want), "{hw:?}");
            }
        }
    }

    #[test]
    fn windows_that_could_be_all_padding_are_refused() {
        let bad = PoolWindow {
            padding: [2, 2],
            ..STEM
        };
        assert_eq!(bad.out_hw([8, 8]), None);
    }

    #[test]
    fn upsample_cat_and_its_backward_are_adjoint() {
        let dims = [2, 3, 2, 3];
        let c_skip = 2;
        let x: Vec<f32> = (0..36).map(|i| (i as f32 * 0.37).sin()).collect();
        let skip: Vec<f32> = (0..2 * 2 * 24).map(|i| (i as f32 * 0.11).cos()).collect();
        let y = upsample_cat(&x, &skip, dims, c_skip);
        assert_eq!(y.len(), 2 * 5 * 24);
        // Nearest: output (c, 2i + a, 2j + b) = x(c, i, j); then the skip channels unchanged.
        assert_eq!(y[(5 + 1) * 24 + 3 * 6 + 5], x[(3 + 1) * 6 + 3 + 2]);
        assert_eq!(&y[(5 + 3) * 24..(5 + 4) * 24], &skip[2 * 24..3 * 24]);
        // <upsample_cat(x, s), g> = <x, dx> + <s, ds> for any g.
        let g: Vec<f32> = (0..y.len()).map(|i| (i as f32 * 0.53).sin()).collect();
        let (dx, ds) = upsample_cat_backward(&g, dims, c_skip);
        let lhs: f64 = y.iter().zip(&g).map(|(a, b)| (a * b) as f64).sum();
        let rhs: f64 = x.iter().zip(&dx).map(|(a, b)| (a * b) as f64).sum::<f64>()
            + skip
                .iter()
                .zip(&ds)
                .map(|(a, b)| (a * b) as f64)
                .sum::<f64>();
        assert!((lhs - rhs).abs() < 1e-4, "{lhs} vs {rhs}");
    }
}
