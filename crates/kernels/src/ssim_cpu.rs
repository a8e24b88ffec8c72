//! Monodepth2's SSIM dissimilarity of an image `x` against a target whose statistics are known,
//! forward and the gradient with respect to `x`, one plane at a time.
//!
//! Why: built from tensor ops, the reflection padding and the 3x3 mean filter are shifted views
//! and concatenations; each view's backward allocates and zero-fills a full-size tensor. A
//! training step evaluates SSIM for every candidate at every scale at full resolution, so those
//! copies dominated the loss's backward at batch 4. Here the three moments of `x` (mean, mean of
//! squares, mean of `x·y`) are read through reflected indices in one pass, and the backward
//! scatters each moment's gradient through the same windows.
//!
//! With `μ`, `σ²`, `σ_xy` over reflection-padded 3x3 windows and the target's terms
//! `A = μ_y² + C1`, `V = σ_y² + C2`: `n = (2μ_xμ_y + C1)(2σ_xy + C2)`, `d = (μ_x² + A)(σ_x² + V)`,
//! output `clamp((1 − n/d)/2, 0, 1)`.

use rayon::prelude::*;

use crate::simd::with_simd;

/// SSIM stabiliser of the means, `(0.01 · L)²` with dynamic range `L = 1` (the one home of
/// this constant: `losses::ssim` uses it too).
pub const C1: f32 = 0.01 * 0.01;
/// SSIM stabiliser of the variances, `(0.03 · L)²` with `L = 1`.
pub const C2: f32 = 0.03 * 0.03;

/// The target's per-pixel terms, each `[planes, H, W]` like `x`.
#[derive(Debug, Clone, Copy)]
pub struct SsimTargetTerms<'a> {
    /// The target image `y`.
    pub y: &'a [f32],
    /// `μ_y`.
    pub mu_y: &'a [f32],
    /// `μ_y² + C1`.
    pub mean_term: &'a [f32],
    /// `σ_y² + C2`.
    pub var_term: &'a [f32],
}

/// Reflected index of `i ∈ [-1, n]` (`nn.ReflectionPad2d(1)`); needs `n ≥ 2`.
#[inline(always)]
fn reflect(i: isize, n: usize) -> usize {
    if i < 0 {
        1
    } else if i as usize >= n {
        n - 2
    } else {
        i as usize
    }
}

/// Sums of three along each row with reflection at both ends (`w ≥ 2`):
/// `dst[c] = src[c − 1] + src[c] + src[c + 1]`, `src[−1] = src[1]`, `src[w] = src[w − 2]`.
#[inline(always)]
fn row_sums(src: &[f32], w: usize, dst: &mut [f32]) {
    for (s, d) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        d[0] = 2.0 * s[1] + s[0];
        d[w - 1] = 2.0 * s[w - 2] + s[w - 1];
        // The interior as three shifted slices, so it vectorises.
        for (d, ((a, b), c)) in d[1..w - 1]
            .iter_mut()
            .zip(s.iter().zip(&s[1..]).zip(&s[2..]))
        {
            *d = a + b + c;
        }
    }
}

/// Sums of three rows with reflection at the top and bottom (`h ≥ 2`), times `scale`.
#[inline(always)]
fn col_sums(src: &[f32], [h, w]: [usize; 2], scale: f32, dst: &mut [f32]) {
    for (r, d) in dst.chunks_exact_mut(w).enumerate() {
        let (a, c) = (reflect(r as isize - 1, h), reflect(r as isize + 1, h));
        let (ra, rb, rc) = (&src[a * w..][..w], &src[r * w..][..w], &src[c * w..][..w]);
        for (d, ((a, b), c)) in d.iter_mut().zip(ra.iter().zip(rb).zip(rc)) {
            *d = (a + b + c) * scale;
        }
    }
}

/// The adjoint of [`row_sums`]: what each input element receives from the sums that read it.
#[inline(always)]
fn row_sums_adjoint(g: &[f32], w: usize, dst: &mut [f32]) {
    for (g, d) in g.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        if w == 2 {
            // Both neighbours of each element are the other one.
            d[0] = g[0] + 2.0 * g[1];
            d[1] = 2.0 * g[0] + g[1];
            continue;
        }
        // Interior: the symmetric window; then the reflected reads at both ends.
        for (d, ((a, b), c)) in d[1..w - 1]
            .iter_mut()
            .zip(g.iter().zip(&g[1..]).zip(&g[2..]))
        {
            *d = a + b + c;
        }
        d[0] = g[0] + g[1];
        d[w - 1] = g[w - 2] + g[w - 1];
        d[1] += g[0];
        d[w - 2] += g[w - 1];
    }
}

/// The adjoint of [`col_sums`] (with `scale`).
#[inline(always)]
fn col_sums_adjoint(g: &[f32], [h, w]: [usize; 2], scale: f32, dst: &mut [f32]) {
    dst.fill(0.0);
    for r in 0..h {
        let gr = &g[r * w..][..w];
        for src_row in [reflect(r as isize - 1, h), r, reflect(r as isize + 1, h)] {
            for (d, g) in dst[src_row * w..][..w].iter_mut().zip(gr) {
                *d += g * scale;
            }
        }
    }
}

/// The three 3x3 reflected means of one plane: `μ_x`, mean of `x²`, mean of `x·y`.
#[inline(always)]
fn moments(x: &[f32], y: &[f32], hw: [usize; 2]) -> [Vec<f32>; 3] {
    let n = hw[0] * hw[1];
    let mut rows = vec![0.0f32; n];
    let mut prod = vec![0.0f32; n];
    let mut means = [vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]];
    for (k, mean) in means.iter_mut().enumerate() {
        match k {
            0 => row_sums(x, hw[1], &mut rows),
            _ => {
                let other = if k == 1 { x } else { y };
                for (p, (a, b)) in prod.iter_mut().zip(x.iter().zip(other)) {
                    *p = a * b;
                }
                row_sums(&prod, hw[1], &mut rows);
            }
        }
        col_sums(&rows, hw, 1.0 / 9.0, mean);
    }
    means
}

with_simd! {
    /// Plane `p` of [`ssim`] into `dst`.
    fn ssim_plane(x: &[f32], t: SsimTargetTerms<'_>, hw: [usize; 2], p: usize, dst: &mut [f32]) {
        let plane = hw[0] * hw[1];
        let r = p * plane..(p + 1) * plane;
        let [m, mxx, mxy] = moments(&x[r.clone()], &t.y[r.clone()], hw);
        let (mu_y, a, v) = (&t.mu_y[r.clone()], &t.mean_term[r.clone()], &t.var_term[r]);
        for i in 0..plane {
            let n = (2.0 * m[i] * mu_y[i] + C1) * (2.0 * (mxy[i] - m[i] * mu_y[i]) + C2);
            let d = (m[i] * m[i] + a[i]) * (mxx[i] - m[i] * m[i] + v[i]);
            dst[i] = ((1.0 - n / d) / 2.0).clamp(0.0, 1.0);
        }
    }
}

/// SSIM dissimilarity of `x` against the target.
///
/// # Shapes
/// `x` and every target term `[planes, H, W]` (flat, `H, W ≥ 2`) -> `[planes, H, W]`.
pub fn ssim(x: &[f32], t: SsimTargetTerms<'_>, hw: [usize; 2]) -> Vec<f32> {
    let plane = hw[0] * hw[1];
    let mut out = vec![0.0f32; x.len()];
    out.par_chunks_mut(plane)
        .enumerate()
        .for_each(|(p, dst)| ssim_plane(x, t, hw, p, dst));
    out
}

with_simd! {
    /// Plane `p` of [`ssim_backward`] into `dst`.
    fn ssim_backward_plane(
        x: &[f32],
        t: SsimTargetTerms<'_>,
        hw: [usize; 2],
        grad: &[f32],
        p: usize,
        dst: &mut [f32],
    ) {
        let [h, w] = hw;
        let plane = h * w;
        let r = p * plane..(p + 1) * plane;
        let (xs, ys) = (&x[r.clone()], &t.y[r.clone()]);
        let [m, mxx, mxy] = moments(xs, ys, hw);
        let (mu_y, a, v, g) = (
            &t.mu_y[r.clone()],
            &t.mean_term[r.clone()],
            &t.var_term[r.clone()],
            &grad[r],
        );
        // Gradients of the three moment maps, already divided by the window size 9.
        let mut gm = [
            vec![0.0f32; plane],
            vec![0.0f32; plane],
            vec![0.0f32; plane],
        ];
        for i in 0..plane {
            let pp = 2.0 * m[i] * mu_y[i] + C1;
            let q = 2.0 * (mxy[i] - m[i] * mu_y[i]) + C2;
            let rr = m[i] * m[i] + a[i];
            let s = mxx[i] - m[i] * m[i] + v[i];
            let (n, d) = (pp * q, rr * s);
            let out = (1.0 - n / d) / 2.0;
            if !(0.0..=1.0).contains(&out) {
                continue;
            }
            // out = (1 − n/d)/2: d out/dn = −1/(2d), d out/dd = n/(2d²).
            let dn = -g[i] / (2.0 * d);
            let dd = g[i] * n / (2.0 * d * d);
            let (dp, dq, dr, ds) = (dn * q, dn * pp, dd * s, dd * rr);
            gm[0][i] =
                (dp * 2.0 * mu_y[i] - dq * 2.0 * mu_y[i] + dr * 2.0 * m[i] - ds * 2.0 * m[i]) / 9.0;
            gm[1][i] = ds / 9.0;
            gm[2][i] = dq * 2.0 / 9.0;
        }
        // Adjoint of the reflected 3x3 window, separably (columns, then rows), for each moment
        // map; then the chain rule through x, x² and x·y: dx = S(g0) + 2x·S(g1) + y·S(g2).
        let mut cols = vec![0.0f32; plane];
        let mut spread = [
            vec![0.0f32; plane],
            vec![0.0f32; plane],
            vec![0.0f32; plane],
        ];
        for (g, out) in gm.iter().zip(spread.iter_mut()) {
            col_sums_adjoint(g, hw, 1.0, &mut cols);
            row_sums_adjoint(&cols, w, out);
        }
        for (j, d) in dst.iter_mut().enumerate() {
            *d = spread[0][j] + 2.0 * xs[j] * spread[1][j] + ys[j] * spread[2][j];
        }
    }
}

/// Gradient of [`ssim`] with respect to `x` given the output gradient `grad` (zero where the
/// clamp is active, as burn's and PyTorch's clamp pass it only inside `[0, 1]`).
///
/// # Shapes
/// `x`, the target terms, `grad` `[planes, H, W]` -> `[planes, H, W]`.
pub fn ssim_backward(x: &[f32], t: SsimTargetTerms<'_>, hw: [usize; 2], grad: &[f32]) -> Vec<f32> {
    let [h, w] = hw;
    let plane = h * w;
    let mut dx = vec![0.0f32; x.len()];
    dx.par_chunks_mut(plane)
        .enumerate()
        .for_each(|(p, dst)| ssim_backward_plane(x, t, hw, grad, p, dst));
    dx
}

/// Monodepth2's photometric error `α·mean_c ssim(x, y) + (1 − α)·mean_c |x − y|` per pixel, the
/// SSIM term as in [`ssim`]: one pass over `x` instead of the seven tensor ops (and their
/// backward) that compose it from [`ssim`]'s output.
///
/// # Shapes
/// `x` and every target term `[B, C, H, W]` (flat, `c` channels) -> `[B, 1, H, W]`.
pub fn photometric(
    x: &[f32],
    t: SsimTargetTerms<'_>,
    [c, h, w]: [usize; 3],
    alpha: f32,
) -> Vec<f32> {
    let plane = h * w;
    let s = ssim(x, t, [h, w]);
    let mut out = vec![0.0f32; x.len() / c.max(1)];
    let (inv_c, beta) = (1.0 / c as f32, 1.0 - alpha);
    out.par_chunks_mut(plane).enumerate().for_each(|(b, dst)| {
        let at = |ch: usize| (b * c + ch) * plane;
        for (i, d) in dst.iter_mut().enumerate() {
            let (mut ss, mut l1) = (0.0f32, 0.0f32);
            for ch in 0..c {
                ss += s[at(ch) + i];
                l1 += (x[at(ch) + i] - t.y[at(ch) + i]).abs();
            }
            *d = ss * inv_c * alpha + l1 * inv_c * beta;
        }
    });
    out
}

/// Gradient of [`photometric`] with respect to `x`: the SSIM part through [`ssim_backward`],
/// the L1 part `(1 − α)/C · sign(x − y)` (0 where they are equal, as `abs`'s gradient is).
///
/// # Shapes
/// `x`, target terms `[B, C, H, W]`, `grad` `[B, 1, H, W]` -> `[B, C, H, W]`.
pub fn photometric_backward(
    x: &[f32],
    t: SsimTargetTerms<'_>,
    [c, h, w]: [usize; 3],
    alpha: f32,
    grad: &[f32],
) -> Vec<f32> {
    let plane = h * w;
    let inv_c = 1.0 / c as f32;
    // The SSIM term's gradient per channel is the pixel's gradient times α / C.
    let mut g_ssim = vec![0.0f32; x.len()];
    g_ssim
        .par_chunks_mut(plane)
        .enumerate()
        .for_each(|(p, dst)| {
            let g = &grad[(p / c) * plane..][..plane];
            dst.iter_mut()
                .zip(g)
                .for_each(|(d, g)| *d = g * alpha * inv_c);
        });
    let mut dx = ssim_backward(x, t, [h, w], &g_ssim);
    let beta = (1.0 - alpha) * inv_c;
    dx.par_chunks_mut(plane).enumerate().for_each(|(p, dst)| {
        let g = &grad[(p / c) * plane..][..plane];
        let (xs, ys) = (&x[p * plane..][..plane], &t.y[p * plane..][..plane]);
        for (((d, g), x), y) in dst.iter_mut().zip(g).zip(xs).zip(ys) {
            let diff = x - y;
            let sign = if diff > 0.0 {
                1.0
            } else if diff < 0.0 {
                -1.0
            } else {
                0.0
            };
            *d += g * beta * sign;
        }
    });
    dx
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: f32) -> Vec<f32> {
        (0..n)
            .map(|i| 0.5 + 0.45 * ((i as f32 * 0.731 + seed).sin()))
            .collect()
    }

    /// Target terms computed the same way ([`moments`] of y with itself).
    fn terms(y: &[f32], hw: [usize; 2]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let [mu, myy, _] = moments(y, y, hw);
        let a = mu.iter().map(|m| m * m + C1).collect();
        let v = myy.iter().zip(&mu).map(|(s, m)| s - m * m + C2).collect();
        (mu, a, v)
    }

    /// The borrowed target of `y` and its [`terms`].
    fn target<'a>(
        y: &'a [f32],
        (mu, a, v): &'a (Vec<f32>, Vec<f32>, Vec<f32>),
    ) -> SsimTargetTerms<'a> {
        SsimTargetTerms {
            y,
            mu_y: mu,
            mean_term: a,
            var_term: v,
        }
    }

    /// `dx[j]` against central differences of `loss` at `x` (step 1e-3, tolerance 2e-3
    /// relative, absolute below 1).
    fn assert_finite_differences(
        x: &[f32],
        dx: &[f32],
        loss: impl Fn(&[f32]) -> f64,
        at: &[usize],
    ) {
        for &j in at {
            let eps = 1e-3;
            let (mut up, mut down) = (x.to_vec(), x.to_vec());
            up[j] += eps;
            down[j] -= eps;
            let fd = (loss(&up) - loss(&down)) / (2.0 * f64::from(eps));
            assert!(
                (fd - f64::from(dx[j])).abs() < 2e-3 * fd.abs().max(1.0),
                "element {j}: {fd} vs {}",
                dx[j]
            );
        }
    }

    #[test]
    fn the_window_adjoints_are_adjoint() {
        // <S a, b> = <a, Sᵀ b> for every plane size down to the smallest (2).
        let dot =
            |a: &[f32], b: &[f32]| -> f64 { a.iter().zip(b).map(|(x, y)| f64::from(x * y)).sum() };
        for hw in [[2, 2], [2, 5], [3, 3], [4, 2], [6, 7]] {
            let n = hw[0] * hw[1];
            let (a, b) = (values(n, 0.9), values(n, 2.3));
            let (mut sa, mut tb) = (vec![0.0; n], vec![0.0; n]);
            row_sums(&a, hw[1], &mut sa);
            row_sums_adjoint(&b, hw[1], &mut tb);
            assert!((dot(&sa, &b) - dot(&a, &tb)).abs() < 1e-4, "rows {hw:?}");
            col_sums(&a, hw, 0.5, &mut sa);
            col_sums_adjoint(&b, hw, 0.5, &mut tb);
            assert!((dot(&sa, &b) - dot(&a, &tb)).abs() < 1e-4, "columns {hw:?}");
        }
    }

    #[test]
    fn identical_images_are_zero_and_the_gradient_matches_finite_differences() {
        let hw = [5, 7];
        let y = values(35, 0.3);
        let owned = terms(&y, hw);
        let t = target(&y, &owned);
        assert!(ssim(&y, t, hw).iter().all(|&s| s.abs() < 1e-5));
        let x = values(35, 1.7);
        let g = values(35, 4.1);
        let dx = ssim_backward(&x, t, hw, &g);
        let loss = |x: &[f32]| -> f64 {
            ssim(x, t, hw)
                .iter()
                .zip(&g)
                .map(|(s, g)| f64::from(s * g))
                .sum()
        };
        assert_finite_differences(&x, &dx, loss, &[0, 6, 17, 34]);
    }

    #[test]
    fn photometric_is_the_weighted_channel_means_and_its_gradient_matches_finite_differences() {
        let (c, hw) = (3, [4, 6]);
        let n = 2 * c * 24;
        let (y, x, g) = (values(n, 0.3), values(n, 1.7), values(2 * 24, 4.1));
        // The target's terms plane by plane ([`terms`] takes one plane).
        let mut owned = (Vec::new(), Vec::new(), Vec::new());
        for plane in y.chunks(24) {
            let (mu, a, v) = terms(plane, hw);
            owned.0.extend(mu);
            owned.1.extend(a);
            owned.2.extend(v);
        }
        let t = target(&y, &owned);
        let alpha = 0.85;
        let pe = photometric(&x, t, [c, 4, 6], alpha);
        let s = ssim(&x, t, hw);
        for (b, i) in [(0, 0), (0, 13), (1, 23)] {
            let at = |ch: usize| (b * c + ch) * 24 + i;
            let ss: f32 = (0..c).map(|ch| s[at(ch)]).sum::<f32>() / c as f32;
            let l1: f32 = (0..c).map(|ch| (x[at(ch)] - y[at(ch)]).abs()).sum::<f32>() / c as f32;
            let want = alpha * ss + (1.0 - alpha) * l1;
            assert!((pe[b * 24 + i] - want).abs() < 1e-6, "pixel ({b}, {i})");
        }
        let dx = photometric_backward(&x, t, [c, 4, 6], alpha, &g);
        let loss = |x: &[f32]| -> f64 {
            photometric(x, t, [c, 4, 6], alpha)
                .iter()
                .zip(&g)
                .map(|(p, g)| f64::from(p * g))
                .sum()
        };
        assert_finite_differences(&x, &dx, loss, &[0, 5, 30, 77, 143]);
    }

    /// The AVX-512, AVX2 and baseline versions give the same bits (on a CPU without an
    /// extension, its run takes the next narrower version).
    #[test]
    fn both_versions_give_the_same_bits() {
        use crate::simd::tests::{avx2_only, baseline, bits, dispatched};
        let hw = [9, 37];
        let n = 9 * 37;
        let (y, x, g) = (values(n, 0.3), values(n, 1.7), values(n, 4.1));
        let owned = terms(&y, hw);
        let t = target(&y, &owned);
        let run = || [ssim(&x, t, hw), ssim_backward(&x, t, hw, &g)].map(|v| bits(&v));
        let base = baseline(run);
        assert_eq!(dispatched(run), base);
        assert_eq!(avx2_only(run), base);
    }
}
