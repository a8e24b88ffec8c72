//! The integration tests of this crate, one binary (each file below links burn once).

mod md2_parity;
mod monovit_parity;
mod weights_io;
#[cfg(feature = "wgpu")]
#[path = "../../../../tests/support/wgpu_device.rs"]
mod wgpu_device;
mod wgpu_parity;
