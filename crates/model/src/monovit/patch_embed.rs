//! MPViT's multi-path patch embedding (`DWCPatchEmbed`, `Patch_Embed_stage`): a chain of
//! `num_path` depth-wise separable 3x3 convolutions, the first with stride 2; path `i` takes the
//! output of the `i + 1`-th convolution, so the paths see growing receptive fields at one scale.

use burn::prelude::*;

use super::conv_bn::DwConv2dBn;

/// Kernel of the patch-embedding convolutions.
const PATCH_KERNEL: usize = 3;
/// Stride of the first patch embedding of a stage (every MPViT stage downsamples).
const FIRST_STRIDE: usize = 2;

/// One patch embedding. Keys `patch_conv.{dwconv,pwconv,bn}.*`.
#[derive(Module, Debug)]
pub struct DwcPatchEmbed {
    /// The depth-wise separable convolution.
    pub patch_conv: DwConv2dBn,
}

/// A stage's patch embeddings. Keys `patch_embeds.{i}.patch_conv.*`.
#[derive(Module, Debug)]
pub struct PatchEmbedStage {
    /// `num_path` chained embeddings; only the first has stride 2.
    pub patch_embeds: Vec<DwcPatchEmbed>,
}

impl PatchEmbedStage {
    /// `num_path` embeddings on `channels`.
    pub fn new(channels: usize, num_path: usize, device: &Device) -> Self {
        let patch_embeds = (0..num_path)
            .map(|i| DwcPatchEmbed {
                patch_conv: DwConv2dBn::new(
                    channels,
                    PATCH_KERNEL,
                    if i == 0 { FIRST_STRIDE } else { 1 },
                    device,
                ),
            })
            .collect();
        Self { patch_embeds }
    }

    /// # Shapes
    /// `[B, C, H, W]` -> `num_path` tensors `[B, C, ceil(H/2), ceil(W/2)]` (the input of each path).
    pub fn forward(&self, mut x: Tensor<4>) -> Vec<Tensor<4>> {
        let mut outs = Vec::with_capacity(self.patch_embeds.len());
        for pe in &self.patch_embeds {
            x = pe.patch_conv.forward(x);
            outs.push(x.clone());
        }
        outs
    }
}
