//! Parity of `kernels::conv2d` with PyTorch: forward values and the input, weight and bias
//! gradients, on every convolution configuration of the depth and pose networks.
//!
//! Fixtures: `tests/fixtures/make_kernel_fixtures.py` (torch 2.15, float64 reference of float32
//! inputs). Tolerance: |ours - torch| <= 1e-5 + 1e-4 * |torch| for every element.
//! flex runs the project's kernels, then burn's own ops through the same function
//! (`kernels::with_burn_ops`), which checks the fallback other backends take (including
//! reflection padding by burn's `pad`).

use crate::common;

use burn::prelude::*;
use common::Fixture;
use kernels::{Conv2dSpec, Padding, conv2d};

/// `k{k}_s{s}_p{p}_{mode}_{bias}_...` -> (spec, has bias).
fn spec_of(case: &str) -> (Conv2dSpec, bool) {
    let parts: Vec<&str> = case.split('_').collect();
    let num = |s: &str| s[1..].parse::<usize>().expect("number");
    let (s, p) = (num(parts[1]), num(parts[2]));
    let spec = Conv2dSpec {
        stride: [s, s],
        padding: [(p, p), (p, p)],
        dilation: [1, 1],
        groups: 1,
        mode: if parts[3] == "reflect" {
            Padding::Reflect
        } else {
            Padding::Zeros
        },
    };
    (spec, parts[4] == "bias")
}

fn check(device: &Device) {
    let f = Fixture::load("conv_parity.safetensors");
    assert_eq!(f.cases.len(), 11, "every network configuration");
    let ad = device.clone().autodiff();
    for case in &f.cases {
        let (spec, has_bias) = spec_of(case);
        let key = |t: &str| format!("{case}.{t}");
        let x: Tensor<4> = f.get(&key("x"), &ad).expect("x").require_grad();
        let w: Tensor<4> = f.get(&key("w"), &ad).expect("w").require_grad();
        let b: Option<Tensor<1>> = f.get(&key("b"), &ad).map(Tensor::require_grad);
        assert_eq!(b.is_some(), has_bias, "{case}: bias tensor");
        let gy: Tensor<4> = f.get(&key("gy"), &ad).expect("gy");
        let y = conv2d(x.clone(), w.clone(), b.clone(), &spec);
        let grads = (y.clone() * gy).sum().backward();
        f.assert_close(&key("y"), y);
        f.assert_close(&key("gx"), x.grad(&grads).expect("x grad"));
        f.assert_close(&key("gw"), w.grad(&grads).expect("w grad"));
        if let Some(b) = b {
            f.assert_close(&key("gb"), b.grad(&grads).expect("b grad"));
        }
        // The same forward without autodiff (inference path).
        let plain = device.clone();
        let y = conv2d(
            f.get(&key("x"), &plain).expect("x"),
            f.get(&key("w"), &plain).expect("w"),
            f.get(&key("b"), &plain),
            &spec,
        );
        f.assert_close(&key("y"), y);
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
