//! `sg-slam goto --ros1` / `--ros2` against real peers (features `ros1`, `ros2`): the tests
//! start a robot base that integrates the `geometry_msgs/Twist` it receives and publishes
//! `nav_msgs/Odometry` in its own odometry frame, with a NaN glitch every 100th message: a
//! rospy node on Debian's `rosmaster` (`crates/sg-ros/tests/py/ros1_base_sim.py`), or a
//! Python `cyclonedds` participant with the ROS 2 conventions (`ros2_base_sim.py`). Then
//! sg-slam is sent to the chair of the room of `goto_cli.rs`. The robot's own end pose, placed
//! in the grid through its start, must be at the planned goal, and its trajectory must stay out
//! of the room's walls and furniture. Run with `ROSRUST_MSG_PATH=/usr/share cargo test
//! --features ros1,ros2 --test goto_ros`.
#![cfg(any(feature = "ros1", feature = "ros2"))]

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Command, Stdio};

use sg_robot::Pose2;

#[path = "common/goto_room.rs"]
mod goto_room;
use goto_room::{goto_with, pair_after, solid, write_run_dir, CHAIR_CENTRE, RES, STANDOFF};

/// The robot's odometry frame is its own: it starts at (3, -1, 0.5 rad) there.
const ODOMETRY_START: [f64; 3] = [3.0, -1.0, 0.5];

fn robot_script(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("crates/sg-ros/tests/py")
        .join(name)
}

#[cfg(feature = "ros1")]
#[test]
fn ros1_base_is_driven_to_the_chair() {
    use sg_testdata::ros1::{free_port, ros_command, start_master};
    let dir = sg_testdata::scratch_dir("goto_ros1");
    let port = free_port();
    let master_uri = format!("http://127.0.0.1:{port}/");
    let home = dir.join("ros_home");
    std::fs::create_dir_all(&home).expect("ROS_HOME");
    let _master = start_master(port, &home);
    let mut robot = ros_command("/usr/bin/python3", &master_uri, &home);
    robot
        .arg(robot_script("ros1_base_sim.py"))
        .args(["/cmd_vel", "/odom"])
        .args(ODOMETRY_START.map(|v| v.to_string()));
    let goto = ros_command(env!("CARGO_BIN_EXE_sg-slam"), &master_uri, &home);
    drive_to_the_chair(&dir, robot, goto, &["--ros1"], "ros1");
}

#[cfg(feature = "ros2")]
#[test]
fn ros2_base_is_driven_to_the_chair() {
    let dir = sg_testdata::scratch_dir("goto_ros2");
    // A domain of this test process only.
    let domain = (150 + std::process::id() % 80).to_string();
    let mut robot = Command::new("python3");
    robot
        .arg(robot_script("ros2_base_sim.py"))
        .args([domain.as_str(), "/cmd_vel", "/odom"])
        .args(ODOMETRY_START.map(|v| v.to_string()));
    let goto = Command::new(env!("CARGO_BIN_EXE_sg-slam"));
    drive_to_the_chair(
        &dir,
        robot,
        goto,
        &["--ros2", "--domain-id", &domain],
        "ros2",
    );
}

/// Runs `robot`, then `goto` (sg-slam with `extra` flags) to the chair of the room written to
/// `dir`, and checks where the robot ended up and went.
fn drive_to_the_chair(dir: &Path, mut robot: Command, goto: Command, extra: &[&str], name: &str) {
    use sg_testdata::ros1::Peer;
    write_run_dir(dir);
    let odometry_start = Pose2::new(ODOMETRY_START[0], ODOMETRY_START[1], ODOMETRY_START[2]);
    let mut robot = robot
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("python3 with rospy / cyclonedds (scripts/install-system-deps.sh)");
    let mut robot_out = BufReader::new(robot.stdout.take().expect("stdout"));
    let mut robot_in = robot.stdin.take().expect("stdin");
    let robot = Peer(robot);
    let mut line = String::new();
    robot_out.read_line(&mut line).expect("robot ready");
    assert!(line.contains("ready"), "{line}");

    // The start: the first camera, grid (0, 0) facing grid +y (world +z).
    let start = Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let start_arg = format!("{},{},{}", start.x, start.y, start.theta);
    let mut command = goto;
    command.env("RUST_LOG", "warn");
    let mut args = extra.to_vec();
    args.extend(["--start", &start_arg, "--drive-timeout", "120"]);
    let (ok, out, err) = goto_with(command, dir, "chair", &args);
    writeln!(robot_in, "end").expect("robot stdin");
    let mut text = String::new();
    robot_out.read_to_string(&mut text).expect("robot output");
    drop(robot);
    println!("{out}\n{err}\nrobot: {}", &text[..text.len().min(300)]);
    assert!(ok, "stdout:\n{out}\nstderr:\n{err}");
    assert!(out.contains(&format!("{name} base: arrived")), "{out}");
    let got: serde_json::Value = serde_json::from_str(text.trim()).expect("robot JSON");

    // The planned goal, on the chair's standoff ring (as goto_cli checks it).
    let (gx, gy) = pair_after(&out, "stand at (");
    let facing: f64 = out[out.find("facing ").expect("facing") + 7..]
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .expect("goal heading");
    let ring = 0.5 * 0.4_f64.hypot(0.4) + STANDOFF;
    assert!(((gx - CHAIR_CENTRE[0]).hypot(gy - CHAIR_CENTRE[2]) - ring).abs() <= 0.75 * RES + 1e-3);

    // The robot's own pose, placed in the grid through its start.
    let grid_from_odometry = start.to_isometry() * odometry_start.to_isometry().inverse();
    let to_grid = |p: &serde_json::Value| {
        let v = |i: usize| p[i].as_f64().expect("number");
        grid_from_odometry * Pose2::new(v(0), v(1), v(2)).to_isometry()
    };
    let end = to_grid(&got["pose"]);
    let position_error = (end.translation.x - gx).hypot(end.translation.y - gy);
    let heading_error =
        sg_robot::kinematics::wrap_angle(end.rotation.angle() - facing.to_radians()).abs();
    println!(
        "robot end in the grid ({:.3}, {:.3}, {:.1} deg): {position_error:.3} m, {:.2} deg from \
         the goal; {} commands, {} odometry messages ({} NaN)",
        end.translation.x,
        end.translation.y,
        end.rotation.angle().to_degrees(),
        heading_error.to_degrees(),
        got["commands"],
        got["odometry"],
        got["nan_odometry"]
    );
    // The follower's tolerances (2 cm, 0.03 rad) plus the odometry's age (one 20 ms period).
    assert!(position_error <= 0.05, "{position_error}");
    assert!(heading_error <= 0.06, "{heading_error}");
    // Through the gap in the wall, never inside an obstacle (grid (x, y) = world (x, z)).
    let trajectory = got["trajectory"].as_array().expect("trajectory");
    assert!(trajectory.len() > 100);
    let inside: Vec<(f64, f64)> = trajectory
        .iter()
        .map(|p| {
            let q = to_grid(p);
            (q.translation.x, q.translation.y)
        })
        .filter(|&(x, z)| solid(x, z, 0.1))
        .collect();
    assert!(
        inside.is_empty(),
        "robot centre inside obstacles at {inside:?}"
    );
    // The NaN odometry the robot sent during the drive was rejected and counted.
    assert!(got["nan_odometry"].as_u64() > Some(0));
    let before = &out[..out
        .find(" odometry messages rejected")
        .expect("rejected count")];
    let rejected: u64 = before
        .rsplit(' ')
        .next()
        .and_then(|v| v.parse().ok())
        .expect("rejected count");
    assert!(rejected >= 1, "{out}");
    std::fs::remove_dir_all(dir).ok();
}
