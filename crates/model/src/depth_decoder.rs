//! Monodepth2's `DepthDecoder` (networks/depth_decoder.py): nearest x2 upsampling, skip
//! concatenation, ELU conv blocks and sigmoid disparity heads at scales 0..3.
//!
//! PyTorch keeps the blocks in a positional list, `decoder.0..9` = `upconv` (4,0), (4,1),
//! (3,0), ..., (0,1) and `decoder.10..13` = `dispconv` 0..3. Here they are two named lists,
//! `upconvs` and `dispconvs`; [`crate::weights`] holds the remap.

use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use crate::conv_block::{Conv3x3, ConvBlock};

/// Decoder widths of the real network, for encoder level 0..4.
pub const NUM_CH_DEC: [usize; 5] = [16, 32, 64, 128, 256];
/// Number of disparity scales (0 = full resolution).
pub const NUM_SCALES: usize = 4;
/// The coarsest decoder scale (disparities at 1, 1/2, 1/4, 1/8 of the input).
pub const MAX_SCALE: usize = NUM_SCALES - 1;

/// Configuration of a [`DepthDecoder`].
#[derive(Config, Debug)]
pub struct DepthDecoderConfig {
    /// Channels of the five encoder features.
    pub num_ch_enc: [usize; 5],
    /// Scale of the decoder widths relative to the real network, as `base_width / 64`
    /// ([`NUM_CH_DEC`] x `base_width / 64`); 64 is the real network.
    #[config(default = 64)]
    pub base_width: usize,
}

impl DepthDecoderConfig {
    /// Decoder widths `[16, 32, 64, 128, 256] * base_width / 64`.
    pub fn num_ch_dec(&self) -> [usize; 5] {
        NUM_CH_DEC.map(|c| (c * self.base_width / 64).max(1))
    }

    /// Builds the decoder.
    pub fn init(&self, device: &Device) -> DepthDecoder {
        let enc = self.num_ch_enc;
        let dec = self.num_ch_dec();
        let mut upconvs = Vec::with_capacity(10);
        for i in (0..5).rev() {
            let c_in = if i == 4 { enc[4] } else { dec[i + 1] };
            upconvs.push(ConvBlock::new(c_in, dec[i], device));
            let skip = if i > 0 { enc[i - 1] } else { 0 };
            upconvs.push(ConvBlock::new(dec[i] + skip, dec[i], device));
        }
        let dispconvs = (0..NUM_SCALES)
            .map(|s| Conv3x3::new(dec[s], 1, device))
            .collect();
        DepthDecoder { upconvs, dispconvs }
    }
}

/// Multi-scale disparity decoder.
#[derive(Module, Debug)]
pub struct DepthDecoder {
    /// Ten conv blocks, in the order (4,0), (4,1), (3,0), (3,1), ..., (0,1).
    pub upconvs: Vec<ConvBlock>,
    /// Disparity heads for scales 0..3.
    pub dispconvs: Vec<Conv3x3>,
}

impl DepthDecoder {
    /// Decodes encoder features into sigmoid disparities.
    ///
    /// # Shapes
    /// five features `[B, c_i, H / 2^(i+1), W / 2^(i+1)]` -> four disparities
    /// `[B, 1, H / 2^s, W / 2^s]` for s = 0..3 (index = scale).
    ///
    /// # Panics
    /// If fewer than five features are given.
    pub fn forward(&self, features: &[Tensor<4>]) -> Vec<Tensor<4>> {
        assert_eq!(
            features.len(),
            5,
            "DepthDecoder needs the five encoder features"
        );
        let mut disps: Vec<Option<Tensor<4>>> = vec![None; NUM_SCALES];
        let mut x = features[4].clone();
        for (step, i) in (0..5).rev().enumerate() {
            x = self.upconvs[2 * step].forward(x);
            // Nearest x2, then the skip of the next-finer encoder level (none at the finest).
            x = kernels::upsample_cat(x, (i > 0).then(|| features[i - 1].clone()));
            x = self.upconvs[2 * step + 1].forward(x);
            if i < NUM_SCALES {
                disps[i] = Some(sigmoid(self.dispconvs[i].forward(x.clone())));
            }
        }
        disps.into_iter().flatten().collect()
    }
}
