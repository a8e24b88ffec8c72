//! MPViT's multi-head convolutional attention (MHCA, from CoaT): factorised attention with a
//! convolutional relative position encoding (CRPE), a convolutional position encoding (CPE)
//! shared by all layers of an encoder, pre-LayerNorm residual blocks with an MLP.
//!
//! Factorised attention (per head, tokens `N`, channels per head `Ch`):
//! `FactorAtt(Q, K, V) = d^-1/2 · Q · (softmax_N(K)ᵀ · V)`, cost `O(N Ch²)` instead of `O(N² Ch)`.
//! CRPE: `Q ⊙ DWConv(V)` on the token image, the heads split into groups with windows
//! `{3: 2 heads, 5: 3 heads, 7: 3 heads}`.
//!
//! Key layout of one encoder (`mhca_stages.S.mhca_blks.P`): `cpe.proj.*`,
//! `crpe.conv_list.{0,1,2}.*`, `MHCA_layers.L.{factoratt_crpe.{qkv,proj},mlp.{fc1,fc2},norm1,norm2}.*`.
//! PyTorch registers the shared CPE/CRPE again under every layer (`MHCA_layers.L.cpe.*`,
//! `MHCA_layers.L.crpe.*`, `MHCA_layers.L.factoratt_crpe.crpe.*`): those keys are aliases of the
//! same tensors and exist once here.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::{gelu, softmax};

use super::drop_path::DropPath;

/// LayerNorm epsilon of MPViT's transformer blocks.
pub const LAYER_NORM_EPS: f64 = 1e-6;
/// Kernel of the convolutional position encoding.
const CPE_KERNEL: usize = 3;
/// Std of MPViT's (truncated at ±2, i.e. ±100 std: effectively plain) normal init of `Linear`s.
const LINEAR_INIT_STD: f64 = 0.02;

fn linear(d_in: usize, d_out: usize, device: &Device) -> Linear {
    LinearConfig::new(d_in, d_out)
        .with_initializer(Initializer::Normal {
            mean: 0.0,
            std: LINEAR_INIT_STD,
        })
        .init(device)
}

fn depthwise(channels: usize, kernel: usize, device: &Device) -> Conv2d {
    let pad = kernel / 2;
    Conv2dConfig::new([channels, channels], [kernel, kernel])
        .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
        .with_groups(channels)
        .init(device)
}

/// `[B, N, C]` tokens -> `[B, C, H, W]` image (`N = H W`, row-major).
fn tokens_to_image(x: Tensor<3>, [h, w]: [usize; 2]) -> Tensor<4> {
    let [b, _, c] = x.dims();
    x.swap_dims(1, 2).reshape([b, c, h, w])
}

/// `[B, C, H, W]` image -> `[B, H W, C]` tokens.
pub(crate) fn image_to_tokens(x: Tensor<4>) -> Tensor<3> {
    x.flatten::<3>(2, 3).swap_dims(1, 2)
}

/// Convolutional position encoding `x + DWConv3x3(x)` (`ConvPosEnc`). Keys `proj.{weight,bias}`.
#[derive(Module, Debug)]
pub struct ConvPosEnc {
    /// Depth-wise 3x3 conv with bias, weight `[C, 1, 3, 3]`.
    pub proj: Conv2d,
}

impl ConvPosEnc {
    /// A CPE on `dim` channels.
    pub fn new(dim: usize, device: &Device) -> Self {
        Self {
            proj: depthwise(dim, CPE_KERNEL, device),
        }
    }

    /// # Shapes
    /// tokens `[B, H W, C]` -> `[B, H W, C]`.
    pub fn forward(&self, x: Tensor<3>, hw: [usize; 2]) -> Tensor<3> {
        let img = tokens_to_image(x, hw);
        image_to_tokens(self.proj.forward(img.clone()) + img)
    }
}

/// Convolutional relative position encoding `Q ⊙ DWConv(V)` (`ConvRelPosEnc`).
/// Keys `conv_list.{i}.{weight,bias}`, one depth-wise conv per window group.
#[derive(Module, Debug)]
pub struct ConvRelPosEnc {
    /// Depth-wise `w x w` convs (with bias) over `heads_i * Ch` channels, in window order.
    pub conv_list: Vec<Conv2d>,
}

impl ConvRelPosEnc {
    /// A CRPE for `head_ch` channels per head and `(window, heads)` groups.
    pub fn new(head_ch: usize, windows: &[(usize, usize)], device: &Device) -> Self {
        let conv_list = windows
            .iter()
            .map(|&(w, h)| depthwise(h * head_ch, w, device))
            .collect();
        Self { conv_list }
    }

    /// # Shapes
    /// `q`, `v`: `[B, heads, H W, Ch]` -> `[B, heads, H W, Ch]`.
    pub fn forward(&self, q: Tensor<4>, v: Tensor<4>, [h, w]: [usize; 2]) -> Tensor<4> {
        let [b, heads, n, ch] = q.dims();
        // [B, heads, N, Ch] -> [B, heads * Ch, H, W]
        let v_img = v.swap_dims(2, 3).reshape([b, heads * ch, h, w]);
        // Each depth-wise conv covers as many channels as it has filters.
        let splits = self.conv_list.iter().map(|c| c.weight.dims()[0]).collect();
        let parts = v_img.split_with_sizes(splits, 1);
        let conv_v = Tensor::cat(
            self.conv_list
                .iter()
                .zip(parts)
                .map(|(conv, p)| conv.forward(p))
                .collect(),
            1,
        );
        // [B, heads * Ch, H, W] -> [B, heads, N, Ch]
        let conv_v = conv_v.reshape([b, heads, ch, n]).swap_dims(2, 3);
        q * conv_v
    }
}

/// Factorised attention with CRPE (`FactorAtt_ConvRelPosEnc`). Keys `qkv.*` (with bias),
/// `proj.*`; the CRPE is the encoder's shared one.
#[derive(Module, Debug)]
pub struct FactorAttConvRelPosEnc {
    /// `C -> 3 C` projection to Q, K, V (bias on).
    pub qkv: Linear,
    /// Output projection `C -> C`.
    pub proj: Linear,
    /// Number of heads.
    pub num_heads: usize,
}

impl FactorAttConvRelPosEnc {
    /// Attention over `dim` channels with `num_heads` heads.
    pub fn new(dim: usize, num_heads: usize, device: &Device) -> Self {
        Self {
            qkv: linear(dim, 3 * dim, device),
            proj: linear(dim, dim, device),
            num_heads,
        }
    }

    /// # Shapes
    /// tokens `[B, H W, C]` -> `[B, H W, C]`.
    pub fn forward(&self, x: Tensor<3>, crpe: &ConvRelPosEnc, hw: [usize; 2]) -> Tensor<3> {
        let [b, n, c] = x.dims();
        let heads = self.num_heads;
        let ch = c / heads;
        // [B, N, 3C] laid out as [3][heads][Ch] along the last axis.
        let mut qkv = self
            .qkv
            .forward(x)
            .chunk(3, 2)
            .into_iter()
            .map(|t| t.reshape([b, n, heads, ch]).swap_dims(1, 2)); // [B, heads, N, Ch]
        let (Some(q), Some(k), Some(v)) = (qkv.next(), qkv.next(), qkv.next()) else {
            unreachable!("chunk(3) yields three tensors");
        };
        let k_softmax = softmax(k, 2); // over tokens
        let kv = k_softmax.swap_dims(2, 3).matmul(v.clone()); // [B, heads, Ch, Ch]
        let factor_att = q.clone().matmul(kv); // [B, heads, N, Ch]
        let crpe = crpe.forward(q, v, hw);
        let scale = (ch as f64).powf(-0.5);
        let out = (factor_att * scale + crpe)
            .swap_dims(1, 2)
            .reshape([b, n, c]);
        self.proj.forward(out)
    }
}

/// Transformer MLP `fc2(GELU(fc1(x)))` (`Mlp`). Keys `fc1.*`, `fc2.*`.
#[derive(Module, Debug)]
pub struct Mlp {
    /// `C -> ratio C`.
    pub fc1: Linear,
    /// `ratio C -> C`.
    pub fc2: Linear,
}

impl Mlp {
    /// An MLP `dim -> hidden -> dim`.
    pub fn new(dim: usize, hidden: usize, device: &Device) -> Self {
        Self {
            fc1: linear(dim, hidden, device),
            fc2: linear(hidden, dim, device),
        }
    }

    /// # Shapes
    /// `[B, N, C]` -> `[B, N, C]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        self.fc2.forward(gelu(self.fc1.forward(x)))
    }
}

/// One MHCA layer (`MHCABlock`): `x = CPE(x); x += DP(Att(LN1 x)); x += DP(MLP(LN2 x))`.
#[derive(Module, Debug)]
pub struct MhcaBlock {
    /// Factorised attention.
    pub factoratt_crpe: FactorAttConvRelPosEnc,
    /// MLP with ratio 4 (MPViT-small).
    pub mlp: Mlp,
    /// Pre-attention LayerNorm (eps 1e-6).
    pub norm1: LayerNorm,
    /// Pre-MLP LayerNorm (eps 1e-6).
    pub norm2: LayerNorm,
    /// Stochastic depth on both residual branches.
    pub drop_path: DropPath,
}

impl MhcaBlock {
    /// A layer on `dim` channels.
    pub fn new(
        dim: usize,
        num_heads: usize,
        mlp_ratio: usize,
        drop_path: f64,
        device: &Device,
    ) -> Self {
        let norm = || {
            LayerNormConfig::new(dim)
                .with_epsilon(LAYER_NORM_EPS)
                .init(device)
        };
        Self {
            factoratt_crpe: FactorAttConvRelPosEnc::new(dim, num_heads, device),
            mlp: Mlp::new(dim, dim * mlp_ratio, device),
            norm1: norm(),
            norm2: norm(),
            drop_path: DropPath::new(drop_path),
        }
    }

    /// # Shapes
    /// tokens `[B, H W, C]` -> `[B, H W, C]`.
    pub fn forward(
        &self,
        x: Tensor<3>,
        cpe: &ConvPosEnc,
        crpe: &ConvRelPosEnc,
        hw: [usize; 2],
    ) -> Tensor<3> {
        let x = cpe.forward(x, hw);
        let att = self
            .factoratt_crpe
            .forward(self.norm1.forward(x.clone()), crpe, hw);
        let x = x + self.drop_path.forward(att);
        let mlp = self.mlp.forward(self.norm2.forward(x.clone()));
        x + self.drop_path.forward(mlp)
    }
}

/// One path's transformer encoder (`MHCAEncoder`): layers sharing one CPE and one CRPE.
#[derive(Module, Debug)]
pub struct MhcaEncoder {
    /// The shared convolutional position encoding.
    pub cpe: ConvPosEnc,
    /// The shared convolutional relative position encoding.
    pub crpe: ConvRelPosEnc,
    /// The layers (`MHCA_layers` in PyTorch).
    pub mhca_layers: Vec<MhcaBlock>,
}

impl MhcaEncoder {
    /// An encoder on `dim` channels with one drop-path rate per layer.
    pub fn new(
        dim: usize,
        num_heads: usize,
        mlp_ratio: usize,
        crpe_windows: &[(usize, usize)],
        drop_path: &[f64],
        device: &Device,
    ) -> Self {
        Self {
            cpe: ConvPosEnc::new(dim, device),
            crpe: ConvRelPosEnc::new(dim / num_heads, crpe_windows, device),
            mhca_layers: drop_path
                .iter()
                .map(|&p| MhcaBlock::new(dim, num_heads, mlp_ratio, p, device))
                .collect(),
        }
    }

    /// # Shapes
    /// `[B, C, H, W]` -> `[B, C, H, W]` (internally tokens `[B, H W, C]`).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [b, c, h, w] = x.dims();
        let mut t = image_to_tokens(x);
        for layer in &self.mhca_layers {
            t = layer.forward(t, &self.cpe, &self.crpe, [h, w]);
        }
        // [B, N, C] -> [B, C, H, W]
        t.reshape([b, h, w, c]).permute([0, 3, 1, 2])
    }
}
