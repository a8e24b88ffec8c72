//! The integration tests of this crate as one binary, so burn (and wgpu) is linked once,
//! not once per file.

mod md2_parity;
mod monovit_parity;
mod weights_io;
#[cfg(feature = "wgpu")]
#[path = "../../../../tests/support/wgpu_device.rs"]
mod wgpu_device;
mod wgpu_parity;
