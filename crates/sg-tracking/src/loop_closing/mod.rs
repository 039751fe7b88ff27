//! Loop closing for RGB-D (SE(3), no scale): ORB-SLAM2's loop detection with covisibility
//! consistency, geometric verification with the keyframe's depth, loop fusion, and
//! essential-graph optimisation; each closure is reported as a [`LoopClosure`] event with the
//! pose correction of every keyframe, so that a caller can correct what it built from the
//! keyframes (dense cloud, octree, objects).
//!
//! For a new keyframe `K` (after local mapping):
//! 1. *Detection*: `s_min` = the lowest bag-of-words score between `K` and its covisible
//!    keyframes; candidates are the database's loop candidates of `K` scoring at least `s_min`
//!    (not connected to `K`, at least 10 keyframes older or newer). Each candidate's group (itself and its connected keyframes) is
//!    compared with the groups kept from the previous keyframe: sharing a keyframe with a group
//!    of consistency `c` makes it `c + 1`; a candidate whose group reaches
//!    [`LoopClosingSettings::consistency`] is accepted for verification.
//! 2. *Verification*: `K`'s keypoints are matched to the candidate's map points through the
//!    direct index; the rigid 3-point RANSAC of relocalisation (with `K`'s depth) gives
//!    `T_Kw` in the candidate's frame; pose optimisation; the map points of the candidate and
//!    its covisibles are projected into `K` and matched; at least
//!    [`LoopClosingSettings::min_total_matches`] inliers after a final optimisation make a loop.
//!    A loop whose correction of `K`'s pose is larger than odometry can drift over the path
//!    between the two keyframes (5 cm + 5% of the path, 2° + 1°/m) is rejected.
//! 3. *Correction*: `K` and its connected keyframes move rigidly with `K`'s corrected pose, as
//!    do the map points they observe; `K`'s matched points are fused into the loop's points
//!    (duplicates replaced); connections are recomputed, the new ones across the loop become
//!    loop edges; the essential graph (spanning tree, all loop edges so far, covisibility edges
//!    of weight at least [`LoopClosingSettings::essential_min_weight`]) is optimised with the
//!    loop keyframe fixed, relative measurements taken from the poses before correction except
//!    for the loop edges; every map point then follows its reference keyframe.
//!
//! 4. *Global bundle adjustment* ([`global_ba`], when
//!    [`LoopClosingSettings::global_bundle_adjustment`]): after the essential graph, every
//!    pose and point is refined on a background thread and written back when ready.
//!
//! Every change of keyframe poses (a loop's correction, a global BA's write-back) is reported
//! as a [`MapCorrection`].

pub mod global_ba;
pub mod pose_graph;

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::data::{Frame, KeyFrame, KeyFrameId, Map, MapPointId};
use crate::matching::{project_in_frustum, search_by_projection, MapPointView, ProjectionSearch};
use crate::optimize::{renormalized, PoseOptimizerSettings};
use crate::place::relocalisation::{optimise_and_discard, ransac_rigid};
use crate::place::{search_by_bow, KeyFrameDatabase, RelocalisationSettings};
use pose_graph::{optimise_pose_graph, PoseEdge};

/// Parameters of the [`LoopCloser`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopClosingSettings {
    /// Keyframes the map needs before loops are searched (10).
    pub min_keyframes: usize,
    /// Keyframes that must pass after a closed loop before the next one is searched (10).
    pub keyframes_between_loops: u64,
    /// Consecutive consistent detections a candidate group needs (3).
    pub consistency: usize,
    /// Candidates closer than this many keyframes (in creation order) to the current one are
    /// not loops, even when not covisible (10).
    pub min_keyframe_gap: u64,
    /// Bag-of-words matches a candidate needs before RANSAC (20).
    pub min_bow_matches: usize,
    /// Inliers of the verified pose before projection (20).
    pub min_inliers: usize,
    /// Inliers after projection and the final optimisation that accept the loop (40).
    pub min_total_matches: usize,
    /// Covisibility weight of the essential graph's covisibility edges (100).
    pub essential_min_weight: usize,
    /// Pose-graph iterations (20).
    pub pose_graph_iterations: usize,
    /// Drift plausibility: the correction of the current keyframe's position may be at most
    /// this (m) plus [`max_correction_ratio`](Self::max_correction_ratio) times the path
    /// travelled between the two keyframes (0.05 m) ...
    pub max_correction_base: f64,
    /// ... (0.05: odometry drifting 5% of the path is far beyond this tracker's).
    pub max_correction_ratio: f64,
    /// The rotation correction may be at most this (degrees) plus
    /// [`max_rotation_per_metre`](Self::max_rotation_per_metre) per metre of path (2°) ...
    pub max_rotation_base_deg: f64,
    /// ... (1°/m).
    pub max_rotation_per_metre: f64,
    /// RANSAC parameters (iterations, seed) shared with relocalisation.
    pub ransac: RelocalisationSettings,
    /// Refine the whole map by a global bundle adjustment in the background after each loop
    /// (true).
    pub global_bundle_adjustment: bool,
}

impl Default for LoopClosingSettings {
    fn default() -> Self {
        Self {
            min_keyframes: 10,
            keyframes_between_loops: 10,
            consistency: 3,
            min_keyframe_gap: 10,
            min_bow_matches: 20,
            min_inliers: 20,
            min_total_matches: 40,
            essential_min_weight: 100,
            pose_graph_iterations: 20,
            max_correction_base: 0.05,
            max_correction_ratio: 0.05,
            max_rotation_base_deg: 2.0,
            max_rotation_per_metre: 1.0,
            ransac: RelocalisationSettings::default(),
            global_bundle_adjustment: true,
        }
    }
}

/// What moved the keyframes of a [`MapCorrection`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CorrectionCause {
    /// A closed loop (the keyframe that closed it and its match across the loop).
    Loop {
        /// The keyframe that closed the loop.
        current: KeyFrameId,
        /// The matched keyframe across the loop.
        loop_keyframe: KeyFrameId,
    },
    /// A global bundle adjustment's write-back.
    GlobalBundleAdjustment,
}

/// A change of keyframe poses: anything attached to keyframe `k` moves by
/// `world_from_camera_after · world_from_camera_before⁻¹` (world to world).
#[derive(Debug, Clone, PartialEq)]
pub struct MapCorrection {
    /// Why.
    pub cause: CorrectionCause,
    /// Every keyframe's correction.
    pub corrections: Vec<KeyFrameCorrection>,
}

/// The pose change of one keyframe in a loop correction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyFrameCorrection {
    /// The keyframe.
    pub keyframe: KeyFrameId,
    /// `T_wc` before the correction.
    pub world_from_camera_before: Isometry3<f64>,
    /// `T_wc` after the correction.
    pub world_from_camera_after: Isometry3<f64>,
}

/// A closed loop: the event a system listens to, to correct what it built from keyframes.
/// Anything attached to keyframe `k` with pose `before` moves by
/// `after · before⁻¹` (world to world).
#[derive(Debug, Clone, PartialEq)]
pub struct LoopClosure {
    /// The keyframe that closed the loop.
    pub current: KeyFrameId,
    /// The matched keyframe across the loop.
    pub loop_keyframe: KeyFrameId,
    /// The corrected `T_cw` of `current` from the geometric verification (before the
    /// pose graph).
    pub current_camera_from_world: Isometry3<f64>,
    /// `current`'s `T_cw` before the loop.
    pub current_camera_from_world_before: Isometry3<f64>,
    /// Inlier matches that accepted the loop.
    pub matches: usize,
    /// Map points fused across the loop.
    pub fused_points: usize,
    /// Every keyframe's correction.
    pub corrections: Vec<KeyFrameCorrection>,
}

/// A verified loop, before correction.
struct VerifiedLoop {
    candidate: KeyFrameId,
    camera_from_world: Isometry3<f64>,
    /// `(keypoint of K, loop point)`.
    matches: Vec<(usize, MapPointId)>,
}

/// The loop closer's state across keyframes (see the module docs).
#[derive(Debug, Clone)]
pub struct LoopCloser {
    settings: LoopClosingSettings,
    pose: PoseOptimizerSettings,
    groups: Vec<(BTreeSet<KeyFrameId>, usize)>,
    last_loop: Option<KeyFrameId>,
    loop_edges: Vec<(KeyFrameId, KeyFrameId)>,
}

/// A keyframe's data as a [`Frame`] (so the frame matchers and the pose optimiser apply).
pub(crate) fn frame_of_keyframe(kf: &KeyFrame) -> Frame {
    Frame {
        id: kf.frame_id,
        timestamp: kf.timestamp,
        keypoints: kf.keypoints.clone(),
        keypoints_undistorted: kf.keypoints.clone(),
        descriptors: kf.descriptors.clone(),
        depths: kf.depths.clone(),
        right_u: kf.right_u.clone(),
        map_points: vec![None; kf.keypoints.len()],
        outliers: vec![false; kf.keypoints.len()],
        camera_from_world: None,
        reference_keyframe: Some(kf.id),
        grid: kf.grid.clone(),
        calibration: kf.calibration.clone(),
    }
}

impl LoopCloser {
    /// A loop closer; `pose` are the pose-optimiser settings of the tracker.
    pub fn new(settings: LoopClosingSettings, pose: PoseOptimizerSettings) -> Self {
        Self {
            settings,
            pose,
            groups: Vec::new(),
            last_loop: None,
            loop_edges: Vec::new(),
        }
    }

    /// Loop edges accepted so far.
    pub fn loop_edges(&self) -> &[(KeyFrameId, KeyFrameId)] {
        &self.loop_edges
    }

    /// Detection step: candidates whose groups are consistent enough.
    fn detect(
        &mut self,
        map: &Map,
        database: &KeyFrameDatabase,
        current: KeyFrameId,
    ) -> Vec<KeyFrameId> {
        let Some(kf) = map.keyframe(current) else {
            return Vec::new();
        };
        if map.keyframe_count() < self.settings.min_keyframes
            || self
                .last_loop
                .is_some_and(|l| current.0 < l.0 + self.settings.keyframes_between_loops)
        {
            return Vec::new();
        }
        let Some(entry) = database.entry(current) else {
            return Vec::new();
        };
        let min_score = kf
            .ordered_connections
            .iter()
            .filter_map(|(k, _)| database.entry(*k))
            .map(|e| entry.bow.score(&e.bow))
            .fold(f64::INFINITY, f64::min);
        let min_score = if min_score.is_finite() {
            min_score
        } else {
            0.0
        };
        let candidates = database.loop_candidates(current, map, min_score);
        if candidates.is_empty() {
            self.groups.clear();
            return Vec::new();
        }
        let mut accepted = Vec::new();
        let mut new_groups: Vec<(BTreeSet<KeyFrameId>, usize)> = Vec::new();
        let mut previous_used = vec![false; self.groups.len()];
        for candidate in &candidates {
            if candidate.keyframe.0.abs_diff(current.0) < self.settings.min_keyframe_gap {
                continue;
            }
            let Some(ckf) = map.keyframe(candidate.keyframe) else {
                continue;
            };
            let mut group: BTreeSet<KeyFrameId> = ckf.connections.keys().copied().collect();
            group.insert(candidate.keyframe);
            let mut consistent_any = false;
            let mut enough = false;
            for (g, (previous, consistency)) in self.groups.iter().enumerate() {
                if group.intersection(previous).next().is_none() {
                    continue;
                }
                consistent_any = true;
                let c = consistency + 1;
                if !previous_used[g] {
                    new_groups.push((group.clone(), c));
                    previous_used[g] = true;
                }
                if c >= self.settings.consistency && !enough {
                    accepted.push(candidate.keyframe);
                    enough = true;
                }
            }
            if !consistent_any {
                new_groups.push((group, 0));
            }
        }
        self.groups = new_groups;
        accepted
    }

    /// Verification step for one candidate.
    fn verify(
        &self,
        map: &Map,
        database: &KeyFrameDatabase,
        current: KeyFrameId,
        candidate: KeyFrameId,
    ) -> Option<VerifiedLoop> {
        let kf = map.keyframe(current)?;
        let ckf = map.keyframe(candidate)?;
        let (Some(entry), Some(centry)) = (database.entry(current), database.entry(candidate))
        else {
            return None;
        };
        let mut frame = frame_of_keyframe(kf);
        let matches = search_by_bow(ckf, &centry.features, &frame, &entry.features, map, 0.75);
        if matches.len() < self.settings.min_bow_matches {
            return None;
        }
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.settings.ransac.seed ^ current.0.wrapping_mul(31));
        let ransac = RelocalisationSettings {
            min_ransac_inliers: self.settings.min_inliers,
            ..self.settings.ransac
        };
        let (pose, inliers) = ransac_rigid(&frame, &matches, &ransac, &mut rng)?;
        for ((f, p), inlier) in matches.iter().zip(&inliers) {
            if *inlier {
                frame.map_points[*f] = Some(*p);
            }
        }
        frame.camera_from_world = Some(pose);
        if optimise_and_discard(&mut frame, &self.pose) < self.settings.min_inliers {
            return None;
        }
        // The loop group's points by projection.
        let pose = frame.camera_from_world?;
        let centre = pose.inverse() * Point3::origin();
        let found: BTreeSet<MapPointId> = frame.map_points.iter().flatten().map(|m| m.id).collect();
        let mut group: Vec<KeyFrameId> = vec![candidate];
        group.extend(ckf.best_covisibles(10));
        let mut points: BTreeSet<MapPointId> = BTreeSet::new();
        for k in &group {
            if let Some(g) = map.keyframe(*k) {
                points.extend(g.map_points.iter().flatten().copied());
            }
        }
        let mut projections = Vec::new();
        for id in points.difference(&found) {
            let Some(p) = map.map_point(*id) else {
                continue;
            };
            if let Some(proj) = project_in_frustum(p, &pose, &centre, &frame.calibration, 0.5) {
                projections.push((MapPointView::from(p), proj));
            }
        }
        let search = ProjectionSearch {
            threshold: 10.0 / 2.5,
            ratio: 0.8,
            max_distance: crate::matching::TH_LOW,
            check_orientation: false,
            levels_below: 1,
            levels_above: 1,
        };
        search_by_projection(&mut frame, &projections, None, &search);
        let good = optimise_and_discard(&mut frame, &self.pose);
        if good < self.settings.min_total_matches {
            return None;
        }
        // Drift plausibility: odometry cannot have drifted more than a fraction of the path
        // between the two keyframes (ids count keyframes in creation order).
        let corrected = frame.camera_from_world?;
        let (low, high) = (candidate.min(current), candidate.max(current));
        let centres: Vec<Point3<f64>> = map
            .keyframes()
            .filter(|k| k.id >= low && k.id <= high)
            .map(|k| k.camera_centre())
            .collect();
        let path: f64 = centres.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let change = kf.camera_from_world.inverse() * corrected;
        let translation = (kf.camera_centre() - corrected.inverse() * Point3::origin()).norm();
        let rotation = change.rotation.angle().to_degrees();
        let s = &self.settings;
        if translation > s.max_correction_base + s.max_correction_ratio * path
            || rotation > s.max_rotation_base_deg + s.max_rotation_per_metre * path
        {
            tracing::debug!(
                "loop {current} <-> {candidate} rejected: correction {translation:.3} m \
                 {rotation:.2} deg over a {path:.2} m path"
            );
            return None;
        }
        let matches = frame
            .map_points
            .iter()
            .enumerate()
            .filter_map(|(i, m)| m.map(|m| (i, m.id)))
            .collect();
        Some(VerifiedLoop {
            candidate,
            camera_from_world: frame.camera_from_world?,
            matches,
        })
    }

    /// Looks for a loop at keyframe `current` (already processed by local mapping and in the
    /// database) and closes it. The map must not be modified by anyone else meanwhile (stop or
    /// drain local mapping first).
    pub fn process_keyframe(
        &mut self,
        map: &mut Map,
        database: &KeyFrameDatabase,
        current: KeyFrameId,
    ) -> Option<LoopClosure> {
        let candidates = self.detect(map, database, current);
        let verified = candidates
            .into_iter()
            .find_map(|c| self.verify(map, database, current, c))?;
        let closure = self.correct(map, current, verified);
        self.last_loop = Some(current);
        self.groups.clear();
        Some(closure)
    }

    /// Correction step (module docs).
    fn correct(
        &mut self,
        map: &mut Map,
        current: KeyFrameId,
        verified: VerifiedLoop,
    ) -> LoopClosure {
        let before: BTreeMap<KeyFrameId, Isometry3<f64>> = map
            .keyframes()
            .map(|k| (k.id, k.camera_from_world))
            .collect();
        let current_before = before[&current];
        let mut connected: Vec<KeyFrameId> = map
            .keyframe(current)
            .map(|k| k.connections.keys().copied().collect())
            .unwrap_or_default();
        connected.push(current);
        // 1. Rigid correction of the connected keyframes and their points.
        let world_from_current_before = current_before.inverse();
        let mut corrected: BTreeMap<KeyFrameId, Isometry3<f64>> = BTreeMap::new();
        for k in &connected {
            let old = before[k];
            corrected.insert(
                *k,
                renormalized(&(old * world_from_current_before * verified.camera_from_world)),
            );
        }
        let mut moved: BTreeSet<MapPointId> = BTreeSet::new();
        for k in &connected {
            let (old, new) = (before[k], corrected[k]);
            let points: Vec<MapPointId> = map
                .keyframe(*k)
                .map(|kf| kf.map_points.iter().flatten().copied().collect())
                .unwrap_or_default();
            for id in points {
                if moved.insert(id) {
                    if let Some(p) = map.map_point_mut(id) {
                        p.position = new.inverse() * (old * p.position);
                    }
                }
            }
        }
        for (k, pose) in &corrected {
            if let Some(kf) = map.keyframe_mut(*k) {
                kf.camera_from_world = *pose;
            }
        }
        // 2. Loop fusion: K's matches become observations of the loop points.
        let mut fused = 0;
        for (index, loop_point) in &verified.matches {
            let Some(target) = map.resolve_map_point(*loop_point) else {
                continue;
            };
            let existing = map
                .keyframe(current)
                .and_then(|k| k.map_points.get(*index).copied().flatten());
            match existing {
                Some(old) if old != target => {
                    if map.replace_map_point(old, target) {
                        fused += 1;
                    }
                }
                Some(_) => {}
                None => {
                    if map.add_observation(target, current, *index) {
                        fused += 1;
                    }
                }
            }
        }
        // 3. New connections; those across the loop are loop edges.
        let connected_set: BTreeSet<KeyFrameId> = connected.iter().copied().collect();
        let mut previous_neighbours: BTreeMap<KeyFrameId, BTreeSet<KeyFrameId>> = BTreeMap::new();
        for k in &connected {
            if let Some(kf) = map.keyframe(*k) {
                previous_neighbours.insert(*k, kf.connections.keys().copied().collect());
            }
        }
        for k in &connected {
            map.update_connections(*k);
        }
        let mut new_edges = Vec::new();
        for k in &connected {
            let Some(kf) = map.keyframe(*k) else { continue };
            for other in kf.connections.keys() {
                if connected_set.contains(other)
                    || previous_neighbours
                        .get(k)
                        .is_some_and(|p| p.contains(other))
                {
                    continue;
                }
                new_edges.push((*k, *other));
            }
        }
        if !new_edges
            .iter()
            .any(|(a, b)| *a == current && *b == verified.candidate)
        {
            new_edges.push((current, verified.candidate));
        }
        // 4. Essential graph.
        let ids: Vec<KeyFrameId> = map.keyframes().map(|k| k.id).collect();
        let index: BTreeMap<KeyFrameId, usize> =
            ids.iter().enumerate().map(|(i, k)| (*k, i)).collect();
        let uncorrected = |k: &KeyFrameId| before.get(k).copied();
        let mut poses: Vec<Isometry3<f64>> = ids
            .iter()
            .map(|k| {
                map.keyframe(*k)
                    .map_or_else(Isometry3::identity, |kf| kf.camera_from_world)
            })
            .collect();
        let pre_graph = poses.clone();
        let mut edges = Vec::new();
        let mut seen: BTreeSet<(usize, usize)> = BTreeSet::new();
        let mut add =
            |a: KeyFrameId, b: KeyFrameId, measured: Isometry3<f64>, edges: &mut Vec<PoseEdge>| {
                let (Some(&i), Some(&j)) = (index.get(&a), index.get(&b)) else {
                    return;
                };
                if i == j || !seen.insert((i.min(j), i.max(j))) {
                    return;
                }
                edges.push(PoseEdge {
                    i,
                    j,
                    i_from_j: measured,
                    weight: 1.0,
                });
            };
        for (a, b) in new_edges.iter().chain(self.loop_edges.iter()) {
            let (Some(&i), Some(&j)) = (index.get(a), index.get(b)) else {
                continue;
            };
            add(*a, *b, poses[i] * poses[j].inverse(), &mut edges);
        }
        for k in &ids {
            let Some(kf) = map.keyframe(*k) else { continue };
            let mut neighbours: Vec<KeyFrameId> = kf.parent.into_iter().collect();
            neighbours.extend(
                kf.ordered_connections
                    .iter()
                    .filter(|(_, w)| *w >= self.settings.essential_min_weight)
                    .map(|(o, _)| *o),
            );
            for other in neighbours {
                let (Some(ti), Some(tj)) = (uncorrected(k), uncorrected(&other)) else {
                    continue;
                };
                add(*k, other, ti * tj.inverse(), &mut edges);
            }
        }
        let mut fixed = vec![false; ids.len()];
        if let Some(&l) = index.get(&verified.candidate) {
            fixed[l] = true;
        }
        optimise_pose_graph(
            &mut poses,
            &fixed,
            &edges,
            self.settings.pose_graph_iterations,
        );
        for (k, pose) in ids.iter().zip(&poses) {
            if let Some(kf) = map.keyframe_mut(*k) {
                kf.camera_from_world = renormalized(pose);
            }
        }
        // 5. Every map point follows its reference keyframe.
        let point_ids: Vec<MapPointId> = map.map_points().map(|p| p.id).collect();
        for id in point_ids {
            let Some(p) = map.map_point(id) else { continue };
            let reference = std::iter::once(p.reference_keyframe)
                .chain(p.observations.keys().copied())
                .find_map(|k| index.get(&k).copied());
            let Some(r) = reference else { continue };
            let (old, new) = (pre_graph[r], poses[r]);
            if let Some(p) = map.map_point_mut(id) {
                p.position = new.inverse() * (old * p.position);
            }
            map.update_normal_and_depth(id);
        }
        self.loop_edges.extend(new_edges);
        let corrections = ids
            .iter()
            .filter_map(|k| {
                let after = map.keyframe(*k)?.camera_from_world;
                Some(KeyFrameCorrection {
                    keyframe: *k,
                    world_from_camera_before: before.get(k)?.inverse(),
                    world_from_camera_after: after.inverse(),
                })
            })
            .collect();
        LoopClosure {
            current,
            loop_keyframe: verified.candidate,
            current_camera_from_world: verified.camera_from_world,
            current_camera_from_world_before: current_before,
            matches: verified.matches.len(),
            fused_points: fused,
            corrections,
        }
    }
}
