//! The integration tests of this crate, one binary (each file below links burn once).

mod ground_truth;
mod parity;
