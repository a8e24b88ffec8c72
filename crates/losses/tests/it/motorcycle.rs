//! A real image pair: the Middlebury 2014 Motorcycle stereo pair (from the scikit-image wheel; a
//! 192x128 crop at 1/8 of full size with its ground-truth disparity, written by
//! `tests/fixtures/make_loss_fixtures.py`). Warping the right image into the left with depth
//! `Z = f·B / (d + doffs)` and the stereo motion (translation `−B` along x) must reproduce the
//! left image far better than the unwarped right image does.

use crate::common;

use burn::prelude::*;
use common::Fixture;
use losses::{
    InverseWarp, intrinsics_inverse, photometric_error, pinhole_intrinsics,
    transformation_from_parameters,
};

/// `[1, 3, H, W]` in `[0, 1]` from an `[H, W, 3]` uint8 image.
fn image(f: &Fixture, key: &str, dev: &Device) -> Tensor<4> {
    let (v, shape) = f.u8(key);
    let (h, w) = (shape[0], shape[1]);
    let v: Vec<f32> = v.iter().map(|p| *p as f32 / 255.0).collect();
    Tensor::<3>::from_data(TensorData::new(v, [h, w, 3]), dev)
        .permute([2, 0, 1])
        .unsqueeze_dim(0)
}

fn masked_mean(x: Tensor<4>, mask: &[bool]) -> f64 {
    let v = common::values(x);
    let (sum, n) = v
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .fold((0f64, 0usize), |(s, n), (x, _)| (s + *x as f64, n + 1));
    sum / n as f64
}

#[test]
fn stereo_warp_reconstructs_the_left_image() {
    let dev = Device::flex();
    let f = Fixture::load("motorcycle.safetensors");
    let left = image(&f, "left", &dev);
    let right = image(&f, "right", &dev);
    let (disp, shape) = f.f32("disp");
    let (h, w) = (shape[0], shape[1]);
    let (calib, _) = f.f32("calib");
    let (fx, cx, cy, doffs, baseline) = (
        calib[0] as f64,
        calib[1] as f64,
        calib[2] as f64,
        calib[3] as f64,
        calib[4] as f64,
    );
    let (reference, _) = f.f32("reference");

    let depth: Vec<f32> = disp
        .iter()
        .map(|d| {
            if *d > 0.0 {
                (fx * baseline / (*d as f64 + doffs)) as f32
            } else {
                1.0
            }
        })
        .collect();
    let depth = Tensor::<4>::from_data(TensorData::new(depth, [1, 1, h, w]), &dev);
    let k = pinhole_intrinsics(fx, fx, cx, cy, 1, &dev);
    let inv_k = intrinsics_inverse(k.clone()).unwrap();
    // Left camera -> right camera: the right camera sits B to the right, so points move by -B.
    let zero = Tensor::<2>::zeros([1, 3], &dev);
    let tr = Tensor::<2>::from_data(
        TensorData::new(vec![-baseline as f32, 0.0, 0.0], [1, 3]),
        &dev,
    );
    let t = transformation_from_parameters(zero, tr, false).unwrap();

    let warper = InverseWarp::new(h, w, &dev).unwrap();
    let points = warper.points(depth, inv_k).unwrap();
    let grid = warper.grid(points.clone(), t.clone(), k.clone()).unwrap();
    let warped = warper.warp_points(right.clone(), points, t, k).unwrap();

    // Pixels with ground truth whose match lies inside the right crop.
    let gx = common::values(grid.narrow(3, 0, 1));
    let mask: Vec<bool> = disp
        .iter()
        .zip(&gx)
        .map(|(d, x)| *d > 0.0 && *x >= -1.0)
        .collect();
    let valid = mask.iter().filter(|m| **m).count();
    assert!(valid > h * w / 2, "only {valid} of {} pixels valid", h * w);

    let grey = |x: Tensor<4>| x.mean_dim(1) * 255.0;
    let l1_warp = masked_mean((grey(warped.clone()) - grey(left.clone())).abs(), &mask);
    let l1_id = masked_mean((grey(right.clone()) - grey(left.clone())).abs(), &mask);
    let pe_warp = masked_mean(photometric_error(warped, left.clone()).unwrap(), &mask);
    let pe_id = masked_mean(photometric_error(right, left).unwrap(), &mask);
    println!(
        "motorcycle {h}x{w}, {valid} px: grey L1 warp {l1_warp:.2} vs identity {l1_id:.2}; pe warp {pe_warp:.4} vs identity {pe_id:.4}"
    );

    // Same numbers as torch on the same data (grid_sample + Monodepth2 layers), within 1e-3 rel.
    for (what, got, want) in [
        ("grey L1 warp", l1_warp, reference[0]),
        ("grey L1 identity", l1_id, reference[1]),
        ("pe warp", pe_warp, reference[2]),
        ("pe identity", pe_id, reference[3]),
    ] {
        let want = want as f64;
        assert!(
            (got - want).abs() <= 1e-3 * want,
            "{what}: {got} vs torch {want}"
        );
    }
    // The clear margin: torch gives 10.85 vs 55.90 grey levels and 0.131 vs 0.400 pe.
    assert!(
        l1_warp < 0.3 * l1_id,
        "grey L1 warp {l1_warp} not far below identity {l1_id}"
    );
    assert!(
        pe_warp < 0.5 * pe_id,
        "pe warp {pe_warp} not far below identity {pe_id}"
    );
}
