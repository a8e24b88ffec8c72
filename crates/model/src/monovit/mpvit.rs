//! MPViT encoder as MonoViT uses it (Lee et al., "MPViT: Multi-Path Vision Transformer for Dense
//! Prediction", CVPR 2022; `mpvit_small` in zxcqlf/MonoViT `networks/mpvit.py`).
//!
//! Stem (3x3 s2 conv -> C0/2, 3x3 conv -> C0, each BN + Hardswish), then four stages. A stage is
//! a multi-path patch embedding (`num_path` chained depth-wise separable convs, the first with
//! stride 2) and an MHCA stage: one transformer encoder per path, an inverted-residual local path
//! on path 0, concatenation `(num_path + 1) C` and a 1x1 aggregation conv (BN + Hardswish) to the
//! next stage's width (the last stage keeps its own). The stem output and the four stage outputs
//! are the five features; there is no input normalisation and no classification head.
//!
//! | preset | widths | layers | paths | params |
//! |---|---|---|---|---|
//! | [`MpvitConfig::small`] | 64, 128, 216, 288 | 1, 3, 6, 3 | 2, 3, 3, 3 | 22,603,400 |
//! | [`MpvitConfig::tiny`] (tests) | 8, 16, 24, 32 | 1, 1, 2, 1 | 2, 3, 3, 3 | 125,556 |

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::hard_swish;

use super::attention::MhcaEncoder;
use super::conv_bn::{Conv2dBn, conv_init};
use super::patch_embed::PatchEmbedStage;

/// Number of MPViT stages.
pub const NUM_STAGES: usize = 4;
/// Kernel of the stem convolutions and of the inverted-residual depth-wise conv.
const KERNEL_3: usize = 3;

/// Configuration of an [`MonovitEncoder`]. `MpvitConfig::new()` is MPViT-small.
#[derive(Config, Debug)]
pub struct MpvitConfig {
    /// Channels of the four stages (the stem outputs `embed_dims[0]`).
    #[config(default = "vec![64, 128, 216, 288]")]
    pub embed_dims: Vec<usize>,
    /// Transformer layers per encoder in each stage.
    #[config(default = "vec![1, 3, 6, 3]")]
    pub num_layers: Vec<usize>,
    /// Paths (patch-embedding depths / parallel encoders) per stage.
    #[config(default = "vec![2, 3, 3, 3]")]
    pub num_path: Vec<usize>,
    /// Attention heads (all stages).
    #[config(default = 8)]
    pub num_heads: usize,
    /// MLP hidden ratio (all stages).
    #[config(default = 4)]
    pub mlp_ratio: usize,
    /// Largest drop-path rate; rates grow linearly from 0 over all layers of all stages.
    #[config(default = 0.2)]
    pub drop_path_rate: f64,
    /// CRPE head groups as `(window, heads)`; the heads must sum to `num_heads`.
    #[config(default = "vec![(3, 2), (5, 3), (7, 3)]")]
    pub crpe_windows: Vec<(usize, usize)>,
    /// Input channels.
    #[config(default = 3)]
    pub in_channels: usize,
}

impl MpvitConfig {
    /// MPViT-small, MonoViT's encoder (22.60 M parameters without the ImageNet head).
    pub fn small() -> Self {
        Self::new()
    }

    /// A reduced preset with the same topology and key names (parity fixtures, fast tests).
    pub fn tiny() -> Self {
        Self::new()
            .with_embed_dims(vec![8, 16, 24, 32])
            .with_num_layers(vec![1, 1, 2, 1])
    }

    /// Channels of the five output features: `[C0, C1, C2, C3, C3]`.
    pub fn num_ch_enc(&self) -> [usize; 5] {
        let d = &self.embed_dims;
        [d[0], d[1], d[2], d[3], d[3]]
    }

    /// Drop-path rate of every layer, per stage: `linspace(0, drop_path_rate, sum(num_layers))`.
    pub fn drop_path_rates(&self) -> Vec<Vec<f64>> {
        let total: usize = self.num_layers.iter().sum();
        let rate = |i: usize| {
            if total > 1 {
                self.drop_path_rate * i as f64 / (total - 1) as f64
            } else {
                0.0
            }
        };
        let mut start = 0;
        self.num_layers
            .iter()
            .map(|&n| {
                let r = (start..start + n).map(rate).collect();
                start += n;
                r
            })
            .collect()
    }

    fn assertions(&self) {
        for (name, v) in [
            ("embed_dims", &self.embed_dims),
            ("num_layers", &self.num_layers),
            ("num_path", &self.num_path),
        ] {
            assert_eq!(
                v.len(),
                NUM_STAGES,
                "MpvitConfig.{name} needs {NUM_STAGES} entries"
            );
        }
        for &d in &self.embed_dims {
            assert!(
                d % self.num_heads == 0 && d % 2 == 0,
                "MpvitConfig: width {d} must be even and divisible by num_heads {}",
                self.num_heads
            );
        }
        let heads: usize = self.crpe_windows.iter().map(|&(_, h)| h).sum();
        assert_eq!(
            heads, self.num_heads,
            "MpvitConfig: CRPE head groups must sum to num_heads"
        );
        assert!(
            self.num_path.iter().all(|&p| p >= 1),
            "MpvitConfig: every stage needs a path"
        );
    }

    /// Builds the encoder.
    ///
    /// # Panics
    /// If the configuration is inconsistent (see the field docs).
    pub fn init(&self, device: &Device) -> MonovitEncoder {
        self.assertions();
        let d = &self.embed_dims;
        let stem = vec![
            Conv2dBn::new([self.in_channels, d[0] / 2], KERNEL_3, 2, 1, true, device),
            Conv2dBn::new([d[0] / 2, d[0]], KERNEL_3, 1, 1, true, device),
        ];
        let patch_embed_stages = (0..NUM_STAGES)
            .map(|i| PatchEmbedStage::new(d[i], self.num_path[i], device))
            .collect();
        let dpr = self.drop_path_rates();
        let mhca_stages = (0..NUM_STAGES)
            .map(|i| {
                let out = if i + 1 < NUM_STAGES { d[i + 1] } else { d[i] };
                MhcaStage::new(self, i, out, &dpr[i], device)
            })
            .collect();
        MonovitEncoder {
            stem,
            patch_embed_stages,
            mhca_stages,
        }
    }
}

/// Inverted-residual local path (`ResBlock`, key `InvRes` in PyTorch):
/// `x + conv2(HS(BN(DW3x3(conv1(x)))))`, `conv1` = 1x1 BN Hardswish, `conv2` = 1x1 BN.
#[derive(Module, Debug)]
pub struct ResBlock {
    /// 1x1 conv + BN + Hardswish.
    pub conv1: Conv2dBn,
    /// Depth-wise 3x3 conv without bias, weight `[C, 1, 3, 3]`.
    pub dwconv: Conv2d,
    /// BatchNorm after the depth-wise conv.
    pub norm: BatchNorm,
    /// 1x1 conv + BN (no activation).
    pub conv2: Conv2dBn,
}

impl ResBlock {
    /// A block on `channels` (hidden width = `channels`).
    pub fn new(channels: usize, device: &Device) -> Self {
        Self {
            conv1: Conv2dBn::new([channels, channels], 1, 1, 0, true, device),
            dwconv: Conv2dConfig::new([channels, channels], [KERNEL_3, KERNEL_3])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .with_groups(channels)
                .with_bias(false)
                .with_initializer(conv_init(KERNEL_3, channels, channels))
                .init(device),
            norm: BatchNormConfig::new(channels).init(device),
            conv2: Conv2dBn::new([channels, channels], 1, 1, 0, false, device),
        }
    }

    /// # Shapes
    /// `[B, C, H, W]` -> `[B, C, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let feat = self.conv1.forward(x.clone());
        let feat = hard_swish(kernels::batch_norm(
            &self.norm,
            self.dwconv.forward(feat),
            false,
        ));
        x + self.conv2.forward(feat)
    }
}

/// One MHCA stage (`MHCA_stage`): per-path encoders, the local path, aggregation.
#[derive(Module, Debug)]
pub struct MhcaStage {
    /// One transformer encoder per path.
    pub mhca_blks: Vec<MhcaEncoder>,
    /// The inverted-residual local path on path 0 (`InvRes` in PyTorch).
    pub inv_res: ResBlock,
    /// 1x1 conv + BN + Hardswish, `(num_path + 1) C -> C_out`.
    pub aggregate: Conv2dBn,
}

impl MhcaStage {
    fn new(cfg: &MpvitConfig, stage: usize, out: usize, dpr: &[f64], device: &Device) -> Self {
        let dim = cfg.embed_dims[stage];
        let paths = cfg.num_path[stage];
        Self {
            mhca_blks: (0..paths)
                .map(|_| {
                    MhcaEncoder::new(
                        dim,
                        cfg.num_heads,
                        cfg.mlp_ratio,
                        &cfg.crpe_windows,
                        dpr,
                        device,
                    )
                })
                .collect(),
            inv_res: ResBlock::new(dim, device),
            aggregate: Conv2dBn::new([dim * (paths + 1), out], 1, 1, 0, true, device),
        }
    }

    /// # Shapes
    /// `num_path` inputs `[B, C, H, W]` -> `[B, C_out, H, W]`.
    pub fn forward(&self, inputs: Vec<Tensor<4>>) -> Tensor<4> {
        let mut outs = Vec::with_capacity(inputs.len() + 1);
        outs.push(self.inv_res.forward(inputs[0].clone()));
        for (x, enc) in inputs.into_iter().zip(&self.mhca_blks) {
            outs.push(enc.forward(x));
        }
        // [B, (num_path + 1) C, H, W]
        self.aggregate.forward(Tensor::cat(outs, 1))
    }
}

/// MonoViT's depth encoder: MPViT without its classification head.
/// Keys `stem.{0,1}.*`, `patch_embed_stages.S.*`, `mhca_stages.S.*` as in `encoder.pth`.
#[derive(Module, Debug)]
pub struct MonovitEncoder {
    /// Two conv + BN + Hardswish layers, the first with stride 2.
    pub stem: Vec<Conv2dBn>,
    /// Multi-path patch embeddings of the four stages.
    pub patch_embed_stages: Vec<PatchEmbedStage>,
    /// MHCA stages.
    pub mhca_stages: Vec<MhcaStage>,
}

impl MonovitEncoder {
    /// Channels of the five features (`[64, 128, 216, 288, 288]` for MPViT-small).
    pub fn num_ch_enc(&self) -> [usize; 5] {
        let mut ch = [0; 5];
        ch[0] = self.stem[1].conv.weight.dims()[0];
        for (i, st) in self.mhca_stages.iter().enumerate() {
            ch[i + 1] = st.aggregate.conv.weight.dims()[0];
        }
        ch
    }

    /// Encodes an image batch in `[0, 1]` (no normalisation is applied).
    ///
    /// # Shapes
    /// `[B, 3, H, W]` -> five features `[B, C_i, H / 2^(i+1), W / 2^(i+1)]`, `i = 0..4`
    /// (sizes rounded up; `H`, `W` multiples of 32 give exact halvings, as the decoder needs).
    pub fn forward(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let mut x = x;
        for layer in &self.stem {
            x = layer.forward(x);
        }
        let mut feats = Vec::with_capacity(NUM_STAGES + 1);
        feats.push(x.clone()); // [B, C0, H/2, W/2]
        for (pe, stage) in self.patch_embed_stages.iter().zip(&self.mhca_stages) {
            x = stage.forward(pe.forward(x));
            feats.push(x.clone());
        }
        feats
    }
}
