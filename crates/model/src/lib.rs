//! Depth and pose networks of BaseBoost on burn (backend-agnostic: every constructor takes a
//! `&Device`).
//!
//! - Monodepth2 ResNet-18 depth network ([`DepthNet`] = [`ResnetEncoder`] + [`DepthDecoder`]) and
//!   pose network ([`PoseNet`] = two-image [`ResnetEncoder`] + [`PoseDecoder`]).
//! - MonoViT (MPViT-small encoder + HR-Depth-style decoder) in [`monovit`].
//! - [`DepthModel`]: either depth network, as training, evaluation and inference hold it.
//! - Weights: Monodepth2 / torchvision `.pth` files, our own checkpoints and safetensors in
//!   [`weights`]; written back as Monodepth2 `.pth` folders by [`md2_export`] and [`torch_pth`].

#![forbid(unsafe_code)]
pub mod conv_block;
pub mod depth_decoder;
pub mod depth_model;
pub mod depth_net;
pub mod md2_export;
pub mod monovit;
pub mod pose_decoder;
pub mod pose_net;
pub mod resnet_encoder;
pub mod torch_pth;
pub mod weights;

pub use depth_decoder::{DepthDecoder, DepthDecoderConfig, MAX_SCALE};
pub use depth_model::{
    Backbone, DepthModel, MAX_INPUT_SIDE, MIN_INPUT_SIDE, MonovitDepthNet, SIZE_MULTIPLE,
    input_side_problem,
};
pub use depth_net::{
    DepthNet, DepthNetConfig, MAX_DEPTH, MIN_DEPTH, depth_to_logit, disp_to_depth,
};
pub use pose_decoder::{PoseDecoder, PoseDecoderConfig};
pub use pose_net::{PoseNet, PoseNetConfig};
pub use resnet_encoder::{ResnetEncoder, ResnetEncoderConfig};
pub use weights::WeightsError;
