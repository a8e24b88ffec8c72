//! The cross-crate integration tests as one binary, so burn is linked once, not once per file.

mod fuzz_parsers;
mod synth_photometric;
