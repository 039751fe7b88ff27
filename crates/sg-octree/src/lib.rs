#![doc = include_str!("../README.md")]

pub mod color;
pub mod error;
pub mod insert;
pub mod io;
pub mod key;
pub mod map;
pub mod params;
pub mod tree;

pub use color::Color;
pub use error::{OctreeError, Result};
pub use insert::{RayCast, ScanStats};
pub use key::{KeyConverter, OcTreeKey, TREE_DEPTH};
pub use map::OccupancyMap;
pub use params::{LogOddsParams, OccupancyParams};
pub use tree::{Leaf, Leaves, OcTree, Occupancy};
