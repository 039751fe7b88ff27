//! `sg-slam goto` on a run directory written the way the system writes it: an sg-octree OcTree
//! of a room in sg-slam's world frame (the first camera's frame: x right, y down, z forward),
//! projected to the 2D grid with up = -y and saved with `write_map_server` (map.pgm +
//! map.yaml), and sg-semantic's `ObjectDatabase` saved as objects.json.
//!
//! The room (world x, z; the camera 1 m above the floor): x in [-2, 2], z in [-0.5, 4.5]; a wall
//! across z = 2 with a 1.2 m gap at the right end; a chair behind the wall; a tv monitor inside
//! a closed cupboard; nothing else. Every check compares with that geometry.

use std::path::Path;
use std::process::Command;

use nalgebra::{Point3, Vector3};
use sg_octree::{GridProjection, OcTree, OccupancyGrid2D};
use sg_robot::mapio::{database_with_objects, KnownObject};

const RES: f64 = 0.1;
/// World y of the floor (y points down; the camera is 1 m above the floor).
const FLOOR_Y: f64 = 1.0;
const CHAIR_CENTRE: [f64; 3] = [-1.0, 0.75, 3.2];
const CHAIR_SIZE: [f64; 3] = [0.4, 0.5, 0.4];
const STANDOFF: f64 = 0.5;

/// Whether world `(x, z)` at height `h` above the floor is inside an obstacle.
fn solid(x: f64, z: f64, h: f64) -> bool {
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
fn write_run_dir(dir: &Path) -> OccupancyGrid2D {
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

fn goto(dir: &Path, object: &str, extra: &[&str]) -> (bool, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_sg-slam"))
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
fn pair_after(text: &str, marker: &str) -> (f64, f64) {
    let rest = &text[text.find(marker).expect(marker) + marker.len()..];
    let inner = &rest[..rest.find(')').expect(")")];
    let mut numbers = inner
        .split(',')
        .map(|v| v.trim().parse::<f64>().expect("number"));
    (numbers.next().expect("x"), numbers.next().expect("y"))
}

#[test]
fn goto_plans_and_drives_to_the_chair_of_a_system_run_directory() {
    let dir = sg_testdata::scratch_dir("goto_cli");
    let grid = write_run_dir(&dir);
    // The grid frame is world (x, z): the room spans x in [-2, 2], y in [-0.5, 4.5].
    assert!(
        grid.origin.x <= -1.9 && grid.origin.y <= -0.4,
        "{:?}",
        grid.origin
    );
    let plot = dir.join("path.svg");
    let (ok, out, err) = goto(
        &dir,
        "chair",
        &["--sim", "--plot", plot.to_str().expect("utf-8 path")],
    );
    assert!(ok, "stdout:\n{out}\nstderr:\n{err}");
    assert!(
        out.contains("2 confirmed objects (0 unconfirmed ignored)"),
        "{out}"
    );
    // The default start is the first camera: grid (0, 0), facing world +z = grid +y.
    assert!(
        out.contains("start: (0.000, 0.000), heading 90.0 deg"),
        "{out}"
    );
    assert!(out.contains("goal: chair #0 at (-1.000, 3.200)"), "{out}");
    // The goal is on the standoff ring of the chair's footprint (x, z) = (0.4, 0.4), to within
    // the ring band of 0.75 cells.
    let (sx, sy) = pair_after(&out, "stand at (");
    let ring = 0.5 * 0.4_f64.hypot(0.4) + STANDOFF;
    let distance = (sx - CHAIR_CENTRE[0]).hypot(sy - CHAIR_CENTRE[2]);
    assert!(
        (distance - ring).abs() <= 0.75 * RES + 1e-3,
        "{distance} vs {ring}"
    );
    // The wall forces the path through the gap (x > 0.8 at z = 2).
    let waypoints: Vec<(f64, f64)> = out
        .lines()
        .filter(|l| {
            l.trim_start()
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_digit())
        })
        .filter_map(|l| l.split_once(": (").map(|(_, r)| r.trim_end_matches(')')))
        .map(|r| {
            let (x, y) = r.split_once(", ").expect("x, y");
            (x.parse().expect("x"), y.parse().expect("y"))
        })
        .collect();
    assert!(waypoints.len() >= 3, "{out}");
    assert!(
        waypoints
            .iter()
            .any(|&(x, y)| x > 0.8 && (1.0..=3.0).contains(&y)),
        "{out}"
    );
    assert!(out.contains("sim: arrived"), "{out}");
    assert!(out.contains(" 0 colliding poses"), "{out}");
    assert!(std::fs::read_to_string(&plot)
        .expect("plot")
        .contains("<svg"));

    // The tv monitor is inside a closed cupboard: a typed "no path", non-zero exit.
    let (ok, out, err) = goto(&dir, "tvmonitor", &[]);
    assert!(!ok, "{out}");
    assert!(err.contains("no path to class \"tvmonitor\""), "{err}");
    // A class that is not in the map.
    let (ok, _, err) = goto(&dir, "sofa", &[]);
    assert!(!ok);
    assert!(err.contains("no object matches class \"sofa\""), "{err}");
}
