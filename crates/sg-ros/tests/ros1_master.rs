//! The ROS 1 node against Debian's real ROS 1: the test starts its own `rosmaster --core` on
//! a free loopback port and a rospy subscriber (python3-rospy), publishes pose, cloud and
//! markers through rosrust, and checks what rospy decoded. Build and run with
//! `ROSRUST_MSG_PATH=/usr/share cargo test -p sg-ros --features ros1 --test ros1_master`.

#![cfg(feature = "ros1")]

use std::io::Read;
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use sg_pointcloud::PointCloud;
use sg_ros::convert::{self, Frames};
use sg_ros::mcap_out::Topics;
use sg_ros::msg::Time;
use sg_ros::ros1_node::Ros1Publisher;
use sg_semantic::SemanticObject;
use sg_testdata::ros1::{free_port, ros_command, start_master, Peer};

#[test]
fn rospy_receives_pose_cloud_and_markers() {
    let port = free_port();
    let master_uri = format!("http://127.0.0.1:{port}/");
    let home = sg_testdata::scratch_dir("sg-ros-ros1-master");
    let _master = start_master(port, &home);
    // SAFETY-free in edition 2021: set before rosrust starts its threads.
    std::env::set_var("ROS_MASTER_URI", &master_uri);
    std::env::set_var("ROS_IP", "127.0.0.1");
    std::env::set_var("ROS_HOME", &home);

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/ros1_listen.py");
    let mut listener = Peer(
        ros_command("/usr/bin/python3", &master_uri, &home)
            .arg(&script)
            .args(["/sg_slam", "30"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("python3 rospy listener"),
    );

    let topics = Topics::default();
    let node = Ros1Publisher::start("sg_slam_test", &topics, "/cmd_vel").expect("node starts");
    let frames = Frames::default();
    let t = Time::from_secs_f64(12.5);
    let pose = convert::pose_stamped(&Isometry3::translation(0.1, -0.2, 1.0), t, &frames);
    let cloud = convert::point_cloud2(
        &PointCloud::from_points_and_colors(vec![[0.5, -0.25, 2.0]], vec![[255, 128, 0]])
            .expect("cloud"),
        t,
        &frames,
    );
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
    let markers = convert::object_markers(&[chair], t, &frames);
    let start = Instant::now();
    loop {
        node.pose(&pose).expect("pose");
        node.cloud(&cloud).expect("cloud");
        node.objects(&markers).expect("markers");
        if let Some(status) = listener.0.try_wait().expect("wait") {
            assert!(status.success(), "listener failed");
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(40),
            "listener did not finish"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let mut out = String::new();
    listener
        .0
        .stdout
        .take()
        .expect("stdout")
        .read_to_string(&mut out)
        .expect("read");
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    let get = |k: &str| {
        lines
            .iter()
            .find_map(|l| l.get(k))
            .unwrap_or_else(|| panic!("rospy got no {k}: {out}"))
    };
    let p = get("pose");
    assert_eq!(p["frame_id"], "map");
    assert_eq!(p["secs"], 12);
    let pos: Vec<f64> = p["position"]
        .as_array()
        .expect("position")
        .iter()
        .map(|v| v.as_f64().expect("f64"))
        .collect();
    assert!(
        (pos[0] - 1.0).abs() < 1e-9 && (pos[1] + 0.1).abs() < 1e-9 && (pos[2] - 0.2).abs() < 1e-9
    );
    let c = get("cloud");
    assert_eq!(c["fields"], serde_json::json!(["x", "y", "z", "rgb"]));
    assert_eq!(c["points"][0][3], 0x00ff8000u32);
    assert!((c["points"][0][0].as_f64().expect("x") - 2.0).abs() < 1e-6);
    let m = get("objects");
    assert_eq!(m["markers"][2]["text"], "chair #7 (2.00, -1.00, -0.50)");
    assert_eq!(m["markers"][1]["type"], 1);

    // The master goes away: publishing goes on without a panic (errors are returned).
    drop(_master);
    let before = Instant::now();
    for _ in 0..5 {
        let _ = node.pose(&pose);
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(
        before.elapsed() < Duration::from_secs(5),
        "publishing blocked without a master"
    );
    // A *restarted* master: rosrust 0.9 does not re-register a bare `Ros1Publisher` (a new
    // rospy subscriber got nothing in 15 s); `Ros1Node` detects the restart and registers
    // anew, tested in the root package (`cli::ros1::ros1_node_tests`).
    std::fs::remove_dir_all(&home).ok();
}
