//! Edge-aware smoothness of the disparity (`L_s` of the paper's final loss, §3.5; Monodepth2 `get_smooth_loss`), applied to
//! mean-normalised disparity `d / mean(d)` as the Monodepth2 trainer does, so the term cannot be
//! lowered by shrinking the depth scale.

use burn::prelude::*;

use crate::error::{Result, check_shape};

/// Added to the mean disparity before normalising by it (Monodepth2's `1e-7`).
pub const MEAN_DISP_EPS: f64 = 1e-7;

/// Weight of the smoothness term at scale 0 (`--disparity_smoothness 1e-3`); the trainer uses
/// `DISPARITY_SMOOTHNESS / 2^scale` at scale `s`.
pub const DISPARITY_SMOOTHNESS: f64 = 1e-3;

fn check(op: &'static str, disp: &Tensor<4>, image: &Tensor<4>) -> Result<()> {
    let [b, _, h, w] = image.dims();
    check_shape(
        op,
        "disp",
        &disp.dims(),
        &[Some(b), Some(1), Some(h), Some(w)],
        &format!("[{b}, 1, {h}, {w}] (batch and size of `image`)"),
    )
}

/// Monodepth2 `get_smooth_loss` on the disparity as given:
/// `mean |∂x d|·exp(−mean_c |∂x I|) + mean |∂y d|·exp(−mean_c |∂y I|)`.
///
/// # Shapes
/// `disp`: `[B, 1, H, W]`, `image`: `[B, C, H, W]` -> `[1]`.
pub fn edge_aware_smoothness(disp: Tensor<4>, image: Tensor<4>) -> Result<Tensor<1>> {
    check("edge_aware_smoothness", &disp, &image)?;
    let [_, _, h, w] = image.dims();
    let dx = |t: Tensor<4>| (t.clone().narrow(3, 0, w - 1) - t.narrow(3, 1, w - 1)).abs();
    let dy = |t: Tensor<4>| (t.clone().narrow(2, 0, h - 1) - t.narrow(2, 1, h - 1)).abs();
    let grad_disp_x = dx(disp.clone()); // [B, 1, H, W-1]
    let grad_disp_y = dy(disp); // [B, 1, H-1, W]
    let grad_img_x = dx(image.clone()).mean_dim(1); // [B, 1, H, W-1]
    let grad_img_y = dy(image).mean_dim(1); // [B, 1, H-1, W]
    let sx = (grad_disp_x * grad_img_x.neg().exp()).mean();
    let sy = (grad_disp_y * grad_img_y.neg().exp()).mean();
    Ok(sx + sy)
}

/// The smoothness term of the loss: [`edge_aware_smoothness`] of `disp / (mean_{H,W} disp + 1e-7)`
/// (per sample). Multiply by [`DISPARITY_SMOOTHNESS`]` / 2^scale` in the total loss.
///
/// # Shapes
/// `disp`: `[B, 1, H, W]` (the decoder's disparity at this scale), `image`: `[B, C, H, W]`
/// (the target image at the same scale) -> `[1]`.
pub fn smooth_loss(disp: Tensor<4>, image: Tensor<4>) -> Result<Tensor<1>> {
    check("smooth_loss", &disp, &image)?;
    let mean = disp.clone().mean_dim(2).mean_dim(3); // [B, 1, 1, 1]
    edge_aware_smoothness(disp / (mean + MEAN_DISP_EPS), image)
}
