//! HR-Depth-style nested dense-skip decoder as MonoViT uses it (Lyu et al., "HR-Depth: High
//! Resolution Self-Supervised Monocular Depth Estimation", AAAI 2021; MonoViT `hr_decoder.py`).
//!
//! Nodes `X_ij` (row `i` = scale `H/2^(i+1)`, column `j`): `X_i0` are the encoder features,
//! features 1..4 first pass an [`AttentionModule`] (`f1..f4`, to `num_ch_enc[1..4]` channels).
//! Node `X_ij` (`j >= 1`) upsamples `X_{i+1,j-1}` after its `Conv_0` block and fuses it with all
//! `X_ik`, `k < j`: with an [`FseModule`] at 31, 22, 13, 04, else by concatenation (+ a 1x1
//! `downsample` when `j > 1`) and the `X_{i+1,j-1}_Conv_1` block. Evaluation order 01, 11, 21, 31,
//! 02, 12, 22, 03, 13, 04. Disparities (sigmoid, reflection-padded 3x3 convs):
//! scale 0 = `dispconv0(X_04_Conv_1(up2(X_04_Conv_0(X_04))))` at `H`, scale 1 from `X_04` (`H/2`),
//! scale 2 from `X_13` (`H/4`), scale 3 from `X_22` (`H/8`).
//!
//! `X_00_Conv_0`, `X_01_Conv_0`, `X_02_Conv_0` and `X_03_Conv_0` exist in the reference (and its
//! checkpoints and parameter count: 5,266,708 for MonoViT) but are never used in its forward;
//! they are kept so that `depth.pth` loads strictly.
//!
//! Key names: PyTorch `convs.X_ij_Conv_k.*`, `convs.X_ij_attention.*`, `convs.X_ij_downsample.*`
//! are the lower-case fields `convs.x_ij_conv_k` etc. here; `convs.f1..f4`, `convs.dispconv0..3`
//! as is (see [`super::weights`]).

use burn::prelude::*;
use burn::tensor::activation::sigmoid;

use super::hr_layers::{AttentionModule, Conv1x1, FseModule, upsample};
use crate::conv_block::{Conv3x3, ConvBlock};

/// Encoder features (and decoder rows) of the nested decoder.
pub const NUM_LEVELS: usize = 5;
/// Output scales `s = 0..3`.
pub const NUM_SCALES: usize = 4;

/// Configuration of an [`HrDepthDecoder`]. `HrDecoderConfig::new()` is MonoViT's decoder.
///
/// With `w = num_ch_enc[0]` the topology fixes `num_ch_enc = [w, w, 2w, 4w, 8w]` and
/// `num_ch_dec[1..4] = [w/2, w, 2w]`; `num_ch_dec[0]` (full-resolution head) is free and
/// `num_ch_dec[4]` is unused (kept for MonoViT's signature).
#[derive(Config, Debug)]
pub struct HrDecoderConfig {
    /// Channels of the five encoder features (`feat0` must have `num_ch_enc[0]`).
    #[config(default = "vec![64, 128, 216, 288, 288]")]
    pub ch_enc: Vec<usize>,
    /// Decoder-side widths of `X_i0` (outputs of the attention modules `f1..f4`).
    #[config(default = "vec![64, 64, 128, 256, 512]")]
    pub num_ch_enc: Vec<usize>,
    /// Decoder node widths.
    #[config(default = "vec![16, 32, 64, 128, 256]")]
    pub num_ch_dec: Vec<usize>,
    /// Channels of each disparity map.
    #[config(default = 1)]
    pub num_output_channels: usize,
}

impl HrDecoderConfig {
    /// MonoViT's decoder on MPViT-small features (5.27 M parameters).
    pub fn monovit() -> Self {
        Self::new()
    }

    /// The reduced decoder on [`super::MpvitConfig::tiny`] features (parity fixtures, tests).
    pub fn tiny() -> Self {
        Self::new()
            .with_ch_enc(vec![8, 16, 24, 32, 32])
            .with_num_ch_enc(vec![8, 8, 16, 32, 64])
            .with_num_ch_dec(vec![4, 4, 8, 16, 32])
    }

    fn assertions(&self) {
        let (c, e, d) = (&self.ch_enc, &self.num_ch_enc, &self.num_ch_dec);
        assert!(
            c.len() == NUM_LEVELS && e.len() == NUM_LEVELS && d.len() == NUM_LEVELS,
            "HrDecoderConfig: ch_enc, num_ch_enc and num_ch_dec need {NUM_LEVELS} entries each"
        );
        let w = e[0];
        assert!(
            c[0] == w && e == &[w, w, 2 * w, 4 * w, 8 * w] && w % 2 == 0,
            "HrDecoderConfig: need ch_enc[0] = num_ch_enc[0] = w (even) and num_ch_enc = \
             [w, w, 2w, 4w, 8w], got ch_enc {c:?}, num_ch_enc {e:?}"
        );
        assert!(
            d[1] * 2 == w && d[2] == w && d[3] == 2 * w,
            "HrDecoderConfig: need num_ch_dec[1..4] = [w/2, w, 2w] for w = {w}, got {d:?}"
        );
    }

    /// Builds the decoder.
    ///
    /// # Panics
    /// If the widths violate the topology (see the struct doc) or an SE block would have fewer
    /// than 16 channels.
    pub fn init(&self, device: &Device) -> HrDepthDecoder {
        self.assertions();
        let (c, e, d) = (&self.ch_enc, &self.num_ch_enc, &self.num_ch_dec);
        let dev = device;
        let cb = |i: usize, o: usize| ConvBlock::new(i, o, dev);
        // fSE at (row r, col k): high = e[r+1]/2, low = e[r] + d[r+1] (k - 1).
        let fse = |r: usize, k: usize| FseModule::new(e[r + 1] / 2, e[r] + d[r + 1] * (k - 1), dev);
        // Column-1 plain node (row r): cat(up(high) e[r+1]/2, X_r0 e[r]) -> d[r+1].
        let col1 = |r: usize| cb(e[r + 1] / 2 + e[r], d[r + 1]);
        // Column-k (k > 1) plain node: downsample cat -> 2 d[r+1], then ConvBlock -> d[r+1].
        let down = |r: usize, k: usize| {
            Conv1x1::new(e[r + 1] / 2 + e[r] + d[r + 1] * (k - 1), d[r + 1] * 2, dev)
        };
        let convs = HrDecoderConvs {
            f4: AttentionModule::new(c[4], e[4], dev),
            f3: AttentionModule::new(c[3], e[3], dev),
            f2: AttentionModule::new(c[2], e[2], dev),
            f1: AttentionModule::new(c[1], e[1], dev),
            // Conv_0 of node (i, j): e[i] -> e[i]/2, except row 0 beyond column 0: e[0]/2 -> e[0]/4.
            x_00_conv_0: cb(e[0], e[0] / 2),
            x_10_conv_0: cb(e[1], e[1] / 2),
            x_20_conv_0: cb(e[2], e[2] / 2),
            x_30_conv_0: cb(e[3], e[3] / 2),
            x_40_conv_0: cb(e[4], e[4] / 2),
            x_01_conv_0: cb(e[0] / 2, e[0] / 4),
            x_11_conv_0: cb(e[1], e[1] / 2),
            x_21_conv_0: cb(e[2], e[2] / 2),
            x_31_conv_0: cb(e[3], e[3] / 2),
            x_02_conv_0: cb(e[0] / 2, e[0] / 4),
            x_12_conv_0: cb(e[1], e[1] / 2),
            x_22_conv_0: cb(e[2], e[2] / 2),
            x_03_conv_0: cb(e[0] / 2, e[0] / 4),
            x_13_conv_0: cb(e[1], e[1] / 2),
            x_04_conv_0: cb(e[0] / 2, e[0] / 4),
            x_04_conv_1: cb(e[0] / 4, d[0]),
            x_31_attention: fse(3, 1),
            x_22_attention: fse(2, 2),
            x_13_attention: fse(1, 3),
            x_04_attention: fse(0, 4),
            x_10_conv_1: col1(0),
            x_20_conv_1: col1(1),
            x_30_conv_1: col1(2),
            x_02_downsample: down(0, 2),
            x_11_conv_1: cb(d[1] * 2, d[1]),
            x_12_downsample: down(1, 2),
            x_21_conv_1: cb(d[2] * 2, d[2]),
            x_03_downsample: down(0, 3),
            x_12_conv_1: cb(d[1] * 2, d[1]),
            dispconv0: Conv3x3::new(d[0], self.num_output_channels, dev),
            dispconv1: Conv3x3::new(d[1], self.num_output_channels, dev),
            dispconv2: Conv3x3::new(d[2], self.num_output_channels, dev),
            dispconv3: Conv3x3::new(d[3], self.num_output_channels, dev),
        };
        HrDepthDecoder { convs }
    }
}

/// The decoder's blocks, named as the PyTorch `convs` ModuleDict (lower-cased), in its
/// insertion order (which is also the order of the `decoder.N` alias list).
#[derive(Module, Debug)]
#[allow(missing_docs)]
pub struct HrDecoderConvs {
    pub f4: AttentionModule,
    pub f3: AttentionModule,
    pub f2: AttentionModule,
    pub f1: AttentionModule,
    pub x_00_conv_0: ConvBlock,
    pub x_10_conv_0: ConvBlock,
    pub x_20_conv_0: ConvBlock,
    pub x_30_conv_0: ConvBlock,
    pub x_40_conv_0: ConvBlock,
    pub x_01_conv_0: ConvBlock,
    pub x_11_conv_0: ConvBlock,
    pub x_21_conv_0: ConvBlock,
    pub x_31_conv_0: ConvBlock,
    pub x_02_conv_0: ConvBlock,
    pub x_12_conv_0: ConvBlock,
    pub x_22_conv_0: ConvBlock,
    pub x_03_conv_0: ConvBlock,
    pub x_13_conv_0: ConvBlock,
    pub x_04_conv_0: ConvBlock,
    pub x_04_conv_1: ConvBlock,
    pub x_31_attention: FseModule,
    pub x_22_attention: FseModule,
    pub x_13_attention: FseModule,
    pub x_04_attention: FseModule,
    pub x_10_conv_1: ConvBlock,
    pub x_20_conv_1: ConvBlock,
    pub x_30_conv_1: ConvBlock,
    pub x_02_downsample: Conv1x1,
    pub x_11_conv_1: ConvBlock,
    pub x_12_downsample: Conv1x1,
    pub x_21_conv_1: ConvBlock,
    pub x_03_downsample: Conv1x1,
    pub x_12_conv_1: ConvBlock,
    pub dispconv0: Conv3x3,
    pub dispconv1: Conv3x3,
    pub dispconv2: Conv3x3,
    pub dispconv3: Conv3x3,
}

/// MonoViT's depth decoder (`DepthDecoder` of `hr_decoder.py`).
#[derive(Module, Debug)]
pub struct HrDepthDecoder {
    /// All blocks (`convs.*` keys).
    pub convs: HrDecoderConvs,
}

/// Plain nested node: `conv_1(downsample?(cat(up2(conv_0(high)), lows)))`.
fn nest(
    conv_0: &ConvBlock,
    conv_1: &ConvBlock,
    downsample: Option<&Conv1x1>,
    high: Tensor<4>,
    lows: &[&Tensor<4>],
) -> Tensor<4> {
    let mut parts = Vec::with_capacity(lows.len() + 1);
    parts.push(upsample(conv_0.forward(high)));
    parts.extend(lows.iter().map(|t| (*t).clone()));
    let mut x = Tensor::cat(parts, 1);
    if let Some(ds) = downsample {
        x = ds.forward(x);
    }
    conv_1.forward(x)
}

fn cloned(ts: &[&Tensor<4>]) -> Vec<Tensor<4>> {
    ts.iter().map(|t| (*t).clone()).collect()
}

impl HrDepthDecoder {
    /// Decodes the five encoder features into disparities in `(0, 1)`.
    ///
    /// # Shapes
    /// `features[i]`: `[B, ch_enc[i], H / 2^(i+1), W / 2^(i+1)]`, `i = 0..4`, each exactly half
    /// the size of the previous -> `NUM_SCALES` disparities `[B, 1, H / 2^s, W / 2^s]`, `s = 0..3`.
    ///
    /// # Panics
    /// If there are not five features or their sizes do not halve exactly (input `H`, `W` must be
    /// multiples of 32).
    pub fn forward(&self, features: Vec<Tensor<4>>) -> Vec<Tensor<4>> {
        assert_eq!(
            features.len(),
            NUM_LEVELS,
            "HrDepthDecoder: expected {NUM_LEVELS} encoder features"
        );
        for i in 1..NUM_LEVELS {
            let [_, _, h0, w0] = features[i - 1].dims();
            let [_, _, h1, w1] = features[i].dims();
            assert!(
                h0 == 2 * h1 && w0 == 2 * w1,
                "HrDepthDecoder: feature {i} is {h1}x{w1} but feature {} is {h0}x{w0}; the input \
                 height and width must be multiples of 32",
                i - 1
            );
        }
        let c = &self.convs;
        let mut it = features.into_iter();
        let mut next = || it.next().expect("five features checked above");
        let x00 = next();
        let x10 = c.f1.forward(next());
        let x20 = c.f2.forward(next());
        let x30 = c.f3.forward(next());
        let x40 = c.f4.forward(next());

        let x01 = nest(&c.x_10_conv_0, &c.x_10_conv_1, None, x10.clone(), &[&x00]);
        let x11 = nest(&c.x_20_conv_0, &c.x_20_conv_1, None, x20.clone(), &[&x10]);
        let x21 = nest(&c.x_30_conv_0, &c.x_30_conv_1, None, x30.clone(), &[&x20]);
        let x31 = c
            .x_31_attention
            .forward(c.x_40_conv_0.forward(x40), vec![x30]);

        let x02 = nest(
            &c.x_11_conv_0,
            &c.x_11_conv_1,
            Some(&c.x_02_downsample),
            x11.clone(),
            &[&x00, &x01],
        );
        let x12 = nest(
            &c.x_21_conv_0,
            &c.x_21_conv_1,
            Some(&c.x_12_downsample),
            x21.clone(),
            &[&x10, &x11],
        );
        let x22 = c
            .x_22_attention
            .forward(c.x_31_conv_0.forward(x31), cloned(&[&x20, &x21]));

        let x03 = nest(
            &c.x_12_conv_0,
            &c.x_12_conv_1,
            Some(&c.x_03_downsample),
            x12.clone(),
            &[&x00, &x01, &x02],
        );
        let x13 = c.x_13_attention.forward(
            c.x_22_conv_0.forward(x22.clone()),
            cloned(&[&x10, &x11, &x12]),
        );

        let x04 = c
            .x_04_attention
            .forward(c.x_13_conv_0.forward(x13.clone()), vec![x00, x01, x02, x03]);

        let full = c
            .x_04_conv_1
            .forward(upsample(c.x_04_conv_0.forward(x04.clone())));
        vec![
            sigmoid(c.dispconv0.forward(full)),
            sigmoid(c.dispconv1.forward(x04)),
            sigmoid(c.dispconv2.forward(x13)),
            sigmoid(c.dispconv3.forward(x22)),
        ]
    }
}
