//! MonoViT depth backbone: MPViT-small encoder and HR-Depth-style decoder.
//!
//! MonoViT (Zhao et al., 3DV 2022; code zxcqlf/MonoViT) pairs the MPViT multi-path vision
//! transformer (Lee et al., CVPR 2022) with HR-Depth's nested dense-skip decoder (Lyu et al.,
//! AAAI 2021). BaseBoostDepth's best model boosts this network.
//!
//! - [`MonovitEncoder`] ([`MpvitConfig::small`]): image `[B, 3, H, W]` in `[0, 1]` (no input
//!   normalisation) -> five features `[64@H/2, 128@H/4, 216@H/8, 288@H/16, 288@H/32]`.
//! - [`HrDepthDecoder`] ([`HrDecoderConfig::monovit`]): those features -> sigmoid disparities
//!   `[B, 1, H/2^s, W/2^s]` for scales `s = 0..3`.
//! - [`weights`]: MonoViT weight folders (`encoder.pth`, `depth.pth`) and the ImageNet
//!   `mpvit_small.pth`.
//!
//! Module field names equal the PyTorch state-dict keys wherever Rust allows, so loading needs
//! only the few remaps documented in [`weights`].

pub mod attention;
pub mod conv_bn;
pub mod drop_path;
pub mod hr_decoder;
pub mod hr_layers;
pub mod mpvit;
pub mod patch_embed;
pub mod weights;

/// Learning rate of the MPViT encoder in BaseBoostDepth's ViT recipe (AdamW param group;
/// docs/reference.md §1.7).
pub const ENCODER_LEARNING_RATE: f64 = 5e-5;
/// Learning rate of the depth decoder and the pose network in the same recipe.
pub const DECODER_LEARNING_RATE: f64 = 1e-4;
/// AdamW weight decay of the recipe (PyTorch's default).
pub const ADAMW_WEIGHT_DECAY: f64 = 0.01;

pub use hr_decoder::{HrDecoderConfig, HrDepthDecoder};
pub use mpvit::{MonovitEncoder, MpvitConfig};
pub use weights::{load_monovit_decoder, load_monovit_encoder, load_mpvit_imagenet};
