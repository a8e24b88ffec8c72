//! The trained modules as one burn module, so one optimiser and one checkpoint cover both.

use burn::prelude::*;
use model::{DepthNet, DepthNetConfig, PoseNet, PoseNetConfig};

/// Depth and pose networks trained together.
#[derive(Module, Debug)]
pub struct Networks {
    /// The depth network.
    pub depth: DepthNet,
    /// The two-frame pose network.
    pub pose: PoseNet,
}

impl Networks {
    /// Fresh networks of the given width (64 = the real ResNet-18).
    pub fn init(base_width: usize, device: &Device) -> Self {
        Self {
            depth: DepthNetConfig::new()
                .with_base_width(base_width)
                .init(device),
            pose: PoseNetConfig::new()
                .with_base_width(base_width)
                .init(device),
        }
    }
}
