//! Structural similarity as a per-pixel dissimilarity (Monodepth2 `SSIM`): reflection padding 1,
//! 3x3 mean filters for `μ`, `σ²` and `σ_xy`, and `clamp((1 − SSIM) / 2, 0, 1)`.

use burn::prelude::*;

use crate::error::{LossError, Result, check_shape};

/// SSIM stabiliser of the means, `(0.01 · L)²` with dynamic range `L = 1`.
pub const SSIM_C1: f64 = 0.01 * 0.01;
/// SSIM stabiliser of the variances, `(0.03 · L)²` with `L = 1`.
pub const SSIM_C2: f64 = 0.03 * 0.03;

/// Reflection padding by one pixel on both spatial sides (`nn.ReflectionPad2d(1)`), built from
/// slices and concatenation: on flex this is 2-4x faster than `pad(.., PadMode::Reflect)`,
/// backward included.
///
/// # Shapes
/// `[B, C, H, W]` -> `[B, C, H + 2, W + 2]`.
fn reflection_pad1(x: Tensor<4>) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    let x = Tensor::cat(
        vec![x.clone().narrow(3, 1, 1), x.clone(), x.narrow(3, w - 2, 1)],
        3,
    );
    Tensor::cat(
        vec![x.clone().narrow(2, 1, 1), x.clone(), x.narrow(2, h - 2, 1)],
        2,
    )
}

/// 3x3 mean filter without padding (`nn.AvgPool2d(3, 1)`), as two separable 3-tap sums of
/// shifted slices; on flex about 5x faster than `avg_pool2d`, backward included.
///
/// # Shapes
/// `[B, C, H + 2, W + 2]` -> `[B, C, H, W]`.
fn mean_filter3(p: Tensor<4>) -> Tensor<4> {
    let [_, _, hp, wp] = p.dims();
    let (h, w) = (hp - 2, wp - 2);
    let rows = p.clone().narrow(3, 0, w) + p.clone().narrow(3, 1, w) + p.narrow(3, 2, w);
    (rows.clone().narrow(2, 0, h) + rows.clone().narrow(2, 1, h) + rows.narrow(2, 2, h)) / 9.0
}

/// Per-pixel SSIM dissimilarity `clamp((1 − SSIM(x, y)) / 2, 0, 1)` over 3x3 windows; 0 where the
/// images agree. Images are expected in `[0, 1]`.
///
/// The five local statistics are pooled in one pass (one padding, one mean filter).
///
/// # Shapes
/// `x`: `[B, C, H, W]`, `y`: `[B, C, H, W]` (`H, W ≥ 2`) -> `[B, C, H, W]`.
pub fn ssim(x: Tensor<4>, y: Tensor<4>) -> Result<Tensor<4>> {
    let op = "ssim";
    let dims = x.dims();
    let [b, c, h, w] = dims;
    check_shape(
        op,
        "y",
        &y.dims(),
        &dims.map(Some),
        &format!("{dims:?} (the shape of `x`)"),
    )?;
    if h < 2 || w < 2 {
        return Err(LossError::Value {
            op,
            arg: "x (height/width)",
            value: h.min(w) as f64,
            reason: "must be at least 2 for the reflection padding",
        });
    }
    let stack = Tensor::cat(
        vec![
            x.clone(),
            y.clone(),
            x.clone() * x.clone(),
            y.clone() * y.clone(),
            x * y,
        ],
        1,
    ); // [B, 5C, H, W]
    let pooled = mean_filter3(reflection_pad1(stack)); // [B, 5C, H, W]
    let part = |i: usize| pooled.clone().narrow(1, i * c, c);
    let (mu_x, mu_y) = (part(0), part(1));
    let mu_xx = mu_x.clone() * mu_x.clone();
    let mu_yy = mu_y.clone() * mu_y.clone();
    let mu_xy = mu_x * mu_y;
    let sigma_x = part(2) - mu_xx.clone();
    let sigma_y = part(3) - mu_yy.clone();
    let sigma_xy = part(4) - mu_xy.clone();
    let n = (mu_xy * 2.0 + SSIM_C1) * (sigma_xy * 2.0 + SSIM_C2);
    let d = (mu_xx + mu_yy + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2);
    let out = ((n / d).neg() + 1.0) / 2.0;
    debug_assert_eq!(out.dims(), [b, c, h, w]);
    Ok(out.clamp(0.0, 1.0))
}
