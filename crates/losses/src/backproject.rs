//! Back-projection of a depth map into a camera-frame point cloud (Monodepth2
//! `BackprojectDepth`): `X = depth · K⁻¹ [u, v, 1]ᵀ`, in homogeneous coordinates.

use burn::prelude::*;

use crate::error::{LossError, Result, check_shape};
use crate::geometry::check_mat4;

/// Back-projects every pixel of a `height x width` depth map.
///
/// The pixel grid is in x-y order (`u` = column, `v` = row, integer pixel coordinates), flattened
/// row-major, exactly as Monodepth2's `meshgrid(range(W), range(H), indexing="xy")`.
#[derive(Clone, Debug)]
pub struct BackprojectDepth {
    height: usize,
    width: usize,
    /// `[1, 3, H·W]`: rows `u`, `v`, `1`.
    pix_coords: Tensor<3>,
}

impl BackprojectDepth {
    /// Builds the pixel grid for `height x width` maps on `device`.
    pub fn new(height: usize, width: usize, device: &Device) -> Result<Self> {
        if height == 0 || width == 0 {
            return Err(LossError::Empty {
                op: "BackprojectDepth::new",
                what: "the image size",
            });
        }
        let n = height * width;
        let mut grid = Vec::with_capacity(3 * n);
        grid.extend((0..n).map(|i| (i % width) as f32));
        grid.extend((0..n).map(|i| (i / width) as f32));
        grid.extend(std::iter::repeat_n(1f32, n));
        let pix_coords = Tensor::from_data(TensorData::new(grid, [1, 3, n]), device);
        Ok(Self {
            height,
            width,
            pix_coords,
        })
    }

    /// Map size `(height, width)` this grid was built for.
    pub fn size(&self) -> (usize, usize) {
        (self.height, self.width)
    }

    /// Back-projects `depth` with the inverse intrinsics (only `inv_k[:, :3, :3]` is used, as in
    /// Monodepth2).
    ///
    /// # Shapes
    /// `depth`: `[B, 1, H, W]`, `inv_k`: `[B, 4, 4]` -> points `[B, 4, H·W]` (x, y, z, 1).
    pub fn forward(&self, depth: Tensor<4>, inv_k: Tensor<3>) -> Result<Tensor<3>> {
        let op = "BackprojectDepth::forward";
        let (h, w) = (self.height, self.width);
        let dims = depth.dims();
        check_shape(
            op,
            "depth",
            &dims,
            &[None, Some(1), Some(h), Some(w)],
            &format!("[B, 1, {h}, {w}]"),
        )?;
        let b = dims[0];
        let kb = check_mat4(op, "inv_k", &inv_k)?;
        check_shape(
            op,
            "inv_k",
            &[kb],
            &[Some(b)],
            "[B, 4, 4] with the batch size of `depth`",
        )?;
        let n = h * w;
        let inv_k3 = inv_k.slice([0..b, 0..3, 0..3]); // [B, 3, 3]
        let rays = inv_k3.matmul(self.pix_coords.clone().expand([b, 3, n])); // [B, 3, N]
        let points = depth.reshape([b, 1, n]) * rays; // [B, 3, N]
        let ones = Tensor::<3>::ones([b, 1, n], &points.device());
        Ok(Tensor::cat(vec![points, ones], 1))
    }
}
