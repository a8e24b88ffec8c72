//! Point-cloud metrics (Örnek et al. 2022, as monodepth_benchmark / BaseBoostDepth compute them):
//! back-project prediction and GT with the same intrinsics, keep the valid-GT pixels, find each
//! point's nearest neighbour in the other cloud (exact k-d tree search, [`crate::nearest`]), then
//! Chamfer = mean(pred→gt) + mean(gt→pred), precision P = frac(pred→gt < 0.1 m),
//! recall R = frac(gt→pred < 0.1 m), F = 2PR/(P+R), IoU = PR/(P+R−PR); if P and R are both
//! below 1e-3 the reference returns (P, P) for (F, IoU) (docs/reference.md §1.8, §4).
//!
//! The pixel grid is x-y (column `u`, row `v`): BaseBoostDepth's `meshgrid` ray scramble is not
//! reproduced (docs/reference.md §1.8, the release's bug; docs/decisions.md D9).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::depth_map::DepthMap;
use crate::intrinsics::Intrinsics;
use crate::nearest::KdTree3;

/// Default correctness threshold of precision / recall (m).
pub const POINT_THRESHOLD_M: f64 = 0.1;
/// Below this both P and R count as "no point correct".
const NONE_CORRECT: f64 = 1e-3;

/// Back-projects the pixels where `mask` is true: `X = d · K⁻¹ [u, v, 1]ᵀ`.
///
/// # Shapes
/// `depth`: `[h, w]`; `mask`: `[h, w]` -> `[n_true, 3]` points in metres, row-major pixel order.
pub fn backproject(depth: &DepthMap, mask: &[bool], k: &Intrinsics) -> Vec<[f64; 3]> {
    let mut pts = Vec::with_capacity(mask.iter().filter(|&&m| m).count());
    for v in 0..depth.height {
        for u in 0..depth.width {
            let i = v * depth.width + u;
            if mask[i] {
                let d = f64::from(depth.data[i]);
                pts.push([
                    (u as f64 - k.cx) / k.fx * d,
                    (v as f64 - k.cy) / k.fy * d,
                    d,
                ]);
            }
        }
    }
    pts
}

/// Point-cloud metrics of one image (fractions, not ×100).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointCloudMetrics {
    /// mean NN distance pred→gt + mean gt→pred (m).
    pub chamfer: f64,
    /// Fraction of predicted points within the threshold of the GT cloud.
    pub precision: f64,
    /// Fraction of GT points within the threshold of the predicted cloud.
    pub recall: f64,
    /// F-score.
    pub f_score: f64,
    /// Intersection over union.
    pub iou: f64,
}

/// Distances from every `query` point to its nearest point of `reference`.
///
/// When both clouds come from the same pixels (same length), the distance of query `i` to
/// reference point `i` bounds the search from the start; the result is exact either way.
pub fn nearest_distances(reference: &[[f64; 3]], query: &[[f64; 3]]) -> Vec<f64> {
    let tree = KdTree3::new(reference);
    let paired = reference.len() == query.len();
    query
        .par_iter()
        .enumerate()
        .with_min_len(1024)
        .map(|(i, q)| {
            let bound = if paired {
                let p = &reference[i];
                // A hair above the exact value so that rounding never prunes the true minimum.
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
                    * (1.0 + 1e-12)
            } else {
                f64::INFINITY
            };
            tree.nearest_dist2(q, bound).min(bound).sqrt()
        })
        .collect()
}

/// Metrics from the two clouds (`pred` and `gt` non-empty) at `threshold` metres.
pub fn point_cloud_metrics(
    pred: &[[f64; 3]],
    gt: &[[f64; 3]],
    threshold: f64,
) -> PointCloudMetrics {
    let (pred_nn, gt_nn) = rayon::join(
        || nearest_distances(gt, pred),
        || nearest_distances(pred, gt),
    );
    metrics_from_distances(&pred_nn, &gt_nn, threshold)
}

/// Metrics from the NN distances pred→gt and gt→pred.
pub fn metrics_from_distances(pred_nn: &[f64], gt_nn: &[f64], threshold: f64) -> PointCloudMetrics {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let frac = |v: &[f64]| v.iter().filter(|&&d| d < threshold).count() as f64 / v.len() as f64;
    let (p, r) = (frac(pred_nn), frac(gt_nn));
    let (f_score, iou) = if p < NONE_CORRECT && r < NONE_CORRECT {
        (p, p)
    } else {
        (2.0 * p * r / (p + r), p * r / (p + r - p * r))
    };
    PointCloudMetrics {
        chamfer: mean(pred_nn) + mean(gt_nn),
        precision: p,
        recall: r,
        f_score,
        iou,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::intrinsics::{SYNS_HEIGHT, SYNS_WIDTH};

    #[test]
    fn syns_intrinsics_match_the_reference() {
        let k = Intrinsics::syns(SYNS_WIDTH, SYNS_HEIGHT);
        assert!((k.fx - 688.48).abs() < 0.01, "{}", k.fx);
        assert!((k.fy - 832.19).abs() < 0.01, "{}", k.fy);
        assert_eq!((k.cx, k.cy), (621.0, 188.0));
    }

    #[test]
    fn identical_clouds() {
        let pts: Vec<[f64; 3]> = (0..500)
            .map(|i| {
                [
                    i as f64 * 0.37 % 3.0,
                    (i * 7 % 11) as f64,
                    5.0 + (i % 13) as f64,
                ]
            })
            .collect();
        let m = point_cloud_metrics(&pts, &pts, POINT_THRESHOLD_M);
        assert_eq!(
            (m.chamfer, m.precision, m.recall, m.f_score, m.iou),
            (0.0, 1.0, 1.0, 1.0, 1.0)
        );
    }

    #[test]
    fn backprojection_uses_x_y_grid() {
        let d = DepthMap {
            width: 4,
            height: 2,
            data: vec![2.0; 8],
        };
        let k = Intrinsics {
            fx: 2.0,
            fy: 4.0,
            cx: 1.0,
            cy: 0.0,
        };
        let mut mask = vec![false; 8];
        mask[7] = true; // u = 3, v = 1
        assert_eq!(backproject(&d, &mask, &k), vec![[2.0, 0.5, 2.0]]);
    }
}
