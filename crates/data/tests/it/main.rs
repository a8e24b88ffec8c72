//! The integration tests of this crate as one binary, so burn (and wgpu) is linked once,
//! not once per file.

mod npz_fixtures;
mod pil_torchvision_parity;
mod synth_dataset;
