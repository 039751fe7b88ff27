//! The error type of sg-sim.

use std::path::PathBuf;

/// Errors of scene building, rendering and sequence writing.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A preset name that does not exist.
    #[error("unknown preset `{name}`; known presets: {known}")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// A parameter outside its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// An image file could not be read or written.
    #[error("image {path}: {source}")]
    Image {
        /// The file.
        path: PathBuf,
        /// The decoder/encoder error.
        source: image::ImageError,
    },
    /// A file or directory could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The output directory cannot be created or written.
    #[error("output directory {path} is not writable: {reason}")]
    OutputDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A trajectory file that cannot be used as a camera path.
    #[error("trajectory {path}: {reason}")]
    Trajectory {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A real sequence that cannot be augmented (for example no ground truth).
    #[error("cannot augment {path}: {reason}")]
    AugmentSource {
        /// The sequence directory.
        path: PathBuf,
        /// What is missing or wrong.
        reason: String,
    },
    /// A JSON file could not be written.
    #[error("json {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The serialiser error.
        source: serde_json::Error,
    },
    /// An error of sg-dataset (reading or writing a sequence).
    #[error(transparent)]
    Dataset(#[from] sg_dataset::DatasetError),
    /// An error of the camera model.
    #[error(transparent)]
    Geometry(#[from] sg_geometry::GeometryError),
}

/// Result alias of sg-sim.
pub type Result<T> = std::result::Result<T, SimError>;
