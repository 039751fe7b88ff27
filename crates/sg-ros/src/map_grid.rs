//! The 2D occupancy grid in `map`, one grid for the live `nav_msgs/OccupancyGrid` and for the
//! `map.yaml` + `map.pgm` pair that ROS's `map_server` loads.
//!
//! sg-slam's system builds its grid in a *grid frame* (z up, axes of its own: x along the
//! first camera's right, y along its view direction). [`grid_in_map`] re-indexes the cells so
//! that the grid's axes are `map`'s (x forward, y left): the turn between the two frames is a
//! multiple of 90 degrees about the vertical, so the re-indexing is an exact permutation of the
//! cells (any remaining yaw is kept in the origin pose). The result is published as it is and
//! written as it is, so `map_server`'s rules (origin = the `map` pose of the lower-left pixel's
//! outer corner, the PGM's top row the highest y, `negate`, the trinary thresholds) load the
//! same cells at the same places as the live `/map` message.

use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;

use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector3};
use sg_octree::OccupancyGrid2D;

use crate::error::{Result, RosError};

/// A grid whose cell axes are `map`'s horizontal axes (turned by `yaw` about z when the grid
/// frame's turn is not a multiple of 90 degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct MapGrid {
    /// The cells; `grid.origin` is the lower-left corner in the grid's axes, and
    /// `grid.grid_from_world` maps sg-slam's world into them (z: height above the grid's floor).
    pub grid: OccupancyGrid2D,
    /// The `map` pose of the lower-left corner of cell (0, 0) (a turn about z only).
    pub origin_in_map: Isometry3<f64>,
    /// The origin pose's turn about z, radians (0 when the turn was a multiple of 90 degrees).
    pub yaw: f64,
}

/// `grid` (with its `grid_from_world`) in `map`, where `map_from_world` places sg-slam's world.
/// An error when the grid's up axis is not `map`'s z (more than 1e-6 apart).
pub fn grid_in_map(grid: &OccupancyGrid2D, map_from_world: &Isometry3<f64>) -> Result<MapGrid> {
    let map_from_grid = map_from_world * grid.grid_from_world.inverse();
    let up = map_from_grid.rotation * Vector3::z();
    if (up - Vector3::z()).norm() > 1e-6 {
        return Err(RosError::Unsupported(format!(
            "the grid's up axis is ({:.4}, {:.4}, {:.4}) in map, not map's z",
            up.x, up.y, up.z
        )));
    }
    let x_axis = map_from_grid.rotation * Vector3::x();
    let yaw = x_axis.y.atan2(x_axis.x);
    let quarters = (yaw / FRAC_PI_2).round();
    let residual = match yaw - quarters * FRAC_PI_2 {
        r if r.abs() < 1e-9 => 0.0,
        r => r,
    };
    let k = (quarters as i64).rem_euclid(4);
    // Frame A: map's axes turned by `residual`, at the grid's floor height.
    let height = map_from_grid.translation.vector.z;
    let map_from_a = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, height),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), residual),
    );
    let a_from_grid = map_from_a.inverse() * map_from_grid;
    let c = a_from_grid.translation.vector;
    let (w, h, r) = (grid.width, grid.height, grid.resolution);
    let (ox, oy) = (grid.origin.x, grid.origin.y);
    let (wm, hm) = (w as f64 * r, h as f64 * r);
    // Cell (i, j) of `grid` goes to cell `to(i, j)` of the turned grid; its corner follows.
    let (new_w, new_h, corner) = match k {
        0 => (w, h, Point2::new(ox, oy)),
        1 => (h, w, Point2::new(-(oy + hm), ox)),
        2 => (w, h, Point2::new(-(ox + wm), -(oy + hm))),
        _ => (h, w, Point2::new(oy, -(ox + wm))),
    };
    let to = |i: usize, j: usize| -> (usize, usize) {
        match k {
            0 => (i, j),
            1 => (h - 1 - j, i),
            2 => (w - 1 - i, h - 1 - j),
            _ => (j, w - 1 - i),
        }
    };
    let mut turned =
        OccupancyGrid2D::new(r, Point2::new(corner.x + c.x, corner.y + c.y), new_w, new_h)?;
    for j in 0..h {
        for i in 0..w {
            let (ni, nj) = to(i, j);
            turned.cells[nj * new_w + ni] = grid.cells[j * w + i];
        }
    }
    turned.grid_from_world = map_from_a.inverse() * map_from_world;
    let origin_in_map = map_from_a * Isometry3::translation(turned.origin.x, turned.origin.y, 0.0);
    Ok(MapGrid {
        grid: turned,
        origin_in_map,
        yaw: residual,
    })
}

/// The `map.yaml` of `map_server` for `map` and the image `image` (relative to the YAML
/// file): `origin: [x, y, yaw]` the `map` pose of the lower-left pixel's outer corner,
/// `negate: 0`, the trinary thresholds the PGM's values (0 occupied, 254 free, 205 unknown)
/// fall on, and one key map_server ignores: `grid_from_world: [tx, ty, tz, qx, qy, qz, qw]`,
/// the transform from sg-slam's world (the frame of `objects.json`) into the grid's axes, for
/// `sg-slam goto`.
pub fn map_server_yaml(map: &MapGrid, image: &str) -> String {
    let o = map.origin_in_map.translation.vector;
    let t = map.grid.grid_from_world.translation.vector;
    let q = map.grid.grid_from_world.rotation.coords;
    let mut s = String::new();
    let _ = write!(
        s,
        "image: {image}\nmode: trinary\nresolution: {:.6}\norigin: [{:?}, {:?}, {:?}]\n\
         negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n\
         grid_from_world: [{:?}, {:?}, {:?}, {:?}, {:?}, {:?}, {:?}]\n",
        map.grid.resolution, o.x, o.y, map.yaw, t.x, t.y, t.z, q.x, q.y, q.z, q.w
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use sg_octree::GridProjection;

    /// A 3 x 2 grid in the system's frame (up = world -y) with distinct cells.
    fn system_grid() -> OccupancyGrid2D {
        let projection =
            GridProjection::with_up(-Vector3::y(), nalgebra::Point3::new(0.0, 0.4, 0.0))
                .expect("projection");
        let mut grid = OccupancyGrid2D::new(0.5, Point2::new(-1.0, 2.0), 3, 2).expect("grid");
        grid.cells = vec![0, 100, -1, 100, 0, 0];
        grid.grid_from_world = projection.grid_from_world;
        grid
    }

    #[test]
    fn every_cell_keeps_its_place_in_map() {
        let grid = system_grid();
        let map_from_world = crate::map_from_world();
        let map = grid_in_map(&grid, &map_from_world).expect("grid in map");
        assert_eq!(map.yaw, 0.0);
        assert_eq!(map.grid.cells.len(), grid.cells.len());
        // The centre of every cell, carried into map through the original grid frame, falls
        // in the cell of the same value of the turned grid, whose axes are map's.
        for j in 0..grid.height {
            for i in 0..grid.width {
                let world = grid.cell_center_world(i, j, 0.0);
                let in_map = map_from_world * world;
                let corner = map.origin_in_map.translation.vector;
                let (u, v) = (in_map.x - corner.x, in_map.y - corner.y);
                let (ni, nj) = ((u / 0.5).floor() as usize, (v / 0.5).floor() as usize);
                assert_eq!(
                    map.grid.get(ni, nj),
                    grid.get(i, j),
                    "cell ({i}, {j}) -> ({ni}, {nj})"
                );
                // The turned grid's own frame gives the same cell.
                assert_eq!(map.grid.cell_of_world(world), Some((ni, nj)));
                // The height of the floor point is 0 in both grid frames.
                assert!((map.grid.grid_from_world * world).z.abs() < 1e-12);
            }
        }
        // The floor (world y = 0.4, below the camera) is at map z = -0.4.
        assert!((map.origin_in_map.translation.vector.z + 0.4).abs() < 1e-12);
    }

    #[test]
    fn a_grid_already_in_map_axes_is_unchanged_and_a_tilted_one_is_refused() {
        let grid = system_grid();
        let map_from_world = crate::map_from_world();
        let once = grid_in_map(&grid, &map_from_world).expect("once");
        let twice = grid_in_map(&once.grid, &map_from_world).expect("twice");
        assert_eq!(twice.grid.cells, once.grid.cells);
        assert!((twice.grid.origin - once.grid.origin).norm() < 1e-12);
        let mut tilted = grid.clone();
        tilted.grid_from_world = Isometry3::identity();
        let err = grid_in_map(&tilted, &map_from_world).expect_err("tilted");
        assert!(err.to_string().contains("up axis"), "{err}");
    }

    #[test]
    fn a_yaw_that_is_not_a_quarter_turn_stays_in_the_origin() {
        let grid = system_grid();
        let turn = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
        );
        let map_from_world = turn * crate::map_from_world();
        let map = grid_in_map(&grid, &map_from_world).expect("grid in map");
        assert!((map.yaw - 0.3).abs() < 1e-12, "{}", map.yaw);
        let world = grid.cell_center_world(2, 1, 0.0);
        let (i, j) = map.grid.cell_of_world(world).expect("inside");
        assert_eq!(map.grid.get(i, j), grid.get(2, 1));
        // The corner's pose turns by the residual yaw.
        let (_, _, yaw) = map.origin_in_map.rotation.euler_angles();
        assert!((yaw - 0.3).abs() < 1e-12, "{yaw}");
    }
}
