//! Photometric reconstruction error (paper Eq. 3, Monodepth2 `compute_reprojection_loss`):
//! `pe(I_a, I_b) = α/2·(1 − SSIM) + (1 − α)·|I_a − I_b|₁` with `α = 0.85`, averaged over channels.

use burn::prelude::*;

use crate::error::{Result, check_shape};
use crate::ssim::ssim;

/// Weight `α` of the SSIM term (the L1 term gets `1 − α`).
pub const SSIM_WEIGHT: f64 = 0.85;

/// Per-pixel photometric error between a reconstruction and the target:
/// `0.85 · mean_c ssim(pred, target) + 0.15 · mean_c |pred − target|`, where [`ssim`] already
/// returns `(1 − SSIM) / 2`.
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
    let l1 = (pred.clone() - target.clone()).abs().mean_dim(1); // [B, 1, H, W]
    let s = ssim(pred, target)?.mean_dim(1); // [B, 1, H, W]
    Ok(s * SSIM_WEIGHT + l1 * (1.0 - SSIM_WEIGHT))
}
