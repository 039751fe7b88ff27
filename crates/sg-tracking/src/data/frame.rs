//! A tracked RGB-D frame.

use std::sync::Arc;

use nalgebra::{Isometry3, Point2, Point3};

use super::{FeatureGrid, KeyFrameId, MapPointId, RgbdCalibration};
use crate::feature::{Descriptor, Features, KeyPoint};
use crate::image::DepthImage;

/// A map point matched to a keypoint of a frame, with the point's world position at the time
/// of matching (a snapshot, so tracking needs no map lock while it optimises).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedPoint {
    /// The map point.
    pub id: MapPointId,
    /// World position when matched.
    pub position: Point3<f64>,
}

/// One RGB-D frame: keypoints (raw and undistorted), descriptors, the depth of each keypoint
/// and its virtual right coordinate, the map points matched so far and the pose.
///
/// For RGB-D input ORB-SLAM2 simulates a stereo pair: a keypoint at undistorted column `u` with
/// depth `z` gets the right-image column `u_r = u - bf / z`. Keypoints without a valid depth
/// have `depth <= 0` and `right_u < 0`.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Sequence-wide frame number.
    pub id: u64,
    /// Capture time (seconds).
    pub timestamp: f64,
    /// Keypoints in raw (distorted) pixels.
    pub keypoints: Vec<KeyPoint>,
    /// The same keypoints with undistorted coordinates (octave, angle unchanged).
    pub keypoints_undistorted: Vec<KeyPoint>,
    /// Descriptors, index-aligned with the keypoints.
    pub descriptors: Vec<Descriptor>,
    /// Depth (metres) per keypoint, `<= 0` when unknown.
    pub depths: Vec<f64>,
    /// Virtual right coordinate per keypoint, `< 0` when unknown.
    pub right_u: Vec<f64>,
    /// Map point matched to each keypoint.
    pub map_points: Vec<Option<MatchedPoint>>,
    /// Outlier flags set by pose optimisation.
    pub outliers: Vec<bool>,
    /// Pose `T_cw` once estimated.
    pub camera_from_world: Option<Isometry3<f64>>,
    /// Keyframe this frame's pose is expressed against.
    pub reference_keyframe: Option<KeyFrameId>,
    /// Grid over the undistorted keypoints.
    pub grid: FeatureGrid,
    /// Calibration shared by the sequence.
    pub calibration: Arc<RgbdCalibration>,
}

impl Frame {
    /// Builds a frame from extracted features and the registered depth image: undistorts the
    /// keypoints, looks up the depth at each raw keypoint position (nearest pixel; 0, NaN or
    /// non-positive is "no depth") and computes `u_r = u - bf / z`.
    pub fn new(
        id: u64,
        timestamp: f64,
        features: Features,
        depth: Option<&DepthImage>,
        calibration: Arc<RgbdCalibration>,
    ) -> Self {
        let Features {
            keypoints,
            descriptors,
        } = features;
        let camera = &calibration.camera;
        let keypoints_undistorted: Vec<KeyPoint> = keypoints
            .iter()
            .map(|kp| {
                let p = camera.undistort_pixel(&Point2::new(kp.x, kp.y));
                KeyPoint {
                    x: p.x,
                    y: p.y,
                    ..*kp
                }
            })
            .collect();
        let n = keypoints.len();
        let mut depths = vec![-1.0; n];
        let mut right_u = vec![-1.0; n];
        if let Some(depth) = depth {
            for i in 0..n {
                let raw = &keypoints[i];
                let value = depth
                    .get(raw.x.round() as i64, raw.y.round() as i64)
                    .unwrap_or(0);
                let z = f64::from(value) / calibration.depth_map_factor;
                if value > 0 && z.is_finite() && z > 0.0 {
                    depths[i] = z;
                    right_u[i] = keypoints_undistorted[i].x - calibration.bf / z;
                }
            }
        }
        let grid = FeatureGrid::new(&keypoints_undistorted, calibration.bounds);
        Self {
            id,
            timestamp,
            keypoints,
            keypoints_undistorted,
            descriptors,
            depths,
            right_u,
            map_points: vec![None; n],
            outliers: vec![false; n],
            camera_from_world: None,
            reference_keyframe: None,
            grid,
            calibration,
        }
    }

    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    /// True when the frame has no keypoints.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// Number of keypoints with a valid depth.
    pub fn depth_count(&self) -> usize {
        self.depths.iter().filter(|&&z| z > 0.0).count()
    }

    /// The camera centre in world coordinates, when the pose is known.
    pub fn camera_centre(&self) -> Option<Point3<f64>> {
        self.camera_from_world
            .map(|t| t.inverse() * Point3::origin())
    }

    /// Back-projects keypoint `i` with its depth to world coordinates (needs depth and pose).
    pub fn unproject_to_world(&self, i: usize) -> Option<Point3<f64>> {
        let z = *self.depths.get(i)?;
        if z <= 0.0 {
            return None;
        }
        let kp = &self.keypoints_undistorted[i];
        let p_c = self
            .calibration
            .camera
            .back_project_undistorted(&Point2::new(kp.x, kp.y), z);
        Some(self.camera_from_world?.inverse() * p_c)
    }

    /// Keypoints within a window around an undistorted pixel, restricted to octaves `levels`.
    pub fn features_in_area(&self, x: f64, y: f64, r: f64, levels: (usize, usize)) -> Vec<usize> {
        self.grid
            .features_in_area(&self.keypoints_undistorted, x, y, r, levels)
    }

    /// Number of matched map points not flagged as outliers.
    pub fn inlier_count(&self) -> usize {
        self.map_points
            .iter()
            .zip(&self.outliers)
            .filter(|(m, &o)| m.is_some() && !o)
            .count()
    }

    /// Drops matches flagged as outliers and clears their flags.
    pub fn discard_outliers(&mut self) {
        for (m, o) in self.map_points.iter_mut().zip(self.outliers.iter_mut()) {
            if *o {
                *m = None;
                *o = false;
            }
        }
    }
}
