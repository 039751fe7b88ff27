#![doc = include_str!("../README.md")]

pub mod camera;
pub mod classifier;
pub mod error;
pub mod fundamental;
pub mod region;
pub mod se3;
pub mod settings;
pub mod synthetic;
pub mod trajectory;

pub use camera::{BrownConrady, PinholeCamera};
pub use classifier::{
    classify_dynamic_features, classify_dynamic_features_layered, Classification,
    ClassifierSettings, ClassifierStats, FeatureLabel, FitFailure, FlowPair, PointLayer,
    RejectionMode,
};
pub use error::{GeometryError, Result};
pub use fundamental::{
    epipolar_distance_in_current, epipolar_distance_in_previous, estimate_fundamental_ransac,
    fundamental_eight_point, fundamental_seven_point, FundamentalEstimate, FundamentalRansac,
};
pub use region::{BoundingBox, WeightedRegion};
pub use settings::{OrbSettings, RgbdCameraSettings};
