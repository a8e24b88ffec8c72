//! `skimage.feature.canny(image, sigma=1)` on an f32 map (the `mdb-canny` edge recipe of
//! monodepth_benchmark, `src/tools/geometry.py::extract_edges`).
//!
//! Port of scikit-image 0.26 `feature/_canny.py` + `_canny_cy.pyx` for a float32 image with the
//! defaults (`mask=None`, `mode='constant'`, thresholds 0.1 / 0.2 on the gradient magnitude):
//! 1. Gaussian (`scipy.ndimage.gaussian_filter`, truncate 4, zero padding) of the image, divided
//!    by the Gaussian of a ones image + f32 eps (the "bleed-over" correction);
//! 2. `ndimage.sobel` along both axes (mode `reflect`), magnitude;
//! 3. bilinear non-maximum suppression inside the one-pixel eroded border, low threshold;
//! 4. hysteresis: keep 8-connected low components that contain a high pixel.
//!
//! Storage is f32 between passes and each 1-D correlation sums in f64 in SciPy's order
//! (`NI_Correlate1D` symmetric branch), so the intermediates follow SciPy closely.

use rayon::prelude::*;

/// Canny Gaussian sigma (`sigma=1` in `extract_edges`).
pub const CANNY_SIGMA: f64 = 1.0;
/// skimage default low threshold for float images.
pub const CANNY_LOW: f32 = 0.1;
/// skimage default high threshold for float images.
pub const CANNY_HIGH: f32 = 0.2;
/// `scipy.ndimage.gaussian_filter` default `truncate`.
const GAUSSIAN_TRUNCATE: f64 = 4.0;

/// Border rule of a 1-D correlation.
#[derive(Clone, Copy)]
enum Border {
    /// Zero outside (`mode='constant', cval=0`).
    Zero,
    /// Half-sample symmetric (`mode='reflect'`: `dcba|abcd|dcba`).
    Reflect,
}

fn reflect(mut p: i64, len: usize) -> usize {
    let len = len as i64;
    while p < 0 || p >= len {
        p = if p < 0 { -1 - p } else { 2 * len - 1 - p };
    }
    p as usize
}

/// NumPy's pairwise sum for short (< 128) arrays: eight running partials, then the tail.
fn numpy_sum(v: &[f64]) -> f64 {
    if v.len() < 8 {
        return v.iter().fold(0.0, |a, &b| a + b);
    }
    let mut r: [f64; 8] = std::array::from_fn(|i| v[i]);
    let mut i = 8;
    while i + 8 <= v.len() {
        for j in 0..8 {
            r[j] += v[i + j];
        }
        i += 8;
    }
    let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for &x in &v[i..] {
        res += x;
    }
    res
}

/// `scipy.ndimage._filters._gaussian_kernel1d(sigma, 0, radius)` with `radius = int(4σ + 0.5)`.
fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let radius = (GAUSSIAN_TRUNCATE * sigma + 0.5) as i64;
    let s2 = sigma * sigma;
    let phi: Vec<f64> = (-radius..=radius)
        .map(|x| (-0.5 / s2 * (x * x) as f64).exp())
        .collect();
    let sum = numpy_sum(&phi);
    phi.iter().map(|p| p / sum).collect()
}

/// `ndimage.correlate1d` of an odd, symmetric (`sign = 1`) or antisymmetric (`sign = -1`)
/// kernel along `axis` (0 = rows/vertical, 1 = columns/horizontal), f32 in and out.
fn correlate1d(
    src: &[f32],
    width: usize,
    height: usize,
    axis: usize,
    w: &[f64],
    sign: f64,
    border: Border,
) -> Vec<f32> {
    let size1 = (w.len() / 2) as i64;
    let (len, lines, step_along, step_across) = if axis == 1 {
        (width, height, 1, width)
    } else {
        (height, width, width, 1)
    };
    let fetch = |line: &[f64], p: i64| -> f64 {
        if p >= 0 && (p as usize) < len {
            line[p as usize]
        } else {
            match border {
                Border::Zero => 0.0,
                Border::Reflect => line[reflect(p, len)],
            }
        }
    };
    let mut out = vec![0f32; width * height];
    let results: Vec<Vec<f32>> = (0..lines)
        .into_par_iter()
        .map(|l| {
            let line: Vec<f64> = (0..len)
                .map(|i| f64::from(src[l * step_across + i * step_along]))
                .collect();
            (0..len as i64)
                .map(|i| {
                    let mut acc = line[i as usize] * w[size1 as usize];
                    for jj in -size1..0 {
                        let a = fetch(&line, i + jj);
                        let b = fetch(&line, i - jj);
                        let pair = if sign > 0.0 { a + b } else { a - b };
                        acc += pair * w[(size1 + jj) as usize];
                    }
                    acc as f32
                })
                .collect()
        })
        .collect();
    for (l, r) in results.into_iter().enumerate() {
        for (i, v) in r.into_iter().enumerate() {
            out[l * step_across + i * step_along] = v;
        }
    }
    out
}

fn gaussian_filter(src: &[f32], width: usize, height: usize, sigma: f64) -> Vec<f32> {
    let k = gaussian_kernel(sigma);
    let a = correlate1d(src, width, height, 0, &k, 1.0, Border::Zero);
    correlate1d(&a, width, height, 1, &k, 1.0, Border::Zero)
}

/// `ndimage.sobel(x, axis)`: derivative `[-1, 0, 1]` along `axis`, smoothing `[1, 2, 1]` across.
fn ndi_sobel(src: &[f32], width: usize, height: usize, axis: usize) -> Vec<f32> {
    let d = correlate1d(
        src,
        width,
        height,
        axis,
        &[-1.0, 0.0, 1.0],
        -1.0,
        Border::Reflect,
    );
    correlate1d(
        &d,
        width,
        height,
        1 - axis,
        &[1.0, 2.0, 1.0],
        1.0,
        Border::Reflect,
    )
}

/// Canny edges of `image` (skimage defaults, σ = [`CANNY_SIGMA`]).
///
/// # Shapes
/// `image`: `[height, width]` row-major -> `[height, width]` edge flags.
pub fn canny(image: &[f32], width: usize, height: usize) -> Vec<bool> {
    let n = width * height;
    let ones = vec![1f32; n];
    let bleed: Vec<f32> = gaussian_filter(&ones, width, height, CANNY_SIGMA)
        .into_iter()
        .map(|v| v + f32::EPSILON)
        .collect();
    let smoothed: Vec<f32> = gaussian_filter(image, width, height, CANNY_SIGMA)
        .into_iter()
        .zip(&bleed)
        .map(|(s, b)| s / b)
        .collect();
    let jsobel = ndi_sobel(&smoothed, width, height, 1);
    let isobel = ndi_sobel(&smoothed, width, height, 0);
    let magnitude: Vec<f32> = isobel
        .iter()
        .zip(&jsobel)
        .map(|(i, j)| (i * i + j * j).sqrt())
        .collect();
    let low = non_maximum_suppression(&isobel, &jsobel, &magnitude, width, height, CANNY_LOW);
    hysteresis(&low, width, height, CANNY_HIGH)
}

/// `_nonmaximum_suppression_bilinear` (f32 storage; the interpolation mixes f32 and f64 exactly
/// as the Cython source with its `1.0` double literal does).
fn non_maximum_suppression(
    isobel: &[f32],
    jsobel: &[f32],
    mag: &[f32],
    width: usize,
    height: usize,
    low: f32,
) -> Vec<f32> {
    let mut out = vec![0f32; width * height];
    if width < 3 || height < 3 {
        return out;
    }
    out.par_chunks_mut(width).enumerate().for_each(|(x, row)| {
        if x == 0 || x == height - 1 {
            return;
        }
        let at = |r: usize, c: usize| mag[r * width + c];
        #[allow(clippy::needless_range_loop)] // (x, y) indexing mirrors the Cython source
        for y in 1..width - 1 {
            let i = x * width + y;
            let m = mag[i];
            if m < low || m.is_nan() {
                continue;
            }
            let is_down = isobel[i] <= 0.0;
            let is_up = !is_down;
            let is_left = jsobel[i] <= 0.0;
            let is_right = !is_left;
            let cond1 = (is_up && is_right) || (is_down && is_left);
            let ai = isobel[i].abs();
            let aj = jsobel[i].abs();
            let (w, n11, n12, n21, n22);
            if cond1 {
                if ai > aj {
                    w = aj / ai;
                    (n11, n12, n21, n22) = (
                        at(x + 1, y),
                        at(x + 1, y + 1),
                        at(x - 1, y),
                        at(x - 1, y - 1),
                    );
                } else {
                    w = ai / aj;
                    (n11, n12, n21, n22) = (
                        at(x, y + 1),
                        at(x + 1, y + 1),
                        at(x, y - 1),
                        at(x - 1, y - 1),
                    );
                }
            } else if ai < aj {
                w = ai / aj;
                (n11, n12, n21, n22) = (
                    at(x, y + 1),
                    at(x - 1, y + 1),
                    at(x, y - 1),
                    at(x + 1, y - 1),
                );
            } else {
                w = aj / ai;
                (n11, n12, n21, n22) = (
                    at(x - 1, y),
                    at(x - 1, y + 1),
                    at(x + 1, y),
                    at(x + 1, y - 1),
                );
            }
            let interp = |a: f32, b: f32| f64::from(b * w) + f64::from(a) * (1.0 - f64::from(w));
            if interp(n11, n12) <= f64::from(m) && interp(n21, n22) <= f64::from(m) {
                row[y] = m;
            }
        }
    });
    out
}

/// Keeps the 8-connected components of `low > 0` that contain a pixel `>= high`.
fn hysteresis(low: &[f32], width: usize, height: usize, high: f32) -> Vec<bool> {
    let mut keep = vec![false; width * height];
    let mut stack: Vec<usize> = (0..low.len())
        .filter(|&i| low[i] >= high && low[i] > 0.0)
        .collect();
    for &i in &stack {
        keep[i] = true;
    }
    while let Some(i) = stack.pop() {
        let (x, y) = ((i % width) as i64, (i / width) as i64);
        for dy in -1..=1i64 {
            for dx in -1..=1i64 {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                    continue;
                }
                let j = ny as usize * width + nx as usize;
                if !keep[j] && low[j] > 0.0 {
                    keep[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    keep
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_is_normalised_radius_4() {
        let k = gaussian_kernel(1.0);
        assert_eq!(k.len(), 9);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn step_gives_a_vertical_edge_line() {
        // Log-depth step of 1.0 between columns 9 and 10.
        let (w, h) = (20, 12);
        let img: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 10 { 1.0 } else { 2.0 })
            .collect();
        let e = canny(&img, w, h);
        for y in 2..h - 2 {
            let row: Vec<usize> = (0..w).filter(|&x| e[y * w + x]).collect();
            assert!(
                !row.is_empty() && row.iter().all(|&x| x == 9 || x == 10),
                "row {y}: {row:?}"
            );
        }
    }
}
