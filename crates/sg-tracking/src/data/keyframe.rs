//! Keyframes.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use nalgebra::{Isometry3, Point3};

use super::{FeatureGrid, Frame, KeyFrameId, MapPointId, RgbdCalibration};
use crate::feature::{Descriptor, KeyPoint};

/// A keyframe: the frame data kept in the map, its map-point associations and its place in the
/// covisibility graph and spanning tree.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyFrame {
    /// Identifier.
    pub id: KeyFrameId,
    /// The frame it was made from.
    pub frame_id: u64,
    /// Capture time (seconds).
    pub timestamp: f64,
    /// Pose `T_cw`.
    pub camera_from_world: Isometry3<f64>,
    /// Undistorted keypoints.
    pub keypoints: Vec<KeyPoint>,
    /// Descriptors, index-aligned.
    pub descriptors: Vec<Descriptor>,
    /// Depth per keypoint (metres, `<= 0` unknown).
    pub depths: Vec<f64>,
    /// Virtual right coordinate per keypoint (`< 0` unknown).
    pub right_u: Vec<f64>,
    /// Map point observed by each keypoint.
    pub map_points: Vec<Option<MapPointId>>,
    /// Grid over the keypoints.
    pub grid: FeatureGrid,
    /// Covisibility: number of map points shared with each connected keyframe (weight >= 15,
    /// or the single best one when none reaches 15).
    pub connections: BTreeMap<KeyFrameId, usize>,
    /// Connected keyframes sorted by decreasing weight (ties by id).
    pub ordered_connections: Vec<(KeyFrameId, usize)>,
    /// Parent in the spanning tree (`None` for the first keyframe of a map).
    pub parent: Option<KeyFrameId>,
    /// Children in the spanning tree.
    pub children: BTreeSet<KeyFrameId>,
    /// Calibration shared by the sequence.
    pub calibration: Arc<RgbdCalibration>,
}

impl KeyFrame {
    /// Makes a keyframe from a frame with a pose. Map-point associations are copied from the
    /// frame (inliers only); the map links observations when the keyframe is inserted.
    pub fn from_frame(id: KeyFrameId, frame: &Frame, camera_from_world: Isometry3<f64>) -> Self {
        Self {
            id,
            frame_id: frame.id,
            timestamp: frame.timestamp,
            camera_from_world,
            keypoints: frame.keypoints_undistorted.clone(),
            descriptors: frame.descriptors.clone(),
            depths: frame.depths.clone(),
            right_u: frame.right_u.clone(),
            map_points: frame
                .map_points
                .iter()
                .zip(&frame.outliers)
                .map(|(m, &o)| if o { None } else { m.map(|m| m.id) })
                .collect(),
            grid: frame.grid.clone(),
            connections: BTreeMap::new(),
            ordered_connections: Vec::new(),
            parent: None,
            children: BTreeSet::new(),
            calibration: frame.calibration.clone(),
        }
    }

    /// Pose `T_wc`.
    pub fn world_from_camera(&self) -> Isometry3<f64> {
        self.camera_from_world.inverse()
    }

    /// Camera centre in world coordinates.
    pub fn camera_centre(&self) -> Point3<f64> {
        self.camera_from_world.inverse() * Point3::origin()
    }

    /// The `n` best covisible keyframes.
    pub fn best_covisibles(&self, n: usize) -> impl Iterator<Item = KeyFrameId> + '_ {
        self.ordered_connections.iter().take(n).map(|(id, _)| *id)
    }

    /// Back-projects keypoint `i` with its depth to world coordinates.
    pub fn unproject_to_world(&self, i: usize) -> Option<Point3<f64>> {
        let z = *self.depths.get(i)?;
        if z <= 0.0 {
            return None;
        }
        let kp = &self.keypoints[i];
        let p_c = self
            .calibration
            .camera
            .back_project_undistorted(&nalgebra::Point2::new(kp.x, kp.y), z);
        Some(self.world_from_camera() * p_c)
    }

    /// Number of map points with an observation weight of at least `min_observations`
    /// (ORB-SLAM2's `TrackedMapPoints`; see [`MapPoint::observation_weight`](super::MapPoint::observation_weight)),
    /// looked up in `map`.
    pub fn tracked_map_points(&self, map: &super::Map, min_observations: usize) -> usize {
        self.map_points
            .iter()
            .flatten()
            .filter(|id| {
                map.map_point(**id)
                    .is_some_and(|p| p.observation_weight() >= min_observations)
            })
            .count()
    }
}
