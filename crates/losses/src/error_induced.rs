//! Error-induced reconstructions (paper §3.5, Eq. 8, BaseBoostDepth `--decomp`): a copy of the predicted
//! pose with its translation shrunk by `α`, so the reconstruction looks like that of a
//! smaller-baseline frame. The copy is detached: the extra reconstruction trains the depth network
//! only (docs/reference.md §1.5).

use burn::prelude::*;

use crate::error::{LossError, Result};
use crate::geometry::check_mat4;

/// The translation divisor `α` of the released recipe (`--pose_error 5.5`).
pub const POSE_ERROR_ALPHA: f64 = 5.5;

/// Detached copy of `t` with the translation column `t[:, :3, 3]` divided by `alpha`; the rotation
/// block and the last row are unchanged.
///
/// # Shapes
/// `t`: `[B, 4, 4]` -> `[B, 4, 4]`.
pub fn error_induced(t: Tensor<3>, alpha: f64) -> Result<Tensor<3>> {
    check_mat4("error_induced", "t", &t)?;
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(LossError::Value {
            op: "error_induced",
            arg: "alpha",
            value: alpha,
            reason: "must be finite and positive",
        });
    }
    let inv = (1.0 / alpha) as f32;
    #[rustfmt::skip]
    let scale = vec![
        1.0, 1.0, 1.0, inv,
        1.0, 1.0, 1.0, inv,
        1.0, 1.0, 1.0, inv,
        1.0, 1.0, 1.0, 1.0,
    ];
    let scale = Tensor::<3>::from_data(TensorData::new(scale, [1, 4, 4]), &t.device());
    Ok(t.detach() * scale)
}
