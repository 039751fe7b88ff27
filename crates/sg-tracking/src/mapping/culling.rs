//! Keyframe culling (ORB-SLAM2's `KeyFrameCulling` for RGB-D).
//!
//! A covisible keyframe of the new one is redundant when more than `redundancy` (90%) of its
//! close map points (keypoints with depth below the close-depth threshold, the ones RGB-D
//! keyframes are made for) are each seen by at least `min_observers` (3) other keyframes at the
//! same or a finer scale (pyramid level at most one above the keyframe's own). Only points with
//! an observation weight above 3 are candidates. Segment origins are never culled.

use crate::data::{KeyFrameId, Map};

/// Parameters of keyframe culling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyFrameCullingSettings {
    /// Share of redundant close points above which a keyframe is erased (0.9).
    pub redundancy: f64,
    /// Other keyframes that must see a point for it to be redundant (3).
    pub min_observers: usize,
}

impl Default for KeyFrameCullingSettings {
    fn default() -> Self {
        Self {
            redundancy: 0.9,
            min_observers: 3,
        }
    }
}

/// True when keyframe `candidate` is redundant in the current map (module docs).
pub fn is_redundant(map: &Map, candidate: KeyFrameId, settings: &KeyFrameCullingSettings) -> bool {
    if map.is_origin(candidate) {
        return false;
    }
    let Some(k) = map.keyframe(candidate) else {
        return false;
    };
    let close = k.calibration.close_depth;
    let is_close = |i: usize| k.depths[i] > 0.0 && k.depths[i] <= close;
    let points = k
        .map_points
        .iter()
        .enumerate()
        .filter(|(i, id)| id.is_some_and(|id| map.map_point(id).is_some()) && is_close(*i))
        .count();
    // Stop as soon as the non-redundant points rule the keyframe out.
    let max_non_redundant = ((1.0 - settings.redundancy) * points as f64).floor() as usize;
    let mut redundant = 0usize;
    let mut non_redundant = 0usize;
    for (i, id) in k.map_points.iter().enumerate() {
        let Some(p) = id.and_then(|id| map.map_point(id)) else {
            continue;
        };
        if !is_close(i) {
            continue;
        }
        if non_redundant > max_non_redundant {
            return false;
        }
        if p.observation_weight() <= settings.min_observers {
            non_redundant += 1;
            continue;
        }
        let level = k.keypoints[i].octave;
        let mut observers = 0;
        for (other, &index) in &p.observations {
            if *other == candidate {
                continue;
            }
            let Some(o) = map.keyframe(*other) else {
                continue;
            };
            if o.keypoints
                .get(index)
                .is_some_and(|kp| kp.octave <= level + 1)
            {
                observers += 1;
                if observers >= settings.min_observers {
                    break;
                }
            }
        }
        if observers >= settings.min_observers {
            redundant += 1;
        } else {
            non_redundant += 1;
        }
    }
    points > 0 && redundant as f64 > settings.redundancy * points as f64
}

/// Erases the redundant covisible keyframes of `current`, checked one after the other against
/// the map as earlier erasures left it (so two keyframes covering each other are not both
/// erased). Returns the erased ids.
pub fn cull_keyframes(
    map: &mut Map,
    current: KeyFrameId,
    settings: &KeyFrameCullingSettings,
) -> Vec<KeyFrameId> {
    let Some(kf) = map.keyframe(current) else {
        return Vec::new();
    };
    let candidates: Vec<KeyFrameId> = kf.ordered_connections.iter().map(|(k, _)| *k).collect();
    let mut erased = Vec::new();
    for candidate in candidates {
        if candidate != current
            && is_redundant(map, candidate, settings)
            && map.erase_keyframe(candidate)
        {
            erased.push(candidate);
        }
    }
    erased
}
