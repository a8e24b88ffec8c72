//! Parity of `kernels::batch_norm` (training mode, with and without ReLU) and `kernels::elu`
//! with PyTorch: values, gradients and the running-statistics update.
//!
//! Fixtures: `tests/fixtures/make_kernel_fixtures.py` (float64 reference of float32 inputs).
//! Tolerance: |ours - torch| <= 1e-5 + 1e-4 * |torch|. flex runs the project's kernels, then
//! burn's own ops through the same functions (`kernels::with_burn_ops`: the other backends' path).

use crate::common;

use burn::module::Param;
use burn::nn::BatchNormConfig;
use burn::prelude::*;
use common::Fixture;

fn check(device: &Device) {
    let f = Fixture::load("norm_parity.safetensors");
    let ad = device.clone().autodiff();
    for (name, relu) in [("bn_plain", false), ("bn_relu", true)] {
        let key = |t: &str| format!("{name}.{t}");
        let mut bn = BatchNormConfig::new(5).init(&ad);
        bn.gamma = Param::from_tensor(f.get(&key("gamma"), &ad).expect("gamma"));
        bn.beta = Param::from_tensor(f.get(&key("beta"), &ad).expect("beta"));
        let x: Tensor<4> = f.get(&key("x"), &ad).expect("x").require_grad();
        let y = kernels::batch_norm(&bn, x.clone(), relu);
        let gy: Tensor<4> = f.get(&key("gy"), &ad).expect("gy");
        let grads = (y.clone() * gy).sum().backward();
        f.assert_close(&key("y"), y);
        f.assert_close(&key("gx"), x.grad(&grads).expect("x grad"));
        f.assert_close(&key("ggamma"), bn.gamma.grad(&grads).expect("gamma grad"));
        f.assert_close(&key("gbeta"), bn.beta.grad(&grads).expect("beta grad"));
        // The update from the initial (0, 1): momentum 0.1 towards the batch mean and the
        // unbiased batch variance, n / (n - 1) times the biased one of the fixture.
        let [b, _, h, w] = x.dims();
        let n = (b * h * w) as f32;
        f.assert_close(&key("mean"), bn.running_mean.value_sync().div_scalar(0.1));
        f.assert_close(
            &key("var"),
            (bn.running_var.value_sync() - 0.9).div_scalar(0.1 * n / (n - 1.0)),
        );
    }
    // Inference mode, on the plain device: the running statistics, one fused pass on flex.
    let mut bn = BatchNormConfig::new(5).init(device);
    bn.gamma = Param::from_tensor(f.get("bn_eval.gamma", device).expect("gamma"));
    bn.beta = Param::from_tensor(f.get("bn_eval.beta", device).expect("beta"));
    bn.running_mean =
        burn::module::RunningState::new(f.get("bn_eval.running_mean", device).expect("mean"));
    bn.running_var =
        burn::module::RunningState::new(f.get("bn_eval.running_var", device).expect("var"));
    for (relu, key) in [(false, "bn_eval.y_plain"), (true, "bn_eval.y_relu")] {
        let x = f.get::<4>("bn_eval.x", device).expect("x");
        f.assert_close(key, kernels::batch_norm(&bn, x, relu));
    }
    let x: Tensor<4> = f.get("elu.x", &ad).expect("x").require_grad();
    let y = kernels::elu(x.clone());
    let grads = (y.clone() * f.get::<4>("elu.gy", &ad).expect("gy"))
        .sum()
        .backward();
    f.assert_close("elu.y", y);
    f.assert_close("elu.gx", x.grad(&grads).expect("x grad"));
    f.assert_close(
        "elu.y",
        kernels::elu(f.get::<4>("elu.x", device).expect("x")),
    );
}

#[test]
fn flex_kernels_match_pytorch() {
    check(&Device::flex());
}

#[test]
fn burn_ops_fallback_matches_pytorch() {
    kernels::with_burn_ops(|| check(&Device::flex()));
}

/// `nn.BatchNorm2d`'s running statistics after three training forwards of batches of 48, 12 and
/// 4 values per channel (`make_bn_running_fixture.py`): PyTorch's update takes the unbiased
/// variance, which at 4 values per channel is 4/3 of the biased one.
fn check_running_statistics(device: &Device) {
    let f = Fixture::load("bn_running.safetensors");
    let ad = device.clone().autodiff();
    let mut bn = BatchNormConfig::new(5).init(&ad);
    bn.gamma = Param::from_tensor(f.get("gamma", &ad).expect("gamma"));
    bn.beta = Param::from_tensor(f.get("beta", &ad).expect("beta"));
    for i in 0..3 {
        let x: Tensor<4> = f.get(&format!("x{i}"), &ad).expect("x");
        let y = kernels::batch_norm(&bn, x, false);
        f.assert_close(&format!("running_mean{i}"), bn.running_mean.value_sync());
        f.assert_close(&format!("running_var{i}"), bn.running_var.value_sync());
        if i == 2 {
            f.assert_close("y2", y);
        }
    }
}

#[test]
fn running_statistics_match_pytorch_after_three_steps() {
    check_running_statistics(&Device::flex());
    kernels::with_burn_ops(|| check_running_statistics(&Device::flex()));
}

/// `kernels::batch_norm_groups` over groups of 2, 1 and 3 samples against one
/// `kernels::batch_norm` per group on fresh layers: outputs, input and parameter gradients, and
/// the running statistics after the groups' updates in order. Tolerance 1e-5 relative: the
/// parameter gradients are summed in another order, and burn's path takes the group sums as
/// products.
fn check_groups(device: &Device) {
    let ad = device.clone().autodiff();
    let groups = [2usize, 1, 3];
    // Fixed values (a linear congruential sequence), so that every run checks the same case.
    let values = |seed: u32, scale: f32, shift: f32| {
        let mut s = seed;
        let v: Vec<f32> = (0..6 * 5 * 3 * 4)
            .map(|_| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                ((s >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * scale + shift
            })
            .collect();
        Tensor::<4>::from_data(burn::tensor::TensorData::new(v, [6, 5, 3, 4]), &ad)
    };
    let (x, gy) = (values(3, 4.0, 0.3), values(4, 3.0, 0.0));
    let layer = || {
        let mut bn = BatchNormConfig::new(5).init(&ad);
        bn.gamma = Param::from_tensor(Tensor::from_floats([0.7, 1.3, -0.9, 1.1, 0.5], &ad));
        bn.beta = Param::from_tensor(Tensor::from_floats([0.1, -0.2, 0.3, 0.0, -0.4], &ad));
        bn
    };
    let close = |a: Tensor<1>, b: Tensor<1>, what: &str| {
        let (a, b) = (
            a.into_data().try_to_vec::<f32>().unwrap(),
            b.into_data().try_to_vec::<f32>().unwrap(),
        );
        assert_eq!(a.len(), b.len(), "{what}");
        for (u, v) in a.iter().zip(&b) {
            assert!(
                (u - v).abs() <= 1e-5 * v.abs().max(1.0),
                "{what}: {u} vs {v}"
            );
        }
    };
    for relu in [false, true] {
        let (joined, apart) = (layer(), layer());
        let xj = x.clone().detach().require_grad();
        let y = kernels::batch_norm_groups(&joined, xj.clone(), &groups, relu);
        let gj = (y.clone() * gy.clone()).sum().backward();
        let xa = x.clone().detach().require_grad();
        let (mut parts, mut first) = (Vec::new(), 0);
        for &n in &groups {
            parts.push(kernels::batch_norm(
                &apart,
                xa.clone().narrow(0, first, n),
                relu,
            ));
            first += n;
        }
        let want = Tensor::cat(parts, 0);
        let ga = (want.clone() * gy.clone()).sum().backward();
        let what = |t: &str| format!("{t}, relu {relu}");
        close(y.flatten(0, 3), want.flatten(0, 3), &what("output"));
        close(
            xj.grad(&gj).expect("dx").flatten(0, 3),
            xa.grad(&ga).expect("dx").flatten(0, 3),
            &what("input gradient"),
        );
        close(
            joined.gamma.grad(&gj).unwrap(),
            apart.gamma.grad(&ga).unwrap(),
            &what("dgamma"),
        );
        close(
            joined.beta.grad(&gj).unwrap(),
            apart.beta.grad(&ga).unwrap(),
            &what("dbeta"),
        );
        close(
            joined.running_mean.value_sync(),
            apart.running_mean.value_sync(),
            &what("running mean"),
        );
        close(
            joined.running_var.value_sync(),
            apart.running_var.value_sync(),
            &what("running variance"),
        );
    }
}

#[test]
fn groups_equal_one_call_per_group() {
    check_groups(&Device::flex());
    kernels::with_burn_ops(|| check_groups(&Device::flex()));
}
