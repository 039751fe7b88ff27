//! The keyframe database: bag-of-words vectors and direct indices of the map's keyframes with
//! an inverted index (word -> keyframes), queried for relocalisation and loop candidates.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use super::vocabulary::{BowVector, FeatureVector, Vocabulary};
use crate::data::{KeyFrameId, Map};
use crate::feature::Descriptor;

/// What the database keeps per keyframe.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaceEntry {
    /// Bag-of-words vector.
    pub bow: BowVector,
    /// Direct index (features by vocabulary node) for guided matching.
    pub features: FeatureVector,
}

/// Inverted-index keyframe database (see the module docs).
#[derive(Debug, Clone)]
pub struct KeyFrameDatabase {
    vocabulary: Arc<Vocabulary>,
    inverted: Vec<Vec<KeyFrameId>>,
    entries: BTreeMap<KeyFrameId, PlaceEntry>,
}

/// A scored candidate keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaceCandidate {
    /// The keyframe.
    pub keyframe: KeyFrameId,
    /// Its own L1 score against the query.
    pub score: f64,
    /// The score accumulated over its covisibility group (the candidate is the group's best).
    pub group_score: f64,
}

impl KeyFrameDatabase {
    /// An empty database over `vocabulary`.
    pub fn new(vocabulary: Arc<Vocabulary>) -> Self {
        let words = vocabulary.word_count();
        Self {
            vocabulary,
            inverted: vec![Vec::new(); words],
            entries: BTreeMap::new(),
        }
    }

    /// The vocabulary.
    pub fn vocabulary(&self) -> &Arc<Vocabulary> {
        &self.vocabulary
    }

    /// Number of keyframes stored.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Adds (or replaces) a keyframe from its descriptors; returns its entry.
    pub fn add(&mut self, keyframe: KeyFrameId, descriptors: &[Descriptor]) -> &PlaceEntry {
        let (bow, features) = self.vocabulary.transform(descriptors);
        self.add_entry(keyframe, PlaceEntry { bow, features })
    }

    /// Adds (or replaces) a keyframe with an already computed entry.
    pub fn add_entry(&mut self, keyframe: KeyFrameId, entry: PlaceEntry) -> &PlaceEntry {
        self.erase(keyframe);
        for (word, _) in entry.bow.iter() {
            if let Some(list) = self.inverted.get_mut(*word as usize) {
                list.push(keyframe);
            }
        }
        self.entries.entry(keyframe).or_insert(entry)
    }

    /// Removes a keyframe. False when it was not stored.
    pub fn erase(&mut self, keyframe: KeyFrameId) -> bool {
        let Some(entry) = self.entries.remove(&keyframe) else {
            return false;
        };
        for (word, _) in entry.bow.iter() {
            if let Some(list) = self.inverted.get_mut(*word as usize) {
                list.retain(|k| *k != keyframe);
            }
        }
        true
    }

    /// Removes the keyframes that are no longer in `map` (culled). Returns how many.
    pub fn prune(&mut self, map: &Map) -> usize {
        let gone: Vec<KeyFrameId> = self
            .entries
            .keys()
            .filter(|k| map.keyframe(**k).is_none())
            .copied()
            .collect();
        for k in &gone {
            self.erase(*k);
        }
        gone.len()
    }

    /// The stored entry of a keyframe.
    pub fn entry(&self, keyframe: KeyFrameId) -> Option<&PlaceEntry> {
        self.entries.get(&keyframe)
    }

    /// Keyframes (live in `map`, not in `exclude`) sharing words with `query`, with the number
    /// of shared words.
    fn sharing_words(
        &self,
        query: &BowVector,
        map: &Map,
        exclude: &BTreeSet<KeyFrameId>,
    ) -> BTreeMap<KeyFrameId, usize> {
        let mut shared: BTreeMap<KeyFrameId, usize> = BTreeMap::new();
        for (word, _) in query.iter() {
            for k in self.inverted.get(*word as usize).into_iter().flatten() {
                if !exclude.contains(k) && map.keyframe(*k).is_some() {
                    *shared.entry(*k).or_default() += 1;
                }
            }
        }
        shared
    }

    /// Candidates as ORB-SLAM2 selects them: keyframes sharing more than 80% of the best
    /// shared-word count (and scoring at least `min_score`), each scored; every such keyframe's
    /// group (itself and its 10 best covisibles that are also scored) accumulates the scores,
    /// and the best keyframe of each group whose accumulated score exceeds 75% of the best
    /// group's is returned, best group first.
    fn candidates(
        &self,
        query: &BowVector,
        map: &Map,
        exclude: &BTreeSet<KeyFrameId>,
        min_score: f64,
    ) -> Vec<PlaceCandidate> {
        let shared = self.sharing_words(query, map, exclude);
        let Some(max_common) = shared.values().copied().max() else {
            return Vec::new();
        };
        let min_common = (0.8 * max_common as f64) as usize;
        let mut scores: BTreeMap<KeyFrameId, f64> = BTreeMap::new();
        for (k, &common) in &shared {
            if common <= min_common {
                continue;
            }
            let Some(entry) = self.entries.get(k) else {
                continue;
            };
            let s = query.score(&entry.bow);
            if s >= min_score {
                scores.insert(*k, s);
            }
        }
        let mut groups: Vec<PlaceCandidate> = Vec::new();
        for (k, &s) in &scores {
            let Some(kf) = map.keyframe(*k) else {
                continue;
            };
            let mut best = (s, *k);
            let mut accumulated = s;
            for n in kf.best_covisibles(10) {
                if let Some(&ns) = scores.get(&n) {
                    accumulated += ns;
                    if ns > best.0 {
                        best = (ns, n);
                    }
                }
            }
            groups.push(PlaceCandidate {
                keyframe: best.1,
                score: best.0,
                group_score: accumulated,
            });
        }
        let best_group = groups.iter().map(|g| g.group_score).fold(0.0, f64::max);
        let threshold = 0.75 * best_group;
        groups.retain(|g| g.group_score > threshold);
        groups.sort_by(|a, b| {
            b.group_score
                .total_cmp(&a.group_score)
                .then(a.keyframe.cmp(&b.keyframe))
        });
        let mut seen = BTreeSet::new();
        groups.retain(|g| seen.insert(g.keyframe));
        groups
    }

    /// Relocalisation candidates for a frame's bag of words (ORB-SLAM2's
    /// `DetectRelocalizationCandidates`).
    pub fn relocalisation_candidates(&self, query: &BowVector, map: &Map) -> Vec<PlaceCandidate> {
        self.candidates(query, map, &BTreeSet::new(), 0.0)
    }

    /// Loop candidates of a stored keyframe: as the relocalisation candidates, but excluding
    /// `keyframe`'s covisible keyframes (all connected ones) and itself, and only those scoring
    /// at least `min_score` (the lowest score against its covisibles).
    pub fn loop_candidates(
        &self,
        keyframe: KeyFrameId,
        map: &Map,
        min_score: f64,
    ) -> Vec<PlaceCandidate> {
        let Some(entry) = self.entries.get(&keyframe) else {
            return Vec::new();
        };
        let mut exclude: BTreeSet<KeyFrameId> = map
            .keyframe(keyframe)
            .map(|k| k.connections.keys().copied().collect())
            .unwrap_or_default();
        exclude.insert(keyframe);
        self.candidates(&entry.bow, map, &exclude, min_score)
    }
}
