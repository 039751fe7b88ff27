//! `write_run_mcap` on a run directory laid out as sg-slam's system writes it (trajectory,
//! cloud.ply, octomap.bt, map.yaml/pgm from the same octree and cloud): Python's
//! mcap-ros2-support decodes it, the poses are the trajectory's in `map` axes, the cloud and
//! OctoMap are the files', and the grid (map.yaml's origin and its `grid_from_world` key, which
//! carries the floor height) is the one of the grid the system built, along map's axes.

#![cfg(feature = "mcap")]

use std::path::Path;
use std::process::Command;

use nalgebra::{Isometry3, Point3};
use sg_geometry::trajectory::{StampedPose, Trajectory};
use sg_octree::{OcTree, OccupancyGrid2D};
use sg_pointcloud::{PlyEncoding, PointCloud};
use sg_ros::convert::{self, Frames};
use sg_ros::mcap_out::{system_grid_projection, write_run_mcap, Topics};
use sg_ros::msg::Time;

#[test]
fn a_run_directory_becomes_a_decodable_mcap() {
    let dir = sg_testdata::scratch_dir("sg-ros-run-mcap");
    let run = dir.join("run");
    std::fs::create_dir_all(&run).expect("dir");
    // A floor 1.2 m below the camera (world y = +1.2) and a box standing on it 2 m ahead.
    let mut points = Vec::new();
    let mut colors = Vec::new();
    for i in 0..40 {
        for j in 0..40 {
            let (x, z) = (-1.0 + i as f32 * 0.05, 0.5 + j as f32 * 0.05);
            points.push([x, 1.2, z]);
            colors.push([100, 100, 100]);
        }
    }
    for i in 0..10 {
        for k in 0..12 {
            points.push([-0.2 + i as f32 * 0.04, 1.2 - k as f32 * 0.05, 2.0]);
            colors.push([200, 0, 0]);
        }
    }
    let cloud = PointCloud::from_points_and_colors(points, colors).expect("cloud");
    sg_pointcloud::write_ply(
        run.join("cloud.ply"),
        &cloud,
        PlyEncoding::BinaryLittleEndian,
    )
    .expect("ply");
    let mut tree = OcTree::new(0.05).expect("tree");
    let scan: Vec<Point3<f32>> = cloud
        .points()
        .iter()
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect();
    tree.insert_scan(&scan, Point3::origin(), None);
    tree.write_bt(run.join("octomap.bt")).expect("bt");
    let projection = system_grid_projection(&cloud).expect("projection");
    let (grid, _) = OccupancyGrid2D::from_map(&tree, &projection).expect("grid");
    // As the system writes the grid: along map's axes, with its frame key.
    let in_map =
        sg_ros::map_grid::grid_in_map(&grid, &sg_ros::map_from_world()).expect("grid in map");
    std::fs::write(run.join("map.pgm"), in_map.grid.to_pgm_bytes()).expect("map.pgm");
    std::fs::write(
        run.join("map.yaml"),
        sg_ros::map_grid::map_server_yaml(&in_map, "map.pgm"),
    )
    .expect("map.yaml");
    let trajectory = Trajectory::new(
        (0..5)
            .map(|k| {
                StampedPose::new(
                    10.0 + k as f64 / 30.0,
                    Isometry3::translation(0.01 * k as f64, 0.0, 0.02 * k as f64),
                )
            })
            .collect(),
    );
    sg_dataset::write_tum_trajectory(run.join("CameraTrajectory.txt"), &trajectory, None)
        .expect("trajectory");

    let out = dir.join("run.mcap");
    let frames = Frames::default();
    let stats = write_run_mcap(&run, &out, &frames, &Topics::default()).expect("mcap");
    assert_eq!(stats.poses, 5);
    assert_eq!(stats.cloud_points, cloud.len());
    assert_eq!(stats.grid_cells, grid.cells.len());
    // tf_static + 5 poses + 5 tf + path + cloud + grid + octomap.
    assert_eq!(stats.messages, 15);

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/mcap_dump.py");
    let py = Command::new("python3")
        .arg(&script)
        .arg(&out)
        .output()
        .expect("python3 runs");
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&py.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(lines[0]["summary"]["messages"], 15);
    let messages = &lines[1..];
    assert!(messages.iter().all(|m| m["same_bytes"] == true));
    let on = |topic: &str| -> Vec<&serde_json::Value> {
        messages
            .iter()
            .filter(|m| m["topic"] == topic)
            .map(|m| &m["fields"])
            .collect()
    };
    let poses = on("/sg_slam/pose");
    assert_eq!(poses.len(), 5);
    // Pose 4: world (0.04, 0, 0.08) -> map (0.08, -0.04, 0).
    let p = &poses[4]["pose"]["position"];
    let near = |v: &serde_json::Value, x: f64| v.as_f64().is_some_and(|v| (v - x).abs() < 1e-9);
    assert!(
        near(&p["x"], 0.08) && near(&p["y"], -0.04) && near(&p["z"], 0.0),
        "{p}"
    );
    assert_eq!(on("/sg_slam/cloud")[0]["width"], cloud.len());
    let expected = convert::occupancy_grid(&grid, Time::default(), &frames);
    let g = on("/sg_slam/map")[0];
    let o = &g["info"]["origin"]["position"];
    let e = expected.info.origin.position;
    // map.yaml keeps the in-plane origin exactly (shortest round-trip decimals).
    let close = |v: &serde_json::Value, x: f64| v.as_f64().is_some_and(|v| (v - x).abs() < 1e-6);
    assert!(
        close(&o["x"], e.x) && close(&o["y"], e.y) && close(&o["z"], e.z),
        "{o} vs {e:?}"
    );
    // The floor is 1.2 m below the first camera: the grid plane lies at map z = -1.2.
    assert!(close(&o["z"], -1.2), "{o}");
    let cells: Vec<i8> = g["data"]
        .as_array()
        .expect("cells")
        .iter()
        .map(|v| v.as_i64().expect("cell") as i8)
        .collect();
    assert_eq!(cells, expected.data);
    assert_eq!(cells, in_map.grid.cells);
    assert!(grid.count(100) > 0, "the box is an obstacle");
    let octomap = on("/sg_slam/octomap")[0];
    assert_eq!(
        octomap["data"].as_array().expect("data").len(),
        convert::octomap(&tree, Time::default(), &frames).data.len()
    );
    std::fs::remove_dir_all(&dir).ok();
}
