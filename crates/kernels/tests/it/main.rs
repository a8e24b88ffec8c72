//! The integration tests of this crate, one binary (each file below links burn once).

mod common;
mod conv_parity;
mod norm_parity;
mod pool_parity;
