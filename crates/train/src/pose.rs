//! Poses of every (sample, slot): the pose network runs once on all pairs the batch's plans need
//! (one forward over `[N, 6, H, W]`), then each sample's [`curriculum::PoseProgram`]s compose them
//! (direct, incremental in both directions, partial, error-induced) with `[1, 4, 4]` tensors.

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

/// Runs the pose network on every pair the batch needs and composes each slot's poses.
///
/// # Shapes
/// -> per slot `[B, 4, 4]` reprojection and error-induced poses.
pub fn slot_poses(
    pose_net: &PoseNet,
    batch: &Batch,
    images: &PoseImages,
    device: &Device,
) -> Result<SlotPoses> {
    // Every (sample, pair) the plans read, in a fixed order.
    let mut entries: Vec<(usize, PosePair)> = Vec::new();
    for (b, plan) in batch.plans.iter().enumerate() {
        for pair in plan.pose.pairs() {
            entries.push((b, pair));
        }
    }
    let index: HashMap<(usize, PosePair), usize> =
        entries.iter().enumerate().map(|(i, e)| (*e, i)).collect();

    let (forward, inverse) = if entries.is_empty() {
        (None, None)
    } else {
        let first = images
            .get(entries[0].0, entries[0].1.earlier)
            .ok_or_else(|| TrainError::Config("pose input frame missing".into()))?;
        let (h, w) = (first.height, first.width);
        let mut data = Vec::with_capacity(entries.len() * 6 * h * w);
        for (b, pair) in &entries {
            for off in [pair.earlier, pair.later] {
                let im = images.get(*b, off).ok_or_else(|| {
                    TrainError::Config(format!(
                        "{}: frame {off:+} needed by the pose plan was not loaded",
                        batch.names[*b]
                    ))
                })?;
                data.extend_from_slice(&im.data);
            }
        }
        let input = Tensor::<4>::from_data(TensorData::new(data, [entries.len(), 6, h, w]), device);
        let (axisangle, translation) = pose_net.forward(input);
        let m = transformation_from_parameters(axisangle, translation, false)?;
        let inv = invert_rigid(m.clone())?;
        (Some(m), Some(inv))
    };

    let mut algebra = TensorAlgebra::new(device);
    let num_slots = batch.slots.len();
    let mut reprojection = vec![Vec::with_capacity(batch.plans.len()); num_slots];
    let mut error_induced = vec![Vec::with_capacity(batch.plans.len()); num_slots];
    for (b, plan) in batch.plans.iter().enumerate() {
        for slot in 0..num_slots {
            let (rep, err) = match plan.sources.sources.get(slot) {
                Some(Source::Mono(j)) => {
                    let sp = plan.pose.source(*j).ok_or_else(|| {
                        TrainError::Config(format!(
                            "{}: no pose plan for source {j:+}",
                            batch.names[b]
                        ))
                    })?;
                    let mut factor = |f: &curriculum::PoseFactor| {
                        let i = index[&(b, f.pair)];
                        let src = if f.invert {
                            inverse.as_ref()
                        } else {
                            forward.as_ref()
                        };
                        src.expect("pairs exist when a plan reads them")
                            .clone()
                            .narrow(0, i, 1)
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
