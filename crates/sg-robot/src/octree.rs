//! Placing 3D semantic objects on sg-octree's navigation grid with the grid's own
//! `grid_from_world` transform.

use sg_octree::OccupancyGrid2D;

use crate::mapio::GridPlane;
use crate::nav::NavGoalObject;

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
