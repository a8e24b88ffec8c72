//! Finite-difference check of the whole photometric loss of a warp,
//! `L = mean pe(inverse_warp(I_s, D, T(v, t), K, K⁻¹), I_t)`, with respect to the depth map and
//! the six pose parameters (axis-angle `v`, translation `t`).
//!
//! Runs in float64 on flex (the device's default float type is set to f64 for this test binary, which is
//! why this file is a binary of its own and not a module of `tests/it`: the setting is per process),
//! with central differences of step `1e-6`: at that step the piecewise-bilinear sampling is
//! crossed by a kink with negligible probability, so autodiff and finite differences agree to
//! `1e-5` relative (stated tolerance below).

use std::sync::Once;

use burn::prelude::*;
use burn::tensor::FloatDType;
use losses::{
    intrinsics_inverse, inverse_warp, photometric_error, pinhole_intrinsics,
    transformation_from_parameters,
};

const H: usize = 12;
const W: usize = 16;
const STEP: f64 = 1e-6;
/// `|autodiff − fd| ≤ TOL · (|fd| + 1e-3 · max|grad|) + 10 · ε_f64 · |L| / STEP`, the last term
/// bounding the round-off of the central difference itself.
const TOL: f64 = 1e-5;

fn device() -> Device {
    static F64: Once = Once::new();
    let mut dev = Device::flex();
    F64.call_once(|| {
        dev.configure(FloatDType::F64)
            .expect("flex device settings are configured before any tensor exists");
    });
    dev
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data()
        .convert::<f64>()
        .try_into_vec::<f64>()
        .unwrap()
}

/// A smooth textured target, a source that is the target seen from a slightly moved camera (any
/// smooth image works: only derivatives are compared), and a smooth depth map.
fn scene(dev: &Device) -> (Tensor<4>, Tensor<4>, Vec<f64>) {
    let img = |phase: f64| -> Vec<f64> {
        let mut v = Vec::with_capacity(3 * H * W);
        for c in 0..3 {
            for y in 0..H {
                for x in 0..W {
                    let (xf, yf, cf) = (x as f64, y as f64, c as f64);
                    v.push(
                        0.5 + 0.3
                            * (0.7 * xf + 0.4 * yf + phase + cf).sin()
                            * (0.3 * yf - 0.2 * xf + cf).cos(),
                    );
                }
            }
        }
        v
    };
    let target = Tensor::from_data(TensorData::new(img(0.0), [1, 3, H, W]), dev);
    let source = Tensor::from_data(TensorData::new(img(0.6), [1, 3, H, W]), dev);
    let depth: Vec<f64> = (0..H * W)
        .map(|i| 3.0 + 1.5 * ((i % W) as f64 * 0.3).sin() + 0.8 * ((i / W) as f64 * 0.4).cos())
        .collect();
    (target, source, depth)
}

fn loss(
    dev: &Device,
    target: &Tensor<4>,
    source: &Tensor<4>,
    depth: Tensor<4>,
    aa: Tensor<2>,
    tr: Tensor<2>,
) -> Tensor<1> {
    let k = pinhole_intrinsics(
        0.58 * W as f64,
        1.92 * H as f64,
        0.5 * W as f64,
        0.5 * H as f64,
        1,
        dev,
    );
    let inv_k = intrinsics_inverse(k.clone()).unwrap();
    let t = transformation_from_parameters(aa, tr, false).unwrap();
    let warped = inverse_warp(source.clone(), depth, t, k, inv_k).unwrap();
    photometric_error(warped, target.clone()).unwrap().mean()
}

#[test]
fn warp_photometric_loss_gradients_match_finite_differences() {
    let plain = device();
    let dev = plain.clone().autodiff();
    let (target, source, depth0) = scene(&dev);
    let pose0 = [0.02, -0.03, 0.01, 0.15, -0.05, 0.1];
    let t1 = |v: &[f64], shape: [usize; 2]| {
        Tensor::<2>::from_data(TensorData::new(v.to_vec(), shape), &dev)
    };
    let t4 = |v: &[f64]| Tensor::<4>::from_data(TensorData::new(v.to_vec(), [1, 1, H, W]), &dev);
    let eval = |d: &[f64], p: &[f64]| -> f64 {
        values(loss(
            &dev,
            &target,
            &source,
            t4(d),
            t1(&p[..3], [1, 3]),
            t1(&p[3..], [1, 3]),
        ))[0]
    };
    // Autodiff.
    let depth = t4(&depth0).require_grad();
    let aa = t1(&pose0[..3], [1, 3]).require_grad();
    let tr = t1(&pose0[3..], [1, 3]).require_grad();
    let l = loss(
        &dev,
        &target,
        &source,
        depth.clone(),
        aa.clone(),
        tr.clone(),
    );
    assert_eq!(
        l.dtype(),
        burn::tensor::DType::F64,
        "the check must run in float64"
    );
    let g = l.clone().backward();
    let g_depth = values(depth.grad(&g).unwrap());
    let mut g_pose = values(aa.grad(&g).unwrap());
    g_pose.extend(values(tr.grad(&g).unwrap()));

    let fd_noise = 10.0 * f64::EPSILON * values(l.clone())[0].abs() / STEP;
    let check = |what: String, ad: f64, fd: f64, scale: f64| {
        let err = (ad - fd).abs();
        let tol = TOL * (fd.abs() + 1e-3 * scale) + fd_noise;
        assert!(
            err <= tol,
            "{what}: autodiff {ad:.9e} vs finite difference {fd:.9e} (tolerance {tol:.1e})"
        );
    };
    let pose_scale = g_pose.iter().fold(0f64, |m, v| m.max(v.abs()));
    assert!(pose_scale > 1e-3, "pose gradient is degenerate: {g_pose:?}");
    for i in 0..6 {
        let (mut p, mut m) = (pose0, pose0);
        p[i] += STEP;
        m[i] -= STEP;
        let fd = (eval(&depth0, &p) - eval(&depth0, &m)) / (2.0 * STEP);
        check(format!("pose parameter {i}"), g_pose[i], fd, pose_scale);
    }
    let depth_scale = g_depth.iter().fold(0f64, |m, v| m.max(v.abs()));
    assert!(depth_scale > 0.0, "depth gradient is all zero");
    // Every 7th pixel (27 pixels spread over the image, borders included).
    for i in (0..H * W).step_by(7) {
        let (mut p, mut m) = (depth0.clone(), depth0.clone());
        p[i] += STEP;
        m[i] -= STEP;
        let fd = (eval(&p, &pose0) - eval(&m, &pose0)) / (2.0 * STEP);
        check(format!("depth pixel {i}"), g_depth[i], fd, depth_scale);
    }
}
