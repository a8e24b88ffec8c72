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
#[inline]
fn reflect(i: isize, n: usize) -> usize {
    if i < 0 {
        1
    } else if i as usize >= n {
        n - 2
    } else {
        i as usize
    }
}

/// The three 3x3 reflected means of one plane: `μ_x`, mean of `x²`, mean of `x·y`.
fn moments(x: &[f32], y: &[f32], [h, w]: [usize; 2]) -> [Vec<f32>; 3] {
    // Row sums first (three taps along the row), then column sums: separable.
    let mut rows = [
        vec![0.0f32; h * w],
        vec![0.0f32; h * w],
        vec![0.0f32; h * w],
    ];
    for r in 0..h {
        let (xr, yr) = (&x[r * w..(r + 1) * w], &y[r * w..(r + 1) * w]);
        for c in 0..w {
            let (mut s, mut ss, mut sy) = (0.0f32, 0.0f32, 0.0f32);
            for dc in -1..=1isize {
                let cc = reflect(c as isize + dc, w);
                let v = xr[cc];
                s += v;
                ss += v * v;
                sy += v * yr[cc];
            }
            rows[0][r * w + c] = s;
            rows[1][r * w + c] = ss;
            rows[2][r * w + c] = sy;
        }
    }
    rows.map(|row| {
        let mut out = vec![0.0f32; h * w];
        for r in 0..h {
            let (a, b, c) = (reflect(r as isize - 1, h), r, reflect(r as isize + 1, h));
            let dst = &mut out[r * w..(r + 1) * w];
            for (k, d) in dst.iter_mut().enumerate() {
                *d = (row[a * w + k] + row[b * w + k] + row[c * w + k]) / 9.0;
            }
        }
        out
    })
}

/// SSIM dissimilarity of `x` against the target.
///
/// # Shapes
/// `x` and every target term `[planes, H, W]` (flat, `H, W ≥ 2`) -> `[planes, H, W]`.
pub fn ssim(x: &[f32], t: SsimTargetTerms<'_>, hw: [usize; 2]) -> Vec<f32> {
    let plane = hw[0] * hw[1];
    let mut out = vec![0.0f32; x.len()];
    out.par_chunks_mut(plane).enumerate().for_each(|(p, dst)| {
        let r = p * plane..(p + 1) * plane;
        let [m, mxx, mxy] = moments(&x[r.clone()], &t.y[r.clone()], hw);
        let (mu_y, a, v) = (&t.mu_y[r.clone()], &t.mean_term[r.clone()], &t.var_term[r]);
        for i in 0..plane {
            let n = (2.0 * m[i] * mu_y[i] + C1) * (2.0 * (mxy[i] - m[i] * mu_y[i]) + C2);
            let d = (m[i] * m[i] + a[i]) * (mxx[i] - m[i] * m[i] + v[i]);
            dst[i] = ((1.0 - n / d) / 2.0).clamp(0.0, 1.0);
        }
    });
    out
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
    dx.par_chunks_mut(plane).enumerate().for_each(|(p, dst)| {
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
        // Adjoint of the reflected 3x3 window: every output adds its moment gradients to the
        // (reflected) inputs it read, then the chain rule through x, x² and x·y.
        for rr_ in 0..h {
            for c in 0..w {
                let i = rr_ * w + c;
                let (g0, g1, g2) = (gm[0][i], gm[1][i], gm[2][i]);
                if g0 == 0.0 && g1 == 0.0 && g2 == 0.0 {
                    continue;
                }
                for dr_ in -1..=1isize {
                    let row = reflect(rr_ as isize + dr_, h) * w;
                    for dc in -1..=1isize {
                        let j = row + reflect(c as isize + dc, w);
                        dst[j] += g0 + 2.0 * xs[j] * g1 + ys[j] * g2;
                    }
                }
            }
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

    #[test]
    fn identical_images_are_zero_and_the_gradient_matches_finite_differences() {
        let hw = [5, 7];
        let y = values(35, 0.3);
        let (mu, a, v) = terms(&y, hw);
        let t = SsimTargetTerms {
            y: &y,
            mu_y: &mu,
            mean_term: &a,
            var_term: &v,
        };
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
        for j in [0, 6, 17, 34] {
            let eps = 1e-3;
            let (mut up, mut down) = (x.clone(), x.clone());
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
}
