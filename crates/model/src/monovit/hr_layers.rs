//! HR-Depth's attention layers as MonoViT's decoder uses them (`hr_layers.py`): channel
//! attention, the encoder-feature `Attention_Module`, the feature-fusion SE block (`fSEModule`)
//! and the bias-free 1x1 `Conv1x1`. `Conv3x3`/`ConvBlock` are Monodepth2's
//! ([`crate::conv_block`]).
//!
//! The SE MLPs are `nn.Sequential(Linear, ReLU, Linear)` in PyTorch (keys `fc.0`, `fc.2`); here
//! `fc` is a two-element `Vec` (`fc.0`, `fc.1`): [`super::weights`] maps `fc.2` to `fc.1`.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid};

/// Channel reduction of the squeeze-excitation MLPs.
pub const SE_REDUCTION: usize = 16;

/// Nearest-neighbour x2 upsampling (`F.interpolate(scale_factor=2, mode="nearest")`).
///
/// # Shapes
/// `[B, C, H, W]` -> `[B, C, 2H, 2W]`.
pub fn upsample(x: Tensor<4>) -> Tensor<4> {
    kernels::upsample_cat(x, None)
}

/// Squeeze-excitation weights `sigmoid(fc1(relu(fc0(mean_hw x))))` applied to `x`.
///
/// # Shapes
/// `x`: `[B, C, H, W]` -> `[B, C, H, W]`.
fn squeeze_excite(fc: &[Linear], x: Tensor<4>) -> Tensor<4> {
    let [b, c, _, _] = x.dims();
    let pooled = x.clone().mean_dims(&[2, 3]).reshape([b, c]); // [B, C]
    let w = sigmoid(fc[1].forward(relu(fc[0].forward(pooled)))); // [B, C]
    x * w.reshape([b, c, 1, 1])
}

fn se_mlp(channels: usize, device: &Device) -> Vec<Linear> {
    let hidden = channels / SE_REDUCTION;
    assert!(
        hidden >= 1,
        "squeeze-excitation on {channels} channels needs at least {SE_REDUCTION}"
    );
    vec![
        LinearConfig::new(channels, hidden)
            .with_bias(false)
            .init(device),
        LinearConfig::new(hidden, channels)
            .with_bias(false)
            .init(device),
    ]
}

/// Channel attention, average-pool branch only (`ChannelAttention`). Keys `fc.{0,2}.weight`.
#[derive(Module, Debug)]
pub struct ChannelAttention {
    /// `C -> C/16 -> C`, no biases.
    pub fc: Vec<Linear>,
}

impl ChannelAttention {
    /// Channel attention on `channels`.
    pub fn new(channels: usize, device: &Device) -> Self {
        Self {
            fc: se_mlp(channels, device),
        }
    }

    /// # Shapes
    /// `[B, C, H, W]` -> `[B, C, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        squeeze_excite(&self.fc, x)
    }
}

/// Encoder-feature attention (`Attention_Module`): channel attention, then a zero-padded 3x3 conv
/// with bias and ReLU, `c_in -> c_out`. Keys `ca.fc.*`, `conv_se.*`.
#[derive(Module, Debug)]
pub struct AttentionModule {
    /// Channel attention on the input.
    pub ca: ChannelAttention,
    /// 3x3 conv, padding 1, weight `[c_out, c_in, 3, 3]`.
    pub conv_se: Conv2d,
}

impl AttentionModule {
    /// A module mapping `c_in` to `c_out` channels.
    pub fn new(c_in: usize, c_out: usize, device: &Device) -> Self {
        Self {
            ca: ChannelAttention::new(c_in, device),
            conv_se: Conv2dConfig::new([c_in, c_out], [3, 3])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(device),
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W]` -> `[B, c_out, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        relu(self.conv_se.forward(self.ca.forward(x)))
    }
}

/// Feature-fusion SE block (`fSEModule`): `cat(up2(high), lows...)`, squeeze-excitation, 1x1 conv
/// with bias to the high feature's channels, ReLU. Keys `fc.{0,2}.weight`, `conv_se.*`.
#[derive(Module, Debug)]
pub struct FseModule {
    /// `C -> C/16 -> C` on the concatenation, no biases.
    pub fc: Vec<Linear>,
    /// 1x1 conv `C -> high_ch`, weight `[high_ch, C, 1, 1]`.
    pub conv_se: Conv2d,
}

impl FseModule {
    /// A block fusing a `high_ch` feature (upsampled) with `low_ch` channels of skips.
    pub fn new(high_ch: usize, low_ch: usize, device: &Device) -> Self {
        let c = high_ch + low_ch;
        Self {
            fc: se_mlp(c, device),
            conv_se: Conv2dConfig::new([c, high_ch], [1, 1]).init(device),
        }
    }

    /// # Shapes
    /// `high`: `[B, high_ch, H/2, W/2]`, `lows`: `[B, c_k, H, W]` with `sum c_k = low_ch`
    /// -> `[B, high_ch, H, W]`.
    pub fn forward(&self, high: Tensor<4>, lows: Vec<Tensor<4>>) -> Tensor<4> {
        let mut parts = Vec::with_capacity(lows.len() + 1);
        parts.push(upsample(high));
        parts.extend(lows);
        let x = squeeze_excite(&self.fc, Tensor::cat(parts, 1));
        relu(self.conv_se.forward(x))
    }
}

/// Bias-free 1x1 convolution (`Conv1x1`). Key `conv.weight`.
#[derive(Module, Debug)]
pub struct Conv1x1 {
    /// Weight `[c_out, c_in, 1, 1]`.
    pub conv: Conv2d,
}

impl Conv1x1 {
    /// A 1x1 conv `c_in -> c_out`.
    pub fn new(c_in: usize, c_out: usize, device: &Device) -> Self {
        Self {
            conv: Conv2dConfig::new([c_in, c_out], [1, 1])
                .with_bias(false)
                .init(device),
        }
    }

    /// # Shapes
    /// `[B, c_in, H, W]` -> `[B, c_out, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.conv.forward(x)
    }
}
