#![doc = include_str!("../README.md")]

pub mod camera;
pub mod error;
pub mod se3;
pub mod settings;
pub mod trajectory;

pub use camera::{BrownConrady, PinholeCamera};
pub use error::{GeometryError, Result};
pub use settings::{OrbSettings, RgbdCameraSettings};
