//! Rigid-body geometry of view synthesis: axis-angle rotations, the 4x4 camera motion predicted by
//! the pose network, batched composition and inversion, and pinhole intrinsics.
//!
//! Follows Monodepth2 `layers.py` (`rot_from_axisangle`, `get_translation_matrix`,
//! `transformation_from_parameters`). All matrices are batched homogeneous 4x4, `[B, 4, 4]`, as in
//! Monodepth2, including the intrinsics `K`.

use burn::prelude::*;

use crate::error::{Result, check_shape};

/// Added to the rotation angle before dividing the axis-angle vector by it (Monodepth2's `1e-7`),
/// so a zero rotation gives a finite axis.
pub const AXIS_EPS: f64 = 1e-7;

/// Added under the square root of the axis-angle norm. Monodepth2 uses `torch.norm`, whose
/// gradient at a zero vector is defined as 0; `sqrt(|v|² + ε)` keeps that gradient finite here
/// and changes the angle by at most `1e-10` rad.
pub const ANGLE_NORM_EPS: f64 = 1e-20;

fn check_vec3(op: &'static str, arg: &'static str, v: &Tensor<2>) -> Result<usize> {
    let dims = v.dims();
    check_shape(op, arg, &dims, &[None, Some(3)], "[B, 3]")?;
    Ok(dims[0])
}

pub(crate) fn check_mat4(op: &'static str, arg: &'static str, m: &Tensor<3>) -> Result<usize> {
    let dims = m.dims();
    check_shape(op, arg, &dims, &[None, Some(4), Some(4)], "[B, 4, 4]")?;
    Ok(dims[0])
}

/// Assembles `[B, 4, 4]` matrices from 16 row-major entries of shape `[B, 1]`.
fn from_entries(entries: Vec<Tensor<2>>) -> Tensor<3> {
    let b = entries[0].dims()[0];
    Tensor::cat(entries, 1).reshape([b, 4, 4])
}

/// Rotation matrices from axis-angle vectors (Rodrigues' formula, Monodepth2
/// `rot_from_axisangle`): angle `θ = |v|`, axis `a = v / (θ + 1e-7)`.
///
/// # Shapes
/// `axisangle`: `[B, 3]` -> `[B, 4, 4]` (rotation in the top-left 3x3, `1` at `[3, 3]`).
pub fn rot_from_axisangle(axisangle: Tensor<2>) -> Result<Tensor<3>> {
    let b = check_vec3("rot_from_axisangle", "axisangle", &axisangle)?;
    let device = axisangle.device();
    // [B, 1]
    let angle = (axisangle.clone().powi_scalar(2).sum_dim(1) + ANGLE_NORM_EPS).sqrt();
    let axis = axisangle / (angle.clone() + AXIS_EPS);
    let ca = angle.clone().cos();
    let sa = angle.sin();
    let c = ca.clone().neg() + 1.0;
    let col = |i: usize| axis.clone().narrow(1, i, 1);
    let (x, y, z) = (col(0), col(1), col(2));
    let (xs, ys, zs) = (
        x.clone() * sa.clone(),
        y.clone() * sa.clone(),
        z.clone() * sa,
    );
    let (x_c, y_c, z_c) = (x.clone() * c.clone(), y.clone() * c.clone(), z.clone() * c);
    let xy_c = x.clone() * y_c.clone();
    let yz_c = y.clone() * z_c.clone();
    let zx_c = z.clone() * x_c.clone();
    let zero = Tensor::<2>::zeros([b, 1], &device);
    let one = Tensor::<2>::ones([b, 1], &device);
    Ok(from_entries(vec![
        x * x_c + ca.clone(),
        xy_c.clone() - zs.clone(),
        zx_c.clone() + ys.clone(),
        zero.clone(),
        xy_c + zs,
        y * y_c + ca.clone(),
        yz_c.clone() - xs.clone(),
        zero.clone(),
        zx_c - ys,
        yz_c + xs,
        z * z_c + ca,
        zero.clone(),
        zero.clone(),
        zero.clone(),
        zero,
        one,
    ]))
}

/// Translation matrices `[[I, t], [0, 1]]` (Monodepth2 `get_translation_matrix`).
///
/// # Shapes
/// `translation`: `[B, 3]` -> `[B, 4, 4]`.
pub fn translation_matrix(translation: Tensor<2>) -> Result<Tensor<3>> {
    let b = check_vec3("translation_matrix", "translation", &translation)?;
    let device = translation.device();
    // [B, 3, 1] placed in column 3 of a zero 4x4, plus the identity.
    let t = translation
        .reshape([b, 3, 1])
        .pad((3, 0, 0, 1), burn::tensor::ops::PadMode::Constant(0.0));
    let eye = Tensor::<2>::eye(4, &device).unsqueeze_dim::<3>(0);
    Ok(t + eye)
}

/// The camera motion predicted by the pose network as a 4x4 matrix (Monodepth2
/// `transformation_from_parameters`): `M = T(t)·R(v)`, or with `invert` the inverse motion
/// `M = R(v)ᵀ·T(−t)` (used for frames before the target, as Monodepth2 does).
///
/// # Shapes
/// `axisangle`: `[B, 3]`, `translation`: `[B, 3]` -> `[B, 4, 4]`.
pub fn transformation_from_parameters(
    axisangle: Tensor<2>,
    translation: Tensor<2>,
    invert: bool,
) -> Result<Tensor<3>> {
    let op = "transformation_from_parameters";
    let b = check_vec3(op, "axisangle", &axisangle)?;
    check_shape(
        op,
        "translation",
        &translation.dims(),
        &[Some(b), Some(3)],
        "[B, 3]",
    )?;
    let r = rot_from_axisangle(axisangle)?;
    if invert {
        let r = r.swap_dims(1, 2);
        let t = translation_matrix(translation.neg())?;
        Ok(r.matmul(t))
    } else {
        let t = translation_matrix(translation)?;
        Ok(t.matmul(r))
    }
}

/// Batched composition `a·b` of 4x4 transforms (apply `b` first, then `a`).
///
/// # Shapes
/// `a`: `[B, 4, 4]`, `b`: `[B, 4, 4]` -> `[B, 4, 4]`.
pub fn compose(a: Tensor<3>, b: Tensor<3>) -> Result<Tensor<3>> {
    let n = check_mat4("compose", "a", &a)?;
    check_shape(
        "compose",
        "b",
        &b.dims(),
        &[Some(n), Some(4), Some(4)],
        "[B, 4, 4]",
    )?;
    Ok(a.matmul(b))
}

/// Batched inverse of rigid transforms `[[R, t], [0, 1]]`, computed as `[[Rᵀ, −Rᵀt], [0, 1]]`
/// (exact for rotations; no general matrix inverse, so it is cheap and differentiable everywhere).
///
/// # Shapes
/// `t`: `[B, 4, 4]` -> `[B, 4, 4]`.
pub fn invert_rigid(t: Tensor<3>) -> Result<Tensor<3>> {
    let b = check_mat4("invert_rigid", "t", &t)?;
    let device = t.device();
    let r_t = t.clone().slice([0..b, 0..3, 0..3]).swap_dims(1, 2); // [B, 3, 3]
    let trans = t.slice([0..b, 0..3, 3..4]); // [B, 3, 1]
    let top = Tensor::cat(vec![r_t.clone(), r_t.matmul(trans).neg()], 2); // [B, 3, 4]
    let bottom = Tensor::<3>::from_data(
        TensorData::new(vec![0f32, 0.0, 0.0, 1.0], [1, 1, 4]),
        &device,
    )
    .expand([b, 1, 4]);
    Ok(Tensor::cat(vec![top, bottom], 1))
}

/// Pinhole intrinsics as Monodepth2 keeps them: `[[fx, 0, cx, 0], [0, fy, cy, 0], [0, 0, 1, 0],
/// [0, 0, 0, 1]]`, repeated over the batch. Monodepth2's normalised KITTI `K` scaled to
/// `W x H` has `fx = 0.58 W`, `fy = 1.92 H`, `cx = 0.5 W`, `cy = 0.5 H` (no `−0.5` pixel offset).
///
/// # Shapes
/// -> `[batch, 4, 4]`.
pub fn pinhole_intrinsics(
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    batch: usize,
    device: &Device,
) -> Tensor<3> {
    #[rustfmt::skip]
    let k = vec![
        fx as f32, 0.0, cx as f32, 0.0,
        0.0, fy as f32, cy as f32, 0.0,
        0.0, 0.0, 1.0, 0.0,
        0.0, 0.0, 0.0, 1.0,
    ];
    Tensor::<3>::from_data(TensorData::new(k, [1, 4, 4]), device).expand([batch, 4, 4])
}

/// Batched inverse of 4x4 pinhole intrinsics whose top-left 3x3 is upper triangular
/// (`[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`, any skew `s`), in closed form; equals Monodepth2's
/// `np.linalg.pinv(K)` for such matrices.
///
/// # Shapes
/// `k`: `[B, 4, 4]` -> `[B, 4, 4]`.
pub fn intrinsics_inverse(k: Tensor<3>) -> Result<Tensor<3>> {
    let b = check_mat4("intrinsics_inverse", "k", &k)?;
    let device = k.device();
    let e = |i: usize, j: usize| k.clone().slice([0..b, i..i + 1, j..j + 1]).reshape([b, 1]);
    let (fx, s, cx, fy, cy) = (e(0, 0), e(0, 1), e(0, 2), e(1, 1), e(1, 2));
    let fxfy = fx.clone() * fy.clone();
    let zero = Tensor::<2>::zeros([b, 1], &device);
    let one = Tensor::<2>::ones([b, 1], &device);
    Ok(from_entries(vec![
        fx.recip(),
        s.clone().neg() / fxfy.clone(),
        (s * cy.clone() - cx * fy.clone()) / fxfy,
        zero.clone(),
        zero.clone(),
        fy.clone().recip(),
        cy.neg() / fy,
        zero.clone(),
        zero.clone(),
        zero.clone(),
        one.clone(),
        zero.clone(),
        zero.clone(),
        zero.clone(),
        zero,
        one,
    ]))
}
