//! Rigid transforms and rotations on nalgebra's fixed-size matrices, for calibration chains,
//! poses and the synthetic rig. `eval`'s pose metrics use the same nalgebra types, so the
//! workspace has one matrix implementation; only the few operations nalgebra spells differently
//! from the reference code are here.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

/// A 4x4 homogeneous transform (`m[(row, col)]`).
pub type Mat4 = Matrix4<f64>;
/// A 3x3 matrix (rotations).
pub type Mat3 = Matrix3<f64>;

/// `m · [p, 1]`, returning the first three components.
pub fn transform_point(m: &Mat4, p: [f64; 3]) -> [f64; 3] {
    let v = m * Vector4::new(p[0], p[1], p[2], 1.0);
    [v.x, v.y, v.z]
}

/// `m · d` for a direction (rotation part only).
pub fn transform_dir(m: &Mat4, d: [f64; 3]) -> [f64; 3] {
    let v = m.fixed_view::<3, 3>(0, 0) * Vector3::from(d);
    [v.x, v.y, v.z]
}

/// Inverse of a rigid transform `[R | t]`: `[Rᵀ | −Rᵀt]`, exact where a general inverse rounds.
pub fn rigid_inverse(m: &Mat4) -> Mat4 {
    let rt = m.fixed_view::<3, 3>(0, 0).transpose();
    let t = -(rt * m.fixed_view::<3, 1>(0, 3));
    from_rt(&rt, [t.x, t.y, t.z])
}

/// Embeds a 3x3 rotation and a translation into a 4x4 transform.
pub fn from_rt(r: &Mat3, t: [f64; 3]) -> Mat4 {
    let mut out = Mat4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    out.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&Vector3::from(t));
    out
}

/// A transform from the 12 numbers of a KITTI pose or calibration line (row-major 3x4).
pub fn from_row_major_3x4(v: &[f64; 12]) -> Mat4 {
    let mut out = Mat4::identity();
    for r in 0..3 {
        for c in 0..4 {
            out[(r, c)] = v[4 * r + c];
        }
    }
    out
}

/// The top 3x4 of `m`, row-major (what KITTI's pose and calibration lines hold).
pub fn to_row_major_3x4(m: &Mat4) -> [f64; 12] {
    std::array::from_fn(|i| m[(i / 4, i % 4)])
}

/// Rotation about the camera y axis (yaw; x right, y down, z forward).
pub fn rot_y(angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    Mat3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about the x axis (pitch).
pub fn rot_x(angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    Mat3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Converts to f32, row-major.
pub fn to_f32(m: &Mat4) -> [[f32; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)] as f32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_inverse_is_inverse() {
        let m = from_rt(&(rot_y(0.3) * rot_x(-0.1)), [1.0, -2.0, 0.5]);
        let p = m * rigid_inverse(&m);
        assert!((p - Mat4::identity()).abs().max() < 1e-12);
    }

    #[test]
    fn row_major_lines_round_trip() {
        let v: [f64; 12] = std::array::from_fn(|i| i as f64 * 0.5 - 2.0);
        let m = from_row_major_3x4(&v);
        assert_eq!(m[(1, 3)], v[7]);
        assert_eq!(m.row(3), Mat4::identity().row(3));
        assert_eq!(to_row_major_3x4(&m), v);
    }
}
