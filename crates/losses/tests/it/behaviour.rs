//! Behaviour of the loss building blocks beyond PyTorch parity: geometric identities, the
//! per-pixel minimum with validity masks and identity noise, error-induced poses, and typed errors
//! for wrong shapes. Float tolerances are stated per assertion.

use crate::common;

use burn::prelude::*;
use common::{Fixture, assert_close, values};
use losses::{
    BackprojectDepth, CandidateMask, CandidateStack, IDENTITY_NOISE_STD, LossError, NoiseSource,
    POSE_ERROR_ALPHA, PhotometricTarget, Project3D, compose, error_induced, intrinsics_inverse,
    inverse_warp, invert_rigid, min_over_candidates, photometric_error, pinhole_intrinsics,
    smooth_loss, ssim, transformation_from_parameters, upsample_bilinear,
};

fn dev() -> Device {
    Device::flex()
}

fn pose(dev: &Device) -> (Tensor<2>, Tensor<2>) {
    let aa = Tensor::from_data([[0.03f32, -0.02, 0.05], [-0.1, 0.04, 0.0]], dev);
    let tr = Tensor::from_data([[0.1f32, -0.2, 0.3], [0.0, 0.05, -0.4]], dev);
    (aa, tr)
}

#[test]
fn identity_motion_projects_back_onto_the_pixel_grid() {
    let dev = dev();
    let (h, w) = (5, 7);
    let k = pinhole_intrinsics(
        0.58 * w as f64,
        1.92 * h as f64,
        0.5 * w as f64,
        0.5 * h as f64,
        2,
        &dev,
    );
    let inv_k = intrinsics_inverse(k.clone()).unwrap();
    let depth = Tensor::<4>::ones([2, 1, h, w], &dev) * 3.5;
    let points = BackprojectDepth::new(h, w, &dev)
        .unwrap()
        .forward(depth, inv_k)
        .unwrap();
    let eye = Tensor::<2>::eye(4, &dev)
        .unsqueeze_dim::<3>(0)
        .expand([2, 4, 4]);
    let grid = values(
        Project3D::new(h, w)
            .unwrap()
            .forward(points, k, eye)
            .unwrap(),
    );
    for b in 0..2 {
        for y in 0..h {
            for x in 0..w {
                let i = ((b * h + y) * w + x) * 2;
                let (ex, ey) = (
                    2.0 * x as f32 / (w - 1) as f32 - 1.0,
                    2.0 * y as f32 / (h - 1) as f32 - 1.0,
                );
                // 1e-7 relative from the projection epsilon, plus float32 round-off.
                assert!(
                    (grid[i] - ex).abs() < 1e-5 && (grid[i + 1] - ey).abs() < 1e-5,
                    "pixel ({x}, {y})"
                );
            }
        }
    }
}

#[test]
fn rigid_inverse_matches_inverted_parameters_and_composes_to_identity() {
    let dev = dev();
    let (aa, tr) = pose(&dev);
    let fwd = transformation_from_parameters(aa.clone(), tr.clone(), false).unwrap();
    let inv = transformation_from_parameters(aa, tr, true).unwrap();
    assert_close(
        "invert_rigid",
        invert_rigid(fwd.clone()).unwrap(),
        inv.clone(),
        1e-6,
    );
    let eye = Tensor::<2>::eye(4, &dev)
        .unsqueeze_dim::<3>(0)
        .expand([2, 4, 4]);
    assert_close("T⁻¹·T", compose(inv, fwd).unwrap(), eye, 1e-6);
}

#[test]
fn zero_axis_angle_is_identity_rotation_with_finite_gradient() {
    let dev = dev().autodiff();
    let aa = Tensor::<2>::zeros([1, 3], &dev).require_grad();
    let tr = Tensor::<2>::zeros([1, 3], &dev);
    let t = transformation_from_parameters(aa.clone(), tr, false).unwrap();
    let eye = Tensor::<2>::eye(4, &dev).unsqueeze_dim::<3>(0);
    assert_close("R(0)", t.clone(), eye, 1e-7);
    let g = t.sum().backward();
    assert!(values(aa.grad(&g).unwrap()).iter().all(|v| v.is_finite()));
}

#[test]
fn intrinsics_inverse_matches_numpy_pinv() {
    let dev = dev();
    let f = Fixture::load("warp.safetensors");
    let inv = intrinsics_inverse(f.tensor("k", &dev)).unwrap();
    assert_close("inv_k", inv, f.tensor("inv_k", &dev), 1e-6);
}

#[test]
fn ssim_of_identical_images_is_zero_and_smoothness_of_constant_disparity_is_zero() {
    let dev = dev();
    let x = Tensor::<4>::random(
        [1, 3, 6, 9],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &dev,
    );
    let worst = values(ssim(x.clone(), x.clone()).unwrap())
        .iter()
        .fold(0.0f32, |m, v| m.max(v.abs()));
    // The target's statistics are summed in another order than x's, in f32: the ratio is 1 to
    // about 20 ulps (1.2e-6 was seen once in 60 random draws), not exactly.
    assert!(
        worst < 1e-5,
        "SSIM dissimilarity of x with itself: {worst:e}"
    );
    let disp = Tensor::<4>::ones([1, 1, 6, 9], &dev) * 0.3;
    assert!(values(smooth_loss(disp, x).unwrap())[0].abs() < 1e-7);
}

#[test]
fn one_photometric_target_serves_many_reconstructions_and_gets_no_gradient() {
    let dev = Device::flex().autodiff();
    // Deterministic images in [0, 1] that differ per seed.
    let rand = |seed: u64| {
        let v: Vec<f32> = (0..2 * 3 * 5 * 8)
            .map(|i| ((i as f32 * 0.37 + seed as f32 * 1.3).sin() + 1.0) / 2.0)
            .collect();
        Tensor::<4>::from_data(burn::tensor::TensorData::new(v, [2, 3, 5, 8]), &dev)
    };
    let y = rand(1).require_grad();
    let target = PhotometricTarget::new(y.clone()).unwrap();
    let xs: Vec<Tensor<4>> = (2..5).map(|seed| rand(seed).require_grad()).collect();
    let mut total = None;
    for x in &xs {
        let shared = target.error(x.clone()).unwrap();
        let fresh = photometric_error(x.clone(), y.clone()).unwrap();
        // Same operations in the same order: equal to the last bit.
        assert_eq!(values(shared.clone()), values(fresh));
        let m = shared.mean();
        total = Some(total.map_or(m.clone(), |t: Tensor<1>| t + m));
    }
    // One backward for all comparisons, as in a training step (burn keeps no graph across two).
    let grads = total.expect("three terms").backward();
    for x in &xs {
        assert!(
            x.grad(&grads).is_some(),
            "each reconstruction gets a gradient"
        );
    }
    assert!(y.grad(&grads).is_none(), "the target is data: no gradient");
    // A reconstruction of another shape is refused with the target's shape in the message.
    let err = target
        .error(Tensor::<4>::zeros([2, 3, 5, 7], &dev))
        .unwrap_err()
        .to_string();
    assert!(err.contains("[2, 3, 5, 8]"), "{err}");
}

#[test]
fn upsampling_to_the_same_size_is_the_identity() {
    let dev = dev();
    let x = Tensor::<4>::random(
        [2, 1, 4, 5],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &dev,
    );
    assert_close(
        "same size",
        upsample_bilinear(x.clone(), [4, 5]).unwrap(),
        x,
        0.0,
    );
}

#[test]
fn invalid_candidates_never_win_and_only_the_winner_gets_gradient() {
    let dev = dev().autodiff();
    // B = 2, N = 3, 1x2 pixels. Sample 0 lacks candidate 0 (the smallest everywhere);
    // sample 1 lacks candidate 2.
    let c = Tensor::<4>::from_data(
        [
            [[[0.0f32, 0.0]], [[0.5, 0.2]], [[0.3, 0.4]]],
            [[[0.6, 0.1]], [[0.5, 0.2]], [[0.0, 0.0]]],
        ],
        &dev,
    )
    .require_grad();
    let mask =
        CandidateMask::from_rows(&[vec![false, true, true], vec![true, true, false]]).unwrap();
    let out = min_over_candidates(c.clone(), &mask).unwrap();
    assert_eq!(values(out.min.clone()), vec![0.3, 0.2, 0.5, 0.1]);
    let idx: Vec<i64> = out
        .argmin
        .into_data()
        .convert::<i64>()
        .try_into_vec()
        .unwrap();
    assert_eq!(idx, vec![2, 1, 1, 0]);
    let g = values(c.grad(&out.min.sum().backward()).unwrap());
    #[rustfmt::skip]
    assert_eq!(g, vec![0.0, 0.0, 0.0, 1.0, 1.0, 0.0,   0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    assert!(matches!(
        CandidateMask::from_rows(&[vec![true, false], vec![false, false]]),
        Err(LossError::NoValidCandidate { sample: 1, .. })
    ));
}

/// A stack of one reprojection map and two identical identity maps, with noise maps 0 and
/// `map_b`.
fn stack(dev: &Device, map_b: usize) -> CandidateStack {
    let v: Vec<f32> = (0..24).map(|i| ((i * 37) % 23) as f32 / 23.0).collect();
    let base = Tensor::<4>::from_data(TensorData::new(v, [2, 1, 3, 4]), dev);
    let mut s = CandidateStack::new();
    s.push(base.clone() + 1.0, &[true, true]).unwrap();
    s.push_identity(0, base.clone(), &[true, true]).unwrap();
    s.push_identity(map_b, base, &[true, false]).unwrap();
    s
}

#[test]
fn identity_noise_is_deterministic_independent_per_map_and_shared_within_one() {
    let dev = dev();
    let seeded = NoiseSource::Seeded { seed: 11 };
    // Distinct noise maps: two identical identity maps get different noise, so both can win.
    let a = stack(&dev, 1).minimum(&seeded).unwrap();
    let b = stack(&dev, 1).minimum(&seeded).unwrap();
    let (ia, ib): (Vec<i64>, Vec<i64>) = (
        a.argmin
            .clone()
            .into_data()
            .convert::<i64>()
            .try_into_vec()
            .unwrap(),
        b.argmin
            .into_data()
            .convert::<i64>()
            .try_into_vec()
            .unwrap(),
    );
    assert_eq!(ia, ib, "same seed, same winners");
    assert_eq!(
        values(a.min.clone()),
        values(b.min),
        "same seed, bit-identical minimum"
    );
    let sample0 = &ia[..12];
    assert!(
        sample0.contains(&1) && sample0.contains(&2),
        "independent noise: both identity terms win somewhere: {sample0:?}"
    );
    // Sample 1 does not have candidate 2.
    assert!(!ia[12..].contains(&2));
    assert!(values(a.identity_won().float()).iter().all(|v| *v == 1.0));
    // One shared map (both terms on map 0): equal noise, so ties go to the first identity term.
    let g = stack(&dev, 0).minimum(&seeded).unwrap();
    let ig: Vec<i64> = g
        .argmin
        .into_data()
        .convert::<i64>()
        .try_into_vec()
        .unwrap();
    assert!(ig.iter().all(|i| *i == 1), "{ig:?}");
    // Only the first-seen order of the maps matters, not their numbers.
    let g2 = stack(&dev, 5).minimum(&seeded).unwrap();
    let ig2: Vec<i64> = g2
        .argmin
        .into_data()
        .convert::<i64>()
        .try_into_vec()
        .unwrap();
    assert_eq!(ig2, ia);
    // Noise magnitude: the minimum is within a few sigma of the clean identity map.
    let off = stack(&dev, 1).minimum(&NoiseSource::Off).unwrap();
    for (n, c) in values(a.min).iter().zip(values(off.min)) {
        assert!(
            (n - c).abs() < 6.0 * IDENTITY_NOISE_STD as f32,
            "{n} vs {c}"
        );
    }
}

#[test]
fn explicit_identity_noise_is_added_scaled() {
    let dev = dev();
    // Noise that makes term 2 win everywhere in sample 0 and term 1 in sample 1.
    let mut v = vec![0f32; 2 * 2 * 12];
    for (i, x) in v.iter_mut().enumerate() {
        let (b, m) = (i / 24, (i / 12) % 2);
        *x = if (b == 0) == (m == 1) { -1.0 } else { 1.0 };
    }
    let noise = Tensor::<4>::from_data(TensorData::new(v, [2, 2, 3, 4]), &dev);
    let r = stack(&dev, 1)
        .minimum(&NoiseSource::Explicit(Box::new(noise)))
        .unwrap();
    let idx: Vec<i64> = r
        .argmin
        .into_data()
        .convert::<i64>()
        .try_into_vec()
        .unwrap();
    assert!(
        idx[..12].iter().all(|i| *i == 2) && idx[12..].iter().all(|i| *i == 1),
        "{idx:?}"
    );
    let wrong = Tensor::<4>::zeros([2, 3, 3, 4], &dev);
    assert!(matches!(
        stack(&dev, 0).minimum(&NoiseSource::Explicit(Box::new(wrong))),
        Err(LossError::Shape { .. })
    ));
}

#[test]
fn error_induced_pose_divides_translation_and_is_detached() {
    let dev = dev().autodiff();
    let (aa, tr) = pose(&dev);
    let (aa, tr) = (aa.require_grad(), tr.require_grad());
    let t = transformation_from_parameters(aa.clone(), tr.clone(), false).unwrap();
    let e = error_induced(t.clone(), POSE_ERROR_ALPHA).unwrap();
    let (tv, ev) = (values(t.clone()), values(e.clone()));
    for (i, (a, b)) in tv.iter().zip(&ev).enumerate() {
        let (row, col) = ((i / 4) % 4, i % 4);
        let want = if col == 3 && row < 3 {
            a / POSE_ERROR_ALPHA as f32
        } else {
            *a
        };
        assert!((b - want).abs() <= 1e-7, "entry {i}: {b} vs {want}");
    }
    // Depth still gets a gradient through the error-induced warp; the pose does not.
    let (h, w) = (4, 6);
    let k = pinhole_intrinsics(4.0, 8.0, 3.0, 2.0, 2, &dev);
    let inv_k = intrinsics_inverse(k.clone()).unwrap();
    let depth = (Tensor::<4>::ones([2, 1, h, w], &dev) * 2.0).require_grad();
    let src = Tensor::<4>::random(
        [2, 3, h, w],
        burn::tensor::Distribution::Uniform(0.0, 1.0),
        &dev,
    );
    let g = inverse_warp(src, depth.clone(), e, k, inv_k)
        .unwrap()
        .sum()
        .backward();
    assert!(values(depth.grad(&g).unwrap()).iter().any(|v| *v != 0.0));
    assert!(aa.grad(&g).is_none() && tr.grad(&g).is_none());
    assert!(matches!(
        error_induced(t, 0.0),
        Err(LossError::Value { arg: "alpha", .. })
    ));
}

#[test]
fn wrong_shapes_are_typed_errors() {
    let dev = dev();
    let k = pinhole_intrinsics(4.0, 8.0, 3.0, 2.0, 2, &dev);
    let src = Tensor::<4>::zeros([2, 3, 4, 6], &dev);
    let depth = Tensor::<4>::ones([2, 1, 4, 6], &dev);
    let eye = Tensor::<2>::eye(4, &dev)
        .unsqueeze_dim::<3>(0)
        .expand([2, 4, 4]);
    // Depth of another size than the source.
    let bad_depth = Tensor::<4>::ones([2, 1, 4, 5], &dev);
    let err = inverse_warp(src.clone(), bad_depth, eye.clone(), k.clone(), k.clone()).unwrap_err();
    assert!(
        matches!(err, LossError::Shape { arg: "source", .. }),
        "{err}"
    );
    // 3x3 intrinsics.
    let k3 = Tensor::<3>::zeros([2, 3, 3], &dev);
    let err = inverse_warp(src.clone(), depth.clone(), eye.clone(), k.clone(), k3).unwrap_err();
    assert!(
        matches!(err, LossError::Shape { arg: "inv_k", .. }),
        "{err}"
    );
    println!("{err}");
    // Batch sizes that disagree.
    let err = inverse_warp(src, depth, eye.narrow(0, 0, 1), k.clone(), k).unwrap_err();
    assert!(matches!(err, LossError::Shape { arg: "t", .. }), "{err}");
    let err = ssim(
        Tensor::zeros([1, 3, 4, 4], &dev),
        Tensor::zeros([1, 3, 4, 5], &dev),
    )
    .unwrap_err();
    assert!(matches!(err, LossError::Shape { arg: "y", .. }), "{err}");
    let err = transformation_from_parameters(
        Tensor::zeros([2, 3], &dev),
        Tensor::zeros([2, 4], &dev),
        false,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            LossError::Shape {
                arg: "translation",
                ..
            }
        ),
        "{err}"
    );
    assert!(CandidateStack::new().minimum(&NoiseSource::Off).is_err());
}
