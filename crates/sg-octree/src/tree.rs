//! The log-odds occupancy octree ([`OcTree`]) with liboctomap 1.9 semantics.
//!
//! # Storage
//!
//! Nodes live in one arena (`Vec<Node>`, 8 bytes per slot: an `f32` log-odds and a `u32` index
//! of the node's block of 8 children). A child block is allocated whole when a node gets its
//! first child; a slot whose log-odds is NaN is a child that does not exist (unknown space). The
//! root is slot 0. Blocks freed by pruning are reused. Optional colours live in a parallel
//! array, so a tree without colour pays nothing for them.
//!
//! # Semantics (as liboctomap's `OccupancyOcTreeBase`)
//!
//! * Leaves hold log-odds `l`; an update adds `l_hit` or `l_miss` and clamps the result to
//!   `[l_min, l_max]`; an update that cannot change a clamped leaf is skipped.
//! * Inner nodes hold the maximum log-odds of their existing children.
//! * After each update the nodes on its path are pruned when all 8 children exist, are leaves
//!   and hold the same log-odds: the parent becomes a leaf with that value. Updating inside a
//!   pruned leaf first expands it into 8 copies.

use nalgebra::Point3;

use crate::color::Color;
use crate::error::{OctreeError, Result};
use crate::key::{KeyConverter, OcTreeKey, TREE_DEPTH};
use crate::params::{probability, LogOddsParams, OccupancyParams};

pub(crate) const NONE: u32 = u32::MAX;
pub(crate) const ROOT: u32 = 0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Node {
    /// Log-odds occupancy; NaN marks a slot whose child does not exist.
    pub(crate) log_odds: f32,
    /// Index of the first of this node's 8 child slots, or [`NONE`] for a leaf.
    pub(crate) children: u32,
}

impl Node {
    pub(crate) const ABSENT: Node = Node {
        log_odds: f32::NAN,
        children: NONE,
    };

    #[inline]
    pub(crate) fn exists(&self) -> bool {
        !self.log_odds.is_nan()
    }
}

/// The state of a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Occupancy {
    /// Never observed.
    Unknown,
    /// Log-odds below the occupancy threshold.
    Free,
    /// Log-odds at or above the occupancy threshold.
    Occupied,
}

/// One leaf of the tree: a voxel at depth 16 or a larger pruned cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leaf {
    /// Key of the cell's lowest-corner voxel (lower `16 - depth` bits zero).
    pub key: OcTreeKey,
    /// Depth (16 = one voxel of `resolution`; depth `d` spans `2^(16-d)` voxels per axis).
    pub depth: u8,
    /// Centre of the cell in world coordinates (metres).
    pub center: Point3<f64>,
    /// Edge length of the cell (metres).
    pub size: f64,
    /// Log-odds occupancy.
    pub log_odds: f32,
    /// Free or occupied by the tree's threshold.
    pub occupancy: Occupancy,
    /// Colour, for trees with colour.
    pub color: Option<Color>,
}

impl Leaf {
    /// Occupancy probability of the leaf.
    pub fn probability(&self) -> f64 {
        probability(f64::from(self.log_odds))
    }

    /// Whether the leaf is occupied.
    pub fn is_occupied(&self) -> bool {
        self.occupancy == Occupancy::Occupied
    }
}

/// An OctoMap-compatible occupancy octree (16 levels, any resolution, log-odds in `f32`).
///
/// See the [module docs](self) for the storage and the update rules, and
/// [`OcTree::insert_scan`] for scan insertion.
#[derive(Debug, Clone)]
pub struct OcTree {
    pub(crate) conv: KeyConverter,
    pub(crate) params: OccupancyParams,
    pub(crate) lo: LogOddsParams,
    pub(crate) nodes: Vec<Node>,
    pub(crate) colors: Option<Vec<Color>>,
    pub(crate) free_blocks: Vec<u32>,
    pub(crate) has_root: bool,
    pub(crate) num_nodes: usize,
    pub(crate) scratch: crate::insert::ScanScratch,
}

impl OcTree {
    /// An empty tree with cells `resolution` metres wide and liboctomap's default parameters.
    pub fn new(resolution: f64) -> Result<Self> {
        Self::with_params(resolution, OccupancyParams::default())
    }

    /// An empty tree with the given sensor model and clamping.
    pub fn with_params(resolution: f64, params: OccupancyParams) -> Result<Self> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(OctreeError::InvalidParameter(format!(
                "resolution must be finite and > 0, got {resolution}"
            )));
        }
        params.validate()?;
        Ok(Self {
            conv: KeyConverter::new(resolution),
            params,
            lo: params.log_odds(),
            nodes: vec![Node::ABSENT],
            colors: None,
            free_blocks: Vec::new(),
            has_root: false,
            num_nodes: 0,
            scratch: Default::default(),
        })
    }

    /// An empty tree that also stores a colour per node (like liboctomap's `ColorOcTree`).
    pub fn with_color(resolution: f64, params: OccupancyParams) -> Result<Self> {
        let mut tree = Self::with_params(resolution, params)?;
        tree.colors = Some(vec![Color::WHITE]);
        Ok(tree)
    }

    /// Leaf size in metres.
    pub fn resolution(&self) -> f64 {
        self.conv.resolution()
    }

    /// The key converter of this tree's resolution.
    pub fn keys(&self) -> &KeyConverter {
        &self.conv
    }

    /// The occupancy parameters (probabilities).
    pub fn params(&self) -> &OccupancyParams {
        &self.params
    }

    /// The occupancy parameters in log-odds, as used for updates.
    pub fn log_odds_params(&self) -> &LogOddsParams {
        &self.lo
    }

    /// Replaces the sensor model and clamping (existing values are kept as they are).
    pub fn set_params(&mut self, params: OccupancyParams) -> Result<()> {
        params.validate()?;
        self.params = params;
        self.lo = params.log_odds();
        Ok(())
    }

    /// Whether the tree stores colours.
    pub fn has_color(&self) -> bool {
        self.colors.is_some()
    }

    /// Number of nodes, inner and leaves (liboctomap's `size()`).
    pub fn num_nodes(&self) -> usize {
        self.num_nodes
    }

    /// Whether the tree has no nodes.
    pub fn is_empty(&self) -> bool {
        !self.has_root
    }

    /// Removes all nodes.
    pub fn clear(&mut self) {
        self.nodes.clear();
        self.nodes.push(Node::ABSENT);
        if let Some(colors) = &mut self.colors {
            colors.clear();
            colors.push(Color::WHITE);
        }
        self.free_blocks.clear();
        self.has_root = false;
        self.num_nodes = 0;
    }

    /// Bytes held by the node arena (and colours), including unused slots of child blocks and
    /// freed blocks kept for reuse.
    pub fn memory_usage(&self) -> usize {
        let colors = self
            .colors
            .as_ref()
            .map_or(0, |c| c.capacity() * std::mem::size_of::<Color>());
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + colors
            + self.free_blocks.capacity() * std::mem::size_of::<u32>()
            + std::mem::size_of::<Self>()
    }

    /// Whether the log-odds value counts as occupied.
    #[inline]
    pub fn is_occupied_log_odds(&self, log_odds: f32) -> bool {
        log_odds >= self.lo.threshold
    }

    // ---- arena primitives ----------------------------------------------------------------

    #[cfg(test)]
    pub(crate) fn node(&self, index: u32) -> Node {
        self.nodes[index as usize]
    }

    #[inline]
    pub(crate) fn has_children(&self, index: u32) -> bool {
        self.nodes[index as usize].children != NONE
    }

    #[inline]
    pub(crate) fn child(&self, index: u32, pos: usize) -> Option<u32> {
        let first = self.nodes[index as usize].children;
        if first == NONE {
            return None;
        }
        let child = first + pos as u32;
        self.nodes[child as usize].exists().then_some(child)
    }

    pub(crate) fn alloc_block(&mut self, fill: Node, color: Color) -> u32 {
        if let Some(first) = self.free_blocks.pop() {
            let f = first as usize;
            self.nodes[f..f + 8].fill(fill);
            if let Some(colors) = &mut self.colors {
                colors[f..f + 8].fill(color);
            }
            first
        } else {
            let first = self.nodes.len();
            assert!(
                first + 8 < NONE as usize,
                "octree arena exceeds 2^32 node slots"
            );
            self.nodes.extend_from_slice(&[fill; 8]);
            if let Some(colors) = &mut self.colors {
                colors.extend_from_slice(&[color; 8]);
            }
            first as u32
        }
    }

    /// Creates the root (log-odds 0) if absent; returns whether it was created.
    pub(crate) fn ensure_root(&mut self) -> bool {
        if self.has_root {
            return false;
        }
        self.nodes[ROOT as usize] = Node {
            log_odds: 0.0,
            children: NONE,
        };
        if let Some(colors) = &mut self.colors {
            colors[ROOT as usize] = Color::WHITE;
        }
        self.has_root = true;
        self.num_nodes += 1;
        true
    }

    /// Creates child `pos` of `index` with log-odds 0 (liboctomap's `createNodeChild`).
    pub(crate) fn create_child(&mut self, index: u32, pos: usize) -> u32 {
        let mut first = self.nodes[index as usize].children;
        if first == NONE {
            first = self.alloc_block(Node::ABSENT, Color::WHITE);
            self.nodes[index as usize].children = first;
        }
        let child = first + pos as u32;
        self.nodes[child as usize] = Node {
            log_odds: 0.0,
            children: NONE,
        };
        if let Some(colors) = &mut self.colors {
            colors[child as usize] = Color::WHITE;
        }
        self.num_nodes += 1;
        child
    }

    /// Expands a leaf into 8 children holding its value (and colour).
    pub(crate) fn expand_node(&mut self, index: u32) {
        let value = self.nodes[index as usize].log_odds;
        let color = self
            .colors
            .as_ref()
            .map_or(Color::WHITE, |c| c[index as usize]);
        let first = self.alloc_block(
            Node {
                log_odds: value,
                children: NONE,
            },
            color,
        );
        self.nodes[index as usize].children = first;
        self.num_nodes += 8;
    }

    /// liboctomap's `isNodeCollapsible`: 8 existing leaf children with equal log-odds.
    #[inline]
    pub(crate) fn is_collapsible(&self, index: u32) -> bool {
        let first = self.nodes[index as usize].children;
        if first == NONE {
            return false;
        }
        let block = &self.nodes[first as usize..first as usize + 8];
        let v = block[0].log_odds;
        // NaN (absent) never compares equal, so absent children make the node non-collapsible.
        block.iter().all(|c| c.children == NONE && c.log_odds == v)
    }

    /// liboctomap's `pruneNode`: collapses the node if possible.
    pub(crate) fn prune_node(&mut self, index: u32) -> bool {
        if !self.is_collapsible(index) {
            return false;
        }
        let first = self.nodes[index as usize].children;
        let value = self.nodes[first as usize].log_odds;
        self.nodes[index as usize] = Node {
            log_odds: value,
            children: NONE,
        };
        if let Some(colors) = &mut self.colors {
            // ColorOcTree::pruneNode: copy child 0, then average the children if that is set.
            let child0 = colors[first as usize];
            colors[index as usize] = child0;
            if child0.is_set() {
                colors[index as usize] =
                    Color::average(&colors[first as usize..first as usize + 8]);
            }
        }
        self.nodes[first as usize..first as usize + 8].fill(Node::ABSENT);
        self.free_blocks.push(first);
        self.num_nodes -= 8;
        true
    }

    /// Maximum log-odds of the existing children (`-f32::MAX` without children).
    #[inline]
    pub(crate) fn max_child_log_odds(&self, index: u32) -> f32 {
        let first = self.nodes[index as usize].children;
        let mut max = -f32::MAX;
        if first != NONE {
            for c in &self.nodes[first as usize..first as usize + 8] {
                // NaN (absent) is never greater.
                if c.log_odds > max {
                    max = c.log_odds;
                }
            }
        }
        max
    }

    // ---- search --------------------------------------------------------------------------

    /// The node holding `key` at the deepest existing level, with its depth (liboctomap's
    /// `search`): `None` in unknown space.
    pub(crate) fn search_node(&self, key: OcTreeKey) -> Option<(u32, u8)> {
        if !self.has_root {
            return None;
        }
        let mut node = ROOT;
        for level in 0..TREE_DEPTH {
            let pos = key.child_index(u32::from(TREE_DEPTH - 1 - level));
            match self.child(node, pos) {
                Some(child) => node = child,
                None => {
                    return if self.has_children(node) {
                        None
                    } else {
                        Some((node, level))
                    };
                }
            }
        }
        Some((node, TREE_DEPTH))
    }

    /// Log-odds of the leaf containing `key`, `None` if unknown.
    pub fn search_key(&self, key: OcTreeKey) -> Option<f32> {
        self.search_node(key)
            .map(|(n, _)| self.nodes[n as usize].log_odds)
    }

    /// Log-odds of the leaf containing the point, `None` if unknown or outside the tree.
    pub fn search(&self, point: Point3<f64>) -> Option<f32> {
        self.search_key(self.conv.coord_to_key(point.x, point.y, point.z)?)
    }

    /// The leaf containing the point (any depth), `None` if unknown or outside the tree.
    pub fn leaf_at(&self, point: Point3<f64>) -> Option<Leaf> {
        let key = self.conv.coord_to_key(point.x, point.y, point.z)?;
        let (node, depth) = self.search_node(key)?;
        Some(self.make_leaf(node, key.at_depth(depth), depth))
    }

    /// Occupancy of the cell containing the point.
    pub fn occupancy(&self, point: Point3<f64>) -> Occupancy {
        match self.search(point) {
            None => Occupancy::Unknown,
            Some(l) if self.is_occupied_log_odds(l) => Occupancy::Occupied,
            Some(_) => Occupancy::Free,
        }
    }

    /// Colour of the leaf containing the point (trees with colour only).
    pub fn color(&self, point: Point3<f64>) -> Option<Color> {
        let key = self.conv.coord_to_key(point.x, point.y, point.z)?;
        let (node, _) = self.search_node(key)?;
        self.colors.as_ref().map(|c| c[node as usize])
    }

    pub(crate) fn make_leaf(&self, node: u32, key: OcTreeKey, depth: u8) -> Leaf {
        let log_odds = self.nodes[node as usize].log_odds;
        let size = self.conv.node_size(depth);
        let [x, y, z] = self.conv.key_to_coord(key, depth);
        Leaf {
            key,
            depth,
            center: Point3::new(x, y, z),
            size,
            log_odds,
            occupancy: if self.is_occupied_log_odds(log_odds) {
                Occupancy::Occupied
            } else {
                Occupancy::Free
            },
            color: self.colors.as_ref().map(|cs| cs[node as usize]),
        }
    }

    // ---- updates -------------------------------------------------------------------------

    /// Adds `delta` to the log-odds of voxel `key` (clamped), creating or expanding nodes on
    /// the way and pruning on the way back (liboctomap's `updateNode(key, log_odds_update)`).
    pub fn update_key(&mut self, key: OcTreeKey, delta: f32) {
        // Early abort: the leaf is already clamped in the direction of the update.
        if let Some((leaf, _)) = self.search_node(key) {
            let v = self.nodes[leaf as usize].log_odds;
            if (delta >= 0.0 && v >= self.lo.clamp_max) || (delta <= 0.0 && v <= self.lo.clamp_min)
            {
                return;
            }
        }
        let (min, max) = (self.lo.clamp_min, self.lo.clamp_max);
        self.modify_leaf(key, |v| {
            let v = v + delta;
            if v < min {
                min
            } else if v > max {
                max
            } else {
                v
            }
        });
    }

    /// Sets the log-odds of voxel `key` (clamped), like liboctomap's `setNodeValue`.
    pub fn set_key_log_odds(&mut self, key: OcTreeKey, log_odds: f32) {
        let value = log_odds.max(self.lo.clamp_min).min(self.lo.clamp_max);
        self.modify_leaf(key, |_| value);
    }

    fn modify_leaf(&mut self, key: OcTreeKey, f: impl FnOnce(f32) -> f32) {
        let mut just_created = self.ensure_root();
        let mut path = [0u32; TREE_DEPTH as usize];
        let mut node = ROOT;
        for level in 0..TREE_DEPTH {
            path[level as usize] = node;
            let pos = key.child_index(u32::from(TREE_DEPTH - 1 - level));
            let mut created = false;
            let child = match self.child(node, pos) {
                Some(c) => c,
                None => {
                    if !self.has_children(node) && !just_created {
                        // A pruned leaf: expand it, then descend into the copy.
                        self.expand_node(node);
                        self.nodes[node as usize].children + pos as u32
                    } else {
                        created = true;
                        self.create_child(node, pos)
                    }
                }
            };
            node = child;
            just_created = created;
        }
        let n = &mut self.nodes[node as usize];
        n.log_odds = f(n.log_odds);
        for level in (0..TREE_DEPTH as usize).rev() {
            let parent = path[level];
            if !self.prune_node(parent) {
                self.nodes[parent as usize].log_odds = self.max_child_log_odds(parent);
            }
        }
    }

    /// Integrates one hit (`occupied`) or miss at the voxel containing the point; false when the
    /// point is outside the tree (liboctomap's `updateNode(point, occupied)`).
    pub fn update_node(&mut self, point: Point3<f64>, occupied: bool) -> bool {
        match self.conv.coord_to_key(point.x, point.y, point.z) {
            Some(key) => {
                self.update_key(key, if occupied { self.lo.hit } else { self.lo.miss });
                true
            }
            None => false,
        }
    }

    /// Recomputes every inner node's log-odds (max of children) and, with colour, its colour
    /// (average of the set colours of its children), like `updateInnerOccupancy`.
    pub fn update_inner_occupancy(&mut self) {
        if !self.has_root {
            return;
        }
        // Post-order over inner nodes with an explicit stack.
        let mut stack: Vec<(u32, bool)> = vec![(ROOT, false)];
        while let Some((node, visited)) = stack.pop() {
            if !self.has_children(node) {
                continue;
            }
            if visited {
                self.nodes[node as usize].log_odds = self.max_child_log_odds(node);
                if let Some(colors) = &mut self.colors {
                    let first = self.nodes[node as usize].children as usize;
                    let exists: Vec<bool> = self.nodes[first..first + 8]
                        .iter()
                        .map(Node::exists)
                        .collect();
                    colors[node as usize] =
                        Color::average_existing(&colors[first..first + 8], &exists);
                }
            } else {
                stack.push((node, true));
                for pos in 0..8 {
                    if let Some(c) = self.child(node, pos) {
                        stack.push((c, false));
                    }
                }
            }
        }
    }

    /// Calls `f(node, depth)` for every existing node, parents before children.
    pub(crate) fn for_each_node(&self, mut f: impl FnMut(u32, u8)) {
        if !self.has_root {
            return;
        }
        let mut stack: Vec<(u32, u8)> = vec![(ROOT, 0)];
        while let Some((node, depth)) = stack.pop() {
            f(node, depth);
            if self.has_children(node) {
                for pos in (0..8).rev() {
                    if let Some(c) = self.child(node, pos) {
                        stack.push((c, depth + 1));
                    }
                }
            }
        }
    }

    /// liboctomap's `toMaxLikelihood`: every node becomes `l_max` if occupied, else `l_min`.
    pub fn to_max_likelihood(&mut self) {
        let mut indices = Vec::with_capacity(self.num_nodes);
        self.for_each_node(|n, _| indices.push(n));
        for n in indices {
            let v = self.nodes[n as usize].log_odds;
            self.nodes[n as usize].log_odds = if v >= self.lo.threshold {
                self.lo.clamp_max
            } else {
                self.lo.clamp_min
            };
        }
    }

    /// liboctomap's `prune`: from depth 15 up to depth 1, collapses every node whose 8 children
    /// are leaves with equal log-odds; stops at the first depth where nothing collapsed (the
    /// root is never pruned here). Returns the number of nodes collapsed.
    pub fn prune(&mut self) -> usize {
        let mut total = 0;
        if !self.has_root {
            return 0;
        }
        for depth in (1..TREE_DEPTH).rev() {
            let mut at_depth = Vec::new();
            self.for_each_node(|n, d| {
                if d == depth {
                    at_depth.push(n);
                }
            });
            let mut pruned = 0;
            for n in at_depth {
                if self.prune_node(n) {
                    pruned += 1;
                }
            }
            total += pruned;
            if pruned == 0 {
                break;
            }
        }
        total
    }

    /// Expands every pruned leaf down to depth 16 (liboctomap's `expand`).
    pub fn expand(&mut self) {
        if !self.has_root {
            return;
        }
        let mut stack: Vec<(u32, u8)> = vec![(ROOT, 0)];
        while let Some((node, depth)) = stack.pop() {
            if depth >= TREE_DEPTH {
                continue;
            }
            if !self.has_children(node) {
                self.expand_node(node);
            }
            for pos in 0..8 {
                if let Some(c) = self.child(node, pos) {
                    stack.push((c, depth + 1));
                }
            }
        }
    }

    // ---- iteration and bounds ------------------------------------------------------------

    /// All leaves (depth-first).
    pub fn leaves(&self) -> Leaves<'_> {
        let mut stack = Vec::with_capacity(64);
        if self.has_root {
            stack.push((ROOT, OcTreeKey::default(), 0u8));
        }
        Leaves { tree: self, stack }
    }

    /// Number of leaves.
    pub fn num_leaves(&self) -> usize {
        let mut n = 0;
        self.for_each_node(|i, _| {
            if !self.has_children(i) {
                n += 1;
            }
        });
        n
    }

    /// Axis-aligned bounds of all known cells `(min, max)`, `None` for an empty tree.
    pub fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        let mut min = Point3::new(f64::MAX, f64::MAX, f64::MAX);
        let mut max = Point3::new(f64::MIN, f64::MIN, f64::MIN);
        let mut any = false;
        for leaf in self.leaves() {
            any = true;
            let h = leaf.size / 2.0;
            for i in 0..3 {
                min[i] = min[i].min(leaf.center[i] - h);
                max[i] = max[i].max(leaf.center[i] + h);
            }
        }
        any.then_some((min, max))
    }
}

/// Iterator over the leaves of an [`OcTree`] (see [`OcTree::leaves`]).
pub struct Leaves<'a> {
    tree: &'a OcTree,
    stack: Vec<(u32, OcTreeKey, u8)>,
}

impl Iterator for Leaves<'_> {
    type Item = Leaf;

    fn next(&mut self) -> Option<Leaf> {
        while let Some((node, key, depth)) = self.stack.pop() {
            if !self.tree.has_children(node) {
                return Some(self.tree.make_leaf(node, key, depth));
            }
            let bit = u32::from(TREE_DEPTH - 1 - depth);
            for pos in (0..8usize).rev() {
                if let Some(c) = self.tree.child(node, pos) {
                    let mut k = key;
                    for (axis, kk) in k.0.iter_mut().enumerate() {
                        if pos & (1 << axis) != 0 {
                            *kk |= 1 << bit;
                        }
                    }
                    self.stack.push((c, k, depth + 1));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(x: u16, y: u16, z: u16) -> OcTreeKey {
        OcTreeKey::new(x, y, z)
    }

    #[test]
    fn log_odds_accumulate_and_clamp() {
        let mut tree = OcTree::new(0.1).expect("tree");
        let k = key(32768, 32768, 32768);
        let lo = *tree.log_odds_params();
        tree.update_key(k, lo.hit);
        assert_eq!(tree.search_key(k), Some(lo.hit));
        tree.update_key(k, lo.hit);
        assert_eq!(tree.search_key(k), Some(lo.hit + lo.hit));
        for _ in 0..10 {
            tree.update_key(k, lo.hit);
        }
        assert_eq!(tree.search_key(k), Some(lo.clamp_max));
        for _ in 0..20 {
            tree.update_key(k, lo.miss);
        }
        assert_eq!(tree.search_key(k), Some(lo.clamp_min));
        // 17 nodes: root + 15 inner + 1 leaf.
        assert_eq!(tree.num_nodes(), 17);
        assert_eq!(tree.num_leaves(), 1);
        assert_eq!(tree.search_key(key(32769, 32768, 32768)), None);
    }

    #[test]
    fn eight_equal_siblings_are_pruned_and_expanded_again() {
        let mut tree = OcTree::new(0.1).expect("tree");
        let lo = *tree.log_odds_params();
        for pos in 0..8u16 {
            tree.update_key(
                key(
                    32768 + (pos & 1),
                    32768 + ((pos >> 1) & 1),
                    32768 + ((pos >> 2) & 1),
                ),
                lo.hit,
            );
        }
        // The 8 voxels collapse into one depth-15 leaf.
        assert_eq!(tree.num_nodes(), 16);
        let leaves: Vec<Leaf> = tree.leaves().collect();
        assert_eq!(leaves.len(), 1);
        assert_eq!(leaves[0].depth, 15);
        assert_eq!(leaves[0].key, key(32768, 32768, 32768));
        assert!((leaves[0].center.x - 0.1).abs() < 1e-12);
        assert!((leaves[0].size - 0.2).abs() < 1e-12);
        // Updating one voxel expands the leaf again.
        tree.update_key(key(32769, 32769, 32769), lo.miss);
        assert_eq!(tree.num_nodes(), 24);
        assert_eq!(tree.search_key(key(32768, 32768, 32768)), Some(lo.hit));
        assert_eq!(
            tree.search_key(key(32769, 32769, 32769)),
            Some(lo.hit + lo.miss)
        );
        // Inner nodes hold the maximum of their children.
        assert_eq!(tree.node(ROOT).log_odds, lo.hit);
        let (min, max) = tree.bounds().expect("bounds");
        assert!((min.x - 0.0).abs() < 1e-12 && (max.x - 0.2).abs() < 1e-12);
    }

    #[test]
    fn max_likelihood_then_prune_collapses_mixed_occupied_values() {
        let mut tree = OcTree::new(0.1).expect("tree");
        let lo = *tree.log_odds_params();
        for pos in 0..8u16 {
            let k = key(
                32768 + (pos & 1),
                32768 + ((pos >> 1) & 1),
                32768 + ((pos >> 2) & 1),
            );
            tree.update_key(k, lo.hit);
            if pos % 2 == 0 {
                tree.update_key(k, lo.hit);
            }
        }
        assert_eq!(tree.num_leaves(), 8);
        tree.to_max_likelihood();
        assert_eq!(tree.prune(), 1);
        assert_eq!(tree.num_leaves(), 1);
        assert_eq!(
            tree.search_key(key(32769, 32768, 32768)),
            Some(lo.clamp_max)
        );
        tree.expand();
        assert_eq!(tree.num_leaves(), 8);
    }

    #[test]
    fn invalid_resolution_is_an_error() {
        assert!(OcTree::new(0.0).is_err());
        assert!(OcTree::new(f64::NAN).is_err());
        assert!(OcTree::new(-1.0).is_err());
    }
}
