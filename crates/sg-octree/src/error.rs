//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in sg-octree.
#[derive(Debug, thiserror::Error)]
pub enum OctreeError {
    /// A parameter is out of range (resolution, probabilities, grid settings, ...).
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),

    /// Reading or writing a file failed at the operating-system level.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },

    /// An octree file (.bt / .ot) or map file (.pgm / .yaml) is malformed.
    #[error("{source_name}: {message}")]
    Format {
        /// The file name, or a description such as "<.bt stream>".
        source_name: String,
        /// What is wrong, e.g. "header line 4: resolution \"abc\" is not a positive number".
        message: String,
    },
}

/// `Result` with [`OctreeError`].
pub type Result<T, E = OctreeError> = std::result::Result<T, E>;
