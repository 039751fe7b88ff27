#![doc = include_str!("../README.md")]

pub mod cloud;
pub mod cluster;
pub mod depth;
pub mod error;
pub mod io;
pub mod outlier;
pub mod search;
pub mod voxel;

pub use cloud::{Aabb, PointCloud};
pub use cluster::EuclideanClustering;
pub use depth::{DepthImage, DepthProjector, Distortion, FrameOptions, PixelBox, RgbImage};
pub use error::{PointCloudError, Result};
pub use io::{read_pcd, read_ply, write_pcd, write_ply, PcdEncoding, PlyEncoding};
pub use outlier::{OutlierClassification, StatisticalOutlierRemoval};
pub use search::NeighborIndex;
pub use voxel::{OverflowPolicy, VoxelGrid};
