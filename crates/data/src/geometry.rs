//! Small fixed-size matrix helpers (row-major `[[f64; 4]; 4]`): enough for calibration chains,
//! rigid poses and intrinsics without pulling a linear-algebra crate into the data path.

/// Row-major 4x4 matrix.
pub type Mat4 = [[f64; 4]; 4];
/// Row-major 3x3 matrix.
pub type Mat3 = [[f64; 3]; 3];

/// The 4x4 identity.
pub const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// `a · b`.
pub fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut out = [[0.0; 4]; 4];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// `m · [p, 1]`, returning the first three components.
pub fn transform_point(m: &Mat4, p: [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (i, o) in out.iter_mut().enumerate() {
        *o = m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3];
    }
    out
}

/// `m · d` for a direction (rotation part only).
pub fn transform_dir(m: &Mat4, d: [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (i, o) in out.iter_mut().enumerate() {
        *o = m[i][0] * d[0] + m[i][1] * d[1] + m[i][2] * d[2];
    }
    out
}

/// Inverse of a rigid transform `[R | t]` (`[Rᵀ | −Rᵀt]`).
pub fn rigid_inverse(m: &Mat4) -> Mat4 {
    let mut out = IDENTITY;
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = m[j][i];
        }
    }
    for i in 0..3 {
        out[i][3] = -(0..3).map(|k| m[k][i] * m[k][3]).sum::<f64>();
    }
    out
}

/// Embeds a 3x3 rotation and a translation into a 4x4 transform.
pub fn from_rt(r: &Mat3, t: [f64; 3]) -> Mat4 {
    let mut out = IDENTITY;
    for i in 0..3 {
        out[i][..3].copy_from_slice(&r[i]);
        out[i][3] = t[i];
    }
    out
}

/// Rotation about the camera y axis (yaw; x right, y down, z forward).
pub fn rot_y(angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

/// Rotation about the x axis (pitch).
pub fn rot_x(angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

/// `a · b` for 3x3.
pub fn mul3(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Converts to f32.
pub fn to_f32(m: &Mat4) -> [[f32; 4]; 4] {
    m.map(|r| r.map(|v| v as f32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_inverse_is_inverse() {
        let m = from_rt(&mul3(&rot_y(0.3), &rot_x(-0.1)), [1.0, -2.0, 0.5]);
        let p = mul(&m, &rigid_inverse(&m));
        for (i, row) in p.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - IDENTITY[i][j]).abs() < 1e-12);
            }
        }
    }
}
