//! BaseBoost: a Rust implementation of BaseBoostDepth (self-supervised monocular depth that
//! exploits wider baselines), on burn.
//!
//! This facade re-exports the workspace crates; the cross-crate tests live in `tests/`.

#![forbid(unsafe_code)]
pub use curriculum;
pub use data;
pub use eval;
pub use losses;
pub use model;
pub use train;
