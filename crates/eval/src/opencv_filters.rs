//! `cv2.GaussianBlur(d, (3, 3), 1)` and `cv2.Sobel(d, cv2.CV_64F, dx, dy, ksize=5)` on an f32 map,
//! with OpenCV's default border `BORDER_REFLECT_101` (`gfedcb|abcdefgh|gfedcba`).
//!
//! These are the filters of the `bbd-sobel` edge recipe (BaseBoostDepth `evaluate_depth.py` and
//! `export_gt_depth.py`). The Gaussian keeps f32 storage like OpenCV's float path (kernel from
//! `getGaussianKernel(3, 1, CV_32F)`), the Sobel runs in f64 like `ddepth = CV_64F` (its integer
//! kernels make the f64 sums exact up to rounding).

use rayon::prelude::*;

/// Kernel side of the Gaussian blur.
pub const GAUSSIAN_KSIZE: usize = 3;
/// Sigma of the Gaussian blur.
pub const GAUSSIAN_SIGMA: f64 = 1.0;
/// `getDerivKernels(1, 0, 5)`: derivative taps.
const SOBEL5_DERIV: [f64; 5] = [-1.0, -2.0, 0.0, 2.0, 1.0];
/// `getDerivKernels(0, 0, 5)`: smoothing taps.
const SOBEL5_SMOOTH: [f64; 5] = [1.0, 4.0, 6.0, 4.0, 1.0];

/// OpenCV `borderInterpolate(p, len, BORDER_REFLECT_101)`.
#[inline]
pub fn reflect_101(mut p: i64, len: usize) -> usize {
    let len = len as i64;
    if len == 1 {
        return 0;
    }
    while p < 0 || p >= len {
        p = if p < 0 { -p } else { 2 * len - 2 - p };
    }
    p as usize
}

/// `getGaussianKernel(3, sigma, CV_32F)` (the sum is formed as OpenCV does: `2·t + 1`).
pub fn gaussian_kernel_3(sigma: f64) -> [f32; 3] {
    let t = (-0.5 / (sigma * sigma)).exp();
    let sum = t * 2.0 + 1.0;
    let inv = 1.0 / sum;
    [(t * inv) as f32, inv as f32, (t * inv) as f32]
}

/// Separable 3x3 Gaussian blur, σ = 1, BORDER_REFLECT_101, f32 in and out.
///
/// # Shapes
/// `src`: `[height, width]` row-major -> `[height, width]`.
pub fn gaussian_blur_3x3(src: &[f32], width: usize, height: usize) -> Vec<f32> {
    let k = gaussian_kernel_3(GAUSSIAN_SIGMA);
    let (k0, k1) = (k[1], k[0]);
    // Row pass (symmetric small filter: centre·k0 + (left + right)·k1, as SymmRowSmallFilter).
    let mut tmp = vec![0f32; width * height];
    tmp.par_chunks_mut(width).enumerate().for_each(|(y, out)| {
        let row = &src[y * width..(y + 1) * width];
        for (x, o) in out.iter_mut().enumerate() {
            let l = row[reflect_101(x as i64 - 1, width)];
            let r = row[reflect_101(x as i64 + 1, width)];
            *o = row[x] * k0 + (l + r) * k1;
        }
    });
    let mut dst = vec![0f32; width * height];
    dst.par_chunks_mut(width).enumerate().for_each(|(y, out)| {
        let up = &tmp[reflect_101(y as i64 - 1, height) * width..][..width];
        let mid = &tmp[y * width..][..width];
        let down = &tmp[reflect_101(y as i64 + 1, height) * width..][..width];
        for x in 0..width {
            out[x] = mid[x] * k0 + (up[x] + down[x]) * k1;
        }
    });
    dst
}

/// Separable 5-tap filter in f64: `row_k` along x, then `col_k` along y, BORDER_REFLECT_101.
fn sep_filter_5(
    src: &[f32],
    width: usize,
    height: usize,
    row_k: &[f64; 5],
    col_k: &[f64; 5],
) -> Vec<f64> {
    let mut tmp = vec![0f64; width * height];
    tmp.par_chunks_mut(width).enumerate().for_each(|(y, out)| {
        let row = &src[y * width..(y + 1) * width];
        for (x, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for (j, &kj) in row_k.iter().enumerate() {
                s += kj * f64::from(row[reflect_101(x as i64 + j as i64 - 2, width)]);
            }
            *o = s;
        }
    });
    let mut dst = vec![0f64; width * height];
    dst.par_chunks_mut(width).enumerate().for_each(|(y, out)| {
        let rows: [&[f64]; 5] = std::array::from_fn(|j| {
            &tmp[reflect_101(y as i64 + j as i64 - 2, height) * width..][..width]
        });
        for (x, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for j in 0..5 {
                s += col_k[j] * rows[j][x];
            }
            *o = s;
        }
    });
    dst
}

/// `cv2.Sobel(src, CV_64F, 1, 0, ksize=5)` and `cv2.Sobel(src, CV_64F, 0, 1, ksize=5)`.
///
/// # Shapes
/// `src`: `[height, width]` -> (`dx`, `dy`), each `[height, width]`.
pub fn sobel_5x5(src: &[f32], width: usize, height: usize) -> (Vec<f64>, Vec<f64>) {
    let dx = sep_filter_5(src, width, height, &SOBEL5_DERIV, &SOBEL5_SMOOTH);
    let dy = sep_filter_5(src, width, height, &SOBEL5_SMOOTH, &SOBEL5_DERIV);
    (dx, dy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect_101_matches_opencv() {
        // gfedcb|abcdefgh|gfedcba
        assert_eq!(reflect_101(-1, 8), 1);
        assert_eq!(reflect_101(-2, 8), 2);
        assert_eq!(reflect_101(8, 8), 6);
        assert_eq!(reflect_101(9, 8), 5);
        assert_eq!(reflect_101(-3, 2), 1);
    }

    #[test]
    fn constant_image_has_zero_gradient() {
        let src = vec![2.5f32; 7 * 5];
        let g = gaussian_blur_3x3(&src, 7, 5);
        assert!(g.iter().all(|v| (v - 2.5).abs() < 1e-6));
        let (dx, dy) = sobel_5x5(&src, 7, 5);
        assert!(dx.iter().chain(&dy).all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn ramp_gradient() {
        // f(x, y) = x: interior Sobel-5 dx = sum(deriv·x)·sum(smooth) = 8·16 = 128.
        let (w, h) = (9, 6);
        let src: Vec<f32> = (0..w * h).map(|i| (i % w) as f32).collect();
        let (dx, dy) = sobel_5x5(&src, w, h);
        assert_eq!(dx[3 * w + 4], 128.0);
        assert_eq!(dy[3 * w + 4], 0.0);
    }
}
