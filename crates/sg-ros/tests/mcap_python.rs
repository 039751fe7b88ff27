//! An MCAP written by sg-ros is decoded by Python's `mcap` + `mcap-ros2-support` (installed
//! by scripts/install-system-deps.sh): every message's fields come out as written, and
//! mcap_ros2's own CDR encoder re-encodes each decoded message to exactly our bytes.

#![cfg(feature = "mcap")]

use std::path::Path;
use std::process::Command;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sg_geometry::trajectory::{StampedPose, Trajectory};
use sg_pointcloud::PointCloud;
use sg_ros::convert::{self, Frames};
use sg_ros::mcap_out::{McapRosWriter, Topics};
use sg_ros::msg::{Image, TfMessage, Time};
use sg_semantic::SemanticObject;

fn python_dump(mcap: &Path) -> Vec<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/mcap_dump.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(mcap)
        .output()
        .expect("python3 runs (scripts/install-system-deps.sh installs mcap-ros2-support)");
    assert!(
        out.status.success(),
        "python mcap decode failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect()
}

fn close(a: &serde_json::Value, b: f64) -> bool {
    a.as_f64().is_some_and(|a| (a - b).abs() < 1e-6)
}

#[test]
fn python_mcap_ros2_decodes_every_message_type() {
    let dir = sg_testdata::scratch_dir("sg-ros-mcap-python");
    let path = dir.join("out.mcap");
    let frames = Frames::default();
    let topics = Topics::default();
    let t0 = Time::from_secs_f64(100.25);
    let t1 = Time::from_secs_f64(100.5);
    let pose0 = Isometry3::identity();
    let pose1 = Isometry3::from_parts(
        Translation3::new(0.1, -0.2, 1.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.3),
    );
    let trajectory = Trajectory::new(vec![
        StampedPose::new(t0.as_secs_f64(), pose0),
        StampedPose::new(t1.as_secs_f64(), pose1),
    ]);
    let cloud = PointCloud::from_points_and_colors(
        vec![[0.5, -0.25, 2.0], [-1.0, 0.75, 3.5]],
        vec![[255, 128, 0], [0, 10, 250]],
    )
    .expect("cloud");
    let chair = SemanticObject {
        id: 7,
        class: "chair".into(),
        centre: [1.0, 0.5, 2.0],
        size: [0.4, 0.8, 0.6],
        observations: 5,
        confidence: 0.9,
        first_keyframe: 0,
        last_keyframe: 3,
    };
    let mut grid = sg_octree::OccupancyGrid2D::new(0.05, nalgebra::Point2::new(-1.0, 2.0), 3, 2)
        .expect("grid");
    grid.set(2, 1, 100);
    grid.set(0, 0, 0);
    let mut tree = sg_octree::OcTree::new(0.1).expect("tree");
    tree.insert_scan(
        &[nalgebra::Point3::new(0.0f32, 0.0, 1.0)],
        nalgebra::Point3::origin(),
        None,
    );
    let octomap = convert::octomap(&tree, t1, &frames);
    let image = Image {
        header: sg_ros::msg::Header::new(t1, &frames.camera),
        height: 1,
        width: 2,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 6,
        data: vec![1, 2, 3, 4, 5, 6],
    };
    let info = convert::camera_info(&sg_geometry::PinholeCamera::tum_freiburg1(), t1, &frames);
    let twist = convert::twist(&sg_robot::Twist::new(0.3, 0.0, -0.5));

    let mut w = McapRosWriter::create(&path).expect("create");
    for (t, p) in [(t0, pose0), (t1, pose1)] {
        w.write(&topics.pose, t, &convert::pose_stamped(&p, t, &frames))
            .expect("pose");
        w.write(
            &topics.tf,
            t,
            &TfMessage {
                transforms: vec![convert::camera_transform(&p, t, &frames)],
            },
        )
        .expect("tf");
    }
    w.write(&topics.path, t1, &convert::path(&trajectory, &frames))
        .expect("path");
    w.write(
        &topics.cloud,
        t1,
        &convert::point_cloud2(&cloud, t1, &frames),
    )
    .expect("cloud");
    w.write(
        &topics.objects,
        t1,
        &convert::object_markers(&[chair], t1, &frames),
    )
    .expect("markers");
    w.write(
        &topics.grid,
        t1,
        &convert::occupancy_grid(&grid, t1, &frames),
    )
    .expect("grid");
    w.write(&topics.octomap, t1, &octomap).expect("octomap");
    w.write("/camera/rgb/image_color", t1, &image)
        .expect("image");
    w.write("/camera/rgb/camera_info", t1, &info).expect("info");
    w.write("/cmd_vel", t1, &twist).expect("twist");
    // A topic keeps its type.
    assert!(w.write(&topics.pose, t1, &twist).is_err());
    assert_eq!(w.finish().expect("finish"), 12);

    let lines = python_dump(&path);
    let summary = &lines[0]["summary"];
    assert_eq!(summary["messages"], 12);
    let channels = summary["channels"].as_object().expect("channels");
    assert_eq!(
        channels[&topics.pose],
        serde_json::json!(["cdr", "geometry_msgs/msg/PoseStamped", "ros2msg"])
    );
    assert_eq!(channels.len(), 10);
    let messages = &lines[1..];
    assert_eq!(messages.len(), 12);
    for m in messages {
        assert_eq!(
            m["same_bytes"], true,
            "mcap_ros2 re-encodes {} differently",
            m["type"]
        );
    }
    let on = |topic: &str| -> Vec<&serde_json::Value> {
        messages
            .iter()
            .filter(|m| m["topic"] == topic)
            .map(|m| &m["fields"])
            .collect()
    };

    // Poses: map frame, camera 1 m forward -> x = 1, 0.1 m right -> y = -0.1, 0.2 m up -> z = 0.2.
    let poses = on(&topics.pose);
    assert_eq!(poses.len(), 2);
    let p = &poses[1];
    assert_eq!(p["header"]["frame_id"], "map");
    assert_eq!(p["header"]["stamp"]["sec"], 100);
    assert_eq!(p["header"]["stamp"]["nanosec"], 500_000_000);
    let pos = &p["pose"]["position"];
    assert!(
        close(&pos["x"], 1.0) && close(&pos["y"], -0.1) && close(&pos["z"], 0.2),
        "{pos}"
    );
    let q = &poses[0]["pose"]["orientation"];
    assert!(
        close(&q["x"], -0.5) && close(&q["y"], 0.5) && close(&q["z"], -0.5) && close(&q["w"], 0.5),
        "{q}"
    );
    assert_eq!(messages[0]["log_time"], 100_250_000_000u64);

    let tf = on(&topics.tf);
    assert_eq!(
        tf[1]["transforms"][0]["child_frame_id"],
        "camera_rgb_optical_frame"
    );
    assert!(close(
        &tf[1]["transforms"][0]["transform"]["translation"]["x"],
        1.0
    ));

    let path_msg = on(&topics.path)[0];
    assert_eq!(path_msg["poses"].as_array().expect("poses").len(), 2);

    // Cloud: XYZRGB, points rotated into map, colours packed.
    let c = on(&topics.cloud)[0];
    assert_eq!(c["width"], 2);
    assert_eq!(c["point_step"], 16);
    let names: Vec<&str> = c["fields"]
        .as_array()
        .expect("fields")
        .iter()
        .map(|f| f["name"].as_str().expect("name"))
        .collect();
    assert_eq!(names, ["x", "y", "z", "rgb"]);
    let pts = c["points"].as_array().expect("points");
    let p0 = pts[0].as_array().expect("point");
    assert!(
        close(&p0[0], 2.0) && close(&p0[1], -0.5) && close(&p0[2], 0.25),
        "{p0:?}"
    );
    assert_eq!(p0[3], 0x00ff8000u32);
    assert_eq!(pts[1][3], 0x00000afau32);

    // Markers: DELETEALL, the box and its label.
    let markers = on(&topics.objects)[0]["markers"]
        .as_array()
        .expect("markers")
        .clone();
    assert_eq!(markers.len(), 3);
    assert_eq!(markers[0]["action"], 3);
    assert_eq!(markers[1]["type"], 1);
    assert_eq!(markers[1]["id"], 7);
    assert!(close(&markers[1]["pose"]["position"]["x"], 2.0));
    assert!(close(&markers[1]["scale"]["x"], 0.6));
    assert_eq!(markers[2]["text"], "chair #7 (2.00, -1.00, -0.50)");

    // Grid: cells and size as written.
    let g = on(&topics.grid)[0];
    assert_eq!(g["info"]["width"], 3);
    assert_eq!(g["info"]["height"], 2);
    let cells: Vec<i64> = g["data"]
        .as_array()
        .expect("data")
        .iter()
        .map(|v| v.as_i64().expect("cell"))
        .collect();
    assert_eq!(cells, vec![0, -1, -1, -1, -1, 100]);
    assert!(close(&g["info"]["resolution"], 0.05));

    // OctoMap: binary stream of the .bt.
    let o = on(&topics.octomap)[0];
    assert_eq!(o["id"], "OcTree");
    assert_eq!(o["binary"], true);
    assert_eq!(o["header"]["frame_id"], "sg_world");
    let data: Vec<i8> = o["data"]
        .as_array()
        .expect("data")
        .iter()
        .map(|v| v.as_i64().expect("byte") as i8)
        .collect();
    assert_eq!(data, octomap.data);

    let img = on("/camera/rgb/image_color")[0];
    assert_eq!(img["encoding"], "rgb8");
    assert_eq!(img["data"], serde_json::json!([1, 2, 3, 4, 5, 6]));
    let ci = on("/camera/rgb/camera_info")[0];
    assert!(close(&ci["k"][0], 517.306408));
    assert_eq!(ci["distortion_model"], "plumb_bob");
    let tw = on("/cmd_vel")[0];
    assert!(close(&tw["linear"]["x"], 0.3) && close(&tw["angular"]["z"], -0.5));
    std::fs::remove_dir_all(&dir).ok();
}
