//! Global bundle adjustment after a loop, in the background: every keyframe pose (but the
//! segment origins) and every map point are refined by the local BA's solver
//! ([`local_bundle_adjustment`]: LM with the Schur complement, ORB-SLAM2's two passes).
//!
//! The problem is copied out of the map under a read lock and solved on its own thread; the
//! tracker keeps tracking (and local mapping keeps mapping) meanwhile. When the solution is
//! ready, [`apply_global_bundle`] writes it back (on the tracking thread, while local mapping
//! is idle): the optimised keyframes and points take their solved values; a keyframe created
//! after the copy moves with its spanning-tree parent's correction, and a point not in the
//! problem with its reference keyframe's, as in ORB-SLAM2. The keyframe corrections are
//! returned so that whatever was built from keyframes (dense cloud, octree, objects) follows.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use nalgebra::Isometry3;

use crate::data::{KeyFrameId, Map, MapPointId, SharedMap};
use crate::mapping::{build_global_bundle, write_back, LocalBundle};
use crate::optimize::{local_bundle_adjustment, renormalized, BundleResult, LocalBaSettings};

use super::KeyFrameCorrection;

/// A global BA running on its own thread.
#[derive(Debug)]
pub struct GlobalBundleJob {
    abort: Arc<AtomicBool>,
    handle: Option<JoinHandle<Option<(LocalBundle, BundleResult)>>>,
}

impl GlobalBundleJob {
    /// Copies the whole map's problem out of `map` (under a read lock) on a new thread and
    /// solves it there. `Err` when the thread cannot be started.
    pub fn spawn(map: SharedMap, settings: LocalBaSettings) -> std::io::Result<Self> {
        let abort = Arc::new(AtomicBool::new(false));
        let flag = abort.clone();
        let handle = std::thread::Builder::new()
            .name("sg-global-ba".into())
            .spawn(move || {
                let bundle = build_global_bundle(&map.read())?;
                let result = local_bundle_adjustment(&bundle.problem, &settings, Some(&flag));
                (!result.aborted).then_some((bundle, result))
            })?;
        Ok(Self {
            abort,
            handle: Some(handle),
        })
    }

    /// True when the solution is ready (or the job failed).
    pub fn is_finished(&self) -> bool {
        self.handle.as_ref().is_none_or(|h| h.is_finished())
    }

    /// Asks the solver to stop at its next iteration (a newer loop makes this one stale).
    pub fn abort(&self) {
        self.abort.store(true, Ordering::Relaxed);
    }

    /// Waits for the solution; `None` when aborted, when the map was empty or when the thread
    /// panicked.
    pub fn join(mut self) -> Option<(LocalBundle, BundleResult)> {
        self.handle.take()?.join().ok().flatten()
    }
}

impl Drop for GlobalBundleJob {
    fn drop(&mut self) {
        if let Some(handle) = self.handle.take() {
            self.abort();
            let _ = handle.join();
        }
    }
}

/// Writes a global BA solution back (module docs) and returns every keyframe's correction.
pub fn apply_global_bundle(
    map: &mut Map,
    bundle: &LocalBundle,
    result: &BundleResult,
) -> Vec<KeyFrameCorrection> {
    let before: BTreeMap<KeyFrameId, Isometry3<f64>> = map
        .keyframes()
        .map(|k| (k.id, k.world_from_camera()))
        .collect();
    write_back(map, bundle, result);
    // World-to-world correction of each keyframe: solved ones from their new pose, the others
    // (created after the copy) from their parent's, in creation order (parents are older).
    let mut correction: BTreeMap<KeyFrameId, Isometry3<f64>> = BTreeMap::new();
    let solved: std::collections::BTreeSet<KeyFrameId> = bundle.keyframes.iter().copied().collect();
    for (id, world_from_camera_before) in &before {
        let Some(kf) = map.keyframe(*id) else {
            continue;
        };
        if solved.contains(id) {
            correction.insert(
                *id,
                kf.world_from_camera() * world_from_camera_before.inverse(),
            );
        }
    }
    for (id, world_from_camera_before) in &before {
        if solved.contains(id) {
            continue;
        }
        let parent_correction = map
            .keyframe(*id)
            .and_then(|k| k.parent)
            .and_then(|p| correction.get(&p).copied())
            .unwrap_or_else(Isometry3::identity);
        correction.insert(*id, parent_correction);
        if let Some(kf) = map.keyframe_mut(*id) {
            kf.camera_from_world =
                renormalized(&(parent_correction * world_from_camera_before).inverse());
        }
    }
    // Points outside the problem follow their reference keyframe.
    let in_problem: std::collections::BTreeSet<MapPointId> =
        bundle.points.iter().copied().collect();
    let others: Vec<MapPointId> = map
        .map_points()
        .map(|p| p.id)
        .filter(|id| !in_problem.contains(id))
        .collect();
    for id in others {
        let Some(p) = map.map_point(id) else { continue };
        let Some(c) = correction.get(&p.reference_keyframe).copied() else {
            continue;
        };
        if let Some(p) = map.map_point_mut(id) {
            p.position = c * p.position;
        }
        map.update_normal_and_depth(id);
    }
    before
        .iter()
        .filter_map(|(id, world_from_camera_before)| {
            Some(KeyFrameCorrection {
                keyframe: *id,
                world_from_camera_before: *world_from_camera_before,
                world_from_camera_after: map.keyframe(*id)?.world_from_camera(),
            })
        })
        .collect()
}
