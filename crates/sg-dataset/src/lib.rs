#![doc = include_str!("../README.md")]

pub mod annotations;
pub mod error;
pub mod sequence;
pub mod trajectory_file;
pub mod writer;

pub use annotations::{AnnotatedBox, Annotations, FrameAnnotations};
pub use error::{DatasetError, Result};
pub use sequence::{
    associate_timestamps, settings_for_sequence_name, DepthImage, FramePair, ImageRef, RgbdFrame,
    TumOptions, TumSequence,
};
pub use sg_geometry::trajectory::{StampedPose, Trajectory};
pub use trajectory_file::{read_tum_trajectory, write_tum_trajectory};
pub use writer::{tum_timestamp, TumSequenceWriter};
