//! The local bundle-adjustment problem of a keyframe, taken out of the map and written back.
//!
//! Local keyframes: the new keyframe and the keyframes connected to it in the covisibility
//! graph (ORB-SLAM2 takes all of them; here at most the `max_keyframes - 1` with the most
//! shared points, which bounds the BA where, as in a desk-sized scene, nearly every keyframe is
//! covisible with every other). Local points: every point those observe. Fixed keyframes: the other keyframes that
//! observe a local point (they constrain the points but are not moved), plus segment origins
//! (the gauge). The problem is copied out under a read lock, optimised without the lock and
//! written back under a write lock: poses, positions, erasure of the outlier observations,
//! refreshed normals and distance ranges.

use std::collections::BTreeMap;

use crate::data::{KeyFrameId, Map, MapPointId};
use crate::optimize::{
    BundleObservation, BundlePose, BundleProblem, BundleResult, StereoIntrinsics,
};

/// A local BA problem with the ids of its unknowns.
#[derive(Debug, Clone)]
pub struct LocalBundle {
    /// The problem (poses, points, observations).
    pub problem: BundleProblem,
    /// Keyframe id of each pose.
    pub keyframes: Vec<KeyFrameId>,
    /// Map-point id of each point.
    pub points: Vec<MapPointId>,
}

impl LocalBundle {
    /// Number of optimised (non-fixed) keyframes.
    pub fn free_keyframes(&self) -> usize {
        self.problem.poses.iter().filter(|p| !p.fixed).count()
    }
}

/// What writing a BA result back changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BundleWriteBack {
    /// Keyframe poses updated.
    pub keyframes: usize,
    /// Points moved.
    pub points: usize,
    /// Outlier observations removed.
    pub outlier_observations: usize,
    /// Points erased because removing outliers left them too little support.
    pub points_erased: usize,
}

/// Builds the local BA problem of `current` (module docs); `None` when the keyframe is absent
/// or nothing would be optimised.
pub fn build_local_bundle(
    map: &Map,
    current: KeyFrameId,
    max_keyframes: usize,
) -> Option<LocalBundle> {
    let kf = map.keyframe(current)?;
    let mut local: Vec<KeyFrameId> = vec![current];
    local.extend(
        kf.ordered_connections
            .iter()
            .take(max_keyframes.saturating_sub(1))
            .map(|(k, _)| *k),
    );
    bundle_of(map, local)
}

/// The global BA problem: every keyframe free (except the segment origins, the gauge) and
/// every map point; `None` for an empty map.
pub fn build_global_bundle(map: &Map) -> Option<LocalBundle> {
    bundle_of(map, map.keyframes().map(|k| k.id).collect())
}

/// The BA problem of the keyframes `local` (free unless a segment origin), every point they
/// observe and, fixed, the other keyframes observing those points.
fn bundle_of(map: &Map, mut local: Vec<KeyFrameId>) -> Option<LocalBundle> {
    local.retain(|k| map.keyframe(*k).is_some());
    let calibration = map.keyframe(*local.first()?)?.calibration.clone();
    let camera = &calibration.camera;
    let intrinsics = StereoIntrinsics {
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
        bf: calibration.bf,
    };
    local.sort_unstable();
    local.dedup();
    let mut points: Vec<MapPointId> = local
        .iter()
        .filter_map(|k| map.keyframe(*k))
        .flat_map(|k| k.map_points.iter().flatten().copied())
        .filter(|id| map.map_point(*id).is_some())
        .collect();
    points.sort_unstable();
    points.dedup();
    let mut pose_index: BTreeMap<KeyFrameId, usize> = BTreeMap::new();
    let mut keyframes: Vec<KeyFrameId> = Vec::new();
    let mut poses: Vec<BundlePose> = Vec::new();
    for &k in &local {
        let Some(kf) = map.keyframe(k) else { continue };
        pose_index.insert(k, poses.len());
        keyframes.push(k);
        poses.push(BundlePose {
            camera_from_world: kf.camera_from_world,
            fixed: map.is_origin(k),
        });
    }
    let inv_sigma2 = &calibration.pyramid.inv_level_sigma2;
    let mut observations = Vec::new();
    let mut positions = Vec::with_capacity(points.len());
    for (j, id) in points.iter().enumerate() {
        let Some(p) = map.map_point(*id) else {
            continue;
        };
        positions.push(p.position);
        for (k, &index) in &p.observations {
            let Some(kf) = map.keyframe(*k) else { continue };
            let Some(kp) = kf.keypoints.get(index) else {
                continue;
            };
            let slot = match pose_index.get(k) {
                Some(&s) => s,
                None => {
                    let s = poses.len();
                    pose_index.insert(*k, s);
                    keyframes.push(*k);
                    poses.push(BundlePose {
                        camera_from_world: kf.camera_from_world,
                        fixed: true,
                    });
                    s
                }
            };
            let ur = kf.right_u[index];
            observations.push(BundleObservation {
                keyframe: slot,
                point: j,
                u: kp.x,
                v: kp.y,
                right_u: (ur >= 0.0).then_some(ur),
                inv_sigma2: inv_sigma2.get(kp.octave).copied().unwrap_or(1.0),
            });
        }
    }
    if poses.iter().all(|p| p.fixed) && positions.is_empty() {
        return None;
    }
    Some(LocalBundle {
        problem: BundleProblem {
            poses,
            points: positions,
            observations,
            intrinsics,
        },
        keyframes,
        points,
    })
}

/// Writes a BA result back into the map (module docs). Keyframes or points erased since the
/// problem was built are skipped; an outlier observation is only removed if it still links the
/// same keypoint.
pub fn write_back(map: &mut Map, bundle: &LocalBundle, result: &BundleResult) -> BundleWriteBack {
    let mut out = BundleWriteBack::default();
    for (obs, &inlier) in bundle.problem.observations.iter().zip(&result.inliers) {
        if inlier {
            continue;
        }
        let kf = bundle.keyframes[obs.keyframe];
        let point = bundle.points[obs.point];
        let same = map
            .map_point(point)
            .is_some_and(|p| p.observations.contains_key(&kf));
        if same {
            out.outlier_observations += 1;
            if map.erase_observation(point, kf) {
                out.points_erased += 1;
            }
        }
    }
    for (i, pose) in bundle.problem.poses.iter().enumerate() {
        if pose.fixed {
            continue;
        }
        if let Some(kf) = map.keyframe_mut(bundle.keyframes[i]) {
            kf.camera_from_world = result.camera_from_world[i];
            out.keyframes += 1;
        }
    }
    for (j, id) in bundle.points.iter().enumerate() {
        let position = result.points[j];
        if !position.coords.iter().all(|c| c.is_finite()) {
            continue;
        }
        if let Some(p) = map.map_point_mut(*id) {
            p.position = position;
            out.points += 1;
        } else {
            continue;
        }
        map.update_normal_and_depth(*id);
    }
    out
}
