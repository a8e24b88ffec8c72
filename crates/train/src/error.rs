//! The trainer's error type: every failure names the step, file or setting involved.

use std::path::PathBuf;

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The configuration cannot be trained as given.
    #[error("configuration: {0}")]
    Config(String),
    /// A configuration file could not be read or breaks a rule.
    #[error(transparent)]
    ConfigFile(#[from] crate::config::ConfigError),
    /// Data could not be read.
    #[error(transparent)]
    Data(#[from] data::DataError),
    /// The curriculum rejected a sample or the configuration.
    #[error(transparent)]
    Curriculum(#[from] curriculum::CurriculumError),
    /// A loss op got inputs of the wrong shape (a bug or a bad size setting).
    #[error(transparent)]
    Loss(#[from] losses::LossError),
    /// Scoring failed (e.g. a prediction and ground truth of different sizes).
    #[error(transparent)]
    Eval(#[from] eval::EvalError),
    /// Weights could not be read or written.
    #[error(transparent)]
    Weights(#[from] model::WeightsError),
    /// The loss became NaN or infinite.
    #[error("loss is {value} at epoch {epoch}, step {step}; batch frames: {frames}")]
    NonFinite {
        /// The offending value.
        value: f32,
        /// Run epoch.
        epoch: usize,
        /// Global step.
        step: usize,
        /// `folder frame side` of every sample in the batch.
        frames: String,
    },
    /// The run folder exists and `--resume` was not asked for.
    #[error(
        "{path}: a run is already there; pass --resume {path} to continue it, or choose another --out"
    )]
    RunExists {
        /// The run folder.
        path: PathBuf,
    },
    /// A stop was asked for ([`crate::interrupt`]); the run is checkpointed at `step`.
    #[error(
        "interrupted after step {step} of {total}; a checkpoint is saved, continue with: baseboost train --resume {}",
        run_dir.display()
    )]
    Interrupted {
        /// The run folder.
        run_dir: PathBuf,
        /// Global steps done.
        step: usize,
        /// Global steps of the run.
        total: usize,
    },
    /// Another process holds the run folder's lock.
    #[error("{path}: another baseboost process is training this run (it holds the lock file)")]
    Locked {
        /// The lock file.
        path: PathBuf,
    },
    /// A run folder is, or holds, a symbolic link; nothing is written through one.
    #[error(
        "{path}: a symbolic link in the run folder; a run writes only its own files (remove the link)"
    )]
    Link {
        /// The link.
        path: PathBuf,
    },
    /// A file's bytes differ from the SHA-256 written beside it (`SHA256SUMS`).
    #[error("{path}: damaged: its SHA-256 is {found}, but SHA256SUMS recorded {expected}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The sum recorded when it was written.
        expected: String,
        /// The sum of its bytes now.
        found: String,
    },
    /// A file of the run could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed: the underlying error (an `io::Error`, a parse error), kept as the
        /// source, or a description.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl TrainError {
    /// A failure about `path`; `e` is the error that caused it, or a description of it.
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        e: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        TrainError::Io {
            path: path.into(),
            source: e.into(),
        }
    }
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, TrainError>;
