//! Collation: a batch of samples whose source sets differ per sample becomes dense tensors with
//! a validity mask (never per-sample sub-batches).
//!
//! Sources are addressed by *slot*: slot `i` of sample `b` is `plans[b].sources.sources[i]`.
//! Slot images are stacked over the batch; a sample without slot `i` gets its target image there
//! and `valid[i][b] = false`, so its candidates never win the per-pixel minimum.

use std::collections::HashMap;

use burn::prelude::*;
use burn::tensor::TensorData;
use curriculum::{SamplePlan, Source};
use data::{FrameId, Image, Sample};

use crate::error::{Result, TrainError};

/// One training batch on the device.
#[derive(Debug, Clone)]
pub struct Batch {
    /// Target images for the loss, `[B, 3, H, W]` per scale (scale 0 = full size).
    pub target: Vec<Tensor<4>>,
    /// Augmented target at scale 0 (depth-network input), `[B, 3, H, W]`.
    pub target_aug: Tensor<4>,
    /// Source images per slot, `[B, 3, H, W]` (not augmented).
    pub slots: Vec<Tensor<4>>,
    /// `valid[slot][b]`: whether sample `b` has a source in `slot`.
    pub valid: Vec<Vec<bool>>,
    /// Intrinsics at scale 0, `[B, 4, 4]`.
    pub k: Tensor<3>,
    /// Inverse intrinsics at scale 0, `[B, 4, 4]`.
    pub inv_k: Tensor<3>,
    /// Stereo transform per sample, `[B, 4, 4]`.
    pub stereo_t: Tensor<3>,
    /// The per-sample plans, in batch order.
    pub plans: Vec<SamplePlan>,
    /// `folder frame side` of each sample (for error messages).
    pub names: Vec<String>,
}

/// Host-side images keyed by frame, for the pose network's inputs.
#[derive(Debug, Clone, Default)]
pub struct PoseImages {
    frames: Vec<HashMap<i32, Image>>,
}

impl PoseImages {
    /// The augmented frame `offset` of sample `b`.
    pub fn get(&self, b: usize, offset: i32) -> Option<&Image> {
        self.frames.get(b).and_then(|m| m.get(&offset))
    }
}

fn stack(images: &[&Image], device: &Device) -> Tensor<4> {
    let (h, w) = (images[0].height, images[0].width);
    let mut data = Vec::with_capacity(images.len() * 3 * h * w);
    for im in images {
        data.extend_from_slice(&im.data);
    }
    Tensor::from_data(TensorData::new(data, [images.len(), 3, h, w]), device)
}

fn mat_batch(mats: &[[[f32; 4]; 4]], device: &Device) -> Tensor<3> {
    let data: Vec<f32> = mats
        .iter()
        .flat_map(|m| m.iter().flatten().copied())
        .collect();
    Tensor::from_data(TensorData::new(data, [mats.len(), 4, 4]), device)
}

fn frame<'a>(sample: &'a Sample, id: FrameId, name: &str) -> Result<&'a data::SampleFrame> {
    sample.frame(id).ok_or_else(|| {
        TrainError::Config(format!("{name}: the loader did not provide frame {id:?}"))
    })
}

/// The source images of every slot, `[B, 3, H, W]` each, and per slot which samples have a
/// source there: a sample with fewer sources repeats its target in the rest (masked out).
fn source_slots(
    samples: &[Sample],
    plans: &[SamplePlan],
    targets: &[&data::SampleFrame],
    names: &[String],
    device: &Device,
) -> Result<(Vec<Tensor<4>>, Vec<Vec<bool>>)> {
    let num_slots = plans
        .iter()
        .map(|p| p.sources.sources.len())
        .max()
        .unwrap_or(0);
    let mut slots = Vec::with_capacity(num_slots);
    let mut valid = Vec::with_capacity(num_slots);
    for slot in 0..num_slots {
        let mut imgs = Vec::with_capacity(samples.len());
        let mut ok = Vec::with_capacity(samples.len());
        for (b, (sample, plan)) in samples.iter().zip(plans).enumerate() {
            match plan.sources.sources.get(slot) {
                Some(src) => {
                    let id = match src {
                        Source::Mono(j) => FrameId::Offset(*j),
                        Source::Stereo => FrameId::Stereo,
                    };
                    imgs.push(&frame(sample, id, &names[b])?.color[0]);
                    ok.push(true);
                }
                None => {
                    imgs.push(&targets[b].color[0]);
                    ok.push(false);
                }
            }
        }
        slots.push(stack(&imgs, device));
        valid.push(ok);
    }

    Ok((slots, valid))
}

/// Stacks `samples` (with their `plans`) into a [`Batch`] on `device`, and keeps the augmented
/// frames on the host for the pose network.
pub fn collate(
    samples: &[Sample],
    plans: Vec<SamplePlan>,
    num_scales: usize,
    device: &Device,
) -> Result<(Batch, PoseImages)> {
    let names: Vec<String> = samples.iter().map(|s| s.line.to_string()).collect();
    let targets: Vec<&data::SampleFrame> = samples
        .iter()
        .zip(&names)
        .map(|(s, n)| frame(s, FrameId::Offset(0), n))
        .collect::<Result<_>>()?;
    let target = (0..num_scales)
        .map(|s| {
            stack(
                &targets.iter().map(|f| &f.color[s]).collect::<Vec<_>>(),
                device,
            )
        })
        .collect();
    let target_aug = stack(
        &targets.iter().map(|f| &f.color_aug[0]).collect::<Vec<_>>(),
        device,
    );

    let (slots, valid) = source_slots(samples, &plans, &targets, &names, device)?;

    let k = mat_batch(
        &samples
            .iter()
            .map(|s| s.intrinsics[0].k)
            .collect::<Vec<_>>(),
        device,
    );
    let inv_k = mat_batch(
        &samples
            .iter()
            .map(|s| s.intrinsics[0].inv_k)
            .collect::<Vec<_>>(),
        device,
    );
    let stereo_t = mat_batch(
        &samples.iter().map(|s| s.stereo_t).collect::<Vec<_>>(),
        device,
    );

    let frames = samples
        .iter()
        .map(|s| {
            s.frames
                .iter()
                .filter_map(|f| match f.id {
                    FrameId::Offset(j) => Some((j, f.color_aug[0].clone())),
                    FrameId::Stereo => None,
                })
                .collect()
        })
        .collect();

    Ok((
        Batch {
            target,
            target_aug,
            slots,
            valid,
            k,
            inv_k,
            stereo_t,
            plans,
            names,
        },
        PoseImages { frames },
    ))
}
