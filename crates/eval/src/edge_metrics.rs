//! Edge accuracy and completeness (Koch et al. 2018, as BaseBoostDepth computes them, docs/reference.md §1.8).
//!
//! `Dt = EDT(1 - (validGT & GTedge))`, `Dp = EDT(1 - predEdge)`, `predEdge' = predEdge & (Dt < 10)`;
//! `Acc = mean Dt[predEdge']` (pixels, < 10 by construction), `Comp = mean Dp[validGT & GTedge]`
//! (not truncated); both are 10 when `predEdge'` is empty.

use serde::{Deserialize, Serialize};

use crate::distance_transform::distance_to_features;

/// Truncation distance of the accuracy, in pixels (`th_edges = 10`).
pub const EDGE_THRESHOLD_PX: f64 = 10.0;

/// Edge accuracy / completeness of one image, pixels at GT resolution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EdgeMetrics {
    /// Mean distance of the retained predicted edge pixels to the GT edges.
    pub acc: f64,
    /// Mean distance of the GT edge pixels to the predicted edges.
    pub comp: f64,
    /// Number of predicted edge pixels within the threshold.
    pub pred_edges_near: usize,
    /// Number of valid GT edge pixels.
    pub gt_edges: usize,
}

/// Computes [`EdgeMetrics`]. `gt_edges` must already be `validGT & GTedge`.
///
/// # Shapes
/// `pred_edges`, `gt_edges`: `[height, width]` row-major.
pub fn edge_accuracy_completeness(
    pred_edges: &[bool],
    gt_edges: &[bool],
    width: usize,
    height: usize,
) -> EdgeMetrics {
    let dt = distance_to_features(gt_edges, width, height);
    let (sum_acc, n_acc) = pred_edges
        .iter()
        .zip(&dt)
        .filter(|&(&p, &d)| p && d < EDGE_THRESHOLD_PX)
        .fold((0.0f64, 0usize), |(s, n), (_, &d)| (s + d, n + 1));
    let n_gt = gt_edges.iter().filter(|&&g| g).count();
    if n_acc == 0 {
        return EdgeMetrics {
            acc: EDGE_THRESHOLD_PX,
            comp: EDGE_THRESHOLD_PX,
            pred_edges_near: 0,
            gt_edges: n_gt,
        };
    }
    let dp = distance_to_features(pred_edges, width, height);
    let sum_comp: f64 = gt_edges
        .iter()
        .zip(&dp)
        .filter(|&(&g, _)| g)
        .map(|(_, &d)| d)
        .sum();
    EdgeMetrics {
        acc: sum_acc / n_acc as f64,
        comp: sum_comp / n_gt as f64,
        pred_edges_near: n_acc,
        gt_edges: n_gt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_edges_score_zero() {
        let (w, h) = (12, 9);
        let e: Vec<bool> = (0..w * h).map(|i| i % w == 5).collect();
        let m = edge_accuracy_completeness(&e, &e, w, h);
        assert_eq!((m.acc, m.comp), (0.0, 0.0));
    }

    #[test]
    fn shifted_line_scores_its_offset() {
        let (w, h) = (12, 9);
        let gt: Vec<bool> = (0..w * h).map(|i| i % w == 5).collect();
        let pred: Vec<bool> = (0..w * h).map(|i| i % w == 7).collect();
        let m = edge_accuracy_completeness(&pred, &gt, w, h);
        assert_eq!((m.acc, m.comp), (2.0, 2.0));
        let none = vec![false; w * h];
        let m = edge_accuracy_completeness(&none, &gt, w, h);
        assert_eq!((m.acc, m.comp), (10.0, 10.0));
    }
}
