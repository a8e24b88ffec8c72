//! The transforms of Winograd F(4x4, 3x3): 4x4 output tiles from 6x6 input windows, 36
//! transformed positions per tile (Lavin & Gray 2016, interpolation points 0, ±1, ±2, ∞):
//!
//! ```text
//! Bᵀ = | 4   0  −5   0   1   0 |    G = |  1/4     0     0  |    Aᵀ = | 1  1   1  1   1  0 |
//!      | 0  −4  −4   1   1   0 |        | −1/6  −1/6  −1/6 |         | 0  1  −1  2  −2  0 |
//!      | 0   4  −4  −1   1   0 |        | −1/6   1/6  −1/6 |         | 0  1   1  4   4  0 |
//!      | 0  −2  −1   2   1   0 |        | 1/24  1/12   1/6 |         | 0  1  −1  8  −8  1 |
//!      | 0   2  −1  −2   1   0 |        | 1/24 −1/12   1/6 |
//!      | 0   4   0  −5   0   1 |        |   0     0     1  |
//! ```
//!
//! 36 multiply-adds per 16 outputs and channel pair where F(2x2, 3x3) does 64 and im2col + gemm
//! 144, and 2.25 transformed values per output instead of 4. The price is precision: the
//! transforms' larger coefficients gave errors of about 4e-6 of the output's magnitude over a
//! 64-channel sum in f32 (one tile, against a float64 sum), and 2e-6 against im2col + gemm in
//! the tests, which bound it at 5e-5.
//!
//! Every function mirrors its F(2x2, 3x3) twin in the parent module, with the same layouts
//! (`[C, 36, T]`, position `ξ = 6·r + c` for row transform `r` and column transform `c`), whole
//! rows at a time; the columns of a row are split into their four phases (column mod 4) so that
//! every loop runs over contiguous memory. The output transform runs its two stages over all the
//! tiles of a block at once, the loops' length the block's rather than one tile row's.

use std::ops::Range;

use super::super::conv_cpu::{Geometry, SharedMut};
use super::{Plan, gather_row, output_rows};
use crate::simd::with_simd;

/// Transformed positions per tile.
pub(super) const XI: usize = 36;

/// Row `i` of `pairs` values of `buf`.
#[inline(always)]
fn row(buf: &[f32], i: usize, pairs: usize) -> &[f32] {
    &buf[i * pairs..][..pairs]
}

/// `t = Bᵀ·(d0 .. d5)`, one of the six outputs, for six values (a column or a row of a window).
#[inline(always)]
fn bt(k: usize, d: [f32; 6]) -> f32 {
    let [d0, d1, d2, d3, d4, d5] = d;
    match k {
        0 => 4.0 * d0 - 5.0 * d2 + d4,
        1 => -4.0 * d1 - 4.0 * d2 + d3 + d4,
        2 => 4.0 * d1 - 4.0 * d2 - d3 + d4,
        3 => -2.0 * d1 - d2 + 2.0 * d3 + d4,
        4 => 2.0 * d1 - d2 - 2.0 * d3 + d4,
        _ => 4.0 * d1 - 5.0 * d3 + d5,
    }
}

/// `y = Aᵀ·(m0 .. m5)`, one of the four outputs.
#[inline(always)]
fn at(j: usize, m: [f32; 6]) -> f32 {
    let [m0, m1, m2, m3, m4, m5] = m;
    match j {
        0 => m0 + m1 + m2 + m3 + m4,
        1 => m1 - m2 + 2.0 * (m3 - m4),
        2 => m1 + m2 + 4.0 * (m3 + m4),
        _ => m1 - m2 + 8.0 * (m3 - m4) + m5,
    }
}

/// `e = A·(y0 .. y3)`, one of the six outputs (the transpose of [`at`]).
#[inline(always)]
fn a(r: usize, y: [f32; 4]) -> f32 {
    let [y0, y1, y2, y3] = y;
    match r {
        0 => y0,
        1 => y0 + y1 + y2 + y3,
        2 => y0 - y1 + y2 - y3,
        3 => y0 + 2.0 * y1 + 4.0 * y2 + 8.0 * y3,
        4 => y0 - 2.0 * y1 + 4.0 * y2 - 8.0 * y3,
        _ => y3,
    }
}

const SIXTH: f32 = 1.0 / 6.0;
const TWELFTH: f32 = 1.0 / 12.0;
const TWENTY_FOURTH: f32 = 1.0 / 24.0;

/// `G·(g0, g1, g2)`, one of the six outputs.
#[inline(always)]
fn gk(r: usize, [g0, g1, g2]: [f32; 3]) -> f32 {
    match r {
        0 => 0.25 * g0,
        1 => -SIXTH * (g0 + g1 + g2),
        2 => -SIXTH * (g0 - g1 + g2),
        3 => TWENTY_FOURTH * g0 + TWELFTH * g1 + SIXTH * g2,
        4 => TWENTY_FOURTH * g0 - TWELFTH * g1 + SIXTH * g2,
        _ => g2,
    }
}

/// `Gᵀ·(m0 .. m5)`, one of the three outputs (the transpose of [`gk`]).
#[inline(always)]
fn gt(a: usize, m: [f32; 6]) -> f32 {
    let [m0, m1, m2, m3, m4, m5] = m;
    match a {
        0 => 0.25 * m0 - SIXTH * (m1 + m2) + TWENTY_FOURTH * (m3 + m4),
        1 => SIXTH * (m2 - m1) + TWELFTH * (m3 - m4),
        _ => SIXTH * (m3 + m4 - m1 - m2) + m5,
    }
}

with_simd! {
    /// `U = G g Gᵀ` for every (output, input) channel pair: `[c_out, c_in, 3, 3]` -> `[36,
    /// c_out, c_in]`. The taps are first laid out as rows `[9, pairs]`, so that both stages run
    /// over contiguous rows of pairs.
    pub(super) fn weight_transform(g: &Geometry, weight: &[f32]) -> Vec<f32> {
        let pairs = g.c_out * g.c_in;
        let mut k = vec![0.0f32; 9 * pairs];
        for (pair, w) in weight.chunks_exact(9).enumerate() {
            for (t, &v) in w.iter().enumerate() {
                k[t * pairs + pair] = v;
            }
        }
        // G over the kernel's rows: t[(3r + b)] = Σ_a G[r][a] k[3a + b].
        let mut t = vec![0.0f32; 18 * pairs];
        for b in 0..3 {
            let (k0, k1, k2) = (row(&k, b, pairs), row(&k, 3 + b, pairs), row(&k, 6 + b, pairs));
            unroll!(R in [0, 1, 2, 3, 4, 5] => {
                let dst = &mut t[(3 * R + b) * pairs..][..pairs];
                for (i, o) in dst.iter_mut().enumerate() {
                    *o = gk(R, [k0[i], k1[i], k2[i]]);
                }
            });
        }
        // Then across the columns.
        let mut u = vec![0.0f32; XI * pairs];
        for r in 0..6 {
            let (t0, t1, t2) = (row(&t, 3 * r, pairs), row(&t, 3 * r + 1, pairs), row(&t, 3 * r + 2, pairs));
            unroll!(C in [0, 1, 2, 3, 4, 5] => {
                let dst = &mut u[(6 * r + C) * pairs..][..pairs];
                for (i, o) in dst.iter_mut().enumerate() {
                    *o = gk(C, [t0[i], t1[i], t2[i]]);
                }
            });
        }
        u
    }
}

with_simd! {
    /// `dW = Gᵀ dU G`: `[36, c_out, c_in]` -> `[c_out, c_in, 3, 3]`, over contiguous rows of
    /// pairs, then laid out per pair.
    pub(super) fn weight_untransform(g: &Geometry, du: &[f32]) -> Vec<f32> {
        let pairs = g.c_out * g.c_in;
        // Gᵀ over the rows: t[6a + c] = Σ_r G[r][a] dU[6r + c].
        let mut t = vec![0.0f32; 18 * pairs];
        for c in 0..6 {
            let m: [&[f32]; 6] = std::array::from_fn(|r| row(du, 6 * r + c, pairs));
            let [m0, m1, m2, m3, m4, m5] = m;
            unroll!(A in [0, 1, 2] => {
                let dst = &mut t[(6 * A + c) * pairs..][..pairs];
                for (i, o) in dst.iter_mut().enumerate() {
                    *o = gt(A, [m0[i], m1[i], m2[i], m3[i], m4[i], m5[i]]);
                }
            });
        }
        // Then across the columns, into taps as rows, then per pair.
        let mut taps = vec![0.0f32; 9 * pairs];
        for a in 0..3 {
            let m: [&[f32]; 6] = std::array::from_fn(|c| row(&t, 6 * a + c, pairs));
            let [m0, m1, m2, m3, m4, m5] = m;
            unroll!(B in [0, 1, 2] => {
                let dst = &mut taps[(3 * a + B) * pairs..][..pairs];
                for (i, o) in dst.iter_mut().enumerate() {
                    *o = gt(B, [m0[i], m1[i], m2[i], m3[i], m4[i], m5[i]]);
                }
            });
        }
        let mut dw = vec![0.0f32; 9 * pairs];
        for (pair, out) in dw.chunks_exact_mut(9).enumerate() {
            for (tap, o) in out.iter_mut().enumerate() {
                *o = taps[tap * pairs + pair];
            }
        }
        dw
    }
}

with_simd! {
    /// `V = Bᵀ d B` of every tile of a block for the input channels `chans`: `x` `[B, c_in, H,
    /// W]` -> `v` `[chans, 36, T]`. `Bᵀ` on the six input rows of a tile row, then each transformed row
    /// split into its four column phases (tile `tx` reads columns `4tx .. 4tx + 5`: phases 0-3
    /// at `tx` and phases 0-1 at `tx + 1`) and `B` across them.
    pub(super) fn input_transform(g: &Geometry, plan: &Plan, x: &[f32], block: (usize, usize), chans: Range<usize>, v: &mut [f32]) {
        let [h, w] = g.in_hw;
        let tw = plan.tiles[1];
        let t_len = plan.block_tiles(block);
        let len = 4 * tw + 2;
        let mut d = vec![0.0f32; 6 * len];
        let mut t = vec![0.0f32; len];
        let mut ph = vec![0.0f32; 4 * (tw + 1)];
        for (cl, c) in chans.enumerate() {
            for (i, tr) in (block.0..block.1).enumerate() {
                let (b, ty) = (tr / plan.tiles[0], tr % plan.tiles[0]);
                let plane = &x[(b * g.c_in + c) * h * w..][..h * w];
                for (r, row) in d.chunks_exact_mut(len).enumerate() {
                    let src = plan.rows[4 * ty + r];
                    let src = (src >= 0).then(|| &plane[src as usize * w..][..w]);
                    gather_row(row, src, &plan.cols, plan.col_interior);
                }
                let ds: [&[f32]; 6] = std::array::from_fn(|r| &d[r * len..][..len]);
                let [d0, d1, d2, d3, d4, d5] = ds;
                let base = cl * XI * t_len + i * tw;
                unroll!(K in [0, 1, 2, 3, 4, 5] => {
                    let t = &mut t[..len];
                    for (u, tv) in t.iter_mut().enumerate() {
                        *tv = bt(K, [d0[u], d1[u], d2[u], d3[u], d4[u], d5[u]]);
                    }
                    // Phases: ph[q·(tw + 1) + j] = t[4j + q] (zero past the row).
                    let (p0, rest) = ph.split_at_mut(tw + 1);
                    let (p1, rest) = rest.split_at_mut(tw + 1);
                    let (p2, p3) = rest.split_at_mut(tw + 1);
                    for (j, quad) in t[..4 * tw].chunks_exact(4).enumerate() {
                        p0[j] = quad[0];
                        p1[j] = quad[1];
                        p2[j] = quad[2];
                        p3[j] = quad[3];
                    }
                    (p0[tw], p1[tw], p2[tw], p3[tw]) = (t[4 * tw], t[4 * tw + 1], 0.0, 0.0);
                    let (q0, q1, q2, q3) = (&p0[..tw], &p1[..tw], &p2[..tw], &p3[..tw]);
                    let (q4, q5) = (&p0[1..=tw], &p1[1..=tw]);
                    unroll!(L in [0, 1, 2, 3, 4, 5] => {
                        let dst = &mut v[(6 * K + L) * t_len + base..][..tw];
                        for (tx, o) in dst.iter_mut().enumerate() {
                            *o = bt(L, [q0[tx], q1[tx], q2[tx], q3[tx], q4[tx], q5[tx]]);
                        }
                    });
                });
            }
        }
    }
}

/// `Aᵀ m A` of every tile of a block, plus the bias, into the output channels `chans`: `m`
/// `[chans, 36, T]` -> `out` `[B, c_out, out_h, out_w]` (the block's rows only). Per channel, `A` across the columns
/// and `Aᵀ` over the rows run over all the block's tiles at once ([`output_tiles`]: loops as
/// long as the block, not one tile row, whose 40-odd tiles left a fifth of each loop to scalar
/// remainders), then each output row takes its four column phases.
///
/// # Safety
/// `out` must be valid for the whole output, and no other thread may write this block's rows
/// of these channels.
pub(super) unsafe fn output_transform(
    g: &Geometry,
    plan: &Plan,
    m: &[f32],
    block: (usize, usize),
    chans: Range<usize>,
    bias: Option<&[f32]>,
    out: SharedMut,
) {
    let tw = plan.tiles[1];
    let t_len = plan.block_tiles(block);
    let mut cols = vec![0.0f32; 24 * t_len];
    let mut lines = vec![0.0f32; 16 * t_len];
    for (cl, co) in chans.enumerate() {
        let b0 = bias.map_or(0.0, |b| b[co]);
        let ms: [&[f32]; XI] = std::array::from_fn(|xi| &m[(cl * XI + xi) * t_len..][..t_len]);
        output_tiles(&ms, &mut cols, b0, &mut lines);
        for (i, tr) in (block.0..block.1).enumerate() {
            let (b, ty) = (tr / plan.tiles[0], tr % plan.tiles[0]);
            // SAFETY: the caller's contract (this block's rows are this task's alone).
            for (half, row) in unsafe { output_rows(g, plan, out, b, co, ty) } {
                let phases: [&[f32]; 4] =
                    std::array::from_fn(|j| &lines[(4 * half + j) * t_len + i * tw..][..tw]);
                interleave(phases, row);
            }
        }
    }
}

with_simd! {
    /// `A` across the columns, then `Aᵀ` over the rows, plus the bias, of every tile of a block
    /// in one channel: `ms` its 36 transformed rows (`T` values each), `cols` scratch `[6, 4,
    /// T]` -> `lines` `[4, 4, T]` (output row within the tile, column phase, tile).
    fn output_tiles(ms: &[&[f32]; XI], cols: &mut [f32], b0: f32, lines: &mut [f32]) {
        let n = ms[0].len();
        for r in 0..6 {
            let m: [&[f32]; 6] = std::array::from_fn(|c| &ms[6 * r + c][..n]);
            let [m0, m1, m2, m3, m4, m5] = m;
            unroll!(J in [0, 1, 2, 3] => {
                let dst = &mut cols[(4 * r + J) * n..][..n];
                for (t, o) in dst.iter_mut().enumerate() {
                    *o = at(J, [m0[t], m1[t], m2[t], m3[t], m4[t], m5[t]]);
                }
            });
        }
        for j in 0..4 {
            let s: [&[f32]; 6] = std::array::from_fn(|r| &cols[(4 * r + j) * n..][..n]);
            let [s0, s1, s2, s3, s4, s5] = s;
            unroll!(I in [0, 1, 2, 3] => {
                let dst = &mut lines[(4 * I + j) * n..][..n];
                for (t, o) in dst.iter_mut().enumerate() {
                    *o = b0 + at(I, [s0[t], s1[t], s2[t], s3[t], s4[t], s5[t]]);
                }
            });
        }
    }
}

/// One output row from its four column phases: `row[4tx + j] = phases[j][tx]` (`row` may end
/// inside the last tile).
#[inline]
fn interleave(phases: [&[f32]; 4], row: &mut [f32]) {
    let [l0, l1, l2, l3] = phases;
    let quads = row.len() / 4;
    let (full, tail) = row.split_at_mut(4 * quads);
    for (tx, quad) in full.chunks_exact_mut(4).enumerate() {
        quad.copy_from_slice(&[l0[tx], l1[tx], l2[tx], l3[tx]]);
    }
    for (j, o) in tail.iter_mut().enumerate() {
        *o = phases[j][quads];
    }
}

/// `dM = A dY Aᵀ` of every tile of a block for the output channels `chans`: `dy` `[B, c_out,
/// out_h, out_w]` -> `dm` `[chans, 36, T]` (positions past the output count as zero gradient). Per channel, the four output
/// rows of every tile row are split into their column phases, then `A` over the rows and `A`
/// across the columns run over all the block's tiles at once ([`grad_tiles`]; one tile row at a
/// time, the loops were 40-odd long and the transform cost twice the output transform).
pub(super) fn grad_transform(
    g: &Geometry,
    plan: &Plan,
    dy: &[f32],
    block: (usize, usize),
    chans: Range<usize>,
    dm: &mut [f32],
) {
    let [oh, ow] = plan.out_hw;
    let tw = plan.tiles[1];
    let t_len = plan.block_tiles(block);
    // Output row i of a tile, phase j, tile: ys[(4i + j)·T + tile].
    let mut ys = vec![0.0f32; 16 * t_len];
    let mut e = vec![0.0f32; 4 * t_len];
    let mut row4 = vec![0.0f32; 4 * tw];
    for (cl, co) in chans.enumerate() {
        for (i, tr) in (block.0..block.1).enumerate() {
            let (b, ty) = (tr / plan.tiles[0], tr % plan.tiles[0]);
            let plane = &dy[(b * g.c_out + co) * oh * ow..][..oh * ow];
            for half in 0..4 {
                let row = 4 * ty + half;
                let phase = |j: usize| (4 * half + j) * t_len + i * tw;
                if row >= oh {
                    for j in 0..4 {
                        ys[phase(j)..][..tw].fill(0.0);
                    }
                    continue;
                }
                row4[..ow].copy_from_slice(&plane[row * ow..][..ow]);
                row4[ow..].fill(0.0);
                for (tx, quad) in row4.chunks_exact(4).enumerate() {
                    for (j, &v) in quad.iter().enumerate() {
                        ys[phase(j) + tx] = v;
                    }
                }
            }
        }
        grad_tiles(&ys, &mut e, dm, cl * XI * t_len, t_len);
    }
}

with_simd! {
    /// `A` over the rows, then across the columns, of every tile of a block in one channel:
    /// `ys` `[4, 4, T]` (output row within the tile, column phase, tile), `e` scratch `[4, T]`
    /// -> rows `6R + C` of `dm` (at `offset + (6R + C)·stride`, `T` values each; `stride` is
    /// `T` in the `[C, 36, T]` layout).
    fn grad_tiles(ys: &[f32], e: &mut [f32], dm: &mut [f32], offset: usize, stride: usize) {
        let n = ys.len() / 16;
        unroll!(R in [0, 1, 2, 3, 4, 5] => {
            for j in 0..4 {
                let rows: [&[f32]; 4] = std::array::from_fn(|i| &ys[(4 * i + j) * n..][..n]);
                let [y0, y1, y2, y3] = rows;
                let dst = &mut e[j * n..][..n];
                for (t, o) in dst.iter_mut().enumerate() {
                    *o = a(R, [y0[t], y1[t], y2[t], y3[t]]);
                }
            }
            let es: [&[f32]; 4] = std::array::from_fn(|j| &e[j * n..][..n]);
            let [e0, e1, e2, e3] = es;
            unroll!(C in [0, 1, 2, 3, 4, 5] => {
                let dst = &mut dm[(6 * R + C) * stride + offset..][..n];
                for (t, o) in dst.iter_mut().enumerate() {
                    *o = a(C, [e0[t], e1[t], e2[t], e3[t]]);
                }
            });
        });
    }
}
