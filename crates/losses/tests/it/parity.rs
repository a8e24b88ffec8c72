//! Parity with Monodepth2's `layers.py` and torch (`grid_sample`, `F.interpolate`): forward values
//! and gradients on flex, forward values with burn's own ops on flex (`kernels::with_burn_ops`, the path
//! other backends take). Fixtures: `tests/fixtures/losses/*.safetensors`
//! from `tests/fixtures/make_loss_fixtures.py` (float64 reference maths, stored as float32).
//! Tolerance: `|got − want| ≤ 1e-4 · (1 + |want|)` everywhere.

use crate::common;

use burn::prelude::*;
use common::{Fixture, PARITY_TOL, assert_close};
use losses::{
    BackprojectDepth, Project3D, inverse_warp, photometric_error, rot_from_axisangle,
    sample_bilinear_border, smooth_loss, ssim, transformation_from_parameters, upsample_bilinear,
};

fn flex_ad() -> Device {
    Device::flex().autodiff()
}

fn check_geometry(dev: &Device) {
    let f = Fixture::load("geometry.safetensors");
    let aa = f.tensor::<2>("axisangle", dev);
    let tr = f.tensor::<2>("translation", dev);
    let rot = rot_from_axisangle(aa.clone()).unwrap();
    assert_close("rot", rot, f.tensor("rot", dev), PARITY_TOL);
    let fwd = transformation_from_parameters(aa.clone(), tr.clone(), false).unwrap();
    assert_close("t_forward", fwd, f.tensor("t_forward", dev), PARITY_TOL);
    let inv = transformation_from_parameters(aa, tr, true).unwrap();
    assert_close("t_inverted", inv, f.tensor("t_inverted", dev), PARITY_TOL);
}

#[test]
fn geometry_matches_monodepth2_flex() {
    check_geometry(&Device::flex());
}

#[test]
fn geometry_matches_monodepth2_burn_ops() {
    kernels::with_burn_ops(|| check_geometry(&Device::flex()));
}

/// Back-projection, projection, sampling and pe of one warp, every intermediate checked.
pub(crate) fn warp_forward(f: &Fixture, dev: &Device) {
    let (k, inv_k): (Tensor<3>, Tensor<3>) = (f.tensor("k", dev), f.tensor("inv_k", dev));
    let depth: Tensor<4> = f.tensor("depth", dev);
    let [b, _, h, w] = depth.dims();
    let t = transformation_from_parameters(
        f.tensor("axisangle", dev),
        f.tensor("translation", dev),
        false,
    )
    .unwrap();
    assert_close("t", t.clone(), f.tensor("t", dev), PARITY_TOL);
    let points = BackprojectDepth::new(h, w, dev)
        .unwrap()
        .forward(depth, inv_k)
        .unwrap();
    assert_close(
        "cam_points",
        points.clone(),
        f.tensor("cam_points", dev),
        PARITY_TOL,
    );
    let grid = Project3D::new(h, w).unwrap().forward(points, k, t).unwrap();
    assert_eq!(grid.dims(), [b, h, w, 2]);
    assert_close(
        "pix_coords",
        grid.clone(),
        f.tensor("pix_coords", dev),
        PARITY_TOL,
    );
    let warped = sample_bilinear_border(f.tensor("source", dev), grid).unwrap();
    assert_close(
        "warped",
        warped.clone(),
        f.tensor("warped", dev),
        PARITY_TOL,
    );
    let pe = photometric_error(warped, f.tensor("target", dev)).unwrap();
    assert_close("pe", pe.clone(), f.tensor("pe", dev), PARITY_TOL);
    let loss = pe.mean();
    assert_close("loss", loss, f.tensor("loss", dev), PARITY_TOL);
}

#[test]
fn warp_forward_matches_monodepth2_burn_ops() {
    kernels::with_burn_ops(|| warp_forward(&Fixture::load("warp.safetensors"), &Device::flex()));
}

#[test]
fn warp_forward_and_gradients_match_monodepth2_flex() {
    let dev = flex_ad();
    let f = Fixture::load("warp.safetensors");
    warp_forward(&f, &dev);
    warp_gradients(&f, &dev);
}

/// The whole chain through `inverse_warp` with the leaves tracked: the loss and the gradients
/// of source, depth, axis-angle and translation (`dev` an autodiff device; shared with the wgpu
/// test).
pub(crate) fn warp_gradients(f: &Fixture, dev: &Device) {
    let dev = dev.clone();
    let source = f.tensor::<4>("source", &dev).require_grad();
    let depth = f.tensor::<4>("depth", &dev).require_grad();
    let aa = f.tensor::<2>("axisangle", &dev).require_grad();
    let tr = f.tensor::<2>("translation", &dev).require_grad();
    let t = transformation_from_parameters(aa.clone(), tr.clone(), false).unwrap();
    let warped = inverse_warp(
        source.clone(),
        depth.clone(),
        t,
        f.tensor("k", &dev),
        f.tensor("inv_k", &dev),
    )
    .unwrap();
    let loss = photometric_error(warped, f.tensor("target", &dev))
        .unwrap()
        .mean();
    assert_close(
        "loss (inverse_warp)",
        loss.clone(),
        f.tensor("loss", &dev),
        PARITY_TOL,
    );
    let grads = loss.backward();
    let plain = Device::flex();
    assert_close(
        "grad source",
        source.grad(&grads).unwrap(),
        f.tensor("grad_source", &plain),
        PARITY_TOL,
    );
    assert_close(
        "grad depth",
        depth.grad(&grads).unwrap(),
        f.tensor("grad_depth", &plain),
        PARITY_TOL,
    );
    assert_close(
        "grad axisangle",
        aa.grad(&grads).unwrap(),
        f.tensor("grad_axisangle", &plain),
        PARITY_TOL,
    );
    assert_close(
        "grad translation",
        tr.grad(&grads).unwrap(),
        f.tensor("grad_translation", &plain),
        PARITY_TOL,
    );
}

fn check_grid_sample(dev: &Device, grads: bool) {
    let f = Fixture::load("grid_sample.safetensors");
    let x = f.tensor::<4>("x", dev);
    let grid = f.tensor::<4>("grid", dev);
    let (x, grid) = if grads {
        (x.require_grad(), grid.require_grad())
    } else {
        (x, grid)
    };
    let y = sample_bilinear_border(x.clone(), grid.clone()).unwrap();
    assert_close("grid_sample y", y.clone(), f.tensor("y", dev), PARITY_TOL);
    if grads {
        let g = (y * f.tensor::<4>("weight", dev)).sum().backward();
        let plain = Device::flex();
        assert_close(
            "grid_sample grad x",
            x.grad(&g).unwrap(),
            f.tensor("grad_x", &plain),
            PARITY_TOL,
        );
        assert_close(
            "grid_sample grad grid",
            grid.grad(&g).unwrap(),
            f.tensor("grad_grid", &plain),
            PARITY_TOL,
        );
    }
}

#[test]
fn grid_sample_border_matches_torch_flex() {
    check_grid_sample(&flex_ad(), true);
}

#[test]
fn grid_sample_border_matches_torch_burn_ops() {
    kernels::with_burn_ops(|| check_grid_sample(&Device::flex(), false));
}

/// SSIM and pe, with their gradients when `grads` (`dev` then an autodiff device; shared
/// with the wgpu test).
pub(crate) fn check_ssim(dev: &Device, grads: bool) {
    let f = Fixture::load("ssim.safetensors");
    let x = f.tensor::<4>("x", dev);
    let x = if grads { x.require_grad() } else { x };
    let y = f.tensor::<4>("y", dev);
    let s = ssim(x.clone(), y.clone()).unwrap();
    assert_close("ssim", s.clone(), f.tensor("ssim", dev), PARITY_TOL);
    let pe_x = f.tensor::<4>("x", dev);
    let pe_x = if grads { pe_x.require_grad() } else { pe_x };
    let pe = photometric_error(pe_x.clone(), y).unwrap();
    assert_close("pe", pe.clone(), f.tensor("pe", dev), PARITY_TOL);
    if grads {
        let plain = Device::flex();
        let g = (s * f.tensor::<4>("weight", dev)).sum().backward();
        assert_close(
            "ssim grad x",
            x.grad(&g).unwrap(),
            f.tensor("grad_x", &plain),
            PARITY_TOL,
        );
        let g = (pe * f.tensor::<4>("pe_weight", dev)).sum().backward();
        assert_close(
            "pe grad x",
            pe_x.grad(&g).unwrap(),
            f.tensor("pe_grad_x", &plain),
            PARITY_TOL,
        );
    }
}

#[test]
fn ssim_and_pe_match_monodepth2_flex() {
    check_ssim(&flex_ad(), true);
}

#[test]
fn ssim_and_pe_match_monodepth2_burn_ops() {
    kernels::with_burn_ops(|| check_ssim(&Device::flex(), false));
}

fn check_smoothness(dev: &Device, grads: bool) {
    let f = Fixture::load("smoothness.safetensors");
    let disp = f.tensor::<4>("disp", dev);
    let disp = if grads { disp.require_grad() } else { disp };
    let loss = smooth_loss(disp.clone(), f.tensor("img", dev)).unwrap();
    assert_close(
        "smooth loss",
        loss.clone(),
        f.tensor("loss", dev),
        PARITY_TOL,
    );
    if grads {
        let g = loss.backward();
        assert_close(
            "smooth grad disp",
            disp.grad(&g).unwrap(),
            f.tensor("grad_disp", &Device::flex()),
            PARITY_TOL,
        );
    }
}

#[test]
fn smoothness_matches_monodepth2_flex() {
    check_smoothness(&flex_ad(), true);
}

#[test]
fn smoothness_matches_monodepth2_burn_ops() {
    kernels::with_burn_ops(|| check_smoothness(&Device::flex(), false));
}

/// Upsampling is differentiable on every backend (matrix products, the same ops everywhere);
/// the wgpu test checks it on a second backend.
pub(crate) fn check_upsample(dev: &Device) {
    let f = Fixture::load("upsample.safetensors");
    for name in ["x2", "x4", "odd"] {
        let x = f.tensor::<4>(&format!("{name}_x"), dev).require_grad();
        let want_y: Tensor<4> = f.tensor(&format!("{name}_y"), dev);
        let [_, _, h, w] = want_y.dims();
        let y = upsample_bilinear(x.clone(), [h, w]).unwrap();
        assert_close(&format!("upsample {name}"), y.clone(), want_y, PARITY_TOL);
        let g = (y * f.tensor::<4>(&format!("{name}_weight"), dev))
            .sum()
            .backward();
        let want_g: Tensor<4> = f.tensor(&format!("{name}_grad_x"), &Device::flex());
        let got_g = Tensor::<4>::from_data(x.grad(&g).unwrap().into_data(), &Device::flex());
        assert_close(&format!("upsample {name} grad"), got_g, want_g, PARITY_TOL);
    }
}

#[test]
fn upsample_matches_torch_interpolate_flex() {
    check_upsample(&flex_ad());
}
