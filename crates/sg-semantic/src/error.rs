//! The crate's error type.

use std::path::PathBuf;

/// Errors of `sg-semantic`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SemanticError {
    /// A configuration value is out of its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// Back-projection, outlier removal or clustering failed (bad image size, NaN points..).
    #[error(transparent)]
    PointCloud(#[from] sg_pointcloud::PointCloudError),
    /// A camera parameter is invalid.
    #[error(transparent)]
    Geometry(#[from] sg_geometry::GeometryError),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// An `objects.json` file is malformed (the message names line and column).
    #[error("{}: {reason}", path.display())]
    Format {
        /// The file (or `<memory>` for a string).
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = SemanticError> = std::result::Result<T, E>;
