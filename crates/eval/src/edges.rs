//! Depth-edge extraction recipes (docs/reference.md §1.8, §4; docs/decisions.md D9).
//!
//! * `bbd-sobel` (default): BaseBoostDepth's `evaluate_depth.py` / `export_gt_depth.py` recipe,
//!   `to_log` -> `cv2.GaussianBlur((3, 3), σ=1)` -> `cv2.Sobel(CV_64F, ksize=5)` in x and y ->
//!   magnitude -> `mag > mean(mag)` (`nanmean` for the ground truth).
//! * `mdb-canny`: monodepth_benchmark's `extract_edges(depth, preprocess='log', sigma=1)`,
//!   scikit-image Canny on the log depth.

use serde::{Deserialize, Serialize};

use crate::canny::canny;
use crate::depth_map::{DepthMap, EdgeMap};
use crate::opencv_filters::{gaussian_blur_3x3, sobel_5x5};

/// Smallest positive depth before the log: `np.finfo(np.float32).eps` as the reference writes it.
pub const LOG_DEPTH_EPS: f32 = 1.192_092_9e-7;

/// Which edge detector to use for predictions and ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum EdgeRecipe {
    /// Log depth, Gaussian 3x3 σ=1, Sobel 5x5, magnitude > mean.
    #[serde(rename = "bbd-sobel")]
    BbdSobel,
    /// Log depth, scikit-image Canny σ=1.
    #[serde(rename = "mdb-canny")]
    MdbCanny,
}

impl EdgeRecipe {
    /// `bbd-sobel` or `mdb-canny`.
    pub fn name(self) -> &'static str {
        match self {
            EdgeRecipe::BbdSobel => "bbd-sobel",
            EdgeRecipe::MdbCanny => "mdb-canny",
        }
    }

    /// Parses [`EdgeRecipe::name`].
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "bbd-sobel" => Some(EdgeRecipe::BbdSobel),
            "mdb-canny" => Some(EdgeRecipe::MdbCanny),
            _ => None,
        }
    }
}

/// `(d > 0) * log(clip(d, eps))` in f32 (NaN stays NaN, as in NumPy).
pub fn to_log(depth: &[f32]) -> Vec<f32> {
    depth
        .iter()
        .map(|&d| {
            // `np.clip` propagates NaN, `f32::max` would not.
            let c = if d < LOG_DEPTH_EPS { LOG_DEPTH_EPS } else { d };
            f32::from(u8::from(d > 0.0)) * c.ln()
        })
        .collect()
}

/// Sobel gradient magnitude of the `bbd-sobel` recipe (f64, as `np.sqrt(dx**2 + dy**2)`).
///
/// # Shapes
/// `log_depth`: `[height, width]` -> `[height, width]`.
pub fn sobel_magnitude(log_depth: &[f32], width: usize, height: usize) -> Vec<f64> {
    let blurred = gaussian_blur_3x3(log_depth, width, height);
    let (dx, dy) = sobel_5x5(&blurred, width, height);
    dx.iter()
        .zip(&dy)
        .map(|(a, b)| (a * a + b * b).sqrt())
        .collect()
}

/// `mag > mean(mag)`; with `ignore_nan` the mean skips NaN (`np.nanmean`, used for the GT).
pub fn threshold_at_mean(mag: &[f64], ignore_nan: bool) -> Vec<bool> {
    let (sum, n) = mag
        .iter()
        .filter(|v| !ignore_nan || !v.is_nan())
        .fold((0.0f64, 0usize), |(s, n), &v| (s + v, n + 1));
    let mean = sum / n as f64;
    mag.iter().map(|&v| v > mean).collect()
}

/// Edges of a depth map with `recipe`. `is_ground_truth` selects `nanmean` for `bbd-sobel`.
///
/// # Shapes
/// `depth`: `[height, width]` metric depth -> edge map of the same size.
pub fn extract_edges(depth: &DepthMap, recipe: EdgeRecipe, is_ground_truth: bool) -> EdgeMap {
    let log = to_log(&depth.data);
    let data = match recipe {
        EdgeRecipe::BbdSobel => threshold_at_mean(
            &sobel_magnitude(&log, depth.width, depth.height),
            is_ground_truth,
        ),
        EdgeRecipe::MdbCanny => canny(&log, depth.width, depth.height),
    };
    EdgeMap {
        width: depth.width,
        height: depth.height,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn to_log_rules() {
        let v = to_log(&[1.0, 0.0, -2.0, f32::NAN, std::f32::consts::E]);
        assert_eq!(v[0], 0.0);
        assert_eq!(v[1], 0.0);
        assert_eq!(v[2], 0.0);
        assert!(v[3].is_nan());
        assert!((v[4] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn step_edges_sit_on_the_step() {
        let (w, h) = (16, 10);
        let d: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 8 { 5.0 } else { 20.0 })
            .collect();
        let e = extract_edges(
            &DepthMap {
                width: w,
                height: h,
                data: d,
            },
            EdgeRecipe::BbdSobel,
            true,
        );
        for y in 0..h {
            for x in 0..w {
                if e.data[y * w + x] {
                    assert!((4..=11).contains(&x), "edge far from the step at ({x},{y})");
                }
            }
            for x in [7, 8] {
                assert!(e.data[y * w + x], "step pixel ({x},{y}) is not an edge");
            }
        }
    }
}
