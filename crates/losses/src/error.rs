//! The one error type of the `losses` crate.
//!
//! Every loss function checks the shapes a caller can get wrong (batch sizes that disagree,
//! images and depth maps of different sizes, a 3x3 where a 4x4 is expected) and says which
//! function and which argument was wrong, with the shape it expected and the one it got.

use thiserror::Error;

/// What can go wrong when calling the loss functions.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum LossError {
    /// A tensor argument has the wrong shape.
    #[error("{op}: `{arg}` must have shape {expected}, got {got:?}")]
    Shape {
        /// The function that was called, e.g. `inverse_warp`.
        op: &'static str,
        /// The argument name, e.g. `depth`.
        arg: &'static str,
        /// The expected shape in the notation of the doc comments, e.g. `[B, 1, H, W]`.
        expected: String,
        /// The shape that was passed.
        got: Vec<usize>,
    },
    /// A scalar argument is out of its valid range.
    #[error("{op}: `{arg}` = {value} is invalid: {reason}")]
    Value {
        /// The function that was called.
        op: &'static str,
        /// The argument name.
        arg: &'static str,
        /// The value that was passed.
        value: f64,
        /// Why it is invalid.
        reason: &'static str,
    },
    /// A sample of the batch has no valid candidate, so the per-pixel minimum is undefined.
    #[error("{op}: sample {sample} of the batch has no valid candidate")]
    NoValidCandidate {
        /// The function that was called.
        op: &'static str,
        /// Index of the sample in the batch.
        sample: usize,
    },
    /// An empty candidate stack or an empty tensor where at least one element is needed.
    #[error("{op}: {what} is empty")]
    Empty {
        /// The function that was called.
        op: &'static str,
        /// What was empty.
        what: &'static str,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, LossError>;

/// Returns a [`LossError::Shape`] unless `got` matches `expected`, where `None` is a wildcard.
pub(crate) fn check_shape(
    op: &'static str,
    arg: &'static str,
    got: &[usize],
    expected: &[Option<usize>],
    notation: &str,
) -> Result<()> {
    let ok = got.len() == expected.len()
        && got
            .iter()
            .zip(expected)
            .all(|(g, e)| e.is_none_or(|e| e == *g));
    if ok {
        Ok(())
    } else {
        Err(LossError::Shape {
            op,
            arg,
            expected: notation.to_string(),
            got: got.to_vec(),
        })
    }
}
