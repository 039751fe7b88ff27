//! Inflation of sg-octree's 2D occupancy grid by the robot's footprint, line-of-sight tests and
//! footprint collision checks.
//!
//! # Conventions
//!
//! The grid is sg-octree's [`OccupancyGrid2D`] (ROS `nav_msgs/OccupancyGrid` conventions); the
//! [`GridExt`] trait adds signed cell coordinates and painting. A grid has `width x height` square cells of side `resolution` metres, stored row-major with
//! row 0 at the `origin`: cell `(ix, iy)` is `cells[iy * width + ix]` and covers
//! `[ox + ix r, ox + (ix + 1) r) x [oy + iy r, oy + (iy + 1) r)`, where `origin = (ox, oy)` is the
//! world position of cell (0, 0)'s outer corner. Values: `-1` unknown, `0` free, `100` occupied
//! (values in between are occupancy probabilities in percent). Everything outside the grid is
//! unknown.
//!
//! # Inflation
//!
//! The robot is holonomic and may turn anywhere, so the grid is inflated by the radius of the
//! footprint's bounding circle about the robot's centre (rotation invariant) plus a margin. The
//! margin always includes `resolution / sqrt(2)`: every point of a segment that crosses only free
//! inflated cells is then at least the footprint radius (plus the requested clearance) away from
//! every obstacle, because it lies in a free cell whose centre is farther than the inflation
//! radius from any obstacle.

use nalgebra::{Isometry2, Point2, Vector2};
use parry2d_f64::query;
use parry2d_f64::shape::{Cuboid, Shape};

use crate::kinematics::Pose2;

pub use sg_octree::grid::{FREE, OCCUPIED, UNKNOWN};
pub use sg_octree::OccupancyGrid2D;

/// Errors building grids.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// sg-octree refused the grid (a resolution that is not positive and finite).
    #[error(transparent)]
    Octree(#[from] sg_octree::OctreeError),
    /// The origin is not finite.
    #[error("grid origin ({0}, {1}) is not finite")]
    BadOrigin(f64, f64),
}

/// Robot-side helpers on sg-octree's [`OccupancyGrid2D`] (the one grid type of the workspace):
/// signed cell coordinates (anything outside the grid is `None` / ignored), world-to-cell
/// lookups and painting of boxes and discs (test maps, known furniture).
pub trait GridExt: Sized {
    /// A grid of `width x height` cells all set to `value`, cell (0, 0)'s outer corner at
    /// `origin`, identity `grid_from_world`.
    fn filled(
        resolution: f64,
        origin: [f64; 2],
        width: usize,
        height: usize,
        value: i8,
    ) -> Result<Self, GridError>;

    /// The value of cell `(ix, iy)`, or `None` outside the grid.
    fn value(&self, ix: i64, iy: i64) -> Option<i8>;

    /// Sets cell `(ix, iy)`; cells outside the grid are ignored.
    fn set_value(&mut self, ix: i64, iy: i64, value: i8);

    /// The (possibly out-of-grid) cell containing grid-frame point `(x, y)`.
    fn world_to_cell(&self, x: f64, y: f64) -> (i64, i64);

    /// Grid-frame position of the centre of cell `(ix, iy)` (inside the grid or not).
    fn cell_centre(&self, ix: i64, iy: i64) -> (f64, f64);

    /// Sets every cell whose centre lies in the axis-aligned box `[x0, x1] x [y0, y1]`.
    fn fill_box(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, value: i8) {
        let (lx, hx) = (x0.min(x1), x0.max(x1));
        let (ly, hy) = (y0.min(y1), y0.max(y1));
        let (ax, ay) = self.world_to_cell(lx, ly);
        let (bx, by) = self.world_to_cell(hx, hy);
        for iy in ay..=by {
            for ix in ax..=bx {
                let (cx, cy) = self.cell_centre(ix, iy);
                if cx >= lx && cx <= hx && cy >= ly && cy <= hy {
                    self.set_value(ix, iy, value);
                }
            }
        }
    }

    /// Sets every cell whose centre lies within `radius` of `(x, y)`.
    fn fill_disc(&mut self, x: f64, y: f64, radius: f64, value: i8) {
        let (ax, ay) = self.world_to_cell(x - radius, y - radius);
        let (bx, by) = self.world_to_cell(x + radius, y + radius);
        for iy in ay..=by {
            for ix in ax..=bx {
                let (cx, cy) = self.cell_centre(ix, iy);
                if (cx - x).hypot(cy - y) <= radius {
                    self.set_value(ix, iy, value);
                }
            }
        }
    }
}

impl GridExt for OccupancyGrid2D {
    fn filled(
        resolution: f64,
        origin: [f64; 2],
        width: usize,
        height: usize,
        value: i8,
    ) -> Result<Self, GridError> {
        if !(origin[0].is_finite() && origin[1].is_finite()) {
            return Err(GridError::BadOrigin(origin[0], origin[1]));
        }
        let mut grid =
            OccupancyGrid2D::new(resolution, Point2::new(origin[0], origin[1]), width, height)?;
        grid.cells.fill(value);
        Ok(grid)
    }

    fn value(&self, ix: i64, iy: i64) -> Option<i8> {
        let x = usize::try_from(ix).ok()?;
        let y = usize::try_from(iy).ok()?;
        self.get(x, y)
    }

    fn set_value(&mut self, ix: i64, iy: i64, value: i8) {
        if let (Ok(x), Ok(y)) = (usize::try_from(ix), usize::try_from(iy)) {
            self.set(x, y, value);
        }
    }

    fn world_to_cell(&self, x: f64, y: f64) -> (i64, i64) {
        cell_containing([self.origin.x, self.origin.y], self.resolution, x, y)
    }

    fn cell_centre(&self, ix: i64, iy: i64) -> (f64, f64) {
        centre_of_cell([self.origin.x, self.origin.y], self.resolution, ix, iy)
    }
}

/// The cell containing `(x, y)` in a grid with cell (0, 0)'s outer corner at `origin`.
fn cell_containing(origin: [f64; 2], resolution: f64, x: f64, y: f64) -> (i64, i64) {
    (
        ((x - origin[0]) / resolution).floor() as i64,
        ((y - origin[1]) / resolution).floor() as i64,
    )
}

/// The centre of cell `(ix, iy)` in a grid with cell (0, 0)'s outer corner at `origin`.
fn centre_of_cell(origin: [f64; 2], resolution: f64, ix: i64, iy: i64) -> (f64, f64) {
    (
        origin[0] + (ix as f64 + 0.5) * resolution,
        origin[1] + (iy as f64 + 0.5) * resolution,
    )
}

/// How cell values are read as obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleRule {
    /// A known cell with a value at or above this is an obstacle (ROS map_server's default
    /// occupied threshold 0.65 gives 65).
    pub occupied_at: i8,
    /// Unknown cells (and everything outside the grid) are obstacles.
    pub unknown_is_obstacle: bool,
}

impl Default for ObstacleRule {
    fn default() -> Self {
        Self {
            occupied_at: 65,
            unknown_is_obstacle: true,
        }
    }
}

impl ObstacleRule {
    /// Whether a cell value (or `None`, outside the grid) is an obstacle.
    pub fn is_obstacle(&self, value: Option<i8>) -> bool {
        match value {
            None => self.unknown_is_obstacle,
            Some(v) if v < 0 => self.unknown_is_obstacle,
            Some(v) => v >= self.occupied_at,
        }
    }
}

/// Radius of the smallest circle about the robot's centre (the shape's local origin) that
/// contains `footprint`: `|c| + r` of its local bounding sphere (exact for cuboids and balls
/// centred at the origin).
pub fn footprint_radius(footprint: &dyn Shape) -> f64 {
    let sphere = footprint.compute_local_bounding_sphere();
    sphere.center().coords.norm() + sphere.radius()
}

/// Parameters of [`InflatedGrid::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InflationConfig {
    /// Extra distance kept between the footprint and obstacles, metres (on top of the
    /// always-added `resolution / sqrt(2)`).
    pub clearance: f64,
    /// How cell values are read.
    pub rule: ObstacleRule,
}

impl Default for InflationConfig {
    fn default() -> Self {
        Self {
            clearance: 0.05,
            rule: ObstacleRule::default(),
        }
    }
}

/// A grid of blocked/free cells for the robot's centre: the obstacles grown by the footprint.
#[derive(Debug, Clone, PartialEq)]
pub struct InflatedGrid {
    /// Cell side, metres.
    pub resolution: f64,
    /// World `(x, y)` of cell (0, 0)'s outer corner.
    pub origin: [f64; 2],
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Inflation radius used, metres.
    pub radius: f64,
    blocked: Vec<bool>,
}

impl InflatedGrid {
    /// Inflates `grid` for a robot of shape `footprint` (see the module docs): a cell is blocked
    /// when an obstacle cell (or the outside, if unknown counts as obstacle) comes closer to its
    /// centre than `footprint_radius + clearance + resolution / sqrt(2)`.
    pub fn new(grid: &OccupancyGrid2D, footprint: &dyn Shape, config: InflationConfig) -> Self {
        let radius = footprint_radius(footprint)
            + config.clearance.max(0.0)
            + grid.resolution * std::f64::consts::FRAC_1_SQRT_2;
        Self::with_radius(grid, radius, config.rule)
    }

    /// Inflates `grid` by an explicit `radius` (metres).
    pub fn with_radius(grid: &OccupancyGrid2D, radius: f64, rule: ObstacleRule) -> Self {
        let res = grid.resolution;
        let reach = (radius / res).ceil() as i64 + 1;
        // Offsets of cells whose square comes closer than `radius` to the centre of cell (0,0).
        let square_distance = |d: i64| ((d.abs() as f64 - 0.5).max(0.0)) * res;
        let mut kernel = Vec::new();
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                if square_distance(dx).hypot(square_distance(dy)) < radius {
                    kernel.push((dx, dy));
                }
            }
        }
        let (w, h) = (grid.width as i64, grid.height as i64);
        let mut blocked = vec![false; grid.width * grid.height];
        for iy in 0..h {
            for ix in 0..w {
                if rule.is_obstacle(grid.value(ix, iy)) {
                    for &(dx, dy) in &kernel {
                        let (x, y) = (ix + dx, iy + dy);
                        if x >= 0 && y >= 0 && x < w && y < h {
                            blocked[(y * w + x) as usize] = true;
                        }
                    }
                }
            }
        }
        if rule.unknown_is_obstacle {
            // The outside of the grid is unknown: block cells too close to the border.
            for iy in 0..h {
                for ix in 0..w {
                    let border = ix.min(iy).min(w - 1 - ix).min(h - 1 - iy);
                    if (border as f64 + 0.5) * res < radius {
                        blocked[(iy * w + ix) as usize] = true;
                    }
                }
            }
        }
        Self {
            resolution: res,
            origin: [grid.origin.x, grid.origin.y],
            width: grid.width,
            height: grid.height,
            radius,
            blocked,
        }
    }

    /// Whether the robot's centre may be in cell `(ix, iy)` (false outside the grid).
    pub fn is_free(&self, ix: i64, iy: i64) -> bool {
        ix >= 0
            && iy >= 0
            && (ix as usize) < self.width
            && (iy as usize) < self.height
            && !self.blocked[iy as usize * self.width + ix as usize]
    }

    /// Whether the robot's centre may be at world point `(x, y)`.
    pub fn is_free_at(&self, x: f64, y: f64) -> bool {
        let (ix, iy) = self.world_to_cell(x, y);
        self.is_free(ix, iy)
    }

    /// The (possibly out-of-grid) cell containing world point `(x, y)`.
    pub fn world_to_cell(&self, x: f64, y: f64) -> (i64, i64) {
        cell_containing(self.origin, self.resolution, x, y)
    }

    /// World position of the centre of cell `(ix, iy)`.
    pub fn cell_centre(&self, ix: i64, iy: i64) -> (f64, f64) {
        centre_of_cell(self.origin, self.resolution, ix, iy)
    }

    /// Row-major blocked flags.
    pub fn blocked_cells(&self) -> &[bool] {
        &self.blocked
    }

    /// Whether every cell the segment `a -> b` passes through (including cells only touched at a
    /// corner) is free: the exact cell traversal of Amanatides and Woo.
    pub fn segment_is_free(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        let res = self.resolution;
        let g0 = ((a.0 - self.origin[0]) / res, (a.1 - self.origin[1]) / res);
        let g1 = ((b.0 - self.origin[0]) / res, (b.1 - self.origin[1]) / res);
        if !(g0.0.is_finite() && g0.1.is_finite() && g1.0.is_finite() && g1.1.is_finite()) {
            return false;
        }
        let (mut ix, mut iy) = (g0.0.floor() as i64, g0.1.floor() as i64);
        let (ex, ey) = (g1.0.floor() as i64, g1.1.floor() as i64);
        let (dx, dy) = (g1.0 - g0.0, g1.1 - g0.1);
        let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
        let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
        let next_boundary = |g: f64, i: i64, d: f64| -> f64 {
            if d > 0.0 {
                (i as f64 + 1.0 - g) / d
            } else if d < 0.0 {
                (g - i as f64) / -d
            } else {
                f64::INFINITY
            }
        };
        let mut t_max_x = next_boundary(g0.0, ix, dx);
        let mut t_max_y = next_boundary(g0.1, iy, dy);
        let t_delta_x = if dx != 0.0 {
            1.0 / dx.abs()
        } else {
            f64::INFINITY
        };
        let t_delta_y = if dy != 0.0 {
            1.0 / dy.abs()
        } else {
            f64::INFINITY
        };
        let steps = (ex - ix).abs() + (ey - iy).abs() + 2;
        const EPS: f64 = 1e-12;
        for _ in 0..=steps {
            if !self.is_free(ix, iy) {
                return false;
            }
            if ix == ex && iy == ey {
                return true;
            }
            if t_max_x.min(t_max_y) > 1.0 + EPS {
                return true;
            }
            if (t_max_x - t_max_y).abs() <= EPS {
                // Through a corner: the segment touches both side cells.
                if !self.is_free(ix + step_x, iy) || !self.is_free(ix, iy + step_y) {
                    return false;
                }
                ix += step_x;
                iy += step_y;
                t_max_x += t_delta_x;
                t_max_y += t_delta_y;
            } else if t_max_x < t_max_y {
                ix += step_x;
                t_max_x += t_delta_x;
            } else {
                iy += step_y;
                t_max_y += t_delta_y;
            }
        }
        self.is_free(ex, ey)
    }
}

/// Exact collision test of a footprint against the occupied cells of a grid (each cell a square).
#[derive(Clone)]
pub struct FootprintChecker<'a> {
    grid: &'a OccupancyGrid2D,
    footprint: &'a dyn Shape,
    radius: f64,
    rule: ObstacleRule,
    cell: Cuboid,
}

impl std::fmt::Debug for FootprintChecker<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FootprintChecker")
            .field("radius", &self.radius)
            .field("rule", &self.rule)
            .finish_non_exhaustive()
    }
}

impl<'a> FootprintChecker<'a> {
    /// A checker of `footprint` against the cells of `grid` that `rule` calls obstacles (cells
    /// outside the grid are never obstacles here: they have no extent to test).
    pub fn new(grid: &'a OccupancyGrid2D, footprint: &'a dyn Shape, rule: ObstacleRule) -> Self {
        Self {
            grid,
            footprint,
            radius: footprint_radius(footprint),
            rule,
            cell: Cuboid::new(Vector2::new(grid.resolution / 2.0, grid.resolution / 2.0)),
        }
    }

    /// Whether the footprint at `pose` overlaps (or touches) an obstacle cell.
    pub fn collides(&self, pose: &Pose2) -> bool {
        let robot = pose.to_isometry();
        let (ax, ay) = self
            .grid
            .world_to_cell(pose.x - self.radius, pose.y - self.radius);
        let (bx, by) = self
            .grid
            .world_to_cell(pose.x + self.radius, pose.y + self.radius);
        for iy in ay..=by {
            for ix in ax..=bx {
                let Some(value) = self.grid.value(ix, iy) else {
                    continue;
                };
                if !self.rule.is_obstacle(Some(value)) {
                    continue;
                }
                let (cx, cy) = self.grid.cell_centre(ix, iy);
                let cell = Isometry2::translation(cx, cy);
                // Cuboid-vs-convex intersection is always supported; treat "unsupported" as a hit.
                if query::intersection_test(&robot, self.footprint, &cell, &self.cell)
                    .unwrap_or(true)
                {
                    return true;
                }
            }
        }
        false
    }
}
