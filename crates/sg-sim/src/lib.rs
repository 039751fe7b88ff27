#![doc = include_str!("../README.md")]

pub mod annotate;
pub mod augment;
pub mod error;
pub mod loops;
pub mod noise;
pub mod output;
pub mod people;
pub mod photo;
pub mod preset;
pub mod recall;
pub mod render;
pub mod scene;
pub mod sensor;
pub mod shapes;
pub mod sim;
pub mod surfaces;
pub mod texture;
pub mod trajectory;
pub mod wardrobe;

pub use augment::{augment, AugmentOptions, Compositing, Placement};
pub use error::{Result, SimError};
pub use loops::RoomLoop;
pub use noise::DepthNoise;
pub use photo::PhotoSources;
pub use preset::Preset;
pub use render::{Mapping, Material, MaterialLibrary, RenderedFrame, Renderer};
pub use sensor::Sensor;
pub use sim::{
    Crowd, ObjectBounds, SequenceSummary, SimFrame, SimOptions, Simulation, TrajectorySource,
    WorldObject,
};
