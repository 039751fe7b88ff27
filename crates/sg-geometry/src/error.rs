//! The error type of sg-geometry.

use thiserror::Error;

/// Everything that can go wrong in sg-geometry.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum GeometryError {
    /// Fewer correspondences than the estimator needs.
    #[error("not enough point pairs: {got} given, at least {needed} needed")]
    NotEnoughPoints {
        /// Pairs given.
        got: usize,
        /// Pairs required.
        needed: usize,
    },
    /// A coordinate was NaN or infinite.
    #[error("non-finite coordinate in input {what} at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the offending element.
        index: usize,
    },
    /// The input points do not determine the model (e.g. all collinear or coincident).
    #[error("degenerate configuration: {0}")]
    Degenerate(String),
    /// RANSAC found no model supported by enough inliers.
    #[error("RANSAC failed: {0}")]
    RansacFailed(String),
    /// Two inputs that must have the same length do not.
    #[error("length mismatch: {left} vs {right}")]
    LengthMismatch {
        /// Length of the first input.
        left: usize,
        /// Length of the second input.
        right: usize,
    },
    /// An invalid parameter value.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A settings file could not be read or parsed.
    #[error("settings {source_name}: {message}")]
    Settings {
        /// File name (or `<string>`).
        source_name: String,
        /// What is wrong, with the line when known.
        message: String,
    },
}

/// Short alias for results of this crate.
pub type Result<T, E = GeometryError> = std::result::Result<T, E>;
