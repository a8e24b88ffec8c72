//! Pinhole camera intrinsics, the one type every crate uses: Monodepth2's normalised KITTI `K`
//! scaled per decoder scale (the losses' `K` and `K⁻¹`), and the SYNS virtual camera (the
//! point-cloud metrics).

use serde::{Deserialize, Serialize};

/// SYNS full-resolution width.
pub const SYNS_WIDTH: usize = 1242;
/// SYNS full-resolution height.
pub const SYNS_HEIGHT: usize = 376;
/// SYNS virtual camera field of view `(vertical, horizontal)` in degrees (docs/reference.md
/// §1.8, §4).
pub const SYNS_FOV_DEG: (f64, f64) = (25.46, 84.10);

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length x.
    pub fx: f64,
    /// Focal length y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

impl Intrinsics {
    /// From normalised `(fx/W, fy/H, cx/W, cy/H)` at `width x height`.
    pub fn from_normalised(n: [f64; 4], width: usize, height: usize) -> Self {
        let (w, h) = (width as f64, height as f64);
        Self {
            fx: n[0] * w,
            fy: n[1] * h,
            cx: n[2] * w,
            cy: n[3] * h,
        }
    }

    /// Monodepth2's per-scale intrinsics: normalised `K` times `(W // 2^s, H // 2^s)`.
    pub fn md2_scale(n: [f64; 4], width: usize, height: usize, scale: usize) -> Self {
        Self::from_normalised(n, width >> scale, height >> scale)
    }

    /// SYNS intrinsics at 376x1242 (`cx = w // 2 = 621`, `cy = h // 2 = 188`,
    /// `fx = cx / tan(84.10°/2) = 688.48`, `fy = cy / tan(25.46°/2) = 832.19`), scaled
    /// linearly for another `width x height`.
    pub fn syns(width: usize, height: usize) -> Self {
        let cx0 = (SYNS_WIDTH / 2) as f64;
        let cy0 = (SYNS_HEIGHT / 2) as f64;
        let fx0 = cx0 / (SYNS_FOV_DEG.1.to_radians() / 2.0).tan();
        let fy0 = cy0 / (SYNS_FOV_DEG.0.to_radians() / 2.0).tan();
        let sx = width as f64 / SYNS_WIDTH as f64;
        let sy = height as f64 / SYNS_HEIGHT as f64;
        Self {
            fx: fx0 * sx,
            fy: fy0 * sy,
            cx: cx0 * sx,
            cy: cy0 * sy,
        }
    }

    /// `[fx, fy, cx, cy]`.
    pub fn as_array(&self) -> [f64; 4] {
        [self.fx, self.fy, self.cx, self.cy]
    }

    /// 4x4 `K` (f32), as Monodepth2 feeds `BackprojectDepth` / `Project3D`.
    pub fn k(&self) -> [[f32; 4]; 4] {
        let [fx, fy, cx, cy] = self.as_array().map(|v| v as f32);
        [
            [fx, 0.0, cx, 0.0],
            [0.0, fy, cy, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// 4x4 `K⁻¹` (f32), computed in f64.
    pub fn inv_k(&self) -> [[f32; 4]; 4] {
        let [fx, fy, cx, cy] = self.as_array();
        let m = [
            [1.0 / fx, 0.0, -cx / fx, 0.0],
            [0.0, 1.0 / fy, -cy / fy, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        m.map(|r: [f64; 4]| r.map(|v| v as f32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn md2_and_syns_values() {
        let n = [0.58, 1.92, 0.5, 0.5];
        let k = Intrinsics::md2_scale(n, 640, 192, 0).k();
        assert!((k[0][0] - 371.2).abs() < 1e-4 && (k[1][1] - 368.64).abs() < 1e-4);
        assert_eq!((k[0][2], k[1][2]), (320.0, 96.0));
        let k3 = Intrinsics::md2_scale(n, 640, 192, 3).k();
        assert!((k3[0][0] - 0.58 * 80.0).abs() < 1e-4 && (k3[1][2] - 12.0).abs() < 1e-6);
        let s = Intrinsics::syns(SYNS_WIDTH, SYNS_HEIGHT);
        assert!(
            (s.fx - 688.48).abs() < 0.01 && (s.fy - 832.19).abs() < 0.01,
            "{s:?}"
        );
        assert_eq!((s.cx, s.cy), (621.0, 188.0));
        let i = Intrinsics::md2_scale(n, 640, 192, 1);
        let (k, ik) = (i.k(), i.inv_k());
        for (r, row) in k.iter().enumerate() {
            for c in 0..4 {
                let v: f32 = row.iter().zip(&ik).map(|(a, b)| a * b[c]).sum();
                assert!((v - if r == c { 1.0 } else { 0.0 }).abs() < 1e-6);
            }
        }
    }
}
