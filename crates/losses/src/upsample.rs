//! Bilinear resizing with `align_corners = false` (`F.interpolate(x, size, mode="bilinear",
//! align_corners=False)`), used to bring every decoder scale's disparity to full resolution before
//! warping (docs/reference.md §1.6; docs/decisions.md D7).
//!
//! burn's bilinear `interpolate` has a backward pass only on flex (ndarray and the CubeCL backends
//! panic), so this is written as two small matrix products, `Y = A_h · X · A_wᵀ`, with constant
//! interpolation matrices: exactly bilinear, and differentiable on every backend.

use burn::prelude::*;

use crate::error::{LossError, Result};

/// Row-major `[out, in]` matrix of PyTorch's `align_corners = false` linear interpolation for a
/// fixed output size: source index `max((i + 0.5)·in/out − 0.5, 0)`, clamped neighbours.
fn interpolation_matrix(out: usize, inp: usize) -> Vec<f32> {
    let mut m = vec![0f32; out * inp];
    let scale = inp as f64 / out as f64;
    for i in 0..out {
        let src = ((i as f64 + 0.5) * scale - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(inp - 1);
        let i1 = (i0 + 1).min(inp - 1);
        let l1 = src - i0 as f64;
        m[i * inp + i0] += (1.0 - l1) as f32;
        m[i * inp + i1] += l1 as f32;
    }
    m
}

/// Resizes `x` to `size = [H, W]` with bilinear interpolation, `align_corners = false`.
///
/// Returns `x` unchanged when it already has that size.
///
/// # Shapes
/// `x`: `[B, C, h, w]` -> `[B, C, H, W]`.
pub fn upsample_bilinear(x: Tensor<4>, size: [usize; 2]) -> Result<Tensor<4>> {
    let [b, c, h, w] = x.dims();
    let [out_h, out_w] = size;
    if [b, c, h, w, out_h, out_w].contains(&0) {
        return Err(LossError::Empty {
            op: "upsample_bilinear",
            what: "an input or output dimension",
        });
    }
    if (h, w) == (out_h, out_w) {
        return Ok(x);
    }
    let device = x.device();
    let mut y = x;
    if w != out_w {
        // [B·C·h, w] · [w, W]
        let a_w = Tensor::<2>::from_data(
            TensorData::new(interpolation_matrix(out_w, w), [out_w, w]),
            &device,
        );
        y = y
            .reshape([b * c * h, w])
            .matmul(a_w.transpose())
            .reshape([b, c, h, out_w]);
    }
    if h != out_h {
        // [B·C, H, h] · [B·C, h, W]
        let a_h = Tensor::<3>::from_data(
            TensorData::new(interpolation_matrix(out_h, h), [1, out_h, h]),
            &device,
        );
        let rows = y.reshape([b * c, h, out_w]);
        y = a_h
            .expand([b * c, out_h, h])
            .matmul(rows)
            .reshape([b, c, out_h, out_w]);
    }
    Ok(y)
}

#[cfg(test)]
mod tests {
    use super::interpolation_matrix;

    #[test]
    fn rows_sum_to_one_and_identity_at_equal_size() {
        for (o, i) in [(16, 8), (12, 5), (7, 7), (3, 9)] {
            let m = interpolation_matrix(o, i);
            for r in 0..o {
                let s: f32 = m[r * i..(r + 1) * i].iter().sum();
                assert!((s - 1.0).abs() < 1e-6, "row {r} of {o}x{i} sums to {s}");
            }
        }
        let m = interpolation_matrix(4, 4);
        for r in 0..4 {
            for c in 0..4 {
                assert_eq!(m[r * 4 + c], if r == c { 1.0 } else { 0.0 });
            }
        }
    }
}
