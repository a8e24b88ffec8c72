//! Winograd F(2x2, 3x3) and F(4x4, 3x3) for the 3x3, stride-1 convolutions that carry nearly
//! all of the depth and pose networks' FLOPs: forward and weight gradient (the input gradient of
//! a stride-1 convolution is itself a stride-1 forward, [`super::conv_cpu::input_grad`]).
//!
//! Each 2x2 output tile is `Aᵀ [(G g Gᵀ) ⊙ (Bᵀ d B)] A` with `d` the tile's 4x4 input window
//! (Lavin & Gray 2016). Summed over input channels, the element-wise product of the 16
//! transformed positions ξ becomes 16 gemms, one per ξ, over blocks of tiles:
//!
//! | pass | gemm per ξ | m x n x k |
//! |---|---|---|
//! | forward | `M_ξ = U_ξ · V_ξ` | `c_out x T x c_in` |
//! | weight gradient | `dU_ξ += dM_ξ · V_ξᵀ` | `c_out x c_in x T` |
//!
//! with `U = G g Gᵀ` (weights, `[ξ, c_out, c_in]`), `V = Bᵀ d B` (inputs, `[c_in, ξ, T]`: each
//! channel's transformed tiles together, so that threads can transform channel ranges side by
//! side), `dM = A dY Aᵀ` (output gradients, `[c_out, ξ, T]`), `T` tiles per block, and the
//! weight gradient `dW = Gᵀ dU G`. That is 16 multiply-adds per output pair where im2col + gemm
//! does 36: 2.25x fewer. The transforms are exact in real arithmetic; in f32 they add a few
//! roundings (`G` holds halves), so results differ from im2col + gemm at the level of float
//! reordering (tested against the definition and the adjoint identities, and
//! through the networks against PyTorch). F(4x4, 3x3) ([`f4`]: 6x6 windows, 36 gemms, 4x fewer
//! multiply-adds than im2col + gemm, error about 2e-6 of the output's magnitude in the tests)
//! takes the layers whose output is at least [`MIN_F4_SIDE`] on both sides; the same driver
//! runs both ([`Variant`]).
//!
//! Padding (zeros or reflection) reads through per-axis source tables, as im2col does, so no
//! padded copy of the input is made; tile positions past the output read zeros and write nothing.
//!
//! The forward's products `U_ξ · V_ξ` run through a register-tiled AVX-512 kernel ([`product`]:
//! no packing, the same sums and bits as `gemm`); the weight gradient's, whose `V_ξ` is read
//! transposed, stay on `gemm`.
//!
//! Work is spread over the threads by blocks of tile rows, or, for layers with fewer blocks than
//! two per thread (batch 1 at 12x40), in phases over channels ([`Schedule`]).
//!
//! Measured on 2 cores with AVX-512 (docs/benchmarks.md, 2026-12-24): 5-12% faster than im2col +
//! gemm over the depth network's convolutions at batch 4, level within noise in whole training
//! steps, where the gemm already runs near the machine's product rate.
//!
//! `BASEBOOST_CONV=im2col` in the environment (or [`set_enabled`]) sends these layers back to
//! im2col + gemm, which is how `bench layers --compare-conv` measures both in one binary.

use std::ops::Range;
use std::sync::atomic::{AtomicU8, Ordering};

use rayon::prelude::*;

use super::conv_cpu::{Geometry, Padding};
use crate::simd::with_simd;

/// `unroll!(K in [0, 1] => { body })`: `body` once per value, with `K` a constant in each copy,
/// so that a `match` on it (as in [`bt2`] and `f4`'s helpers) is resolved at compile time and the
/// loops inside vectorise.
macro_rules! unroll {
    ($k:ident in [$($v:literal),*] => $body:block) => {
        $({
            const $k: usize = $v;
            $body
        })*
    };
}

mod f4;
mod product;

/// 0 = not read yet, 1 = on, 2 = off.
static ENABLED: AtomicU8 = AtomicU8::new(0);

/// Whether 3x3 stride-1 convolutions take this path (default yes; `BASEBOOST_CONV=im2col` says
/// no).
pub fn enabled() -> bool {
    match ENABLED.load(Ordering::Relaxed) {
        1 => true,
        2 => false,
        _ => {
            let on = std::env::var("BASEBOOST_CONV").map_or(true, |v| v != "im2col");
            ENABLED.store(if on { 1 } else { 2 }, Ordering::Relaxed);
            on
        }
    }
}

/// Switches the Winograd path on or off for the whole process (benchmarks compare both).
pub fn set_enabled(on: bool) {
    ENABLED.store(if on { 1 } else { 2 }, Ordering::Relaxed);
}

/// Channels on each side below which im2col + gemm stays faster: the transforms cost per
/// channel what the gemm saves per channel pair.
const MIN_CHANNELS: usize = 32;

/// Output positions per image below which im2col + gemm stays faster (the gemms' n is four
/// times shorter here, and 16 of them pack the weights 16 times).
const MIN_POSITIONS: usize = 256;

/// Output positions over the whole batch from which a layer with fewer than [`MIN_POSITIONS`]
/// per image takes this path all the same: blocks span images, so a large batch gives the gemms
/// their width back. Measured on 2 cores of an AMD EPYC with AVX-512 (2026-12-25), forward and
/// weight gradient against im2col + gemm: 25-45% less time at 432 positions (36 x 2x6, 128 to
/// 512 channels) and 480 (4 x 6x20: the depth encoder's layer4 at batch 4), 35% less at 864 (72
/// x 2x6: the pose network's layer4 in the boosting stage), 10-20% more at 192 and 240.
const MIN_BATCH_POSITIONS: usize = 400;

/// Whether `g` takes this path: a 3x3, stride-1, undilated convolution at least
/// [`MIN_CHANNELS`] wide on both sides with at least [`MIN_POSITIONS`] outputs per image (or
/// [`MIN_BATCH_POSITIONS`] over the batch), when enabled. Measured per layer with `bench layers
/// --compare-conv --batch 4` (192x640, 2 cores of an AMD EPYC with AVX-512, 2026-12-24): faster
/// than im2col + gemm on the encoder's layer1 to layer3 and the decoder's 32- to 256-channel
/// layers at 24x80 and up; slower on the 16- and 1-channel decoder layers. The 6x20 layers at
/// batch 4 were slower then and are faster since the transforms of 2026-12-25.
pub(crate) fn applies(g: &Geometry) -> bool {
    let positions = g.out_hw().map_or(0, |[h, w]| h * w);
    g.kernel == [3, 3]
        && g.stride == [1, 1]
        && g.dilation == [1, 1]
        && g.c_in.min(g.c_out) >= MIN_CHANNELS
        && (positions >= MIN_POSITIONS || g.batch * positions >= MIN_BATCH_POSITIONS)
        && enabled()
}

/// Transformed positions per tile of F(2x2, 3x3).
const XI: usize = 16;

/// Which Winograd algorithm a layer takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Variant {
    /// F(2x2, 3x3): 16 transformed positions per 2x2 output tile.
    F2,
    /// F(4x4, 3x3): 36 per 4x4 tile ([`f4`]).
    F4,
}

impl Variant {
    /// Output tile side.
    fn m(self) -> usize {
        match self {
            Self::F2 => 2,
            Self::F4 => 4,
        }
    }

    /// Transformed positions per tile.
    fn xi(self) -> usize {
        match self {
            Self::F2 => XI,
            Self::F4 => f4::XI,
        }
    }

    /// The variant for `g`: `BASEBOOST_WINOGRAD=f2` or `f4` in the environment decides for
    /// every layer; otherwise F(4x4, 3x3) where the output is at least [`MIN_F4_SIDE`] on both
    /// sides.
    fn choose(g: &Geometry) -> Self {
        static FORCED: std::sync::OnceLock<Option<Variant>> = std::sync::OnceLock::new();
        let forced = FORCED.get_or_init(|| match std::env::var("BASEBOOST_WINOGRAD").as_deref() {
            Ok("f2") => Some(Variant::F2),
            Ok("f4") => Some(Variant::F4),
            _ => None,
        });
        if let Some(v) = *forced {
            return v;
        }
        let [oh, ow] = g.out_hw().expect("checked by `supported`");
        if oh.min(ow) >= MIN_F4_SIDE {
            Self::F4
        } else {
            Self::F2
        }
    }
}

/// Output side (rows and columns) from which a layer takes F(4x4, 3x3). Measured per layer at
/// batch 4 (2 cores of an AMD EPYC with AVX-512, 2026-12-24, a training run beside it): faster
/// than F(2x2, 3x3) at 48x160 and 96x320 (forward 25-35% less time on the encoder's layer1 and
/// the decoder's upconv(2,1) and upconv(1,1), weight gradient up to 28% less), level or slower
/// at 24x80 and 12x40, and slower on every layer of the 64x192 training size (16x48, 32x96),
/// where the 36 weight matrices per layer and the shorter tile rows cost more than the
/// multiply-adds saved.
const MIN_F4_SIDE: usize = 48;

/// Floats of one block's transformed inputs `[c_in, ξ, T]` to aim for (about a core's L2 with
/// the block's outputs beside it); a block is at least one row of tiles.
const BLOCK_FLOATS: usize = 1 << 17;

/// Tiles a block keeps at least, so the gemms' n (forward) or k (weight gradient) stays wide
/// enough to run well; deep layers' blocks span several images.
const MIN_BLOCK_TILES: usize = 96;

/// Source index of every padded position along one axis (`-1`: a zero), long enough for the
/// last tile's window (`m·tiles + 2` positions for tile side `m`); positions past the padded
/// extent, which only feed outputs that are not written, read zeros.
fn sources(
    n: usize,
    (pad_begin, pad_end): (usize, usize),
    tiles: usize,
    m: usize,
    mode: Padding,
) -> Vec<i32> {
    let extent = n + pad_begin + pad_end;
    let n = n as isize;
    (0..m * tiles + 2)
        .map(|u| {
            let i = u as isize - pad_begin as isize;
            let v = if (0..n).contains(&i) {
                i
            } else if u >= extent {
                -1
            } else {
                match mode {
                    Padding::Zeros => -1,
                    Padding::Reflect if i < 0 => -i,
                    Padding::Reflect => 2 * (n - 1) - i,
                }
            };
            v as i32
        })
        .collect()
}

/// The tiling of one geometry: tile rows across the whole batch, in blocks.
struct Plan {
    out_hw: [usize; 2],
    /// Tiles per image: rows, columns.
    tiles: [usize; 2],
    rows: Vec<i32>,
    cols: Vec<i32>,
    /// The padded columns `[lo, hi)` that copy the input row as it is.
    col_interior: (usize, usize),
    /// Tile rows per block; a tile row is `(image, tile row)`, numbered `b·tiles[0] + ty`.
    block_rows: usize,
    variant: Variant,
}

impl Plan {
    fn new(g: &Geometry) -> Self {
        Self::with_variant(g, Variant::choose(g))
    }

    fn with_variant(g: &Geometry, variant: Variant) -> Self {
        let out_hw = g.out_hw().expect("checked by `supported`");
        let m = variant.m();
        let tiles = [out_hw[0].div_ceil(m), out_hw[1].div_ceil(m)];
        let wide = g.c_in.max(g.c_out);
        let block_rows = (BLOCK_FLOATS / (variant.xi() * wide * tiles[1]).max(1))
            .max(MIN_BLOCK_TILES.div_ceil(tiles[1]))
            .max(1);
        // As many blocks as a multiple of the threads, so that no thread runs one block more
        // than the others (5 blocks on 2 threads ran at 5/6 of both).
        let rows = g.batch * tiles[0];
        let blocks = rows
            .div_ceil(block_rows)
            .next_multiple_of(rayon::current_num_threads());
        let block_rows = rows.div_ceil(blocks).max(1);
        Self {
            out_hw,
            tiles,
            rows: sources(g.in_hw[0], g.padding[0], tiles[0], m, g.mode),
            cols: sources(g.in_hw[1], g.padding[1], tiles[1], m, g.mode),
            col_interior: {
                let lo = g.padding[1].0;
                (lo, (lo + g.in_hw[1]).min(m * tiles[1] + 2).max(lo))
            },
            block_rows,
            variant,
        }
    }

    /// `U = G g Gᵀ` of this plan's variant: `[c_out, c_in, 3, 3]` -> `[ξ, c_out, c_in]`.
    fn weight_transform(&self, g: &Geometry, weight: &[f32]) -> Vec<f32> {
        match self.variant {
            Variant::F2 => weight_transform(g, weight),
            Variant::F4 => f4::weight_transform(g, weight),
        }
    }

    /// `dW = Gᵀ dU G` of this plan's variant.
    fn weight_untransform(&self, g: &Geometry, du: &[f32]) -> Vec<f32> {
        match self.variant {
            Variant::F2 => weight_untransform(g, du),
            Variant::F4 => f4::weight_untransform(g, du),
        }
    }

    /// `V = Bᵀ d B` of one block's input channels `chans`, this plan's variant: `v` `[chans, ξ,
    /// T]`.
    fn input_transform(
        &self,
        g: &Geometry,
        x: &[f32],
        block: (usize, usize),
        chans: Range<usize>,
        v: &mut [f32],
    ) {
        match self.variant {
            Variant::F2 => input_transform(g, self, x, block, chans, v),
            Variant::F4 => f4::input_transform(g, self, x, block, chans, v),
        }
    }

    /// `dM = A dY Aᵀ` of one block's output channels `chans`, this plan's variant: `dm`
    /// `[chans, ξ, T]`.
    fn grad_transform(
        &self,
        g: &Geometry,
        dy: &[f32],
        block: (usize, usize),
        chans: Range<usize>,
        dm: &mut [f32],
    ) {
        match self.variant {
            Variant::F2 => grad_transform(g, self, dy, block, chans, dm),
            Variant::F4 => f4::grad_transform(g, self, dy, block, chans, dm),
        }
    }

    /// `Aᵀ m A` (+ bias) of one block's output channels `chans` into the output, this plan's
    /// variant: `m` `[chans, ξ, T]`.
    ///
    /// # Safety
    /// As [`output_transform`].
    unsafe fn output_transform(
        &self,
        g: &Geometry,
        m: &[f32],
        block: (usize, usize),
        chans: Range<usize>,
        bias: Option<&[f32]>,
        out: super::conv_cpu::SharedMut,
    ) {
        // SAFETY: the caller's contract, passed on.
        unsafe {
            match self.variant {
                Variant::F2 => output_transform(g, self, m, block, chans, bias, out),
                Variant::F4 => f4::output_transform(g, self, m, block, chans, bias, out),
            }
        }
    }

    fn tile_rows(&self, g: &Geometry) -> usize {
        g.batch * self.tiles[0]
    }

    /// Blocks as ranges of tile rows.
    fn blocks(&self, g: &Geometry) -> Vec<(usize, usize)> {
        let n = self.tile_rows(g);
        (0..n.div_ceil(self.block_rows))
            .map(|i| (i * self.block_rows, ((i + 1) * self.block_rows).min(n)))
            .collect()
    }

    fn block_tiles(&self, (r0, r1): (usize, usize)) -> usize {
        (r1 - r0) * self.tiles[1]
    }
}

/// Channel pairs per task of [`weight_transform`] (a 128 x 128 layer's are one task).
const WEIGHT_TASK_PAIRS: usize = 1 << 14;

/// `U = G g Gᵀ` for every (output, input) channel pair: `[c_out, c_in, 3, 3]` -> `[16, c_out,
/// c_in]`, ranges of pairs in parallel (a 512 x 256 layer's took 2.5 ms on one thread, a third
/// of its forward at batch 1).
fn weight_transform(g: &Geometry, weight: &[f32]) -> Vec<f32> {
    let pairs = g.c_out * g.c_in;
    let mut u = vec![0.0f32; XI * pairs];
    // Task `j` writes pairs `j·len ..` of each of the 16 rows.
    let len = pairs
        .div_ceil(rayon::current_num_threads())
        .clamp(1, WEIGHT_TASK_PAIRS);
    let mut parts: Vec<Vec<&mut [f32]>> = (0..pairs.div_ceil(len)).map(|_| Vec::new()).collect();
    for row in u.chunks_exact_mut(pairs) {
        for (part, piece) in parts.iter_mut().zip(row.chunks_mut(len)) {
            part.push(piece);
        }
    }
    parts
        .into_par_iter()
        .zip(weight.par_chunks(9 * len))
        .for_each(|(mut rows, w)| weight_transform_pairs(w, &mut rows));
    u
}

with_simd! {
    /// [`weight_transform`] of a range of pairs: `w` `[pairs, 3, 3]` -> `rows` 16 rows of
    /// `pairs`.
    fn weight_transform_pairs(w: &[f32], rows: &mut [&mut [f32]]) {
        let n = w.len() / 9;
        let rows: &mut [&mut [f32]; XI] = rows.try_into().expect("16 rows");
        for row in rows.iter() {
            assert_eq!(row.len(), n);
        }
        // Through a small buffer: the 16 rows lie a multiple of 4 KiB apart in the layers
        // here, so stores straight into them share one set of the L1 cache.
        let mut buf = [[0.0f32; WEIGHT_CHUNK]; XI];
        for (ci, w) in w.chunks(9 * WEIGHT_CHUNK).enumerate() {
            let len = w.len() / 9;
            for (pair, k) in w.chunks_exact(9).enumerate() {
                // G k: 4 x 3, rows (k0, (k0 + k1 + k2) / 2, (k0 - k1 + k2) / 2, k2).
                let mut gk = [[0.0f32; 3]; 4];
                for c in 0..3 {
                    let (a, b, d) = (k[c], k[3 + c], k[6 + c]);
                    gk[0][c] = a;
                    gk[1][c] = 0.5 * (a + b + d);
                    gk[2][c] = 0.5 * (a - b + d);
                    gk[3][c] = d;
                }
                for (r, row) in gk.iter().enumerate() {
                    let [a, b, d] = *row;
                    let t = [a, 0.5 * (a + b + d), 0.5 * (a - b + d), d];
                    for (c, v) in t.into_iter().enumerate() {
                        buf[r * 4 + c][pair] = v;
                    }
                }
            }
            for (row, b) in rows.iter_mut().zip(&buf) {
                row[ci * WEIGHT_CHUNK..][..len].copy_from_slice(&b[..len]);
            }
        }
    }
}

/// Pairs [`weight_transform_pairs`] transforms into its buffer at a time.
const WEIGHT_CHUNK: usize = 64;

/// `dW = Gᵀ dU G`: `[16, c_out, c_in]` -> `[c_out, c_in, 3, 3]`.
fn weight_untransform(g: &Geometry, du: &[f32]) -> Vec<f32> {
    let pairs = g.c_out * g.c_in;
    let mut dw = vec![0.0f32; 9 * pairs];
    for (pair, out) in dw.chunks_exact_mut(9).enumerate() {
        let m = |xi: usize| du[xi * pairs + pair];
        // Gᵀ m: 3 x 4, rows (m0 + (m1 + m2) / 2, (m1 - m2) / 2, (m1 + m2) / 2 + m3).
        let t: [[f32; 4]; 3] = [
            std::array::from_fn(|c| m(c) + 0.5 * (m(4 + c) + m(8 + c))),
            std::array::from_fn(|c| 0.5 * (m(4 + c) - m(8 + c))),
            std::array::from_fn(|c| 0.5 * (m(4 + c) + m(8 + c)) + m(12 + c)),
        ];
        for (r, row) in t.iter().enumerate() {
            let [a, b, d, e] = *row;
            out[r * 3] = a + 0.5 * (b + d);
            out[r * 3 + 1] = 0.5 * (b - d);
            out[r * 3 + 2] = 0.5 * (b + d) + e;
        }
    }
    dw
}

/// Fills `dst` (`m·tiles + 2` values) with one padded input row: `src` is the source row, or
/// `None` for a row of zeros; `cols` the column sources, the interior `[lo, hi)` a plain copy.
#[inline(always)]
fn gather_row(dst: &mut [f32], src: Option<&[f32]>, cols: &[i32], (lo, hi): (usize, usize)) {
    let Some(src) = src else {
        dst.fill(0.0);
        return;
    };
    for u in (0..lo.min(dst.len())).chain(hi.max(lo)..dst.len()) {
        let k = cols[u];
        dst[u] = if k >= 0 { src[k as usize] } else { 0.0 };
    }
    if hi > lo {
        let start = cols[lo] as usize;
        dst[lo..hi].copy_from_slice(&src[start..start + (hi - lo)]);
    }
}

/// `Bᵀ·(d0 .. d3)` of F(2x2, 3x3), one of the four outputs; also `B` across the columns, with
/// the window's columns as `d`.
#[inline(always)]
fn bt2(k: usize, [d0, d1, d2, d3]: [f32; 4]) -> f32 {
    match k {
        0 => d0 - d2,
        1 => d1 + d2,
        2 => d2 - d1,
        _ => d1 - d3,
    }
}

/// The padded window rows of a block's tile rows in one channel: `plane(tile row)` the input
/// plane `[H, W]` of the tile row's image -> `d` `[window, n, len]` (window row `r` of the
/// block's `i`-th tile row at `(r·n + i)·len`; the first `m·tiles + 2` values of each gathered,
/// the rest left as they are).
#[inline(always)]
fn gather_rows<'a>(
    (plan, w): (&Plan, usize),
    plane: impl Fn(usize) -> &'a [f32],
    block: (usize, usize),
    (window, len): (usize, usize),
    d: &mut [f32],
) {
    let m = plan.variant.m();
    let n = block.1 - block.0;
    let used = m * plan.tiles[1] + 2;
    for (i, tr) in (block.0..block.1).enumerate() {
        let plane = plane(tr);
        let ty = tr % plan.tiles[0];
        for r in 0..window {
            let src = plan.rows[m * ty + r];
            let src = (src >= 0).then(|| &plane[src as usize * w..][..w]);
            let dst = &mut d[(r * n + i) * len..][..used];
            gather_row(dst, src, &plan.cols, plan.col_interior);
        }
    }
}

/// Tiles per row from which [`input_transform`] computes each tile row's `B` straight into
/// place; shorter rows are computed as one loop over the block, a spare tile per row, then
/// [`compact`]ed. Measured per block on one core of an AMD EPYC with AVX-512 (2026-12-25):
/// straight into place took 0.066 against 0.085 ms at 40 tiles per row and 0.070 against 0.044
/// ms at 24.
const DIRECT_ROW_TILES: usize = 32;

/// Copies each tile row's `tw` tiles out of rows `tw + 1` long (`p`, the last of each row
/// unused) into `dst`, packed.
#[inline(always)]
fn compact(p: &[f32], tw: usize, dst: &mut [f32]) {
    for (dst, src) in dst.chunks_exact_mut(tw).zip(p.chunks(tw + 1)) {
        dst.copy_from_slice(&src[..tw]);
    }
}

with_simd! {
    /// `V = Bᵀ d B` of every tile of a block for the input channels `chans`: `x` `[B, c_in, H,
    /// W]` -> `v` `[chans, 16, T]` (T = the block's tiles, row-major by tile row then column).
    ///
    /// Per channel, over all the block's tile rows at once, so that every loop is as long as
    /// the block (one tile row's loops, 20-odd long, left most of the work to scalar
    /// remainders): the four window rows of every tile row are gathered side by side (`2·tw +
    /// 2` columns each), `Bᵀ` combines them (`d0 − d2, d1 + d2, d2 − d1, d1 − d3`) into even
    /// and odd columns (tile `tx` reads columns `2tx .. 2tx + 3`: even `tx, tx + 1`, odd `tx,
    /// tx + 1`), and `B` across them gives `tw + 1` values per tile row, the last unused.
    fn input_transform(g: &Geometry, plan: &Plan, x: &[f32], block: (usize, usize), chans: Range<usize>, v: &mut [f32]) {
        let [h, w] = g.in_hw;
        let tw = plan.tiles[1];
        let n = block.1 - block.0;
        let t_len = n * tw;
        let len = 2 * tw + 2;
        let half = tw + 1;
        let mut d = vec![0.0f32; 4 * n * len];
        let mut even = vec![0.0f32; n * half];
        let mut odd = vec![0.0f32; n * half];
        let mut p = vec![0.0f32; n * half];
        for (cl, c) in chans.enumerate() {
            let plane = |tr: usize| &x[(tr / plan.tiles[0] * g.c_in + c) * h * w..][..h * w];
            gather_rows((plan, w), plane, block, (4, len), &mut d);
            let ds: [&[f32]; 4] = std::array::from_fn(|r| &d[r * n * len..][..n * len]);
            let [d0, d1, d2, d3] = ds;
            let base = cl * XI * t_len;
            unroll!(R in [0, 1, 2, 3] => {
                let cols = d0.chunks_exact(2).zip(d1.chunks_exact(2));
                let cols = cols.zip(d2.chunks_exact(2).zip(d3.chunks_exact(2)));
                for ((e, o), ((a, b), (c, d))) in even.iter_mut().zip(odd.iter_mut()).zip(cols) {
                    *e = bt2(R, [a[0], b[0], c[0], d[0]]);
                    *o = bt2(R, [a[1], b[1], c[1], d[1]]);
                }
                unroll!(K in [0, 1, 2, 3] => {
                    let dst = &mut v[base + (4 * R + K) * t_len..][..t_len];
                    if tw >= DIRECT_ROW_TILES {
                        let rows = even.chunks_exact(half).zip(odd.chunks_exact(half));
                        for (dst, (e, o)) in dst.chunks_exact_mut(tw).zip(rows) {
                            let (e0, e1, o0, o1) = (&e[..tw], &e[1..], &o[..tw], &o[1..]);
                            for (t, y) in dst.iter_mut().enumerate() {
                                // The window's columns: even tx, odd tx, even tx + 1, odd tx + 1.
                                *y = bt2(K, [e0[t], o0[t], e1[t], o1[t]]);
                            }
                        }
                    } else {
                        let cols = n * half - 1;
                        let (e0, e1) = (&even[..cols], &even[1..]);
                        let (o0, o1) = (&odd[..cols], &odd[1..]);
                        for (q, y) in p[..cols].iter_mut().enumerate() {
                            *y = bt2(K, [e0[q], o0[q], e1[q], o1[q]]);
                        }
                        compact(&p, tw, dst);
                    }
                });
            });
        }
    }
}

/// The output rows of tile row `ty` of image `b`, channel `co`: `(i, row)` for the rows
/// `m·ty + i` that lie inside the output (`i < m`, the tile side), each `out_w` long.
///
/// # Safety
/// `out` must be valid for the whole output `[B, c_out, out_h, out_w]`, and no other thread may
/// touch these rows while the slices live.
unsafe fn output_rows<'a>(
    g: &Geometry,
    plan: &Plan,
    out: super::conv_cpu::SharedMut,
    b: usize,
    co: usize,
    ty: usize,
) -> impl Iterator<Item = (usize, &'a mut [f32])> {
    let [oh, ow] = plan.out_hw;
    let plane = (b * g.c_out + co) * oh * ow;
    let m = plan.variant.m();
    (0..m).take_while(move |i| m * ty + i < oh).map(move |i| {
        let y = m * ty + i;
        // SAFETY: row y < oh of this plane lies inside the output, and the caller keeps it to
        // this task alone.
        (i, unsafe {
            std::slice::from_raw_parts_mut(out.at(plane + y * ow), ow)
        })
    })
}

/// `Aᵀ m A` of every tile of a block, plus the bias, into the output channels `chans`: `m`
/// `[chans, 16, T]` -> `out` `[B, c_out, out_h, out_w]` (the block's rows only). Per channel, `A` across the columns
/// (`m0 + m1 + m2`, `m1 − m2 − m3`: each transformed row's even and odd output columns) and
/// `Aᵀ` over the rows run over all the block's tiles at once ([`output_tiles`]), as in
/// [`f4::output_transform`]; then each output row takes its even and odd columns.
///
/// # Safety
/// `out` must be valid for the whole output, and no other thread may write this block's rows
/// of these channels.
unsafe fn output_transform(
    g: &Geometry,
    plan: &Plan,
    m: &[f32],
    block: (usize, usize),
    chans: Range<usize>,
    bias: Option<&[f32]>,
    out: super::conv_cpu::SharedMut,
) {
    let tw = plan.tiles[1];
    let t_len = plan.block_tiles(block);
    let mut cols = vec![0.0f32; 8 * t_len];
    let mut lines = vec![0.0f32; 4 * t_len];
    for (cl, co) in chans.enumerate() {
        let b0 = bias.map_or(0.0, |b| b[co]);
        let ms: [&[f32]; XI] = std::array::from_fn(|xi| &m[(cl * XI + xi) * t_len..][..t_len]);
        output_tiles(&ms, &mut cols, b0, &mut lines);
        for (i, tr) in (block.0..block.1).enumerate() {
            let (b, ty) = (tr / plan.tiles[0], tr % plan.tiles[0]);
            // SAFETY: the caller's contract (this block's rows are this task's alone).
            for (half, row) in unsafe { output_rows(g, plan, out, b, co, ty) } {
                let line = |parity: usize| &lines[(2 * half + parity) * t_len + i * tw..][..tw];
                let (even, odd) = (line(0), line(1));
                let pairs = row.len() / 2;
                let (full, tail) = row.split_at_mut(2 * pairs);
                for ((pair, &e), &o) in full.chunks_exact_mut(2).zip(even).zip(odd) {
                    (pair[0], pair[1]) = (e, o);
                }
                if let Some(last) = tail.first_mut() {
                    *last = even[pairs];
                }
            }
        }
    }
}

with_simd! {
    /// `A` across the columns, then `Aᵀ` over the rows, plus the bias, of every tile of a block
    /// in one channel: `ms` its 16 transformed rows (`T` values each), `cols` scratch `[4, 2, T]`
    /// -> `lines` `[2, 2, T]` (output row within the tile, column parity, tile).
    fn output_tiles(ms: &[&[f32]; XI], cols: &mut [f32], b0: f32, lines: &mut [f32]) {
        let n = ms[0].len();
        for r in 0..4 {
            let [m0, m1, m2, m3] = [&ms[4 * r][..n], &ms[4 * r + 1][..n], &ms[4 * r + 2][..n], &ms[4 * r + 3][..n]];
            let (ev, od) = cols[2 * r * n..][..2 * n].split_at_mut(n);
            for t in 0..n {
                ev[t] = m0[t] + m1[t] + m2[t];
                od[t] = m1[t] - m2[t] - m3[t];
            }
        }
        for parity in 0..2 {
            let part = |r: usize| &cols[(2 * r + parity) * n..][..n];
            let [a, b1, c1, d1] = [part(0), part(1), part(2), part(3)];
            let (top, bottom) = lines.split_at_mut(2 * n);
            let (top, bottom) = (&mut top[parity * n..][..n], &mut bottom[parity * n..][..n]);
            for t in 0..n {
                top[t] = b0 + (a[t] + b1[t] + c1[t]);
                bottom[t] = b0 + (b1[t] - c1[t] - d1[t]);
            }
        }
    }
}

/// `A·(y0, y1)` of F(2x2, 3x3), one of the four outputs (`y0, y0 + y1, y0 − y1, −y1`).
#[inline(always)]
fn a2(k: usize, [y0, y1]: [f32; 2]) -> f32 {
    match k {
        0 => y0,
        1 => y0 + y1,
        2 => y0 - y1,
        _ => -y1,
    }
}

with_simd! {
    /// `dM = A dY Aᵀ` of every tile of a block for the output channels `chans`: `dy` `[B, c_out,
    /// out_h, out_w]` -> `dm` `[chans, 16, T]` (positions past the output count as zero
    /// gradient). Per channel, the two output rows of every tile row are split into even and
    /// odd columns, then `A` over the rows and `A` across the columns run over all the block's
    /// tiles at once, as in `f4::grad_transform`.
    fn grad_transform(g: &Geometry, plan: &Plan, dy: &[f32], block: (usize, usize), chans: Range<usize>, dm: &mut [f32]) {
        let [oh, ow] = plan.out_hw;
        let tw = plan.tiles[1];
        let t_len = plan.block_tiles(block);
        // Output row h of a tile, column parity p, tile: ys[(2h + p)·T + tile].
        let mut ys = vec![0.0f32; 4 * t_len];
        let mut row2 = vec![0.0f32; 2 * tw];
        let (mut e, mut o) = (vec![0.0f32; t_len], vec![0.0f32; t_len]);
        for (cl, co) in chans.enumerate() {
            for (i, tr) in (block.0..block.1).enumerate() {
                let (b, ty) = (tr / plan.tiles[0], tr % plan.tiles[0]);
                let plane = &dy[(b * g.c_out + co) * oh * ow..][..oh * ow];
                for half in 0..2 {
                    let row = 2 * ty + half;
                    let (ev, rest) = ys[2 * half * t_len + i * tw..].split_at_mut(t_len);
                    let (ev, od) = (&mut ev[..tw], &mut rest[..tw]);
                    if row >= oh {
                        ev.fill(0.0);
                        od.fill(0.0);
                        continue;
                    }
                    row2[..ow].copy_from_slice(&plane[row * ow..][..ow]);
                    row2[ow..].fill(0.0);
                    for ((e, o), pair) in ev.iter_mut().zip(od.iter_mut()).zip(row2.chunks_exact(2)) {
                        (*e, *o) = (pair[0], pair[1]);
                    }
                }
            }
            let part = |p: usize| &ys[p * t_len..][..t_len];
            let [y0e, y0o, y1e, y1o] = [part(0), part(1), part(2), part(3)];
            let base = cl * XI * t_len;
            unroll!(R in [0, 1, 2, 3] => {
                // A over the rows, for even and odd columns.
                for t in 0..t_len {
                    e[t] = a2(R, [y0e[t], y1e[t]]);
                    o[t] = a2(R, [y0o[t], y1o[t]]);
                }
                unroll!(K in [0, 1, 2, 3] => {
                    let dst = &mut dm[base + (4 * R + K) * t_len..][..t_len];
                    for (d, (&e, &o)) in dst.iter_mut().zip(e.iter().zip(&o)) {
                        *d = a2(K, [e, o]);
                    }
                });
            });
        }
    }
}

thread_local! {
    /// Each thread's transform buffers, kept between calls: fresh buffers of this size cost
    /// first-touch page faults on every convolution.
    static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` on `len` floats of this thread's scratch (contents unspecified), or on a fresh
/// buffer when the scratch is in use further up this thread's stack (a gemm's rayon join can
/// run another task here).
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f32]) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => {
            if buf.len() < len {
                buf.resize(len, 0.0);
            }
            f(&mut buf[..len])
        }
        Err(_) => f(&mut vec![0.0f32; len]),
    })
}

/// Forward convolution of a geometry that [`applies`].
///
/// # Shapes
/// `x` `[B, c_in, H, W]`, `weight` `[c_out, c_in, 3, 3]`, `bias` `[c_out]` ->
/// `[B, c_out, out_h, out_w]` (row-major, returned flat).
pub(crate) fn forward(g: &Geometry, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    forward_with(g, &Plan::new(g), x, weight, bias)
}

/// How a layer's work is spread over the threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Schedule {
    /// Blocks of tile rows in parallel, each transformed, multiplied and transformed back on
    /// one thread while its data stay in that core's cache.
    Blocks,
    /// The whole layer as one block, in phases: the transforms in parallel over channels, the
    /// products in parallel over output channels (forward) or positions ξ (weight gradient).
    /// For layers with too few blocks to keep every thread busy, such as batch 1 at 12x40,
    /// whose two blocks ran one after the other with one thread in the transforms and `gemm`
    /// spreading each of the small products over the threads.
    Phased,
}

impl Schedule {
    fn of(g: &Geometry, plan: &Plan) -> Self {
        if plan.blocks(g).len() < 2 * rayon::current_num_threads() {
            Self::Phased
        } else {
            Self::Blocks
        }
    }
}

/// Consecutive ranges covering `0..n`, about `parts` of them, each a multiple of `align` long
/// but the last.
fn channel_ranges(n: usize, parts: usize, align: usize) -> Vec<Range<usize>> {
    let len = n
        .div_ceil(parts.max(1))
        .next_multiple_of(align.max(1))
        .max(1);
    (0..n.div_ceil(len))
        .map(|i| i * len..((i + 1) * len).min(n))
        .collect()
}

/// `M_ξ = U_ξ · V_ξ` for every ξ, for the output channels `chans`, on this thread.
///
/// # Shapes
/// `u` `[ξ, c_out, c_in]`, `v` `[c_in, ξ, t]` -> `m` `[chans, ξ, t]`.
fn forward_products(
    g: &Geometry,
    plan: &Plan,
    (u, v): (&[f32], &[f32]),
    t: usize,
    chans: &Range<usize>,
    m: &mut [f32],
) {
    let xi_n = plan.variant.xi();
    let rows = chans.len();
    for xi in 0..xi_n {
        product::product(
            (rows, t, g.c_in),
            xi_n * t,
            &mut m[xi * t..],
            &u[(xi * g.c_out + chans.start) * g.c_in..][..rows * g.c_in],
            &v[xi * t..],
        );
    }
}

/// [`forward`] on a given plan (its variant).
fn forward_with(
    g: &Geometry,
    plan: &Plan,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
) -> Vec<f32> {
    forward_scheduled(g, plan, Schedule::of(g, plan), x, weight, bias)
}

/// [`forward`] on a given plan and schedule.
fn forward_scheduled(
    g: &Geometry,
    plan: &Plan,
    schedule: Schedule,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
) -> Vec<f32> {
    let u = plan.weight_transform(g, weight);
    let xi_n = plan.variant.xi();
    let [oh, ow] = plan.out_hw;
    let mut out = vec![0.0f32; g.batch * g.c_out * oh * ow];
    let dst = super::conv_cpu::SharedMut::new(&mut out);
    match schedule {
        Schedule::Blocks => plan.blocks(g).par_iter().for_each(|&block| {
            let t = plan.block_tiles(block);
            with_scratch(xi_n * (g.c_in + g.c_out) * t, |buf| {
                let (v, m) = buf.split_at_mut(xi_n * g.c_in * t);
                plan.input_transform(g, x, block, 0..g.c_in, v);
                forward_products(g, plan, (&u, v), t, &(0..g.c_out), m);
                // SAFETY: blocks are disjoint ranges of tile rows, so each writes its own rows.
                unsafe { plan.output_transform(g, m, block, 0..g.c_out, bias, dst) };
            });
        }),
        Schedule::Phased => {
            let block = (0, plan.tile_rows(g));
            let t = plan.block_tiles(block);
            let row = xi_n * t;
            let parts = 2 * rayon::current_num_threads();
            with_scratch(g.c_in * row, |v| {
                let ins = channel_ranges(g.c_in, parts, 1);
                v.par_chunks_mut(ins[0].len() * row)
                    .zip(ins)
                    .for_each(|(v, chans)| plan.input_transform(g, x, block, chans, v));
                let v = &*v;
                // Multiples of the product kernel's 8 rows.
                let outs = channel_ranges(g.c_out, parts, 8);
                outs.into_par_iter().for_each(|chans| {
                    with_scratch(chans.len() * row, |m| {
                        forward_products(g, plan, (&u, v), t, &chans, m);
                        // SAFETY: each task writes the rows of its own output channels.
                        unsafe { plan.output_transform(g, m, block, chans, bias, dst) };
                    });
                });
            });
        }
    }
    out
}

/// `dU_ξ (+)= dM_ξ · V_ξᵀ` for one ξ, on this thread.
///
/// # Shapes
/// `dm` `[c_out, ξ, t]`, `v` `[c_in, ξ, t]` -> `du` `[c_out, c_in]`.
fn weight_product(
    g: &Geometry,
    plan: &Plan,
    (xi, t): (usize, usize),
    (dm, v): (&[f32], &[f32]),
    du: &mut [f32],
    accumulate: bool,
) {
    let ld = plan.variant.xi() * t;
    super::conv_cpu::product(
        (g.c_out, g.c_in, t),
        (du, g.c_in),
        (&dm[xi * t..], ld),
        (&v[xi * t..], ld),
        true,
        accumulate,
    );
}

/// Weight gradient of a geometry that [`applies`], then transformed back. In blocks: fixed
/// contiguous runs of blocks, one per thread, each summing `dM_ξ · V_ξᵀ` into its own `[ξ,
/// c_out, c_in]`, the parts added in order (the result does not depend on scheduling). Phased:
/// one product per ξ over the whole layer.
///
/// # Shapes
/// `x` `[B, c_in, H, W]`, `dy` `[B, c_out, out_h, out_w]` -> `[c_out, c_in, 3, 3]`.
pub(crate) fn weight_grad(g: &Geometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    weight_grad_with(g, &Plan::new(g), x, dy)
}

/// [`weight_grad`] on a given plan (its variant).
fn weight_grad_with(g: &Geometry, plan: &Plan, x: &[f32], dy: &[f32]) -> Vec<f32> {
    weight_grad_scheduled(g, plan, Schedule::of(g, plan), x, dy)
}

/// [`weight_grad`] on a given plan and schedule.
fn weight_grad_scheduled(
    g: &Geometry,
    plan: &Plan,
    schedule: Schedule,
    x: &[f32],
    dy: &[f32],
) -> Vec<f32> {
    let pairs = g.c_out * g.c_in;
    let xi_n = plan.variant.xi();
    let threads = rayon::current_num_threads();
    let du = match schedule {
        Schedule::Blocks => {
            let sum = |run: &[(usize, usize)]| {
                let mut du = vec![0.0f32; xi_n * pairs];
                for &block in run {
                    let t = plan.block_tiles(block);
                    with_scratch(xi_n * (g.c_in + g.c_out) * t, |buf| {
                        let (v, dm) = buf.split_at_mut(xi_n * g.c_in * t);
                        plan.input_transform(g, x, block, 0..g.c_in, v);
                        plan.grad_transform(g, dy, block, 0..g.c_out, dm);
                        for (xi, du) in du.chunks_exact_mut(pairs).enumerate() {
                            weight_product(g, plan, (xi, t), (dm, v), du, true);
                        }
                    });
                }
                du
            };
            let blocks = plan.blocks(g);
            let parts: Vec<Vec<f32>> = blocks
                .par_chunks(blocks.len().div_ceil(threads))
                .map(sum)
                .collect();
            let mut parts = parts.into_iter();
            let mut du = parts.next().unwrap_or_else(|| vec![0.0; xi_n * pairs]);
            for part in parts {
                du.iter_mut().zip(&part).for_each(|(a, b)| *a += b);
            }
            du
        }
        Schedule::Phased => {
            let block = (0, plan.tile_rows(g));
            let t = plan.block_tiles(block);
            let row = xi_n * t;
            with_scratch((g.c_in + g.c_out) * row, |buf| {
                let (v, dm) = buf.split_at_mut(g.c_in * row);
                let ins = channel_ranges(g.c_in, threads, 1);
                let outs = channel_ranges(g.c_out, threads, 1);
                let (v_len, dm_len) = (ins[0].len() * row, outs[0].len() * row);
                rayon::join(
                    || {
                        v.par_chunks_mut(v_len)
                            .zip(ins)
                            .for_each(|(v, chans)| plan.input_transform(g, x, block, chans, v))
                    },
                    || {
                        dm.par_chunks_mut(dm_len)
                            .zip(outs)
                            .for_each(|(dm, chans)| plan.grad_transform(g, dy, block, chans, dm))
                    },
                );
                let (v, dm) = (&*v, &*dm);
                let mut du = vec![0.0f32; xi_n * pairs];
                du.par_chunks_mut(pairs)
                    .enumerate()
                    .for_each(|(xi, du)| weight_product(g, plan, (xi, t), (dm, v), du, false));
                du
            })
        }
    };
    plan.weight_untransform(g, &du)
}

#[cfg(test)]
mod tests {
    use super::super::conv_cpu::tests::values;
    use super::super::conv_cpu::{forward_im2col, weight_grad_im2col};
    use super::*;

    fn geometry(
        batch: usize,
        c: [usize; 2],
        hw: [usize; 2],
        pad: usize,
        mode: Padding,
    ) -> Geometry {
        Geometry {
            batch,
            c_in: c[0],
            in_hw: hw,
            c_out: c[1],
            kernel: [3, 3],
            stride: [1, 1],
            padding: [(pad, pad), (pad, pad)],
            dilation: [1, 1],
            mode,
        }
    }

    /// Odd and even sizes (partial tiles), unpadded, both paddings, one block, blocks spanning
    /// images, and enough blocks for the parallel path.
    fn cases() -> Vec<Geometry> {
        vec![
            geometry(2, [3, 4], [9, 11], 1, Padding::Zeros),
            geometry(3, [5, 7], [2, 3], 1, Padding::Reflect),
            geometry(1, [2, 3], [7, 8], 0, Padding::Zeros),
            geometry(2, [6, 5], [13, 17], 1, Padding::Reflect),
            geometry(4, [40, 24], [6, 10], 1, Padding::Zeros),
            geometry(1, [8, 3], [100, 200], 1, Padding::Reflect),
            geometry(2, [1, 2], [9, 5], 2, Padding::Zeros),
            geometry(1, [8, 3], [200, 160], 1, Padding::Zeros),
        ]
    }

    const VARIANTS: [Variant; 2] = [Variant::F2, Variant::F4];

    /// Each case runs both schedules, whatever [`Schedule::of`] would pick for it.
    const SCHEDULES: [Schedule; 2] = [Schedule::Blocks, Schedule::Phased];

    /// `got` within `tol` of `want`'s largest magnitude everywhere: f32 sums in another order,
    /// plus the transforms' roundings. F(2x2, 3x3) is held to 1e-5, F(4x4, 3x3), whose
    /// transforms have larger coefficients, to 5e-5.
    fn assert_close(got: &[f32], want: &[f32], g: &Geometry, v: Variant) {
        assert_eq!(got.len(), want.len());
        let tol = match v {
            Variant::F2 => 1e-5,
            Variant::F4 => 5e-5,
        };
        let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
        let diff = got
            .iter()
            .zip(want)
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        assert!(diff < tol * scale, "{v:?} {g:?}: {}", diff / scale);
    }

    #[test]
    fn forward_matches_im2col() {
        let cases = cases();
        let plan = |g: &Geometry| Plan::with_variant(g, Variant::F2);
        assert!(plan(&cases[5]).blocks(&cases[5]).len() >= 4);
        let f4 = Plan::with_variant(&cases[7], Variant::F4);
        assert!(f4.blocks(&cases[7]).len() >= 4);
        assert!(plan(&cases[4]).block_rows > plan(&cases[4]).tiles[0]);
        // Blocks come in multiples of the threads, and the small cases are phased.
        let threads = rayon::current_num_threads();
        assert_eq!(plan(&cases[5]).blocks(&cases[5]).len() % threads, 0);
        assert_eq!(Schedule::of(&cases[0], &plan(&cases[0])), Schedule::Phased);
        for g in cases {
            assert!(g.supported());
            let x = values(g.batch * g.c_in * g.in_hw[0] * g.in_hw[1], 1);
            let w = values(g.c_out * g.c_in * 9, 2);
            let bias = values(g.c_out, 3);
            let want = forward_im2col(&g, &x, &w, Some(&bias));
            for v in VARIANTS {
                let plan = Plan::with_variant(&g, v);
                for schedule in SCHEDULES {
                    let got = forward_scheduled(&g, &plan, schedule, &x, &w, Some(&bias));
                    assert_close(&got, &want, &g, v);
                }
            }
        }
    }

    /// A tile's forward sums run in the same order whichever schedule holds it, so the two
    /// give the same bits.
    #[test]
    fn both_schedules_give_the_same_forward() {
        use crate::simd::tests::bits;
        for g in cases() {
            let x = values(g.batch * g.c_in * g.in_hw[0] * g.in_hw[1], 9);
            let w = values(g.c_out * g.c_in * 9, 10);
            let bias = values(g.c_out, 11);
            for v in VARIANTS {
                let plan = Plan::with_variant(&g, v);
                let [a, b] =
                    SCHEDULES.map(|s| bits(&forward_scheduled(&g, &plan, s, &x, &w, Some(&bias))));
                assert_eq!(a, b, "{v:?} {g:?}");
            }
        }
    }

    #[test]
    fn weight_grad_matches_im2col() {
        for g in cases() {
            let x = values(g.batch * g.c_in * g.in_hw[0] * g.in_hw[1], 4);
            let [oh, ow] = g.out_hw().unwrap();
            let dy = values(g.batch * g.c_out * oh * ow, 5);
            let want = weight_grad_im2col(&g, &x, &dy);
            for v in VARIANTS {
                let plan = Plan::with_variant(&g, v);
                for schedule in SCHEDULES {
                    let got = weight_grad_scheduled(&g, &plan, schedule, &x, &dy);
                    assert_close(&got, &want, &g, v);
                }
            }
        }
    }

    /// The transforms compiled for AVX-512 and AVX2 give the baseline build's bits (no FMA
    /// contraction), in the forward and in the weight gradient (which runs both transforms),
    /// on both schedules.
    #[test]
    fn both_versions_give_the_same_bits() {
        use crate::simd::tests::{avx2_only, baseline, bits, dispatched};
        for g in cases() {
            let x = values(g.batch * g.c_in * g.in_hw[0] * g.in_hw[1], 6);
            let w = values(g.c_out * g.c_in * 9, 7);
            let [oh, ow] = g.out_hw().unwrap();
            let dy = values(g.batch * g.c_out * oh * ow, 8);
            for (v, schedule) in VARIANTS.into_iter().flat_map(|v| SCHEDULES.map(|s| (v, s))) {
                let plan = Plan::with_variant(&g, v);
                let run = || {
                    let y = bits(&forward_scheduled(&g, &plan, schedule, &x, &w, None));
                    let dw = weight_grad_scheduled(&g, &plan, schedule, &x, &dy);
                    (y, bits(&dw))
                };
                let base = baseline(run);
                assert_eq!(dispatched(run), base, "{v:?} {schedule:?} {g:?}");
                assert_eq!(avx2_only(run), base, "{v:?} {schedule:?} {g:?}");
            }
        }
    }

    #[test]
    fn the_transforms_invert_on_one_tile() {
        // One channel, one 2x2 tile, no padding: Winograd equals the direct sums.
        let g = Geometry {
            batch: 1,
            c_in: 1,
            in_hw: [4, 4],
            c_out: 1,
            kernel: [3, 3],
            stride: [1, 1],
            padding: [(0, 0), (0, 0)],
            dilation: [1, 1],
            mode: Padding::Zeros,
        };
        let x: Vec<f32> = (0..16).map(|i| (i * i % 7) as f32 - 3.0).collect();
        let w: Vec<f32> = (0..9).map(|i| (i % 4) as f32 * 0.5 - 0.75).collect();
        let y = forward(&g, &x, &w, Some(&[0.25]));
        for (r, c) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            let mut s = 0.25;
            for i in 0..3 {
                for j in 0..3 {
                    s += x[(r + i) * 4 + c + j] * w[i * 3 + j];
                }
            }
            assert!(
                (y[r * 2 + c] - s).abs() < 1e-5,
                "{r},{c}: {} vs {s}",
                y[r * 2 + c]
            );
        }
    }

    /// Wide 3x3 layers take this path through the public functions, and their three passes
    /// satisfy the adjoint identities `<dy, conv(x)> = <input_grad(dy), x> = <weight_grad(x,
    /// dy), w>` (the input gradient is itself a Winograd forward here).
    #[test]
    fn wide_layers_dispatch_here_and_their_gradients_are_adjoints() {
        use super::super::conv_cpu;
        let narrow = geometry(2, [16, 32], [16, 16], 1, Padding::Zeros);
        let small = geometry(1, [32, 32], [15, 16], 1, Padding::Zeros);
        assert!(!applies(&narrow) && !applies(&small));
        // Small maps take this path when the batch holds enough of them (the joined pose pass).
        let many = geometry(64, [32, 32], [4, 12], 1, Padding::Zeros);
        let few = geometry(8, [32, 32], [4, 12], 1, Padding::Zeros);
        assert!(applies(&many) && !applies(&few));
        // F(2x2, 3x3) at 17x16, F(4x4, 3x3) from 48x48 on.
        let shapes = [([17, 16], Variant::F2), ([48, 50], Variant::F4)];
        for (mode, (hw, variant)) in [Padding::Zeros, Padding::Reflect]
            .into_iter()
            .flat_map(|m| shapes.map(|s| (m, s)))
        {
            let g = geometry(2, [32, 40], hw, 1, mode);
            assert!(applies(&g));
            if std::env::var_os("BASEBOOST_WINOGRAD").is_none() {
                assert_eq!(Plan::new(&g).variant, variant);
            }
            let x = values(g.batch * g.c_in * hw[0] * hw[1], 6);
            let w = values(g.c_out * g.c_in * 9, 7);
            let y = conv_cpu::forward(&g, &x, &w, None);
            let dy = values(y.len(), 8);
            let dot = |a: &[f32], b: &[f32]| {
                let terms = a.iter().zip(b).map(|(a, b)| f64::from(a * b));
                (terms.clone().sum::<f64>(), terms.map(f64::abs).sum::<f64>())
            };
            let (lhs, scale) = dot(&dy, &y);
            let (via_x, _) = dot(&conv_cpu::input_grad(&g, &w, &dy), &x);
            let (via_w, _) = dot(&conv_cpu::weight_grad(&g, &x, &dy), &w);
            assert!(
                (via_x - lhs).abs() < 1e-6 * scale,
                "input grad {mode:?} {hw:?}"
            );
            assert!(
                (via_w - lhs).abs() < 1e-6 * scale,
                "weight grad {mode:?} {hw:?}"
            );
        }
    }

    #[test]
    fn sources_reflect_and_pad() {
        // Three positions padded by one on each side: extent 5, windows reach position 5.
        assert_eq!(
            sources(3, (1, 1), 2, 2, Padding::Zeros),
            vec![-1, 0, 1, 2, -1, -1]
        );
        assert_eq!(
            sources(3, (1, 1), 2, 2, Padding::Reflect),
            vec![1, 0, 1, 2, 1, -1]
        );
        // F(4x4, 3x3): one 4-wide tile reads 6 positions.
        assert_eq!(
            sources(3, (1, 1), 1, 4, Padding::Reflect),
            vec![1, 0, 1, 2, 1, -1]
        );
    }
}
