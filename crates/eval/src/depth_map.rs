//! Plain row-major 2-D maps: [`DepthMap`] (f32 depth or disparity) and [`EdgeMap`] (booleans).
//!
//! The crate takes no tensors: callers hand over `Vec<f32>` in row-major order
//! (`data[y * width + x]`), exactly the layout of a NumPy `(H, W)` array.

use crate::error::{EvalError, Result};

/// A row-major `height x width` map of `f32` (depth in metres or disparity).
///
/// # Shapes
/// `data.len() == width * height`, `data[y * width + x]`.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// Row-major values.
    pub data: Vec<f32>,
}

impl DepthMap {
    /// Wraps `data`, checking that it holds `width * height` values. `what` names the map in errors.
    pub fn new(what: &str, width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        check_dims(what, width, height, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// A map filled with `value`.
    pub fn filled(width: usize, height: usize, value: f32) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// The value at column `x`, row `y`.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the map has no pixels.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// `1 / v` per pixel in f32 (disparity to depth, as `1 / pred_disp` in NumPy).
    pub fn reciprocal(&self) -> DepthMap {
        DepthMap {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|&v| 1.0 / v).collect(),
        }
    }
}

/// A row-major `height x width` boolean map (edge pixels, masks).
///
/// # Shapes
/// `data.len() == width * height`, `data[y * width + x]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdgeMap {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// Row-major flags.
    pub data: Vec<bool>,
}

impl EdgeMap {
    /// Wraps `data`, checking that it holds `width * height` values.
    pub fn new(what: &str, width: usize, height: usize, data: Vec<bool>) -> Result<Self> {
        check_dims(what, width, height, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Number of `true` pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }
}

pub(crate) fn check_dims(what: &str, width: usize, height: usize, len: usize) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(EvalError::Empty {
            what: what.to_string(),
            width,
            height,
        });
    }
    if len != width * height {
        return Err(EvalError::BadLength {
            what: what.to_string(),
            width,
            height,
            expected: width * height,
            got: len,
        });
    }
    Ok(())
}

pub(crate) fn check_same_size(
    what: &str,
    (a_width, a_height): (usize, usize),
    (b_width, b_height): (usize, usize),
) -> Result<()> {
    if a_width != b_width || a_height != b_height {
        return Err(EvalError::SizeMismatch {
            what: what.to_string(),
            a_width,
            a_height,
            b_width,
            b_height,
        });
    }
    Ok(())
}
