//! Fusion of duplicate map points across neighbouring keyframes (ORB-SLAM2's
//! `SearchInNeighbors`).
//!
//! The targets are the new keyframe's best covisible keyframes and their best covisibles. The
//! new keyframe's points are projected into every target, then all the targets' points into the
//! new keyframe. A projected point (in front, inside the image, inside its scale-invariance
//! range with the 0.8 / 1.2 slack, viewed within 60° of its mean direction) is compared with the
//! keypoints in a window of `3 · s^level` around its projection on the predicted level and the
//! one below; a keypoint must reproject within the χ² gate (`u_r` included for keypoints with
//! depth, 7.8 / 5.991) and the best one must be within [`TH_LOW`] bits. If that keypoint
//! already has a map point, the one with fewer observations is replaced by the other;
//! otherwise the point gains the observation.

use crate::data::{KeyFrame, KeyFrameId, Map, MapPointId};
use crate::matching::{project_in_frustum, TH_LOW};

/// Parameters of the fusion step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionSettings {
    /// Best covisibles of the new keyframe used as targets (ORB-SLAM2 RGB-D: 10).
    pub first_neighbours: usize,
    /// Best covisibles of each of those added as targets (5).
    pub second_neighbours: usize,
    /// Window multiplier (3).
    pub threshold: f64,
}

impl Default for FusionSettings {
    fn default() -> Self {
        Self {
            first_neighbours: 10,
            second_neighbours: 5,
            threshold: 3.0,
        }
    }
}

/// A fusion decision: `point` matches keypoint `index` of `keyframe`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FuseMatch {
    /// The projected point.
    pub point: MapPointId,
    /// The keyframe it was projected into.
    pub keyframe: KeyFrameId,
    /// The matched keypoint.
    pub index: usize,
}

/// The fusion targets of `current` (module docs), in a deterministic order.
pub fn fusion_targets(
    map: &Map,
    current: KeyFrameId,
    settings: &FusionSettings,
) -> Vec<KeyFrameId> {
    let Some(kf) = map.keyframe(current) else {
        return Vec::new();
    };
    let mut targets: Vec<KeyFrameId> = Vec::new();
    for first in kf.best_covisibles(settings.first_neighbours) {
        if first != current && !targets.contains(&first) {
            targets.push(first);
        }
    }
    let first_level = targets.clone();
    for first in first_level {
        if let Some(f) = map.keyframe(first) {
            for second in f.best_covisibles(settings.second_neighbours) {
                if second != current && !targets.contains(&second) {
                    targets.push(second);
                }
            }
        }
    }
    targets
}

/// Matches `points` into `keyframe` by projection (read-only; see the module docs).
pub fn fuse_matches(
    map: &Map,
    keyframe: &KeyFrame,
    points: &[MapPointId],
    settings: &FusionSettings,
) -> Vec<FuseMatch> {
    let calibration = &keyframe.calibration;
    let pyramid = &calibration.pyramid;
    let top = pyramid.levels().saturating_sub(1);
    let pose = keyframe.camera_from_world;
    let centre = keyframe.camera_centre();
    let mut out = Vec::new();
    for &id in points {
        let Some(p) = map.map_point(id) else {
            continue;
        };
        if p.observations.contains_key(&keyframe.id) {
            continue;
        }
        let Some(proj) = project_in_frustum(p, &pose, &centre, calibration, 0.5) else {
            continue;
        };
        let level = proj.level.min(top);
        let radius = settings.threshold * pyramid.scale_factors[level];
        let mut best = (u32::MAX, usize::MAX);
        for idx in keyframe.grid.features_in_area(
            &keyframe.keypoints,
            proj.u,
            proj.v,
            radius,
            (level.saturating_sub(1), level),
        ) {
            let kp = &keyframe.keypoints[idx];
            let inv_sigma2 = pyramid.inv_level_sigma2[kp.octave.min(top)];
            let ex = proj.u - kp.x;
            let ey = proj.v - kp.y;
            let ur = keyframe.right_u[idx];
            let chi2 = if ur >= 0.0 {
                let er = proj.right_u - ur;
                (ex * ex + ey * ey + er * er) * inv_sigma2
            } else {
                (ex * ex + ey * ey) * inv_sigma2
            };
            if chi2 > if ur >= 0.0 { 7.8 } else { 5.991 } {
                continue;
            }
            let d = p.descriptor.distance(&keyframe.descriptors[idx]);
            if d < best.0 {
                best = (d, idx);
            }
        }
        if best.0 <= TH_LOW {
            out.push(FuseMatch {
                point: id,
                keyframe: keyframe.id,
                index: best.1,
            });
        }
    }
    out
}

/// Applies fusion decisions in order against the current map state, then refreshes the
/// descriptor, normal and range of every point that changed. Returns
/// `(observations added, points replaced)`.
pub fn apply_fusion(map: &mut Map, matches: &[FuseMatch]) -> (usize, usize) {
    let mut added = 0;
    let mut replaced = 0;
    let mut touched: Vec<MapPointId> = Vec::new();
    for m in matches {
        let Some(point) = map.resolve_map_point(m.point) else {
            continue;
        };
        let Some(kf) = map.keyframe(m.keyframe) else {
            continue;
        };
        let Some(slot) = kf.map_points.get(m.index).copied() else {
            continue;
        };
        let observes = map
            .map_point(point)
            .is_some_and(|p| p.observations.contains_key(&m.keyframe));
        match slot.and_then(|s| map.resolve_map_point(s)) {
            Some(existing) if existing == point => {}
            Some(existing) => {
                let weight = |id| map.map_point(id).map_or(0, |p| p.observation_count());
                let (old, new) = if weight(existing) > weight(point) {
                    (point, existing)
                } else {
                    (existing, point)
                };
                if map.replace_map_point_deferred(old, new) {
                    replaced += 1;
                    touched.push(new);
                }
            }
            None if !observes && map.link_observation(point, m.keyframe, m.index) => {
                added += 1;
                touched.push(point);
            }
            None => {}
        }
    }
    touched.sort_unstable();
    touched.dedup();
    for id in touched {
        if let Some(live) = map.resolve_map_point(id) {
            map.refresh_map_point(live);
        }
    }
    (added, replaced)
}
