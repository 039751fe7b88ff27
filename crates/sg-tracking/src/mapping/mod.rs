//! Local mapping (ORB-SLAM2's second thread), for RGB-D.
//!
//! For each new keyframe (already inserted in the map by the tracker, with its matches linked,
//! its points from depth created and its covisibility edges computed), [`LocalMapping`] runs:
//!
//! 1. **recent-point culling** ([`Map::cull_recent_points`](crate::data::Map::cull_recent_points)): points found in fewer than 25% of
//!    the frames predicted to see them, or still weakly observed two keyframes after their
//!    creation, are erased;
//! 2. **triangulation** ([`triangulation`]) of new points between the keyframe and its best
//!    covisible keyframes;
//! 3. **duplicate fusion** ([`fusion`]) with the neighbours (skipped when more keyframes wait),
//!    then the covisibility edges are recomputed;
//! 4. **local bundle adjustment** ([`bundle`], [`crate::optimize::local_bundle_adjustment`])
//!    over the keyframe, its covisible keyframes and their points (skipped when more keyframes
//!    wait; interrupted through the abort flag when one arrives);
//! 5. **keyframe culling** ([`culling`]).
//!
//! Locking: each step computes under an upgradable read lock (tracking can still read the
//! map) and applies under a write lock taken by upgrading it; the bundle adjustment itself runs
//! with no lock at all (problem copied out under a read lock, result written back under a
//! write lock). [`LocalMapper`] runs this on its own thread, fed by a channel.

pub mod bundle;
pub mod culling;
pub mod fusion;
pub mod thread;
pub mod triangulation;

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use parking_lot::{RwLockUpgradableReadGuard, RwLockWriteGuard};

pub use bundle::{
    build_global_bundle, build_local_bundle, write_back, BundleWriteBack, LocalBundle,
};
pub use culling::{cull_keyframes, is_redundant, KeyFrameCullingSettings};
pub use fusion::{apply_fusion, fuse_matches, fusion_targets, FuseMatch, FusionSettings};
pub use thread::LocalMapper;
pub use triangulation::{
    find_new_points, insert_new_points, TriangulatedPoint, TriangulationSettings,
};

use crate::data::{KeyFrameId, MapPointId, SharedMap};
use crate::optimize::{local_bundle_adjustment, LocalBaSettings};

/// Where local mapping runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum LocalMappingMode {
    /// No local mapping: the tracker only inserts keyframes (and culls recent points if
    /// [`TrackerSettings::cull_recent_points`](crate::TrackerSettings::cull_recent_points)).
    Off,
    /// Local mapping runs inside [`Tracker::track_features`](crate::Tracker::track_features)
    /// right after each keyframe insertion: deterministic (same input, same output), but the
    /// frame that makes a keyframe waits for the whole local BA.
    Synchronous,
    /// Local mapping runs on its own thread ([`LocalMapper`]); tracking never waits for it.
    #[default]
    Thread,
}

/// Parameters of local mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalMappingSettings {
    /// Observation weight a recent point must exceed two keyframes after its creation (RGB-D: 3).
    pub recent_point_min_weight: usize,
    /// Triangulation of new points.
    pub triangulation: TriangulationSettings,
    /// Duplicate fusion.
    pub fusion: FusionSettings,
    /// Run the local bundle adjustment.
    pub local_ba: bool,
    /// Local bundle adjustment.
    pub ba: LocalBaSettings,
    /// Most keyframes optimised by one local BA: the new one and its best covisibles (20).
    pub ba_max_keyframes: usize,
    /// Run keyframe culling.
    pub cull_keyframes: bool,
    /// Keyframe culling.
    pub culling: KeyFrameCullingSettings,
}

impl Default for LocalMappingSettings {
    fn default() -> Self {
        Self {
            recent_point_min_weight: 3,
            triangulation: TriangulationSettings::default(),
            fusion: FusionSettings::default(),
            local_ba: true,
            ba: LocalBaSettings::default(),
            ba_max_keyframes: 20,
            cull_keyframes: true,
            culling: KeyFrameCullingSettings::default(),
        }
    }
}

/// What local mapping did with one keyframe.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KeyFrameMappingReport {
    /// The keyframe.
    pub keyframe: KeyFrameId,
    /// Recent points culled.
    pub culled_points: usize,
    /// Points created by triangulation.
    pub triangulated: usize,
    /// Observations added by fusion.
    pub fused_observations: usize,
    /// Points replaced by fusion.
    pub fused_points: usize,
    /// True when fusion ran (no keyframe was waiting).
    pub fusion_ran: bool,
    /// Keyframes and points in the local BA (0 when it did not run).
    pub ba_keyframes: usize,
    /// Points in the local BA.
    pub ba_points: usize,
    /// Observations in the local BA.
    pub ba_observations: usize,
    /// LM iterations the BA ran.
    pub ba_iterations: usize,
    /// True when the BA was interrupted by a new keyframe.
    pub ba_aborted: bool,
    /// Outcome of writing the BA back.
    pub ba_write_back: BundleWriteBack,
    /// Keyframes erased by culling.
    pub culled_keyframes: Vec<KeyFrameId>,
    /// Time of triangulation (search, checks, insertion).
    pub triangulation_time: Duration,
    /// Time of fusion (both directions, connections update).
    pub fusion_time: Duration,
    /// Time of the BA optimisation alone (no lock held).
    pub ba_time: Duration,
    /// Time of keyframe culling.
    pub culling_time: Duration,
    /// Time of the whole keyframe.
    pub total_time: Duration,
}

/// The local-mapping steps on a shared map (module docs). Used directly for the synchronous
/// mode and by [`LocalMapper`]'s thread.
#[derive(Debug)]
pub struct LocalMapping {
    map: SharedMap,
    settings: LocalMappingSettings,
}

impl LocalMapping {
    /// Local mapping on `map`.
    pub fn new(map: SharedMap, settings: LocalMappingSettings) -> Self {
        Self { map, settings }
    }

    /// The settings.
    pub fn settings(&self) -> &LocalMappingSettings {
        &self.settings
    }

    /// Processes keyframe `id`. `more_waiting` tells whether another keyframe is queued
    /// (fusion and BA are then skipped, as ORB-SLAM2 does); `abort` interrupts the BA.
    pub fn process_keyframe(
        &self,
        id: KeyFrameId,
        more_waiting: &dyn Fn() -> bool,
        abort: Option<&AtomicBool>,
    ) -> KeyFrameMappingReport {
        let start = Instant::now();
        let mut report = KeyFrameMappingReport {
            keyframe: id,
            ..KeyFrameMappingReport::default()
        };
        if self.map.read().keyframe(id).is_none() {
            report.total_time = start.elapsed();
            return report;
        }
        // 1-2: recent-point culling, triangulation.
        {
            let mut map = self.map.write();
            report.culled_points =
                map.cull_recent_points(id, self.settings.recent_point_min_weight);
        }
        let t = Instant::now();
        {
            let map = self.map.upgradable_read();
            let found = find_new_points(&map, id, &self.settings.triangulation);
            let mut map = RwLockUpgradableReadGuard::upgrade(map);
            report.triangulated = insert_new_points(&mut map, id, &found);
        }
        report.triangulation_time = t.elapsed();
        // 3: fusion with the neighbours.
        let t = Instant::now();
        if !more_waiting() {
            report.fusion_ran = true;
            let map = self.map.upgradable_read();
            let targets = fusion_targets(&map, id, &self.settings.fusion);
            let own: Vec<MapPointId> = map
                .keyframe(id)
                .map(|k| k.map_points.iter().flatten().copied().collect())
                .unwrap_or_default();
            let mut matches = Vec::new();
            for t in &targets {
                if let Some(kf) = map.keyframe(*t) {
                    matches.extend(fuse_matches(&map, kf, &own, &self.settings.fusion));
                }
            }
            let mut map = RwLockUpgradableReadGuard::upgrade(map);
            let (a, r) = apply_fusion(&mut map, &matches);
            let map = RwLockWriteGuard::downgrade_to_upgradable(map);
            // Targets' points into the new keyframe.
            let mut candidates: Vec<MapPointId> = targets
                .iter()
                .filter_map(|t| map.keyframe(*t))
                .flat_map(|k| k.map_points.iter().flatten().copied())
                .collect();
            candidates.sort_unstable();
            candidates.dedup();
            let back = match map.keyframe(id) {
                Some(kf) => fuse_matches(&map, kf, &candidates, &self.settings.fusion),
                None => Vec::new(),
            };
            let mut map = RwLockUpgradableReadGuard::upgrade(map);
            let (a2, r2) = apply_fusion(&mut map, &back);
            report.fused_observations = a + a2;
            report.fused_points = r + r2;
            let own: Vec<MapPointId> = map
                .keyframe(id)
                .map(|k| k.map_points.iter().flatten().copied().collect())
                .unwrap_or_default();
            for p in own {
                map.compute_distinctive_descriptor(p);
                map.update_normal_and_depth(p);
            }
            map.update_connections(id);
        }
        report.fusion_time = t.elapsed();
        // 4-5: local BA and keyframe culling.
        if !more_waiting() && !abort.is_some_and(|a| a.load(std::sync::atomic::Ordering::Relaxed)) {
            if self.settings.local_ba && self.map.read().keyframe_count() > 2 {
                let bundle =
                    build_local_bundle(&self.map.read(), id, self.settings.ba_max_keyframes);
                if let Some(bundle) = bundle {
                    let t = Instant::now();
                    let result = local_bundle_adjustment(&bundle.problem, &self.settings.ba, abort);
                    report.ba_time = t.elapsed();
                    report.ba_keyframes = bundle.free_keyframes();
                    report.ba_points = bundle.points.len();
                    report.ba_observations = bundle.problem.observations.len();
                    report.ba_iterations = result.iterations;
                    report.ba_aborted = result.aborted;
                    let mut map = self.map.write();
                    report.ba_write_back = write_back(&mut map, &bundle, &result);
                }
            }
            if self.settings.cull_keyframes {
                let t = Instant::now();
                let mut map = self.map.write();
                report.culled_keyframes = cull_keyframes(&mut map, id, &self.settings.culling);
                report.culling_time = t.elapsed();
            }
        }
        report.total_time = start.elapsed();
        report
    }
}
