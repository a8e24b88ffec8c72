//! Scale alignment of a prediction before the metrics: per-image median ratio, the stereo factor
//! ×5.4, or none (Monodepth2 `evaluate_depth.py`, docs/decisions.md D8).

use serde::{Deserialize, Serialize};

use crate::image_metrics::median_f32;

/// Monodepth2's `STEREO_SCALE_FACTOR`: stereo baseline 0.54 m over the training baseline 0.1.
pub const STEREO_SCALE_FACTOR: f32 = 5.4;

/// How predictions are brought to metric scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Scaling {
    /// Per-image ratio `median(gt) / median(pred)` over the valid pixels (`--eval_mono`).
    Median,
    /// Multiply by [`STEREO_SCALE_FACTOR`], no median (`--eval_stereo`, also MD2's MS numbers).
    Stereo,
    /// Use the prediction as it is (metric models).
    None,
}

impl Scaling {
    /// The factor a prediction's depth was multiplied by under this scaling, given the image's
    /// median ratio (`None` where the scaling takes none).
    pub fn factor(self, median_ratio: Option<f32>) -> f32 {
        match self {
            Scaling::Median => median_ratio.unwrap_or(1.0),
            Scaling::Stereo => STEREO_SCALE_FACTOR,
            Scaling::None => 1.0,
        }
    }

    /// The name used in tables and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Scaling::Median => "median",
            Scaling::Stereo => "stereo",
            Scaling::None => "none",
        }
    }

    /// Parses `median`, `stereo` or `none`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "median" => Some(Scaling::Median),
            "stereo" => Some(Scaling::Stereo),
            "none" => Some(Scaling::None),
            _ => None,
        }
    }
}

/// Scales the masked predictions in place (f32, as NumPy does) and returns the multiplier that
/// was applied to them (the median ratio, 5.4 or 1), so the caller can scale a full map alike.
/// Returns `None` for [`Scaling::Median`] when there are no values.
pub(crate) fn apply_scaling(scaling: Scaling, gt: &[f32], pred: &mut [f32]) -> Option<f32> {
    match scaling {
        Scaling::None => Some(1.0),
        Scaling::Stereo => {
            pred.iter_mut().for_each(|p| *p *= STEREO_SCALE_FACTOR);
            Some(STEREO_SCALE_FACTOR)
        }
        Scaling::Median => {
            let ratio = median_f32(gt)? / median_f32(pred)?;
            pred.iter_mut().for_each(|p| *p *= ratio);
            Some(ratio)
        }
    }
}

/// `pred[pred < min] = min; pred[pred > max] = max` (NaN stays NaN, as in NumPy).
pub(crate) fn clamp_depth(values: &mut [f32], min: f32, max: f32) {
    for v in values {
        if *v < min {
            *v = min;
        }
        if *v > max {
            *v = max;
        }
    }
}
