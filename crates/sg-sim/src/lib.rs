#![doc = include_str!("../README.md")]

pub mod annotate;
pub mod augment;
pub mod error;
pub mod loops;
pub mod noise;
pub mod output;
pub mod people;
pub mod preset;
pub mod render;
pub mod scene;
pub mod shapes;
pub mod sim;
pub mod texture;
pub mod trajectory;

pub use augment::{augment, AugmentOptions};
pub use error::{Result, SimError};
pub use loops::RoomLoop;
pub use noise::DepthNoise;
pub use preset::Preset;
pub use render::{Mapping, Material, MaterialLibrary, RenderedFrame, Renderer};
pub use sim::{
    Crowd, ObjectBounds, SequenceSummary, SimFrame, SimOptions, Simulation, TrajectorySource,
    WorldObject,
};
