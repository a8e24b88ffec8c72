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

/// The logit whose sigmoid [`disp_to_depth`] turns into `depth`: the disparity heads' bias
/// that makes a fresh network predict `depth` everywhere (its weights add a little noise).
///
/// # Panics
/// Unless `min_depth < depth < max_depth`.
pub fn depth_to_logit(depth: f64, min_depth: f64, max_depth: f64) -> f64 {
    assert!(
        min_depth < depth && depth < max_depth,
        "depth {depth} outside ({min_depth}, {max_depth})"
    );
    let s = (1.0 / depth - 1.0 / max_depth) / (1.0 / min_depth - 1.0 / max_depth);
    (s / (1.0 - s)).ln()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_to_logit_inverts_disp_to_depth() {
        for depth in [0.2, 1.0, 10.0, 80.0] {
            let logit = depth_to_logit(depth, 0.1, 100.0);
            let s = 1.0 / (1.0 + (-logit).exp());
            let (_, back) = disp_to_depth(
                Tensor::<1>::from_floats([s as f32], &Device::flex()),
                0.1,
                100.0,
            );
            let back = back.into_scalar::<f32>();
            assert!(
                (f64::from(back) / depth - 1.0).abs() < 1e-5,
                "{depth}: {back}"
            );
        }
    }
}
