//! Adapters from sg-octree's navigation grid: its `OccupancyGrid2D` has the same ROS conventions
//! as [`OccupancyGrid`] (row-major, row 0 at the origin, -1/0/100), plus the `grid_from_world`
//! transform that places 3D semantic objects on it.

use sg_octree::OccupancyGrid2D;

use crate::grid::OccupancyGrid;
use crate::mapio::GridPlane;
use crate::nav::NavGoalObject;

impl From<&OccupancyGrid2D> for OccupancyGrid {
    /// Copies the cells; values outside -1..=100 (never written by sg-octree) become unknown.
    fn from(grid: &OccupancyGrid2D) -> Self {
        OccupancyGrid {
            resolution: grid.resolution,
            origin: [grid.origin.x, grid.origin.y],
            width: grid.width,
            height: grid.height,
            cells: grid
                .cells
                .iter()
                .map(|&v| if (-1..=100).contains(&v) { v } else { -1 })
                .collect(),
        }
    }
}

/// The grid plane of an sg-octree grid: its `grid_from_world` transform.
pub fn grid_plane(grid: &OccupancyGrid2D) -> GridPlane {
    GridPlane::Transform(grid.grid_from_world)
}

/// A navigation goal from a 3D object (world centre and axis-aligned world size), placed on an
/// sg-octree grid with its `grid_from_world`.
pub fn goal_object(
    grid: &OccupancyGrid2D,
    id: u64,
    class: &str,
    centre: [f64; 3],
    size: [f64; 3],
) -> NavGoalObject {
    let plane = grid_plane(grid);
    NavGoalObject {
        id,
        class: class.to_string(),
        centre_xy: plane.project(centre),
        size_xy: plane.project_size(size),
    }
}
