//! Monodepth2's `ResnetEncoder` (networks/resnet_encoder.py): a torchvision ResNet-18 whose
//! five intermediate feature maps feed the depth or pose decoder.
//!
//! Field names mirror the checkpoint keys (`encoder.conv1.weight`,
//! `encoder.layer2.0.downsample.0.weight`, ...); the only remap needed is torchvision's
//! positional `downsample.0/1`, which become `downsample.conv/bn` here (see [`crate::weights`]).

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Initializer, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use kernels::{batch_norm_groups, conv2d_module, max_pool2d_module};

/// Monodepth2 normalises the input with one scalar mean and std, not per channel.
pub const INPUT_MEAN: f32 = 0.45;
/// See [`INPUT_MEAN`].
pub const INPUT_STD: f32 = 0.225;
/// Blocks per stage of ResNet-18.
const RESNET18_BLOCKS: [usize; 4] = [2, 2, 2, 2];

/// Configuration of a ResNet-18 encoder.
#[derive(Config, Debug)]
pub struct ResnetEncoderConfig {
    /// Width of the stem and of `layer1`; stages double it. 64 is the real network, smaller
    /// values keep the same topology for fast tests.
    #[config(default = 64)]
    pub base_width: usize,
    /// Images stacked along channels: 1 for depth, 2 for the pose network's frame pairs.
    #[config(default = 1)]
    pub num_input_images: usize,
}

impl ResnetEncoderConfig {
    /// Channels of the five returned features: `[w, w, 2w, 4w, 8w]`.
    pub fn num_ch_enc(&self) -> [usize; 5] {
        let w = self.base_width;
        [w, w, 2 * w, 4 * w, 8 * w]
    }

    /// Builds the encoder with torchvision's initialisation (Kaiming normal, fan-out, for
    /// convolutions; BN weight 1 and bias 0).
    ///
    /// # Panics
    /// If `base_width` or `num_input_images` is zero.
    pub fn init(&self, device: &Device) -> ResnetEncoder {
        assert!(self.base_width > 0, "base_width must be positive");
        assert!(
            self.num_input_images > 0,
            "num_input_images must be positive"
        );
        let w = self.base_width;
        let conv1 = conv(3 * self.num_input_images, w, 7, 2, 3, device);
        let widths = [w, 2 * w, 4 * w, 8 * w];
        let mut in_ch = w;
        let mut layers = Vec::with_capacity(4);
        for (stage, (&width, &blocks)) in widths.iter().zip(RESNET18_BLOCKS.iter()).enumerate() {
            let stride = if stage == 0 { 1 } else { 2 };
            let mut layer = Vec::with_capacity(blocks);
            for b in 0..blocks {
                let s = if b == 0 { stride } else { 1 };
                layer.push(BasicBlock::new(in_ch, width, s, device));
                in_ch = width;
            }
            layers.push(layer);
        }
        let mut layers = layers.into_iter();
        let mut next = || layers.next().unwrap_or_default();
        ResnetEncoder {
            encoder: ResNet {
                conv1,
                bn1: BatchNormConfig::new(w).init(device),
                maxpool: MaxPool2dConfig::new([3, 3])
                    .with_strides([2, 2])
                    .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                    .init(),
                layer1: next(),
                layer2: next(),
                layer3: next(),
                layer4: next(),
            },
        }
    }
}

fn conv(c_in: usize, c_out: usize, k: usize, stride: usize, pad: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([c_in, c_out], [k, k])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
        .with_bias(false)
        // torchvision: kaiming_normal_(mode="fan_out", nonlinearity="relu").
        .with_initializer(Initializer::KaimingNormal {
            gain: std::f64::consts::SQRT_2,
            fan_out_only: true,
        })
        .init(device)
}

/// The 1x1 strided projection of a block whose shape changes (torchvision `downsample`).
#[derive(Module, Debug)]
pub struct Downsample {
    /// `downsample.0`: 1x1 convolution, no bias.
    pub conv: Conv2d,
    /// `downsample.1`: batch norm.
    pub bn: BatchNorm,
}

/// torchvision's `BasicBlock`: two 3x3 conv + BN, ReLU, identity or projected shortcut.
#[derive(Module, Debug)]
pub struct BasicBlock {
    /// 3x3, carries the stride.
    pub conv1: Conv2d,
    /// BN after `conv1`.
    pub bn1: BatchNorm,
    /// 3x3, stride 1.
    pub conv2: Conv2d,
    /// BN after `conv2`.
    pub bn2: BatchNorm,
    /// Shortcut projection when stride or width change.
    pub downsample: Option<Downsample>,
}

impl BasicBlock {
    fn new(c_in: usize, c_out: usize, stride: usize, device: &Device) -> Self {
        let downsample = (stride != 1 || c_in != c_out).then(|| Downsample {
            conv: conv(c_in, c_out, 1, stride, 0, device),
            bn: BatchNormConfig::new(c_out).init(device),
        });
        Self {
            conv1: conv(c_in, c_out, 3, stride, 1, device),
            bn1: BatchNormConfig::new(c_out).init(device),
            conv2: conv(c_out, c_out, 3, 1, 1, device),
            bn2: BatchNormConfig::new(c_out).init(device),
            downsample,
        }
    }

    /// The block on a batch whose batch norms take statistics per group of consecutive
    /// samples (`groups` sums to `B`; see [`kernels::batch_norm_groups`]).
    ///
    /// # Shapes
    /// `[B, c_in, H, W]` -> `[B, c_out, H / stride, W / stride]`.
    pub fn forward(&self, x: Tensor<4>, groups: &[usize]) -> Tensor<4> {
        let bn = |bn, x, relu| batch_norm_groups(bn, x, groups, relu);
        let identity = match &self.downsample {
            Some(d) => bn(&d.bn, conv2d_module(&d.conv, x.clone(), None), false),
            None => x.clone(),
        };
        let out = bn(&self.bn1, conv2d_module(&self.conv1, x, None), true);
        let out = bn(&self.bn2, conv2d_module(&self.conv2, out, None), false);
        relu(out + identity)
    }
}

/// The torchvision ResNet trunk without its classifier (`fc` is not used by Monodepth2).
#[derive(Module, Debug)]
pub struct ResNet {
    /// 7x7 stride-2 stem, weight `[w, 3 * num_input_images, 7, 7]`.
    pub conv1: Conv2d,
    /// Stem BN.
    pub bn1: BatchNorm,
    /// 3x3 stride-2 max pool.
    pub maxpool: MaxPool2d,
    /// Stage 1, width `w`, stride 1.
    pub layer1: Vec<BasicBlock>,
    /// Stage 2, width `2w`, stride 2.
    pub layer2: Vec<BasicBlock>,
    /// Stage 3, width `4w`, stride 2.
    pub layer3: Vec<BasicBlock>,
    /// Stage 4, width `8w`, stride 2.
    pub layer4: Vec<BasicBlock>,
}

/// Monodepth2's ResNet encoder; the trunk sits under `encoder` as in the checkpoints.
#[derive(Module, Debug)]
pub struct ResnetEncoder {
    /// The ResNet trunk.
    pub encoder: ResNet,
}

impl ResnetEncoder {
    /// Number of stacked input images (from the stem's weight).
    pub fn num_input_images(&self) -> usize {
        self.encoder.conv1.weight.dims()[1] / 3
    }

    /// Channels of the five features (from the weights, so loaded models report truly).
    pub fn num_ch_enc(&self) -> [usize; 5] {
        let w = self.encoder.conv1.weight.dims()[0];
        [w, w, 2 * w, 4 * w, 8 * w]
    }

    /// Runs the encoder on images in `[0, 1]`; normalisation `(x - 0.45) / 0.225` is inside.
    ///
    /// # Shapes
    /// `[B, 3 * num_input_images, H, W]` -> five features
    /// `[B, w, H/2, W/2]`, `[B, w, H/4, W/4]`, `[B, 2w, H/8, W/8]`, `[B, 4w, H/16, W/16]`,
    /// `[B, 8w, H/32, W/32]` (ceil division for sizes not divisible by 32).
    pub fn forward(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let b = x.dims()[0];
        self.forward_groups(x, &[b])
    }

    /// [`Self::forward`] on several independent batches joined along the batch (`groups` holds
    /// each one's sample count): in training every batch norm takes each group's own
    /// statistics, so the features equal one forward per group, at the cost of one.
    ///
    /// # Panics
    /// If `groups` does not sum to `B` or holds a 0.
    ///
    /// # Shapes
    /// As [`Self::forward`].
    pub fn forward_groups(&self, x: Tensor<4>, groups: &[usize]) -> Vec<Tensor<4>> {
        let e = &self.encoder;
        let x = (x - INPUT_MEAN).div_scalar(INPUT_STD);
        let f0 = batch_norm_groups(&e.bn1, conv2d_module(&e.conv1, x, None), groups, true);
        let mut x = max_pool2d_module(&e.maxpool, f0.clone());
        let mut features = vec![f0];
        for layer in [&e.layer1, &e.layer2, &e.layer3, &e.layer4] {
            for block in layer {
                x = block.forward(x, groups);
            }
            features.push(x.clone());
        }
        features
    }
}
