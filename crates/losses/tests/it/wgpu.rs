//! Parity of the warp (forward and gradients) and of SSIM / pe on wgpu against the same PyTorch
//! fixtures as `parity.rs`, tolerance `1e-4 · (1 + |want|)`. Also checks that disparity
//! upsampling has a backward pass there (burn's bilinear `interpolate` has none on wgpu).
//!
//! Only built with `--features wgpu`; lavapipe compiles kernels slowly, so the shapes are small:
//! `cargo test -p losses --features wgpu wgpu`.
#![cfg(feature = "wgpu")]

use crate::common::{Fixture, PARITY_TOL, assert_close};
use burn::prelude::*;
use losses::{
    inverse_warp, photometric_error, ssim, transformation_from_parameters, upsample_bilinear,
};

#[test]
fn warp_ssim_and_upsample_match_torch_on_wgpu() {
    let dev = test_support::wgpu_device(|| Device::wgpu(Default::default())).autodiff();
    let host = Device::flex();

    let f = Fixture::load("warp.safetensors");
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
    assert_close(
        "warped",
        warped.clone(),
        f.tensor("warped", &dev),
        PARITY_TOL,
    );
    let pe = photometric_error(warped, f.tensor("target", &dev)).unwrap();
    assert_close("pe", pe.clone(), f.tensor("pe", &dev), PARITY_TOL);
    let g = pe.mean().backward();
    assert_close(
        "grad source",
        source.grad(&g).unwrap(),
        f.tensor("grad_source", &host),
        PARITY_TOL,
    );
    assert_close(
        "grad depth",
        depth.grad(&g).unwrap(),
        f.tensor("grad_depth", &host),
        PARITY_TOL,
    );
    assert_close(
        "grad axisangle",
        aa.grad(&g).unwrap(),
        f.tensor("grad_axisangle", &host),
        PARITY_TOL,
    );
    assert_close(
        "grad translation",
        tr.grad(&g).unwrap(),
        f.tensor("grad_translation", &host),
        PARITY_TOL,
    );

    let f = Fixture::load("ssim.safetensors");
    let x = f.tensor::<4>("x", &dev).require_grad();
    let s = ssim(x.clone(), f.tensor("y", &dev)).unwrap();
    assert_close("ssim", s.clone(), f.tensor("ssim", &dev), PARITY_TOL);
    let g = (s * f.tensor::<4>("weight", &dev)).sum().backward();
    assert_close(
        "ssim grad x",
        x.grad(&g).unwrap(),
        f.tensor("grad_x", &host),
        PARITY_TOL,
    );

    let f = Fixture::load("upsample.safetensors");
    let x = f.tensor::<4>("odd_x", &dev).require_grad();
    let want: Tensor<4> = f.tensor("odd_y", &dev);
    let [_, _, h, w] = want.dims();
    let y = upsample_bilinear(x.clone(), [h, w]).unwrap();
    assert_close("upsample", y.clone(), want, PARITY_TOL);
    let g = (y * f.tensor::<4>("odd_weight", &dev)).sum().backward();
    assert_close(
        "upsample grad",
        x.grad(&g).unwrap(),
        f.tensor("odd_grad_x", &host),
        PARITY_TOL,
    );
}
