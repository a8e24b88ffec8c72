//! The crate's one error type: every variant names the image (or array) it is about and the problem.

use thiserror::Error;

/// Errors returned by the evaluation functions.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The value buffer does not hold `width * height` values.
    #[error("{what}: {got} values given but a {width}x{height} map needs {expected}")]
    BadLength {
        /// Which array (image id and role, e.g. `"0007 gt"`).
        what: String,
        /// Declared width.
        width: usize,
        /// Declared height.
        height: usize,
        /// `width * height`.
        expected: usize,
        /// Number of values given.
        got: usize,
    },
    /// A map has zero width or height.
    #[error("{what}: empty map ({width}x{height})")]
    Empty {
        /// Which array.
        what: String,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// Two maps that must share a size do not.
    #[error("{what}: size mismatch, {a_width}x{a_height} vs {b_width}x{b_height}")]
    SizeMismatch {
        /// Which arrays.
        what: String,
        /// First width.
        a_width: usize,
        /// First height.
        a_height: usize,
        /// Second width.
        b_width: usize,
        /// Second height.
        b_height: usize,
    },
    /// No ground-truth pixel survives the protocol's mask.
    #[error("{what}: no valid ground-truth pixels after masking")]
    NoValidPixels {
        /// Which image.
        what: String,
    },
    /// A prediction holds a non-finite or non-positive value where a positive one is required.
    #[error("{what}: invalid value {value} at pixel (x={x}, y={y})")]
    InvalidValue {
        /// Which array.
        what: String,
        /// Column.
        x: usize,
        /// Row.
        y: usize,
        /// The offending value.
        value: f32,
    },
    /// Inputs that cannot be evaluated for another reason (lengths of pose lists, singular matrices, ...).
    #[error("{what}: {detail}")]
    Invalid {
        /// Which input.
        what: String,
        /// What is wrong.
        detail: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, EvalError>;
