//! The integration tests of this crate, one binary (each file below links burn once).

mod fuzz_parsers;
mod synth_photometric;
