//! The Monodepth2 depth network (ResNet encoder + multi-scale decoder) and `disp_to_depth`.

use burn::prelude::*;

use crate::depth_decoder::{DepthDecoder, DepthDecoderConfig};
use crate::resnet_encoder::{ResnetEncoder, ResnetEncoderConfig};

/// Closest depth the network can express (Monodepth2 `--min_depth`).
pub const MIN_DEPTH: f32 = 0.1;
/// Farthest depth the network can express (Monodepth2 `--max_depth`).
pub const MAX_DEPTH: f32 = 100.0;

/// Configuration of a [`DepthNet`].
#[derive(Config, Debug)]
pub struct DepthNetConfig {
    /// 64 is the real network; smaller keeps the topology for tests.
    #[config(default = 64)]
    pub base_width: usize,
}

impl DepthNetConfig {
    /// Builds encoder and decoder.
    pub fn init(&self, device: &Device) -> DepthNet {
        let enc_cfg = ResnetEncoderConfig::new().with_base_width(self.base_width);
        let decoder = DepthDecoderConfig::new(enc_cfg.num_ch_enc())
            .with_base_width(self.base_width)
            .init(device);
        DepthNet {
            encoder: enc_cfg.init(device),
            decoder,
        }
    }
}

/// ResNet-18 encoder + depth decoder.
#[derive(Module, Debug)]
pub struct DepthNet {
    /// One-image ResNet encoder.
    pub encoder: ResnetEncoder,
    /// Disparity decoder.
    pub decoder: DepthDecoder,
}

impl DepthNet {
    /// Sigmoid disparities at scales 0..3.
    ///
    /// # Shapes
    /// `[B, 3, H, W]` (RGB in [0, 1], H and W multiples of 32) -> four `[B, 1, H/2^s, W/2^s]`.
    pub fn forward(&self, image: Tensor<4>) -> Vec<Tensor<4>> {
        self.decoder.forward(&self.encoder.forward(image))
    }
}

/// Converts the sigmoid output into scaled disparity and depth (Monodepth2 `disp_to_depth`):
/// `scaled = 1/max + (1/min - 1/max) * disp`, `depth = 1 / scaled`.
///
/// # Shapes
/// any `[..]` -> (scaled disparity, depth) of the same shape.
pub fn disp_to_depth<const D: usize>(
    disp: Tensor<D>,
    min_depth: f32,
    max_depth: f32,
) -> (Tensor<D>, Tensor<D>) {
    let min_disp = 1.0 / max_depth;
    let max_disp = 1.0 / min_depth;
    let scaled = disp * (max_disp - min_disp) + min_disp;
    let depth = scaled.clone().recip();
    (scaled, depth)
}
