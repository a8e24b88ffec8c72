//! Poses of every (sample, slot): the pose network runs on the pairs the batch's plans need, then
//! each sample's [`curriculum::PoseProgram`]s compose them (direct, incremental in both
//! directions, partial, error-induced) with `[1, 4, 4]` tensors.
//!
//! Monodepth2 and the official code run the pose network once per frame pair on the (sub-)batch
//! of samples that have it, and its training-mode batch norm takes its statistics over that
//! batch (docs/decisions.md D11). Here those forwards are one: every frame pair's group of
//! samples (`[B_p, 6, H, W]`) joined along the batch, with each batch norm taking each group's
//! own statistics ([`model::PoseNet::forward_groups`]), which gives the separate forwards'
//! poses in one pass of large products instead of up to 18 small ones. For a Monodepth2 plan
//! the groups are its pairs (-1, 0) and (0, 1) on the batch of B.

use std::collections::HashMap;

use burn::prelude::*;
use burn::tensor::TensorData;
use curriculum::incremental_pose::PosePair;
use curriculum::{PoseAlgebra, Source, execute};
use losses::{invert_rigid, transformation_from_parameters};
use model::PoseNet;

use crate::batch::{Batch, PoseImages};
use crate::error::{Result, TrainError};

/// `[B, 4, 4]` poses per slot: target camera -> source camera.
#[derive(Debug, Clone)]
pub struct SlotPoses {
    /// Pose of each slot's reprojection.
    pub reprojection: Vec<Tensor<3>>,
    /// Error-induced pose of each slot (identity where a sample has none).
    pub error_induced: Vec<Tensor<3>>,
}

/// [`PoseAlgebra`] on `[1, 4, 4]` tensors.
struct TensorAlgebra {
    /// 1 in the rotation block and the last row, 0 in `[:3, 3]`.
    keep_rotation: Tensor<3>,
    /// 1 in `[:3, 3]`, 0 elsewhere.
    translation: Tensor<3>,
}

impl TensorAlgebra {
    fn new(device: &Device) -> Self {
        let mut t = [0f32; 16];
        for r in 0..3 {
            t[r * 4 + 3] = 1.0;
        }
        let translation = Tensor::<3>::from_data(TensorData::new(t.to_vec(), [1, 4, 4]), device);
        let keep_rotation = translation.clone().neg() + 1.0;
        Self {
            keep_rotation,
            translation,
        }
    }
}

impl PoseAlgebra for TensorAlgebra {
    type Pose = Tensor<3>;

    fn then_apply(&mut self, acc: Tensor<3>, factor: &Tensor<3>) -> Tensor<3> {
        factor.clone().matmul(acc)
    }

    fn with_translation_of(&mut self, acc: Tensor<3>, other: &Tensor<3>) -> Tensor<3> {
        acc * self.keep_rotation.clone() + other.clone() * self.translation.clone()
    }

    fn detach(&mut self, acc: Tensor<3>) -> Tensor<3> {
        acc.detach()
    }

    fn divide_translation(&mut self, acc: Tensor<3>, alpha: f64) -> Tensor<3> {
        let scale = self.keep_rotation.clone() + self.translation.clone() / alpha as f32;
        acc * scale
    }
}

fn identity(device: &Device) -> Tensor<3> {
    Tensor::<2>::eye(4, device).reshape([1, 4, 4])
}

/// The pose network's forwards: one group per distinct frame pair, holding every sample that
/// needs it as `(sample, pair)` in sample order; groups in the order their pair first appears
/// (sample by sample, each sample's pairs in plan order). Every (sample, pair) appears once.
///
/// # Shapes
/// per sample its pairs -> per frame pair the `(sample, pair)` entries.
pub fn pair_groups<I>(pairs_per_sample: impl IntoIterator<Item = I>) -> Vec<Vec<(usize, PosePair)>>
where
    I: IntoIterator<Item = PosePair>,
{
    let mut groups: Vec<Vec<(usize, PosePair)>> = Vec::new();
    let mut group_of: HashMap<PosePair, usize> = HashMap::new();
    for (b, pairs) in pairs_per_sample.into_iter().enumerate() {
        for pair in pairs {
            let g = *group_of.entry(pair).or_insert_with(|| {
                groups.push(Vec::new());
                groups.len() - 1
            });
            // A plan lists a pair once; a repeat would be the same forward twice.
            if groups[g].last() != Some(&(b, pair)) {
                groups[g].push((b, pair));
            }
        }
    }
    groups
}

/// The pose network's outputs for every (sample, frame pair) of a batch.
struct Joined {
    /// Row of each (sample, pair) in `forward` and `inverse`.
    rows: HashMap<(usize, PosePair), usize>,
    /// `[N, 4, 4]`: T(earlier -> later) of each row.
    forward: Tensor<3>,
    /// `[N, 4, 4]`: its inverse.
    inverse: Tensor<3>,
}

/// Runs the pose network once on every frame pair's group (see [`pair_groups`]) joined along
/// the batch, each group with its own batch statistics; `None` when no plan needs a pair (a
/// batch of stereo-only samples).
///
/// # Shapes
/// -> `[N, 4, 4]` poses, N = the (sample, pair) entries of all groups.
fn joined_forward(
    pose_net: &PoseNet,
    batch: &Batch,
    images: &PoseImages,
    device: &Device,
) -> Result<Option<Joined>> {
    let groups = pair_groups(batch.plans.iter().map(|p| p.pose.pairs()));
    let Some(&(b0, pair0)) = groups.first().and_then(|g| g.first()) else {
        return Ok(None);
    };
    let first = images
        .get(b0, pair0.earlier)
        .ok_or_else(|| TrainError::Config("pose input frame missing".into()))?;
    let (h, w) = (first.height, first.width);
    let n: usize = groups.iter().map(Vec::len).sum();
    let mut rows = HashMap::with_capacity(n);
    let mut data = Vec::with_capacity(n * 6 * h * w);
    for &(b, pair) in groups.iter().flatten() {
        rows.insert((b, pair), rows.len());
        for off in [pair.earlier, pair.later] {
            let im = images.get(b, off).ok_or_else(|| {
                TrainError::Config(format!(
                    "{}: frame {off:+} needed by the pose plan was not loaded",
                    batch.names[b]
                ))
            })?;
            data.extend_from_slice(&im.data);
        }
    }
    let input = Tensor::<4>::from_data(TensorData::new(data, [n, 6, h, w]), device);
    let sizes: Vec<usize> = groups.iter().map(Vec::len).collect();
    let (axisangle, translation) = pose_net.forward_groups(input, &sizes);
    let forward = transformation_from_parameters(axisangle, translation, false)?;
    let inverse = invert_rigid(forward.clone())?;
    Ok(Some(Joined {
        rows,
        forward,
        inverse,
    }))
}

/// Runs the pose network on every frame pair's group in one grouped forward
/// ([`joined_forward`]) and composes each slot's poses.
///
/// # Shapes
/// -> per slot `[B, 4, 4]` reprojection and error-induced poses.
pub fn slot_poses(
    pose_net: &PoseNet,
    batch: &Batch,
    images: &PoseImages,
    device: &Device,
) -> Result<SlotPoses> {
    let joined = joined_forward(pose_net, batch, images, device)?;
    let mut algebra = TensorAlgebra::new(device);
    let num_slots = batch.slots.len();
    let mut reprojection = vec![Vec::with_capacity(batch.plans.len()); num_slots];
    let mut error_induced = vec![Vec::with_capacity(batch.plans.len()); num_slots];
    for (b, plan) in batch.plans.iter().enumerate() {
        for slot in 0..num_slots {
            let (rep, err) = match plan.sources.sources.get(slot) {
                Some(Source::Mono(j)) => {
                    let Some(joined) = &joined else {
                        return Err(TrainError::Config(format!(
                            "{}: source {j:+} has no frame pair in its pose plan",
                            batch.names[b]
                        )));
                    };
                    let sp = plan.pose.source(*j).ok_or_else(|| {
                        TrainError::Config(format!(
                            "{}: no pose plan for source {j:+}",
                            batch.names[b]
                        ))
                    })?;
                    let mut factor = |f: &curriculum::PoseFactor| {
                        let row = joined.rows[&(b, f.pair)];
                        let src = if f.invert {
                            &joined.inverse
                        } else {
                            &joined.forward
                        };
                        src.clone().narrow(0, row, 1)
                    };
                    let rep = execute(&sp.pose, &mut algebra, &mut factor);
                    let err = match &sp.error_induced {
                        Some(p) => execute(p, &mut algebra, &mut factor),
                        None => identity(device),
                    };
                    (rep, err)
                }
                Some(Source::Stereo) => (batch.stereo_t.clone().narrow(0, b, 1), identity(device)),
                None => (identity(device), identity(device)),
            };
            reprojection[slot].push(rep);
            error_induced[slot].push(err);
        }
    }
    Ok(SlotPoses {
        reprojection: reprojection
            .into_iter()
            .map(|v| Tensor::cat(v, 0))
            .collect(),
        error_induced: error_induced
            .into_iter()
            .map(|v| Tensor::cat(v, 0))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(earlier: i32, later: i32) -> PosePair {
        PosePair { earlier, later }
    }

    #[test]
    fn a_monodepth2_batch_runs_one_forward_per_frame_pair() {
        // Three samples of Monodepth2's plan: pairs (-1, 0) and (0, 1) each.
        let md2 = vec![vec![pair(-1, 0), pair(0, 1)]; 3];
        let groups = pair_groups(md2);
        assert_eq!(groups.len(), 2);
        for (j, want) in [pair(-1, 0), pair(0, 1)].into_iter().enumerate() {
            assert_eq!(
                groups[j],
                (0..3).map(|b| (b, want)).collect::<Vec<_>>(),
                "forward {j}: the same pair of every sample, in sample order"
            );
        }
    }

    #[test]
    fn each_forward_holds_one_frame_pair_of_the_samples_that_need_it() {
        // Curriculum batches differ per sample (k = 1 vs an incremental k = 3).
        let groups = pair_groups(vec![
            vec![pair(-1, 0), pair(0, 1)],
            vec![pair(-3, -2), pair(-2, -1), pair(-1, 0), pair(0, 1)],
            vec![pair(0, 1), pair(1, 2)],
        ]);
        assert_eq!(
            groups,
            vec![
                vec![(0, pair(-1, 0)), (1, pair(-1, 0))],
                vec![(0, pair(0, 1)), (1, pair(0, 1)), (2, pair(0, 1))],
                vec![(1, pair(-3, -2))],
                vec![(1, pair(-2, -1))],
                vec![(2, pair(1, 2))],
            ]
        );
        // No forward mixes two different frame pairs.
        for g in &groups {
            assert!(g.iter().all(|e| e.1 == g[0].1), "{g:?}");
        }
    }
}
