//! The Monodepth2 networks on wgpu (lavapipe in CI) against the PyTorch fixture: the same body
//! as the flex test, within 1e-3 (WGSL kernels reorder float sums more than the CPU backends).
//!
//! Compiled only with `--features wgpu`; set `CUBECL_AUTOTUNE_LEVEL=minimal` (lavapipe compiles
//! kernels slowly).
#![cfg(feature = "wgpu")]

use burn::prelude::*;

/// WGSL kernels reorder float sums more than the CPU backends.
const WGPU_TOL: (f32, f32) = (1e-3, 1e-3);

#[test]
fn grouped_pose_forward_equals_one_forward_per_group_on_wgpu() {
    let device = test_support::wgpu_device(|| Device::wgpu(Default::default()));
    crate::pose_groups::check(&device, WGPU_TOL);
}

#[test]
fn md2_networks_match_pytorch_on_wgpu() {
    let device = test_support::wgpu_device(|| Device::wgpu(Default::default()));
    crate::md2_parity::check_depth_and_pose(&device, WGPU_TOL);
}
