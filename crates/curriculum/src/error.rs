//! The crate's one error type: every variant names the file (and line) or the config field at fault.

use std::path::PathBuf;

/// What is wrong with one line of a baseline split file (`<date>/<drive> <frame> <l|r> kt <b>`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BaselineProblem {
    /// The line does not have the five whitespace-separated columns.
    #[error("expected 5 columns `<folder> <frame> <l|r> <dataset> <baseline>`, found {0}")]
    ColumnCount(usize),
    /// The frame column is not a non-negative integer.
    #[error("frame index `{0}` is not a non-negative integer")]
    Frame(String),
    /// The side column is neither `l` nor `r`.
    #[error("camera side `{0}` is neither `l` nor `r`")]
    Side(String),
    /// The baseline column is not a finite, non-negative number.
    #[error("baseline `{0}` is not a finite non-negative number")]
    Baseline(String),
    /// The same (folder, frame, side) appears twice.
    #[error("duplicate entry, first seen on line {first_line}")]
    Duplicate {
        /// 1-based line of the first occurrence.
        first_line: usize,
    },
}

/// Errors of the curriculum crate.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CurriculumError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A line of a baseline split file is malformed.
    #[error("{path}:{line}: {problem}")]
    Baseline {
        /// The split file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        problem: BaselineProblem,
    },
    /// A baseline file would be written over an existing file.
    #[error("{path}: refusing to overwrite an existing file")]
    WouldOverwrite {
        /// The existing file.
        path: PathBuf,
    },
    /// Baseline generation: a frame has neither a next nor a previous frame to pair with.
    #[error(
        "{folder} frame {frame} ({side}): no next or previous frame to measure a baseline against"
    )]
    LoneFrame {
        /// `<date>/<drive>` folder.
        folder: String,
        /// Frame index.
        frame: u32,
        /// Camera side (`l`/`r`).
        side: char,
    },
    /// Baseline generation: the number of translations does not match the number of planned pairs.
    #[error("baseline generation: {pairs} frame pairs but {translations} translations")]
    TranslationCount {
        /// Planned pairs.
        pairs: usize,
        /// Translations given.
        translations: usize,
    },
    /// A training sample has no baseline although the curriculum needs one (the caller adds which).
    #[error(
        "the curriculum needs a per-frame baseline for every training sample (use a five-column split file)"
    )]
    MissingBaseline,
    /// A baseline value given to the selection rule is not finite and non-negative.
    #[error("baseline {0} is not a finite non-negative number")]
    InvalidBaseline(f64),
    /// A sample has no usable source frame (no stereo pair and no neighbouring frame).
    #[error(
        "no source frame: no stereo pair and {backward} frame(s) before / {forward} after the target"
    )]
    NoSourceFrames {
        /// Consecutive frames that exist before the target.
        backward: usize,
        /// Consecutive frames that exist after the target.
        forward: usize,
    },
    /// The method's settings contradict each other (the trainer's config validation names the
    /// field; this is the method's own check).
    #[error("curriculum settings: {0}")]
    Settings(String),
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, CurriculumError>;
