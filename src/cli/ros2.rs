//! `sg-slam ros2 mcap --run DIR --out FILE.mcap [--map-frame map] [--camera-frame ...]
//! [--topic-prefix /sg_slam]`: writes the outputs of an `sg-slam run` directory as an MCAP
//! file with ROS 2 encodings (`cdr` messages, `ros2msg` schemas) that Foxglove and
//! `ros2 bag` open: per camera pose a `geometry_msgs/PoseStamped` and a `/tf`
//! (`map -> camera`), the static `/tf_static` `map -> sg_world`, the `nav_msgs/Path`, the
//! global cloud (`sensor_msgs/PointCloud2`, XYZRGB), the objects
//! (`visualization_msgs/MarkerArray`), the grid (`nav_msgs/OccupancyGrid`) and the OctoMap
//! (`octomap_msgs/Octomap`, binary), all in ROS axes (see `sg_ros::convert`).

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use sg_ros::mcap_out::{write_run_mcap, RunMcapStats, Topics};
use sg_ros::Frames;

/// Arguments of `sg-slam ros2`.
#[derive(Debug, Args)]
pub struct Ros2Args {
    #[command(subcommand)]
    command: Ros2Command,
}

#[derive(Debug, Subcommand)]
enum Ros2Command {
    /// A live ROS 2 node (feature `ros2`, pure-Rust DDS): RGB-D images in on rt/<topic>,
    /// poses, TF, path, clouds, objects, grid and OctoMap out.
    #[cfg(feature = "ros2")]
    Node {
        #[command(flatten)]
        node: Box<super::ros1::live::NodeArgs>,
        /// DDS domain (default: ROS_DOMAIN_ID, else 0).
        #[arg(long)]
        domain_id: Option<u16>,
    },
    /// Writes a run directory's outputs as an MCAP file (ROS 2 encodings).
    Mcap {
        /// Output directory of `sg-slam run`.
        #[arg(long)]
        run: PathBuf,
        /// The MCAP file to write.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        names: NameArgs,
    },
}

/// Frame ids and topic names.
#[derive(Debug, Clone, Args)]
pub struct NameArgs {
    /// Fixed frame (x forward, y left, z up).
    #[arg(long, default_value = "map")]
    pub map_frame: String,
    /// The camera's optical frame.
    #[arg(long, default_value = "camera_rgb_optical_frame")]
    pub camera_frame: String,
    /// sg-slam's world frame (the OctoMap's frame).
    #[arg(long, default_value = "sg_world")]
    pub world_frame: String,
    /// Prefix of the output topics (`<prefix>/pose`, `/path`, `/cloud`, `/keyframe_cloud`,
    /// `/objects`, `/map`, `/octomap`).
    #[arg(long, default_value = "/sg_slam")]
    pub topic_prefix: String,
}

impl Default for NameArgs {
    fn default() -> Self {
        let frames = Frames::default();
        Self {
            map_frame: frames.map,
            camera_frame: frames.camera,
            world_frame: frames.world,
            topic_prefix: "/sg_slam".into(),
        }
    }
}

impl NameArgs {
    /// The frames.
    pub fn frames(&self) -> Frames {
        Frames {
            map: self.map_frame.clone(),
            camera: self.camera_frame.clone(),
            world: self.world_frame.clone(),
        }
    }

    /// The topics.
    pub fn topics(&self) -> Topics {
        let p = self.topic_prefix.trim_end_matches('/');
        Topics {
            pose: format!("{p}/pose"),
            path: format!("{p}/path"),
            keyframe_cloud: format!("{p}/keyframe_cloud"),
            cloud: format!("{p}/cloud"),
            objects: format!("{p}/objects"),
            grid: format!("{p}/map"),
            octomap: format!("{p}/octomap"),
            ..Topics::default()
        }
    }
}

/// Writes the MCAP of the run directory `run_dir` into `out`.
pub fn write_mcap(run_dir: &Path, out: &Path, names: &NameArgs) -> anyhow::Result<RunMcapStats> {
    Ok(write_run_mcap(
        run_dir,
        out,
        &names.frames(),
        &names.topics(),
    )?)
}

/// Runs `sg-slam ros2`.
pub fn run(args: Ros2Args) -> anyhow::Result<()> {
    match args.command {
        #[cfg(feature = "ros2")]
        Ros2Command::Node { node, domain_id } => {
            let domain_id = match domain_id {
                Some(d) => d,
                None => match std::env::var("ROS_DOMAIN_ID") {
                    Ok(v) => v
                        .trim()
                        .parse()
                        .map_err(|_| anyhow::anyhow!("ROS_DOMAIN_ID={v:?} is not a domain id"))?,
                    Err(_) => 0,
                },
            };
            let stop = super::ros1::live::ctrl_c_stop()?;
            let summary = super::ros1::live::run_ros2_node(&node, domain_id, stop)?;
            println!("{}", summary.describe());
            Ok(())
        }
        Ros2Command::Mcap { run, out, names } => {
            let s = write_mcap(&run, &out, &names)?;
            println!(
                "{}: {} messages ({} poses, {} cloud points, {} objects, {} grid cells, {} octomap bytes)",
                s.path.display(),
                s.messages,
                s.poses,
                s.cloud_points,
                s.objects,
                s.grid_cells,
                s.octomap_bytes
            );
            Ok(())
        }
    }
}

#[cfg(all(test, feature = "ros2"))]
mod ros2_node_tests {
    //! `sg-slam ros2 node` against a real DDS peer: Python's `cyclonedds` (PyPI, installed by
    //! scripts/install-system-deps.sh) publishes an sg-sim sequence as sensor_msgs/Image +
    //! CameraInfo on rt/camera/... (as a camera driver does: best-effort, volatile; or
    //! reliable with a transient-local camera info) and receives our PoseStamped and
    //! PointCloud2 on rt/sg_slam/... with the ROS 2 type names. The node and the folder run
    //! map on the tracking thread (`--synchronous`), so their trajectories are compared
    //! exactly. Run with
    //! `cargo test -p sg-slam --features ros2 ros2_node_tests`.

    use std::path::Path;
    use std::process::{Command, Stdio};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    use super::super::ros1::live::{run_ros2_node, NodeArgs};

    /// The node's arguments: no detector, the sequence's settings (`camera.yaml`, as the
    /// folder run reads them) and local mapping on the tracking thread (`--synchronous`, as
    /// the folder run), so the node's trajectory depends on its input only.
    fn node_args(out: &Path, idle_timeout: f64, config: &Path, extra: &[&str]) -> NodeArgs {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            node: NodeArgs,
        }
        let mut argv: Vec<String> = [
            "sg-slam-node",
            "--out",
            &out.display().to_string(),
            "--detector",
            "none",
            "--idle-timeout",
            &idle_timeout.to_string(),
            "--linger",
            "3",
            "--config",
            &config.display().to_string(),
            "--synchronous",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        argv.extend(extra.iter().map(|a| a.to_string()));
        <Cli as clap::Parser>::try_parse_from(argv)
            .expect("node arguments")
            .node
    }

    /// An sg-sim walking_xyz sequence of `frames` frames in `dir`, its raw frames for the
    /// Python peer (rgb8, 32FC1 metres as the TUM bags carry depth) in `dir/frames`, and the
    /// reference: the trajectory of the folder run (`sg-slam run`, no detector).
    struct Prepared {
        folder: sg_dataset::TumSequence,
        config: std::path::PathBuf,
        frames_dir: std::path::PathBuf,
        folder_traj: sg_geometry::trajectory::Trajectory,
    }

    fn prepare(dir: &Path, frames: usize) -> Prepared {
        let sequence = dir.join("walking_xyz");
        let mut options = sg_sim::SimOptions::new(sg_sim::Preset::WalkingXyz);
        options.frames = Some(frames);
        sg_sim::Simulation::new(options)
            .expect("simulation")
            .write(&sequence)
            .expect("sequence");
        let camera = sg_geometry::RgbdCameraSettings::from_file(sequence.join("camera.yaml"))
            .expect("camera.yaml");
        let folder = sg_dataset::TumSequence::open_with_settings(&sequence, &camera).expect("open");
        let frames_dir = dir.join("frames");
        std::fs::create_dir_all(&frames_dir).expect("frames dir");
        let mut list = Vec::new();
        for i in 0..folder.len() {
            let frame = folder.load_frame(i).expect("frame");
            let name = format!("{i:06}");
            std::fs::write(frames_dir.join(format!("{name}.rgb")), frame.rgb.as_raw())
                .expect("rgb");
            let metres: Vec<u8> = frame
                .depth
                .raw
                .as_raw()
                .iter()
                .flat_map(|&d| {
                    let m = if d == 0 {
                        f32::NAN
                    } else {
                        (f64::from(d) / camera.depth_map_factor) as f32
                    };
                    m.to_le_bytes()
                })
                .collect();
            std::fs::write(frames_dir.join(format!("{name}.depth")), metres).expect("depth");
            list.push(serde_json::json!({"t": frame.timestamp, "name": name}));
        }
        let c = &camera.camera;
        let d = &c.distortion;
        let meta = serde_json::json!({
            "width": c.width, "height": c.height, "K": [c.fx, c.fy, c.cx, c.cy],
            "D": [d.k1, d.k2, d.p1, d.p2, d.k3], "frames": list,
        });
        std::fs::write(frames_dir.join("frames.json"), meta.to_string()).expect("frames.json");

        let folder_out = dir.join("out_folder");
        #[derive(clap::Parser)]
        struct RunCli {
            #[command(flatten)]
            run: super::super::run::RunArgs,
        }
        let run_args = <RunCli as clap::Parser>::try_parse_from([
            "sg-slam-run",
            "--dataset",
            &sequence.display().to_string(),
            "--out",
            &folder_out.display().to_string(),
            "--detector",
            "none",
            "--no-progress",
            "--synchronous",
        ])
        .expect("run arguments")
        .run;
        super::super::run::run_with_stop(run_args, Arc::new(AtomicBool::new(false)))
            .expect("folder run");
        Prepared {
            folder,
            config: sequence.join("camera.yaml"),
            frames_dir,
            folder_traj: read_trajectory(&folder_out),
        }
    }

    fn read_trajectory(run_dir: &Path) -> sg_geometry::trajectory::Trajectory {
        sg_dataset::read_tum_trajectory(run_dir.join("CameraTrajectory.txt")).expect("trajectory")
    }

    /// How the peer publishes the camera topics.
    #[derive(Clone, Copy)]
    enum PeerQos {
        /// As a camera driver: best-effort, volatile images and a volatile camera info with
        /// every frame.
        Driver,
        /// Reliable images and one transient-local camera info.
        Reliable,
    }

    /// The cyclonedds peer (`ros2_peer.py`) on `domain` sending `range` (all frames when
    /// `None`; `crash`: it ends without leaving the domain).
    fn start_peer(
        domain: u16,
        frames_dir: &Path,
        qos: PeerQos,
        range: Option<(usize, usize)>,
        crash: bool,
    ) -> std::process::Child {
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/sg-ros/tests/py/ros2_peer.py");
        let mut command = Command::new("python3");
        command.arg(&script);
        if let PeerQos::Reliable = qos {
            command.arg("--reliable");
        }
        command.args([
            &domain.to_string(),
            &frames_dir.display().to_string(),
            "10",
            "90",
        ]);
        if let Some((first, last)) = range {
            command.args([first.to_string(), last.to_string()]);
            if crash {
                command.arg("crash");
            }
        }
        command
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("python3 with cyclonedds (scripts/install-system-deps.sh)")
    }

    /// What the peer printed.
    fn peer_output(peer: std::process::Child) -> serde_json::Value {
        let out = peer.wait_with_output().expect("peer");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "cyclonedds peer failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"))
    }

    /// The poses a peer received, in sg-slam's world frame.
    fn received_poses(got: &serde_json::Value) -> sg_geometry::trajectory::Trajectory {
        let world_from_map = sg_ros::map_from_world().inverse();
        let mut live = sg_geometry::trajectory::Trajectory::new(Vec::new());
        for p in got["poses"].as_array().expect("poses") {
            assert_eq!(p["frame_id"], "map");
            let map_from_camera = nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(f(&p["p"][0]), f(&p["p"][1]), f(&p["p"][2])),
                nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    f(&p["q"][3]),
                    f(&p["q"][0]),
                    f(&p["q"][1]),
                    f(&p["q"][2]),
                )),
            );
            live.push(f(&p["stamp"]), world_from_map * map_from_camera);
        }
        live
    }

    fn ate(
        truth: &sg_geometry::trajectory::Trajectory,
        t: &sg_geometry::trajectory::Trajectory,
    ) -> f64 {
        sg_geometry::trajectory::evaluate(
            truth,
            t,
            &sg_geometry::trajectory::EvaluationOptions::default(),
        )
        .expect("ATE")
        .ape_translation
        .rmse
    }

    /// The last global cloud a peer received is the system's `cloud.ply`.
    fn assert_final_cloud(got: &serde_json::Value, run_dir: &Path) {
        let clouds = got["clouds"].as_array().expect("clouds");
        let last = clouds.last().expect("a global cloud");
        let cloud = sg_pointcloud::read_ply(run_dir.join("cloud.ply")).expect("cloud.ply");
        assert_eq!(last["n"].as_u64(), Some(cloud.len() as u64));
        assert_eq!(last["bytes"].as_u64(), Some(16 * cloud.len() as u64));
        let p = cloud.points()[0];
        let colour = cloud.colors().expect("colours")[0];
        let first = &last["first"];
        assert!((f(&first[0]) - f64::from(p[2])).abs() < 1e-6);
        assert!((f(&first[1]) + f64::from(p[0])).abs() < 1e-6);
        assert!((f(&first[2]) + f64::from(p[1])).abs() < 1e-6);
        let packed =
            (u32::from(colour[0]) << 16) | (u32::from(colour[1]) << 8) | u32::from(colour[2]);
        assert_eq!(first[3].as_u64(), Some(u64::from(packed)));
    }

    fn isometry(t: &serde_json::Value) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(f(&t["p"][0]), f(&t["p"][1]), f(&t["p"][2])),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f(&t["q"][3]),
                f(&t["q"][0]),
                f(&t["q"][1]),
                f(&t["q"][2]),
            )),
        )
    }

    /// REP 105 with `--base-frame base_link`: `map -> base_link` on /tf per frame and the
    /// mounting `base_link -> camera` on /tf_static; looked up through the tree, `map ->
    /// camera` at each stamp is the pose the node published for that frame.
    fn assert_tf_tree(got: &serde_json::Value) {
        let statics = got["tf_static"].as_array().expect("tf_static");
        let mounting = statics
            .iter()
            .find(|t| t["parent"] == "base_link")
            .expect("base_link -> camera on /tf_static");
        assert_eq!(mounting["child"], "camera_rgb_optical_frame");
        assert!(statics
            .iter()
            .any(|t| t["parent"] == "map" && t["child"] == "sg_world"));
        let base_from_camera = isometry(mounting);
        // The mounting as given: 0.5 m above the base, 0.1 m ahead, the optical axis pitched
        // down by 0.2 rad.
        let axis = base_from_camera.rotation * nalgebra::Vector3::z();
        assert!(
            (base_from_camera.translation.vector - nalgebra::Vector3::new(0.1, 0.0, 0.5)).norm()
                < 1e-12
        );
        assert!((axis - nalgebra::Vector3::new(0.2f64.cos(), 0.0, -(0.2f64.sin()))).norm() < 1e-12);
        let tf = got["tf"].as_array().expect("tf");
        let poses = got["poses"].as_array().expect("poses");
        assert_eq!(tf.len(), poses.len(), "one map -> base_link per pose");
        for pose in poses {
            let stamp = f(&pose["stamp"]);
            let to_base = tf
                .iter()
                .find(|t| (f(&t["stamp"]) - stamp).abs() < 1e-9)
                .expect("a transform at the pose's stamp");
            assert_eq!(
                (&to_base["parent"], &to_base["child"]),
                (&"map".into(), &"base_link".into())
            );
            let looked_up = isometry(to_base) * base_from_camera;
            let published = isometry(pose);
            assert!(
                (looked_up.translation.vector - published.translation.vector).norm() < 1e-9,
                "at {stamp}"
            );
            assert!(
                looked_up.rotation.angle_to(&published.rotation) < 1e-9,
                "at {stamp}"
            );
        }
    }

    fn f(v: &serde_json::Value) -> f64 {
        v.as_f64().expect("number")
    }

    #[test]
    fn a_cyclonedds_peer_feeds_the_node_and_receives_pose_and_cloud() {
        let _serial = super::super::ros1::SYSTEM_RUN_TESTS
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let dir = sg_testdata::scratch_dir("ros2-live-node");
        let Prepared {
            folder,
            config,
            frames_dir,
            folder_traj,
        } = prepare(&dir, 40);
        // A domain of this test process only (not shared with another test run at once).
        let domain = 100 + (std::process::id() % 100) as u16;
        let peer = start_peer(domain, &frames_dir, PeerQos::Driver, None, false);
        let node_out = dir.join("out_node");
        let summary = run_ros2_node(
            &node_args(
                &node_out,
                4.0,
                &config,
                &[
                    "--base-frame",
                    "base_link",
                    "--camera-mounting",
                    "0.1,0,0.5,0,0.2,0",
                ],
            ),
            domain,
            Arc::new(AtomicBool::new(false)),
        )
        .expect("ROS 2 node");
        eprintln!("{}", summary.describe());
        std::fs::write(frames_dir.join("done"), b"").expect("done");
        let got = peer_output(peer);
        assert_eq!(got["matched"], true, "the peer discovered the node");
        assert!(summary.received[2] >= 1, "camera info over DDS");
        assert_eq!(
            summary.frames,
            folder.len(),
            "every frame came over DDS and was paired"
        );
        let run = summary.run.as_ref().expect("run");
        assert_eq!(run.tracked, folder.len());

        // Poses: one per frame, in `map`, equal to the node's run directory's trajectory up
        // to the local BA's later refinement, and (through map_from_world) to the folder run.
        let live = received_poses(&got);
        assert_eq!(live.len(), folder.len());
        let node_traj = read_trajectory(&node_out);
        let mut largest_live = 0.0f64;
        for (p, reference) in live.poses.iter().zip(&folder_traj.poses) {
            assert!((p.timestamp - reference.timestamp).abs() < 1e-6);
            largest_live = largest_live
                .max((p.pose.translation.vector - reference.pose.translation.vector).norm());
        }
        let truth = folder.groundtruth().expect("ground truth");
        let (ate_folder, ate_live) = (ate(truth, &folder_traj), ate(truth, &live));
        eprintln!("ATE folder {ate_folder:.6} m, live poses over DDS {ate_live:.6} m");
        assert!(
            (ate_folder - ate_live).abs() < 0.002,
            "{ate_folder} vs {ate_live}"
        );
        let largest_node = folder_traj
            .poses
            .iter()
            .zip(&node_traj.poses)
            .map(|(a, b)| (a.pose.translation.vector - b.pose.translation.vector).norm())
            .fold(0.0f64, f64::max);
        eprintln!(
            "ROS 2 node vs folder run: largest position difference {largest_node:.6} m, live \
             poses vs folder {largest_live:.6} m"
        );
        // The input is the folder's (32FC1 metres back to DepthMapFactor units exactly, the
        // same settings) and both map on the tracking thread: the same trajectory.
        assert!(largest_node < 1e-9, "{largest_node}");
        // Live poses are tracking poses before the local BA refines them: compared by ATE.

        assert_tf_tree(&got);

        // Clouds: a keyframe cloud, and last the system's global cloud as in cloud.ply.
        let kf = &got["keyframe_cloud"];
        assert_eq!(kf["frame_id"], "map");
        assert_eq!(kf["fields"], serde_json::json!(["x", "y", "z", "rgb"]));
        assert_eq!(kf["point_step"], 16);
        assert_final_cloud(&got, &node_out);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// The peer crashes half-way (ends without leaving the domain) and a new peer process
    /// takes over: the node, never restarted, pairs and tracks the new peer's frames, sends
    /// it their poses and, at the end, the latched (transient-local) global cloud.
    #[test]
    fn a_crashed_dds_peer_is_replaced_without_restarting_the_node() {
        let _serial = super::super::ros1::SYSTEM_RUN_TESTS
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let dir = sg_testdata::scratch_dir("ros2-peer-restart");
        let Prepared {
            folder,
            config,
            frames_dir,
            folder_traj,
        } = prepare(&dir, 40);
        let domain = 100 + ((std::process::id() + 50) % 100) as u16;
        let half = folder.len() / 2;
        let first = start_peer(
            domain,
            &frames_dir,
            PeerQos::Reliable,
            Some((0, half)),
            true,
        );
        let node_out = dir.join("out_node");
        // Long enough an idle timeout to bridge the new peer's start and discovery.
        let args = node_args(&node_out, 12.0, &config, &[]);
        let node = std::thread::spawn(move || {
            run_ros2_node(&args, domain, Arc::new(AtomicBool::new(false)))
        });
        let got_first = peer_output(first);
        let second = start_peer(
            domain,
            &frames_dir,
            PeerQos::Reliable,
            Some((half, folder.len())),
            false,
        );
        let summary = node.join().expect("node thread").expect("ROS 2 node");
        eprintln!("{}", summary.describe());
        std::fs::write(frames_dir.join("done"), b"").expect("done");
        let got_second = peer_output(second);
        assert_eq!(got_first["matched"], true);
        assert_eq!(
            got_second["matched"], true,
            "the new peer discovered the node"
        );

        // Every frame of both peers was paired and tracked by the one node.
        assert_eq!(summary.frames, folder.len());
        let run = summary.run.as_ref().expect("run");
        assert_eq!(run.tracked, folder.len());
        let stamps: Vec<f64> = folder_traj.timestamps();
        let (live_first, live_second) = (received_poses(&got_first), received_poses(&got_second));
        eprintln!(
            "poses received: first peer {}, second peer {} (frames {half} + {})",
            live_first.len(),
            live_second.len(),
            folder.len() - half
        );
        // The first peer got (nearly) all of its frames' poses before it crashed, the second
        // exactly its own frames' poses (it joined after the first half was tracked).
        assert!(live_first.len() + 2 >= half, "{}", live_first.len());
        assert!(live_first
            .poses
            .iter()
            .all(|p| p.timestamp < stamps[half] - 1e-9));
        let second_stamps: Vec<f64> = live_second.timestamps();
        assert_eq!(second_stamps.len(), folder.len() - half);
        for (t, expected) in second_stamps.iter().zip(&stamps[half..]) {
            assert!((t - expected).abs() < 1e-6, "{t} vs {expected}");
        }
        // The same trajectory as the folder run, by ATE against the ground truth.
        let truth = folder.groundtruth().expect("ground truth");
        let node_traj = read_trajectory(&node_out);
        let (ate_folder, ate_node) = (ate(truth, &folder_traj), ate(truth, &node_traj));
        eprintln!("ATE folder {ate_folder:.6} m, node across the peer restart {ate_node:.6} m");
        assert!(
            (ate_folder - ate_node).abs() < 0.002,
            "{ate_folder} vs {ate_node}"
        );
        // Every frame came, and both map on the tracking thread: the very same trajectory.
        assert_eq!(node_traj.timestamps(), stamps);
        let largest = folder_traj
            .poses
            .iter()
            .zip(&node_traj.poses)
            .map(|(a, b)| (a.pose.translation.vector - b.pose.translation.vector).norm())
            .fold(0.0f64, f64::max);
        assert!(largest < 1e-9, "{largest}");
        // The final maps reached the new peer.
        assert_final_cloud(&got_second, &node_out);
        std::fs::remove_dir_all(&dir).ok();
    }
}
