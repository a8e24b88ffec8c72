//! Bilinear grid sampling with border padding and corner-aligned coordinates
//! (`F.grid_sample(x, grid, "bilinear", "border", align_corners=True)`), forward and both
//! gradients, on contiguous slices.
//!
//! Why: on an autodiff device burn 0.22 records grid sampling as its generic composition
//! (index arithmetic, four `gather`s, masks, products), and its backward is the backward of each
//! of those ops: a training step spent more time there than in SSIM. Here each pass is one sweep:
//! the four corner taps of a pixel are found once and reused for every channel.
//!
//! Conventions are PyTorch's CPU kernel's: `ix = (gx + 1)·(W − 1)/2` clipped to `[0, W − 1]`;
//! the clip's derivative is 1 strictly inside `(0, W − 1)` and 0 on and beyond the border
//! ("borders are out of bounds"), so a coordinate that lands on the last column or row has no
//! coordinate gradient. A corner outside the image (the right or lower neighbour of a pixel on
//! the last column or row) has weight 0. A non-finite coordinate samples the border.
//!
//! The per-pixel loops go through [`with_simd`]: at the x86-64 baseline `floor` is a call into
//! libm for every coordinate, with AVX2 or AVX-512 one instruction, and the three passes of a
//! 4x3x192x640 training step took 30% less time (docs/benchmarks.md, 2026-12-25). The
//! arithmetic is the same in every version, so they give the same bits (tested).

use rayon::prelude::*;

use crate::simd::with_simd;

/// Sizes of one sampling: `source` `[batch, channels, src_hw]`, `grid` `[batch, out_hw, 2]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridDims {
    /// Images.
    pub batch: usize,
    /// Channels of the source (and of the output).
    pub channels: usize,
    /// Source height and width.
    pub src_hw: [usize; 2],
    /// Output (grid) height and width.
    pub out_hw: [usize; 2],
}

impl GridDims {
    fn out_plane(&self) -> usize {
        self.out_hw[0] * self.out_hw[1]
    }

    fn src_plane(&self) -> usize {
        self.src_hw[0] * self.src_hw[1]
    }
}

/// The bilinear taps of one output pixel.
#[derive(Debug, Clone, Copy, Default)]
struct Tap {
    /// Index of the upper-left corner in the source plane.
    base: usize,
    /// Offset of the right neighbour: 1, or 0 when it lies outside (its weight is then 0).
    dx: usize,
    /// Offset of the lower neighbour: the row length, or 0 when it lies outside.
    dy: usize,
    /// Fractional position inside the cell, along x and y.
    tx: f32,
    ty: f32,
    /// d(pixel coordinate)/d(normalised coordinate) through the clip, along x and y.
    dix: f32,
    diy: f32,
}

/// One axis: clipped pixel coordinate, its lower cell index, whether the upper neighbour
/// exists, and the derivative of the clipped coordinate.
#[inline(always)]
fn axis(g: f32, size: usize) -> (usize, bool, f32, f32) {
    let max = (size - 1) as f32;
    let scale = max / 2.0;
    let raw = (g + 1.0) * scale;
    // `max`/`min` map NaN to the bound, so every index stays inside the plane.
    let clipped = raw.max(0.0).min(max);
    let lower = clipped.floor();
    let i = lower as usize;
    let inside = raw > 0.0 && raw < max;
    (
        i,
        i + 1 < size,
        clipped - lower,
        if inside { scale } else { 0.0 },
    )
}

#[inline(always)]
fn tap(gx: f32, gy: f32, [hs, ws]: [usize; 2]) -> Tap {
    let (x0, has_x1, tx, dix) = axis(gx, ws);
    let (y0, has_y1, ty, diy) = axis(gy, hs);
    Tap {
        base: y0 * ws + x0,
        dx: usize::from(has_x1),
        dy: if has_y1 { ws } else { 0 },
        tx,
        ty,
        dix,
        diy,
    }
}

impl Tap {
    /// Corner weights: upper-left, upper-right, lower-left, lower-right.
    #[inline(always)]
    fn weights(&self) -> [f32; 4] {
        let (ex, sy) = (1.0 - self.tx, 1.0 - self.ty);
        [ex * sy, self.tx * sy, ex * self.ty, self.tx * self.ty]
    }

    /// Corner values of one source plane (an absent corner reads the upper-left one; its weight
    /// is 0).
    #[inline(always)]
    fn corners(&self, plane: &[f32]) -> [f32; 4] {
        let i = self.base;
        [
            plane[i],
            plane[i + self.dx],
            plane[i + self.dy],
            plane[i + self.dx + self.dy],
        ]
    }

    /// Corner values with PyTorch's zero for a corner outside the image (needed for the
    /// coordinate gradient, where the values enter as differences).
    #[inline(always)]
    fn corners_or_zero(&self, plane: &[f32]) -> [f32; 4] {
        let [a, b, c, d] = self.corners(plane);
        let (has_x, has_y) = (self.dx != 0, self.dy != 0);
        [
            a,
            if has_x { b } else { 0.0 },
            if has_y { c } else { 0.0 },
            if has_x && has_y { d } else { 0.0 },
        ]
    }
}

/// Taps of every output pixel, `[batch, out_h·out_w]`.
fn taps(d: &GridDims, grid: &[f32]) -> Vec<Tap> {
    let n = d.batch * d.out_plane();
    assert_eq!(grid.len(), 2 * n, "grid is [B, H, W, 2]");
    let mut taps = vec![Tap::default(); n];
    taps.par_chunks_mut(4096)
        .zip(grid.par_chunks(2 * 4096))
        .for_each(|(t, g)| taps_run(d, g, t));
    taps
}

with_simd! {
    /// The taps of a run of pixels: `grid` `[n, 2]` -> `taps` `[n]`.
    fn taps_run(d: &GridDims, grid: &[f32], taps: &mut [Tap]) {
        for (t, g) in taps.iter_mut().zip(grid.chunks_exact(2)) {
            *t = tap(g[0], g[1], d.src_hw);
        }
    }
}

/// Rows of output per task inside one plane: enough work per task, several tasks per plane
/// (a batch-1, 3-channel image has fewer planes than a machine has threads to spare).
fn rows_per_task(d: &GridDims) -> usize {
    (8192 / d.out_hw[1].max(1)).clamp(1, d.out_hw[0].max(1))
}

/// Samples `source` at `grid`. Each task owns a range of output pixels of one image in all its
/// channels, so a pixel's taps are found once and used right away (a taps array of the whole
/// batch was 40 bytes per pixel, 20 MB at 4x192x640, read once per channel: the forward at
/// batch 4 took 5x its batch-1 time).
///
/// # Shapes
/// `source` `[B, C, Hs, Ws]`, `grid` `[B, H, W, 2]` (x, y in `[-1, 1]`) -> `[B, C, H, W]`.
pub fn forward(d: &GridDims, source: &[f32], grid: &[f32]) -> Vec<f32> {
    let (hw, shw, c) = (d.out_plane(), d.src_plane(), d.channels);
    assert_eq!(source.len(), d.batch * c * shw, "source is [B, C, Hs, Ws]");
    assert_eq!(grid.len(), 2 * d.batch * hw, "grid is [B, H, W, 2]");
    let mut out = vec![0.0f32; d.batch * c * hw];
    if out.is_empty() {
        return out;
    }
    let chunk = (rows_per_task(d) * d.out_hw[1]).max(1);
    let mut tasks = Vec::new();
    for (b, out_b) in out.chunks_mut(c * hw).enumerate() {
        let mut parts: Vec<Vec<&mut [f32]>> = (0..hw.div_ceil(chunk)).map(|_| Vec::new()).collect();
        for plane in out_b.chunks_mut(hw) {
            for (part, dst) in parts.iter_mut().zip(plane.chunks_mut(chunk)) {
                part.push(dst);
            }
        }
        tasks.extend(parts.into_iter().enumerate().map(|(i, part)| (b, i, part)));
    }
    tasks.into_par_iter().for_each(|(b, i, mut planes)| {
        let src = &source[b * c * shw..][..c * shw];
        let grid = &grid[2 * (b * hw + i * chunk)..][..2 * planes[0].len()];
        forward_run(d, src, grid, &mut planes);
    });
    out
}

with_simd! {
    /// [`forward`] of a run of pixels of one image: `src` `[C, Hs, Ws]`, `grid` `[n, 2]` ->
    /// `planes`, the run's `n` pixels in each of the `C` output planes.
    fn forward_run(d: &GridDims, src: &[f32], grid: &[f32], planes: &mut [&mut [f32]]) {
        let shw = d.src_plane();
        for (p, g) in grid.chunks_exact(2).enumerate() {
            let t = tap(g[0], g[1], d.src_hw);
            let [wa, wb, wc, we] = t.weights();
            for (dst, plane) in planes.iter_mut().zip(src.chunks_exact(shw)) {
                let [a, r, l, e] = t.corners(plane);
                dst[p] = wa * a + wb * r + wc * l + we * e;
            }
        }
    }
}

/// Gradient with respect to the grid.
///
/// # Shapes
/// `source` `[B, C, Hs, Ws]`, `grid` `[B, H, W, 2]`, `grad` `[B, C, H, W]` -> `[B, H, W, 2]`.
pub fn grid_grad(d: &GridDims, source: &[f32], grid: &[f32], grad: &[f32]) -> Vec<f32> {
    let (hw, shw, c) = (d.out_plane(), d.src_plane(), d.channels);
    assert_eq!(grad.len(), d.batch * c * hw, "grad is [B, C, H, W]");
    assert_eq!(grid.len(), 2 * d.batch * hw, "grid is [B, H, W, 2]");
    let mut out = vec![0.0f32; 2 * d.batch * hw];
    let chunk = (rows_per_task(d) * d.out_hw[1]).max(1);
    out.par_chunks_mut(2 * hw.max(1))
        .zip(grid.par_chunks(2 * hw.max(1)))
        .enumerate()
        .for_each(|(b, (out, grid))| {
            out.par_chunks_mut(2 * chunk)
                .zip(grid.par_chunks(2 * chunk))
                .enumerate()
                .for_each(|(i, (out, grid))| {
                    let source = &source[b * c * shw..][..c * shw];
                    let grad = &grad[b * c * hw..][..c * hw];
                    grid_grad_run(d, source, grad, i * chunk, grid, out);
                });
        });
    out
}

with_simd! {
    /// [`grid_grad`] of a run of pixels of one image, from pixel `first` on: `source` `[C, Hs,
    /// Ws]`, `grad` `[C, H, W]`, `grid` `[n, 2]` -> `out` `[n, 2]`.
    fn grid_grad_run(d: &GridDims, source: &[f32], grad: &[f32], first: usize, grid: &[f32], out: &mut [f32]) {
        let (hw, shw) = (d.out_plane(), d.src_plane());
        let pixels = out.chunks_exact_mut(2).zip(grid.chunks_exact(2));
        for (p, (o, g)) in pixels.enumerate() {
            let t = tap(g[0], g[1], d.src_hw);
            let (mut gx, mut gy) = (0.0f32, 0.0f32);
            for ch in 0..d.channels {
                let [a, r, l, e] = t.corners_or_zero(&source[ch * shw..][..shw]);
                let go = grad[ch * hw + first + p];
                gx += ((r - a) * (1.0 - t.ty) + (e - l) * t.ty) * go;
                gy += ((l - a) * (1.0 - t.tx) + (e - r) * t.tx) * go;
            }
            o[0] = gx * t.dix;
            o[1] = gy * t.diy;
        }
    }
}

/// Gradient with respect to the source: each output gradient scattered onto its four corners.
///
/// # Shapes
/// `grid` `[B, H, W, 2]`, `grad` `[B, C, H, W]` -> `[B, C, Hs, Ws]`.
pub fn source_grad(d: &GridDims, grid: &[f32], grad: &[f32]) -> Vec<f32> {
    let (hw, shw) = (d.out_plane(), d.src_plane());
    assert_eq!(
        grad.len(),
        d.batch * d.channels * hw,
        "grad is [B, C, H, W]"
    );
    let taps = taps(d, grid);
    let mut out = vec![0.0f32; d.batch * d.channels * shw];
    // One plane per task: taps of different pixels may share corners.
    out.par_chunks_mut(shw.max(1))
        .enumerate()
        .for_each(|(plane, dst)| {
            let taps = &taps[(plane / d.channels) * hw..][..hw];
            scatter_plane(taps, &grad[plane * hw..][..hw], dst);
        });
    out
}

with_simd! {
    /// [`source_grad`] of one plane: `grad` `[H·W]` scattered through `taps` onto `dst`
    /// `[Hs·Ws]`.
    fn scatter_plane(taps: &[Tap], grad: &[f32], dst: &mut [f32]) {
        for (t, &g) in taps.iter().zip(grad) {
            let [wa, wb, wc, we] = t.weights();
            let i = t.base;
            dst[i] += wa * g;
            dst[i + t.dx] += wb * g;
            dst[i + t.dy] += wc * g;
            dst[i + t.dx + t.dy] += we * g;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dims() -> GridDims {
        GridDims {
            batch: 2,
            channels: 3,
            src_hw: [5, 7],
            out_hw: [4, 6],
        }
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        // A fixed pseudo-random sequence in [-1, 1): enough to exercise every branch.
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    /// Grid points inside the image and away from cell edges (where the sampling has kinks), so
    /// central differences see one smooth piece.
    fn inner_grid(d: &GridDims) -> Vec<f32> {
        let u = values(4 * d.batch * d.out_plane(), 7);
        u.chunks_exact(2)
            .enumerate()
            .map(|(i, r)| {
                let size = if i % 2 == 0 { d.src_hw[1] } else { d.src_hw[0] };
                let cells = (size - 1) as f32;
                // A cell index from r[0], a fraction in [0.2, 0.8] from r[1].
                let cell = ((r[0] * 0.5 + 0.5) * cells).floor().min(cells - 1.0);
                let pixel = cell + 0.5 + 0.3 * r[1];
                2.0 * pixel / cells - 1.0
            })
            .collect()
    }

    fn loss(d: &GridDims, src: &[f32], grid: &[f32], w: &[f32]) -> f64 {
        forward(d, src, grid)
            .iter()
            .zip(w)
            .map(|(&a, &b)| f64::from(a) * f64::from(b))
            .sum()
    }

    #[test]
    fn corners_of_the_grid_read_corner_pixels() {
        let d = GridDims {
            batch: 1,
            channels: 1,
            src_hw: [2, 3],
            out_hw: [1, 4],
        };
        let src = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        // (-1,-1), (1,-1), (1,1), and far outside (border padding clamps to the last pixel).
        let grid = [-1.0, -1.0, 1.0, -1.0, 1.0, 1.0, 9.0, 9.0];
        assert_eq!(forward(&d, &src, &grid), vec![1.0, 3.0, 6.0, 6.0]);
    }

    #[test]
    fn gradients_match_finite_differences() {
        let d = dims();
        let src = values(d.batch * d.channels * d.src_plane(), 3);
        let grid = inner_grid(&d);
        let w = values(d.batch * d.channels * d.out_plane(), 11);
        let eps = 1e-3f32;
        let gg = grid_grad(&d, &src, &grid, &w);
        for i in 0..grid.len() {
            let (mut up, mut down) = (grid.clone(), grid.clone());
            up[i] += eps;
            down[i] -= eps;
            let fd = (loss(&d, &src, &up, &w) - loss(&d, &src, &down, &w)) / (2.0 * f64::from(eps));
            assert!(
                (fd - f64::from(gg[i])).abs() < 2e-3 * (1.0 + fd.abs()),
                "grid {i}: {fd} vs {}",
                gg[i]
            );
        }
        // The output is linear in the source: the gradient is exact.
        let gs = source_grad(&d, &grid, &w);
        for i in 0..src.len() {
            let mut up = src.clone();
            up[i] += 1.0;
            let fd = loss(&d, &up, &grid, &w) - loss(&d, &src, &grid, &w);
            assert!((fd - f64::from(gs[i])).abs() < 1e-4, "source {i}");
        }
    }

    #[test]
    fn every_simd_version_gives_the_same_bits() {
        use crate::simd::tests::{avx2_only, baseline, bits, dispatched};
        let d = GridDims {
            batch: 2,
            channels: 3,
            src_hw: [9, 13],
            out_hw: [7, 11],
        };
        let src = values(d.batch * d.channels * d.src_plane(), 5);
        // Past the border on every side as well as inside.
        let grid: Vec<f32> = values(2 * d.batch * d.out_plane(), 6)
            .iter()
            .map(|v| 1.3 * v)
            .collect();
        let w = values(d.batch * d.channels * d.out_plane(), 8);
        let run = || {
            (
                bits(&forward(&d, &src, &grid)),
                bits(&grid_grad(&d, &src, &grid, &w)),
                bits(&source_grad(&d, &grid, &w)),
            )
        };
        let base = baseline(run);
        assert_eq!(dispatched(run), base);
        assert_eq!(avx2_only(run), base);
    }

    #[test]
    fn the_border_has_no_coordinate_gradient() {
        let d = GridDims {
            batch: 1,
            channels: 1,
            src_hw: [3, 3],
            out_hw: [1, 3],
        };
        let src = [0.0, 1.0, 4.0, 2.0, 3.0, 9.0, 5.0, 7.0, 8.0];
        let grid = [1.0, 0.0, -1.0, 0.0, 3.0, -2.0];
        let g = grid_grad(&d, &src, &grid, &[1.0, 1.0, 1.0]);
        assert_eq!([g[0], g[2], g[4], g[5]], [0.0; 4]);
        assert!(g[1] != 0.0 && g[3] != 0.0);
    }
}
