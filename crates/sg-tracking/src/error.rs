//! The error type of sg-tracking.

use thiserror::Error;

/// Everything that can go wrong in sg-tracking.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TrackingError {
    /// An OpenCV call failed (message from OpenCV).
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// A geometry error (camera, settings).
    #[error(transparent)]
    Geometry(#[from] sg_geometry::GeometryError),
    /// An image did not have the size or layout the caller promised.
    #[error("invalid image {what}: {reason}")]
    InvalidImage {
        /// Which image (`grey`, `depth`, `rgb`).
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A configuration value is out of range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A vocabulary file (or byte buffer) could not be read or is malformed.
    #[error("vocabulary {origin}: {reason}")]
    Vocabulary {
        /// The file or buffer name.
        origin: String,
        /// What is wrong.
        reason: String,
    },
}

/// Short alias for results of this crate.
pub type Result<T, E = TrackingError> = std::result::Result<T, E>;
