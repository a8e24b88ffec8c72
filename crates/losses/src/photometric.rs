//! Photometric reconstruction error (paper Eq. 2, Monodepth2 `compute_reprojection_loss`):
//! `pe(I_a, I_b) = α/2·(1 − SSIM) + (1 − α)·|I_a − I_b|₁` with `α = 0.85`, averaged over channels.

use burn::prelude::*;

use crate::error::{Result, check_shape};
use crate::ssim::SsimTarget;

/// Weight `α` of the SSIM term (the L1 term gets `1 − α`).
pub const SSIM_WEIGHT: f64 = 0.85;

/// A target image prepared for many photometric comparisons: its SSIM statistics are pooled once
/// (see [`SsimTarget`]), which is what the per-pixel minimum over up to 18 candidates needs.
#[derive(Debug, Clone)]
pub struct PhotometricTarget {
    ssim: SsimTarget,
}

impl PhotometricTarget {
    /// Prepares `target`.
    ///
    /// # Shapes
    /// `target`: `[B, C, H, W]` (`H, W ≥ 2`).
    pub fn new(target: Tensor<4>) -> Result<Self> {
        Ok(Self {
            ssim: SsimTarget::new(target)?,
        })
    }

    /// `pe(pred, target)`; see [`photometric_error`].
    ///
    /// # Shapes
    /// `pred`: `[B, C, H, W]` (the target's shape) -> `[B, 1, H, W]`.
    pub fn error(&self, pred: Tensor<4>) -> Result<Tensor<4>> {
        // One kernel pass each way on flex instead of the ops below and their backward (`None`
        // elsewhere, and for a `pred` of another shape, which the path below reports).
        let [y, mu_y, mean_term, var_term] = self.ssim.terms();
        let alpha = SSIM_WEIGHT as f32;
        if let Some(pe) = kernels::photometric_error(&pred, y, mu_y, mean_term, var_term, alpha) {
            return Ok(pe);
        }
        let s = self.ssim.dissimilarity(pred.clone())?.mean_dim(1); // [B, 1, H, W]
        let l1 = (pred - self.ssim.image().clone()).abs().mean_dim(1); // [B, 1, H, W]
        Ok(s * SSIM_WEIGHT + l1 * (1.0 - SSIM_WEIGHT))
    }
}

/// Per-pixel photometric error between a reconstruction and the target:
/// `0.85 · mean_c ssim(pred, target) + 0.15 · mean_c |pred − target|`, where [`ssim`](crate::ssim())
/// already returns `(1 − SSIM) / 2`. The target gets no gradient. Comparing several
/// reconstructions with one target is cheaper through [`PhotometricTarget`].
///
/// # Shapes
/// `pred`: `[B, C, H, W]`, `target`: `[B, C, H, W]` -> `[B, 1, H, W]`.
pub fn photometric_error(pred: Tensor<4>, target: Tensor<4>) -> Result<Tensor<4>> {
    let dims = pred.dims();
    check_shape(
        "photometric_error",
        "target",
        &target.dims(),
        &dims.map(Some),
        &format!("{dims:?} (the shape of `pred`)"),
    )?;
    PhotometricTarget::new(target)?.error(pred)
}
