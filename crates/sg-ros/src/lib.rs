#![doc = include_str!("../README.md")]

pub mod bag;
pub mod base;
pub mod convert;
pub mod error;
pub mod map_grid;
pub mod master;
#[cfg(feature = "mcap")]
pub mod mcap_out;
pub mod mounting;
pub mod msg;
pub mod node;
#[cfg(feature = "ros1")]
pub mod ros1_node;
#[cfg(feature = "ros2")]
pub mod ros2_node;
pub mod sync;
pub mod wire;

pub use convert::{map_from_world, Frames};
pub use error::{Result, RosError};
pub use msg::{Decode, Message};
