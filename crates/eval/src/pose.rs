//! Pose evaluation: absolute trajectory error on short snippets with SfMLearner's scale
//! alignment (Monodepth2 / BaseBoostDepth `evaluate_pose.py`, docs/reference.md §1.8, §2), for direct and
//! incremental pose, and its curve against frame separation (the paper's supplementary figure).
//!
//! Conventions (as the reference code): a relative pose `P(i→j)` is the 4x4 matrix that
//! `transformation_from_parameters(axisangle, translation)` returns for the pose net fed
//! `(I_i, I_j)`, not inverted. The GT relative pose is `inv(inv(G_i) · G_j)` of the global
//! odometry poses. A snippet's trajectory is the chain `I · P_0 · P_1 …` of its relative poses
//! (`dump_xyz`); `compute_ate` aligns the first points, fits the scale
//! `s = Σ gt·pred / Σ pred²` and returns `sqrt(Σ ‖s·pred − gt‖²) / N`.
//! Incremental pose for a separation `k` is `P(i+k−1→i+k) · … · P(i→i+1)` (BaseBoostDepth's
//! `T_rel_cumulative` over the reversed step list).

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::table::{Cell, MetricsTable};

/// A 4x4 homogeneous transform (nalgebra, `m[(row, col)]`; the same type as the data crate's
/// calibration and poses).
pub type Pose = nalgebra::Matrix4<f64>;

/// Monodepth2's snippet length (frames): 4 relative poses.
pub const SNIPPET_FRAMES: usize = 5;

/// General 4x4 inverse, like `np.linalg.inv`: refuses a singular or non-finite matrix.
pub fn invert(m: &Pose) -> Result<Pose> {
    m.try_inverse()
        .filter(|i| i.iter().all(|v| v.is_finite()))
        .ok_or_else(|| EvalError::Invalid {
            what: "pose".into(),
            detail: format!("singular or non-finite 4x4 matrix {m:?}"),
        })
}

/// Reads a KITTI odometry pose line (12 numbers, row-major 3x4) into a [`Pose`].
pub fn pose_from_kitti_row(v: &[f64; 12]) -> Pose {
    let mut m = Pose::identity();
    for r in 0..3 {
        for c in 0..4 {
            m[(r, c)] = v[4 * r + c];
        }
    }
    m
}

/// A pose from 16 row-major numbers (how tensors and fixtures store 4x4 matrices).
pub fn pose_from_row_major(v: &[f64]) -> Pose {
    Pose::from_row_slice(v)
}

/// SfMLearner `dump_xyz`: camera positions of the chain `I · P_0 · P_1 …` (first is the origin).
pub fn dump_xyz(relative: &[Pose]) -> Vec<[f64; 3]> {
    let mut cam = Pose::identity();
    let mut xyz = vec![[0.0; 3]];
    for p in relative {
        cam *= p;
        xyz.push([cam[(0, 3)], cam[(1, 3)], cam[(2, 3)]]);
    }
    xyz
}

/// SfMLearner `compute_ate` (same length trajectories).
pub fn compute_ate(gt: &[[f64; 3]], pred: &[[f64; 3]]) -> f64 {
    let offset: [f64; 3] = std::array::from_fn(|c| gt[0][c] - pred[0][c]);
    let aligned: Vec<[f64; 3]> = pred
        .iter()
        .map(|p| std::array::from_fn(|c| p[c] + offset[c]))
        .collect();
    let num: f64 = gt
        .iter()
        .zip(&aligned)
        .map(|(g, p)| g[0] * p[0] + g[1] * p[1] + g[2] * p[2])
        .sum();
    let den: f64 = aligned
        .iter()
        .map(|p| p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        .sum();
    let scale = num / den;
    let err: f64 = gt
        .iter()
        .zip(&aligned)
        .map(|(g, p)| (0..3).map(|c| (p[c] * scale - g[c]).powi(2)).sum::<f64>())
        .sum();
    err.sqrt() / gt.len() as f64
}

/// GT relative poses at separation `k`: element `i` is `inv(inv(G_i) · G_{i+k})`.
pub fn gt_relative_poses(global: &[Pose], k: usize) -> Result<Vec<Pose>> {
    (k..global.len())
        .map(|j| invert(&(invert(&global[j - k])? * global[j])))
        .collect()
}

/// Composes single steps into the incremental pose of separation `k` starting at every frame:
/// element `i` is `steps[i+k−1] · … · steps[i]`.
pub fn incremental_poses(steps: &[Pose], k: usize) -> Vec<Pose> {
    if k == 0 || steps.len() < k {
        return Vec::new();
    }
    (0..=steps.len() - k)
        .map(|i| {
            steps[i..i + k]
                .iter()
                .rev()
                .fold(Pose::identity(), |t, s| t * s)
        })
        .collect()
}

/// ATE of every snippet: for each start `i`, the relative poses `i, i+k, i+2k, …` (at most
/// `frames − 1` of them, fewer at the end of the sequence, as Monodepth2 slices) of `pred` and
/// `gt`, both indexed by start frame at separation `k`. With `k = 1, frames = 5` this is
/// Monodepth2's `evaluate_pose.py`; with `frames = 2` BaseBoostDepth's (`track_length = 1`).
pub fn snippet_ates(pred: &[Pose], gt: &[Pose], k: usize, frames: usize) -> Result<Vec<f64>> {
    if pred.len() != gt.len() {
        return Err(EvalError::Invalid {
            what: "pose snippets".into(),
            detail: format!(
                "{} predicted vs {} GT relative poses at separation {k}",
                pred.len(),
                gt.len()
            ),
        });
    }
    if k == 0 || frames < 2 {
        return Err(EvalError::Invalid {
            what: "pose snippets".into(),
            detail: format!("separation {k}, frames {frames}"),
        });
    }
    Ok((0..pred.len())
        .map(|i| {
            let idx: Vec<usize> = (0..frames - 1)
                .map(|j| i + j * k)
                .take_while(|&x| x < pred.len())
                .collect();
            let p: Vec<Pose> = idx.iter().map(|&x| pred[x]).collect();
            let g: Vec<Pose> = idx.iter().map(|&x| gt[x]).collect();
            compute_ate(&dump_xyz(&g), &dump_xyz(&p))
        })
        .collect())
}

/// A whole sequence's camera positions, for drawing: ground truth and the chained single-step
/// prediction in the first camera's frame, the prediction scaled to the ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    /// Ground-truth positions (m), `inv(G_0) · G_i`.
    pub gt: Vec<[f64; 3]>,
    /// Predicted positions, `inv(P_0) · … · inv(P_{i−1})` times [`Trajectories::scale`].
    pub pred: Vec<[f64; 3]>,
    /// The least-squares scale `Σ gt·pred / Σ pred²` applied to the prediction (monocular pose
    /// has no metric scale; the snippet ATE fits one per snippet).
    pub scale: f64,
}

/// The trajectories of a sequence from its single steps `steps[i] = P(i→i+1)` and global poses.
///
/// `P(i→i+1)` maps frame `i`'s camera coordinates into frame `i+1`'s (`≈ inv(G_{i+1}) · G_i`, the
/// convention above), so frame `i`'s camera in the first frame is the chain of the inverses. The
/// ground truth is cut to the predicted length.
pub fn sequence_trajectories(steps: &[Pose], gt_global: &[Pose]) -> Result<Trajectories> {
    let n = (steps.len() + 1).min(gt_global.len());
    if n == 0 {
        return Err(EvalError::Invalid {
            what: "pose trajectory".into(),
            detail: "no global poses".into(),
        });
    }
    let origin = invert(&gt_global[0])?;
    let gt: Vec<[f64; 3]> = gt_global[..n]
        .iter()
        .map(|g| {
            let m = origin * g;
            [m[(0, 3)], m[(1, 3)], m[(2, 3)]]
        })
        .collect();
    let mut cam = Pose::identity();
    let mut pred = vec![[0.0; 3]];
    for p in &steps[..n - 1] {
        cam *= invert(p)?;
        pred.push([cam[(0, 3)], cam[(1, 3)], cam[(2, 3)]]);
    }
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let num: f64 = gt.iter().zip(&pred).map(|(g, p)| dot(g, p)).sum();
    let den: f64 = pred.iter().map(|p| dot(p, p)).sum();
    let scale = if den > 0.0 { num / den } else { 1.0 };
    for p in &mut pred {
        *p = p.map(|v| v * scale);
    }
    Ok(Trajectories { gt, pred, scale })
}

/// Mean and (population) standard deviation, as `np.mean` / `np.std`.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt(),
    )
}

/// One row of the error-vs-separation table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeparationRow {
    /// Frame separation `k`.
    pub separation: usize,
    /// Number of snippets.
    pub snippets: usize,
    /// Mean ATE of direct pose `P(i→i+k)` (m).
    pub direct_mean: Option<f64>,
    /// Std of the direct ATE.
    pub direct_std: Option<f64>,
    /// Mean ATE of incremental pose (m).
    pub incremental_mean: f64,
    /// Std of the incremental ATE.
    pub incremental_std: f64,
    /// Per-snippet direct ATEs.
    pub direct_ates: Option<Vec<f64>>,
    /// Per-snippet incremental ATEs.
    pub incremental_ates: Vec<f64>,
}

/// A pose report: one row per separation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseReport {
    /// Sequence name (e.g. `09`).
    pub sequence: String,
    /// Frames per snippet.
    pub snippet_frames: usize,
    /// Rows by separation.
    pub rows: Vec<SeparationRow>,
}

/// Builds the error-vs-separation table.
///
/// `steps[i] = P(i→i+1)`; `direct[k-1]`, when given, holds `P(i→i+k)` for every start `i`
/// (`None` or a missing entry: only incremental numbers for that `k`); `gt_global`: the
/// sequence's global poses. At `k = 1` direct and incremental coincide.
pub fn separation_table(
    sequence: &str,
    steps: &[Pose],
    direct: &[Option<Vec<Pose>>],
    gt_global: &[Pose],
    max_separation: usize,
    snippet_frames: usize,
) -> Result<PoseReport> {
    let mut rows = Vec::new();
    for k in 1..=max_separation {
        let gt = gt_relative_poses(gt_global, k)?;
        let inc = incremental_poses(steps, k);
        let n = gt.len().min(inc.len());
        if n == 0 {
            break;
        }
        let inc_ates = snippet_ates(&inc[..n], &gt[..n], k, snippet_frames)?;
        let (im, is) = mean_std(&inc_ates);
        let direct_ates = match direct.get(k - 1).and_then(|d| d.as_ref()) {
            Some(d) => {
                let m = n.min(d.len());
                Some(snippet_ates(&d[..m], &gt[..m], k, snippet_frames)?)
            }
            None => None,
        };
        let (dm, ds) = direct_ates.as_deref().map(mean_std).unzip();
        rows.push(SeparationRow {
            separation: k,
            snippets: n,
            direct_mean: dm,
            direct_std: ds,
            incremental_mean: im,
            incremental_std: is,
            direct_ates,
            incremental_ates: inc_ates,
        });
    }
    Ok(PoseReport {
        sequence: sequence.to_string(),
        snippet_frames,
        rows,
    })
}

impl PoseReport {
    /// Table: separation | snippets | direct ATE | incremental ATE (mean ± std, m, 4 decimals).
    pub fn table(&self) -> MetricsTable {
        let mut t = MetricsTable::new(
            format!(
                "Pose, sequence {}: ATE on {}-frame snippets (SfMLearner scale alignment), mean ± std",
                self.sequence, self.snippet_frames
            ),
            &[
                "Frame separation",
                "Snippets",
                "Direct ATE",
                "Incremental ATE",
            ],
        );
        for r in &self.rows {
            let direct = match (r.direct_mean, r.direct_std) {
                (Some(mean), Some(std)) => Cell::MeanStd {
                    mean,
                    std,
                    decimals: 4,
                },
                _ => Cell::Missing,
            };
            t.rows.push(vec![
                Cell::Count(r.separation),
                Cell::Count(r.snippets),
                direct,
                Cell::MeanStd {
                    mean: r.incremental_mean,
                    std: r.incremental_std,
                    decimals: 4,
                },
            ]);
        }
        t
    }

    /// [`PoseReport::table`] as Markdown.
    pub fn markdown(&self) -> String {
        self.table().markdown()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn translation(x: f64, y: f64, z: f64) -> Pose {
        Pose::new_translation(&nalgebra::Vector3::new(x, y, z))
    }

    #[test]
    fn inverse_roundtrip() {
        let c = 0.3f64.cos();
        let s = 0.3f64.sin();
        let p = pose_from_row_major(&[
            c, -s, 0.0, 1.0, s, c, 0.0, -2.0, 0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 0.0, 1.0,
        ]);
        assert_eq!(p[(0, 3)], 1.0, "row-major");
        let i = p * invert(&p).unwrap();
        assert!((i - Pose::identity()).abs().max() < 1e-12);
        assert!(invert(&Pose::zeros()).is_err());
    }

    #[test]
    fn scaled_prediction_has_zero_ate() {
        // Straight motion 1 m/frame; the prediction is 0.3x: scale alignment removes it.
        let global: Vec<Pose> = (0..12).map(|i| translation(0.0, 0.0, i as f64)).collect();
        let gt = gt_relative_poses(&global, 1).unwrap();
        let steps: Vec<Pose> = gt
            .iter()
            .map(|p| translation(0.3 * p[(0, 3)], 0.3 * p[(1, 3)], 0.3 * p[(2, 3)]))
            .collect();
        let rep = separation_table("t", &steps, &[], &global, 3, SNIPPET_FRAMES).unwrap();
        assert_eq!(rep.rows.len(), 3);
        for r in &rep.rows {
            assert!(r.incremental_mean.abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn trajectories_chain_the_inverted_steps_and_fit_the_scale() {
        // A turn: 1 m forward per frame while yawing; the prediction is the GT step at 0.5x.
        let yaw = |a: f64, z: f64, x: f64| -> Pose {
            let (c, s) = (a.cos(), a.sin());
            pose_from_row_major(&[
                c, 0.0, s, x, 0.0, 1.0, 0.0, 0.0, -s, 0.0, c, z, 0.0, 0.0, 0.0, 1.0,
            ])
        };
        let mut global = vec![yaw(0.2, 3.0, -1.0)];
        for i in 1..8 {
            let step = yaw(0.1, 1.0, 0.0);
            global.push(global[i - 1] * step);
        }
        let gt_steps = gt_relative_poses(&global, 1).unwrap();
        let steps: Vec<Pose> = gt_steps
            .iter()
            .map(|p| {
                let mut q = *p;
                (0..3).for_each(|r| q[(r, 3)] *= 0.5);
                q
            })
            .collect();
        let t = sequence_trajectories(&steps, &global).unwrap();
        assert_eq!((t.gt.len(), t.pred.len()), (8, 8));
        assert!((t.scale - 2.0).abs() < 1e-9, "scale {}", t.scale);
        for (g, p) in t.gt.iter().zip(&t.pred) {
            assert!((0..3).all(|c| (g[c] - p[c]).abs() < 1e-9), "{g:?} vs {p:?}");
        }
        // The first camera is the origin and looks down +z: the first step is 1 m ahead.
        assert!((t.gt[1][2] - 1.0).abs() < 1e-9 && t.gt[1][0].abs() < 1e-9);
    }
}
