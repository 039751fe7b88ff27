//! `map.yaml` + `map.pgm` as the system writes them (`sg_ros::map_grid`), loaded by an
//! independent Python reader that follows map_server's documented rules
//! (`tests/py/map_server_load.py`), give the live `/map` message (`convert::occupancy_grid`)
//! cell by cell, with its origin; and every cell lands where the system's grid put it in
//! sg-slam's world, for map_server's reading and for `sg-slam goto`'s (`grid_from_world`).

use std::path::Path;
use std::process::Command;

use nalgebra::{Point2, Point3, Vector3};
use sg_octree::{GridProjection, OccupancyGrid2D};
use sg_ros::convert::{self, Frames};
use sg_ros::map_grid::{grid_in_map, map_server_yaml};
use sg_ros::msg::Time;

/// A grid as the system builds it (up = world -y, the floor 1.2 m below the first camera),
/// 7 x 5 cells with every value in a pattern that has no symmetry.
fn system_grid() -> OccupancyGrid2D {
    let projection =
        GridProjection::with_up(-Vector3::y(), Point3::new(0.0, 1.2, 0.0)).expect("projection");
    let mut grid = OccupancyGrid2D::new(0.05, Point2::new(-0.4, 0.35), 7, 5).expect("grid");
    for (k, cell) in grid.cells.iter_mut().enumerate() {
        *cell = match (k * 7 + k / 3) % 5 {
            0 | 3 => 0,
            1 => 100,
            _ => -1,
        };
    }
    grid.grid_from_world = projection.grid_from_world;
    grid
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().expect("number")
}

#[test]
fn map_server_loads_the_cells_and_origin_of_the_live_map_message() {
    let dir = sg_testdata::scratch_dir("map-server-python");
    let grid = system_grid();
    let in_map = grid_in_map(&grid, &sg_ros::map_from_world()).expect("grid in map");
    std::fs::write(dir.join("map.pgm"), in_map.grid.to_pgm_bytes()).expect("map.pgm");
    std::fs::write(dir.join("map.yaml"), map_server_yaml(&in_map, "map.pgm")).expect("map.yaml");
    let message = convert::occupancy_grid(&grid, Time::default(), &Frames::default());

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/map_server_load.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(dir.join("map.yaml"))
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let loaded: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");

    // The same cells, one by one, and the same metadata.
    let data: Vec<i8> = loaded["data"]
        .as_array()
        .expect("data")
        .iter()
        .map(|v| v.as_i64().expect("cell") as i8)
        .collect();
    assert_eq!(
        loaded["width"].as_u64(),
        Some(u64::from(message.info.width))
    );
    assert_eq!(
        loaded["height"].as_u64(),
        Some(u64::from(message.info.height))
    );
    assert_eq!(data.len(), message.data.len());
    for (k, (a, b)) in data.iter().zip(&message.data).enumerate() {
        assert_eq!(a, b, "cell {k}");
    }
    assert!((f(&loaded["resolution"]) - f64::from(message.info.resolution)).abs() < 1e-7);
    let origin = &loaded["origin"];
    let o = message.info.origin;
    assert!((f(&origin[0]) - o.position.x).abs() < 1e-12, "{origin}");
    assert!((f(&origin[1]) - o.position.y).abs() < 1e-12, "{origin}");
    let q = o.orientation;
    let message_yaw = 2.0 * q.z.atan2(q.w);
    assert!((f(&origin[2]) - message_yaw).abs() < 1e-12, "{origin}");
    assert!(
        q.x.abs() < 1e-12 && q.y.abs() < 1e-12,
        "a turn about z only"
    );

    // Every cell of the system's grid, placed in map through the world, is found at its own
    // place in the map map_server loaded.
    let (ox, oy, res) = (f(&origin[0]), f(&origin[1]), f(&loaded["resolution"]));
    let width = loaded["width"].as_u64().expect("width") as usize;
    let map_from_world = sg_ros::map_from_world();
    let mut occupied = 0;
    for j in 0..grid.height {
        for i in 0..grid.width {
            let world = grid.cell_center_world(i, j, 0.0);
            let in_map = map_from_world * world;
            let (ci, cj) = (
                ((in_map.x - ox) / res).floor() as usize,
                ((in_map.y - oy) / res).floor() as usize,
            );
            let value = grid.get(i, j).expect("cell");
            assert_eq!(data[cj * width + ci], value, "cell ({i}, {j})");
            occupied += usize::from(value == 100);
            // The floor lies at map z = -1.2, the origin's height.
            assert!((in_map.z - o.position.z).abs() < 1e-12);
        }
    }
    assert!(occupied > 0 && occupied < grid.cells.len());

    // sg-slam goto reads the same file with its grid_from_world key: the same cells under
    // the same world points.
    let (read, frame) =
        sg_robot::mapio::read_map_with_frame(&dir.join("map.yaml")).expect("goto reads it");
    assert!(frame.is_some(), "the grid_from_world key");
    for j in 0..grid.height {
        for i in 0..grid.width {
            let world = grid.cell_center_world(i, j, 0.3);
            let (ci, cj) = read.cell_of_world(world).expect("inside");
            assert_eq!(read.get(ci, cj), grid.get(i, j), "cell ({i}, {j})");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
