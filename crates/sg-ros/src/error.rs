//! The error type of sg-ros.

use std::path::PathBuf;

/// Errors of sg-ros.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// A message's bytes do not match its type (truncated, bad lengths, bad UTF-8).
    #[error("malformed message: {0}")]
    Malformed(String),
    /// A message that is well formed but unusable (unknown encoding, wrong size, ...).
    #[error("unsupported message: {0}")]
    Unsupported(String),
    /// A bad setting (frame id, topic name, ...).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A bag file that is not a readable ROS 1 v2.0 bag.
    #[error("bag {path}: {reason}")]
    Bag {
        /// The bag.
        path: PathBuf,
        /// What is wrong, with the byte offset where it applies.
        reason: String,
    },
    /// A file that could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An sg-octree error (reading `octomap.bt`, the grid).
    #[error(transparent)]
    Octree(#[from] sg_octree::OctreeError),
    /// An sg-pointcloud error (reading `cloud.ply`).
    #[error(transparent)]
    PointCloud(#[from] sg_pointcloud::PointCloudError),
    /// An sg-semantic error (reading `objects.json`).
    #[error(transparent)]
    Semantic(#[from] sg_semantic::SemanticError),
    /// An sg-dataset error (reading trajectories, writing sequences).
    #[error(transparent)]
    Dataset(#[from] sg_dataset::DatasetError),
    /// An sg-geometry error (camera parameters).
    #[error(transparent)]
    Geometry(#[from] sg_geometry::GeometryError),
    /// An MCAP writer error.
    #[cfg(feature = "mcap")]
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// Result of sg-ros.
pub type Result<T> = std::result::Result<T, RosError>;
