//! The training loss of one batch (paper Eq. 9 and the final loss of §3.5): per active scale, depth from
//! the disparity upsampled to full size, every candidate of every sample (reprojections,
//! error-induced reprojections, identity terms) into one per-pixel minimum with a validity mask,
//! plus edge-aware smoothness `λ / 2^s`; averaged over the active scales (docs/decisions.md D5).

use burn::prelude::*;
use curriculum::{CandidateKind, IdentityNoise};
use losses::{
    CandidateStack, InverseWarp, NoiseSource, PhotometricTarget, smooth_loss, upsample_bilinear,
};

use crate::batch::Batch;
use crate::error::Result;
use crate::pose::SlotPoses;

/// Loss settings of a step.
#[derive(Debug, Clone)]
pub struct LossSettings {
    /// Active scales.
    pub scales: Vec<usize>,
    /// Smoothness weight λ.
    pub smoothness: f64,
    /// Depth range of `disp_to_depth`.
    pub min_depth: f32,
    /// See `min_depth`.
    pub max_depth: f32,
    /// Identity-noise sharing.
    pub identity_noise: IdentityNoise,
    /// Seed of this step's identity noise.
    pub noise_seed: u64,
}

/// What a step's loss reports besides the scalar.
#[derive(Debug, Clone)]
pub struct LossOutput {
    /// The total loss, `[1]`.
    pub total: Tensor<1>,
    /// Loss per active scale (photometric + smoothness), `[1]` each.
    pub per_scale: Vec<Tensor<1>>,
    /// Photometric term per active scale (the mean per-pixel minimum), `[1]` each.
    pub photometric: Vec<Tensor<1>>,
    /// Smoothness term per active scale, weighted (`λ / 2^s` times the edge-aware mean), `[1]`
    /// each.
    pub smoothness: Vec<Tensor<1>>,
    /// Share of pixels at scale 0 won by an identity term (auto-masked), `[1]`.
    pub automask_share: Tensor<1>,
}

fn planned(batch: &Batch, kind: CandidateKind, slot: usize) -> Vec<bool> {
    batch
        .plans
        .iter()
        .zip(&batch.valid[slot])
        .map(|(p, &ok)| {
            ok && p
                .sources
                .candidates
                .iter()
                .any(|c| c.kind == kind && c.slot == slot)
        })
        .collect()
}

/// The candidates of one scale: the identity terms first, as Monodepth2 concatenates them
/// (ties go to the identity), then per slot its reprojection and error-induced reprojection,
/// each where planned.
///
/// # Shapes
/// `points`: `[B, 4, H·W]`, the target pixels back-projected by `warper`; each candidate is
/// `[B, 1, H, W]`.
fn candidates(
    batch: &Batch,
    poses: &SlotPoses,
    warper: &InverseWarp,
    target: &PhotometricTarget,
    identity: &[(Tensor<4>, Vec<bool>)],
    points: Tensor<3>,
    settings: &LossSettings,
) -> Result<CandidateStack> {
    let mut stack = CandidateStack::new();
    for (slot, (pe, valid)) in identity.iter().enumerate() {
        if valid.iter().any(|&v| v) {
            let noise_map = settings.identity_noise.map_of(slot);
            stack.push_identity(noise_map, pe.clone(), valid)?;
        }
    }
    for slot in 0..batch.slots.len() {
        for (kind, pose) in [
            (CandidateKind::Reprojection, &poses.reprojection[slot]),
            (CandidateKind::ErrorInduced, &poses.error_induced[slot]),
        ] {
            let valid = planned(batch, kind, slot);
            if valid.iter().any(|&v| v) {
                let warped = warper.warp_points(
                    batch.slots[slot].clone(),
                    points.clone(),
                    pose.clone(),
                    batch.k.clone(),
                )?;
                stack.push(target.error(warped)?, &valid)?;
            }
        }
    }
    Ok(stack)
}

/// Computes the loss from the depth network's disparities.
///
/// # Shapes
/// `disps`: `[B, 1, H / 2^s, W / 2^s]` for s = 0..3 -> a scalar `[1]`.
pub fn batch_loss(
    disps: &[Tensor<4>],
    batch: &Batch,
    poses: &SlotPoses,
    warper: &InverseWarp,
    settings: &LossSettings,
) -> Result<LossOutput> {
    let [_, _, h, w] = batch.target[0].dims();
    // The target's SSIM statistics are pooled once for every candidate of every scale.
    let target = PhotometricTarget::new(batch.target[0].clone())?;
    // Identity terms do not depend on depth: one map per slot, shared by all scales.
    let identity: Vec<(Tensor<4>, Vec<bool>)> = (0..batch.slots.len())
        .map(|slot| {
            let pe = target.error(batch.slots[slot].clone())?;
            Ok((pe, planned(batch, CandidateKind::Identity, slot)))
        })
        .collect::<Result<_>>()?;

    let mut per_scale = Vec::with_capacity(settings.scales.len());
    let (mut photometric_terms, mut smoothness_terms) = (Vec::new(), Vec::new());
    let mut automask_share = None;
    for &s in &settings.scales {
        let disp = disps[s].clone();
        let full = if s == 0 {
            disp.clone()
        } else {
            upsample_bilinear(disp.clone(), [h, w])?
        };
        let (_, depth) = model::disp_to_depth(full, settings.min_depth, settings.max_depth);
        let points = warper.points(depth, batch.inv_k.clone())?;

        let stack = candidates(batch, poses, warper, &target, &identity, points, settings)?;
        let noise = NoiseSource::Seeded {
            seed: settings.noise_seed.wrapping_mul(31).wrapping_add(s as u64),
        };
        let min = stack.minimum(&noise)?;
        if s == settings.scales[0] {
            automask_share = Some(min.identity_won().float().mean());
        }
        let photometric = min.min.mean();
        let smooth = smooth_loss(disp, batch.target[s].clone())?
            * (settings.smoothness / f64::from(1u32 << s)) as f32;
        photometric_terms.push(photometric.clone());
        smoothness_terms.push(smooth.clone());
        per_scale.push(photometric + smooth);
    }
    let n = per_scale.len() as f32;
    let total = per_scale
        .iter()
        .cloned()
        .reduce(|a, b| a + b)
        .expect("at least one scale")
        / n;
    Ok(LossOutput {
        total,
        per_scale,
        photometric: photometric_terms,
        smoothness: smoothness_terms,
        automask_share: automask_share.expect("at least one scale"),
    })
}
