//! The trained modules as one burn module, so one optimiser and one checkpoint cover both.

use burn::prelude::*;
use model::{DepthModel, PoseNet, PoseNetConfig};

use crate::config::ModelConfig;

/// Depth and pose networks trained together.
#[derive(Module, Debug)]
pub struct Networks {
    /// The depth network (ResNet-18 or MonoViT).
    pub depth: DepthModel,
    /// The two-frame pose network (always ResNet-18, as in the paper).
    pub pose: PoseNet,
}

impl Networks {
    /// Fresh networks as `model` describes them (`base_width` 64 = the real networks).
    pub fn init(model: &ModelConfig, device: &Device) -> Self {
        Self {
            depth: DepthModel::init(model.backbone, model.base_width, device),
            pose: PoseNetConfig::new()
                .with_base_width(model.base_width)
                .init(device),
        }
    }
}
