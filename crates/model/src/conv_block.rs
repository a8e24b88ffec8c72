//! Monodepth2's `Conv3x3` (reflection pad 1, then a 3x3 convolution) and `ConvBlock`
//! (`Conv3x3` + ELU), from `layers.py`. Field names follow the PyTorch keys
//! (`ConvBlock.conv.conv.weight`).

use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;
use kernels::conv2d_module;

/// Reflection-padded 3x3 convolution with bias (`layers.Conv3x3`, `use_refl=True`).
#[derive(Module, Debug)]
pub struct Conv3x3 {
    /// The convolution, weight `[c_out, c_in, 3, 3]`.
    pub conv: Conv2d,
}

impl Conv3x3 {
    /// A new block mapping `c_in` to `c_out` channels.
    pub fn new(c_in: usize, c_out: usize, device: &Device) -> Self {
        let conv = Conv2dConfig::new([c_in, c_out], [3, 3])
            .with_padding(PaddingConfig2d::Valid)
            .init(device);
        Self { conv }
    }

    /// The same block with every output channel's bias set to `value`.
    pub fn with_bias(mut self, value: f32) -> Self {
        self.conv.bias = self
            .conv
            .bias
            .map(|b| b.map(|t| t.zeros_like().add_scalar(value)));
        self
    }

    /// # Shapes
    /// `[B, c_in, H, W]` -> `[B, c_out, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        // burn's Conv2d has no reflect padding mode: the kernel reads the reflection itself
        // (burn's pad, then a valid convolution, off flex).
        conv2d_module(&self.conv, x, Some(1))
    }
}

/// `Conv3x3` followed by ELU (`layers.ConvBlock`).
#[derive(Module, Debug)]
pub struct ConvBlock {
    /// The padded convolution.
    pub conv: Conv3x3,
}

impl ConvBlock {
    /// A new block mapping `c_in` to `c_out` channels.
    pub fn new(c_in: usize, c_out: usize, device: &Device) -> Self {
        Self {
            conv: Conv3x3::new(c_in, c_out, device),
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W]` -> `[B, c_out, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        kernels::elu(self.conv.forward(x))
    }
}
