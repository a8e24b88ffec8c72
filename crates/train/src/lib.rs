//! `train`: the BaseBoost training loop. It wires the method (`curriculum`: which sources,
//! candidates and pose compositions per sample), the networks (`model`), the differentiable ops
//! (`losses`) and the data (`data`) into steps, with crash-safe checkpoints and logs.
//!
//! | piece | file |
//! |---|---|
//! | the training configuration (`configs/*.toml`): serde, defaults, validation | `config.rs` |
//! | `section.key=value` overrides of it (`train --set`) | `overrides.rs` |
//! | batches with a different source set per sample (slots + validity mask) | `batch.rs` |
//! | pose network on all needed pairs, per-sample pose programs (incremental, partial, error-induced) | `pose.rs` |
//! | the loss: per-pixel minimum over all candidates, smoothness, scale average | `loss.rs` |
//! | checkpoints (atomic), resume | `checkpoint.rs` |
//! | stopping on Ctrl-C / SIGTERM after the current step, with a checkpoint | `interrupt.rs` |
//! | the run folder's layout, for writing and reading | `run_folder.rs` |
//! | metrics file and loss curve | `metrics.rs` |
//! | TensorBoard event files (scalars, validation previews) | `tensorboard.rs` |
//! | validation / test scoring and the constant-prediction floor | `validate.rs` |
//! | collapse signals: pixels at the depth limits, disparity spread, the floor test | `collapse.rs` |
//! | the steppable [`Trainer`] and the loop [`train`] | `trainer.rs` |

#![forbid(unsafe_code)]
pub mod adam;
pub mod batch;
pub mod checkpoint;
pub mod checksum;
pub mod collapse;
pub mod config;
mod error;
pub mod interrupt;
pub mod loss;
pub mod metrics;
pub mod networks;
pub mod overrides;
pub mod pose;
pub mod run_folder;
pub mod tensorboard;
pub mod trainer;
pub mod validate;

pub use collapse::{DispSignals, at_floor, collapse_warning};
pub use config::TrainConfig;
pub use error::{Result, TrainError};
pub use networks::Networks;
pub use overrides::Override;
pub use run_folder::{Net, RunFolder, WeightsFormat};
pub use trainer::{Progress, TrainOptions, TrainSummary, Trainer, train};
pub use validate::{ScoreRules, Scoring, SplitScore, score_split};
