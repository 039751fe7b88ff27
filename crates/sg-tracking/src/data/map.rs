//! The map database: keyframes, map points, the covisibility graph and the spanning tree.
//!
//! Ownership: the map is one value; threads share it as a [`SharedMap`]
//! (`Arc<parking_lot::RwLock<Map>>`) and hold the lock only for short reads (tracking copies
//! the local map out, then matches and optimises without the lock) and short writes (keyframe
//! insertion, statistics). A local-mapping thread can do the same: copy a BA problem out under a
//! read lock, optimise unlocked, write the result back under a write lock.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Vector3};
use parking_lot::RwLock;

use super::{KeyFrame, KeyFrameId, MapPoint, MapPointId};
use crate::feature::Descriptor;

/// A map shared between threads.
pub type SharedMap = Arc<RwLock<Map>>;

/// Minimum number of shared map points for a covisibility edge.
pub const COVISIBILITY_THRESHOLD: usize = 15;

/// Keyframes and map points, indexed by id (ordered maps, so iteration is deterministic).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Map {
    pub(crate) keyframes: BTreeMap<KeyFrameId, KeyFrame>,
    pub(crate) map_points: BTreeMap<MapPointId, MapPoint>,
    pub(crate) next_keyframe: u64,
    pub(crate) next_map_point: u64,
    /// First keyframe of each map segment (a new segment starts after re-initialisation).
    pub(crate) origins: Vec<KeyFrameId>,
    /// Points created recently, with the keyframe that created them (checked by
    /// [`cull_recent_points`](Map::cull_recent_points)).
    pub(crate) recent_points: Vec<(MapPointId, KeyFrameId)>,
    /// Erased keyframes: their spanning-tree parent at erasure and their pose relative to it
    /// (`T_c,parent`), so frame poses stored against them still resolve.
    pub(crate) erased_keyframes: BTreeMap<KeyFrameId, (KeyFrameId, Isometry3<f64>)>,
    /// Map points fused into another one: erased id -> surviving id.
    pub(crate) replaced_points: BTreeMap<MapPointId, MapPointId>,
}

impl Map {
    /// An empty map.
    pub fn new() -> Self {
        Self::default()
    }

    /// Wraps a map for sharing.
    pub fn into_shared(self) -> SharedMap {
        Arc::new(RwLock::new(self))
    }

    /// Number of keyframes.
    pub fn keyframe_count(&self) -> usize {
        self.keyframes.len()
    }

    /// Number of map points.
    pub fn map_point_count(&self) -> usize {
        self.map_points.len()
    }

    /// A keyframe by id.
    pub fn keyframe(&self, id: KeyFrameId) -> Option<&KeyFrame> {
        self.keyframes.get(&id)
    }

    /// A keyframe by id, mutable.
    pub fn keyframe_mut(&mut self, id: KeyFrameId) -> Option<&mut KeyFrame> {
        self.keyframes.get_mut(&id)
    }

    /// A map point by id.
    pub fn map_point(&self, id: MapPointId) -> Option<&MapPoint> {
        self.map_points.get(&id)
    }

    /// A map point by id, mutable.
    pub fn map_point_mut(&mut self, id: MapPointId) -> Option<&mut MapPoint> {
        self.map_points.get_mut(&id)
    }

    /// All keyframes in id order.
    pub fn keyframes(&self) -> impl Iterator<Item = &KeyFrame> {
        self.keyframes.values()
    }

    /// All map points in id order.
    pub fn map_points(&self) -> impl Iterator<Item = &MapPoint> {
        self.map_points.values()
    }

    /// First keyframe of each map segment.
    pub fn origins(&self) -> &[KeyFrameId] {
        &self.origins
    }

    /// The id the next inserted keyframe gets.
    pub fn next_keyframe_id(&self) -> KeyFrameId {
        KeyFrameId(self.next_keyframe)
    }

    /// Inserts a keyframe (its `id` must be [`next_keyframe_id`](Self::next_keyframe_id); it is
    /// overwritten with it). Observations of the map points the keyframe references are added,
    /// and each such point's descriptor, normal and distance range are refreshed. Returns the id.
    pub fn insert_keyframe(&mut self, mut keyframe: KeyFrame) -> KeyFrameId {
        let id = KeyFrameId(self.next_keyframe);
        self.next_keyframe += 1;
        keyframe.id = id;
        let links: Vec<(usize, MapPointId)> = keyframe
            .map_points
            .iter()
            .enumerate()
            .filter_map(|(i, m)| m.map(|m| (i, m)))
            .collect();
        if self.keyframes.is_empty() || keyframe.parent.is_none() && links.is_empty() {
            self.origins.push(id);
        }
        self.keyframes.insert(id, keyframe);
        for (index, point) in links {
            if !self.add_observation(point, id, index) {
                if let Some(kf) = self.keyframes.get_mut(&id) {
                    kf.map_points[index] = None;
                }
            }
        }
        id
    }

    /// Starts a new map segment at `keyframe` (used after re-initialisation).
    pub fn mark_origin(&mut self, keyframe: KeyFrameId) {
        if !self.origins.contains(&keyframe) {
            self.origins.push(keyframe);
        }
    }

    /// Creates a map point at `position` observed by keypoint `index` of `keyframe` and links it.
    /// `None` when the keyframe does not exist or the keypoint is out of range or taken.
    pub fn create_map_point(
        &mut self,
        position: Point3<f64>,
        keyframe: KeyFrameId,
        index: usize,
    ) -> Option<MapPointId> {
        let kf = self.keyframes.get(&keyframe)?;
        if index >= kf.keypoints.len() || kf.map_points[index].is_some() {
            return None;
        }
        let id = MapPointId(self.next_map_point);
        self.next_map_point += 1;
        let point = MapPoint {
            id,
            position,
            descriptor: kf.descriptors[index],
            normal: Vector3::z(),
            min_distance: 0.0,
            max_distance: 0.0,
            observations: BTreeMap::new(),
            reference_keyframe: keyframe,
            observation_weight: 0,
            visible: 1,
            found: 1,
        };
        self.map_points.insert(id, point);
        self.recent_points.push((id, keyframe));
        if let Some(kf) = self.keyframes.get_mut(&keyframe) {
            kf.map_points[index] = Some(id);
        }
        let weight = observation_weight(kf_depth_at(&self.keyframes, keyframe, index));
        if let Some(p) = self.map_points.get_mut(&id) {
            p.observations.insert(keyframe, index);
            p.observation_weight = weight;
        }
        self.update_normal_and_depth(id);
        Some(id)
    }

    /// Records that keypoint `index` of `keyframe` observes `point`, then refreshes the point's
    /// descriptor, normal and range. False (and nothing changes) when either does not exist or
    /// the keyframe already observes the point through another keypoint.
    pub fn add_observation(
        &mut self,
        point: MapPointId,
        keyframe: KeyFrameId,
        index: usize,
    ) -> bool {
        if !self.link_observation(point, keyframe, index) {
            return false;
        }
        self.refresh_map_point(point);
        true
    }

    /// Recomputes the covisibility edges of `keyframe` (and the reverse edges of its
    /// neighbours) from the map points it shares, and sets its spanning-tree parent to its best
    /// covisible keyframe when it has none yet.
    pub fn update_connections(&mut self, keyframe: KeyFrameId) {
        let Some(kf) = self.keyframes.get(&keyframe) else {
            return;
        };
        let mut counts: BTreeMap<KeyFrameId, usize> = BTreeMap::new();
        for id in kf.map_points.iter().flatten() {
            if let Some(p) = self.map_points.get(id) {
                for other in p.observations.keys() {
                    if *other != keyframe {
                        *counts.entry(*other).or_default() += 1;
                    }
                }
            }
        }
        if counts.is_empty() {
            return;
        }
        let mut connections: BTreeMap<KeyFrameId, usize> = counts
            .iter()
            .filter(|(_, &w)| w >= COVISIBILITY_THRESHOLD)
            .map(|(k, w)| (*k, *w))
            .collect();
        if connections.is_empty() {
            if let Some((k, w)) = counts
                .iter()
                .max_by_key(|(k, w)| (**w, std::cmp::Reverse(**k)))
            {
                connections.insert(*k, *w);
            }
        }
        for (other, weight) in &connections {
            if let Some(o) = self.keyframes.get_mut(other) {
                o.connections.insert(keyframe, *weight);
                o.ordered_connections = sorted_connections(&o.connections);
            }
        }
        let ordered = sorted_connections(&connections);
        let best = ordered.first().map(|(k, _)| *k);
        let is_origin = self.origins.contains(&keyframe);
        let mut new_parent = None;
        if let Some(kf) = self.keyframes.get_mut(&keyframe) {
            kf.connections = connections;
            kf.ordered_connections = ordered;
            if kf.parent.is_none() && !is_origin {
                kf.parent = best;
                new_parent = best;
            }
        }
        if let Some(parent) = new_parent {
            if let Some(p) = self.keyframes.get_mut(&parent) {
                p.children.insert(keyframe);
            }
        }
    }

    /// The local keyframes of a set of observed map points, as ORB-SLAM2's local-map tracking
    /// builds them: every keyframe observing one of `points` (weighted by how many), then for
    /// each of those (while fewer than `max_keyframes`) its 10 best covisibles, its children
    /// and its parent. Returns the keyframes (first-level ones first, by decreasing count) and
    /// the keyframe sharing the most points (the new reference keyframe).
    pub fn local_keyframes(
        &self,
        points: impl IntoIterator<Item = MapPointId>,
        max_keyframes: usize,
    ) -> (Vec<KeyFrameId>, Option<KeyFrameId>) {
        let mut counts: BTreeMap<KeyFrameId, usize> = BTreeMap::new();
        for id in points {
            if let Some(p) = self.map_points.get(&id) {
                for kf in p.observations.keys() {
                    *counts.entry(*kf).or_default() += 1;
                }
            }
        }
        let mut first: Vec<(KeyFrameId, usize)> = counts.into_iter().collect();
        first.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let reference = first.first().map(|(k, _)| *k);
        let mut selected: Vec<KeyFrameId> = Vec::new();
        let mut seen: BTreeSet<KeyFrameId> = BTreeSet::new();
        for (k, _) in &first {
            if selected.len() >= max_keyframes {
                break;
            }
            if seen.insert(*k) {
                selected.push(*k);
            }
        }
        let first_level = selected.clone();
        for k in first_level {
            if selected.len() >= max_keyframes {
                break;
            }
            let Some(kf) = self.keyframes.get(&k) else {
                continue;
            };
            let neighbours = kf
                .best_covisibles(10)
                .chain(kf.children.iter().copied())
                .chain(kf.parent);
            for n in neighbours {
                if selected.len() >= max_keyframes {
                    break;
                }
                if self.keyframes.contains_key(&n) && seen.insert(n) {
                    selected.push(n);
                }
            }
        }
        (selected, reference)
    }

    /// Sets a map point's descriptor to the observation descriptor with the least median
    /// Hamming distance to the others (ORB-SLAM2's distinctive descriptor).
    pub fn compute_distinctive_descriptor(&mut self, point: MapPointId) {
        let Some(p) = self.map_points.get(&point) else {
            return;
        };
        let descriptors: Vec<Descriptor> = p
            .observations
            .iter()
            .filter_map(|(kf, &i)| self.keyframes.get(kf).and_then(|k| k.descriptors.get(i)))
            .copied()
            .collect();
        if descriptors.is_empty() {
            return;
        }
        let n = descriptors.len();
        let mut distances = vec![0u32; n * n];
        for i in 0..n {
            for j in i + 1..n {
                let d = descriptors[i].distance(&descriptors[j]);
                distances[i * n + j] = d;
                distances[j * n + i] = d;
            }
        }
        let mut best = (u32::MAX, 0usize);
        for i in 0..n {
            let row = &mut distances[i * n..(i + 1) * n];
            let (_, median, _) = row.select_nth_unstable((n - 1) / 2);
            if *median < best.0 {
                best = (*median, i);
            }
        }
        if let Some(p) = self.map_points.get_mut(&point) {
            p.descriptor = descriptors[best.1];
        }
    }

    /// Recomputes a map point's mean viewing direction and its scale-invariance distance range
    /// from its reference keyframe: `max = |P - O_ref| · s^octave`, `min = max / s^(L-1)`.
    pub fn update_normal_and_depth(&mut self, point: MapPointId) {
        let Some(p) = self.map_points.get(&point) else {
            return;
        };
        let mut normal = Vector3::zeros();
        let mut n = 0usize;
        for kf in p.observations.keys() {
            if let Some(k) = self.keyframes.get(kf) {
                let ray = p.position - k.camera_centre();
                let len = ray.norm();
                if len > 0.0 {
                    normal += ray / len;
                    n += 1;
                }
            }
        }
        let reference = p
            .observations
            .get(&p.reference_keyframe)
            .map(|&i| (p.reference_keyframe, i))
            .or_else(|| p.observations.iter().next().map(|(k, i)| (*k, *i)));
        let Some((ref_kf, ref_index)) = reference else {
            return;
        };
        let Some(k) = self.keyframes.get(&ref_kf) else {
            return;
        };
        let pyramid = &k.calibration.pyramid;
        let distance = (p.position - k.camera_centre()).norm();
        let octave = k.keypoints.get(ref_index).map_or(0, |kp| kp.octave);
        let level_scale = pyramid.scale_factors.get(octave).copied().unwrap_or(1.0);
        let top_scale = pyramid.scale_factors.last().copied().unwrap_or(1.0);
        let max_distance = distance * level_scale;
        let min_distance = max_distance / top_scale;
        if let Some(p) = self.map_points.get_mut(&point) {
            if n > 0 && normal.norm() > 0.0 {
                p.normal = normal.normalize();
            }
            p.max_distance = max_distance;
            p.min_distance = min_distance;
        }
    }

    /// Removes a map point and its observations from every keyframe. False when absent.
    pub fn erase_map_point(&mut self, point: MapPointId) -> bool {
        let Some(p) = self.map_points.remove(&point) else {
            return false;
        };
        for (kf, index) in p.observations {
            if let Some(k) = self.keyframes.get_mut(&kf) {
                if k.map_points.get(index).copied().flatten() == Some(point) {
                    k.map_points[index] = None;
                }
            }
        }
        true
    }

    /// ORB-SLAM2's culling of recently created map points, run when keyframe `current` is
    /// added: a recent point is erased when it was found in fewer than 25% of the frames that
    /// should have seen it, or when two or more keyframes have passed since its creation and its
    /// [observation weight](MapPoint::observation_weight) is still at most `min_weight` (3 for
    /// RGB-D); after three keyframes a point is no longer recent. Keyframe ids count keyframes,
    /// so "keyframes passed" is the id difference. Returns the number of erased points.
    pub fn cull_recent_points(&mut self, current: KeyFrameId, min_weight: usize) -> usize {
        let recent = std::mem::take(&mut self.recent_points);
        let mut erased = 0;
        for (id, created) in recent {
            let Some(p) = self.map_points.get(&id) else {
                continue;
            };
            let age = current.0.saturating_sub(created.0);
            if p.found_ratio() < 0.25 || (age >= 2 && p.observation_weight() <= min_weight) {
                self.erase_map_point(id);
                erased += 1;
            } else if age < 3 {
                self.recent_points.push((id, created));
            }
        }
        erased
    }

    /// Adds visibility/found statistics to map points (tracking reports them per frame).
    pub fn add_statistics(&mut self, visible: &[MapPointId], found: &[MapPointId]) {
        for id in visible {
            if let Some(p) = self.map_points.get_mut(id) {
                p.visible += 1;
            }
        }
        for id in found {
            if let Some(p) = self.map_points.get_mut(id) {
                p.found += 1;
            }
        }
    }
}

impl Map {
    /// Removes the observation of `point` by `keyframe` (the keyframe's slot is cleared). A
    /// point left with an [observation weight](MapPoint::observation_weight) of at most 2 (one
    /// keyframe with depth, or two without) is erased, as ORB-SLAM2 does. Returns true when
    /// the point was erased.
    pub fn erase_observation(&mut self, point: MapPointId, keyframe: KeyFrameId) -> bool {
        let Some(p) = self.map_points.get_mut(&point) else {
            return false;
        };
        let Some(index) = p.observations.remove(&keyframe) else {
            return false;
        };
        let kf_depth = kf_depth_at(&self.keyframes, keyframe, index);
        p.observation_weight = p
            .observation_weight
            .saturating_sub(observation_weight(kf_depth));
        if p.reference_keyframe == keyframe {
            if let Some(first) = p.observations.keys().next() {
                p.reference_keyframe = *first;
            }
        }
        let weight = p.observation_weight;
        if let Some(k) = self.keyframes.get_mut(&keyframe) {
            if k.map_points.get(index).copied().flatten() == Some(point) {
                k.map_points[index] = None;
            }
        }
        if weight <= 2 {
            self.erase_map_point(point);
            true
        } else {
            self.compute_distinctive_descriptor(point);
            self.update_normal_and_depth(point);
            false
        }
    }

    /// Fuses `old` into `new` (duplicates of one landmark): every keyframe observing `old`
    /// observes `new` instead (unless it already observes `new`, then its slot is cleared),
    /// the visibility counters are added, `old` is erased and the replacement recorded
    /// ([`resolve_map_point`](Self::resolve_map_point)). False when either is missing or they
    /// are the same.
    pub fn replace_map_point(&mut self, old: MapPointId, new: MapPointId) -> bool {
        if !self.replace_map_point_deferred(old, new) {
            return false;
        }
        self.refresh_map_point(new);
        true
    }

    /// [`replace_map_point`](Self::replace_map_point) without refreshing the surviving point's
    /// descriptor, normal and range (call [`refresh_map_point`](Self::refresh_map_point) once
    /// after a batch).
    pub fn replace_map_point_deferred(&mut self, old: MapPointId, new: MapPointId) -> bool {
        if old == new || !self.map_points.contains_key(&new) {
            return false;
        }
        let Some(old_point) = self.map_points.remove(&old) else {
            return false;
        };
        for (kf, index) in &old_point.observations {
            let already = self
                .map_points
                .get(&new)
                .is_some_and(|p| p.observations.contains_key(kf));
            if already {
                if let Some(k) = self.keyframes.get_mut(kf) {
                    if k.map_points.get(*index).copied().flatten() == Some(old) {
                        k.map_points[*index] = None;
                    }
                }
            } else {
                if let Some(k) = self.keyframes.get_mut(kf) {
                    if let Some(slot) = k.map_points.get_mut(*index) {
                        *slot = None;
                    }
                }
                self.link_observation(new, *kf, *index);
            }
        }
        if let Some(p) = self.map_points.get_mut(&new) {
            p.visible += old_point.visible;
            p.found += old_point.found;
        }
        self.replaced_points.insert(old, new);
        true
    }

    /// Recomputes a point's distinctive descriptor, normal and distance range.
    pub fn refresh_map_point(&mut self, point: MapPointId) {
        self.compute_distinctive_descriptor(point);
        self.update_normal_and_depth(point);
    }

    /// [`add_observation`](Self::add_observation) without refreshing the point's descriptor,
    /// normal and range (call [`refresh_map_point`](Self::refresh_map_point) after a batch).
    /// Same checks and result.
    pub fn link_observation(
        &mut self,
        point: MapPointId,
        keyframe: KeyFrameId,
        index: usize,
    ) -> bool {
        let Some(kf) = self.keyframes.get_mut(&keyframe) else {
            return false;
        };
        if index >= kf.map_points.len() {
            return false;
        }
        let Some(p) = self.map_points.get_mut(&point) else {
            return false;
        };
        if p.observations.get(&keyframe).is_some_and(|&i| i != index) {
            return false;
        }
        if p.observations.insert(keyframe, index).is_none() {
            p.observation_weight += observation_weight(kf.right_u[index] >= 0.0);
        }
        kf.map_points[index] = Some(point);
        true
    }

    /// The live point standing for `id`: `id` itself, or the point it was fused into
    /// (following chains). `None` when it was erased without replacement.
    pub fn resolve_map_point(&self, id: MapPointId) -> Option<MapPointId> {
        let mut current = id;
        for _ in 0..64 {
            if self.map_points.contains_key(&current) {
                return Some(current);
            }
            current = *self.replaced_points.get(&current)?;
        }
        None
    }

    /// Erases a keyframe (never a segment origin): its observations are removed (points left
    /// with too little support are erased, see [`erase_observation`](Self::erase_observation)),
    /// its covisibility edges are dropped, its children are re-attached in the spanning tree
    /// (each to the candidate — the erased keyframe's parent or an already re-attached
    /// sibling — it shares most points with, else to the parent), and its pose relative to its
    /// parent is kept so [`camera_from_world_resolved`](Self::camera_from_world_resolved)
    /// still answers for it. Returns false when absent, an origin, or without parent.
    pub fn erase_keyframe(&mut self, id: KeyFrameId) -> bool {
        if self.origins.contains(&id) {
            return false;
        }
        let Some(kf) = self.keyframes.get(&id) else {
            return false;
        };
        let Some(parent) = kf.parent else {
            return false;
        };
        let Some(parent_pose) = self.keyframes.get(&parent).map(|p| p.world_from_camera()) else {
            return false;
        };
        let camera_from_parent = kf.camera_from_world * parent_pose;
        let connections: Vec<KeyFrameId> = kf.connections.keys().copied().collect();
        let points: Vec<MapPointId> = kf.map_points.iter().flatten().copied().collect();
        let mut children: BTreeSet<KeyFrameId> = kf.children.clone();
        for other in connections {
            if let Some(o) = self.keyframes.get_mut(&other) {
                if o.connections.remove(&id).is_some() {
                    o.ordered_connections = sorted_connections(&o.connections);
                }
            }
        }
        for point in points {
            self.erase_observation(point, id);
        }
        // Spanning-tree repair.
        let mut candidates: BTreeSet<KeyFrameId> = BTreeSet::from([parent]);
        while !children.is_empty() {
            let mut best: Option<(usize, KeyFrameId, KeyFrameId)> = None;
            for child in &children {
                let Some(c) = self.keyframes.get(child) else {
                    continue;
                };
                for (other, weight) in &c.ordered_connections {
                    if candidates.contains(other) && best.is_none_or(|(w, _, _)| *weight > w) {
                        best = Some((*weight, *child, *other));
                    }
                }
            }
            let Some((_, child, new_parent)) = best else {
                break;
            };
            self.set_parent(child, new_parent);
            candidates.insert(child);
            children.remove(&child);
        }
        for child in children {
            self.set_parent(child, parent);
        }
        if let Some(p) = self.keyframes.get_mut(&parent) {
            p.children.remove(&id);
        }
        self.keyframes.remove(&id);
        self.erased_keyframes
            .insert(id, (parent, camera_from_parent));
        true
    }

    fn set_parent(&mut self, child: KeyFrameId, parent: KeyFrameId) {
        if let Some(c) = self.keyframes.get_mut(&child) {
            c.parent = Some(parent);
        }
        if let Some(p) = self.keyframes.get_mut(&parent) {
            p.children.insert(child);
        }
    }

    /// `T_cw` of a keyframe, also for an erased one (through the spanning-tree parent it had
    /// when erased, following chains of erased parents). `None` for an unknown id.
    pub fn camera_from_world_resolved(&self, id: KeyFrameId) -> Option<Isometry3<f64>> {
        let mut relative = Isometry3::identity();
        let mut current = id;
        for _ in 0..100_000 {
            if let Some(kf) = self.keyframes.get(&current) {
                return Some(relative * kf.camera_from_world);
            }
            let (parent, camera_from_parent) = self.erased_keyframes.get(&current)?;
            relative *= camera_from_parent;
            current = *parent;
        }
        None
    }

    /// The live keyframe standing for `id`: itself, or the nearest live spanning-tree ancestor
    /// it had when erased.
    pub fn resolve_keyframe(&self, id: KeyFrameId) -> Option<KeyFrameId> {
        let mut current = id;
        for _ in 0..100_000 {
            if self.keyframes.contains_key(&current) {
                return Some(current);
            }
            current = self.erased_keyframes.get(&current)?.0;
        }
        None
    }

    /// Number of keyframes erased so far.
    pub fn erased_keyframe_count(&self) -> usize {
        self.erased_keyframes.len()
    }

    /// True when `id` starts a map segment.
    pub fn is_origin(&self, id: KeyFrameId) -> bool {
        self.origins.contains(&id)
    }
}

fn observation_weight(has_depth: bool) -> usize {
    if has_depth {
        2
    } else {
        1
    }
}

fn kf_depth_at(
    keyframes: &BTreeMap<KeyFrameId, KeyFrame>,
    keyframe: KeyFrameId,
    index: usize,
) -> bool {
    keyframes
        .get(&keyframe)
        .and_then(|k| k.right_u.get(index))
        .is_some_and(|&ur| ur >= 0.0)
}

fn sorted_connections(connections: &BTreeMap<KeyFrameId, usize>) -> Vec<(KeyFrameId, usize)> {
    let mut v: Vec<(KeyFrameId, usize)> = connections.iter().map(|(k, w)| (*k, *w)).collect();
    v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    v
}
