//! The SLAM data: frames, keyframes, map points and the map database with its covisibility
//! graph and spanning tree.

pub mod calibration;
pub mod frame;
pub mod grid;
pub mod keyframe;
pub mod map;
pub mod map_point;

pub use calibration::RgbdCalibration;
pub use frame::{Frame, MatchedPoint};
pub use grid::FeatureGrid;
pub use keyframe::KeyFrame;
pub use map::{Map, SharedMap};
pub use map_point::MapPoint;

/// Identifier of a keyframe, unique within a [`Map`], increasing in creation order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct KeyFrameId(pub u64);

/// Identifier of a map point, unique within a [`Map`], increasing in creation order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct MapPointId(pub u64);

impl std::fmt::Display for KeyFrameId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "KF{}", self.0)
    }
}

impl std::fmt::Display for MapPointId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MP{}", self.0)
    }
}
