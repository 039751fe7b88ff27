//! `sg-slam goto` on a run directory written the way the system writes it: an sg-octree OcTree
//! of a room in sg-slam's world frame (the first camera's frame: x right, y down, z forward),
//! projected to the 2D grid with up = -y and saved with `write_map_server` (map.pgm +
//! map.yaml), and sg-semantic's `ObjectDatabase` saved as objects.json.
//!
//! The room (world x, z; the camera 1 m above the floor): x in [-2, 2], z in [-0.5, 4.5]; a wall
//! across z = 2 with a 1.2 m gap at the right end; a chair behind the wall; a tv monitor inside
//! a closed cupboard; nothing else. Every check compares with that geometry.

#[path = "common/goto_room.rs"]
mod goto_room;
use goto_room::{goto, pair_after, write_run_dir, CHAIR_CENTRE, RES, STANDOFF};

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
