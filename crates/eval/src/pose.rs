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

/// A 4x4 homogeneous transform, row-major (`m[row][col]`).
pub type Pose = [[f64; 4]; 4];

/// Monodepth2's snippet length (frames): 4 relative poses.
pub const SNIPPET_FRAMES: usize = 5;

/// The identity transform.
pub const IDENTITY: Pose = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// `a · b`.
pub fn matmul(a: &Pose, b: &Pose) -> Pose {
    let mut c = [[0.0; 4]; 4];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// General 4x4 inverse (Gauss–Jordan with partial pivoting), like `np.linalg.inv`.
pub fn invert(m: &Pose) -> Result<Pose> {
    let mut a = *m;
    let mut inv = IDENTITY;
    for col in 0..4 {
        let piv = (col..4)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        if a[piv][col].abs() < 1e-300 || !a[piv][col].is_finite() {
            return Err(EvalError::Invalid {
                what: "pose".into(),
                detail: format!("singular or non-finite 4x4 matrix {m:?}"),
            });
        }
        a.swap(col, piv);
        inv.swap(col, piv);
        let d = a[col][col];
        for j in 0..4 {
            a[col][j] /= d;
            inv[col][j] /= d;
        }
        for r in 0..4 {
            if r != col {
                let f = a[r][col];
                for j in 0..4 {
                    a[r][j] -= f * a[col][j];
                    inv[r][j] -= f * inv[col][j];
                }
            }
        }
    }
    Ok(inv)
}

/// Reads a KITTI odometry pose line (12 numbers, row-major 3x4) into a [`Pose`].
pub fn pose_from_kitti_row(v: &[f64; 12]) -> Pose {
    [
        [v[0], v[1], v[2], v[3]],
        [v[4], v[5], v[6], v[7]],
        [v[8], v[9], v[10], v[11]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// SfMLearner `dump_xyz`: camera positions of the chain `I · P_0 · P_1 …` (first is the origin).
pub fn dump_xyz(relative: &[Pose]) -> Vec<[f64; 3]> {
    let mut cam = IDENTITY;
    let mut xyz = vec![[0.0; 3]];
    for p in relative {
        cam = matmul(&cam, p);
        xyz.push([cam[0][3], cam[1][3], cam[2][3]]);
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
        .map(|j| invert(&matmul(&invert(&global[j - k])?, &global[j])))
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
                .fold(IDENTITY, |t, s| matmul(&t, s))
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
    /// Markdown table: separation | direct ATE | incremental ATE (mean ± std, m).
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "Pose, sequence {}: ATE on {}-frame snippets (SfMLearner scale alignment), mean ± std\n\n",
            self.sequence, self.snippet_frames
        );
        s.push_str(
            "| Frame separation | Snippets | Direct ATE | Incremental ATE |\n|---|---|---|---|\n",
        );
        for r in &self.rows {
            let direct = match (r.direct_mean, r.direct_std) {
                (Some(m), Some(sd)) => format!("{m:.4} ± {sd:.4}"),
                _ => "-".to_string(),
            };
            s.push_str(&format!(
                "| {} | {} | {} | {:.4} ± {:.4} |\n",
                r.separation, r.snippets, direct, r.incremental_mean, r.incremental_std
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn translation(x: f64, y: f64, z: f64) -> Pose {
        let mut p = IDENTITY;
        p[0][3] = x;
        p[1][3] = y;
        p[2][3] = z;
        p
    }

    #[test]
    fn inverse_roundtrip() {
        let c = 0.3f64.cos();
        let s = 0.3f64.sin();
        let p: Pose = [
            [c, -s, 0.0, 1.0],
            [s, c, 0.0, -2.0],
            [0.0, 0.0, 1.0, 0.5],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let i = matmul(&p, &invert(&p).unwrap());
        for (r, row) in i.iter().enumerate() {
            for (cc, v) in row.iter().enumerate() {
                assert!((v - IDENTITY[r][cc]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn scaled_prediction_has_zero_ate() {
        // Straight motion 1 m/frame; the prediction is 0.3x: scale alignment removes it.
        let global: Vec<Pose> = (0..12).map(|i| translation(0.0, 0.0, i as f64)).collect();
        let gt = gt_relative_poses(&global, 1).unwrap();
        let steps: Vec<Pose> = gt
            .iter()
            .map(|p| translation(0.3 * p[0][3], 0.3 * p[1][3], 0.3 * p[2][3]))
            .collect();
        let rep = separation_table("t", &steps, &[], &global, 3, SNIPPET_FRAMES).unwrap();
        assert_eq!(rep.rows.len(), 3);
        for r in &rep.rows {
            assert!(r.incremental_mean.abs() < 1e-12, "{r:?}");
        }
    }
}
