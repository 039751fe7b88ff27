//! A vocabulary tree of binary words (DBoW2-style, Gálvez-López and Tardós 2012), trained by
//! hierarchical k-means++ in Hamming space, with tf-idf bag-of-words vectors, the L1 score and
//! a direct index (features grouped by their node at a chosen tree level) for guided matching.
//!
//! Tree: the root has up to `k` children, each of those up to `k`, down to `levels` levels; a
//! cluster with at most `k` descriptors gets one child per descriptor and stops growing, so
//! leaves may sit above the last level. The leaves are the *words*. A cluster centre is the
//! bitwise majority of its descriptors (ties give 0).
//!
//! Word weight: `idf_i = ln(N / n_i)` with `N` training images and `n_i` the images in which
//! word `i` occurs. A bag-of-words vector holds `tf_i · idf_i` (`tf_i` = share of the image's
//! features quantised to word `i`) for words of positive weight, L1-normalised. The score of
//! two vectors is `s(v, w) = 1 - ½ |v - w|₁ = Σ_i min(v_i, w_i)` (for L1-normalised positive
//! vectors), in `[0, 1]`.
//!
//! File format (`.sgvoc`, little endian): magic `SGVOC`, format version `u8` (1), `k: u32`,
//! `levels: u32`, `direct_level: u32`, `training_images: u32`, `node_count: u32`, then per node
//! in index order (root first, children of a node contiguous): `first_child: u32`,
//! `child_count: u32`, `weight: f32`, `descriptor: [u8; 32]`. A node without children is a
//! word; words are numbered in node order. Loading checks every count and index.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, TrackingError};
use crate::feature::Descriptor;

/// Index of a word (a leaf of the tree).
pub type WordId = u32;
/// Index of a node of the tree (the root is 0).
pub type NodeId = u32;

const MAGIC: &[u8; 5] = b"SGVOC";
const FORMAT_VERSION: u8 = 1;
const NODE_BYTES: usize = 4 + 4 + 4 + 32;

/// Training parameters of a [`Vocabulary`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VocabularyParams {
    /// Branching factor (10).
    pub k: usize,
    /// Depth of the tree (4: up to 10⁴ words).
    pub levels: usize,
    /// Tree level (1 = the root's children) whose nodes group features in the direct index (2).
    pub direct_level: usize,
    /// Maximum k-means iterations per node (20).
    pub max_iterations: usize,
    /// Seed of the k-means++ initialisation.
    pub seed: u64,
}

impl Default for VocabularyParams {
    fn default() -> Self {
        Self {
            k: 10,
            levels: 4,
            direct_level: 2,
            max_iterations: 20,
            seed: 0x5c5a_0b0e,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Node {
    descriptor: Descriptor,
    first_child: u32,
    child_count: u32,
    /// idf weight (words only; 0 for inner nodes).
    weight: f32,
}

/// A bag-of-words vector: `(word, value)` sorted by word, values L1-normalised.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BowVector(pub Vec<(WordId, f64)>);

impl BowVector {
    /// Number of distinct words.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// True for the vector of an image without (weighted) features.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The words with their values.
    pub fn iter(&self) -> impl Iterator<Item = &(WordId, f64)> {
        self.0.iter()
    }

    /// The L1 score `Σ min(v_i, w_i)` in `[0, 1]` (1 for equal vectors, 0 without common word).
    pub fn score(&self, other: &BowVector) -> f64 {
        let (mut i, mut j) = (0, 0);
        let (a, b) = (&self.0, &other.0);
        let mut s = 0.0;
        while i < a.len() && j < b.len() {
            match a[i].0.cmp(&b[j].0) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    s += a[i].1.min(b[j].1);
                    i += 1;
                    j += 1;
                }
            }
        }
        s
    }
}

/// The direct index: for each node of the vocabulary's direct level (or a shallower leaf) met
/// by an image's features, the feature indices, ascending. Sorted by node.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FeatureVector(pub Vec<(NodeId, Vec<usize>)>);

impl FeatureVector {
    /// Node groups, sorted by node.
    pub fn groups(&self) -> &[(NodeId, Vec<usize>)] {
        &self.0
    }
}

/// A trained vocabulary tree (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Vocabulary {
    k: usize,
    levels: usize,
    direct_level: usize,
    training_images: usize,
    nodes: Vec<Node>,
    /// Word id of each node (`u32::MAX` for inner nodes).
    word_of_node: Vec<u32>,
    /// Node of each word.
    node_of_word: Vec<u32>,
    word_count: usize,
}

impl Vocabulary {
    /// Trains a vocabulary on the descriptors of `images` (one list per training image).
    ///
    /// # Errors
    /// [`TrackingError::InvalidParameter`] for `k < 2`, `levels == 0`, a direct level outside
    /// `1..=levels`, or no descriptors at all.
    pub fn train(images: &[Vec<Descriptor>], params: &VocabularyParams) -> Result<Self> {
        if params.k < 2 {
            return Err(invalid("k", format!("{} (needs at least 2)", params.k)));
        }
        if params.levels == 0 || params.levels > 8 {
            return Err(invalid(
                "levels",
                format!("{} (needs 1..=8)", params.levels),
            ));
        }
        if params.direct_level == 0 || params.direct_level > params.levels {
            return Err(invalid(
                "direct_level",
                format!("{} (needs 1..={})", params.direct_level, params.levels),
            ));
        }
        let all: Vec<Descriptor> = images.iter().flatten().copied().collect();
        if all.is_empty() {
            return Err(invalid("images", "no descriptors to train on".into()));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let mut nodes = vec![Node {
            descriptor: Descriptor::default(),
            first_child: 0,
            child_count: 0,
            weight: 0.0,
        }];
        // Breadth-first so that the children of each node are contiguous.
        let mut queue: std::collections::VecDeque<(usize, Vec<u32>, usize)> =
            std::collections::VecDeque::new();
        queue.push_back((0, (0..all.len() as u32).collect(), 0));
        while let Some((node, members, depth)) = queue.pop_front() {
            if depth >= params.levels || members.len() <= 1 && depth > 0 {
                continue;
            }
            let clusters = if members.len() <= params.k {
                members
                    .iter()
                    .map(|&m| (all[m as usize], vec![m]))
                    .collect()
            } else {
                kmeans(&all, &members, params.k, params.max_iterations, &mut rng)
            };
            let first = nodes.len();
            nodes[node].first_child = first as u32;
            nodes[node].child_count = clusters.len() as u32;
            for (centre, cluster) in clusters {
                let id = nodes.len();
                nodes.push(Node {
                    descriptor: centre,
                    first_child: 0,
                    child_count: 0,
                    weight: 0.0,
                });
                queue.push_back((id, cluster, depth + 1));
            }
        }
        let mut vocabulary = Self::from_nodes(
            params.k,
            params.levels,
            params.direct_level,
            images.len(),
            nodes,
        )?;
        // idf weights.
        let mut image_count = vec![0u32; vocabulary.word_count];
        let mut seen = vec![u32::MAX; vocabulary.word_count];
        for (image, descriptors) in images.iter().enumerate() {
            for d in descriptors {
                let (word, _) = vocabulary.quantise(d);
                if seen[word as usize] != image as u32 {
                    seen[word as usize] = image as u32;
                    image_count[word as usize] += 1;
                }
            }
        }
        let n = images.len() as f64;
        for (node, &word) in vocabulary.word_of_node.iter().enumerate() {
            if word != u32::MAX {
                let ni = f64::from(image_count[word as usize]);
                vocabulary.nodes[node].weight = if ni > 0.0 { (n / ni).ln() as f32 } else { 0.0 };
            }
        }
        Ok(vocabulary)
    }

    fn from_nodes(
        k: usize,
        levels: usize,
        direct_level: usize,
        training_images: usize,
        nodes: Vec<Node>,
    ) -> Result<Self> {
        let mut word_of_node = vec![u32::MAX; nodes.len()];
        let mut node_of_word = Vec::new();
        for (i, n) in nodes.iter().enumerate() {
            if n.child_count == 0 && i > 0 {
                word_of_node[i] = node_of_word.len() as u32;
                node_of_word.push(i as u32);
            }
        }
        let word_count = node_of_word.len();
        if word_count == 0 {
            return Err(invalid("vocabulary", "the tree has no words".into()));
        }
        Ok(Self {
            k,
            levels,
            direct_level,
            training_images,
            nodes,
            word_of_node,
            node_of_word,
            word_count,
        })
    }

    /// Branching factor.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Depth of the tree.
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// Number of words (leaves).
    pub fn word_count(&self) -> usize {
        self.word_count
    }

    /// Number of nodes including the root.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Number of images the vocabulary was trained on.
    pub fn training_images(&self) -> usize {
        self.training_images
    }

    /// idf weight of a word (0 for an unknown id).
    pub fn word_weight(&self, word: WordId) -> f64 {
        self.word_weight_of(word)
    }

    /// The word of a descriptor and its node at the direct level (or the word's node when the
    /// word is shallower): descends from the root to the nearest child at each level (ties: the
    /// lower index).
    pub fn quantise(&self, descriptor: &Descriptor) -> (WordId, NodeId) {
        let mut node = 0usize;
        let mut depth = 0usize;
        let mut direct = 0usize;
        loop {
            let n = &self.nodes[node];
            if n.child_count == 0 {
                break;
            }
            let first = n.first_child as usize;
            let mut best = (u32::MAX, first);
            for c in first..first + n.child_count as usize {
                let d = self.nodes[c].descriptor.distance(descriptor);
                if d < best.0 {
                    best = (d, c);
                }
            }
            node = best.1;
            depth += 1;
            if depth <= self.direct_level {
                direct = node;
            }
        }
        (self.word_of_node[node], direct as NodeId)
    }

    /// The bag-of-words vector and the direct index of an image's descriptors (empty for no
    /// descriptors).
    pub fn transform(&self, descriptors: &[Descriptor]) -> (BowVector, FeatureVector) {
        let mut words: Vec<(WordId, f64)> = Vec::with_capacity(descriptors.len());
        let mut direct: Vec<(NodeId, usize)> = Vec::with_capacity(descriptors.len());
        for (i, d) in descriptors.iter().enumerate() {
            let (word, node) = self.quantise(d);
            direct.push((node, i));
            let weight = self.word_weight_of(word);
            if weight > 0.0 {
                words.push((word, weight));
            }
        }
        words.sort_by_key(|w| w.0);
        let mut bow: Vec<(WordId, f64)> = Vec::new();
        for (w, v) in words {
            match bow.last_mut() {
                Some(last) if last.0 == w => last.1 += v,
                _ => bow.push((w, v)),
            }
        }
        // tf = count / n, then L1 normalisation: the 1/n cancels.
        let total: f64 = bow.iter().map(|w| w.1).sum();
        if total > 0.0 {
            bow.iter_mut().for_each(|w| w.1 /= total);
        }
        direct.sort_unstable();
        let mut groups: Vec<(NodeId, Vec<usize>)> = Vec::new();
        for (node, i) in direct {
            match groups.last_mut() {
                Some(last) if last.0 == node => last.1.push(i),
                _ => groups.push((node, vec![i])),
            }
        }
        (BowVector(bow), FeatureVector(groups))
    }

    fn word_weight_of(&self, word: WordId) -> f64 {
        self.node_of_word
            .get(word as usize)
            .map_or(0.0, |&n| f64::from(self.nodes[n as usize].weight))
    }

    /// Serialises the vocabulary (format in the module docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(5 + 1 + 20 + self.nodes.len() * NODE_BYTES);
        out.extend_from_slice(MAGIC);
        out.push(FORMAT_VERSION);
        for v in [
            self.k,
            self.levels,
            self.direct_level,
            self.training_images,
            self.nodes.len(),
        ] {
            out.extend_from_slice(&(v as u32).to_le_bytes());
        }
        for n in &self.nodes {
            out.extend_from_slice(&n.first_child.to_le_bytes());
            out.extend_from_slice(&n.child_count.to_le_bytes());
            out.extend_from_slice(&n.weight.to_le_bytes());
            out.extend_from_slice(&n.descriptor.0);
        }
        out
    }

    /// The project's vocabulary (`data/orb_k10_l4.sgvoc`, k 10, L 4, rebuilt byte for byte by
    /// `examples/train_vocabulary.rs`), compiled into the crate so that relocalisation needs no
    /// file at run time.
    ///
    /// # Errors
    /// As [`from_bytes`](Self::from_bytes) (only if the bundled file were damaged).
    pub fn bundled() -> Result<Self> {
        Self::from_bytes(
            include_bytes!("../../data/orb_k10_l4.sgvoc"),
            "bundled data/orb_k10_l4.sgvoc",
        )
    }

    /// Parses [`to_bytes`](Self::to_bytes) output; `source` names the data in errors.
    ///
    /// # Errors
    /// [`TrackingError::Vocabulary`] for a wrong magic or version, a truncated or oversized
    /// file, a child range outside the node table, a non-tree layout or a non-finite weight.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<Self> {
        let bad = |reason: String| TrackingError::Vocabulary {
            origin: source.to_string(),
            reason,
        };
        if bytes.len() < 6 || &bytes[..5] != MAGIC {
            return Err(bad("not a vocabulary file (no SGVOC magic)".into()));
        }
        if bytes[5] != FORMAT_VERSION {
            return Err(bad(format!(
                "format version {} (this build reads version {FORMAT_VERSION})",
                bytes[5]
            )));
        }
        let header = bytes
            .get(6..26)
            .ok_or_else(|| bad("truncated header".into()))?;
        let field = |i: usize| {
            u32::from_le_bytes([
                header[4 * i],
                header[4 * i + 1],
                header[4 * i + 2],
                header[4 * i + 3],
            ]) as usize
        };
        let (k, levels, direct_level, training_images, count) =
            (field(0), field(1), field(2), field(3), field(4));
        if count == 0 || direct_level == 0 || direct_level > levels {
            return Err(bad(format!(
                "bad header: {count} nodes, levels {levels}, direct level {direct_level}"
            )));
        }
        let body = &bytes[26..];
        if body.len() != count * NODE_BYTES {
            return Err(bad(format!(
                "{} bytes of nodes, {count} nodes need {}",
                body.len(),
                count * NODE_BYTES
            )));
        }
        let mut nodes = Vec::with_capacity(count);
        let mut expected_next = 1usize;
        for (i, chunk) in body.chunks_exact(NODE_BYTES).enumerate() {
            let u =
                |o: usize| u32::from_le_bytes([chunk[o], chunk[o + 1], chunk[o + 2], chunk[o + 3]]);
            let first_child = u(0);
            let child_count = u(4);
            let weight = f32::from_le_bytes([chunk[8], chunk[9], chunk[10], chunk[11]]);
            let mut d = [0u8; 32];
            d.copy_from_slice(&chunk[12..44]);
            if !weight.is_finite() || weight < 0.0 {
                return Err(bad(format!("node {i}: weight {weight}")));
            }
            if child_count > 0 {
                // Breadth-first layout: children follow in order, contiguous, after their parent.
                if first_child as usize != expected_next
                    || first_child as usize <= i
                    || first_child as usize + child_count as usize > count
                {
                    return Err(bad(format!(
                        "node {i}: children {first_child}..+{child_count} break the tree layout"
                    )));
                }
                expected_next += child_count as usize;
            }
            nodes.push(Node {
                descriptor: Descriptor(d),
                first_child,
                child_count,
                weight,
            });
        }
        if expected_next != count {
            return Err(bad(format!(
                "{count} nodes but the tree reaches {expected_next}"
            )));
        }
        Self::from_nodes(k, levels, direct_level, training_images, nodes)
            .map_err(|e| bad(e.to_string()))
    }

    /// Writes the vocabulary to a file.
    ///
    /// # Errors
    /// [`TrackingError::Vocabulary`] naming the path when it cannot be written.
    pub fn save(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_bytes()).map_err(|e| TrackingError::Vocabulary {
            origin: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// Reads a vocabulary file.
    ///
    /// # Errors
    /// [`TrackingError::Vocabulary`] naming the path when it cannot be read or parsed.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| TrackingError::Vocabulary {
            origin: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }
}

fn invalid(name: &'static str, reason: String) -> TrackingError {
    TrackingError::InvalidParameter { name, reason }
}

/// k-means++ seeding then Lloyd iterations in Hamming space with majority-vote centres.
/// Returns up to `k` non-empty clusters `(centre, members)`.
fn kmeans(
    all: &[Descriptor],
    members: &[u32],
    k: usize,
    max_iterations: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<(Descriptor, Vec<u32>)> {
    let n = members.len();
    let mut centres: Vec<Descriptor> = Vec::with_capacity(k);
    centres.push(all[members[rng.random_range(0..n)] as usize]);
    let mut min_d2: Vec<f64> = members
        .iter()
        .map(|&m| f64::from(all[m as usize].distance(&centres[0])).powi(2))
        .collect();
    while centres.len() < k {
        let total: f64 = min_d2.iter().sum();
        if total <= 0.0 {
            break; // every remaining descriptor equals a centre
        }
        let mut target = rng.random::<f64>() * total;
        let mut chosen = n - 1;
        for (i, &d) in min_d2.iter().enumerate() {
            if target < d {
                chosen = i;
                break;
            }
            target -= d;
        }
        let c = all[members[chosen] as usize];
        centres.push(c);
        for (i, &m) in members.iter().enumerate() {
            let d = f64::from(all[m as usize].distance(&c)).powi(2);
            if d < min_d2[i] {
                min_d2[i] = d;
            }
        }
    }
    let mut assignment = vec![usize::MAX; n];
    for _ in 0..max_iterations.max(1) {
        let mut changed = false;
        for (i, &m) in members.iter().enumerate() {
            let d = &all[m as usize];
            let mut best = (u32::MAX, 0usize);
            for (c, centre) in centres.iter().enumerate() {
                let dist = centre.distance(d);
                if dist < best.0 {
                    best = (dist, c);
                }
            }
            if assignment[i] != best.1 {
                assignment[i] = best.1;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        // Majority-vote centres.
        let mut counts = vec![[0u32; 256]; centres.len()];
        let mut sizes = vec![0u32; centres.len()];
        for (i, &m) in members.iter().enumerate() {
            let c = assignment[i];
            sizes[c] += 1;
            let bytes = &all[m as usize].0;
            for (b, byte) in bytes.iter().enumerate() {
                for bit in 0..8 {
                    counts[c][b * 8 + bit] += u32::from((byte >> bit) & 1);
                }
            }
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            if sizes[c] == 0 {
                continue;
            }
            let mut out = [0u8; 32];
            for (b, byte) in out.iter_mut().enumerate() {
                for bit in 0..8 {
                    if 2 * counts[c][b * 8 + bit] > sizes[c] {
                        *byte |= 1 << bit;
                    }
                }
            }
            *centre = Descriptor(out);
        }
    }
    let mut clusters: Vec<(Descriptor, Vec<u32>)> =
        centres.into_iter().map(|c| (c, Vec::new())).collect();
    for (i, &m) in members.iter().enumerate() {
        clusters[assignment[i]].1.push(m);
    }
    clusters.retain(|c| !c.1.is_empty());
    clusters
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Descriptors around `centres` with `flips` random bit flips each.
    fn clustered(centres: &[Descriptor], per: usize, flips: usize, seed: u64) -> Vec<Descriptor> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for c in centres {
            for _ in 0..per {
                let mut d = *c;
                for _ in 0..flips {
                    let bit = rng.random_range(0..256);
                    d.0[bit / 8] ^= 1 << (bit % 8);
                }
                out.push(d);
            }
        }
        out
    }

    fn random_descriptors(n: usize, seed: u64) -> Vec<Descriptor> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let mut d = [0u8; 32];
                rng.fill(&mut d);
                Descriptor(d)
            })
            .collect()
    }

    #[test]
    fn kmeans_recovers_separated_clusters() {
        let centres = random_descriptors(5, 1);
        let data = clustered(&centres, 40, 10, 2);
        let members: Vec<u32> = (0..data.len() as u32).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let clusters = kmeans(&data, &members, 5, 20, &mut rng);
        assert_eq!(clusters.len(), 5);
        for (centre, m) in &clusters {
            assert_eq!(m.len(), 40);
            // Members of one cluster come from one generating centre (indices in one block).
            let block = m[0] / 40;
            assert!(m.iter().all(|i| i / 40 == block));
            // The majority vote of 40 copies with 10 random flips each is the true centre.
            assert_eq!(*centre, centres[block as usize]);
        }
    }

    #[test]
    fn training_is_seeded_and_round_trips() {
        let images: Vec<Vec<Descriptor>> =
            (0..6).map(|i| random_descriptors(300, 10 + i)).collect();
        let params = VocabularyParams {
            k: 5,
            levels: 3,
            ..VocabularyParams::default()
        };
        let a = Vocabulary::train(&images, &params).unwrap();
        let b = Vocabulary::train(&images, &params).unwrap();
        assert_eq!(a, b);
        assert!(
            a.word_count() > 25 && a.word_count() <= 125,
            "{}",
            a.word_count()
        );
        let bytes = a.to_bytes();
        let c = Vocabulary::from_bytes(&bytes, "test").unwrap();
        assert_eq!(a, c);
        // Truncation, wrong version and broken child ranges are clear errors.
        let err = Vocabulary::from_bytes(&bytes[..bytes.len() - 3], "v.sgvoc").unwrap_err();
        assert!(err.to_string().contains("v.sgvoc"), "{err}");
        let mut wrong = bytes.clone();
        wrong[5] = 9;
        assert!(Vocabulary::from_bytes(&wrong, "x")
            .unwrap_err()
            .to_string()
            .contains("version 9"));
        let mut broken = bytes.clone();
        broken[26] = 0xFF; // root's first child
        assert!(Vocabulary::from_bytes(&broken, "x").is_err());
        assert!(Vocabulary::from_bytes(b"hello", "x").is_err());
    }

    #[test]
    fn idf_and_scores_follow_the_definitions() {
        // Word A occurs in every image (idf 0, dropped), others in one image each.
        let centres = random_descriptors(4, 7);
        let data = clustered(&centres, 1, 0, 0);
        let images = vec![
            vec![data[0], data[1]],
            vec![data[0], data[2]],
            vec![data[0], data[3]],
        ];
        let params = VocabularyParams {
            k: 4,
            levels: 1,
            direct_level: 1,
            ..VocabularyParams::default()
        };
        let v = Vocabulary::train(&images, &params).unwrap();
        assert_eq!(v.word_count(), 4);
        let (w0, _) = v.quantise(&data[0]);
        let (w1, _) = v.quantise(&data[1]);
        assert_eq!(v.word_weight(w0), 0.0);
        assert!((v.word_weight(w1) - 3f64.ln()).abs() < 1e-6);
        let (bow, direct) = v.transform(&[data[0], data[1], data[1], data[2]]);
        // A dropped (idf 0); word1 has 2 x ln3, word2 1 x ln3: normalised 2/3, 1/3.
        assert_eq!(bow.len(), 2);
        let value = |w| bow.iter().find(|x| x.0 == w).map(|x| x.1).unwrap();
        assert!((value(w1) - 2.0 / 3.0).abs() < 1e-9);
        assert!((bow.score(&bow) - 1.0).abs() < 1e-12);
        let (other, _) = v.transform(&[data[2]]);
        assert!((bow.score(&other) - 1.0 / 3.0).abs() < 1e-9);
        let (disjoint, _) = v.transform(&[data[3]]);
        assert_eq!(bow.score(&disjoint), 0.0);
        // Direct index: features 1 and 2 share a node.
        assert!(direct.groups().iter().any(|(_, f)| f == &vec![1, 2]));
        let total: usize = direct.groups().iter().map(|g| g.1.len()).sum();
        assert_eq!(total, 4);
    }

    #[test]
    fn bad_parameters_are_errors() {
        let images = vec![random_descriptors(10, 1)];
        for params in [
            VocabularyParams {
                k: 1,
                ..VocabularyParams::default()
            },
            VocabularyParams {
                direct_level: 9,
                ..VocabularyParams::default()
            },
        ] {
            assert!(Vocabulary::train(&images, &params).is_err());
        }
        assert!(Vocabulary::train(&[], &VocabularyParams::default()).is_err());
    }
}
