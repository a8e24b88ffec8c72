//! `baseboost bench layers`: every convolution of the Monodepth2 depth network at 1x3x192x640 (or
//! `--half`: 96x320; `--batch N`: N images), forward and forward + backward (input and weight
//! gradients) one layer at a time, beside PyTorch's `F.conv2d` on the same shapes: the per-op
//! view of where the depth network's time goes.
//!
//! Each layer's rate is also given in GFLOP/s (a multiply-add is 2 FLOP; forward + backward is
//! three products of the forward's size) and as a share of the machine's product rate, measured
//! first in the same run: a 2048 x 2048 x 2048 f32 product with burn-flex's matmul (the `gemm`
//! crate, which the kernels' convolutions call) and with PyTorch's `torch.mm`.

use burn::prelude::*;
use burn::tensor::Distribution;
use kernels::{Conv2dSpec, Padding, conv2d};

use super::reference::{Paired, Reference};
use super::{Args, variants};
use crate::backend::Backend;

/// One convolution: (name, c_in, c_out, kernel, stride, padding, reflect, H, W of its input).
type Layer = (
    &'static str,
    usize,
    usize,
    usize,
    usize,
    usize,
    bool,
    usize,
    usize,
);

/// The depth network's convolutions at 192x640 (encoder: no bias; decoder: reflect + bias).
const LAYERS: [Layer; 24] = [
    ("enc.conv1", 3, 64, 7, 2, 3, false, 192, 640),
    ("enc.layer1 (x4)", 64, 64, 3, 1, 1, false, 48, 160),
    ("enc.layer2.0.conv1", 64, 128, 3, 2, 1, false, 48, 160),
    ("enc.layer2 3x3 (x3)", 128, 128, 3, 1, 1, false, 24, 80),
    ("enc.layer2.ds", 64, 128, 1, 2, 0, false, 48, 160),
    ("enc.layer3.0.conv1", 128, 256, 3, 2, 1, false, 24, 80),
    ("enc.layer3 3x3 (x3)", 256, 256, 3, 1, 1, false, 12, 40),
    ("enc.layer3.ds", 128, 256, 1, 2, 0, false, 24, 80),
    ("enc.layer4.0.conv1", 256, 512, 3, 2, 1, false, 12, 40),
    ("enc.layer4 3x3 (x3)", 512, 512, 3, 1, 1, false, 6, 20),
    ("enc.layer4.ds", 256, 512, 1, 2, 0, false, 12, 40),
    ("dec.upconv(4,0)", 512, 256, 3, 1, 1, true, 6, 20),
    ("dec.upconv(4,1)", 512, 256, 3, 1, 1, true, 12, 40),
    ("dec.upconv(3,0)", 256, 128, 3, 1, 1, true, 12, 40),
    ("dec.upconv(3,1)", 256, 128, 3, 1, 1, true, 24, 80),
    ("dec.upconv(2,0)", 128, 64, 3, 1, 1, true, 24, 80),
    ("dec.upconv(2,1)", 128, 64, 3, 1, 1, true, 48, 160),
    ("dec.upconv(1,0)", 64, 32, 3, 1, 1, true, 48, 160),
    ("dec.upconv(1,1)", 96, 32, 3, 1, 1, true, 96, 320),
    ("dec.upconv(0,0)", 32, 16, 3, 1, 1, true, 96, 320),
    ("dec.upconv(0,1)", 16, 16, 3, 1, 1, true, 192, 640),
    ("dec.dispconv0", 16, 1, 3, 1, 1, true, 192, 640),
    ("dec.dispconv1", 32, 1, 3, 1, 1, true, 96, 320),
    ("dec.dispconv2", 64, 1, 3, 1, 1, true, 48, 160),
];

/// How often each row occurs in the network (the `(xN)` rows stand for N layers).
fn count(name: &str) -> f64 {
    if name.contains("(x4)") {
        4.0
    } else if name.contains("(x3)") {
        3.0
    } else {
        1.0
    }
}

/// Side of the square product that measures the machine's rate.
const SGEMM_N: usize = 2048;

/// FLOPs of one forward of `layer` at batch `n` (2 per multiply-add).
fn layer_flops(layer: &Layer, n: usize) -> f64 {
    let &(_, ci, co, k, s, p, _, h, w) = layer;
    let (ho, wo) = ((h + 2 * p - k) / s + 1, (w + 2 * p - k) / s + 1);
    2.0 * (n * co * ci * k * k * ho * wo) as f64
}

/// FLOPs of one forward of all the depth network's convolutions at batch 1, input sides
/// 192x640 divided by `div`.
pub(super) fn depth_conv_flops(div: usize) -> f64 {
    layers(div)
        .iter()
        .map(|l| count(l.0) * layer_flops(l, 1))
        .sum()
}

/// FLOPs of one forward of the ResNet-18 pose network's convolutions on one frame pair at input
/// sides 192x640 divided by `div`: the depth encoder's layers with a 6-channel first convolution,
/// then Monodepth2's pose decoder (1x1 squeeze 512 -> 256, two 3x3 256 -> 256, 1x1 256 -> 12)
/// on the encoder's last map.
pub(super) fn pose_conv_flops(div: usize) -> f64 {
    let encoder: f64 = layers(div)
        .iter()
        .filter(|l| l.0.starts_with("enc."))
        .map(|l| {
            let c_in = if l.0 == "enc.conv1" { 6 } else { l.1 };
            count(l.0) * layer_flops(&(l.0, c_in, l.2, l.3, l.4, l.5, l.6, l.7, l.8), 1)
        })
        .sum();
    let (h, w) = (192 / div / 32, 640 / div / 32);
    let decoder: [Layer; 4] = [
        ("pose.squeeze", 512, 256, 1, 1, 0, false, h, w),
        ("pose.0", 256, 256, 3, 1, 1, false, h, w),
        ("pose.1", 256, 256, 3, 1, 1, false, h, w),
        ("pose.2", 256, 12, 1, 1, 0, false, h, w),
    ];
    encoder + decoder.iter().map(|l| layer_flops(l, 1)).sum::<f64>()
}

/// GFLOP/s of `flops` done in `ms`.
pub(super) fn gflops(flops: f64, ms: f64) -> f64 {
    flops / ms / 1e6
}

/// The machine's product rate in GFLOP/s: an [`SGEMM_N`]-sided f32 product on flex, ours and
/// PyTorch's (`None` when the reference is skipped), each repetition beside one of PyTorch's.
fn product_rate(reference: &mut Reference, args: &Args) -> anyhow::Result<(f64, Option<f64>)> {
    let device = Device::flex();
    let n = SGEMM_N;
    let a = Tensor::<2>::random([n, n], Distribution::Uniform(0.0, 1.0), &device);
    let b = Tensor::<2>::random([n, n], Distribution::Uniform(0.0, 1.0), &device);
    let p = reference.paired(&format!("sgemm_{n}"), args.warmup, args.reps, || {
        let _ = a
            .clone()
            .matmul(b.clone())
            .slice([0..1, 0..1])
            .into_scalar::<f32>();
    })?;
    let flops = 2.0 * (n * n * n) as f64;
    Ok((gflops(flops, p.ours), p.pytorch.map(|ms| gflops(flops, ms))))
}

/// The table's layers with the input sides divided by `div` (1 or 2).
fn layers(div: usize) -> Vec<Layer> {
    LAYERS
        .iter()
        .map(|&(n, ci, co, k, s, p, r, h, w)| (n, ci, co, k, s, p, r, h / div, w / div))
        .collect()
}

/// The reference script's case of `layer` at batch `n` (`layer_fwd_bN_cin,cout,k,s,p,reflect,h,w`).
fn layer_case(layer: &Layer, n: usize, backward: bool) -> String {
    let &(_, ci, co, k, s, p, r, h, w) = layer;
    let pass = if backward { "fwd_bwd" } else { "fwd" };
    format!(
        "layer_{pass}_b{n}_{ci},{co},{k},{s},{p},{},{h},{w}",
        u8::from(r)
    )
}

/// Forward and forward + backward medians (ms) of one layer at batch `n` on `device` (an
/// autodiff device), each repetition beside one of the reference's.
fn time_layer(
    layer: &Layer,
    n: usize,
    device: &Device,
    reference: &mut Reference,
    args: &Args,
) -> anyhow::Result<(Paired, Paired)> {
    let &(_, ci, co, k, s, p, reflect, h, w) = layer;
    let spec = Conv2dSpec {
        stride: [s, s],
        padding: [(p, p), (p, p)],
        dilation: [1, 1],
        groups: 1,
        mode: if reflect {
            Padding::Reflect
        } else {
            Padding::Zeros
        },
    };
    let rand = |shape: [usize; 4], dev: &Device| {
        Tensor::<4>::random(shape, Distribution::Uniform(-1.0, 1.0), dev)
    };
    let bias = |dev: &Device| reflect.then(|| Tensor::<1>::zeros([co], dev));
    let plain = device.clone().without_autodiff();
    let (x, wt) = (rand([n, ci, h, w], &plain), rand([co, ci, k, k], &plain));
    let fwd = reference.paired(&layer_case(layer, n, false), args.warmup, args.reps, || {
        let y = conv2d(x.clone(), wt.clone(), bias(&plain), &spec);
        let _ = y.sum().into_scalar::<f32>();
    })?;
    let x = rand([n, ci, h, w], device).require_grad();
    let wt = rand([co, ci, k, k], device).require_grad();
    let fb = reference.paired(&layer_case(layer, n, true), args.warmup, args.reps, || {
        let y = conv2d(x.clone(), wt.clone(), bias(device), &spec);
        let grads = y.sum().backward();
        let gx = x.grad(&grads).expect("input gradient");
        let gw = wt.grad(&grads).expect("weight gradient");
        let _ = (gx.sum() + gw.sum()).into_scalar::<f32>();
    })?;
    Ok((fwd, fb))
}

/// Runs the per-layer benchmark.
pub fn run(backends: &[Backend], args: &Args) -> anyhow::Result<()> {
    let (div, size) = if args.half {
        (2, "96x320")
    } else {
        (1, "192x640")
    };
    let batch = args.batches.first().copied().unwrap_or(1).max(1);
    let layers = layers(div);
    let mut reference = Reference::start()?;
    let (peak, pytorch_peak) = product_rate(&mut reference, args)?;
    println!(
        "product rate, {SGEMM_N}x{SGEMM_N}x{SGEMM_N} f32 on flex: burn-flex matmul {peak:.0} \
         GFLOP/s, PyTorch torch.mm {}",
        pytorch_peak.map_or("skipped".into(), |r| format!("{r:.0} GFLOP/s"))
    );
    println!(
        "depth-network convolutions at {batch}x3x{size}, median of {} after {} warm-up, each \
         repetition beside one of PyTorch's; ms per layer (a `(xN)` row is one of N identical \
         layers); GFLOP/s ours, and in brackets its share of the product rate above",
        args.reps, args.warmup
    );
    println!(
        "| backend | layer | GFLOP | fwd ms | PyTorch fwd | ratio | fwd GFLOP/s | fwd+bwd ms | \
         PyTorch fwd+bwd | ratio | fwd+bwd GFLOP/s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let rate = |flops: f64, ms: f64| {
        let r = gflops(flops, ms);
        format!("{r:.0} ({:.0}%)", 100.0 * r / peak)
    };
    for &b in backends {
        let device = b.autodiff_device()?;
        for v in variants(b, args) {
            v.apply();
            let label = &v.label;
            let mut totals = [0.0; 5];
            for layer in &layers {
                let (fwd, fb) = time_layer(layer, batch, &device, &mut reference, args)?;
                let (n, flops) = (count(layer.0), layer_flops(layer, batch));
                totals[0] += n * fwd.ours;
                totals[1] += n * fb.ours;
                totals[2] += n * fwd.pytorch.unwrap_or(f64::NAN);
                totals[3] += n * fb.pytorch.unwrap_or(f64::NAN);
                totals[4] += n * flops;
                println!(
                    "| {label} | {} | {:.3} | {:.2} | {} | {} | {:.2} | {} | {} |",
                    layer.0,
                    flops / 1e9,
                    fwd.ours,
                    fwd.cells(2),
                    rate(flops, fwd.ours),
                    fb.ours,
                    fb.cells(2),
                    rate(3.0 * flops, fb.ours)
                );
            }
            let total = |ours: f64, pt: f64| {
                if pt.is_nan() {
                    format!("{ours:.1} | skipped | -")
                } else {
                    format!("{ours:.1} | {pt:.1} | {:.2}", ours / pt)
                }
            };
            println!(
                "| {label} | **all convolutions** | {:.2} | {} | {} | {} | {} |",
                totals[4] / 1e9,
                total(totals[0], totals[2]),
                rate(totals[4], totals[0]),
                total(totals[1], totals[3]),
                rate(3.0 * totals[4], totals[1])
            );
        }
    }
    if let Some(note) = reference.note() {
        println!("{note}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pose network counts the depth encoder with a 6-channel first convolution (twice the
    /// 3-channel one's FLOPs) plus its decoder at 6x20: 2·(512·256 + 2·256·256·9 + 256·12)·120.
    #[test]
    fn the_pose_network_is_the_encoder_with_six_channels_and_its_decoder() {
        let encoder: f64 = layers(1)
            .iter()
            .filter(|l| l.0.starts_with("enc."))
            .map(|l| count(l.0) * layer_flops(l, 1))
            .sum();
        let conv1 = layer_flops(&LAYERS[0], 1);
        let decoder = 2.0 * (512.0 * 256.0 + 2.0 * 256.0 * 256.0 * 9.0 + 256.0 * 12.0) * 120.0;
        let got = pose_conv_flops(1);
        assert!((got - (encoder + conv1 + decoder)).abs() < 1.0, "{got}");
        // The whole depth network is 16.02 GFLOP at 192x640 (PyTorch's FlopCounterMode: 16.0).
        assert!((depth_conv_flops(1) / 1e9 - 16.02).abs() < 0.01);
    }
}
