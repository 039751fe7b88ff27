#![doc = include_str!("../README.md")]

pub mod data;
pub mod error;
pub mod feature;
pub mod image;
pub mod loop_closing;
pub mod mapping;
pub mod matching;
pub mod module;
pub mod optimize;
pub mod persist;
pub mod place;
pub mod rejection;

pub use data::{
    Frame, KeyFrame, KeyFrameId, Map, MapPoint, MapPointId, RgbdCalibration, SharedMap,
};
pub use error::{Result, TrackingError};
pub use feature::{
    Descriptor, FeatureExtractor, Features, KeyPoint, OrbExtractor, OrbSettings, ScalePyramid,
};
pub use image::{DepthImage, GrayImage};
pub use mapping::{
    KeyFrameMappingReport, LocalMapper, LocalMapping, LocalMappingMode, LocalMappingSettings,
};
pub use module::tracker::{
    FirstStage, FrameReport, KeyframeEvidence, SearchReport, StageTimes, Tracker, TrackerSettings,
    TrackingState,
};
pub use rejection::{DynamicFeatureRejector, RejectionOutcome, RejectionStats, RejectorSettings};
