//! The one error type of the `data` crate: every variant names the file (and line) it is about.

use std::fmt;
use std::path::{Path, PathBuf};

/// Result alias of the `data` crate.
pub type Result<T> = std::result::Result<T, DataError>;

/// A location inside a text file, printed as `path:line` (1-based line) or `path`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file.
    pub path: PathBuf,
    /// 1-based line number, when the problem is on one line.
    pub line: Option<usize>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}", self.path.display()),
            None => write!(f, "{}", self.path.display()),
        }
    }
}

/// Everything that can go wrong while reading or writing datasets.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An image could not be decoded or encoded (corrupt or unsupported file).
    #[error("{}: cannot decode/encode image: {source}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: image::ImageError,
    },
    /// A text file (calibration, split, poses, manifest) is malformed.
    #[error("{location}: {msg}")]
    Parse {
        /// Where.
        location: Location,
        /// What is wrong.
        msg: String,
    },
    /// A velodyne `.bin` file does not hold N x 4 little-endian f32.
    #[error("{}: velodyne file has {size} bytes, not a multiple of 16 (N x 4 f32)", path.display())]
    VelodyneSize {
        /// The `.bin` file.
        path: PathBuf,
        /// Its size in bytes.
        size: u64,
    },
    /// A frame named by a split file (or requested as a source frame) is not on disk.
    #[error("{}: frame not found (needed by {needed_by})", path.display())]
    MissingFrame {
        /// The expected image path.
        path: PathBuf,
        /// Who asked for it (a split line, a temporal offset).
        needed_by: String,
    },
    /// Images of one drive do not all have the same size.
    #[error(
        "{}: image is {got_w}x{got_h} but {} of the same drive is {want_w}x{want_h}",
        path.display(),
        reference.display()
    )]
    SizeMismatch {
        /// The offending image.
        path: PathBuf,
        /// The image that fixed the drive's size.
        reference: PathBuf,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// Expected width.
        want_w: usize,
        /// Expected height.
        want_h: usize,
    },
    /// A file's content is inconsistent (bad `.npy` header, wrong array shape, ...).
    #[error("{}: {msg}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// A synthetic dataset already exists in the directory with different settings.
    #[error("{}: existing synthetic dataset was made with other settings ({msg}); refusing to overwrite it, choose another --out or delete it", path.display())]
    ManifestMismatch {
        /// The manifest file.
        path: PathBuf,
        /// Which settings differ.
        msg: String,
    },
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
}

impl DataError {
    /// I/O error helper.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// Parse error on a given 1-based line.
    pub fn parse_line(path: impl AsRef<Path>, line: usize, msg: impl Into<String>) -> Self {
        Self::Parse {
            location: Location {
                path: path.as_ref().to_path_buf(),
                line: Some(line),
            },
            msg: msg.into(),
        }
    }

    /// Parse error about a whole file.
    pub fn parse_file(path: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Self::Parse {
            location: Location {
                path: path.as_ref().to_path_buf(),
                line: None,
            },
            msg: msg.into(),
        }
    }

    /// Format error helper.
    pub fn format(path: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        Self::Format {
            path: path.as_ref().to_path_buf(),
            msg: msg.into(),
        }
    }
}

/// Reads a whole text file, mapping the error to [`DataError::Io`].
pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))
}

/// Writes a file, creating parent directories: to a temporary sibling first, renamed into
/// place, so a failure (a full disk) leaves the old file or none, never half of one, and a
/// symbolic link at `path` is replaced rather than written through. Errors are
/// [`DataError::Io`] naming `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
    }
    let name = path
        .file_name()
        .ok_or_else(|| DataError::format(path, "names no file"))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    written.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        DataError::io(path, e)
    })
}
