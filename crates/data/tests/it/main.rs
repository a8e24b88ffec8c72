//! The integration tests of this crate, one binary (each file below links burn once).

mod pil_torchvision_parity;
mod synth_dataset;
