//! `PoseNet::forward_groups` (one pass over several groups of pairs, batch statistics per group)
//! against one `PoseNet::forward` per group, in training mode on flex with autodiff: the poses,
//! every batch norm's running statistics afterwards, and the gradients of the weights.
//! Tolerance: `|got − want| ≤ 1e-5 + 1e-4 · |want|`. The weight gradients sum over a larger batch
//! in another order; on 2 cores of an AMD EPYC (2026-12-23) the poses and running statistics
//! came out bit-identical and the gradients differed in the last bits.

use burn::prelude::*;
use burn::tensor::Distribution;
use model::{PoseNet, PoseNetConfig};
use test_support::assert_close;

const ATOL: f32 = 1e-5;
const RTOL: f32 = 1e-4;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32 values")
}

/// Every batch norm's running mean and variance, in module order.
fn running_stats(net: &PoseNet) -> Vec<f32> {
    let e = &net.encoder.encoder;
    let mut bns = vec![&e.bn1];
    for block in e
        .layer1
        .iter()
        .chain(&e.layer2)
        .chain(&e.layer3)
        .chain(&e.layer4)
    {
        bns.push(&block.bn1);
        bns.push(&block.bn2);
        bns.extend(block.downsample.as_ref().map(|d| &d.bn));
    }
    bns.iter()
        .flat_map(|bn| {
            let mut v = values(bn.running_mean.value_sync());
            v.extend(values(bn.running_var.value_sync()));
            v
        })
        .collect()
}

fn net(device: &Device) -> PoseNet {
    device.seed(21);
    PoseNetConfig::new().with_base_width(8).init(device)
}

/// A second network with `net`'s weights and statistics but state of its own (a clone would
/// share the running statistics).
fn copy(net: &PoseNet, device: &Device) -> PoseNet {
    PoseNetConfig::new()
        .with_base_width(8)
        .init(device)
        .load_record(net.clone().into_record())
}

#[test]
fn grouped_forward_equals_one_forward_per_group() {
    let device = Device::flex().autodiff();
    let groups = [2usize, 1, 3];
    let n: usize = groups.iter().sum();
    device.seed(5);
    let input: Tensor<4> = Tensor::random([n, 6, 64, 96], Distribution::Uniform(0.0, 1.0), &device);
    let weight: Tensor<2> = Tensor::random([n, 3], Distribution::Normal(0.0, 1.0), &device);
    let grouped = net(&device);
    let separate = copy(&grouped, &device);
    assert_eq!(running_stats(&grouped), running_stats(&separate));

    let (aa, tr) = grouped.forward_groups(input.clone(), &groups);
    let loss = (aa.clone() * weight.clone()).sum() + (tr.clone() * weight.clone() * 2.0).sum();
    let g_grouped = loss.backward();

    let (mut aa_sep, mut tr_sep, mut start) = (Vec::new(), Vec::new(), 0);
    for &len in &groups {
        let (a, t) = separate.forward(input.clone().narrow(0, start, len));
        aa_sep.push(a);
        tr_sep.push(t);
        start += len;
    }
    let (aa_sep, tr_sep) = (Tensor::cat(aa_sep, 0), Tensor::cat(tr_sep, 0));
    let loss = (aa_sep.clone() * weight.clone()).sum() + (tr_sep.clone() * weight * 2.0).sum();
    let g_separate = loss.backward();

    assert_close("axisangle", &values(aa), &values(aa_sep), ATOL, RTOL);
    assert_close("translation", &values(tr), &values(tr_sep), ATOL, RTOL);
    let (got, want) = (running_stats(&grouped), running_stats(&separate));
    assert_close("running statistics", &got, &want, ATOL, RTOL);
    // Three updates, not one over the whole batch: the statistics moved from their start.
    let start = copy(&net(&device), &device);
    assert!(got.iter().zip(running_stats(&start)).any(|(a, b)| a != &b));

    let weights = |n: &PoseNet| {
        let e = &n.encoder.encoder;
        [
            ("stem conv", e.conv1.weight.val()),
            ("layer4 conv", e.layer4[1].conv2.weight.val()),
        ]
    };
    for ((what, got), (_, want)) in weights(&grouped).into_iter().zip(weights(&separate)) {
        let got = got.grad(&g_grouped).expect("grouped gradient");
        let want = want.grad(&g_separate).expect("separate gradient");
        assert_close(what, &values(got), &values(want), ATOL, RTOL);
    }
}
