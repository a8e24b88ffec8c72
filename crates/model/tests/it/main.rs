//! The integration tests of this crate as one binary, so burn (and wgpu) is linked once,
//! not once per file.

mod md2_parity;
mod monovit_parity;
mod pose_groups;
mod weights_io;
mod wgpu_parity;
