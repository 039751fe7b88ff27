//! Our ROS 1 serialisation against genpy, the reference ROS 1 Python implementation (Debian's
//! python3-*-msgs, installed by scripts/install-system-deps.sh): every message deserialises
//! into the right fields and re-serialises to exactly our bytes.

use std::path::Path;
use std::process::Command;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sg_geometry::trajectory::{StampedPose, Trajectory};
use sg_pointcloud::PointCloud;
use sg_ros::convert::{self, Frames};
use sg_ros::msg::{Decode, Header, Image, Message, TfMessage, Time};
use sg_semantic::SemanticObject;

fn record<M: Message>(out: &mut Vec<u8>, message: &M) {
    let ty = M::ROS1_TYPE.as_bytes();
    out.extend_from_slice(&(ty.len() as u32).to_le_bytes());
    out.extend_from_slice(ty);
    let data = message.to_ros1();
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(&data);
}

fn close(a: &serde_json::Value, b: f64) -> bool {
    a.as_f64().is_some_and(|a| (a - b).abs() < 1e-6)
}

#[test]
fn genpy_reads_and_rewrites_our_ros1_messages_byte_for_byte() {
    let dir = sg_testdata::scratch_dir("sg-ros-ros1-genpy");
    let frames = Frames::default();
    let t = Time::from_secs_f64(1305031102.175304);
    let pose = Isometry3::from_parts(
        Translation3::new(0.1, -0.2, 1.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.3),
    );
    let mut pose_msg = convert::pose_stamped(&pose, t, &frames);
    pose_msg.header.seq = 42;
    let trajectory = Trajectory::new(vec![
        StampedPose::new(1.0, Isometry3::identity()),
        StampedPose::new(2.0, pose),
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
    let image = Image {
        header: Header::new(t, &frames.camera),
        height: 1,
        width: 2,
        encoding: "bgr8".into(),
        is_bigendian: 0,
        step: 6,
        data: vec![1, 2, 3, 4, 5, 6],
    };
    let info = convert::camera_info(&sg_geometry::PinholeCamera::tum_freiburg1(), t, &frames);

    let mut bytes = Vec::new();
    record(&mut bytes, &pose_msg);
    record(
        &mut bytes,
        &TfMessage {
            transforms: vec![
                convert::camera_transform(&pose, t, &frames),
                convert::world_transform(t, &frames),
            ],
        },
    );
    record(&mut bytes, &convert::path(&trajectory, &frames));
    record(&mut bytes, &convert::point_cloud2(&cloud, t, &frames));
    record(&mut bytes, &convert::object_markers(&[chair], t, &frames));
    record(&mut bytes, &convert::occupancy_grid(&grid, t, &frames));
    record(&mut bytes, &image);
    record(&mut bytes, &info);
    record(
        &mut bytes,
        &convert::twist(&sg_robot::Twist::new(0.3, 0.0, -0.5)),
    );
    let mut odometry = sg_ros::msg::Odometry {
        header: Header::new(t, "odom"),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    odometry.pose.position = sg_ros::msg::Vector3::new(1.5, -2.0, 0.0);
    odometry.pose.orientation.z = (0.4f64).sin();
    odometry.pose.orientation.w = (0.4f64).cos();
    odometry.pose_covariance[35] = 0.01;
    odometry.twist.linear.x = 0.25;
    odometry.twist_covariance[0] = 0.02;
    record(&mut bytes, &odometry);
    let input = dir.join("messages.bin");
    std::fs::write(&input, &bytes).expect("write");

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/ros1_check.py");
    let out = Command::new("/usr/bin/python3")
        .arg(&script)
        .arg(&input)
        .output()
        .expect("Debian's python3 runs");
    assert!(
        out.status.success(),
        "genpy failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert_eq!(lines.len(), 10);
    for l in &lines {
        assert_eq!(
            l["same_bytes"], true,
            "genpy re-serialises {} differently",
            l["type"]
        );
    }
    let f = |i: usize| &lines[i]["fields"];
    assert_eq!(lines[0]["type"], "geometry_msgs/PoseStamped");
    assert_eq!(f(0)["header"]["seq"], 42);
    assert_eq!(f(0)["header"]["stamp"]["secs"], 1305031102);
    assert_eq!(f(0)["header"]["frame_id"], "map");
    let p = &f(0)["pose"]["position"];
    assert!(
        close(&p["x"], 1.0) && close(&p["y"], -0.1) && close(&p["z"], 0.2),
        "{p}"
    );
    let tf = f(1)["transforms"].as_array().expect("transforms");
    assert_eq!(tf[0]["child_frame_id"], "camera_rgb_optical_frame");
    assert_eq!(tf[1]["child_frame_id"], "sg_world");
    assert!(close(&tf[1]["transform"]["rotation"]["x"], -0.5));
    assert_eq!(f(2)["poses"].as_array().expect("poses").len(), 2);
    assert_eq!(f(3)["width"], 2);
    assert_eq!(f(3)["fields"][3]["name"], "rgb");
    let markers = f(4)["markers"].as_array().expect("markers");
    assert_eq!(markers[2]["text"], "chair #7 (2.00, -1.00, -0.50)");
    assert!(close(&markers[1]["scale"]["y"], 0.4));
    assert_eq!(f(5)["data"], serde_json::json!([-1, -1, -1, -1, -1, 100]));
    assert_eq!(f(6)["encoding"], "bgr8");
    assert!(close(&f(7)["K"][0], 517.306408));
    assert!(close(&f(7)["D"][0], 0.262383));
    assert!(close(&f(8)["angular"]["z"], -0.5));
    assert_eq!(lines[9]["type"], "nav_msgs/Odometry");
    assert_eq!(f(9)["child_frame_id"], "base_link");
    assert!(close(&f(9)["pose"]["pose"]["position"]["y"], -2.0));
    assert!(close(&f(9)["pose"]["covariance"][35], 0.01));
    assert!(close(&f(9)["twist"]["twist"]["linear"]["x"], 0.25));
    assert!(close(&f(9)["twist"]["covariance"][0], 0.02));
    let back = sg_ros::msg::Odometry::from_ros1(&odometry.to_ros1()).expect("decodes");
    assert_eq!(back, odometry);
    let yaw = sg_ros::base::odometry_from_msg(&back)
        .expect("odometry")
        .pose
        .theta;
    assert!((yaw - 0.8).abs() < 1e-12, "{yaw}");
    // And back: our decoders read what genpy accepts.
    let back = sg_ros::msg::PoseStamped::from_ros1(&pose_msg.to_ros1()).expect("decodes");
    assert_eq!(back, pose_msg);
    std::fs::remove_dir_all(&dir).ok();
}
