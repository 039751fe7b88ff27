//! The sample grid of one detection and its segmentation: background planes, Euclidean
//! connectivity on the grid and occlusion bridges (the steps the [`extract`](crate::extract)
//! module documents).
//!
//! Samples are the back-projected pixels of a stride-`s` grid anchored at pixel 0 (as
//! `sg-pointcloud`'s `DepthProjector` samples), so every sample has a grid cell and the
//! neighbours of a sample in 3D can be found by scanning a window of cells around it instead
//! of a k-d tree.
//!
//! # Exact Euclidean neighbours on the grid
//!
//! For the pinhole back-projection `u = fx x / z + cx`, two points `p`, `q` with
//! `|q - p| < r` have
//!
//! ```text
//! |u_q - u_p| = fx |(q_x - p_x) / q_z + (p_x / p_z)(p_z - q_z) / q_z|
//!             <= fx r sqrt(1 + (p_x / p_z)^2) / (p_z - r)            (Cauchy-Schwarz, q_z > p_z - r)
//! ```
//!
//! and the same with `fy`, `y` for rows. Scanning that many cells around every sample (only
//! forward in raster order, since the relation is symmetric) finds every pair closer than `r`,
//! so the connected components are exactly those of Euclidean clustering (PCL's
//! `EuclideanClusterExtraction`) of the same points.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// No sample in this cell.
pub(crate) const EMPTY: u32 = u32::MAX;

/// The samples of one region on the stride grid.
#[derive(Debug)]
pub(crate) struct SampleGrid {
    /// Grid columns and rows.
    pub cols: usize,
    pub rows: usize,
    /// Pixel of cell (0, 0).
    pub u0: u32,
    pub v0: u32,
    /// Pixel stride.
    pub stride: u32,
    /// Sample index per cell (row-major), [`EMPTY`] without one.
    pub cell: Vec<u32>,
    /// Cell of each sample.
    pub cell_of: Vec<u32>,
    /// Camera-frame points of the samples.
    pub points: Vec<[f32; 3]>,
    /// Raw depth (metres, 0 = none) of every cell's pixel, also where no sample was taken
    /// (dynamic boxes, out of range): the occlusion test needs what is in front.
    pub cell_depth: Vec<f32>,
}

impl SampleGrid {
    /// The grid of the cells whose pixels `(u, v)` satisfy `u_lo <= u < u_hi`,
    /// `v_lo <= v < v_hi`, filled from `(points, pixels)` (pixels on the grid).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        stride: u32,
        (u_lo, u_hi): (u32, u32),
        (v_lo, v_hi): (u32, u32),
        points: Vec<[f32; 3]>,
        pixels: &[[u32; 2]],
        depth: &[u16],
        width: usize,
        depth_factor: f32,
    ) -> Self {
        let u0 = u_lo.div_ceil(stride) * stride;
        let v0 = v_lo.div_ceil(stride) * stride;
        let cols = if u_hi > u0 {
            (u_hi - u0).div_ceil(stride) as usize
        } else {
            0
        };
        let rows = if v_hi > v0 {
            (v_hi - v0).div_ceil(stride) as usize
        } else {
            0
        };
        let mut cell = vec![EMPTY; cols * rows];
        let mut cell_of = Vec::with_capacity(points.len());
        for (i, &[u, v]) in pixels.iter().enumerate() {
            let c = ((u - u0) / stride) as usize;
            let r = ((v - v0) / stride) as usize;
            let k = r * cols + c;
            cell[k] = i as u32;
            cell_of.push(k as u32);
        }
        let mut cell_depth = vec![0.0f32; cols * rows];
        for r in 0..rows {
            let v = (v0 + r as u32 * stride) as usize;
            for c in 0..cols {
                let u = (u0 + c as u32 * stride) as usize;
                if let Some(&d) = depth.get(v * width + u) {
                    cell_depth[r * cols + c] = f32::from(d) / depth_factor;
                }
            }
        }
        Self {
            cols,
            rows,
            u0,
            v0,
            stride,
            cell,
            cell_of,
            points,
            cell_depth,
        }
    }
}

/// Union-find with path halving.
#[derive(Debug)]
pub(crate) struct DisjointSets {
    parent: Vec<u32>,
}

impl DisjointSets {
    pub fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
        }
    }

    pub fn find(&mut self, mut i: u32) -> u32 {
        while self.parent[i as usize] != i {
            let grand = self.parent[self.parent[i as usize] as usize];
            self.parent[i as usize] = grand;
            i = grand;
        }
        i
    }

    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // The smaller root wins: deterministic.
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }
}

fn distance_squared(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

/// Joins, in `sets`, every pair of `active` samples closer than `tolerance` (metres): the
/// exact Euclidean-cluster relation, by the window bound of the module docs.
pub(crate) fn link_euclidean(
    grid: &SampleGrid,
    active: &[bool],
    tolerance: f32,
    fx: f64,
    fy: f64,
    sets: &mut DisjointSets,
) {
    let r2 = tolerance * tolerance;
    let tol = f64::from(tolerance);
    let s = f64::from(grid.stride);
    let max_window = grid.cols.max(grid.rows);
    for (i, p) in grid.points.iter().enumerate() {
        if !active[i] {
            continue;
        }
        let z = f64::from(p[2]);
        let (wc, wr) = if z > tol {
            let ax = f64::from(p[0]) / z;
            let ay = f64::from(p[1]) / z;
            let wc = (fx * tol * (1.0 + ax * ax).sqrt() / ((z - tol) * s)).ceil();
            let wr = (fy * tol * (1.0 + ay * ay).sqrt() / ((z - tol) * s)).ceil();
            ((wc as usize).min(max_window), (wr as usize).min(max_window))
        } else {
            (max_window, max_window)
        };
        let k = grid.cell_of[i] as usize;
        let (r, c) = (k / grid.cols, k % grid.cols);
        let c_lo = c.saturating_sub(wc);
        let c_hi = (c + wc).min(grid.cols - 1);
        for rr in r..=(r + wr).min(grid.rows - 1) {
            let start = if rr == r { c + 1 } else { c_lo };
            let row = &grid.cell[rr * grid.cols..(rr + 1) * grid.cols];
            for &j in &row[start.min(c_hi + 1)..=c_hi] {
                if j == EMPTY || !active[j as usize] {
                    continue;
                }
                if distance_squared(p, &grid.points[j as usize]) < r2 {
                    sets.union(i as u32, j);
                }
            }
        }
    }
}

/// Occlusion bridges: along every grid row and column, an `active` sample `a`, then a run of
/// cells in front of `a` (the first by more than `margin`, all of them nearer than the
/// farther of `a` and `b` by more than `margin`; any surface, also a masked person or an
/// active sample of something in front), then an `active` sample `b` behind the last cell of
/// the run by more than `margin`: `a` and `b` are visible parts of one surface layer seen on
/// both sides of an occluder, and are joined in `sets` when they are closer than `max_gap`
/// (metres) in 3D. A cell without depth, or one behind the run that is not active (visible
/// background between the parts), ends the scan's current candidate; an active sample already
/// joined to `a` (its own surface going on) replaces `a`.
///
/// Call after the Euclidean links, so that "joined to `a`" knows the surfaces.
pub(crate) fn link_occlusion_bridges(
    grid: &SampleGrid,
    active: &[bool],
    margin: f32,
    max_gap: f32,
    sets: &mut DisjointSets,
) {
    let max_gap2 = max_gap * max_gap;
    let scan = |cells: &mut dyn Iterator<Item = usize>, sets: &mut DisjointSets| {
        // The last active sample before the run and its depth.
        let mut last: Option<(u32, f32)> = None;
        // (deepest, latest) depth of the occluding run since `last`.
        let mut run: Option<(f32, f32)> = None;
        for k in cells {
            let j = grid.cell[k];
            let is_active = j != EMPTY && active[j as usize];
            let d = if is_active {
                grid.points[j as usize][2]
            } else {
                grid.cell_depth[k]
            };
            if d <= 0.0 {
                last = None;
                run = None;
                continue;
            }
            let Some((a, za)) = last else {
                if is_active {
                    last = Some((j, d));
                }
                continue;
            };
            if is_active && sets.find(j) == sets.find(a) {
                // The surface of `a` itself goes on (in front of where `a` was, e.g. a table
                // top seen toward its front edge): not an occluder.
                last = Some((j, d));
                run = None;
                continue;
            }
            match run {
                Some((deepest, latest)) if is_active && d > latest + margin => {
                    if deepest < za.max(d) - margin
                        && distance_squared(&grid.points[a as usize], &grid.points[j as usize])
                            < max_gap2
                    {
                        sets.union(a, j);
                    }
                    last = Some((j, d));
                    run = None;
                }
                Some((deepest, _)) if d < za - margin => run = Some((deepest.max(d), d)),
                None if d < za - margin => run = Some((d, d)),
                _ => {
                    last = is_active.then_some((j, d));
                    run = None;
                }
            }
        }
    };
    for r in 0..grid.rows {
        scan(&mut (r * grid.cols..(r + 1) * grid.cols), sets);
    }
    for c in 0..grid.cols {
        scan(&mut (0..grid.rows).map(|r| r * grid.cols + c), sets);
    }
}

/// Joins grid neighbours (the 8 adjacent cells) of `active` samples closer than
/// `factor * s * z / f` (`s * z / f` is the spacing of neighbouring samples on a surface facing
/// the camera; on a surface seen at a grazing angle `g` it is `1 / sin g` times larger), so
/// surfaces seen down to `asin(1 / factor)` stay connected at any stride; never farther
/// than `cap` metres.
pub(crate) fn link_grid_neighbours(
    grid: &SampleGrid,
    active: &[bool],
    (factor, cap): (f32, f32),
    focal: f32,
    sets: &mut DisjointSets,
) {
    let s = grid.stride as f32;
    for (i, p) in grid.points.iter().enumerate() {
        if !active[i] {
            continue;
        }
        let k = grid.cell_of[i] as usize;
        let (r, c) = (k / grid.cols, k % grid.cols);
        let limit = (factor * s * p[2] / focal).min(cap);
        let limit2 = limit * limit;
        let neighbours = [(0isize, 1isize), (1, -1), (1, 0), (1, 1)];
        for (dr, dc) in neighbours {
            let (rr, cc) = (r as isize + dr, c as isize + dc);
            if rr < 0 || cc < 0 || rr as usize >= grid.rows || cc as usize >= grid.cols {
                continue;
            }
            let j = grid.cell[rr as usize * grid.cols + cc as usize];
            if j == EMPTY || !active[j as usize] {
                continue;
            }
            if distance_squared(p, &grid.points[j as usize]) < limit2 {
                sets.union(i as u32, j);
            }
        }
    }
}

/// Smooth-continuation links: along every grid row and column, three consecutive active
/// samples `o, p, q` whose steps agree (`|(q - p) - (p - o)| < tolerance`: one smooth surface,
/// however grazing the view) join `o, p, q` when each step is shorter than `max_step`.
/// A depth discontinuity (an object's edge over the background) changes the step and joins
/// nothing.
pub(crate) fn link_smooth_continuations(
    grid: &SampleGrid,
    active: &[bool],
    tolerance: f32,
    max_step: f32,
    sets: &mut DisjointSets,
) {
    let t2 = tolerance * tolerance;
    let m2 = max_step * max_step;
    let sample = |k: usize| {
        let j = grid.cell[k];
        (j != EMPTY && active[j as usize]).then_some(j)
    };
    let scan = |cells: &mut dyn Iterator<Item = usize>, sets: &mut DisjointSets| {
        let (mut o, mut p): (Option<u32>, Option<u32>) = (None, None);
        for k in cells {
            let q = sample(k);
            if let (Some(o), Some(p), Some(q)) = (o, p, q) {
                let (po, pp, pq) = (
                    grid.points[o as usize],
                    grid.points[p as usize],
                    grid.points[q as usize],
                );
                let a = [pp[0] - po[0], pp[1] - po[1], pp[2] - po[2]];
                let b = [pq[0] - pp[0], pq[1] - pp[1], pq[2] - pp[2]];
                let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let n2 = |v: [f32; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                if n2(d) < t2 && n2(a) < m2 && n2(b) < m2 {
                    sets.union(o, p);
                    sets.union(p, q);
                }
            }
            o = p;
            p = q;
        }
    };
    for r in 0..grid.rows {
        scan(&mut (r * grid.cols..(r + 1) * grid.cols), sets);
    }
    for c in 0..grid.cols {
        scan(&mut (0..grid.rows).map(|r| r * grid.cols + c), sets);
    }
}

/// A plane `n . p = d` with unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Plane {
    pub normal: [f32; 3],
    pub offset: f32,
}

impl Plane {
    fn through(a: &[f32; 3], b: &[f32; 3], c: &[f32; 3]) -> Option<Self> {
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if len.is_nan() || len <= 1e-9 {
            return None;
        }
        let normal = [n[0] / len, n[1] / len, n[2] / len];
        Some(Self {
            normal,
            offset: normal[0] * a[0] + normal[1] * a[1] + normal[2] * a[2],
        })
    }

    /// Distance of a point to the plane.
    pub fn distance(&self, p: &[f32; 3]) -> f32 {
        (self.normal[0] * p[0] + self.normal[1] * p[1] + self.normal[2] * p[2] - self.offset).abs()
    }
}

/// The inlier threshold of a point at depth `z`: `a + b z^2` (depth noise grows with `z^2`).
pub(crate) fn plane_threshold(a: f32, b: f32, z: f32) -> f32 {
    a + b * z * z
}

/// RANSAC planes among the samples `candidates` (indices into `points`), largest first: up to
/// `max_planes` planes of at least `min_inliers` inliers each, each searched among the
/// samples not yet explained by an earlier plane, with `iterations` random triples (seeded).
/// Inliers are within `plane_threshold(a, b, z)` of the plane.
pub(crate) fn ransac_planes(
    points: &[[f32; 3]],
    candidates: &[usize],
    max_planes: usize,
    min_inliers: usize,
    iterations: usize,
    (a, b): (f32, f32),
    seed: u64,
) -> Vec<Plane> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut remaining: Vec<usize> = candidates.to_vec();
    let mut planes = Vec::new();
    // Score on at most this many samples (evenly spaced) to bound the cost.
    const SCORE_SAMPLES: usize = 600;
    while planes.len() < max_planes && remaining.len() >= min_inliers.max(3) {
        let step = remaining.len().div_ceil(SCORE_SAMPLES).max(1);
        let scored: Vec<usize> = remaining.iter().copied().step_by(step).collect();
        let mut best: Option<(usize, Plane)> = None;
        for _ in 0..iterations {
            let i = remaining[rng.random_range(0..remaining.len())];
            let j = remaining[rng.random_range(0..remaining.len())];
            let k = remaining[rng.random_range(0..remaining.len())];
            let Some(plane) = Plane::through(&points[i], &points[j], &points[k]) else {
                continue;
            };
            let count = scored
                .iter()
                .filter(|&&s| {
                    let p = &points[s];
                    plane.distance(p) < plane_threshold(a, b, p[2])
                })
                .count();
            if best.is_none_or(|(c, _)| count > c) {
                best = Some((count, plane));
            }
        }
        let Some((_, plane)) = best else { break };
        let (inliers, rest): (Vec<usize>, Vec<usize>) = remaining.iter().partition(|&&s| {
            let p = &points[s];
            plane.distance(p) < plane_threshold(a, b, p[2])
        });
        if inliers.len() < min_inliers {
            break;
        }
        planes.push(plane);
        remaining = rest;
    }
    planes
}

/// Cell ranges of a pixel interval `[lo, hi)` on one grid axis (origin `o`, stride `s`,
/// `n` cells): the cells whose pixel lies in it.
pub(crate) fn cell_range(lo: f64, hi: f64, o: u32, s: u32, n: usize) -> std::ops::Range<usize> {
    let to_cell = |x: f64| {
        let c = ((x - f64::from(o)) / f64::from(s)).ceil();
        c.clamp(0.0, n as f64) as usize
    };
    to_cell(lo)..to_cell(hi)
}

/// How a set of samples meets the border of a box, per side (left, right, top, bottom):
/// `(border, continuing)` where `border` counts the set's samples (`is_member`) in the
/// outermost `border_cells` cells of the box on that side that have valid samples outward
/// (a sample whose outward band shows nothing, masked or invalid depth, is no evidence either
/// way) and `continuing` those of them for
/// which `continues(sample, band)` holds, `band` being the valid samples of the sample's row
/// (left and right sides) or column (top and bottom) in the band of cells outward of that
/// side, nearest to the box first: the set goes on beyond the box there.
///
/// `box_cells` are the box's `(columns, rows)`; `bands` are the outward bands' cell ranges
/// `(left, right, top, bottom)` (empty where the image ends: that side is not counted).
pub(crate) fn border_continuation(
    grid: &SampleGrid,
    is_member: &dyn Fn(usize) -> bool,
    continues: &dyn Fn(usize, &[usize]) -> bool,
    (box_cols, box_rows): (std::ops::Range<usize>, std::ops::Range<usize>),
    border_cells: usize,
    bands: [std::ops::Range<usize>; 4],
) -> [(usize, usize); 4] {
    let sample_at = |r: usize, c: usize| {
        let j = grid.cell[r * grid.cols + c];
        (j != EMPTY).then_some(j as usize)
    };
    let mut out = [(0usize, 0usize); 4];
    let [left, right, top, bottom] = bands;
    let near = |range: &std::ops::Range<usize>, x: usize, low_side: bool| {
        if low_side {
            x < range.start + border_cells
        } else {
            x + border_cells >= range.end
        }
    };
    let mut band: Vec<usize> = Vec::new();
    for r in box_rows.clone() {
        for c in box_cols.clone() {
            let Some(j) = sample_at(r, c) else { continue };
            if !is_member(j) {
                continue;
            }
            let sides = [
                near(&box_cols, c, true) && !left.is_empty(),
                near(&box_cols, c, false) && !right.is_empty(),
                near(&box_rows, r, true) && !top.is_empty(),
                near(&box_rows, r, false) && !bottom.is_empty(),
            ];
            for (side, &on_side) in sides.iter().enumerate() {
                if !on_side {
                    continue;
                }
                band.clear();
                // Outward order: the left and top bands run toward lower indices.
                match side {
                    0 => band.extend(left.clone().rev().filter_map(|cc| sample_at(r, cc))),
                    1 => band.extend(right.clone().filter_map(|cc| sample_at(r, cc))),
                    2 => band.extend(top.clone().rev().filter_map(|rr| sample_at(rr, c))),
                    _ => band.extend(bottom.clone().filter_map(|rr| sample_at(rr, c))),
                }
                // Nothing seen outward (masked, invalid or out-of-range depth): no evidence
                // either way, the sample does not count.
                if band.is_empty() {
                    continue;
                }
                out[side].0 += 1;
                if continues(j, &band) {
                    out[side].1 += 1;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_links_equal_brute_force_euclidean_clusters() {
        // A random-ish 2.5D scene: three depth layers with steps, on a 40 x 30 grid.
        let (w, h, fx) = (40usize, 30usize, 50.0f64);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut points = Vec::new();
        let mut pixels = Vec::new();
        let mut depth = vec![0u16; w * h];
        for v in 0..h {
            for u in 0..w {
                if rng.random::<f64>() < 0.1 {
                    continue;
                }
                let z = 1.0 + 0.3 * ((u / 13 + v / 11) % 3) as f64 + 0.01 * rng.random::<f64>();
                depth[v * w + u] = (z * 1000.0) as u16;
                let z = f64::from(depth[v * w + u]) / 1000.0;
                points.push([
                    ((u as f64 - 20.0) * z / fx) as f32,
                    ((v as f64 - 15.0) * z / fx) as f32,
                    z as f32,
                ]);
                pixels.push([u as u32, v as u32]);
            }
        }
        let n = points.len();
        let grid = SampleGrid::new(
            1,
            (0, w as u32),
            (0, h as u32),
            points.clone(),
            &pixels,
            &depth,
            w,
            1000.0,
        );
        for tol in [0.021f32, 0.05, 0.2] {
            let mut sets = DisjointSets::new(n);
            link_euclidean(&grid, &vec![true; n], tol, fx, fx, &mut sets);
            let mut brute = DisjointSets::new(n);
            for i in 0..n {
                for j in i + 1..n {
                    if distance_squared(&points[i], &points[j]) < tol * tol {
                        brute.union(i as u32, j as u32);
                    }
                }
            }
            for i in 0..n as u32 {
                assert_eq!(sets.find(i), brute.find(i), "tolerance {tol}, sample {i}");
            }
        }
    }

    #[test]
    fn ransac_finds_the_two_planes_of_a_corner() {
        // Floor y = 1 and wall z = 3, 20 x 20 samples each, plus 30 scattered points.
        let mut points = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                points.push([i as f32 * 0.05, 1.0, 2.0 + j as f32 * 0.05]);
                points.push([i as f32 * 0.05, j as f32 * 0.05 - 0.5, 3.0]);
            }
        }
        for k in 0..30 {
            points.push([
                0.37 * k as f32 % 1.0,
                0.53 * k as f32 % 0.9,
                1.0 + 0.07 * k as f32,
            ]);
        }
        let all: Vec<usize> = (0..points.len()).collect();
        let planes = ransac_planes(&points, &all, 3, 50, 200, (0.005, 0.0), 1);
        assert_eq!(planes.len(), 2);
        let mut normals: Vec<[i32; 3]> = planes
            .iter()
            .map(|p| p.normal.map(|x| x.abs().round() as i32))
            .collect();
        normals.sort();
        assert_eq!(normals, vec![[0, 0, 1], [0, 1, 0]]);
    }
}
