//! The integration tests of this crate as one binary, so burn (and wgpu) is linked once,
//! not once per file.

mod behaviour;
mod common;
mod motorcycle;
mod parity;
mod wgpu;
