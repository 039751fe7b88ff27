//! Plain snapshot structs of the map (the payload of a map file) and their conversion from and
//! to the live [`Map`].
//!
//! The snapshots hold exactly the state of a [`Map`] except what is derived: the keypoint
//! [`FeatureGrid`] of each keyframe is rebuilt from its keypoints and the calibration bounds
//! (deterministically, so the rebuilt grid equals the saved one), and every keyframe shares the
//! one calibration of the file. Floats are stored as their IEEE-754 bits, so a round trip is
//! exact.

use std::collections::BTreeMap;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use sg_geometry::PinholeCamera;

use super::PersistError;
use crate::data::{FeatureGrid, KeyFrame, KeyFrameId, Map, MapPoint, MapPointId, RgbdCalibration};
use crate::feature::{Descriptor, KeyPoint, ScalePyramid};

/// A pose as `[qx, qy, qz, qw, tx, ty, tz]` (the unit quaternion's coordinates as nalgebra
/// stores them, then the translation).
pub type PoseSnapshot = [f64; 7];

/// The shared calibration of the map's keyframes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSnapshot {
    /// Colour camera (intrinsics, distortion, size).
    pub camera: PinholeCamera,
    /// Raw depth units per metre.
    pub depth_map_factor: f64,
    /// Virtual baseline times fx.
    pub bf: f64,
    /// Virtual baseline (metres).
    pub baseline: f64,
    /// Close-point depth threshold (metres).
    pub close_depth: f64,
    /// Pyramid scale factor.
    pub scale_factor: f64,
    /// Scale of each pyramid level.
    pub scale_factors: Vec<f64>,
    /// Variance of each level.
    pub level_sigma2: Vec<f64>,
    /// Inverse variance of each level.
    pub inv_level_sigma2: Vec<f64>,
    /// Undistorted image bounds `(min_x, max_x, min_y, max_y)`.
    pub bounds: [f64; 4],
}

/// One keypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KeyPointSnapshot {
    /// Undistorted column.
    pub x: f64,
    /// Undistorted row.
    pub y: f64,
    /// Orientation, degrees.
    pub angle: f64,
    /// Pyramid level.
    pub octave: u32,
    /// FAST response.
    pub response: f32,
}

/// One keyframe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyFrameSnapshot {
    /// Keyframe id.
    pub id: u64,
    /// Frame it was made from.
    pub frame_id: u64,
    /// Capture time, seconds.
    pub timestamp: f64,
    /// `T_cw`.
    pub camera_from_world: PoseSnapshot,
    /// Undistorted keypoints.
    pub keypoints: Vec<KeyPointSnapshot>,
    /// Descriptors, index-aligned.
    pub descriptors: Vec<[u8; 32]>,
    /// Depth per keypoint (`<= 0` unknown).
    pub depths: Vec<f64>,
    /// Virtual right coordinate per keypoint (`< 0` unknown).
    pub right_u: Vec<f64>,
    /// Map point id per keypoint.
    pub map_points: Vec<Option<u64>>,
    /// Covisibility weights `(keyframe, shared points)` in id order.
    pub connections: Vec<(u64, u64)>,
    /// The same edges by decreasing weight.
    pub ordered_connections: Vec<(u64, u64)>,
    /// Spanning-tree parent.
    pub parent: Option<u64>,
    /// Spanning-tree children in id order.
    pub children: Vec<u64>,
}

/// One map point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapPointSnapshot {
    /// Map point id.
    pub id: u64,
    /// World position.
    pub position: [f64; 3],
    /// Representative descriptor.
    pub descriptor: [u8; 32],
    /// Mean viewing direction.
    pub normal: [f64; 3],
    /// Scale-invariance range, near end.
    pub min_distance: f64,
    /// Scale-invariance range, far end.
    pub max_distance: f64,
    /// `(keyframe, keypoint index)` of each observation, in keyframe order.
    pub observations: Vec<(u64, u32)>,
    /// Keyframe that created the point.
    pub reference_keyframe: u64,
    /// ORB-SLAM2's observation count (depth observations count twice).
    pub observation_weight: u32,
    /// Frames that predicted it visible.
    pub visible: u32,
    /// Frames that matched it.
    pub found: u32,
}

/// The whole map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// Keyframes in id order.
    pub keyframes: Vec<KeyFrameSnapshot>,
    /// Map points in id order.
    pub map_points: Vec<MapPointSnapshot>,
    /// Next keyframe id.
    pub next_keyframe: u64,
    /// Next map point id.
    pub next_map_point: u64,
    /// First keyframe of each map segment.
    pub origins: Vec<u64>,
    /// Recently created points `(point, creating keyframe)` awaiting culling.
    pub recent_points: Vec<(u64, u64)>,
    /// Erased keyframes `(id, parent at erasure, T_c,parent)`.
    pub erased_keyframes: Vec<(u64, u64, PoseSnapshot)>,
    /// Fused map points `(erased, surviving)`.
    pub replaced_points: Vec<(u64, u64)>,
}

/// Pose to snapshot.
pub fn pose_to_snapshot(pose: &Isometry3<f64>) -> PoseSnapshot {
    let q = pose.rotation.as_ref().coords;
    let t = pose.translation.vector;
    [q[0], q[1], q[2], q[3], t[0], t[1], t[2]]
}

/// Snapshot to pose, bit-exact; the quaternion must be finite and of unit norm (within 1e-6).
pub fn pose_from_snapshot(p: &PoseSnapshot, what: &str) -> Result<Isometry3<f64>, PersistError> {
    if !p.iter().all(|v| v.is_finite()) {
        return Err(PersistError::invalid(format!("{what}: non-finite pose")));
    }
    let q = Quaternion::new(p[3], p[0], p[1], p[2]);
    if (q.norm() - 1.0).abs() > 1e-6 {
        return Err(PersistError::invalid(format!(
            "{what}: rotation quaternion has norm {} (not a rotation)",
            q.norm()
        )));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(p[4], p[5], p[6]),
        UnitQuaternion::new_unchecked(q),
    ))
}

impl CalibrationSnapshot {
    /// Of a calibration.
    pub fn from_calibration(c: &RgbdCalibration) -> Self {
        Self {
            camera: c.camera,
            depth_map_factor: c.depth_map_factor,
            bf: c.bf,
            baseline: c.baseline,
            close_depth: c.close_depth,
            scale_factor: c.pyramid.scale_factor,
            scale_factors: c.pyramid.scale_factors.clone(),
            level_sigma2: c.pyramid.level_sigma2.clone(),
            inv_level_sigma2: c.pyramid.inv_level_sigma2.clone(),
            bounds: [c.bounds.0, c.bounds.1, c.bounds.2, c.bounds.3],
        }
    }

    /// Back to a calibration (checked: a valid camera, finite positive constants, a pyramid of
    /// one to 32 levels with consistent lengths, ordered bounds).
    pub fn to_calibration(&self) -> Result<RgbdCalibration, PersistError> {
        self.camera
            .validate()
            .map_err(|e| PersistError::invalid(format!("calibration: {e}")))?;
        let levels = self.scale_factors.len();
        let scalars = [
            self.depth_map_factor,
            self.bf,
            self.baseline,
            self.close_depth,
            self.scale_factor,
        ];
        let [min_x, max_x, min_y, max_y] = self.bounds;
        let ok = scalars.iter().all(|v| v.is_finite() && *v > 0.0)
            && (1..=32).contains(&levels)
            && self.level_sigma2.len() == levels
            && self.inv_level_sigma2.len() == levels
            && self
                .scale_factors
                .iter()
                .chain(&self.level_sigma2)
                .chain(&self.inv_level_sigma2)
                .all(|v| v.is_finite() && *v > 0.0)
            && self.bounds.iter().all(|v| v.is_finite())
            && max_x > min_x
            && max_y > min_y;
        if !ok {
            return Err(PersistError::invalid(
                "calibration: non-finite or non-positive constants, inconsistent pyramid or \
                 empty bounds"
                    .into(),
            ));
        }
        Ok(RgbdCalibration {
            camera: self.camera,
            depth_map_factor: self.depth_map_factor,
            bf: self.bf,
            baseline: self.baseline,
            close_depth: self.close_depth,
            pyramid: ScalePyramid {
                scale_factor: self.scale_factor,
                scale_factors: self.scale_factors.clone(),
                level_sigma2: self.level_sigma2.clone(),
                inv_level_sigma2: self.inv_level_sigma2.clone(),
            },
            bounds: (min_x, max_x, min_y, max_y),
        })
    }
}

fn edges(connections: impl IntoIterator<Item = (KeyFrameId, usize)>) -> Vec<(u64, u64)> {
    connections
        .into_iter()
        .map(|(k, w)| (k.0, w as u64))
        .collect()
}

impl MapSnapshot {
    /// Copies the map's state.
    pub fn from_map(map: &Map) -> Self {
        let keyframes = map
            .keyframes
            .values()
            .map(|kf| KeyFrameSnapshot {
                id: kf.id.0,
                frame_id: kf.frame_id,
                timestamp: kf.timestamp,
                camera_from_world: pose_to_snapshot(&kf.camera_from_world),
                keypoints: kf
                    .keypoints
                    .iter()
                    .map(|k| KeyPointSnapshot {
                        x: k.x,
                        y: k.y,
                        angle: k.angle,
                        octave: k.octave as u32,
                        response: k.response,
                    })
                    .collect(),
                descriptors: kf.descriptors.iter().map(|d| d.0).collect(),
                depths: kf.depths.clone(),
                right_u: kf.right_u.clone(),
                map_points: kf.map_points.iter().map(|m| m.map(|m| m.0)).collect(),
                connections: edges(kf.connections.iter().map(|(k, w)| (*k, *w))),
                ordered_connections: edges(kf.ordered_connections.iter().copied()),
                parent: kf.parent.map(|p| p.0),
                children: kf.children.iter().map(|c| c.0).collect(),
            })
            .collect();
        let map_points = map
            .map_points
            .values()
            .map(|p| MapPointSnapshot {
                id: p.id.0,
                position: [p.position.x, p.position.y, p.position.z],
                descriptor: p.descriptor.0,
                normal: [p.normal.x, p.normal.y, p.normal.z],
                min_distance: p.min_distance,
                max_distance: p.max_distance,
                observations: p
                    .observations
                    .iter()
                    .map(|(k, i)| (k.0, *i as u32))
                    .collect(),
                reference_keyframe: p.reference_keyframe.0,
                observation_weight: p.observation_weight as u32,
                visible: p.visible,
                found: p.found,
            })
            .collect();
        Self {
            keyframes,
            map_points,
            next_keyframe: map.next_keyframe,
            next_map_point: map.next_map_point,
            origins: map.origins.iter().map(|k| k.0).collect(),
            recent_points: map.recent_points.iter().map(|(p, k)| (p.0, k.0)).collect(),
            erased_keyframes: map
                .erased_keyframes
                .iter()
                .map(|(id, (parent, pose))| (id.0, parent.0, pose_to_snapshot(pose)))
                .collect(),
            replaced_points: map
                .replaced_points
                .iter()
                .map(|(a, b)| (a.0, b.0))
                .collect(),
        }
    }

    /// Rebuilds the live map; every keyframe gets `calibration` (needed when there are
    /// keyframes). The snapshot is checked so
    /// that the map's invariants the tracker and local mapping index by hold (a file with a
    /// valid checksum but inconsistent content gives [`PersistError::Invalid`], never a panic
    /// later): unique ids below the id counters, index-aligned per-keypoint arrays, octaves
    /// inside the pyramid, finite poses and positions, observations that agree in both
    /// directions, edges, parents, children, origins and erased-keyframe parents that name
    /// known keyframes.
    pub fn into_map(self, calibration: Option<Arc<RgbdCalibration>>) -> Result<Map, PersistError> {
        let mut keyframes: BTreeMap<KeyFrameId, KeyFrame> = BTreeMap::new();
        for (k, kf) in self.keyframes.iter().enumerate() {
            let what = format!("keyframe {k} (id {})", kf.id);
            let Some(calibration) = &calibration else {
                return Err(PersistError::invalid(format!(
                    "{what}: the file has keyframes but no calibration"
                )));
            };
            let levels = calibration.pyramid.levels();
            if kf.id >= self.next_keyframe {
                return Err(PersistError::invalid(format!(
                    "{what}: id not below the next keyframe id {}",
                    self.next_keyframe
                )));
            }
            let n = kf.keypoints.len();
            if kf.descriptors.len() != n
                || kf.depths.len() != n
                || kf.right_u.len() != n
                || kf.map_points.len() != n
            {
                return Err(PersistError::invalid(format!(
                    "{what}: {n} keypoints but {} descriptors, {} depths, {} right coordinates, \
                     {} map-point slots",
                    kf.descriptors.len(),
                    kf.depths.len(),
                    kf.right_u.len(),
                    kf.map_points.len()
                )));
            }
            let finite = kf.timestamp.is_finite()
                && kf
                    .keypoints
                    .iter()
                    .all(|p| p.x.is_finite() && p.y.is_finite() && p.angle.is_finite())
                && kf.depths.iter().chain(&kf.right_u).all(|v| !v.is_nan());
            if !finite {
                return Err(PersistError::invalid(format!(
                    "{what}: non-finite timestamp, keypoint or NaN depth"
                )));
            }
            if let Some(p) = kf
                .keypoints
                .iter()
                .position(|p| p.octave as usize >= levels)
            {
                return Err(PersistError::invalid(format!(
                    "{what}: keypoint {p} on octave {} but the pyramid has {levels} levels",
                    kf.keypoints[p].octave
                )));
            }
            let camera_from_world = pose_from_snapshot(&kf.camera_from_world, &what)?;
            let keypoints: Vec<KeyPoint> = kf
                .keypoints
                .iter()
                .map(|p| KeyPoint {
                    x: p.x,
                    y: p.y,
                    angle: p.angle,
                    octave: p.octave as usize,
                    response: p.response,
                })
                .collect();
            let grid = FeatureGrid::new(&keypoints, calibration.bounds);
            let keyframe = KeyFrame {
                id: KeyFrameId(kf.id),
                frame_id: kf.frame_id,
                timestamp: kf.timestamp,
                camera_from_world,
                keypoints,
                descriptors: kf.descriptors.iter().map(|d| Descriptor(*d)).collect(),
                depths: kf.depths.clone(),
                right_u: kf.right_u.clone(),
                map_points: kf.map_points.iter().map(|m| m.map(MapPointId)).collect(),
                grid,
                connections: kf
                    .connections
                    .iter()
                    .map(|(k, w)| (KeyFrameId(*k), *w as usize))
                    .collect(),
                ordered_connections: kf
                    .ordered_connections
                    .iter()
                    .map(|(k, w)| (KeyFrameId(*k), *w as usize))
                    .collect(),
                parent: kf.parent.map(KeyFrameId),
                children: kf.children.iter().copied().map(KeyFrameId).collect(),
                calibration: calibration.clone(),
            };
            if keyframes.insert(keyframe.id, keyframe).is_some() {
                return Err(PersistError::invalid(format!("{what}: duplicate id")));
            }
        }
        let mut map_points: BTreeMap<MapPointId, MapPoint> = BTreeMap::new();
        for (k, p) in self.map_points.iter().enumerate() {
            let what = format!("map point {k} (id {})", p.id);
            if p.id >= self.next_map_point {
                return Err(PersistError::invalid(format!(
                    "{what}: id not below the next map point id {}",
                    self.next_map_point
                )));
            }
            let finite = p
                .position
                .iter()
                .chain(&p.normal)
                .chain(&[p.min_distance, p.max_distance])
                .all(|v| v.is_finite());
            if !finite {
                return Err(PersistError::invalid(format!(
                    "{what}: non-finite position, normal or distance"
                )));
            }
            let mut observations = BTreeMap::new();
            for (kf, index) in &p.observations {
                let slot = keyframes
                    .get(&KeyFrameId(*kf))
                    .and_then(|k| k.map_points.get(*index as usize));
                if slot != Some(&Some(MapPointId(p.id))) {
                    return Err(PersistError::invalid(format!(
                        "{what}: observation by keyframe {kf} keypoint {index} is not linked \
                         back (no such keyframe or keypoint, or it holds another point)"
                    )));
                }
                if observations
                    .insert(KeyFrameId(*kf), *index as usize)
                    .is_some()
                {
                    return Err(PersistError::invalid(format!(
                        "{what}: two observations by keyframe {kf}"
                    )));
                }
            }
            let point = MapPoint {
                id: MapPointId(p.id),
                position: Point3::from(p.position),
                descriptor: Descriptor(p.descriptor),
                normal: Vector3::from(p.normal),
                min_distance: p.min_distance,
                max_distance: p.max_distance,
                observations,
                reference_keyframe: KeyFrameId(p.reference_keyframe),
                observation_weight: p.observation_weight as usize,
                visible: p.visible,
                found: p.found,
            };
            if map_points.insert(point.id, point).is_some() {
                return Err(PersistError::invalid(format!("{what}: duplicate id")));
            }
        }
        for kf in keyframes.values() {
            for (i, slot) in kf.map_points.iter().enumerate() {
                if let Some(id) = slot {
                    let linked = map_points
                        .get(id)
                        .is_some_and(|p| p.observations.get(&kf.id) == Some(&i));
                    if !linked {
                        return Err(PersistError::invalid(format!(
                            "keyframe {}: keypoint {i} names map point {} which does not \
                             record that observation",
                            kf.id.0, id.0
                        )));
                    }
                }
            }
            let graph_ids = kf
                .connections
                .keys()
                .chain(kf.ordered_connections.iter().map(|(k, _)| k))
                .chain(&kf.children)
                .chain(&kf.parent);
            for other in graph_ids {
                if !keyframes.contains_key(other) {
                    return Err(PersistError::invalid(format!(
                        "keyframe {}: covisibility or spanning-tree link to unknown keyframe {}",
                        kf.id.0, other.0
                    )));
                }
            }
        }
        let origins: Vec<KeyFrameId> = self.origins.iter().copied().map(KeyFrameId).collect();
        let erased_keyframes = self
            .erased_keyframes
            .iter()
            .map(|(id, parent, pose)| {
                let pose = pose_from_snapshot(pose, &format!("erased keyframe {id}"))?;
                Ok((KeyFrameId(*id), (KeyFrameId(*parent), pose)))
            })
            .collect::<Result<BTreeMap<_, _>, PersistError>>()?;
        for (id, (parent, _)) in &erased_keyframes {
            if keyframes.contains_key(id)
                || !(keyframes.contains_key(parent) || erased_keyframes.contains_key(parent))
            {
                return Err(PersistError::invalid(format!(
                    "erased keyframe {}: still live, or its parent {} is unknown",
                    id.0, parent.0
                )));
            }
        }
        if let Some(o) = origins.iter().find(|o| !keyframes.contains_key(o)) {
            return Err(PersistError::invalid(format!(
                "origin keyframe {} is not in the map",
                o.0
            )));
        }
        let recent_points = self
            .recent_points
            .iter()
            .map(|(p, k)| (MapPointId(*p), KeyFrameId(*k)))
            .collect();
        let replaced_points = self
            .replaced_points
            .iter()
            .map(|(a, b)| (MapPointId(*a), MapPointId(*b)))
            .collect();
        // Every field spelled out: state added to `Map` later must be added to the format
        // (and the format version raised), or this stops compiling.
        Ok(Map {
            keyframes,
            map_points,
            next_keyframe: self.next_keyframe,
            next_map_point: self.next_map_point,
            origins,
            recent_points,
            erased_keyframes,
            replaced_points,
        })
    }
}
