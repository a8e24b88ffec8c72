//! The forward-form products of the Winograd path, `M_ξ = U_ξ · V_ξ`, with an AVX-512 kernel of
//! their own.
//!
//! Their `k` is a layer's input channels (32 to 512) and their `n` one block's tiles (about 100
//! to 500), both short for a general gemm, which packs both operands on every call. Here both
//! are read where they lie: `V_ξ` is already row-major `[k, n]` with `n` contiguous (its rows a
//! channel's transformed data apart), so a strip
//! of its columns is one vector load per row, and each element of `U_ξ` is broadcast against
//! it. An 8-row by 48-column tile of `M` stays in 24 of the 32 vector registers for the whole
//! of `k` and is stored once. On one core of an AMD EPYC with AVX-512 (2026-12-25), inside the
//! forward of a layer (the block's transforms beside it), the products took 11-20% less time
//! than `gemm`'s; 12x2, 6x4 and 4x6 tiles did no better. The sums are `gemm`'s, in `k` order
//! with fused multiply-adds, so the bits are the same (but for `k = 2`, which `gemm` sums
//! otherwise and which it keeps). Machines without AVX-512 take `gemm`.

use super::super::conv_cpu;

/// `dst [m, n] = lhs [m, k] · rhs [k, n]`, row-major: `lhs` packed, `rhs` and `dst` with row
/// stride `ld` (at least `n`: the Winograd layouts keep a channel's transformed positions side
/// by side), on this thread (a layer spreads its products over the threads itself).
///
/// # Shapes
/// `lhs` `[m, k]`, `rhs` `[k, n]` -> `dst` `[m, n]`.
pub(super) fn product(
    (m, n, k): (usize, usize, usize),
    ld: usize,
    dst: &mut [f32],
    lhs: &[f32],
    rhs: &[f32],
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(ld >= n && lhs.len() >= m * k && dst.len() >= (m - 1) * ld + n);
    assert!(k == 0 || rhs.len() >= (k - 1) * ld + n);
    // `gemm` sums a `k` of 2 in another order than its general one (layers here have 32
    // channels or more; only the tests' tiny ones come this way), so it keeps those products
    // and the bits stay the same whichever path runs.
    #[cfg(target_arch = "x86_64")]
    if k != 2 && crate::simd::has_avx512() {
        // SAFETY: the CPU has AVX-512F (checked just above) and the slices hold every element
        // the kernel reads or writes (asserted above).
        unsafe { avx512::product(m, n, k, ld, dst.as_mut_ptr(), lhs.as_ptr(), rhs.as_ptr()) };
        return;
    }
    conv_cpu::product((m, n, k), (dst, ld), (lhs, k), (rhs, ld), false, false);
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// Rows of `M` per register tile.
    const ROWS: usize = 8;
    /// Vectors of 16 columns per register tile.
    const VECS: usize = 3;

    /// The whole product, tile by tile: column strips of `16·VECS`, rows in groups of `ROWS`
    /// within a strip (the strip's `k` rows of `rhs`, 12 KB at `k = 64`, stay in L1 across
    /// them).
    ///
    /// # Safety
    /// AVX-512F; `dst` valid for writes of `m` rows of `n` at stride `ld`, `lhs` for `m·k`
    /// reads, `rhs` for reads of `k` rows of `n` at stride `ld`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn product(
        m: usize,
        n: usize,
        k: usize,
        ld: usize,
        dst: *mut f32,
        lhs: *const f32,
        rhs: *const f32,
    ) {
        let strip = 16 * VECS;
        let mut j = 0;
        while j < n {
            let cols = (n - j).min(strip);
            let vecs = cols.div_ceil(16);
            let last: __mmask16 = if cols.is_multiple_of(16) {
                0xffff
            } else {
                (1u16 << (cols % 16)) - 1
            };
            let mut i = 0;
            while i < m {
                let rows = (m - i).min(ROWS);
                // SAFETY: the tile's rows `i..i + rows` and columns `j..j + cols` lie inside
                // the operands (the caller's contract); the mask covers the last vector.
                unsafe {
                    let (a, b, d) = (lhs.add(i * k), rhs.add(j), dst.add(i * ld + j));
                    tile_dispatch(rows, vecs, k, a, b, ld, d, last);
                }
                i += rows;
            }
            j += cols;
        }
    }

    /// [`tile`] for `rows` and `vecs` known only at run time.
    ///
    /// # Safety
    /// As [`tile`]'s, for a tile of `rows` rows and `vecs` vectors.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile_dispatch(
        rows: usize,
        vecs: usize,
        k: usize,
        a: *const f32,
        b: *const f32,
        ldb: usize,
        d: *mut f32,
        last: __mmask16,
    ) {
        macro_rules! go {
            ($($r:literal),*) => {
                // SAFETY: the caller's contract, passed on; `tile` reads and writes the same
                // elements whatever its constants.
                unsafe {
                    match (rows, vecs) {
                        $(
                            ($r, 1) => tile::<$r, 1>(k, a, b, ldb, d, last),
                            ($r, 2) => tile::<$r, 2>(k, a, b, ldb, d, last),
                            ($r, 3) => tile::<$r, 3>(k, a, b, ldb, d, last),
                        )*
                        _ => unreachable!("a tile has 1 to {ROWS} rows and 1 to {VECS} vectors"),
                    }
                }
            };
        }
        go!(1, 2, 3, 4, 5, 6, 7, 8)
    }

    /// One `R x 16·C` tile of `dst = a · b`: `a` its `R` rows of `lhs` (`k` each, packed), `b`
    /// the strip's first column of `rhs` (row stride `ldb`, which is also `dst`'s), `last` the
    /// lanes of the last vector that lie inside the product.
    ///
    /// # Safety
    /// AVX-512F; `a` valid for `R·k` reads, `b` for rows `0..k` of `ldb` floats up to the
    /// tile's last unmasked lane, `d` for the same span of `R` rows.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn tile<const R: usize, const C: usize>(
        k: usize,
        a: *const f32,
        b: *const f32,
        ldb: usize,
        d: *mut f32,
        last: __mmask16,
    ) {
        let mut acc = [[_mm512_setzero_ps(); C]; R];
        for p in 0..k {
            // SAFETY: row `p` of the strip, its last vector masked to the product's columns.
            let bv: [__m512; C] = std::array::from_fn(|c| unsafe {
                let q = b.add(p * ldb + 16 * c);
                if c + 1 == C {
                    _mm512_maskz_loadu_ps(last, q)
                } else {
                    _mm512_loadu_ps(q)
                }
            });
            for (r, row) in acc.iter_mut().enumerate() {
                // SAFETY: element `(r, p)` of the tile's rows of `lhs`.
                let av = _mm512_set1_ps(unsafe { *a.add(r * k + p) });
                for (acc, &bv) in row.iter_mut().zip(&bv) {
                    *acc = _mm512_fmadd_ps(av, bv, *acc);
                }
            }
        }
        for (r, row) in acc.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                // SAFETY: element `(r, 16c)` of the tile in `dst`, masked as the loads.
                unsafe {
                    let q = d.add(r * ldb + 16 * c);
                    if c + 1 == C {
                        _mm512_mask_storeu_ps(q, last, v)
                    } else {
                        _mm512_storeu_ps(q, v)
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::conv_cpu::tests::values;
    use super::*;

    /// Every tile shape (rows 1-8, 1-3 vectors, a partial last vector) and the layers' shapes.
    fn shapes() -> Vec<(usize, usize, usize)> {
        let mut s = vec![
            (64, 120, 64),
            (32, 320, 96),
            (128, 120, 128),
            (256, 60, 256),
        ];
        for m in [1, 5, 8, 13, 17] {
            for n in [1, 15, 16, 33, 48, 49, 100] {
                for k in [1, 2, 3, 32] {
                    s.push((m, n, k));
                }
            }
        }
        s
    }

    /// Packed, and with a row stride past `n` (the columns between stay as they were).
    #[test]
    fn matches_a_float64_product() {
        for (m, n, k) in shapes() {
            for ld in [n, n + 7] {
                let lhs = values(m * k, 1);
                let rhs = values(k * ld, 2);
                let mut got = vec![f32::NAN; m * ld];
                product((m, n, k), ld, &mut got, &lhs, &rhs);
                for i in 0..m {
                    for j in 0..n {
                        let want: f64 = (0..k)
                            .map(|p| lhs[i * k + p] as f64 * rhs[p * ld + j] as f64)
                            .sum();
                        // Operands in [-0.5, 0.5): a sum of k products rounds to within k·2⁻²⁴.
                        let err = (got[i * ld + j] as f64 - want).abs();
                        assert!(err <= 1e-7 * k as f64, "{m}x{n}x{k} at ({i}, {j}): {err:e}");
                    }
                    assert!(got[i * ld + n..(i + 1) * ld].iter().all(|v| v.is_nan()));
                }
            }
        }
    }

    /// The kernel adds the products in `k` order with one rounding each (fused multiply-adds),
    /// as `gemm` does for these `k`; the same bits mean that taking it changes no result. (A
    /// single column, which no block of tiles has, `gemm` sums in another order.)
    #[test]
    fn gives_the_bits_of_gemm() {
        for (m, n, k) in shapes().into_iter().filter(|&(_, n, _)| n > 1) {
            let (lhs, rhs) = (values(m * k, 3), values(k * n, 4));
            let (mut ours, mut theirs) = (vec![0.0; m * n], vec![0.0; m * n]);
            product((m, n, k), n, &mut ours, &lhs, &rhs);
            let (dst, lhs, rhs) = ((&mut theirs[..], n), (&lhs[..], k), (&rhs[..], n));
            conv_cpu::product((m, n, k), dst, lhs, rhs, false, false);
            assert_eq!(ours, theirs, "{m}x{n}x{k}");
        }
    }
}
