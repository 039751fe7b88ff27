//! Map points (landmarks).

use std::collections::BTreeMap;

use nalgebra::{Point3, Vector3};

use super::{KeyFrameId, MapPointId};
use crate::feature::Descriptor;

/// A 3D point of the map with its observations and the data projection matching needs.
#[derive(Debug, Clone, PartialEq)]
pub struct MapPoint {
    /// Identifier.
    pub id: MapPointId,
    /// World position (metres).
    pub position: Point3<f64>,
    /// Representative descriptor: the observation with the least median distance to the others.
    pub descriptor: Descriptor,
    /// Mean viewing direction (unit, from the observing cameras towards the point).
    pub normal: Vector3<f64>,
    /// Scale-invariance range: the point can be matched at distances in
    /// `[min_distance, max_distance]` (ORB-SLAM2 accepts 0.8x / 1.2x beyond).
    pub min_distance: f64,
    /// See [`min_distance`](Self::min_distance).
    pub max_distance: f64,
    /// Keypoint index of this point in each observing keyframe.
    pub observations: BTreeMap<KeyFrameId, usize>,
    /// The keyframe that created the point.
    pub reference_keyframe: KeyFrameId,
    /// See [`observation_weight`](Self::observation_weight); maintained by the [`Map`](super::Map).
    pub(crate) observation_weight: usize,
    /// Frames in whose view the point was predicted (ORB-SLAM2's `nVisible`).
    pub visible: u32,
    /// Frames in which it was matched as an inlier (`nFound`).
    pub found: u32,
}

impl MapPoint {
    /// `found / visible`, 1 when never predicted visible.
    pub fn found_ratio(&self) -> f64 {
        if self.visible == 0 {
            1.0
        } else {
            f64::from(self.found) / f64::from(self.visible)
        }
    }

    /// Number of keyframes observing the point.
    pub fn observation_count(&self) -> usize {
        self.observations.len()
    }

    /// ORB-SLAM2's observation count: an observation by a keypoint with depth (a virtual
    /// stereo pair) counts twice, one without depth once.
    pub fn observation_weight(&self) -> usize {
        self.observation_weight
    }
}
