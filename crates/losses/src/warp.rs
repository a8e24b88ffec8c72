//! Inverse warping (view synthesis): sample a source image at the projections of the target
//! pixels, `I_{s→t}(p) = I_s⟨π(K T D(p) K⁻¹ p)⟩` (paper Eq. 1, Monodepth2 `generate_images_pred`).
//!
//! Sampling is bilinear with border padding and `align_corners = true`, the convention that
//! matches [`Project3D`]'s corner-aligned normalisation (docs/decisions.md D7; BaseBoostDepth passes
//! `align_corners=True` where Monodepth2 left torch's default).

use burn::prelude::*;

use crate::backproject::BackprojectDepth;
use crate::error::{Result, check_shape};
use crate::project::Project3D;

/// Bilinear grid sampling with border padding and corner-aligned coordinates
/// (`F.grid_sample(x, grid, "bilinear", "border", align_corners=True)`). Differentiable with
/// respect to both `source` and `grid` on every backend.
///
/// # Shapes
/// `source`: `[B, C, Hs, Ws]`, `grid`: `[B, H, W, 2]` (x, y in `[-1, 1]`) -> `[B, C, H, W]`.
pub fn sample_bilinear_border(source: Tensor<4>, grid: Tensor<4>) -> Result<Tensor<4>> {
    let op = "sample_bilinear_border";
    let b = source.dims()[0];
    check_shape(
        op,
        "grid",
        &grid.dims(),
        &[Some(b), None, None, Some(2)],
        "[B, H, W, 2]",
    )?;
    Ok(kernels::grid_sample_border(source, grid))
}

/// Back-projection and projection for one image size, reusable across sources and steps (the
/// pixel grid is built once).
#[derive(Clone, Debug)]
pub struct InverseWarp {
    backproject: BackprojectDepth,
    project: Project3D,
}

impl InverseWarp {
    /// A warper for `height x width` images on `device`.
    pub fn new(height: usize, width: usize, device: &Device) -> Result<Self> {
        Ok(Self {
            backproject: BackprojectDepth::new(height, width, device)?,
            project: Project3D::new(height, width)?,
        })
    }

    /// Back-projects the target depth once; reuse the points for every source.
    ///
    /// # Shapes
    /// `depth`: `[B, 1, H, W]`, `inv_k`: `[B, 4, 4]` -> `[B, 4, H·W]`.
    pub fn points(&self, depth: Tensor<4>, inv_k: Tensor<3>) -> Result<Tensor<3>> {
        self.backproject.forward(depth, inv_k)
    }

    /// Sampling grid of target pixels in the source view.
    ///
    /// # Shapes
    /// `points`: `[B, 4, H·W]`, `t`: `[B, 4, 4]` (target camera → source camera), `k`: `[B, 4, 4]`
    /// -> `[B, H, W, 2]`.
    pub fn grid(&self, points: Tensor<3>, t: Tensor<3>, k: Tensor<3>) -> Result<Tensor<4>> {
        self.project.forward(points, k, t)
    }

    /// Synthesises the target view from `source` using back-projected target `points`.
    ///
    /// # Shapes
    /// `source`: `[B, C, H, W]`, `points`: `[B, 4, H·W]`, `t`, `k`: `[B, 4, 4]` -> `[B, C, H, W]`.
    pub fn warp_points(
        &self,
        source: Tensor<4>,
        points: Tensor<3>,
        t: Tensor<3>,
        k: Tensor<3>,
    ) -> Result<Tensor<4>> {
        let (h, w) = self.backproject.size();
        let dims = source.dims();
        check_shape(
            "InverseWarp::warp_points",
            "source",
            &dims,
            &[Some(points.dims()[0]), None, Some(h), Some(w)],
            &format!("[B, C, {h}, {w}]"),
        )?;
        let grid = self.grid(points, t, k)?;
        sample_bilinear_border(source, grid)
    }

    /// [`inverse_warp`] with this warper's cached pixel grid.
    ///
    /// # Shapes
    /// `source`: `[B, C, H, W]`, `depth`: `[B, 1, H, W]`, `t`, `k`, `inv_k`: `[B, 4, 4]`
    /// -> `[B, C, H, W]`.
    pub fn warp(
        &self,
        source: Tensor<4>,
        depth: Tensor<4>,
        t: Tensor<3>,
        k: Tensor<3>,
        inv_k: Tensor<3>,
    ) -> Result<Tensor<4>> {
        let points = self.points(depth, inv_k)?;
        self.warp_points(source, points, t, k)
    }
}

/// Synthesises the target view from a source image: back-project the target `depth` with
/// `inv_k`, move the points by `t` (target camera → source camera, as the pose network's
/// [`transformation_from_parameters`](crate::geometry::transformation_from_parameters)), project
/// with `k` and sample `source` bilinearly (border padding, `align_corners = true`).
///
/// Builds the pixel grid on every call; use [`InverseWarp`] to reuse it.
///
/// # Shapes
/// `source`: `[B, C, H, W]`, `depth`: `[B, 1, H, W]`, `t`, `k`, `inv_k`: `[B, 4, 4]`
/// -> `[B, C, H, W]`.
pub fn inverse_warp(
    source: Tensor<4>,
    depth: Tensor<4>,
    t: Tensor<3>,
    k: Tensor<3>,
    inv_k: Tensor<3>,
) -> Result<Tensor<4>> {
    let [_, _, h, w] = depth.dims();
    InverseWarp::new(h, w, &depth.device())?.warp(source, depth, t, k, inv_k)
}
