//! The integration tests of this crate, one binary (each file below links burn once).

mod behaviour;
mod common;
mod motorcycle;
mod parity;
mod wgpu;
#[cfg(feature = "wgpu")]
#[path = "../../../../tests/support/wgpu_device.rs"]
mod wgpu_device;
