//! Parity of `kernels::max_pool2d_module` (the ResNet stem's 3x3 stride-2 pool) and
//! `kernels::upsample_cat` (the depth decoder's nearest x2 + skip concatenation) with PyTorch:
//! values and gradients, ties included (a ReLU output, where each window's gradient goes to its
//! first maximum).
//!
//! Fixtures: `tests/fixtures/make_kernel_fixtures.py` (float64 reference of float32 inputs).
//! Tolerance: |ours - torch| <= 1e-5 + 1e-4 * |torch|. flex runs the project's kernels, then
//! burn's own ops through the same functions (`kernels::with_burn_ops`: the other backends' path).

use crate::common;

use burn::nn::PaddingConfig2d;
use burn::nn::pool::MaxPool2dConfig;
use burn::prelude::*;
use common::Fixture;

fn check(device: &Device) {
    let f = Fixture::load("pool_parity.safetensors");
    let ad = device.clone().autodiff();
    let pool = MaxPool2dConfig::new([3, 3])
        .with_strides([2, 2])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init();
    for name in ["pool_odd", "pool_even", "pool_ties"] {
        let key = |t: &str| format!("{name}.{t}");
        let x: Tensor<4> = f.get(&key("x"), &ad).expect("x").require_grad();
        let y = kernels::max_pool2d_module(&pool, x.clone());
        let grads = (y.clone() * f.get::<4>(&key("gy"), &ad).expect("gy"))
            .sum()
            .backward();
        f.assert_close(&key("y"), y);
        f.assert_close(&key("gx"), x.grad(&grads).expect("x grad"));
        // Without autodiff (inference) the same values.
        let plain = kernels::max_pool2d_module(&pool, f.get(&key("x"), device).expect("x"));
        f.assert_close(&key("y"), plain);
    }
    for (name, with_skip) in [("upcat_skip", true), ("upcat_none", false)] {
        let key = |t: &str| format!("{name}.{t}");
        let x: Tensor<4> = f.get(&key("x"), &ad).expect("x").require_grad();
        let skip: Option<Tensor<4>> =
            with_skip.then(|| f.get(&key("skip"), &ad).expect("skip").require_grad());
        let y = kernels::upsample_cat(x.clone(), skip.clone());
        let grads = (y.clone() * f.get::<4>(&key("gy"), &ad).expect("gy"))
            .sum()
            .backward();
        f.assert_close(&key("y"), y);
        f.assert_close(&key("gx"), x.grad(&grads).expect("x grad"));
        if let Some(skip) = skip {
            f.assert_close(&key("gskip"), skip.grad(&grads).expect("skip grad"));
        }
    }
}

#[test]
fn flex_kernels_match_pytorch() {
    check(&Device::flex());
}

#[test]
fn burn_ops_fallback_matches_pytorch() {
    kernels::with_burn_ops(|| check(&Device::flex()));
}
