//! `PoseNet::forward_groups`, the boosting stage's pose passes joined into one, against one
//! `PoseNet::forward` per group on a twin network (the same weights): poses, parameter gradients and
//! running statistics. Tolerances, relative to the largest magnitude compared: 1e-5 for the
//! poses and running statistics, 1e-4 for the gradients (the joined pass sums each weight's
//! gradient over all samples in one product, the separate passes per group and then together).

use burn::prelude::*;
use burn::tensor::Distribution;
use model::{PoseNet, PoseNetConfig};

fn net(device: &Device) -> PoseNet {
    PoseNetConfig::new().with_base_width(8).init(device)
}

fn net_record(net: &PoseNet) -> burn::store::ModuleRecord {
    net.clone().into_record()
}

fn assert_close<const D: usize>(got: Tensor<D>, want: Tensor<D>, tol: f32, what: &str) {
    let got = got.into_data().try_to_vec::<f32>().expect("values");
    let want = want.into_data().try_to_vec::<f32>().expect("values");
    assert_eq!(got.len(), want.len(), "{what}");
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
    let worst = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst <= tol * scale,
        "{what}: max |Δ| {worst} against scale {scale}"
    );
}

#[test]
fn one_grouped_forward_equals_one_forward_per_group() {
    check(&Device::flex(), FLEX_TOL);
}

/// The same through burn's ops (the other backends' path, with group sums as products).
#[test]
fn burn_ops_grouped_forward_equals_one_forward_per_group() {
    kernels::with_burn_ops(|| check(&Device::flex(), FLEX_TOL));
}

/// (poses and running statistics, gradients) on the CPU backends.
const FLEX_TOL: (f32, f32) = (1e-5, 1e-4);

/// The comparison on `device` with tolerances `(poses and running statistics, gradients)`.
pub(crate) fn check(device: &Device, (tol, tol_grad): (f32, f32)) {
    let device = device.clone().autodiff();
    let groups = [2usize, 1, 3];
    let x = Tensor::<4>::random([6, 6, 64, 96], Distribution::Uniform(0.0, 1.0), &device);
    let weights = Tensor::<2>::random([6, 3], Distribution::Normal(0.0, 1.0), &device);

    let joined = net(&device);
    let initial = net_record(&joined);
    let (a, t) = joined.forward_groups(x.clone(), &groups);
    let grads_joined = ((a.clone() + t.clone()) * weights.clone()).sum().backward();

    // The twin from the weights' record: its own running statistics, untouched so far.
    let apart = net(&device).load_record(initial);
    assert_close(
        apart.encoder.encoder.bn1.running_mean.value_sync(),
        Tensor::<1>::zeros([8], &device),
        0.0,
        "the twin's fresh running mean",
    );
    let (mut aa, mut tt, mut first) = (Vec::new(), Vec::new(), 0);
    for &n in &groups {
        let (a, t) = apart.forward(x.clone().narrow(0, first, n));
        aa.push(a);
        tt.push(t);
        first += n;
    }
    let (a_want, t_want) = (Tensor::cat(aa, 0), Tensor::cat(tt, 0));
    let grads_apart = ((a_want.clone() + t_want.clone()) * weights)
        .sum()
        .backward();

    assert_close(a, a_want, tol, "axis-angle");
    assert_close(t, t_want, tol, "translation");
    let (ej, ea) = (&joined.encoder.encoder, &apart.encoder.encoder);
    let grad = |p: &burn::module::Param<Tensor<4>>, g| p.grad(g).expect("gradient");
    assert_close(
        grad(&ej.conv1.weight, &grads_joined),
        grad(&ea.conv1.weight, &grads_apart),
        tol_grad,
        "stem weight gradient",
    );
    assert_close(
        grad(&ej.layer4[1].conv2.weight, &grads_joined),
        grad(&ea.layer4[1].conv2.weight, &grads_apart),
        tol_grad,
        "layer4 weight gradient",
    );
    assert_close(
        ej.layer3[0].bn1.gamma.grad(&grads_joined).expect("gamma"),
        ea.layer3[0].bn1.gamma.grad(&grads_apart).expect("gamma"),
        tol_grad,
        "batch-norm gamma gradient",
    );
    assert_close(
        grad(&joined.decoder.net[1].weight, &grads_joined),
        grad(&apart.decoder.net[1].weight, &grads_apart),
        tol_grad,
        "decoder weight gradient",
    );
    for (bj, ba, what) in [
        (&ej.bn1, &ea.bn1, "stem"),
        (&ej.layer2[0].bn2, &ea.layer2[0].bn2, "layer2"),
        (&ej.layer4[1].bn2, &ea.layer4[1].bn2, "layer4"),
    ] {
        assert_close(
            bj.running_mean.value_sync(),
            ba.running_mean.value_sync(),
            tol,
            &format!("{what} running mean"),
        );
        assert_close(
            bj.running_var.value_sync(),
            ba.running_var.value_sync(),
            tol,
            &format!("{what} running variance"),
        );
    }
}
