//! Parity of the warp (forward and gradients) and of SSIM / pe on wgpu against the same PyTorch
//! fixtures as `parity.rs`, through the same test bodies, tolerance `1e-4 · (1 + |want|)`. Also
//! checks that disparity upsampling has a backward pass there (burn's bilinear `interpolate` has
//! none on wgpu).
//!
//! Only built with `--features wgpu`; lavapipe compiles kernels slowly, so it is one test over
//! the small parity fixtures: `cargo test -p losses --features wgpu wgpu`.
#![cfg(feature = "wgpu")]

use crate::common::Fixture;
use crate::parity::{check_ssim, check_upsample, warp_forward, warp_gradients};
use burn::prelude::*;

#[test]
fn warp_ssim_and_upsample_match_torch_on_wgpu() {
    let dev = test_support::wgpu_device(|| Device::wgpu(Default::default())).autodiff();
    let f = Fixture::load("warp.safetensors");
    warp_forward(&f, &dev);
    warp_gradients(&f, &dev);
    check_ssim(&dev, true);
    check_upsample(&dev);
}
