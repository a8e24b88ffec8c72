//! Data, geometry and losses tied together on the synthetic world: warping frame t±1 and the
//! stereo frame into frame t with the ground-truth depth (improved-GT PNG) and the ground-truth
//! poses (`poses.txt` + the rig's camera offsets) reproduces frame t on static, non-occluded
//! pixels, while a wrong pose does not.
//!
//! Images come through `data::Dataset` (PNG decode, no augmentation), intrinsics from the
//! sample's MD2 `K`, warping and the error from `losses::{inverse_warp, photometric_error}`.

use std::path::PathBuf;

use burn::prelude::*;
use data::geometry::{Mat4, rigid_inverse, to_f32};
use data::kitti_raw::{ImageExt, KittiRaw};
use data::poses::read_poses;
use data::synth::{Drive, SynthConfig, ensure_dataset, rig};
use data::velodyne::{DepthMap, read_depth_png};
use data::{Dataset, DatasetConfig, FrameId, FrameRequest, Side};
use losses::{inverse_warp, photometric_error};

/// Mean photometric error (0.85 SSIM + 0.15 L1) on valid pixels must stay below this with the
/// true pose. Not zero: exposure changes between frames (up to a few %), 8-bit quantisation,
/// bilinear resampling of textures and SSIM windows touching masked-out neighbours.
const GOOD_POSE_MAX_ERROR: f64 = 0.06;
/// A wrong pose must raise the error at least this many times. Measured: true pose 0.024-0.036,
/// 0.5 m too far forward 0.069-0.070 (2x), 2 degrees of extra yaw 0.138-0.149 (4-6x).
const WRONG_POSE_MIN_RATIO: f64 = 1.5;

fn tensor(img: &data::Image, dev: &Device) -> Tensor<4> {
    Tensor::<4>::from_data(
        TensorData::new(img.data.clone(), [1, 3, img.height, img.width]),
        dev,
    )
}

fn mat(m: &Mat4, dev: &Device) -> Tensor<3> {
    let v: Vec<f32> = to_f32(m).iter().flatten().copied().collect();
    Tensor::<3>::from_data(TensorData::new(v, [1, 4, 4]), dev)
}

fn mat32(m: &[[f32; 4]; 4], dev: &Device) -> Tensor<3> {
    let v: Vec<f32> = m.iter().flatten().copied().collect();
    Tensor::<3>::from_data(TensorData::new(v, [1, 4, 4]), dev)
}

/// Static target pixels with depth whose projection into the source lands inside it, on a
/// static source pixel whose depth agrees (not occluded).
fn valid_mask(
    depth: &DepthMap,
    k: &[[f32; 4]; 4],
    t: &Mat4,
    src_depth: &DepthMap,
    dyn_t: &[bool],
    dyn_s: &[bool],
) -> Vec<bool> {
    let (w, h) = (depth.width, depth.height);
    let (fx, fy, cx, cy) = (
        f64::from(k[0][0]),
        f64::from(k[1][1]),
        f64::from(k[0][2]),
        f64::from(k[1][2]),
    );
    let mut m = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let d = f64::from(depth.at(x, y));
            if d <= 0.0 || dyn_t[y * w + x] {
                continue;
            }
            let p = [(x as f64 - cx) / fx * d, (y as f64 - cy) / fy * d, d];
            let q: Vec<f64> = (0..3)
                .map(|i| t[(i, 0)] * p[0] + t[(i, 1)] * p[1] + t[(i, 2)] * p[2] + t[(i, 3)])
                .collect();
            if q[2] <= 0.1 {
                continue;
            }
            let (u, v) = (fx * q[0] / q[2] + cx, fy * q[1] / q[2] + cy);
            if u < 1.0 || v < 1.0 || u > (w - 2) as f64 || v > (h - 2) as f64 {
                continue;
            }
            let (ui, vi) = (u.round() as usize, v.round() as usize);
            let ds = f64::from(src_depth.at(ui, vi));
            if ds > 0.0 && (ds - q[2]).abs() < 0.03 * q[2] && !dyn_s[vi * w + ui] {
                m[y * w + x] = true;
            }
        }
    }
    m
}

fn masked_mean(err: Tensor<4>, mask: &[bool]) -> f64 {
    let v = err.into_data().try_to_vec::<f32>().unwrap();
    let (s, n) = v
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .fold((0.0f64, 0usize), |(s, n), (e, _)| {
            (s + f64::from(*e), n + 1)
        });
    assert!(n > 500, "only {n} valid pixels");
    s / n as f64
}

#[test]
fn gt_depth_and_pose_warp_photometrically_consistent() {
    let dev = Device::flex();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("synth_photometric_v1");
    let config = SynthConfig {
        width: 256,
        height: 80,
        frames: 10,
        lidar: false,
        ..SynthConfig::tiny(21)
    };
    let manifest = ensure_dataset(&dir, &config).unwrap();
    let kitti_root = manifest.kitti_root(&dir);
    let ds = Dataset::new(
        &kitti_root,
        &manifest.split_file(&dir, "train"),
        DatasetConfig::eval(config.width, config.height),
    )
    .unwrap();
    let drive_idx = 0;
    let drive = Drive::new(&config, drive_idx);
    let kitti = KittiRaw::new(&kitti_root, ImageExt::Png);
    let folder = &manifest.drives[drive_idx].folder;
    let poses = read_poses(&kitti_root.join(folder).join("poses.txt")).unwrap();
    let cam_pose = |frame: usize, cam: usize| poses[frame] * rig::camera_to_rig(cam);

    // A left-camera sample in the middle of the drive, with a moving camera.
    let index = ds
        .lines()
        .iter()
        .position(|l| {
            l.side == Side::Left && l.frame >= 3 && drive.trajectory.speeds[l.frame as usize] > 0.5
        })
        .or_else(|| {
            ds.lines()
                .iter()
                .position(|l| l.side == Side::Left && l.frame >= 3)
        })
        .unwrap();
    let sample = ds
        .sample(index, &FrameRequest::symmetric(1, true), 0)
        .unwrap();
    let t = sample.line.frame as usize;
    let k = sample.intrinsics[0];
    let depth = read_depth_png(&kitti.improved_gt_path(folder, t as u32, Side::Left)).unwrap();
    let depth_t = Tensor::<4>::from_data(
        TensorData::new(depth.data.clone(), [1, 1, depth.height, depth.width]),
        &dev,
    );
    let target = tensor(&sample.frame(FrameId::Offset(0)).unwrap().color[0], &dev);
    let dyn_t = drive.render(t, 2).dynamic;
    // MD2's stereo T (0.1 units) is the metric rig baseline scaled by 0.1 / 0.54.
    let stereo_metric = rigid_inverse(&rig::camera_to_rig(3)) * rig::camera_to_rig(2);
    assert!((f64::from(sample.stereo_t[0][3]) - stereo_metric[(0, 3)] * 0.1 / 0.54).abs() < 1e-6);

    for (id, frame, cam) in [
        (FrameId::Offset(-1), t - 1, 2),
        (FrameId::Offset(1), t + 1, 2),
        (FrameId::Stereo, t, 3),
    ] {
        let source = tensor(&sample.frame(id).unwrap().color[0], &dev);
        // Target camera -> source camera.
        let t_true = rigid_inverse(&cam_pose(frame, cam)) * cam_pose(t, 2);
        let side = if cam == 3 { Side::Right } else { Side::Left };
        let src_depth =
            read_depth_png(&kitti.improved_gt_path(folder, frame as u32, side)).unwrap();
        let dyn_s = drive.render(frame, cam).dynamic;
        let mask = valid_mask(&depth, &k.k, &t_true, &src_depth, &dyn_t, &dyn_s);
        let warp = |m: &Mat4| {
            let pred = inverse_warp(
                source.clone(),
                depth_t.clone(),
                mat(m, &dev),
                mat32(&k.k, &dev),
                mat32(&k.inv_k, &dev),
            )
            .unwrap();
            masked_mean(photometric_error(pred, target.clone()).unwrap(), &mask)
        };
        let good = warp(&t_true);
        // Wrong poses: 0.5 m too far forward; 2 degrees of extra yaw.
        let mut fwd = t_true;
        fwd[(2, 3)] -= 0.5;
        let yaw = data::geometry::from_rt(&data::geometry::rot_y(2f64.to_radians()), [0.0; 3]);
        let bad_fwd = warp(&fwd);
        let bad_yaw = warp(&(yaw * t_true));
        println!("{id:?}: true pose {good:.4}, +0.5 m {bad_fwd:.4}, +2 deg yaw {bad_yaw:.4}");
        assert!(
            good < GOOD_POSE_MAX_ERROR,
            "{id:?}: error {good} with the true pose"
        );
        assert!(
            bad_fwd > WRONG_POSE_MIN_RATIO * good,
            "{id:?}: {bad_fwd} vs {good}"
        );
        assert!(
            bad_yaw > WRONG_POSE_MIN_RATIO * good,
            "{id:?}: {bad_yaw} vs {good}"
        );
    }
}
