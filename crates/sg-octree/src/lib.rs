#![doc = include_str!("../README.md")]

pub mod color;
pub mod error;
pub mod grid;
pub mod insert;
pub mod io;
pub mod key;
#[cfg(feature = "liboctomap")]
pub mod liboctomap;
pub mod map;
pub mod params;
pub mod tree;

pub use color::Color;
pub use error::{OctreeError, Result};
pub use grid::{GridProjection, GroundPlane, GroundRemoval, OccupancyGrid2D, PlaneFit};
pub use insert::{RayCast, ScanStats};
pub use key::{KeyConverter, OcTreeKey, TREE_DEPTH};
pub use map::OccupancyMap;
pub use params::{LogOddsParams, OccupancyParams};
pub use tree::{Leaf, Leaves, OcTree, Occupancy};
