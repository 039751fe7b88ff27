//! The crate's error type.

use std::path::PathBuf;

/// Errors of `sg-pointcloud`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PointCloudError {
    /// A parameter is out of its valid range (zero or negative leaf, `k = 0`, NaN multiplier..).
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// An operation that needs finite coordinates met a NaN or infinite point.
    #[error(
        "point {index} is not finite ({point:?}); drop such points first with \
         PointCloud::remove_non_finite"
    )]
    NonFinitePoint {
        /// Index of the first offending point.
        index: usize,
        /// Its coordinates.
        point: [f32; 3],
    },
    /// The k-nearest-neighbour statistics need more points than the cloud has.
    #[error("{k} nearest neighbours (excluding the point itself) need at least {} points, the cloud has {len}", k + 1)]
    NotEnoughPoints {
        /// Neighbours asked for.
        k: usize,
        /// Points in the cloud.
        len: usize,
    },
    /// Colours and points disagree in number, or two clouds disagree on having colour.
    #[error("colour mismatch: {0}")]
    ColorMismatch(String),
    /// An image does not have the size the camera or the other image says.
    #[error("image size mismatch: {0}")]
    ImageSize(String),
    /// The voxel grid would need more than `i32::MAX` voxels (PCL's integer-overflow guard),
    /// reported when [`OverflowPolicy::Error`](crate::OverflowPolicy::Error) is selected.
    #[error(
        "voxel grid of {voxels} voxels exceeds i32::MAX (leaf too small for the cloud's extent)"
    )]
    VoxelIndexOverflow {
        /// `dx * dy * dz` as PCL computes it (saturated at `i64::MAX`).
        voxels: i64,
    },
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// A PCD or PLY file is malformed or truncated.
    #[error("{source_name}: {location}{reason}")]
    Format {
        /// The file (or the name given to an in-memory source).
        source_name: String,
        /// `"line N: "` for header/ascii errors, `"byte N: "` for binary data, or empty.
        location: String,
        /// What is wrong.
        reason: String,
    },
    /// A camera parameter is invalid.
    #[error(transparent)]
    Geometry(#[from] sg_geometry::GeometryError),
}

/// Shorthand for results of this crate.
pub type Result<T, E = PointCloudError> = std::result::Result<T, E>;
