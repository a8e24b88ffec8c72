//! MPViT's convolution + BatchNorm units (`Conv2d_BN`, `DWConv2d_BN` in MPViT's code).
//!
//! BatchNorm is mmcv's `BN` (= `nn.BatchNorm2d`, eps 1e-5, momentum 0.1); its keys are
//! `bn.{weight,bias,running_mean,running_var,num_batches_tracked}`.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Initializer, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::hard_swish;

/// MPViT's conv initialisation: `N(0, sqrt(2 / fan_out))`, `fan_out = k * k * c_out / groups_div`.
pub(crate) fn conv_init(kernel: usize, c_out: usize, groups_div: usize) -> Initializer {
    let fan_out = (kernel * kernel * c_out / groups_div).max(1) as f64;
    Initializer::Normal {
        mean: 0.0,
        std: (2.0 / fan_out).sqrt(),
    }
}

/// Convolution without bias, BatchNorm, optional Hardswish. Keys `conv.weight`, `bn.*`.
#[derive(Module, Debug)]
pub struct Conv2dBn {
    /// Weight `[c_out, c_in, k, k]`.
    pub conv: Conv2d,
    /// BatchNorm over `c_out`.
    pub bn: BatchNorm,
    /// Whether Hardswish follows the BatchNorm (`act_layer` in PyTorch; no parameters).
    pub hardswish: bool,
}

impl Conv2dBn {
    /// A `k x k` convolution `c_in -> c_out` with the given stride and symmetric padding.
    pub fn new(
        [c_in, c_out]: [usize; 2],
        kernel: usize,
        stride: usize,
        pad: usize,
        hardswish: bool,
        device: &Device,
    ) -> Self {
        Self {
            conv: Conv2dConfig::new([c_in, c_out], [kernel, kernel])
                .with_stride([stride, stride])
                .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
                .with_bias(false)
                .with_initializer(conv_init(kernel, c_out, 1))
                .init(device),
            bn: BatchNormConfig::new(c_out).init(device),
            hardswish,
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W]` -> `[B, c_out, H', W']` (`H' = (H + 2 pad - k) / stride + 1`).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = kernels::batch_norm(&self.bn, kernels::conv2d_module(&self.conv, x, None), false);
        if self.hardswish { hard_swish(x) } else { x }
    }
}

/// Depth-wise separable convolution: depth-wise `k x k` (groups = C, no bias), point-wise 1x1
/// (no bias), BatchNorm, Hardswish. Keys `dwconv.weight`, `pwconv.weight`, `bn.*`.
#[derive(Module, Debug)]
pub struct DwConv2dBn {
    /// Depth-wise weight `[C, 1, k, k]`.
    pub dwconv: Conv2d,
    /// Point-wise weight `[C, C, 1, 1]`.
    pub pwconv: Conv2d,
    /// BatchNorm over `C`.
    pub bn: BatchNorm,
}

impl DwConv2dBn {
    /// A `k x k` (odd `k`, padding `(k - 1) / 2`) depth-wise separable conv on `channels`.
    pub fn new(channels: usize, kernel: usize, stride: usize, device: &Device) -> Self {
        let pad = (kernel - 1) / 2;
        Self {
            dwconv: Conv2dConfig::new([channels, channels], [kernel, kernel])
                .with_stride([stride, stride])
                .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
                .with_groups(channels)
                .with_bias(false)
                .with_initializer(conv_init(kernel, channels, 1))
                .init(device),
            pwconv: Conv2dConfig::new([channels, channels], [1, 1])
                .with_bias(false)
                .with_initializer(conv_init(1, channels, 1))
                .init(device),
            bn: BatchNormConfig::new(channels).init(device),
        }
    }

    /// # Shapes
    /// `[B, C, H, W]` -> `[B, C, H / stride, W / stride]` (rounded up).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        hard_swish(kernels::batch_norm(
            &self.bn,
            kernels::conv2d_module(&self.pwconv, self.dwconv.forward(x), None),
            false,
        ))
    }
}
