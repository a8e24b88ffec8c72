//! `train`: the BaseBoost training loop. It wires the method (`curriculum`: which sources,
//! candidates and pose compositions per sample), the networks (`model`), the differentiable ops
//! (`losses`) and the data (`data`) into steps, with crash-safe checkpoints and logs.
//!
//! | piece | file |
//! |---|---|
//! | batches with a different source set per sample (slots + validity mask) | `batch.rs` |
//! | pose network on all needed pairs, per-sample pose programs (incremental, partial, error-induced) | `pose.rs` |
//! | the loss: per-pixel minimum over all candidates, smoothness, scale average | `loss.rs` |
//! | checkpoints (atomic), resume | `checkpoint.rs` |
//! | metrics file and loss curve | `metrics.rs` |
//! | validation / test scoring and the constant-prediction floor | `validate.rs` |
//! | the loop | `trainer.rs` |

pub mod adam;
pub mod batch;
pub mod checkpoint;
mod error;
pub mod loss;
pub mod metrics;
pub mod networks;
pub mod pose;
pub mod trainer;
pub mod validate;

pub use error::{Result, TrainError};
pub use networks::Networks;
pub use trainer::{TrainOptions, TrainSummary, train};
pub use validate::{ScoreRules, SplitScore, score_split};
