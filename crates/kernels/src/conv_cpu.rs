//! f32 2-D convolution on contiguous NCHW slices: forward, input gradient and weight gradient,
//! each one gemm around an im2col gather or a col2im scatter.
//!
//! Why not burn-flex's own ops: flex 0.22 has no conv backward, so burn's generic fallback runs
//! (the input gradient as a transposed convolution, the weight gradient as a convolution whose
//! "kernel" is the whole output map: gemms with n = 9 and a 9x gather). Here every pass is one
//! well-shaped gemm per image:
//!
//! | pass | gemm | m x n x k |
//! |---|---|---|
//! | forward | `out = W · col` | `c_out x P x K` |
//! | input gradient | `dcol = Wᵀ · dy`, then col2im | `K x P x c_out` |
//! | weight gradient | `dW += dy · colᵀ` | `c_out x K x P` |
//!
//! with `K = c_in·kh·kw` and `P = out_h·out_w`; the weight gradient of a small output (under
//! [`MERGE_POSITIONS`] per image) is one gemm over the batch, inner dimension `B·P`. The col
//! matrix is `[K, P]` row-major, its row `(ci·kh + i)·kw + j`, so the weight
//! `[c_out, c_in, kh, kw]` is already `W` `[c_out, K]`.
//! Padding (zeros or reflection) lives in per-axis index tables, so a reflection-padded
//! convolution needs no padded copy of its input and no gradient of one.

use rayon::prelude::*;

use crate::simd::with_simd;
use crate::{conv_single, winograd};

/// How positions outside the input are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Padding {
    /// Zeros (PyTorch `padding=`).
    Zeros,
    /// Reflection without repeating the edge (PyTorch `F.pad(mode="reflect")`, then a valid
    /// convolution); needs padding smaller than the input size.
    Reflect,
}

/// Shape of one 2-D convolution (groups 1).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Geometry {
    /// Batch size.
    pub batch: usize,
    /// Input channels.
    pub c_in: usize,
    /// Input height and width.
    pub in_hw: [usize; 2],
    /// Output channels.
    pub c_out: usize,
    /// Kernel height and width.
    pub kernel: [usize; 2],
    /// Stride (rows, columns).
    pub stride: [usize; 2],
    /// Padding as (begin, end) for rows and columns.
    pub padding: [(usize, usize); 2],
    /// Dilation (rows, columns).
    pub dilation: [usize; 2],
    /// Padding mode.
    pub mode: Padding,
}

impl Geometry {
    /// Output height and width; `None` when the kernel does not fit.
    pub fn out_hw(&self) -> Option<[usize; 2]> {
        let size = |a: usize| {
            let span = self.dilation[a] * (self.kernel[a] - 1) + 1;
            let padded = self.in_hw[a] + self.padding[a].0 + self.padding[a].1;
            (padded >= span).then(|| (padded - span) / self.stride[a] + 1)
        };
        Some([size(0)?, size(1)?])
    }

    /// Whether these kernels handle the geometry (otherwise callers fall back to burn's ops).
    pub fn supported(&self) -> bool {
        let nonzero = self.batch > 0
            && self.c_in > 0
            && self.c_out > 0
            && self.kernel.iter().all(|&k| k > 0)
            && self.stride.iter().all(|&s| s > 0)
            && self.dilation.iter().all(|&d| d > 0);
        let reflect_ok = self.mode == Padding::Zeros
            || (0..2)
                .all(|a| self.padding[a].0 < self.in_hw[a] && self.padding[a].1 < self.in_hw[a]);
        nonzero && reflect_ok && self.out_hw().is_some()
    }

    fn k(&self) -> usize {
        self.c_in * self.kernel[0] * self.kernel[1]
    }

    fn p(&self) -> usize {
        let [oh, ow] = self.out_hw().expect("checked by `supported`");
        oh * ow
    }

    /// A 1x1, stride-1, unpadded convolution: the input already is the col matrix.
    fn pointwise(&self) -> bool {
        self.kernel == [1, 1] && self.stride == [1, 1] && self.padding == [(0, 0), (0, 0)]
    }
}

/// Source index of each (output position, kernel tap) along one axis, `-1` for a zero.
#[derive(Debug)]
struct AxisTable {
    /// `idx[o * taps + t]`.
    idx: Vec<i32>,
    taps: usize,
    /// Per tap, the output range `[lo, hi)` whose source is `o * stride + offset` (in bounds,
    /// not reflected): the part a plain strided copy can serve.
    interior: Vec<(usize, usize, isize)>,
}

impl AxisTable {
    fn new(g: &Geometry, axis: usize, out: usize) -> Self {
        let (n, taps, s, d) = (
            g.in_hw[axis] as isize,
            g.kernel[axis],
            g.stride[axis] as isize,
            g.dilation[axis] as isize,
        );
        let pb = g.padding[axis].0 as isize;
        let mut idx = Vec::with_capacity(out * taps);
        for o in 0..out as isize {
            for t in 0..taps as isize {
                let i = o * s + t * d - pb;
                let v = if (0..n).contains(&i) {
                    i
                } else {
                    match g.mode {
                        Padding::Zeros => -1,
                        Padding::Reflect if i < 0 => -i,
                        Padding::Reflect => 2 * (n - 1) - i,
                    }
                };
                idx.push(v as i32);
            }
        }
        let interior = (0..taps as isize)
            .map(|t| {
                let offset = t * d - pb;
                // o * s + offset in [0, n)  <=>  o in [ceil(-offset / s), ceil((n - offset) / s)).
                let lo = (-offset).max(0).div_ceil_signed(s).clamp(0, out as isize);
                let hi = (n - offset).div_ceil_signed(s).clamp(lo, out as isize);
                (lo as usize, hi as usize, offset)
            })
            .collect();
        Self {
            idx,
            taps,
            interior,
        }
    }

    fn at(&self, o: usize, t: usize) -> i32 {
        self.idx[o * self.taps + t]
    }
}

trait DivCeilSigned {
    fn div_ceil_signed(self, d: isize) -> isize;
}

impl DivCeilSigned for isize {
    fn div_ceil_signed(self, d: isize) -> isize {
        let q = self.div_euclid(d);
        if self.rem_euclid(d) == 0 { q } else { q + 1 }
    }
}

struct Tables {
    rows: AxisTable,
    cols: AxisTable,
    out_hw: [usize; 2],
}

impl Tables {
    fn new(g: &Geometry) -> Self {
        let out_hw = g.out_hw().expect("checked by `supported`");
        Self {
            rows: AxisTable::new(g, 0, out_hw[0]),
            cols: AxisTable::new(g, 1, out_hw[1]),
            out_hw,
        }
    }
}

/// Output rows `[r0, r1)` of one image: the unit of work of every pass.
#[derive(Debug, Clone, Copy)]
struct Tile {
    r0: usize,
    r1: usize,
}

impl Tile {
    fn len(self, ow: usize) -> usize {
        (self.r1 - self.r0) * ow
    }
}

/// Floats of a col tile `[K, rows·out_w]` to aim for: about the size of a core's L2 cache, so the
/// gather and the gemm that reads it meet in cache instead of in memory.
const TILE_FLOATS: usize = 1 << 16;

/// Output positions a tile keeps at least, so the gemm's n stays wide enough to run well.
const MIN_TILE_POSITIONS: usize = 256;

/// Splits the output rows into tiles of about [`TILE_FLOATS`] col elements (at least
/// [`MIN_TILE_POSITIONS`] positions).
fn tiles(g: &Geometry, t: &Tables) -> Vec<Tile> {
    let [oh, ow] = t.out_hw;
    let rows = (TILE_FLOATS / (g.k() * ow).max(1))
        .max(MIN_TILE_POSITIONS.div_ceil(ow))
        .clamp(1, oh);
    (0..oh.div_ceil(rows))
        .map(|i| Tile {
            r0: i * rows,
            r1: ((i + 1) * rows).min(oh),
        })
        .collect()
}

/// Fills `col` `[K, tile]` (row stride `tile.len`) from one image `x` `[c_in, H, W]`.
fn im2col(g: &Geometry, t: &Tables, x: &[f32], tile: Tile, col: &mut [f32]) {
    let [h, w] = g.in_hw;
    let [kh, kw] = g.kernel;
    let p = tile.len(t.out_hw[1]);
    for (plane, rows) in x.chunks(h * w).zip(col.chunks_mut(kh * kw * p)) {
        im2col_channel(g, t, plane, tile, rows, p);
    }
}

with_simd! {
/// Fills the `kh·kw` col rows of one input channel `plane` `[H, W]`: row `i·kw + j` at
/// `rows[(i·kw + j)·ld..]`, `tile.len` values each. Compiled for the widest SIMD the CPU has,
/// for the stride-2 copies (7x7 `conv1`: 49 col rows per channel, the gather outweighs its gemm
/// with 64 output channels).
fn im2col_channel(
    g: &Geometry,
    t: &Tables,
    plane: &[f32],
    tile: Tile,
    rows: &mut [f32],
    ld: usize,
) {
    let w = g.in_hw[1];
    let [kh, kw] = g.kernel;
    let ow = t.out_hw[1];
    let sw = g.stride[1];
    let p = tile.len(ow);
    for i in 0..kh {
        for j in 0..kw {
            let row = i * kw + j;
            let dst_tap = &mut rows[row * ld..row * ld + p];
            let (lo, hi, offset) = t.cols.interior[j];
            for (o_r, dst) in (tile.r0..tile.r1).zip(dst_tap.chunks_mut(ow)) {
                let r = t.rows.at(o_r, i);
                if r < 0 {
                    dst.fill(0.0);
                    continue;
                }
                let src = &plane[r as usize * w..(r as usize + 1) * w];
                for (o_c, d) in dst.iter_mut().enumerate().take(lo) {
                    let c = t.cols.at(o_c, j);
                    *d = if c < 0 { 0.0 } else { src[c as usize] };
                }
                if hi > lo {
                    let start = ((lo * sw) as isize + offset) as usize;
                    let n = hi - lo;
                    if sw == 1 {
                        dst[lo..hi].copy_from_slice(&src[start..start + n]);
                    } else if sw == 2 {
                        // Pairs, so that the compiler turns the even picks into shuffles.
                        let s = &src[start..start + 2 * n - 1];
                        let (body, last) = dst[lo..hi].split_at_mut(n - 1);
                        for (d, pair) in body.iter_mut().zip(s.chunks_exact(2)) {
                            *d = pair[0];
                        }
                        last[0] = s[2 * (n - 1)];
                    } else {
                        for (k, d) in dst[lo..hi].iter_mut().enumerate() {
                            *d = src[start + k * sw];
                        }
                    }
                }
                for (o_c, d) in dst.iter_mut().enumerate().skip(hi.max(lo)) {
                    let c = t.cols.at(o_c, j);
                    *d = if c < 0 { 0.0 } else { src[c as usize] };
                }
            }
        }
    }
}
}

/// Adds `dcol` `[K, tile]` (row stride `ld`) into one image's gradient `dx` `[c_in, H, W]`
/// (the transpose of [`im2col`]; reflected taps add into the positions they read). Parallel
/// over input channels, which own disjoint planes of `dx`.
fn col2im(g: &Geometry, t: &Tables, dcol: &[f32], ld: usize, tile: Tile, dx: &mut [f32]) {
    let [h, w] = g.in_hw;
    let [kh, kw] = g.kernel;
    let ow = t.out_hw[1];
    let sw = g.stride[1];
    let p = tile.len(ow);
    dx.par_chunks_mut(h * w)
        .zip(dcol.par_chunks(kh * kw * ld))
        .for_each(|(plane, dcol_c)| {
            for i in 0..kh {
                for j in 0..kw {
                    let src_tap = &dcol_c[(i * kw + j) * ld..][..p];
                    let (lo, hi, offset) = t.cols.interior[j];
                    for (o_r, src) in (tile.r0..tile.r1).zip(src_tap.chunks(ow)) {
                        let r = t.rows.at(o_r, i);
                        if r < 0 {
                            continue;
                        }
                        let dst = &mut plane[r as usize * w..(r as usize + 1) * w];
                        for (o_c, &v) in src.iter().enumerate().take(lo) {
                            let c = t.cols.at(o_c, j);
                            if c >= 0 {
                                dst[c as usize] += v;
                            }
                        }
                        if hi > lo {
                            let start = ((lo * sw) as isize + offset) as usize;
                            if sw == 1 {
                                for (d, &v) in
                                    dst[start..start + (hi - lo)].iter_mut().zip(&src[lo..hi])
                                {
                                    *d += v;
                                }
                            } else {
                                for (k, &v) in src[lo..hi].iter().enumerate() {
                                    dst[start + k * sw] += v;
                                }
                            }
                        }
                        for (o_c, &v) in src.iter().enumerate().skip(hi.max(lo)) {
                            let c = t.cols.at(o_c, j);
                            if c >= 0 {
                                dst[c as usize] += v;
                            }
                        }
                    }
                }
            }
        });
}

/// Output positions per image below which the forward, the input gradient and the weight
/// gradient run as gemms over runs of images, their columns side by side ([`Merged`]): per
/// image, the deep layers of small inputs give a gemm dimension too short to run well (the pose
/// network at 64x192 ends at 2x6 = 12 positions). Measured on the boosting step of default.toml
/// at full width (`bench train --ops`, two alternating rounds each): with the pose network's
/// passes separate (batches of 4), weight gradient 954 and 874 ms per step image by image, 807
/// and 742 merged, while the forward and the input gradient did not move (766 / 762 vs 816 /
/// 751 ms). With the passes joined into one of 72 pairs (2026-12-24), merging the forward and
/// the input gradient too: forward 317 / 298 against 322 / 330 ms, input gradient 270 / 244
/// against 296 / 304.
const MERGE_POSITIONS: usize = 256;

/// Floats of a merged col matrix: a larger batch goes through [`Merged`] in runs of images
/// whose col matrix fits, so that the buffers stay small (fresh large buffers cost their page
/// faults on every call). The pose network's joined forward of the boosting stage (72 pairs at
/// 64x192) would otherwise gather 16-32 MB per deep layer.
const MERGED_COL_FLOATS: usize = 1 << 20;

/// Runs of images as one col matrix `[K, n·P]`: image `b0 + i`'s columns at `[i·P, (i + 1)·P)`.
struct Merged<'a> {
    g: &'a Geometry,
    tables: Tables,
    /// Images per run.
    run: usize,
}

impl<'a> Merged<'a> {
    /// `Some` for geometries that take the merged path.
    fn new(g: &'a Geometry) -> Option<Self> {
        let run = (MERGED_COL_FLOATS / (g.k() * g.p()).max(1)).clamp(1, g.batch.max(1));
        Self::with_run(g, run)
    }

    /// As [`Self::new`] with `run` images per gemm.
    fn with_run(g: &'a Geometry, run: usize) -> Option<Self> {
        (g.batch > 1 && g.p() < MERGE_POSITIONS).then(|| Self {
            g,
            tables: Tables::new(g),
            run,
        })
    }

    fn whole(&self) -> Tile {
        Tile {
            r0: 0,
            r1: self.tables.out_hw[0],
        }
    }

    /// `col` `[K, images.len()·P]` from `x` `[B, c_in, H, W]`, parallel over input channels
    /// (each owns its rows).
    fn col(&self, x: &[f32], images: std::ops::Range<usize>, col: &mut [f32]) {
        let g = self.g;
        let (n, p) = (images.len() * g.p(), g.p());
        let plane = g.in_hw[0] * g.in_hw[1];
        let image = g.c_in * plane;
        col.par_chunks_mut(g.kernel[0] * g.kernel[1] * n)
            .enumerate()
            .for_each(|(ci, rows)| {
                for (i, b) in images.clone().enumerate() {
                    let src = &x[b * image + ci * plane..b * image + (ci + 1) * plane];
                    im2col_channel(g, &self.tables, src, self.whole(), &mut rows[i * p..], n);
                }
            });
    }

    /// `t` `[B, C, P]` -> `out` `[C, images.len()·P]`.
    fn gather(&self, t: &[f32], c: usize, images: std::ops::Range<usize>, out: &mut [f32]) {
        let p = self.g.p();
        let n = images.len() * p;
        for (i, b) in images.enumerate() {
            let t_b = &t[b * c * p..(b + 1) * c * p];
            for (ch, row) in t_b.chunks(p).enumerate() {
                out[ch * n + i * p..][..p].copy_from_slice(row);
            }
        }
    }

    /// The images of a run, and its columns `n·P`.
    fn runs(&self) -> impl Iterator<Item = (std::ops::Range<usize>, usize)> + use<'_> {
        (0..self.g.batch).step_by(self.run).map(|b0| {
            let images = b0..(b0 + self.run).min(self.g.batch);
            let n = images.len() * self.g.p();
            (images, n)
        })
    }

    /// `run` `[C, images.len()·P]` -> `t` `[B, C, P]` (the inverse of [`Self::gather`]).
    fn scatter(&self, run: &[f32], c: usize, images: std::ops::Range<usize>, t: &mut [f32]) {
        let p = self.g.p();
        let n = images.len() * p;
        for (i, b) in images.enumerate() {
            let t_b = &mut t[b * c * p..(b + 1) * c * p];
            for (ch, row) in t_b.chunks_mut(p).enumerate() {
                row.copy_from_slice(&run[ch * n + i * p..][..p]);
            }
        }
    }

    /// [`forward`] as `W · col` `[c_out, n·P]` per run of `n` images.
    fn forward(&self, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
        let g = self.g;
        let (k, p, c_out) = (g.k(), g.p(), g.c_out);
        let mut col = vec![0.0f32; k * self.run * p];
        let mut out_run = vec![0.0f32; c_out * self.run * p];
        let mut out = vec![0.0f32; g.batch * c_out * p];
        for (images, n) in self.runs() {
            self.col(x, images.clone(), &mut col[..k * n]);
            let dst = &mut out_run[..c_out * n];
            if let Some(bias) = bias {
                for (row, &v) in dst.chunks_mut(n).zip(bias) {
                    row.fill(v);
                }
            }
            matmul(
                c_out,
                n,
                k,
                dst,
                n,
                bias.is_some(),
                View::rows(weight, k),
                View::rows(&col[..k * n], n),
                parallelism(c_out, n, k),
            );
            self.scatter(dst, c_out, images, &mut out);
        }
        out
    }

    /// [`input_grad`] as `dcol = Wᵀ · dy` `[K, n·P]` per run of `n` images, then col2im of
    /// each image's columns.
    fn input_grad(&self, weight: &[f32], dy: &[f32]) -> Vec<f32> {
        let g = self.g;
        let (k, p, c_out) = (g.k(), g.p(), g.c_out);
        let image = g.c_in * g.in_hw[0] * g.in_hw[1];
        let mut dcol = vec![0.0f32; k * self.run * p];
        let mut dy_run = vec![0.0f32; c_out * self.run * p];
        let mut dx = vec![0.0f32; g.batch * image];
        for (images, n) in self.runs() {
            self.gather(dy, c_out, images.clone(), &mut dy_run[..c_out * n]);
            matmul(
                k,
                n,
                c_out,
                &mut dcol[..k * n],
                n,
                false,
                View::transposed(weight, k),
                View::rows(&dy_run[..c_out * n], n),
                parallelism(k, n, c_out),
            );
            for (i, b) in images.enumerate() {
                let dx_b = &mut dx[b * image..(b + 1) * image];
                col2im(g, &self.tables, &dcol[i * p..k * n], n, self.whole(), dx_b);
            }
        }
        dx
    }

    /// [`weight_grad`] as `dy · colᵀ` `[c_out, K]` with inner dimension `n·P` per run of `n`
    /// images, the runs accumulated in order.
    fn weight_grad(&self, x: &[f32], dy: &[f32]) -> Vec<f32> {
        let g = self.g;
        let (k, p, c_out) = (g.k(), g.p(), g.c_out);
        let mut col = vec![0.0f32; k * self.run * p];
        let mut dy_run = vec![0.0f32; c_out * self.run * p];
        let mut dw = vec![0.0f32; c_out * k];
        for (images, n) in self.runs() {
            let first = images.start == 0;
            self.col(x, images.clone(), &mut col[..k * n]);
            self.gather(dy, c_out, images, &mut dy_run[..c_out * n]);
            matmul(
                c_out,
                k,
                n,
                &mut dw,
                k,
                !first,
                View::rows(&dy_run[..c_out * n], n),
                View::transposed(&col[..k * n], n),
                parallelism(c_out, k, n),
            );
        }
        dw
    }
}

/// Work (m·n·k) below which gemm runs on one thread: threads cost more than they save.
const PARALLEL_WORK: usize = 1 << 21;

fn parallelism(m: usize, n: usize, k: usize) -> gemm::Parallelism {
    if m.saturating_mul(n).saturating_mul(k) >= PARALLEL_WORK {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    }
}

/// A row-major (or transposed) view for [`matmul`]: element `(i, j)` at `i * rs + j * cs`.
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [f32],
    rs: usize,
    cs: usize,
}

impl<'a> View<'a> {
    /// A matrix stored row-major with row stride `ld`.
    fn rows(data: &'a [f32], ld: usize) -> Self {
        Self {
            data,
            rs: ld,
            cs: 1,
        }
    }
    /// The transpose of a matrix stored row-major with row stride `ld`.
    fn transposed(data: &'a [f32], ld: usize) -> Self {
        Self {
            data,
            rs: 1,
            cs: ld,
        }
    }
}

/// `dst [m, n] (row stride ld) = (accumulate ? dst : 0) + lhs [m, k] · rhs [k, n]`.
#[allow(clippy::too_many_arguments)]
fn matmul(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    ld: usize,
    accumulate: bool,
    lhs: View<'_>,
    rhs: View<'_>,
    par: gemm::Parallelism,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(dst.len() >= (m - 1) * ld + n);
    // SAFETY: `dst` is borrowed mutably for every element the product writes (asserted above).
    unsafe { matmul_ptr(m, n, k, dst.as_mut_ptr(), ld, accumulate, lhs, rhs, par) }
}

/// [`matmul`] into a raw destination, for tasks that write disjoint columns of one buffer.
///
/// # Safety
/// `dst` must be valid for writes of `(m - 1) * ld + n` floats, and no other thread may touch
/// the `m x n` block it writes while this runs.
#[allow(clippy::too_many_arguments)]
unsafe fn matmul_ptr(
    m: usize,
    n: usize,
    k: usize,
    dst: *mut f32,
    ld: usize,
    accumulate: bool,
    lhs: View<'_>,
    rhs: View<'_>,
    par: gemm::Parallelism,
) {
    if m == 0 || n == 0 {
        return;
    }
    // Bounds of every element the gemm reads, so the call stays inside the slices.
    if k > 0 {
        assert!(lhs.data.len() > (m - 1) * lhs.rs + (k - 1) * lhs.cs);
        assert!(rhs.data.len() > (k - 1) * rhs.rs + (n - 1) * rhs.cs);
    }
    // SAFETY: reads are bounded by the asserts above; writes by the caller's contract.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            ld as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.cs as isize,
            lhs.rs as isize,
            rhs.data.as_ptr(),
            rhs.cs as isize,
            rhs.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        );
    }
}

/// `dst [m, n] = (accumulate ? dst : 0) + lhs [m, k] · rhs`, row-major, where `rhs` is `[k, n]`
/// (`rhs_transposed` false) or `[n, k]` used as its transpose; each operand comes with the row
/// stride it is stored with (its columns are contiguous); on this thread (the Winograd layers
/// spread their products over the threads themselves).
pub(crate) fn product(
    (m, n, k): (usize, usize, usize),
    (dst, ld_dst): (&mut [f32], usize),
    (lhs, ld_lhs): (&[f32], usize),
    (rhs, ld_rhs): (&[f32], usize),
    rhs_transposed: bool,
    accumulate: bool,
) {
    let rhs = if rhs_transposed {
        View::transposed(rhs, ld_rhs)
    } else {
        View::rows(rhs, ld_rhs)
    };
    matmul(
        m,
        n,
        k,
        dst,
        ld_dst,
        accumulate,
        View::rows(lhs, ld_lhs),
        rhs,
        gemm::Parallelism::None,
    );
}

/// A raw pointer that may cross threads; each task writes a disjoint block through it.
#[derive(Clone, Copy)]
pub(crate) struct SharedMut(*mut f32);
// SAFETY: only used for writes to disjoint blocks (distinct output columns per tile).
unsafe impl Send for SharedMut {}
// SAFETY: as for Send: no two tasks write the same element through it.
unsafe impl Sync for SharedMut {}

impl SharedMut {
    /// The start of `buf`.
    pub(crate) fn new(buf: &mut [f32]) -> Self {
        Self(buf.as_mut_ptr())
    }

    /// The pointer `offset` floats further on.
    ///
    /// # Safety
    /// `offset` must lie inside the buffer the pointer came from (`ptr::add`'s contract).
    pub(crate) unsafe fn at(self, offset: usize) -> *mut f32 {
        // SAFETY: the caller keeps `offset` inside the buffer.
        unsafe { self.0.add(offset) }
    }
}

/// Forward convolution. 3x3 stride-1 layers to one channel take a direct kernel
/// (`conv_single`), the other 3x3 stride-1 layers [`winograd`] (2.25x fewer multiply-adds);
/// every other geometry im2col + gemm: tiles of output rows run in parallel, each gathering its
/// col tile and multiplying it on one thread (what burn-flex's forward does too, with
/// 512-position tiles).
///
/// # Shapes
/// `x` `[B, c_in, H, W]`, `weight` `[c_out, c_in, kh, kw]`, `bias` `[c_out]` ->
/// `[B, c_out, out_h, out_w]` (row-major, returned flat).
pub fn forward(g: &Geometry, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    if conv_single::applies(g) {
        conv_single::forward(g, x, weight, bias)
    } else if winograd::applies(g) {
        winograd::forward(g, x, weight, bias)
    } else {
        forward_im2col(g, x, weight, bias)
    }
}

/// [`forward`] as im2col + gemm, for every geometry.
pub(crate) fn forward_im2col(
    g: &Geometry,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
) -> Vec<f32> {
    match Merged::new(g) {
        Some(m) if !g.pointwise() => m.forward(x, weight, bias),
        _ => forward_tiled(g, x, weight, bias),
    }
}

/// [`forward`] image by image, tile by tile.
fn forward_tiled(g: &Geometry, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    let (k, p, c_out) = (g.k(), g.p(), g.c_out);
    let image = g.c_in * g.in_hw[0] * g.in_hw[1];
    let mut out = vec![0.0; g.batch * c_out * p];
    let tables = Tables::new(g);
    let ow = tables.out_hw[1];
    if g.pointwise() {
        for (b, out_b) in out.chunks_mut(c_out * p).enumerate() {
            if let Some(bias) = bias {
                for (row, &v) in out_b.chunks_mut(p).zip(bias) {
                    row.fill(v);
                }
            }
            matmul(
                c_out,
                p,
                k,
                out_b,
                p,
                bias.is_some(),
                View::rows(weight, k),
                View::rows(&x[b * image..(b + 1) * image], p),
                parallelism(c_out, p, k),
            );
        }
        return out;
    }
    let tiles = tiles(g, &tables);
    let work: Vec<(usize, Tile)> = (0..g.batch)
        .flat_map(|b| tiles.iter().map(move |&t| (b, t)))
        .collect();
    let dst = SharedMut(out.as_mut_ptr());
    let total = out.len();
    // Few tiles (deep layers, small images): one after another, each gemm on every thread.
    let few = work.len() < 2 * rayon::current_num_threads();
    let run = |col: &mut Vec<f32>, &(b, tile): &(usize, Tile)| {
        let n = tile.len(ow);
        im2col(
            g,
            &tables,
            &x[b * image..(b + 1) * image],
            tile,
            &mut col[..k * n],
        );
        let offset = b * c_out * p + tile.r0 * ow;
        assert!(offset + (c_out - 1) * p + n <= total);
        // SAFETY: columns [r0·ow, r0·ow + n) of image b's c_out rows belong to this task
        // alone (tiles and images are disjoint) and lie inside `out` (asserted).
        unsafe {
            if let Some(bias) = bias {
                for (co, &v) in bias.iter().enumerate() {
                    std::slice::from_raw_parts_mut(dst.at(offset + co * p), n).fill(v);
                }
            }
            matmul_ptr(
                c_out,
                n,
                k,
                dst.at(offset),
                p,
                bias.is_some(),
                View::rows(weight, k),
                View::rows(&col[..k * n], n),
                if few {
                    parallelism(c_out, n, k)
                } else {
                    gemm::Parallelism::None
                },
            );
        }
    };
    let col_len = k * tiles[0].len(ow);
    if few {
        let mut col = vec![0.0f32; col_len];
        work.iter().for_each(|w| run(&mut col, w));
    } else {
        work.par_iter().for_each_init(|| vec![0.0f32; col_len], run);
    }
    out
}

/// Gradient of the loss with respect to the input.
///
/// The general path is `dcol = Wᵀ·dy` and col2im; tiles run one after another (their col2im
/// writes overlap at the kernel's halo), and gemm and col2im use every thread. Its gemm's inner
/// dimension is `c_out`, too short to run well for the narrow full-resolution layers of the
/// decoder and the disparity heads. Stride-1 convolutions with `c_out ≤ 32` therefore take the
/// gradient as a forward convolution of `dy` with the flipped, transposed kernel
/// ([`input_grad_by_conv`]): inner dimension `c_out·kh·kw`, no scatter. Measured per layer
/// with `baseboost bench layers` (192x640): 1.5–2x faster on those layers, 10–20% slower on the wide
/// ones, hence the threshold. Layers that take [`winograd`] take that route at every width: the
/// transposed convolution is then a Winograd forward too.
///
/// # Shapes
/// `weight` `[c_out, c_in, kh, kw]`, `dy` `[B, c_out, out_h, out_w]` -> `[B, c_in, H, W]`.
pub fn input_grad(g: &Geometry, weight: &[f32], dy: &[f32]) -> Vec<f32> {
    let pads_fit = (0..2).all(|a| g.padding[a].0 < g.kernel[a] && g.padding[a].1 < g.kernel[a]);
    let as_conv = g.c_out <= 32 || winograd::applies(g);
    if g.stride == [1, 1] && g.dilation == [1, 1] && !g.pointwise() && pads_fit && as_conv {
        return input_grad_by_conv(g, weight, dy);
    }
    match Merged::new(g) {
        Some(m) if !g.pointwise() => m.input_grad(weight, dy),
        _ => input_grad_tiled(g, weight, dy),
    }
}

/// [`input_grad`]'s general path image by image, tile by tile.
fn input_grad_tiled(g: &Geometry, weight: &[f32], dy: &[f32]) -> Vec<f32> {
    let (k, p, c_out) = (g.k(), g.p(), g.c_out);
    let image = g.c_in * g.in_hw[0] * g.in_hw[1];
    let mut dx = vec![0.0; g.batch * image];
    let tables = Tables::new(g);
    let ow = tables.out_hw[1];
    if g.pointwise() {
        for (b, dx_b) in dx.chunks_mut(image).enumerate() {
            matmul(
                k,
                p,
                c_out,
                dx_b,
                p,
                false,
                View::transposed(weight, k),
                View::rows(&dy[b * c_out * p..(b + 1) * c_out * p], p),
                parallelism(k, p, c_out),
            );
        }
        return dx;
    }
    let tiles = tiles(g, &tables);
    let mut dcol = vec![0.0; k * tiles[0].len(ow)];
    for (b, dx_b) in dx.chunks_mut(image).enumerate() {
        let dy_b = &dy[b * c_out * p..(b + 1) * c_out * p];
        for &tile in &tiles {
            let n = tile.len(ow);
            matmul(
                k,
                n,
                c_out,
                &mut dcol[..k * n],
                n,
                false,
                View::transposed(weight, k),
                View {
                    data: &dy_b[tile.r0 * ow..],
                    rs: p,
                    cs: 1,
                },
                parallelism(k, n, c_out),
            );
            col2im(g, &tables, &dcol[..k * n], n, tile, dx_b);
        }
    }
    dx
}

/// [`input_grad`] of a stride-1 convolution as a forward convolution.
///
/// With zero padding `(pb, pe)`, `dx = conv(dy, W')` padded by `(k − 1 − pb, k − 1 − pe)`, where
/// `W'[ci, co, i, j] = W[co, ci, k − 1 − i, k − 1 − j]`. With reflection padding the same
/// convolution padded by `k − 1` gives the gradient of the padded input, whose border is then
/// folded back onto the positions it reflects.
fn input_grad_by_conv(g: &Geometry, weight: &[f32], dy: &[f32]) -> Vec<f32> {
    let [kh, kw] = g.kernel;
    let [oh, ow] = g.out_hw().expect("supported");
    // Written in order, one input channel per task: written in the weights' order, each store
    // went to another cache line (2.4M of them for a 512 x 512 layer, 4-5 ms).
    let taps = kh * kw;
    let mut flipped = vec![0.0f32; weight.len()];
    flipped
        .par_chunks_mut(g.c_out * taps)
        .enumerate()
        .for_each(|(ci, rows)| {
            for (co, dst) in rows.chunks_exact_mut(taps).enumerate() {
                let src = &weight[(co * g.c_in + ci) * taps..][..taps];
                for (d, s) in dst.iter_mut().zip(src.iter().rev()) {
                    *d = *s;
                }
            }
        });
    let full = |a: usize, (b, e): (usize, usize)| match g.mode {
        Padding::Zeros => (g.kernel[a] - 1 - b, g.kernel[a] - 1 - e),
        Padding::Reflect => (g.kernel[a] - 1, g.kernel[a] - 1),
    };
    let transposed = Geometry {
        batch: g.batch,
        c_in: g.c_out,
        in_hw: [oh, ow],
        c_out: g.c_in,
        kernel: g.kernel,
        stride: [1, 1],
        padding: [full(0, g.padding[0]), full(1, g.padding[1])],
        dilation: [1, 1],
        mode: Padding::Zeros,
    };
    let d = forward(&transposed, dy, &flipped, None);
    match g.mode {
        Padding::Zeros => d,
        Padding::Reflect => fold_reflection(g, d),
    }
}

/// Adds the gradient of a reflection-padded input `[B, C, H + pads, W + pads]` onto the input
/// positions each padded position copies: `[B, C, H, W]`, in the same buffer. The folds run per
/// plane in parallel, then the planes are compacted in place: a fresh output of this size costs
/// more in first-touch page faults than the whole fold (measured: 96 channels at 96x320, batch
/// 4, 81 ms with a new buffer).
fn fold_reflection(g: &Geometry, mut padded: Vec<f32>) -> Vec<f32> {
    let [h, w] = g.in_hw;
    let [(pt, pb), (pl, pr)] = g.padding;
    let (hp, wp) = (h + pt + pb, w + pl + pr);
    // Padded index -> the padded index of the input position it copies.
    let source = |i: usize, pad: usize, n: usize| {
        let v = i as isize - pad as isize;
        let n = n as isize;
        let v = if v < 0 {
            -v
        } else if v >= n {
            2 * (n - 1) - v
        } else {
            v
        };
        v as usize + pad
    };
    let rows: Vec<usize> = (0..hp).map(|i| source(i, pt, h)).collect();
    let cols: Vec<usize> = (0..wp).map(|j| source(j, pl, w)).collect();
    padded.par_chunks_mut(hp * wp).for_each(|plane| {
        // Border columns onto interior columns, every row; then border rows onto interior
        // rows (their corners already moved inward).
        for row in plane.chunks_mut(wp) {
            for c in (0..pl).chain(pl + w..wp) {
                row[cols[c]] += row[c];
            }
        }
        for r in (0..pt).chain(pt + h..hp) {
            let (src, dst) = (r * wp + pl, rows[r] * wp + pl);
            for j in 0..w {
                plane[dst + j] += plane[src + j];
            }
        }
    });
    // Row by row to the front: every destination lies at or before its source.
    for plane in 0..g.batch * g.c_in {
        for r in 0..h {
            let src = plane * hp * wp + (r + pt) * wp + pl;
            padded.copy_within(src..src + w, (plane * h + r) * w);
        }
    }
    padded.truncate(g.batch * g.c_in * h * w);
    padded
}

/// Gradient of the loss with respect to the weight: `conv_single`'s for 3x3 stride-1 layers to
/// one channel, [`winograd`]'s for the other 3x3 stride-1 layers; otherwise one gemm over the batch for small outputs ([`Merged`]), else tiles in parallel, each thread summing
/// `dy[:, tile] · col_tileᵀ` into its own `[c_out, K]`; the parts are added at the end. (The
/// gemm's inner dimension is P, up to 10^5, while `c_out x K` can be as small as 16 x 144,
/// which gemm alone would not spread over threads.)
///
/// # Shapes
/// `x` `[B, c_in, H, W]`, `dy` `[B, c_out, out_h, out_w]` -> `[c_out, c_in, kh, kw]`.
pub fn weight_grad(g: &Geometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    if conv_single::applies(g) {
        conv_single::weight_grad(g, x, dy)
    } else if winograd::applies(g) {
        winograd::weight_grad(g, x, dy)
    } else {
        weight_grad_im2col(g, x, dy)
    }
}

/// [`weight_grad`] as gemms over im2col tiles, for every geometry.
pub(crate) fn weight_grad_im2col(g: &Geometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    match Merged::new(g) {
        Some(m) => m.weight_grad(x, dy),
        None => weight_grad_tiled(g, x, dy),
    }
}

/// [`weight_grad`] image by image, tile by tile.
fn weight_grad_tiled(g: &Geometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let (k, p, c_out) = (g.k(), g.p(), g.c_out);
    let image = g.c_in * g.in_hw[0] * g.in_hw[1];
    let tables = Tables::new(g);
    let ow = tables.out_hw[1];
    let tiles = if g.pointwise() {
        vec![Tile {
            r0: 0,
            r1: tables.out_hw[0],
        }]
    } else {
        tiles(g, &tables)
    };
    let work: Vec<(usize, Tile)> = (0..g.batch)
        .flat_map(|b| tiles.iter().map(move |&t| (b, t)))
        .collect();
    // Few tiles: one after another into one sum, each gemm on every thread.
    let few = work.len() < 2 * rayon::current_num_threads();
    let step = |(mut dw, mut col, started): (Vec<f32>, Vec<f32>, bool),
                &(b, tile): &(usize, Tile)| {
        let n = tile.len(ow);
        let x_b = &x[b * image..(b + 1) * image];
        let rhs = if g.pointwise() {
            View {
                data: &x_b[tile.r0 * ow..],
                rs: 1,
                cs: p,
            }
        } else {
            col.resize(k * n, 0.0);
            im2col(g, &tables, x_b, tile, &mut col);
            View::transposed(&col, n)
        };
        let dy_b = &dy[b * c_out * p..(b + 1) * c_out * p];
        matmul(
            c_out,
            k,
            n,
            &mut dw,
            k,
            started,
            View {
                data: &dy_b[tile.r0 * ow..],
                rs: p,
                cs: 1,
            },
            rhs,
            if few {
                parallelism(c_out, k, n)
            } else {
                gemm::Parallelism::None
            },
        );
        (dw, col, true)
    };
    let init = || (vec![0.0f32; c_out * k], Vec::new(), false);
    let parts: Vec<Vec<f32>> = if few {
        vec![work.iter().fold(init(), step).0]
    } else {
        // Fixed contiguous chunks, summed in order: the result does not depend on scheduling.
        let chunk = work.len().div_ceil(rayon::current_num_threads());
        work.par_chunks(chunk)
            .map(|c| c.iter().fold(init(), step).0)
            .collect()
    };
    let mut parts = parts.into_iter();
    let mut dw = parts.next().unwrap_or_else(|| vec![0.0; c_out * k]);
    for part in parts {
        for (a, b) in dw.iter_mut().zip(part) {
            *a += b;
        }
    }
    dw
}

/// Gradient of the loss with respect to the bias.
///
/// # Shapes
/// `dy` `[B, c_out, out_h, out_w]` -> `[c_out]`.
pub fn bias_grad(g: &Geometry, dy: &[f32]) -> Vec<f32> {
    let (p, c_out) = (g.p(), g.c_out);
    let mut db = vec![0.0f64; c_out];
    for dy_b in dy.chunks(c_out * p) {
        for (acc, row) in db.iter_mut().zip(dy_b.chunks(p)) {
            *acc += row.iter().map(|&v| f64::from(v)).sum::<f64>();
        }
    }
    db.into_iter().map(|v| v as f32).collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Direct definition of the convolution, for checking the gemm formulation.
    fn naive(g: &Geometry, x: &[f32], w: &[f32]) -> Vec<f32> {
        let [h, wd] = g.in_hw;
        let [kh, kw] = g.kernel;
        let [oh, ow] = g.out_hw().unwrap();
        let t = Tables::new(g);
        let mut out = vec![0.0; g.batch * g.c_out * oh * ow];
        for b in 0..g.batch {
            for co in 0..g.c_out {
                for r in 0..oh {
                    for c in 0..ow {
                        let mut s = 0.0;
                        for ci in 0..g.c_in {
                            for i in 0..kh {
                                for j in 0..kw {
                                    let (y, z) = (t.rows.at(r, i), t.cols.at(c, j));
                                    if y >= 0 && z >= 0 {
                                        s += x[((b * g.c_in + ci) * h + y as usize) * wd
                                            + z as usize]
                                            * w[((co * g.c_in + ci) * kh + i) * kw + j];
                                    }
                                }
                            }
                        }
                        out[((b * g.c_out + co) * oh + r) * ow + c] = s;
                    }
                }
            }
        }
        out
    }

    /// `n` deterministic values in [-0.5, 0.5).
    pub(crate) fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (s >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect()
    }

    fn geometry(
        kernel: usize,
        stride: usize,
        pad: usize,
        mode: Padding,
        hw: [usize; 2],
    ) -> Geometry {
        Geometry {
            batch: 2,
            c_in: 3,
            in_hw: hw,
            c_out: 4,
            kernel: [kernel, kernel],
            stride: [stride, stride],
            padding: [(pad, pad), (pad, pad)],
            dilation: [1, 1],
            mode,
        }
    }

    /// (kernel, stride, padding, mode, input size): every configuration of the networks, and a
    /// tall image whose many row tiles take the parallel-tile and multi-tile paths.
    const CASES: [(usize, usize, usize, Padding, [usize; 2]); 8] = [
        (3, 1, 1, Padding::Zeros, [9, 11]),
        (3, 2, 1, Padding::Zeros, [9, 11]),
        (7, 2, 3, Padding::Zeros, [10, 7]),
        (1, 2, 0, Padding::Zeros, [9, 11]),
        (1, 1, 0, Padding::Zeros, [10, 7]),
        (3, 1, 1, Padding::Reflect, [9, 11]),
        (3, 2, 2, Padding::Reflect, [10, 7]),
        (3, 1, 1, Padding::Reflect, [300, 64]),
    ];

    #[test]
    fn the_tall_case_has_many_tiles() {
        let (k, s, p, mode, hw) = CASES[7];
        let g = geometry(k, s, p, mode, hw);
        assert!(tiles(&g, &Tables::new(&g)).len() >= 4);
    }

    #[test]
    fn forward_matches_the_definition() {
        for (k, s, p, mode, hw) in CASES {
            let g = geometry(k, s, p, mode, hw);
            assert!(g.supported());
            let x = values(2 * 3 * hw[0] * hw[1], 1);
            let w = values(4 * 3 * k * k, 2);
            let want = naive(&g, &x, &w);
            // The dispatch and im2col + gemm alone (these cases are too narrow for Winograd,
            // whose own tests compare it with im2col + gemm).
            for got in [forward(&g, &x, &w, None), forward_im2col(&g, &x, &w, None)] {
                assert_eq!(got.len(), want.len());
                for (a, b) in got.iter().zip(&want) {
                    assert!(
                        (a - b).abs() < 1e-5,
                        "{k}x{k} s{s} p{p} {mode:?} {hw:?}: {a} vs {b}"
                    );
                }
            }
        }
    }

    /// `<dy, conv(x)> = <input_grad(dy), x> = <weight_grad(x, dy), w>`: the adjoint identities
    /// that define both gradients (relative to the sum of the products' magnitudes).
    #[test]
    fn gradients_are_the_adjoints_of_the_forward() {
        let dot = |a: &[f32], b: &[f32]| {
            let terms = a.iter().zip(b).map(|(a, b)| f64::from(a * b));
            (terms.clone().sum::<f64>(), terms.map(f64::abs).sum::<f64>())
        };
        for (k, s, p, mode, hw) in CASES {
            let g = geometry(k, s, p, mode, hw);
            let x = values(2 * 3 * hw[0] * hw[1], 3);
            let w = values(4 * 3 * k * k, 4);
            let y = forward(&g, &x, &w, None);
            let dy = values(y.len(), 5);
            let (lhs, scale) = dot(&dy, &y);
            let (via_x, _) = dot(&input_grad(&g, &w, &dy), &x);
            let (via_w, _) = dot(&weight_grad(&g, &x, &dy), &w);
            let case = format!("{k}x{k} s{s} p{p} {mode:?} {hw:?}");
            assert!((via_x - lhs).abs() < 1e-6 * scale, "input grad {case}");
            assert!((via_w - lhs).abs() < 1e-6 * scale, "weight grad {case}");
        }
    }

    /// Stride-1 layers wider than 32 outputs take the col2im path, the narrow ones the
    /// transposed convolution: both against the adjoint identity.
    #[test]
    fn both_stride_one_input_gradients_are_adjoints() {
        for (c_out, mode) in [
            (40, Padding::Reflect),
            (40, Padding::Zeros),
            (8, Padding::Reflect),
        ] {
            let g = Geometry {
                c_out,
                ..geometry(3, 1, 1, mode, [9, 12])
            };
            let x = values(2 * 3 * 108, 6);
            let w = values(c_out * 27, 7);
            let y = forward(&g, &x, &w, None);
            let dy = values(y.len(), 8);
            let dot =
                |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(a, b)| f64::from(a * b)).sum::<f64>();
            let scale: f64 = dy
                .iter()
                .zip(&y)
                .map(|(a, b)| f64::from((a * b).abs()))
                .sum();
            let via_x = dot(&input_grad(&g, &w, &dy), &x);
            assert!(
                (via_x - dot(&dy, &y)).abs() < 1e-6 * scale,
                "c_out {c_out} {mode:?}"
            );
        }
    }

    /// The small cases take the merged forward and input gradient (whole batch, and one image
    /// per run); they agree with the image-by-image path.
    #[test]
    fn the_merged_forward_and_input_gradient_match_the_tiled_ones() {
        let close = |a: &[f32], b: &[f32], what: &str| {
            assert_eq!(a.len(), b.len());
            for (u, v) in a.iter().zip(b) {
                assert!(
                    (u - v).abs() <= 1e-5 * v.abs().max(1.0),
                    "{what}: {u} vs {v}"
                );
            }
        };
        let mut merged = 0;
        for (k, s, p, mode, hw) in CASES {
            let g = geometry(k, s, p, mode, hw);
            let Some(m) = Merged::new(&g) else { continue };
            if g.pointwise() {
                continue;
            }
            merged += 1;
            let x = values(2 * 3 * hw[0] * hw[1], 11);
            let w = values(4 * 3 * k * k, 12);
            let bias = values(4, 13);
            let dy = values(2 * 4 * g.p(), 14);
            let what = format!("{k}x{k} s{s} {mode:?}");
            let fwd = forward_tiled(&g, &x, &w, Some(&bias));
            let dx = input_grad_tiled(&g, &w, &dy);
            let one = Merged::with_run(&g, 1).expect("merged");
            for m in [&m, &one] {
                close(
                    &m.forward(&x, &w, Some(&bias)),
                    &fwd,
                    &format!("forward {what}"),
                );
                close(
                    &m.input_grad(&w, &dy),
                    &dx,
                    &format!("input gradient {what}"),
                );
            }
        }
        assert!(merged >= 5, "only {merged} cases took the merged path");
    }

    /// The small cases take the merged weight gradient; it agrees with the tiled one.
    #[test]
    fn the_merged_weight_gradient_matches_the_tiled_one() {
        let mut merged = 0;
        for (k, s, p, mode, hw) in CASES {
            let g = geometry(k, s, p, mode, hw);
            let Some(m) = Merged::new(&g) else { continue };
            merged += 1;
            let x = values(2 * 3 * hw[0] * hw[1], 9);
            let dy = values(2 * 4 * g.p(), 10);
            let b = weight_grad_tiled(&g, &x, &dy);
            // The whole batch in one gemm, and one image per run (accumulated).
            let one = Merged::with_run(&g, 1).expect("merged");
            for a in [m.weight_grad(&x, &dy), one.weight_grad(&x, &dy)] {
                assert_eq!(a.len(), b.len());
                for (u, v) in a.iter().zip(&b) {
                    assert!(
                        (u - v).abs() <= 1e-5 * v.abs().max(1.0),
                        "{k}x{k} s{s} {mode:?}: {u} vs {v}"
                    );
                }
            }
        }
        assert!(merged >= 6, "only {merged} cases took the merged path");
    }

    #[test]
    fn reflect_needs_padding_below_the_size() {
        let g = geometry(3, 1, 4, Padding::Reflect, [4, 9]);
        assert!(!g.supported());
        let g = geometry(9, 1, 0, Padding::Zeros, [4, 9]);
        assert!(!g.supported(), "kernel taller than the input");
    }
}
