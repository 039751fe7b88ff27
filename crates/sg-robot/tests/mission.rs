//! The run-directory mission (`sg-slam goto`'s library side) on files written in the ROS
//! map_server format.

use sg_robot::grid::{GridExt, OccupancyGrid2D, FREE, OCCUPIED, UNKNOWN};
use sg_robot::mapio::{
    database_with_objects, read_map, read_map_with_frame, write_map, write_map_with_frame,
    GridPlane, KnownObject,
};
use sg_robot::mission::{goto, GotoError, GotoOptions, SimOptions, UnknownPolicy};
use sg_robot::nav::PlanError;
use sg_robot::Pose2;

fn room() -> OccupancyGrid2D {
    let mut grid = OccupancyGrid2D::filled(0.05, [-1.0, -2.0], 120, 100, FREE).expect("grid");
    grid.fill_box(-1.0, -2.0, 5.0, -1.9, OCCUPIED);
    grid.fill_box(-1.0, 2.9, 5.0, 3.0, OCCUPIED);
    grid.fill_box(1.5, -2.0, 1.6, 1.5, OCCUPIED); // a wall with a gap at the top
    grid.fill_box(3.3, 0.3, 3.7, 0.7, OCCUPIED); // the chair
    grid.fill_box(4.5, 2.5, 5.0, 3.0, UNKNOWN);
    grid
}

/// `objects.json` as sg-semantic writes it: a chair (id 0) and a tv (id 1), both confirmed,
/// plus a bottle seen once (unconfirmed, id 2).
fn write_objects(dir: &std::path::Path) {
    let known = |class: &str, centre, size| KnownObject {
        class: class.into(),
        centre,
        size,
    };
    let mut database = database_with_objects(&[
        known("chair", [3.5, -0.4, 0.5], [0.4, 0.8, 0.4]),
        known("tvmonitor", [-0.5, -1.0, 2.5], [0.6, 0.4, 0.1]),
    ]);
    let bottle = sg_semantic::ObjectObservation {
        class: "bottle".into(),
        score: 0.5,
        centre: nalgebra::Point3::new(0.0, -0.5, 0.0),
        size: nalgebra::Vector3::new(0.1, 0.2, 0.1),
        n_points: 100,
        similarity: 1.0,
        second_similarity: 0.0,
        stride: 1,
    };
    database.integrate(9, &[bottle]);
    database
        .save(&dir.join("objects.json"))
        .expect("objects.json");
}

#[test]
fn map_files_round_trip_in_map_server_format() {
    let dir = tempfile::tempdir().expect("tempdir");
    let grid = room();
    let yaml = write_map(&grid, dir.path(), "map").expect("write");
    let (back, frame) = read_map_with_frame(&yaml).expect("read");
    assert_eq!(back, grid);
    assert_eq!(frame, None, "sg-octree's writer has no grid_from_world key");
    // The image's top row is the grid's last row: the unknown corner is top right in the PGM.
    let pgm = std::fs::read(dir.path().join("map.pgm")).expect("pgm");
    let header = pgm.len() - 120 * 100;
    assert_eq!(pgm[header + 119], 205);
    assert_eq!(pgm[header + 50 * 120], 254);
    // With the optional key, the transform round-trips exactly.
    let mut framed = grid.clone();
    framed.grid_from_world = nalgebra::Isometry3::new(
        nalgebra::Vector3::new(0.1, -0.2, 1.5),
        nalgebra::Vector3::new(-std::f64::consts::FRAC_PI_2, 0.0, 0.3),
    );
    let yaml = write_map_with_frame(&framed, dir.path(), "framed").expect("write");
    let (back, frame) = read_map_with_frame(&yaml).expect("read");
    let frame = frame.expect("grid_from_world key");
    assert!(
        (frame.to_matrix() - framed.grid_from_world.to_matrix())
            .abs()
            .max()
            < 1e-15
    );
    assert_eq!(back.grid_from_world, frame);
    assert_eq!(back.cells, framed.cells);
}

#[test]
fn goto_drives_to_the_chair_and_plots() {
    let dir = tempfile::tempdir().expect("tempdir");
    write_map(&room(), dir.path(), "map").expect("write");
    write_objects(dir.path());
    let plot = dir.path().join("path.png");
    let options = GotoOptions {
        run_dir: dir.path().to_path_buf(),
        object: "chair".into(),
        start: Some(Pose2::new(0.0, -1.0, 0.0)),
        snap_start: 0.0,
        standoff: 0.5,
        footprint: [0.4, 0.3],
        plane: Some(GridPlane::XZ),
        sim: Some(SimOptions {
            seed: 3,
            slip: 0.02,
            noise: 0.05,
        }),
        plot: Some(plot.clone()),
        unknown: UnknownPolicy::default(),
        max_extra_standoff: 0.0,
    };
    let report = goto(&options).expect("goto");
    // A path through known free cells exists: unknown cells are not needed.
    assert!(!report.unknown_allowed);
    assert_eq!(report.unknown_share, 0.0);
    assert_eq!((report.object_count, report.unconfirmed_objects), (2, 1));
    assert_eq!(report.plan.object.id, 0);
    // XZ plane: the chair's grid centre is (x, z) = (3.5, 0.5).
    assert_eq!(report.plan.object.centre_xy, [3.5, 0.5]);
    let sim = report.sim.expect("simulated");
    assert!(sim.arrived);
    assert!(sim.position_error < 0.1, "{}", sim.position_error);
    assert_eq!(sim.colliding_poses, 0);
    // The wall forces the path through the gap above y = 1.5.
    assert!(report.plan.path.iter().any(|&(_, y)| y > 1.5));
    let png = std::fs::read(&plot).expect("plot written");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // SVG too, and the id query finds the same object.
    let svg = dir.path().join("path.svg");
    let by_id = GotoOptions {
        object: "0".into(),
        sim: None,
        plot: Some(svg.clone()),
        ..options.clone()
    };
    assert_eq!(goto(&by_id).expect("by id").plan.goal, report.plan.goal);
    assert!(std::fs::read_to_string(&svg).expect("svg").contains("<svg"));
    // Closing the gap leaves no path: a typed answer.
    let mut closed = room();
    closed.fill_box(1.5, -2.0, 1.6, 3.0, OCCUPIED);
    write_map(&closed, dir.path(), "map").expect("write");
    match goto(&GotoOptions {
        plot: None,
        ..options
    }) {
        Err(GotoError::Plan(PlanError::NoPath { .. })) => {}
        other => panic!("expected no path, got {other:?}"),
    }
}

#[test]
fn bad_files_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let yaml = dir.path().join("map.yaml");
    std::fs::write(
        &yaml,
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    )
    .expect("yaml");
    std::fs::write(dir.path().join("map.pgm"), b"P5\n10 10\n255\n\x00\x00").expect("pgm");
    let error = read_map(&yaml).expect_err("truncated raster").to_string();
    assert!(
        error.contains("map.pgm") && error.contains("truncated"),
        "{error}"
    );
    // A YAML the reader refuses, with an error naming map.yaml and the key's problem.
    let refused = |text: &str, word: &str| {
        std::fs::write(&yaml, text).expect("yaml");
        let error = read_map(&yaml).expect_err(word).to_string();
        assert!(
            error.contains("map.yaml") && error.contains(word),
            "{error}"
        );
    };
    refused(
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n",
        "yaw",
    );
    refused(
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: scale\n",
        "scale",
    );
    refused(
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\ngrid_from_world: [1, 2]\n",
        "grid_from_world",
    );
    // A key of the wrong type and a YAML syntax error name the line.
    refused(
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\ngrid_from_world: {a: 1}\n",
        "line 4",
    );
    refused(
        "image: map.pgm\nresolution: 0.05\nmode: [trinary\norigin: [0, 0, 0]\n",
        "invalid map YAML",
    );
    // sg-semantic's file with the centre key misspelt.
    write_objects(dir.path());
    let text = std::fs::read_to_string(dir.path().join("objects.json")).expect("json");
    std::fs::write(
        dir.path().join("objects.json"),
        text.replace("\"centre\"", "\"center\""),
    )
    .expect("json");
    let error = sg_robot::mapio::read_objects(&dir.path().join("objects.json"), GridPlane::XY)
        .expect_err("no centre")
        .to_string();
    assert!(
        error.contains("objects.json") && error.contains("centre"),
        "{error}"
    );
}

#[test]
fn sg_octree_grids_plan_and_place_objects_with_their_frame() {
    use nalgebra::{Point2, Point3, Vector3};
    use sg_octree::GridProjection;
    let mut octree_grid = OccupancyGrid2D::new(0.1, Point2::new(-2.0, -1.0), 40, 30).expect("grid");
    assert!(octree_grid.set(5, 7, 100));
    assert!(octree_grid.set(6, 7, 0));
    // sg-slam's world is a camera frame (y down): up = -y, floor 1 m below the first camera.
    let projection =
        GridProjection::with_up(-Vector3::y(), Point3::new(0.0, 1.0, 0.0)).expect("up");
    octree_grid.grid_from_world = projection.grid_from_world;
    // The robot's signed cell access reads the same cells (outside is None).
    assert_eq!(octree_grid.value(5, 7), Some(100));
    assert_eq!(octree_grid.value(6, 7), Some(0));
    assert_eq!(octree_grid.value(0, 0), Some(-1));
    assert_eq!(octree_grid.value(-1, 0), None);
    assert_eq!(octree_grid.value(40, 0), None);
    assert_eq!(octree_grid.world_to_cell(-1.45, -0.25), (5, 7));
    let (cx, cy) = octree_grid.cell_centre(5, 7);
    let centre = octree_grid.cell_center(5, 7);
    assert_eq!((cx, cy), (centre.x, centre.y));
    // A chair 2 m in front of and 0.5 m right of the first camera, 0.6 m above the floor.
    let chair =
        sg_robot::octree::goal_object(&octree_grid, 4, "chair", [0.5, 0.4, 2.0], [0.4, 0.8, 0.6]);
    let p = octree_grid.grid_from_world * Point3::new(0.5, 0.4, 2.0);
    assert!((chair.centre_xy[0] - p.x).abs() < 1e-12 && (chair.centre_xy[1] - p.y).abs() < 1e-12);
    // With up = -y the grid plane is spanned by world x and z: the footprint is (x, z) = (0.4, 0.6).
    assert!(
        (chair.size_xy[0] - 0.4).abs() < 1e-9 && (chair.size_xy[1] - 0.6).abs() < 1e-9,
        "{:?}",
        chair.size_xy
    );
    // ... and the world point's height above the floor is 1 - 0.4 = 0.6 m.
    assert!((p.z - 0.6).abs() < 1e-9);
}

/// The chair stands in space the map never observed (unknown all around it, as behind a desk
/// that hid it from the camera): with unknown cells as obstacles no standoff cell is free; the
/// default policy plans through unknown cells and says how much of the path is unknown.
#[test]
fn a_chair_in_unobserved_space_is_reached_through_unknown_cells() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut grid = room();
    grid.fill_box(2.4, -0.6, 4.6, 1.6, UNKNOWN);
    grid.fill_box(3.3, 0.3, 3.7, 0.7, OCCUPIED);
    write_map(&grid, dir.path(), "map").expect("write");
    write_objects(dir.path());
    let options = GotoOptions {
        run_dir: dir.path().to_path_buf(),
        object: "chair".into(),
        start: Some(Pose2::new(0.0, -1.0, 0.0)),
        snap_start: 0.0,
        standoff: 0.5,
        footprint: [0.4, 0.3],
        plane: Some(GridPlane::XZ),
        sim: None,
        plot: None,
        unknown: UnknownPolicy::Obstacle,
        max_extra_standoff: 0.0,
    };
    match goto(&options) {
        Err(GotoError::Plan(PlanError::NoPath { reasons, .. })) => {
            assert_eq!(reasons.len(), 1);
            assert!(reasons[0].1.explain().contains("standoff"));
        }
        other => panic!("expected no path, got {other:?}"),
    }
    for unknown in [UnknownPolicy::Fallback, UnknownPolicy::Free] {
        let report = goto(&GotoOptions {
            unknown,
            ..options.clone()
        })
        .expect("a plan through unknown cells");
        assert!(report.unknown_allowed);
        // The goal is on the standoff ring, 0.5 m + the chair's half diagonal from it, inside
        // the unknown square: the path's last cells are unknown, its first (the start) known.
        let [cx, cy] = report.plan.object.centre_xy;
        let ring = report.plan.object.radius() + 0.5;
        assert!((report.plan.goal.x - cx).hypot(report.plan.goal.y - cy) - ring < 0.05);
        assert!(
            report.unknown_share > 0.0 && report.unknown_share < 1.0,
            "{}",
            report.unknown_share
        );
    }
}

/// The tv stands on a desk that fills its standoff ring: no free cell at the requested standoff,
/// so the approach widens the ring to the nearest free one, in front of the desk.
#[test]
fn an_object_on_a_desk_is_approached_from_in_front_of_the_desk() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut grid = room();
    grid.fill_box(-1.0, 1.5, 0.5, 2.9, OCCUPIED);
    write_map(&grid, dir.path(), "map").expect("write");
    write_objects(dir.path());
    let options = GotoOptions {
        run_dir: dir.path().to_path_buf(),
        object: "tvmonitor".into(),
        start: Some(Pose2::new(0.0, -1.0, 0.0)),
        snap_start: 0.0,
        standoff: 0.5,
        footprint: [0.4, 0.3],
        plane: Some(GridPlane::XZ),
        sim: None,
        plot: None,
        unknown: UnknownPolicy::Obstacle,
        max_extra_standoff: 0.0,
    };
    assert!(matches!(
        goto(&options),
        Err(GotoError::Plan(PlanError::NoPath { .. }))
    ));
    let report = goto(&GotoOptions {
        max_extra_standoff: 1.0,
        ..options
    })
    .expect("a plan at a wider standoff");
    assert!(
        report.standoff > 0.5 && report.standoff <= 1.5,
        "{}",
        report.standoff
    );
    // The goal is in front of the desk (below its edge y = 1.5, by the inflation radius).
    assert!(
        report.plan.goal.y < 1.5 - report.inflation_radius + 1e-9,
        "{:?}",
        report.plan.goal
    );
    let [cx, cy] = report.plan.object.centre_xy;
    let ring = report.plan.object.radius() + report.standoff;
    assert!(((report.plan.goal.x - cx).hypot(report.plan.goal.y - cy) - ring).abs() < 0.05);
}
