//! Collapse signals. Training from scratch can fall into an absorbing state: the depth sigmoid
//! saturates, every pixel sits at a depth limit (0.1 m), warps leave the frame, the identity terms
//! win the minimum and no photometric gradient is left. The validation score is then the constant
//! prediction's. These are the numbers that show it (docs/training.md): per step the share of
//! pixels at a depth limit and the disparity spread (besides the automask share of the loss), per
//! validation the same and whether AbsRel sits at the constant floor.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// A validation AbsRel at or above `(1 − FLOOR_MARGIN)` times the constant prediction's is at
/// the floor: within 1% of it, or worse.
pub const FLOOR_MARGIN: f64 = 0.01;

/// A pixel is at a depth limit when its depth is within this fraction of `min_depth` (above it)
/// or of `max_depth` (below it).
pub const LIMIT_MARGIN: f32 = 0.01;

/// Consecutive validations at the floor that make a run collapsed.
pub const COLLAPSED_AFTER: usize = 2;

/// What the disparities of a batch say about collapse.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DispSignals {
    /// Share of pixels whose depth is at `min_depth` or `max_depth` (within [`LIMIT_MARGIN`];
    /// NaN when read from a log from before it was logged).
    #[serde(default = "nan", deserialize_with = "crate::metrics::f64_or_nan")]
    pub depth_limit_share: f64,
    /// Mean over images of the coefficient of variation (std / mean) of the sigmoid disparity:
    /// 0 for a flat map (NaN when read from an older log).
    #[serde(default = "nan", deserialize_with = "crate::metrics::f64_or_nan")]
    pub disp_spread: f64,
}

fn nan() -> f64 {
    f64::NAN
}

impl DispSignals {
    /// The mean of per-image (or per-batch) signals, weighted by `weights` (pixel or image counts).
    pub fn weighted_mean(parts: &[(DispSignals, f64)]) -> Self {
        let total: f64 = parts.iter().map(|p| p.1).sum();
        if total <= 0.0 {
            return Self::default();
        }
        let avg =
            |f: fn(&DispSignals) -> f64| parts.iter().map(|(s, w)| f(s) * w).sum::<f64>() / total;
        Self {
            depth_limit_share: avg(|s| s.depth_limit_share),
            disp_spread: avg(|s| s.disp_spread),
        }
    }
}

/// The collapse signals of the depth network's scale-0 output (read back to the host).
///
/// # Shapes
/// `disp`: `[B, 1, H, W]`, the sigmoid disparity -> two numbers.
pub fn disp_signals(disp: Tensor<4>, min_depth: f32, max_depth: f32) -> DispSignals {
    let [b, _, h, w] = disp.dims();
    let disp = disp.detach();
    let (_, depth) = model::disp_to_depth(disp.clone(), min_depth, max_depth);
    let near = depth
        .clone()
        .lower_equal_elem(min_depth * (1.0 + LIMIT_MARGIN));
    let far = depth.greater_equal_elem(max_depth * (1.0 - LIMIT_MARGIN));
    let share = near.bool_or(far).float().mean().into_scalar::<f32>();
    let flat = disp.reshape([b, h * w]);
    let mean = flat.clone().mean_dim(1);
    let std = flat.var(1).sqrt();
    let spread = std.div(mean.clamp_min(1e-12)).mean().into_scalar::<f32>();
    DispSignals {
        depth_limit_share: f64::from(share),
        disp_spread: f64::from(spread),
    }
}

/// Whether a validation AbsRel sits at the constant prediction's floor (see [`FLOOR_MARGIN`]).
pub fn at_floor(abs_rel: f64, floor_abs_rel: f64) -> bool {
    abs_rel >= (1.0 - FLOOR_MARGIN) * floor_abs_rel
}

/// The warning of a run whose last [`COLLAPSED_AFTER`] or more validations (`(epoch, at
/// floor)`, in order) sat at the floor, naming the epoch the streak began; `None` otherwise.
pub fn collapse_warning(validations: &[(usize, bool)]) -> Option<String> {
    let streak: Vec<usize> = validations
        .iter()
        .rev()
        .take_while(|v| v.1)
        .map(|v| v.0)
        .collect();
    let first = *streak.last()?;
    (streak.len() >= COLLAPSED_AFTER).then(|| {
        format!(
            "collapsed: validation AbsRel has sat at the constant prediction's floor (within {}%) \
             for {} validations since epoch {first}; the network predicts one depth for every \
             pixel and will not recover (docs/training.md says what to change)",
            FLOOR_MARGIN * 100.0,
            streak.len()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    #[test]
    fn a_saturated_flat_map_is_at_the_limit_with_no_spread() {
        let device = Device::flex();
        // Image 0 saturated near (sigmoid 1: depth 0.1), image 1 a ramp of mid disparities.
        let mut v = vec![1.0f32; 8];
        v.extend((0..8).map(|i| 0.1 + 0.05 * i as f32));
        let disp = Tensor::<4>::from_data(TensorData::new(v, [2, 1, 2, 4]), &device);
        let s = disp_signals(disp, 0.1, 100.0);
        assert!((s.depth_limit_share - 0.5).abs() < 1e-6, "{s:?}");
        let ramp: Vec<f64> = (0..8).map(|i| 0.1 + 0.05 * f64::from(i)).collect();
        let m = ramp.iter().sum::<f64>() / 8.0;
        let sd = (ramp.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 7.0).sqrt();
        // The flat image contributes 0, the ramp its coefficient of variation.
        assert!((s.disp_spread - sd / m / 2.0).abs() < 1e-5, "{s:?}");
    }

    #[test]
    fn two_validations_at_the_floor_make_a_warning_and_a_recovery_clears_it() {
        assert!(at_floor(0.527, 0.528) && at_floor(0.6, 0.528) && !at_floor(0.5, 0.528));
        assert_eq!(collapse_warning(&[]), None);
        assert_eq!(collapse_warning(&[(0, true)]), None);
        let w = collapse_warning(&[(0, false), (1, true), (2, true)]).expect("warned");
        assert!(
            w.contains("since epoch 1") && w.contains("2 validations"),
            "{w}"
        );
        assert_eq!(collapse_warning(&[(0, true), (1, true), (2, false)]), None);
    }
}
