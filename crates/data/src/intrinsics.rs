//! Camera constants: Monodepth2's normalised KITTI `K` and stereo transform; the intrinsics
//! type itself (per-scale `K`, the SYNS virtual camera) is `eval::Intrinsics`.

/// MD2 normalised KITTI intrinsics `(fx/W, fy/H, cx/W, cy/H)` (kitti_dataset.py).
pub const MD2_KITTI_NORMALISED: [f64; 4] = [0.58, 1.92, 0.5, 0.5];
/// MD2 stereo baseline in pose-network units (0.54 m ↔ 0.1).
pub const MD2_STEREO_BASELINE: f32 = 0.1;
/// KITTI stereo baseline of the colour cameras, metres.
pub const KITTI_STEREO_BASELINE_M: f64 = 0.54;

/// MD2 stereo transform: identity with `T[0][3] = side_sign · flip_sign · 0.1`
/// (`side_sign`: l → −1, r → +1; `flip_sign`: −1 when the sample is flipped).
pub fn stereo_t(side_sign: f32, flipped: bool) -> [[f32; 4]; 4] {
    let flip_sign = if flipped { -1.0 } else { 1.0 };
    let mut t = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    t[0][3] = side_sign * flip_sign * MD2_STEREO_BASELINE;
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stereo_transform_signs() {
        assert_eq!(stereo_t(-1.0, true)[0][3], 0.1);
        assert_eq!(stereo_t(-1.0, false)[0][3], -0.1);
        assert_eq!(stereo_t(1.0, false)[0][3], 0.1);
    }
}
