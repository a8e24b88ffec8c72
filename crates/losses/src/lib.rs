//! `losses`: every differentiable operation that turns predicted depth and pose into BaseBoost's
//! self-supervised training signal. Backend-agnostic: functions take burn tensors (and a `&Device`
//! where they create new ones) and never name a backend; everything is differentiable on every
//! backend (flex, ndarray, wgpu).
//!
//! | concept (paper / Monodepth2) | API | file |
//! |---|---|---|
//! | Rodrigues, `transformation_from_parameters`, 4x4 helpers | [`rot_from_axisangle`], [`transformation_from_parameters`], [`translation_matrix`], [`compose`], [`invert_rigid`], [`pinhole_intrinsics`], [`intrinsics_inverse`] | `geometry.rs` |
//! | `BackprojectDepth` | [`BackprojectDepth`] | `backproject.rs` |
//! | `Project3D` | [`Project3D`] | `project.rs` |
//! | inverse warping (Eq. 1) | [`inverse_warp`], [`InverseWarp`], [`sample_bilinear_border`] | `warp.rs` |
//! | disparity upsampling (bilinear, `align_corners = false`) | [`upsample_bilinear`] | `upsample.rs` |
//! | SSIM | [`ssim()`], [`SsimTarget`] | `ssim.rs` |
//! | photometric error `pe` (Eq. 2) | [`photometric_error`], [`PhotometricTarget`] | `photometric.rs` |
//! | per-pixel minimum, auto-masking, tri-minimization stack (Eqs. 3, 6, 9) | [`CandidateStack`], [`min_over_candidates`], [`CandidateMask`] | `min_reprojection.rs` |
//! | identity-loss noise `1e-5·N(0,1)` | [`NoiseSource`] | `identity_noise.rs` |
//! | edge-aware smoothness (`L_s` of the final loss, §3.5) | [`smooth_loss`], [`edge_aware_smoothness`] | `smoothness.rs` |
//! | error-induced pose (§3.5) | [`error_induced()`] | `error_induced.rs` |
//!
//! Conventions (docs/decisions.md D7): all transforms and intrinsics are `[B, 4, 4]`; `K` uses
//! `cx = 0.5·W` as Monodepth2's normalised KITTI intrinsics; grid sampling is bilinear with border
//! padding and `align_corners = true`; disparity upsampling is bilinear with `align_corners = false`.
//!
//! Checked against Monodepth2's `layers.py` and torch (fixtures from
//! `tests/fixtures/make_loss_fixtures.py`), by finite differences, and on a real stereo pair.
//!
//! # Example: the loss of one target with one source
//!
//! ```
//! use burn::prelude::*;
//! use losses::*;
//!
//! # fn main() -> losses::Result<()> {
//! let device = Device::flex().autodiff();
//! let (h, w) = (12, 16);
//! let target = Tensor::<4>::ones([1, 3, h, w], &device) * 0.5;
//! let source = Tensor::<4>::ones([1, 3, h, w], &device) * 0.4;
//! let disp = (Tensor::<4>::ones([1, 1, h / 2, w / 2], &device) * 0.3).require_grad();
//! // Decoder disparity at half resolution -> full resolution -> depth.
//! let depth = upsample_bilinear(disp.clone(), [h, w])?.recip();
//! let k = pinhole_intrinsics(0.58 * w as f64, 1.92 * h as f64, 0.5 * w as f64, 0.5 * h as f64, 1, &device);
//! let inv_k = intrinsics_inverse(k.clone())?;
//! let axisangle = Tensor::<2>::zeros([1, 3], &device).require_grad();
//! let translation = Tensor::<2>::from_data([[0.1f32, 0.0, 0.0]], &device).require_grad();
//! let t = transformation_from_parameters(axisangle, translation, false)?;
//!
//! let mut stack = CandidateStack::new();
//! let warped = inverse_warp(source.clone(), depth, t, k, inv_k)?;
//! stack.push(photometric_error(warped, target.clone())?, &[true])?;
//! stack.push_identity(0, photometric_error(source, target.clone())?, &[true])?;
//! let min = stack.minimum(&NoiseSource::Seeded { seed: 0 })?;
//! // Smoothness at the disparity's own scale, against the target at that scale.
//! let target_half = Tensor::<4>::ones([1, 3, h / 2, w / 2], &device) * 0.5;
//! let loss = min.min.mean() + smooth_loss(disp.clone(), target_half)? * DISPARITY_SMOOTHNESS;
//! let grads = loss.backward();
//! assert!(disp.grad(&grads).is_some());
//! # Ok(())
//! # }
//! ```

#![forbid(unsafe_code)]
pub mod backproject;
pub mod error;
pub mod error_induced;
pub mod geometry;
pub mod identity_noise;
pub mod min_reprojection;
pub mod photometric;
pub mod project;
pub mod smoothness;
pub mod ssim;
pub mod upsample;
pub mod warp;

pub use backproject::BackprojectDepth;
pub use error::{LossError, Result};
pub use error_induced::{POSE_ERROR_ALPHA, error_induced};
pub use geometry::{
    compose, intrinsics_inverse, invert_rigid, pinhole_intrinsics, rot_from_axisangle,
    transformation_from_parameters, translation_matrix,
};
pub use identity_noise::{IDENTITY_NOISE_STD, NoiseSource};
pub use min_reprojection::{
    CandidateMask, CandidateMin, CandidateStack, MinReprojection, min_over_candidates,
};
pub use photometric::{PhotometricTarget, SSIM_WEIGHT, photometric_error};
pub use project::Project3D;
pub use smoothness::{DISPARITY_SMOOTHNESS, edge_aware_smoothness, smooth_loss};
pub use ssim::{SsimTarget, ssim};
pub use upsample::upsample_bilinear;
pub use warp::{InverseWarp, inverse_warp, sample_bilinear_border};
