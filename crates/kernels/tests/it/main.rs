//! The integration tests of this crate as one binary, so burn (and wgpu) is linked once,
//! not once per file.

mod common;
mod conv_parity;
mod norm_parity;
mod pool_parity;
