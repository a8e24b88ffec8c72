//! Camera intrinsics: Monodepth2's normalised KITTI `K`, its per-scale scaling, the stereo
//! transform, and the SYNS virtual camera.

/// MD2 normalised KITTI intrinsics `(fx/W, fy/H, cx/W, cy/H)` (kitti_dataset.py).
pub const MD2_KITTI_NORMALISED: [f64; 4] = [0.58, 1.92, 0.5, 0.5];
/// MD2 stereo baseline in pose-network units (0.54 m ↔ 0.1).
pub const MD2_STEREO_BASELINE: f32 = 0.1;
/// KITTI stereo baseline of the colour cameras, metres.
pub const KITTI_STEREO_BASELINE_M: f64 = 0.54;

/// SYNS virtual camera: vertical and horizontal field of view in degrees (docs/reference.md §1.8, §4).
pub const SYNS_FOV_DEG: (f64, f64) = (25.46, 84.10);
/// SYNS image shape `(height, width)`.
pub const SYNS_SHAPE: (usize, usize) = (376, 1242);

/// Pinhole intrinsics with the matrices the losses use.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// `[fx, fy, cx, cy]` in pixels.
    pub fx_fy_cx_cy: [f64; 4],
}

impl Intrinsics {
    /// From normalised `(fx/W, fy/H, cx/W, cy/H)` at `width x height`.
    pub fn from_normalised(n: [f64; 4], width: usize, height: usize) -> Self {
        let (w, h) = (width as f64, height as f64);
        Self {
            fx_fy_cx_cy: [n[0] * w, n[1] * h, n[2] * w, n[3] * h],
        }
    }

    /// MD2 per-scale intrinsics: normalised K times `(W // 2^s, H // 2^s)`.
    pub fn md2_scale(n: [f64; 4], width: usize, height: usize, scale: usize) -> Self {
        Self::from_normalised(n, width >> scale, height >> scale)
    }

    /// SYNS virtual intrinsics at 376 x 1242: `cx = w // 2`, `cy = h // 2`,
    /// `fx = cx / tan(Fx / 2)`, `fy = cy / tan(Fy / 2)` (fx 688.48, fy 832.19).
    pub fn syns() -> Self {
        let (fy_deg, fx_deg) = SYNS_FOV_DEG;
        let (h, w) = SYNS_SHAPE;
        let (cx, cy) = ((w / 2) as f64, (h / 2) as f64);
        Self {
            fx_fy_cx_cy: [
                cx / (fx_deg.to_radians() / 2.0).tan(),
                cy / (fy_deg.to_radians() / 2.0).tan(),
                cx,
                cy,
            ],
        }
    }

    /// 4x4 `K` (f32), as MD2 feeds `BackprojectDepth` / `Project3D`.
    pub fn k(&self) -> [[f32; 4]; 4] {
        let [fx, fy, cx, cy] = self.fx_fy_cx_cy.map(|v| v as f32);
        [
            [fx, 0.0, cx, 0.0],
            [0.0, fy, cy, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// 4x4 `K⁻¹` (f32), computed in f64.
    pub fn inv_k(&self) -> [[f32; 4]; 4] {
        let [fx, fy, cx, cy] = self.fx_fy_cx_cy;
        let m = [
            [1.0 / fx, 0.0, -cx / fx, 0.0],
            [0.0, 1.0 / fy, -cy / fy, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        m.map(|r: [f64; 4]| r.map(|v| v as f32))
    }
}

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
    fn md2_values() {
        let k = Intrinsics::md2_scale(MD2_KITTI_NORMALISED, 640, 192, 0).k();
        assert!((k[0][0] - 371.2).abs() < 1e-4 && (k[1][1] - 368.64).abs() < 1e-4);
        assert_eq!((k[0][2], k[1][2]), (320.0, 96.0));
        let k3 = Intrinsics::md2_scale(MD2_KITTI_NORMALISED, 640, 192, 3).k();
        assert!((k3[0][0] - 0.58 * 80.0).abs() < 1e-4 && (k3[1][2] - 12.0).abs() < 1e-6);
        let s = Intrinsics::syns().fx_fy_cx_cy;
        assert!(
            (s[0] - 688.48).abs() < 0.01 && (s[1] - 832.19).abs() < 0.01,
            "{s:?}"
        );
        assert_eq!(stereo_t(-1.0, true)[0][3], 0.1);
        assert_eq!(stereo_t(-1.0, false)[0][3], -0.1);
        let i = Intrinsics::md2_scale(MD2_KITTI_NORMALISED, 640, 192, 1);
        let (k, ik) = (i.k(), i.inv_k());
        for r in 0..4 {
            for c in 0..4 {
                let v: f32 = (0..4).map(|j| k[r][j] * ik[j][c]).sum();
                assert!((v - if r == c { 1.0 } else { 0.0 }).abs() < 1e-6);
            }
        }
    }
}
