//! Projection of camera-frame points into a camera with intrinsics `K` at pose `T` (Monodepth2
//! `Project3D`), returning sampling coordinates normalised to `[-1, 1]` for
//! [`sample_bilinear_border`](crate::warp::sample_bilinear_border).

use burn::prelude::*;

use crate::error::{LossError, Result, check_shape};
use crate::geometry::check_mat4;

/// Added to the depth `z` before the perspective division (Monodepth2's `eps = 1e-7`).
pub const PROJECTION_EPS: f64 = 1e-7;

/// Projects `H·W` points into a `height x width` image.
#[derive(Clone, Copy, Debug)]
pub struct Project3D {
    height: usize,
    width: usize,
}

impl Project3D {
    /// A projector for `height x width` images (both at least 2, for the normalisation).
    pub fn new(height: usize, width: usize) -> Result<Self> {
        if height < 2 || width < 2 {
            return Err(LossError::Value {
                op: "Project3D::new",
                arg: "height/width",
                value: height.min(width) as f64,
                reason: "must be at least 2 (coordinates are divided by size - 1)",
            });
        }
        Ok(Self { height, width })
    }

    /// `P = (K·T)[:3]`, `uv = P·X / (z + 1e-7)`, then `u / (W − 1)`, `v / (H − 1)` mapped to
    /// `[-1, 1]`: corner-aligned normalisation, matching grid sampling with
    /// `align_corners = true`.
    ///
    /// # Shapes
    /// `points`: `[B, 4, H·W]`, `k`: `[B, 4, 4]`, `t`: `[B, 4, 4]` -> grid `[B, H, W, 2]` (x, y).
    pub fn forward(&self, points: Tensor<3>, k: Tensor<3>, t: Tensor<3>) -> Result<Tensor<4>> {
        let op = "Project3D::forward";
        let (h, w) = (self.height, self.width);
        let n = h * w;
        let dims = points.dims();
        check_shape(
            op,
            "points",
            &dims,
            &[None, Some(4), Some(n)],
            &format!("[B, 4, {n}]"),
        )?;
        let b = dims[0];
        let batch = format!("[{b}, 4, 4]");
        check_shape(op, "k", &[check_mat4(op, "k", &k)?], &[Some(b)], &batch)?;
        check_shape(op, "t", &[check_mat4(op, "t", &t)?], &[Some(b)], &batch)?;
        let p = k.matmul(t).slice([0..b, 0..3, 0..4]); // [B, 3, 4]
        let cam = p.matmul(points); // [B, 3, N]
        let z = cam.clone().narrow(1, 2, 1) + PROJECTION_EPS; // [B, 1, N]
        let uv = cam.narrow(1, 0, 2) / z; // [B, 2, N]
        // (u / (W - 1) - 0.5) * 2 and the same for v.
        let scale = Tensor::<3>::from_data(
            TensorData::new(
                vec![2.0 / (w as f32 - 1.0), 2.0 / (h as f32 - 1.0)],
                [1, 2, 1],
            ),
            &uv.device(),
        );
        let grid = uv * scale - 1.0; // [B, 2, N]
        Ok(grid.reshape([b, 2, h, w]).permute([0, 2, 3, 1]))
    }
}
