//! The synthetic KITTI-like rig: four rectified cameras on one baseline, a velodyne behind and
//! above them, and how that is written as KITTI calibration.
//!
//! Intrinsics: the images are rendered with exactly Monodepth2's normalised `K`
//! (0.58, 1.92, 0.5, 0.5) at the written size, with pixel centres at integer coordinates — the
//! convention of MD2's `BackprojectDepth` — so the training loader's fixed MD2 `K` is exact for
//! this data. The calibration files state the same camera in KITTI's 1-based convention
//! (`P_rect` principal point = `cx + 1`, `cy + 1`), which the `round(·) − 1` of
//! `generate_depth_map` undoes, so projected velodyne points land on the pixel that saw them.

use crate::calib::{CamToCam, NUM_CAMERAS, OdometryCalib, VeloToCam};
use crate::geometry::{Mat3, Mat4, from_rt, rot_x, rot_y};
use eval::Intrinsics;

use crate::intrinsics::MD2_KITTI_NORMALISED;

/// Camera centres along the rig's x axis (metres), cameras 0..3 as KITTI: 1 is 0.54 m right of 0,
/// 2 is 6 cm left of 0 and 3 is 0.54 m right of 2.
pub const CAMERA_X: [f64; NUM_CAMERAS] = [0.0, 0.54, -0.06, 0.48];

/// KITTI-style velodyne → camera-0 axes (x fwd, y left, z up → x right, y down, z fwd), row-major.
const VELO_AXES: [f64; 9] = [0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0];
/// Velodyne position in the camera-0 frame (8 cm above, 27 cm behind).
const VELO_T: [f64; 3] = [0.0, -0.08, -0.27];

/// `R_rect_00`: a small rectifying rotation so the calibration chain is exercised.
pub fn r_rect_00() -> Mat3 {
    rot_y(0.002) * rot_x(-0.003)
}

/// Render intrinsics at `width x height` (MD2 normalised K, 0-based pixel centres).
pub fn intrinsics(width: usize, height: usize) -> Intrinsics {
    Intrinsics::from_normalised(MD2_KITTI_NORMALISED, width, height)
}

/// `calib_cam_to_cam.txt` content for the rig.
pub fn cam_to_cam(width: usize, height: usize) -> CamToCam {
    let [fx, fy, cx, cy] = intrinsics(width, height).as_array();
    let p = |cam: usize| {
        [
            [fx, 0.0, cx + 1.0, -fx * CAMERA_X[cam]],
            [0.0, fy, cy + 1.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    };
    CamToCam {
        s_rect: [(width as f64, height as f64); NUM_CAMERAS],
        r_rect_00: r_rect_00(),
        p_rect: [p(0), p(1), p(2), p(3)],
    }
}

/// `calib_velo_to_cam.txt` content for the rig (to the unrectified camera 0).
pub fn velo_to_cam() -> VeloToCam {
    VeloToCam {
        r: Mat3::from_row_slice(&VELO_AXES),
        t: VELO_T,
    }
}

/// Velodyne → rig (rectified camera 0): `R_rect_00 · [R | T]`.
pub fn velo_to_rig() -> Mat4 {
    from_rt(&r_rect_00(), [0.0; 3]) * velo_to_cam().to_4x4()
}

/// Camera `cam` → rig transform (pure translation along x).
pub fn camera_to_rig(cam: usize) -> Mat4 {
    from_rt(&Mat3::identity(), [CAMERA_X[cam], 0.0, 0.0])
}

/// Odometry `calib.txt` for the rig (`Tr` = velodyne → rectified camera 0).
pub fn odometry_calib(width: usize, height: usize) -> OdometryCalib {
    OdometryCalib {
        p: cam_to_cam(width, height).p_rect,
        tr: velo_to_rig(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{rigid_inverse, transform_point};
    use crate::velodyne::{VeloPoint, generate_depth_map};

    /// A point seen at the centre of pixel (c, r) of camera 2 at depth d, expressed in velodyne
    /// coordinates and pushed through MD2's `generate_depth_map` with the written calibration,
    /// lands exactly on (c, r) with depth d.
    #[test]
    fn calibration_chain_is_pixel_exact() {
        let (w, h) = (64usize, 32usize);
        let [fx, fy, cx, cy] = intrinsics(w, h).as_array();
        let rig_to_velo = rigid_inverse(&velo_to_rig());
        let cam2_to_rig = camera_to_rig(2);
        let mut pts = Vec::new();
        let targets = [
            (3usize, 5usize, 7.5f64),
            (40, 20, 12.25),
            (63, 31, 30.0),
            (0, 0, 2.0),
        ];
        for &(c, r, d) in &targets {
            let p_cam = [(c as f64 - cx) / fx * d, (r as f64 - cy) / fy * d, d];
            let p_v = transform_point(&rig_to_velo, transform_point(&cam2_to_rig, p_cam));
            pts.push(VeloPoint {
                x: p_v[0] as f32,
                y: p_v[1] as f32,
                z: p_v[2] as f32,
                reflectance: 0.0,
            });
        }
        let depth = generate_depth_map(&cam_to_cam(w, h), &velo_to_cam(), &pts, 2, false);
        for &(c, r, d) in &targets {
            assert!(
                (f64::from(depth.at(c, r)) - d).abs() < 1e-4,
                "pixel ({c}, {r}): {} vs {d}",
                depth.at(c, r)
            );
        }
        assert_eq!(
            depth.data.iter().filter(|&&v| v > 0.0).count(),
            targets.len()
        );
    }
}
