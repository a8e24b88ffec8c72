//! The Monodepth2 pose network: a separate two-image ResNet-18 encoder and the pose decoder.

use burn::prelude::*;

use crate::pose_decoder::{PoseDecoder, PoseDecoderConfig};
use crate::resnet_encoder::{ResnetEncoder, ResnetEncoderConfig};

/// Configuration of a [`PoseNet`].
#[derive(Config, Debug)]
pub struct PoseNetConfig {
    /// 64 is the real network; smaller keeps the topology for tests.
    #[config(default = 64)]
    pub base_width: usize,
}

impl PoseNetConfig {
    /// Builds the two-image encoder and the decoder.
    pub fn init(&self, device: &Device) -> PoseNet {
        let enc_cfg = ResnetEncoderConfig::new()
            .with_base_width(self.base_width)
            .with_num_input_images(2);
        let decoder = PoseDecoderConfig::new(enc_cfg.num_ch_enc()[4])
            .with_base_width(self.base_width)
            .init(device);
        PoseNet {
            encoder: enc_cfg.init(device),
            decoder,
        }
    }
}

/// Two-frame relative pose regressor.
#[derive(Module, Debug)]
pub struct PoseNet {
    /// ResNet encoder over 6 channels (two frames in temporal order).
    pub encoder: ResnetEncoder,
    /// Pose head.
    pub decoder: PoseDecoder,
}

impl PoseNet {
    /// Axis-angle and translation of frame 0 of the pair (what Monodepth2 uses).
    ///
    /// # Shapes
    /// `[B, 6, H, W]` (the two frames concatenated in temporal order) ->
    /// (axisangle `[B, 3]`, translation `[B, 3]`).
    pub fn forward(&self, pair: Tensor<4>) -> (Tensor<2>, Tensor<2>) {
        let b = pair.dims()[0];
        self.forward_groups(pair, &[b])
    }

    /// [`Self::forward`] on several batches of pairs joined along the batch, `groups` holding
    /// each batch's size: the encoder's training batch norms take each group's own statistics
    /// (the decoder has none), so the poses equal one forward per group, in one pass.
    ///
    /// # Panics
    /// If `groups` does not sum to `B` or holds a 0.
    ///
    /// # Shapes
    /// As [`Self::forward`].
    pub fn forward_groups(&self, pair: Tensor<4>, groups: &[usize]) -> (Tensor<2>, Tensor<2>) {
        let features = self.encoder.forward_groups(pair, groups);
        let last = features
            .into_iter()
            .next_back()
            .expect("encoder returns five features");
        let (axisangle, translation) = self.decoder.forward(last);
        let b = axisangle.dims()[0];
        let first = |t: Tensor<4>| t.narrow(1, 0, 1).reshape([b, 3]);
        (first(axisangle), first(translation))
    }

    /// Runs the network on a pair given as two images.
    ///
    /// # Shapes
    /// `[B, 3, H, W]`, `[B, 3, H, W]` -> (axisangle `[B, 3]`, translation `[B, 3]`).
    pub fn forward_pair(&self, first: Tensor<4>, second: Tensor<4>) -> (Tensor<2>, Tensor<2>) {
        self.forward(Tensor::cat(vec![first, second], 1))
    }
}
