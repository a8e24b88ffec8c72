//! Per-image depth error formulas (Monodepth2 `compute_errors`, BaseBoostDepth `compute_errors`).
//!
//! Inputs are the masked, scaled and clamped f32 vectors; every formula is evaluated in f64
//! (the NumPy reference casts to float64 before the formulas, see `make_eval_fixtures.py`).

use serde::{Deserialize, Serialize};

use crate::table::Cell;

/// δ thresholds of the KITTI accuracy metrics: δ < 1.25, 1.25², 1.25³.
pub const DELTA_BASE: f64 = 1.25;

/// The seven KITTI Eigen metrics of one image (or their mean), in the paper's column order.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EigenMetrics {
    /// mean(|gt - pred| / gt)
    pub abs_rel: f64,
    /// mean((gt - pred)² / gt)
    pub sq_rel: f64,
    /// sqrt(mean((gt - pred)²))
    pub rmse: f64,
    /// sqrt(mean((ln gt - ln pred)²))
    pub rmse_log: f64,
    /// fraction with max(gt/pred, pred/gt) < 1.25
    pub a1: f64,
    /// ... < 1.25²
    pub a2: f64,
    /// ... < 1.25³
    pub a3: f64,
}

impl EigenMetrics {
    /// Column headers of the seven metrics, in the paper's order (Table 2).
    pub const COLUMNS: [&'static str; 7] = [
        "Abs Rel",
        "Sq Rel",
        "RMSE",
        "RMSE log",
        "δ < 1.25",
        "δ < 1.25²",
        "δ < 1.25³",
    ];

    /// The seven metrics in [`EigenMetrics::COLUMNS`] order.
    pub fn values(&self) -> [f64; 7] {
        [
            self.abs_rel,
            self.sq_rel,
            self.rmse,
            self.rmse_log,
            self.a1,
            self.a2,
            self.a3,
        ]
    }

    /// A table row: `first`, then the seven metrics with 3 decimals, as the paper prints them.
    pub fn row(&self, first: Cell) -> Vec<Cell> {
        let mut row = vec![first];
        row.extend(self.values().map(|v| Cell::num(v, 3)));
        row
    }

    /// Table headers: `first`, then [`EigenMetrics::COLUMNS`].
    pub fn headers(first: &'static str) -> Vec<&'static str> {
        std::iter::once(first).chain(Self::COLUMNS).collect()
    }
}

/// The five SYNS image metrics of one image (or their mean), in the paper's column order.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SynsImageMetrics {
    /// mean(|gt - pred| / gt)
    pub abs_rel: f64,
    /// mean(|gt - pred|), metres
    pub mae: f64,
    /// mean((gt - pred)² / gt)
    pub sq_rel: f64,
    /// sqrt(mean((gt - pred)²))
    pub rmse: f64,
    /// sqrt(mean((ln gt - ln pred)²))
    pub rmse_log: f64,
}

#[derive(Default, Clone, Copy)]
struct Sums {
    abs_rel: f64,
    abs: f64,
    sq_rel: f64,
    sq: f64,
    sq_log: f64,
    a1: f64,
    a2: f64,
    a3: f64,
}

impl Sums {
    fn add(mut self, g: f64, p: f64) -> Self {
        let d = g - p;
        self.abs_rel += d.abs() / g;
        self.abs += d.abs();
        self.sq_rel += d * d / g;
        self.sq += d * d;
        let dl = g.ln() - p.ln();
        self.sq_log += dl * dl;
        let t = (g / p).max(p / g);
        self.a1 += f64::from(u8::from(t < DELTA_BASE));
        self.a2 += f64::from(u8::from(t < DELTA_BASE * DELTA_BASE));
        self.a3 += f64::from(u8::from(t < DELTA_BASE * DELTA_BASE * DELTA_BASE));
        self
    }
}

fn sums(gt: &[f32], pred: &[f32]) -> (Sums, f64) {
    debug_assert_eq!(gt.len(), pred.len());
    let s = gt.iter().zip(pred).fold(Sums::default(), |s, (&g, &p)| {
        s.add(f64::from(g), f64::from(p))
    });
    (s, gt.len() as f64)
}

/// KITTI metrics of matched, valid `gt` and `pred` depths (both > 0, same length, non-empty).
pub fn eigen_metrics(gt: &[f32], pred: &[f32]) -> EigenMetrics {
    let (s, n) = sums(gt, pred);
    EigenMetrics {
        abs_rel: s.abs_rel / n,
        sq_rel: s.sq_rel / n,
        rmse: (s.sq / n).sqrt(),
        rmse_log: (s.sq_log / n).sqrt(),
        a1: s.a1 / n,
        a2: s.a2 / n,
        a3: s.a3 / n,
    }
}

/// SYNS image metrics of matched, valid `gt` and `pred` depths.
pub fn syns_image_metrics(gt: &[f32], pred: &[f32]) -> SynsImageMetrics {
    let (s, n) = sums(gt, pred);
    SynsImageMetrics {
        abs_rel: s.abs_rel / n,
        mae: s.abs / n,
        sq_rel: s.sq_rel / n,
        rmse: (s.sq / n).sqrt(),
        rmse_log: (s.sq_log / n).sqrt(),
    }
}

/// `np.median` of an f32 vector, in f32 as NumPy computes it (mean of the two middle values for
/// an even length). Returns `None` for an empty slice.
pub fn median_f32(values: &[f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    let n = v.len();
    let mid = n / 2;
    let (_, &mut hi, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    if n % 2 == 1 {
        return Some(hi);
    }
    let lo = v[..mid].iter().copied().fold(f32::NEG_INFINITY, f32::max);
    Some((lo + hi) / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_prediction() {
        let gt = [1.0f32, 2.5, 10.0, 70.0];
        let m = eigen_metrics(&gt, &gt);
        assert_eq!(m.abs_rel, 0.0);
        assert_eq!(m.rmse, 0.0);
        assert_eq!((m.a1, m.a2, m.a3), (1.0, 1.0, 1.0));
    }

    #[test]
    fn ten_percent_over() {
        let gt = [1.0f32, 2.0, 4.0];
        let pred: Vec<f32> = gt.iter().map(|g| g * 1.1).collect();
        let m = eigen_metrics(&gt, &pred);
        assert!((m.abs_rel - 0.1).abs() < 1e-6, "{}", m.abs_rel);
        assert!((m.rmse_log - 1.1f64.ln()).abs() < 1e-6);
        assert_eq!(m.a1, 1.0);
    }

    #[test]
    fn median_matches_numpy_rules() {
        assert_eq!(median_f32(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median_f32(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median_f32(&[]), None);
    }
}
