//! The room of the `goto` tests, written as a run directory the way the system writes it (see
//! `goto_cli.rs`), and `sg-slam goto` run on it.
#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

use nalgebra::{Point3, Vector3};
use sg_octree::{GridProjection, OcTree, OccupancyGrid2D};
use sg_robot::mapio::{database_with_objects, KnownObject};

pub const RES: f64 = 0.1;
/// World y of the floor (y points down; the camera is 1 m above the floor).
pub const FLOOR_Y: f64 = 1.0;
pub const CHAIR_CENTRE: [f64; 3] = [-1.0, 0.75, 3.2];
pub const CHAIR_SIZE: [f64; 3] = [0.4, 0.5, 0.4];
pub const STANDOFF: f64 = 0.5;

/// Whether world `(x, z)` at height `h` above the floor is inside an obstacle.
pub fn solid(x: f64, z: f64, h: f64) -> bool {
    let wall = (1.95..=2.05).contains(&z) && x <= 0.8;
    let chair = (x - CHAIR_CENTRE[0]).abs() <= CHAIR_SIZE[0] / 2.0
        && (z - CHAIR_CENTRE[2]).abs() <= CHAIR_SIZE[2] / 2.0
        && h <= CHAIR_SIZE[1];
    // A closed cupboard: walls around x in [0.9, 2.0], z in [3.2, 4.5].
    let cupboard =
        ((0.85..=0.95).contains(&x) && z >= 3.15) || ((3.15..=3.25).contains(&z) && x >= 0.85);
    let outer = x.abs() >= 1.95 || z >= 4.45 || z <= -0.45;
    wall || chair || cupboard || outer
}

/// Writes map.pgm, map.yaml and objects.json to `dir` as the system does.
pub fn write_run_dir(dir: &Path) -> OccupancyGrid2D {
    let mut tree = OcTree::new(RES).expect("tree");
    let cells = |lo: f64, hi: f64| {
        let n = ((hi - lo) / RES).round() as i64;
        (0..n).map(move |k| lo + (k as f64 + 0.5) * RES)
    };
    for x in cells(-2.0, 2.0) {
        for z in cells(-0.5, 4.5) {
            // The floor (occupied, below the obstacle band: ground).
            tree.update_node(Point3::new(x, FLOOR_Y + 0.5 * RES, z), true);
            for h in cells(0.0, 1.5) {
                let occupied = solid(x, z, h);
                tree.update_node(Point3::new(x, FLOOR_Y - h, z), occupied);
            }
        }
    }
    // As src/system does: up = -y, heights measured from the floor.
    let projection =
        GridProjection::with_up(-Vector3::y(), Point3::new(0.0, FLOOR_Y, 0.0)).expect("up");
    let (grid, _) = OccupancyGrid2D::from_map(&tree, &projection).expect("grid");
    grid.write_map_server(dir.join("map")).expect("map");
    let known = |class: &str, centre, size| KnownObject {
        class: class.into(),
        centre,
        size,
    };
    database_with_objects(&[
        known("chair", CHAIR_CENTRE, CHAIR_SIZE),
        known("tvmonitor", [1.5, 0.3, 4.0], [0.6, 0.4, 0.1]),
    ])
    .save(&dir.join("objects.json"))
    .expect("objects.json");
    grid
}

pub fn goto(dir: &Path, object: &str, extra: &[&str]) -> (bool, String, String) {
    goto_with(
        Command::new(env!("CARGO_BIN_EXE_sg-slam")),
        dir,
        object,
        extra,
    )
}

/// [`goto`] with `command` (the sg-slam binary with an environment set up).
pub fn goto_with(
    mut command: Command,
    dir: &Path,
    object: &str,
    extra: &[&str],
) -> (bool, String, String) {
    let output = command
        .arg("goto")
        .arg("--map")
        .arg(dir)
        .args(["--object", object])
        .args(extra)
        .output()
        .expect("run sg-slam");
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// The two numbers after `marker` in `text`, as in "stand at (1.234, -0.500)".
pub fn pair_after(text: &str, marker: &str) -> (f64, f64) {
    let rest = &text[text.find(marker).expect(marker) + marker.len()..];
    let inner = &rest[..rest.find(')').expect(")")];
    let mut numbers = inner
        .split(',')
        .map(|v| v.trim().parse::<f64>().expect("number"));
    (numbers.next().expect("x"), numbers.next().expect("y"))
}
