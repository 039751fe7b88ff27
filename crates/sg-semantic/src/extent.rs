//! Multi-view extent fusion: the surface an object showed in each keyframe, accumulated in a
//! bounded voxel set, and the object's box from the cells that belonged to the object
//! whenever they were in view.
//!
//! One view of an object shows some of its faces; a box fitted to one view is short by what
//! that view does not show (the far side, the part cut by the image border or hidden behind
//! something in front). The running mean of such boxes stays short. Instead each keyframe's
//! chosen cluster (world frame) is reduced to a [`Surface`]: the `voxel_size` cells its points
//! fall in, each with the exact bounds of its points. An object's [`ObjectExtent`] adds the
//! surfaces of its observations and keeps, per cell,
//!
//! - `hits`: the observations whose chosen cluster had a point in the cell, and
//! - `seen`: the observations whose detection box had a depth sample in the cell at all (the
//!   cell was in view, in the box, not occluded; `hits <= seen`).
//!
//! The object's box is the bounds of the points of the cells with `hits >= min_support` and
//! `hits >= min_hit_ratio * seen`. A face shown by a single view counts as soon as it was part
//! of the object in that view; clutter attached to the object's cluster in some views (a book
//! in front of a chair, the floor at its feet) is in the box in every view and is a hit only in
//! a few: its ratio is low. The box is what the object was, consistently, wherever it was seen.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

/// What one observation says about a world point: part of the object there (`Some(true)`),
/// something else or empty space (`Some(false)`), or not seen (`None`); see
/// [`ObjectExtent::add`].
pub type ViewClassifier<'a> = &'a dyn Fn(&[f64; 3]) -> Option<bool>;

/// Settings of the extent fusion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtentConfig {
    /// Edge of a surface cell, metres (0.04: twice the clustering tolerance, so that a face
    /// sampled on the extraction's pixel grid has a sample in most of its cells in every view).
    pub voxel_size: f64,
    /// A cell counts for the box when at least this many observations had it in their chosen
    /// cluster (2: two views agree; what a single view attached and no other view saw again
    /// does not count).
    pub min_support: u32,
    /// ...and when it was part of the object in at least this fraction of the observations
    /// that had it in view (0.7).
    pub min_hit_ratio: f64,
    /// ...and when at least this fraction of the object's observations had it in their chosen
    /// cluster (0).
    pub min_observation_fraction: f64,
    /// Of the cells that qualify, a connected part (cells touching by a face, edge or corner)
    /// counts only when it holds at least this fraction of their hits (0.05): the cells of a
    /// neighbouring object that views attached, apart from the object, do not stretch its box
    /// (with Kinect-like depth, noise and quantisation at a depth discontinuity attach a few
    /// samples of the surface behind in many views); parts of the object seen apart (legs
    /// below a desk) hold more (at 0.1 a desk's far legs were cut off in some runs).
    pub min_component_fraction: f64,
    /// A known cell is compared with the depth sample at its pixel within this distance along
    /// the ray (metres; 0.05).
    pub view_tolerance: f64,
    /// Most cells kept per object (100 000, about 6 MB); cells of further observations beyond
    /// it are dropped (counted in [`ObjectExtent::dropped_cells`]), known cells still counted.
    pub max_voxels: usize,
}

impl Default for ExtentConfig {
    fn default() -> Self {
        Self {
            voxel_size: 0.04,
            min_support: 2,
            min_hit_ratio: 0.7,
            min_observation_fraction: 0.0,
            view_tolerance: 0.05,
            min_component_fraction: 0.05,
            max_voxels: 100_000,
        }
    }
}

/// The bounds of the points of one cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellBounds {
    /// Smallest coordinates of the cell's points.
    pub min: [f64; 3],
    /// Largest coordinates of the cell's points.
    pub max: [f64; 3],
}

impl CellBounds {
    fn point(p: [f64; 3]) -> Self {
        Self { min: p, max: p }
    }

    fn extend(&mut self, other: &CellBounds) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(other.min[k]);
            self.max[k] = self.max[k].max(other.max[k]);
        }
    }
}

/// The surface of an object seen in one keyframe: the occupied cells of a voxel grid (world
/// frame) with the bounds of the points in each, sorted by cell.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Surface {
    cells: Vec<([i32; 3], CellBounds)>,
}

/// The cell of a coordinate (saturating far outside the `i32` range).
fn cell_of(p: &[f64; 3], voxel_size: f64) -> [i32; 3] {
    std::array::from_fn(|k| (p[k] / voxel_size).floor() as i32)
}

impl Surface {
    /// The surface of world points on cells of `voxel_size` metres (non-finite points and a
    /// non-positive or non-finite `voxel_size` are skipped: an empty surface).
    pub fn from_points(points: impl IntoIterator<Item = Point3<f64>>, voxel_size: f64) -> Self {
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Self::default();
        }
        let mut cells: HashMap<[i32; 3], CellBounds> = HashMap::new();
        for p in points {
            let p: [f64; 3] = p.coords.into();
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            let b = CellBounds::point(p);
            cells
                .entry(cell_of(&p, voxel_size))
                .and_modify(|c| c.extend(&b))
                .or_insert(b);
        }
        let mut cells: Vec<_> = cells.into_iter().collect();
        cells.sort_unstable_by_key(|c| c.0);
        Self { cells }
    }

    /// The 8 corners of an axis-aligned box as a surface (a box-only observation or a
    /// box-only object, e.g. loaded from `objects.json`, in the extent of an object).
    pub fn from_box(centre: &[f64; 3], size: &[f64; 3], voxel_size: f64) -> Self {
        let corners = (0..8).map(|c: usize| {
            Point3::from(std::array::from_fn::<f64, 3, _>(|k| {
                let sign = if c >> k & 1 == 1 { 0.5 } else { -0.5 };
                centre[k] + sign * size[k].abs()
            }))
        });
        Self::from_points(corners, voxel_size)
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// True without cells.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// The cells and the bounds of their points.
    pub fn cells(&self) -> &[([i32; 3], CellBounds)] {
        &self.cells
    }

    /// `(min, max)` of all points, `None` when empty.
    pub fn bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        bounds_of(self.cells.iter().map(|c| &c.1))
    }
}

fn bounds_of<'a>(cells: impl Iterator<Item = &'a CellBounds>) -> Option<([f64; 3], [f64; 3])> {
    let mut acc: Option<CellBounds> = None;
    for c in cells {
        match &mut acc {
            None => acc = Some(*c),
            Some(a) => a.extend(c),
        }
    }
    acc.map(|a| (a.min, a.max))
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Cell {
    /// Observations with a point of the chosen cluster in the cell.
    hits: u32,
    /// Observations with the cell in view (`>= hits`).
    seen: u32,
    bounds: CellBounds,
}

/// The accumulated surface of one object (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectExtent {
    voxel_size: f64,
    cells: HashMap<[i32; 3], Cell>,
    observations: u32,
    dropped_cells: u64,
}

impl ObjectExtent {
    /// An empty extent on cells of `voxel_size` metres.
    pub fn new(voxel_size: f64) -> Self {
        Self {
            voxel_size,
            cells: HashMap::new(),
            observations: 0,
            dropped_cells: 0,
        }
    }

    /// The cell edge (metres).
    pub fn voxel_size(&self) -> f64 {
        self.voxel_size
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// True without cells.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Observations added (with their weights).
    pub fn observations(&self) -> u32 {
        self.observations
    }

    /// Cells not stored because the extent was full.
    pub fn dropped_cells(&self) -> u64 {
        self.dropped_cells
    }

    /// Every cell: `(cell, hits, seen, bounds of its points)`, in no particular order.
    pub fn cells(&self) -> impl Iterator<Item = ([i32; 3], u32, u32, CellBounds)> + '_ {
        self.cells
            .iter()
            .map(|(k, c)| (*k, c.hits, c.seen, c.bounds))
    }

    /// `(hits, seen)` of the cell containing `p` (`(0, 0)` outside the extent).
    pub fn counts_at(&self, p: &[f64; 3]) -> (u32, u32) {
        self.cells
            .get(&cell_of(p, self.voxel_size))
            .map_or((0, 0), |c| (c.hits, c.seen))
    }

    /// The surface on this extent's grid (resampled through its cells' bounds when it was made
    /// on another grid).
    fn on_grid<'a>(&self, surface: &'a Surface) -> std::borrow::Cow<'a, Surface> {
        if surface_voxel_mismatch(surface, self.voxel_size) {
            let corners = surface.cells.iter().flat_map(|(_, b)| [b.min, b.max]);
            std::borrow::Cow::Owned(Surface::from_points(
                corners.map(Point3::from),
                self.voxel_size,
            ))
        } else {
            std::borrow::Cow::Borrowed(surface)
        }
    }

    /// Adds one observation counting as `weight` observations (1 for a keyframe; an object's
    /// observation count for a box-only object entering an extent): `hits` is the chosen
    /// cluster's surface (its cells count as hits, and seen). `view` tells for a point whether
    /// the observation saw it as part of the object (`Some(true)`: a hit), as something else or
    /// empty space (`Some(false)`: seen), or not at all (`None`); it is asked for the centre of
    /// the points of each known cell not among `hits` (`None`: no other cell was in view).
    pub fn add(
        &mut self,
        hits: &Surface,
        view: Option<ViewClassifier<'_>>,
        weight: u32,
        max_voxels: usize,
    ) {
        let hits = self.on_grid(hits);
        if let Some(view) = view {
            for (key, c) in self.cells.iter_mut() {
                if hits.cells.binary_search_by_key(key, |h| h.0).is_ok() {
                    continue;
                }
                let centre: [f64; 3] =
                    std::array::from_fn(|k| 0.5 * (c.bounds.min[k] + c.bounds.max[k]));
                if let Some(hit) = view(&centre) {
                    c.seen = c.seen.saturating_add(weight);
                    if hit {
                        c.hits = c.hits.saturating_add(weight);
                    }
                }
            }
        }
        for (key, bounds) in &hits.cells {
            self.add_cell(*key, weight, weight, bounds, max_voxels);
        }
        self.observations = self.observations.saturating_add(weight);
    }

    fn add_cell(
        &mut self,
        key: [i32; 3],
        hits: u32,
        seen: u32,
        bounds: &CellBounds,
        max_voxels: usize,
    ) {
        let full = self.cells.len() >= max_voxels;
        match self.cells.get_mut(&key) {
            Some(c) => {
                c.hits = c.hits.saturating_add(hits);
                c.seen = c.seen.saturating_add(seen);
                c.bounds.extend(bounds);
            }
            None if full => self.dropped_cells += 1,
            None => {
                self.cells.insert(
                    key,
                    Cell {
                        hits,
                        seen,
                        bounds: *bounds,
                    },
                );
            }
        }
    }

    /// Moves the extent rigidly by `world_from_world` (a loop correction of the map): each
    /// cell's point bounds move with their centre and the cells are binned anew (counts of
    /// cells that land together add up). The rotation of a cell's own bounds is left out: a
    /// loop turns a map by degrees, which moves the corners of a 4 cm cell by under 2 mm.
    pub fn transform(&mut self, world_from_world: &Isometry3<f64>) {
        let old = std::mem::take(&mut self.cells);
        for (_, cell) in old {
            let centre: [f64; 3] =
                std::array::from_fn(|k| 0.5 * (cell.bounds.min[k] + cell.bounds.max[k]));
            let moved = world_from_world * Point3::from(centre);
            let shift: [f64; 3] = std::array::from_fn(|k| moved[k] - centre[k]);
            let bounds = CellBounds {
                min: std::array::from_fn(|k| cell.bounds.min[k] + shift[k]),
                max: std::array::from_fn(|k| cell.bounds.max[k] + shift[k]),
            };
            let key = cell_of(&[moved.x, moved.y, moved.z], self.voxel_size);
            self.add_cell(key, cell.hits, cell.seen, &bounds, usize::MAX);
        }
    }

    /// Adds another object's extent (two objects found to be one): counts add up. An extent
    /// on another grid enters through its cells' bounds.
    pub fn merge(&mut self, other: &ObjectExtent, max_voxels: usize) {
        let same_grid = (other.voxel_size - self.voxel_size).abs() <= 1e-12 * self.voxel_size;
        let mut keys: Vec<_> = other.cells.keys().copied().collect();
        keys.sort_unstable();
        for key in keys {
            let c = other.cells[&key];
            let (lo, hi) = (
                cell_of(&c.bounds.min, self.voxel_size),
                cell_of(&c.bounds.max, self.voxel_size),
            );
            if same_grid || lo == hi {
                let key = if same_grid { key } else { lo };
                self.add_cell(key, c.hits, c.seen, &c.bounds, max_voxels);
            } else {
                for q in [c.bounds.min, c.bounds.max] {
                    let k = cell_of(&q, self.voxel_size);
                    self.add_cell(k, c.hits, c.seen, &CellBounds::point(q), max_voxels);
                }
            }
        }
        self.observations = self.observations.saturating_add(other.observations);
        self.dropped_cells += other.dropped_cells;
    }

    /// `(min, max)` of the points of the cells with `hits >= min_support`,
    /// `hits >= min_hit_ratio * seen` and `hits >= min_observation_fraction * observations`
    /// of the config, in connected parts holding at least `min_component_fraction` of their
    /// hits (`None` when no cell qualifies).
    pub fn bounds(&self, config: &ExtentConfig) -> Option<([f64; 3], [f64; 3])> {
        let by_observations = config.min_observation_fraction * f64::from(self.observations);
        let qualifying: HashMap<[i32; 3], &Cell> = self
            .cells
            .iter()
            .filter(|(_, c)| {
                let hits = f64::from(c.hits);
                c.hits >= config.min_support.max(1)
                    && hits >= config.min_hit_ratio * f64::from(c.seen)
                    && hits >= by_observations
            })
            .map(|(k, c)| (*k, c))
            .collect();
        if config.min_component_fraction <= 0.0 {
            return bounds_of(qualifying.values().map(|c| &c.bounds));
        }
        // Connected parts (26-neighbourhood), each with its hits and bounds.
        let total: f64 = qualifying.values().map(|c| f64::from(c.hits)).sum();
        let mut visited: std::collections::HashSet<[i32; 3]> = Default::default();
        let mut keys: Vec<[i32; 3]> = qualifying.keys().copied().collect();
        keys.sort_unstable();
        let mut kept: Vec<CellBounds> = Vec::new();
        let mut stack = Vec::new();
        for start in keys {
            if !visited.insert(start) {
                continue;
            }
            stack.push(start);
            let mut hits = 0.0;
            let mut bounds: Option<CellBounds> = None;
            while let Some(k) = stack.pop() {
                let c = qualifying[&k];
                hits += f64::from(c.hits);
                match &mut bounds {
                    None => bounds = Some(c.bounds),
                    Some(b) => b.extend(&c.bounds),
                }
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        for dz in -1..=1 {
                            let n = [k[0] + dx, k[1] + dy, k[2] + dz];
                            if qualifying.contains_key(&n) && visited.insert(n) {
                                stack.push(n);
                            }
                        }
                    }
                }
            }
            if hits >= config.min_component_fraction * total {
                kept.extend(bounds);
            }
        }
        bounds_of(kept.iter())
    }
}

/// True when the surface's cells are not cells of `voxel_size` (a surface made on another
/// grid: some cell's points fall outside the cell of that size).
fn surface_voxel_mismatch(surface: &Surface, voxel_size: f64) -> bool {
    surface
        .cells
        .iter()
        .any(|(key, b)| cell_of(&b.min, voxel_size) != *key || cell_of(&b.max, voxel_size) != *key)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(min_support: u32, min_hit_ratio: f64) -> ExtentConfig {
        ExtentConfig {
            min_support,
            min_hit_ratio,
            min_component_fraction: 0.0,
            ..ExtentConfig::default()
        }
    }

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    #[test]
    fn a_surface_keeps_the_exact_bounds_of_its_points() {
        let s = Surface::from_points(
            [p(0.001, 0.0, 1.0), p(0.019, 0.005, 1.0), p(0.5, 0.1, 1.2)],
            0.02,
        );
        assert_eq!(s.len(), 2);
        assert_eq!(s.bounds(), Some(([0.001, 0.0, 1.0], [0.5, 0.1, 1.2])));
        // The first two share a cell, whose bounds are theirs.
        assert_eq!(s.cells()[0].1.min, [0.001, 0.0, 1.0]);
        assert_eq!(s.cells()[0].1.max, [0.019, 0.005, 1.0]);
        // Non-finite points and bad cell sizes give nothing.
        assert!(Surface::from_points([p(f64::NAN, 0.0, 0.0)], 0.02).is_empty());
        assert!(Surface::from_points([p(0.0, 0.0, 0.0)], 0.0).is_empty());
        let b = Surface::from_box(&[1.0, 2.0, 3.0], &[0.4, 0.2, 0.6], 0.02);
        assert_eq!(b.len(), 8);
        let (lo, hi) = b.bounds().expect("corners");
        for k in 0..3 {
            assert!((lo[k] - [0.8, 1.9, 2.7][k]).abs() < 1e-12);
            assert!((hi[k] - [1.2, 2.1, 3.3][k]).abs() < 1e-12);
        }
    }

    #[test]
    fn views_of_different_faces_add_up_and_occasional_clutter_does_not_count() {
        let face = |f: &dyn Fn(f64, f64) -> Point3<f64>| {
            let mut pts = Vec::new();
            for i in 0..=50 {
                for j in 0..=50 {
                    pts.push(f(-0.5 + i as f64 * 0.02, -0.5 + j as f64 * 0.02));
                }
            }
            pts
        };
        let surface = |pts: &[Point3<f64>]| Surface::from_points(pts.iter().copied(), 0.02);
        // A 1 m cube at the origin: its front face (z = -0.5) seen from two views, its right
        // face (x = 0.5) from a third; a book in front of it (at z = -0.7) is in the box of
        // both front views, and attached to the cube's cluster in the first.
        let front = face(&|a, b| p(a, b, -0.5));
        let right = face(&|a, b| p(0.5, a, b));
        let book = [p(0.0, 0.0, -0.7), p(0.01, 0.01, -0.7)];
        let with_book: Vec<_> = front.iter().chain(&book).copied().collect();
        let mut extent = ObjectExtent::new(0.02);
        // The front views see the front face and the book; the right view sees the right face.
        let front_view = |q: &[f64; 3]| {
            let on_front = (q[2] + 0.5).abs() < 0.03;
            let on_book = (q[2] + 0.7).abs() < 0.03 && q[0].abs() < 0.05 && q[1].abs() < 0.05;
            (on_front || on_book).then_some(on_front)
        };
        let right_view = |q: &[f64; 3]| ((q[0] - 0.5).abs() < 0.03).then_some(true);
        extent.add(&surface(&with_book), Some(&front_view), 1, usize::MAX);
        // One view: the book is part of the object.
        assert_eq!(
            extent.bounds(&cfg(1, 0.5)),
            Some(([-0.5, -0.5, -0.7], [0.5, 0.5, -0.5]))
        );
        assert_eq!(extent.counts_at(&[0.0, 0.0, -0.7]), (1, 1));
        extent.add(&surface(&right), Some(&right_view), 1, usize::MAX);
        extent.add(&surface(&front), Some(&front_view), 1, usize::MAX);
        assert_eq!(extent.counts_at(&[0.0, 0.0, -0.7]), (1, 2));
        assert_eq!(extent.counts_at(&[0.0, 0.0, -0.5]), (2, 2));
        assert_eq!(extent.counts_at(&[0.5, 0.0, 0.0]), (1, 1));
        assert_eq!(extent.observations(), 3);
        // Ratio 0.5 keeps the book (1 of 2); above it the book is out and the right face,
        // seen once and a hit that time, stays: the union of the faces is the cube.
        assert_eq!(
            extent.bounds(&cfg(1, 0.5)),
            Some(([-0.5, -0.5, -0.7], [0.5, 0.5, 0.5]))
        );
        assert_eq!(
            extent.bounds(&cfg(1, 0.6)),
            Some(([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]))
        );
        // Two hits needed: the front face only (and the cells of the right face within the
        // front view's 3 cm of the front face, a hit there too).
        let (lo, hi) = extent.bounds(&cfg(2, 0.0)).expect("cells");
        assert_eq!(lo, [-0.5, -0.5, -0.5]);
        assert!(hi[2] <= -0.46, "{hi:?}");
        // Connected parts: a speck apart from a big part holds a tiny share of the hits.
        let mut parts = ObjectExtent::new(0.02);
        let mut big = face(&|a, b| p(a, b, 0.0));
        big.push(p(2.0, 0.0, 0.0));
        for _ in 0..2 {
            parts.add(&surface(&big), None, 1, usize::MAX);
        }
        let keep_all = ExtentConfig {
            min_component_fraction: 0.0,
            ..cfg(1, 0.5)
        };
        assert_eq!(
            parts.bounds(&keep_all),
            Some(([-0.5, -0.5, 0.0], [2.0, 0.5, 0.0]))
        );
        let by_parts = ExtentConfig {
            min_component_fraction: 0.01,
            ..cfg(1, 0.5)
        };
        assert_eq!(
            parts.bounds(&by_parts),
            Some(([-0.5, -0.5, 0.0], [0.5, 0.5, 0.0]))
        );
        // A bounded extent drops new cells and keeps counting known ones.
        let mut small = ObjectExtent::new(0.02);
        small.add(&surface(&[p(0.0, 0.0, 0.0)]), None, 1, 1);
        small.add(&surface(&[p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0)]), None, 1, 1);
        assert_eq!((small.len(), small.dropped_cells()), (1, 1));
        assert_eq!(small.counts_at(&[0.0, 0.0, 0.0]), (2, 2));
        // Merging adds the counts.
        let mut a = ObjectExtent::new(0.02);
        a.add(&surface(&[p(0.0, 0.0, 0.0)]), None, 1, usize::MAX);
        let mut b = ObjectExtent::new(0.02);
        b.add(
            &surface(&[p(0.001, 0.0, 0.0), p(0.3, 0.0, 0.0)]),
            None,
            2,
            usize::MAX,
        );
        a.merge(&b, usize::MAX);
        assert_eq!(a.observations(), 3);
        assert_eq!(a.counts_at(&[0.0, 0.0, 0.0]), (3, 3));
        assert_eq!(
            a.bounds(&cfg(3, 0.0)),
            Some(([0.0, 0.0, 0.0], [0.001, 0.0, 0.0]))
        );
        assert_eq!(
            a.bounds(&cfg(2, 0.0)),
            Some(([0.0, 0.0, 0.0], [0.3, 0.0, 0.0]))
        );
        // A surface of another grid enters through its cells' bounds.
        let coarse = Surface::from_points([p(0.0, 0.0, 0.0), p(0.09, 0.0, 0.0)], 0.1);
        let mut e = ObjectExtent::new(0.02);
        e.add(&coarse, None, 1, usize::MAX);
        assert_eq!(e.len(), 2);
        assert_eq!(
            e.bounds(&cfg(1, 0.5)),
            Some(([0.0, 0.0, 0.0], [0.09, 0.0, 0.0]))
        );
    }
}
