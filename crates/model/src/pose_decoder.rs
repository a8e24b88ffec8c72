//! Monodepth2's `PoseDecoder` (networks/pose_decoder.py): squeeze, two 3x3 convolutions,
//! a 1x1 to 6 numbers per frame, spatial mean, x 0.01, split into axis-angle and translation.
//!
//! Keys are `net.0..3` as in the checkpoints (squeeze, pose_0, pose_1, pose_2).

use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;

/// Hidden width of the real network.
pub const POSE_HIDDEN: usize = 256;
/// Monodepth2 scales the raw output by 0.01 so initial poses are near identity.
pub const POSE_SCALE: f32 = 0.01;
/// Monodepth2 predicts for 2 frames with the pair input and uses only the first.
pub const NUM_FRAMES_TO_PREDICT_FOR: usize = 2;

/// Configuration of a [`PoseDecoder`].
#[derive(Config, Debug)]
pub struct PoseDecoderConfig {
    /// Channels of the encoder's last feature.
    pub num_ch_enc_last: usize,
    /// Hidden width is `256 * base_width / 64`; 64 is the real network.
    #[config(default = 64)]
    pub base_width: usize,
}

impl PoseDecoderConfig {
    /// Builds the decoder.
    pub fn init(&self, device: &Device) -> PoseDecoder {
        let h = (POSE_HIDDEN * self.base_width / 64).max(1);
        let conv = |c_in: usize, c_out: usize, k: usize| {
            let p = k / 2;
            Conv2dConfig::new([c_in, c_out], [k, k])
                .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
                .init(device)
        };
        PoseDecoder {
            net: vec![
                conv(self.num_ch_enc_last, h, 1),
                conv(h, h, 3),
                conv(h, h, 3),
                conv(h, 6 * NUM_FRAMES_TO_PREDICT_FOR, 1),
            ],
        }
    }
}

/// Pose regression head.
#[derive(Module, Debug)]
pub struct PoseDecoder {
    /// squeeze (1x1), pose_0 (3x3), pose_1 (3x3), pose_2 (1x1).
    pub net: Vec<Conv2d>,
}

impl PoseDecoder {
    /// Regresses axis-angle and translation from the encoder's last feature.
    ///
    /// # Shapes
    /// `[B, C, h, w]` -> (axisangle `[B, 2, 1, 3]`, translation `[B, 2, 1, 3]`), as Monodepth2;
    /// only frame 0 is used by the trainer.
    pub fn forward(&self, last_feature: Tensor<4>) -> (Tensor<4>, Tensor<4>) {
        let mut out = relu(kernels::conv2d_module(&self.net[0], last_feature, None));
        for (i, conv) in self.net[1..].iter().enumerate() {
            out = kernels::conv2d_module(conv, out, None);
            if i < 2 {
                out = relu(out);
            }
        }
        let [b, c, _, _] = out.dims();
        // [B, 12, h, w] -> [B, 12]
        let out = out.mean_dim(3).mean_dim(2).reshape([b, c]) * POSE_SCALE;
        let out = out.reshape([b, NUM_FRAMES_TO_PREDICT_FOR, 1, 6]);
        let axisangle = out.clone().narrow(3, 0, 3);
        let translation = out.narrow(3, 3, 3);
        (axisangle, translation)
    }
}
