//! Structural similarity as a per-pixel dissimilarity (Monodepth2 `SSIM`): reflection padding 1,
//! 3x3 mean filters for `μ`, `σ²` and `σ_xy`, and `clamp((1 − SSIM) / 2, 0, 1)`.

use burn::prelude::*;

use crate::error::{LossError, Result, check_shape};

/// SSIM stabiliser of the means (`kernels::ssim_cpu::C1`, which the flex kernel uses).
pub const SSIM_C1: f64 = kernels::ssim_cpu::C1 as f64;
/// SSIM stabiliser of the variances (`kernels::ssim_cpu::C2`).
pub const SSIM_C2: f64 = kernels::ssim_cpu::C2 as f64;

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

/// The target's half of SSIM, computed once and shared by every reconstruction compared with the
/// same target (Monodepth2 recomputes it per source): the target image and its local mean
/// and variance. The target never needs a gradient, so this also keeps two of the five pooled
/// statistics out of the backward pass.
#[derive(Debug, Clone)]
pub struct SsimTarget {
    /// The target image, `[B, C, H, W]`.
    y: Tensor<4>,
    /// `μ_y`, `[B, C, H, W]`.
    mu_y: Tensor<4>,
    /// `μ_y² + C1`, `[B, C, H, W]`.
    mean_term: Tensor<4>,
    /// `σ_y² + C2`, `[B, C, H, W]`.
    var_term: Tensor<4>,
}

impl SsimTarget {
    /// Pools the target's statistics.
    ///
    /// # Shapes
    /// `y`: `[B, C, H, W]` (`H, W ≥ 2`).
    pub fn new(y: Tensor<4>) -> Result<Self> {
        let [_, _, h, w] = y.dims();
        check_size(h, w)?;
        let y = y.detach();
        // Two pools rather than one over `cat([y, y²])`: a channel slice of the joint result is
        // not contiguous, and the kernels would copy it on every candidate, forward and backward.
        let mu_y = mean_filter3(reflection_pad1(y.clone())); // [B, C, H, W]
        let mu_y2 = mean_filter3(reflection_pad1(y.clone() * y.clone())); // [B, C, H, W]
        let mu_yy = mu_y.clone() * mu_y.clone();
        let var_term = mu_y2 - mu_yy.clone() + SSIM_C2;
        Ok(Self {
            y,
            mean_term: mu_yy + SSIM_C1,
            mu_y,
            var_term,
        })
    }

    /// The target image, `[B, C, H, W]`.
    pub fn image(&self) -> &Tensor<4> {
        &self.y
    }

    /// The target's image, `μ_y`, `μ_y² + C1` and `σ_y² + C2`, each `[B, C, H, W]`, as the
    /// kernels take them.
    pub(crate) fn terms(&self) -> [&Tensor<4>; 4] {
        [&self.y, &self.mu_y, &self.mean_term, &self.var_term]
    }

    /// Per-pixel SSIM dissimilarity of `x` against this target; see [`ssim`].
    ///
    /// # Shapes
    /// `x`: `[B, C, H, W]` (the target's shape) -> `[B, C, H, W]`.
    pub fn dissimilarity(&self, x: Tensor<4>) -> Result<Tensor<4>> {
        let dims = self.y.dims();
        let c = dims[1];
        check_shape(
            "ssim",
            "x",
            &x.dims(),
            &dims.map(Some),
            &format!("{dims:?} (the shape of the target)"),
        )?;
        if let Some(out) =
            kernels::ssim_dissimilarity(&x, &self.y, &self.mu_y, &self.mean_term, &self.var_term)
        {
            return Ok(out);
        }
        // x's three statistics in one pass (one padding, one mean filter).
        let stack = Tensor::cat(
            vec![x.clone(), x.clone() * x.clone(), x * self.y.clone()],
            1,
        ); // [B, 3C, H, W]
        let pooled = mean_filter3(reflection_pad1(stack)); // [B, 3C, H, W]
        let part = |i: usize| pooled.clone().narrow(1, i * c, c);
        let mu_x = part(0);
        let mu_xx = mu_x.clone() * mu_x.clone();
        let mu_xy = mu_x * self.mu_y.clone();
        let sigma_x = part(1) - mu_xx.clone();
        let sigma_xy = part(2) - mu_xy.clone();
        let n = (mu_xy * 2.0 + SSIM_C1) * (sigma_xy * 2.0 + SSIM_C2);
        let d = (mu_xx + self.mean_term.clone()) * (sigma_x + self.var_term.clone());
        let out = ((n / d).neg() + 1.0) / 2.0;
        Ok(out.clamp(0.0, 1.0))
    }
}

fn check_size(h: usize, w: usize) -> Result<()> {
    if h < 2 || w < 2 {
        return Err(LossError::Value {
            op: "ssim",
            arg: "x (height/width)",
            value: h.min(w) as f64,
            reason: "must be at least 2 for the reflection padding",
        });
    }
    Ok(())
}

/// Per-pixel SSIM dissimilarity `clamp((1 − SSIM(x, y)) / 2, 0, 1)` over 3x3 windows; 0 where the
/// images agree. Images are expected in `[0, 1]`. `y` is treated as the target: no gradient flows
/// into it (as in training, where the target is data). To compare many images with one target,
/// build an [`SsimTarget`] once.
///
/// # Shapes
/// `x`: `[B, C, H, W]`, `y`: `[B, C, H, W]` (`H, W ≥ 2`) -> `[B, C, H, W]`.
pub fn ssim(x: Tensor<4>, y: Tensor<4>) -> Result<Tensor<4>> {
    let dims = x.dims();
    check_shape(
        "ssim",
        "y",
        &y.dims(),
        &dims.map(Some),
        &format!("{dims:?} (the shape of `x`)"),
    )?;
    SsimTarget::new(y)?.dissimilarity(x)
}
