//! `sg-slam ros1 ...`: ROS 1 without a ROS installation.
//!
//! - `sg-slam ros1 bag-info --bag FILE`: the topics of a ROS 1 `.bag` (v2.0), the RGB-D
//!   frames it pairs and its camera info.
//! - `sg-slam ros1 run-bag --dataset FILE.bag --out DIR [topic flags] [--mcap FILE]
//!   [every flag of sg-slam run]`: tracks a bag as `sg-slam run` tracks a folder (also
//!   reached by `sg-slam run --dataset FILE.bag` with the TUM topic names), optionally writing
//!   the outputs as an MCAP file.
//! - `sg-slam ros1 node --out DIR [topic flags] [...]` (feature `ros1`): a live ROS 1 node,
//!   see [`live`].
//!
//! Frames: each colour image (`rgb8`/`bgr8`/...) is paired with the depth image
//! (`32FC1` metres or `16UC1` millimetres) closest in header stamp within 0.02 s, as TUM's
//! `associate.py` pairs a folder's lists; depth is converted to the settings' `DepthMapFactor`
//! units. Settings: `--config`, else the bag's first `sensor_msgs/CameraInfo` (written to
//! `DIR/camera_from_bag.yaml`, DepthMapFactor 5000, fps from the stamps). A frame whose
//! images are malformed is skipped, logged and counted; a bag without camera info and without
//! `--config` is a clear error.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::{Args, Subcommand};
use sg_ros::bag::{Bag, RgbdBag, RgbdTopics};
use sg_slam::system::{self, RunSummary, System};

use super::run::RunArgs;

/// Arguments of `sg-slam ros1`.
#[derive(Debug, Args)]
pub struct Ros1Args {
    #[command(subcommand)]
    command: Ros1Command,
}

#[derive(Debug, Subcommand)]
enum Ros1Command {
    /// Lists a bag's topics, its paired RGB-D frames and its camera.
    BagInfo {
        /// The `.bag` file.
        #[arg(long)]
        bag: PathBuf,
        #[command(flatten)]
        topics: TopicArgs,
    },
    /// A live ROS 1 node: RGB-D images in, poses, TF, path, clouds, objects, grid and
    /// OctoMap out (feature `ros1`; the master from ROS_MASTER_URI).
    #[cfg(feature = "ros1")]
    Node(Box<live::NodeArgs>),
    /// Runs SG-SLAM on a `.bag` (`--dataset FILE.bag`).
    RunBag {
        #[command(flatten)]
        run: Box<RunArgs>,
        #[command(flatten)]
        topics: TopicArgs,
        /// Also write the outputs as an MCAP file (ROS 2 encodings).
        #[arg(long, value_name = "FILE")]
        mcap: Option<PathBuf>,
    },
}

/// Topic names of an RGB-D bag.
#[derive(Debug, Clone, Args)]
pub struct TopicArgs {
    /// Colour images (sensor_msgs/Image).
    #[arg(long, default_value = "/camera/rgb/image_color")]
    pub rgb_topic: String,
    /// Depth images registered to the colour camera (sensor_msgs/Image).
    #[arg(long, default_value = "/camera/depth/image")]
    pub depth_topic: String,
    /// The colour camera's sensor_msgs/CameraInfo.
    #[arg(long, default_value = "/camera/rgb/camera_info")]
    pub camera_info_topic: String,
}

impl TopicArgs {
    fn topics(&self) -> RgbdTopics {
        RgbdTopics {
            rgb: self.rgb_topic.clone(),
            depth: self.depth_topic.clone(),
            camera_info: self.camera_info_topic.clone(),
        }
    }
}

/// True when `path` names a ROS 1 bag file (`*.bag`).
pub fn is_bag(path: &Path) -> bool {
    path.is_file() && path.extension().is_some_and(|e| e == "bag")
}

/// Largest colour-depth stamp difference of a pair (TUM's `associate.py` default).
const MAX_PAIR_DIFFERENCE: f64 = 0.02;

/// Runs SG-SLAM on the bag `args.dataset` and writes every output into `args.out`.
pub fn run_bag(
    mut args: RunArgs,
    topics: &RgbdTopics,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<RunSummary> {
    let mut bag = RgbdBag::open(&args.dataset, topics, MAX_PAIR_DIFFERENCE)
        .with_context(|| format!("opening bag {}", args.dataset.display()))?;
    anyhow::ensure!(
        !bag.is_empty(),
        "bag {} has no colour / depth pairs on {} and {} (stamps within {MAX_PAIR_DIFFERENCE} s)",
        args.dataset.display(),
        topics.rgb,
        topics.depth
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    if args.config.is_none() {
        let camera = bag.camera().with_context(|| {
            format!(
                "bag {}: no usable camera info on {}; pass --config with an ORB-SLAM2 settings file",
                args.dataset.display(),
                topics.camera_info
            )
        })?;
        let stamps = bag.timestamps();
        let span = stamps.last().copied().unwrap_or(0.0) - stamps.first().copied().unwrap_or(0.0);
        let fps = if stamps.len() > 1 && span > 0.0 {
            (stamps.len() - 1) as f64 / span
        } else {
            30.0
        };
        let path = args.out.join("camera_from_bag.yaml");
        std::fs::write(
            &path,
            sg_ros::convert::orb_settings_yaml(&camera, 5000.0, fps),
        )
        .with_context(|| format!("writing {}", path.display()))?;
        tracing::info!("settings from the bag's camera info: {}", path.display());
        args.config = Some(path);
    }
    let settings = super::run::settings_for(&args)?;
    let depth_map_factor = settings.camera.depth_map_factor;
    let sequence_dir = args
        .dataset
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let detector = system::open_detector(&settings.detection, &sequence_dir)?;
    let (unpaired_rgb, unpaired_depth) = bag.unmatched();
    tracing::info!(
        frames = bag.len(),
        unpaired_rgb,
        unpaired_depth,
        "running SG-SLAM on bag {}",
        args.dataset.display()
    );
    let total = args.frames.map_or(bag.len(), |n| n.min(bag.len()));
    // The output folder is created and locked before the first frame.
    let out = system::OutputDir::prepare(&args.out)?;
    let mut system = System::new(settings, detector)?;
    system.set_output_dir(out);
    // Frames are decoded on a loader thread, two ahead, as `run_sequence` loads a folder:
    // tracking never waits for decoding, so the run keeps the folder run's timing.
    let (sender, frames) = crossbeam_channel::bounded(2);
    let loader_stop = Arc::clone(&stop);
    let loader = std::thread::Builder::new()
        .name("sg-bag-loader".into())
        .spawn(move || {
            for index in 0..total {
                if loader_stop.load(Ordering::Relaxed) {
                    break;
                }
                let frame = bag.load_frame(index, depth_map_factor);
                if sender.send((index, frame)).is_err() {
                    break;
                }
            }
        })
        .context("starting the bag loader thread")?;
    let mut skipped = 0usize;
    let mut result = Ok(());
    for (index, frame) in frames.iter() {
        if stop.load(Ordering::Relaxed) {
            system.mark_stopped_early();
            break;
        }
        let frame = match frame {
            Ok(frame) => frame,
            Err(e) => {
                tracing::warn!("{e}; skipped");
                skipped += 1;
                continue;
            }
        };
        if frame.invalid_depth > 0 {
            tracing::debug!(index, invalid = frame.invalid_depth, "invalid depth pixels");
        }
        if let Err(e) = system.track(
            index as u64,
            frame.timestamp,
            Arc::new(frame.rgb),
            frame.depth,
        ) {
            result = Err(e);
            break;
        }
    }
    drop(frames);
    if loader.join().is_err() {
        tracing::warn!("the bag loader thread panicked");
    }
    result?;
    if skipped > 0 {
        tracing::warn!("{skipped} of {total} bag frames were unreadable and skipped");
    }
    system.shutdown(&args.out, None, None)
}

fn bag_info(path: &Path, topics: &RgbdTopics) -> anyhow::Result<()> {
    let bag = Bag::open(path)?;
    println!("{}: {} messages", path.display(), bag.messages().len());
    for c in bag.connections().values() {
        println!(
            "  {:<40} {:<32} {} messages",
            c.topic,
            c.message_type,
            bag.messages_on(&c.topic).len()
        );
    }
    drop(bag);
    match RgbdBag::open(path, topics, MAX_PAIR_DIFFERENCE) {
        Ok(rgbd) => {
            let (r, d) = rgbd.unmatched();
            println!(
                "RGB-D frames: {} pairs ({r} colour and {d} depth images unpaired)",
                rgbd.len()
            );
            match rgbd.camera() {
                Ok(c) => println!(
                    "camera: {}x{} fx {} fy {} cx {} cy {} distortion {:?}",
                    c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.distortion
                ),
                Err(e) => println!("camera: {e}"),
            }
        }
        Err(e) => println!("RGB-D frames: {e}"),
    }
    Ok(())
}

/// Runs `sg-slam ros1`.
pub fn run(args: Ros1Args) -> anyhow::Result<()> {
    match args.command {
        #[cfg(feature = "ros1")]
        Ros1Command::Node(node) => {
            let stop = live::ctrl_c_stop()?;
            let summary = live::run_ros1_node(&node, stop)?;
            println!("{}", summary.describe());
            Ok(())
        }
        Ros1Command::BagInfo { bag, topics } => bag_info(&bag, &topics.topics()),
        Ros1Command::RunBag { run, topics, mcap } => {
            let out = run.out.clone();
            let stop = Arc::new(AtomicBool::new(false));
            let summary = run_bag(*run, &topics.topics(), stop)?;
            println!(
                "frames tracked: {} / {}, keyframes {}; outputs in {}",
                summary.tracked,
                summary.frames,
                summary.keyframes,
                out.display()
            );
            if let Some(path) = mcap {
                let stats = super::ros2::write_mcap(&out, &path, &Default::default())?;
                println!("{} messages written to {}", stats.messages, path.display());
            }
            Ok(())
        }
    }
}

/// The live node loop shared by `sg-slam ros1 node` and `sg-slam ros2 node`: raw RGB-D
/// messages in (from a channel the middleware fills), the [`System`] on each synchronised
/// pair, the outputs out through an [`OutputSink`].
///
/// - Input: colour `rgb8`/`bgr8` (also `rgba8`/`bgra8`/`mono8`) and depth `32FC1` (metres) /
///   `16UC1` (millimetres), paired by header stamp within `--max-difference` s
///   ([`ApproximateSync`]); `sensor_msgs/CameraInfo` gives the camera unless `--config` does.
///   Until a camera is known, pairs are dropped, counted and "waiting for camera info on ..."
///   is reported every 5 s. A message that does not decode, an unsupported encoding or an
///   image whose size differs from the camera's is reported, counted and skipped.
/// - Output per frame: `PoseStamped` and TF `map -> camera` (tracked frames only); per
///   keyframe: the trajectory as `Path` and, as soon as the System's mapping thread has made
///   it, the keyframe's cloud (people masked out by the frame's dynamic boxes, voxel grid +
///   SOR, in `map`); every `--maps-every` keyframes the maps as they stand
///   ([`System::subscribe_map_updates`]): the global cloud, the object markers, the 2D grid
///   and the OctoMap. At the end (`--frames`, `--idle-timeout`, Ctrl-C) the system writes its
///   outputs into `--out`, and the node publishes the system's final global cloud, object
///   markers, 2D grid and OctoMap (latched), then serves them for `--linger` s.
/// - Peer: the sink's [`OutputSink::maintain`] runs every `--peer-poll-ms`; a lost master
///   is reported and the loop goes on (frames already connected keep flowing peer to
///   peer); a restarted master gets every registration anew.
// Without a middleware feature only the tests drive the loop.
#[cfg_attr(not(any(feature = "ros1", feature = "ros2")), allow(dead_code))]
pub mod live {
    use std::path::{Path, PathBuf};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::mpsc::{Receiver, RecvTimeoutError};
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    use anyhow::Context;
    use clap::Args;
    use sg_geometry::trajectory::Trajectory;
    use sg_ros::convert::{self, Frames};
    use sg_ros::mcap_out::read_run_grid;
    use sg_ros::msg::{TfMessage, Time};
    use sg_ros::node::{InputKind, InputMessage, Output, OutputSink, PeerEvent};
    use sg_ros::sync::{ApproximateSync, SyncStats};
    use sg_slam::system::{self, MapUpdate, RunSummary, System};

    use super::super::ros2::NameArgs;
    use super::super::run::RunArgs;
    use super::TopicArgs;

    /// Arguments of a live node (`sg-slam ros1 node`, `sg-slam ros2 node`).
    #[derive(Debug, Clone, Args)]
    pub struct NodeArgs {
        /// Directory for the outputs the system writes at the end (as `sg-slam run`).
        #[arg(long)]
        pub out: PathBuf,
        /// ORB-SLAM2 settings file; without it the camera comes from the camera info topic
        /// (DepthMapFactor 5000, `--fps`).
        #[arg(long)]
        pub config: Option<PathBuf>,
        /// Frame rate assumed for settings made from camera info.
        #[arg(long, default_value_t = 30.0)]
        pub fps: f64,
        /// Rejection mode (off, s, g, sg).
        #[arg(long, value_name = "off|s|g|sg")]
        pub mode: Option<sg_geometry::RejectionMode>,
        /// Object detector (model needs --model; annotations have no meaning live).
        #[arg(long, value_name = "model|none")]
        pub detector: Option<system::DetectorChoice>,
        /// Detector model folder.
        #[arg(long, value_name = "DIR")]
        pub model: Option<PathBuf>,
        /// Folder with an `annotations.json` (sg-sim) for `--detector annotations`: boxes
        /// found by the frames' stamps.
        #[arg(long, value_name = "DIR")]
        pub annotations: Option<PathBuf>,
        /// Node name.
        #[arg(long, default_value = "sg_slam")]
        pub node_name: String,
        #[command(flatten)]
        pub inputs: TopicArgs,
        #[command(flatten)]
        pub names: NameArgs,
        /// Robot command topic (geometry_msgs/Twist).
        #[arg(long, default_value = "/cmd_vel")]
        pub cmd_vel_topic: String,
        /// Largest colour-depth stamp difference of a pair (s).
        #[arg(long, default_value_t = 0.02)]
        pub max_difference: f64,
        /// Images kept per input topic while waiting (subscriber queues and the pairing).
        #[arg(long, default_value_t = 100)]
        pub queue: usize,
        /// Stop after this many tracked frames.
        #[arg(long)]
        pub frames: Option<usize>,
        /// Stop when no frame came for this many seconds after the first (0: never).
        #[arg(long, default_value_t = 0.0)]
        pub idle_timeout: f64,
        /// After the end, keep serving the latched outputs this many seconds (until Ctrl-C
        /// when not given).
        #[arg(long)]
        pub linger: Option<f64>,
        /// Publish the maps as they stand (global cloud, objects, grid, OctoMap) every this
        /// many keyframes (0: only at the end).
        #[arg(long, alias = "cloud-every", default_value_t = 5)]
        pub maps_every: u64,
        /// How often the peer (ROS 1 master) is looked at, ms.
        #[arg(long, default_value_t = 1000)]
        pub peer_poll_ms: u64,
        /// Local mapping on the tracking thread after each keyframe (as `sg-slam run
        /// --synchronous`): the same input stream gives the same trajectory every run.
        #[arg(long)]
        pub synchronous: bool,
        /// The robot's base frame (REP 105 `base_link`): TF goes `map -> BASE` per frame and
        /// `BASE -> camera` static (`--camera-mounting`) instead of `map -> camera`.
        #[arg(long, value_name = "FRAME")]
        pub base_frame: Option<String>,
        /// The camera's mounting on the base: `x,y,z,roll,pitch,yaw` of the camera body frame
        /// (x forward, y left, z up) in the base frame, metres and radians, as a URDF joint
        /// (default 0,0,0,0,0,0; needs --base-frame).
        #[arg(long, value_name = "X,Y,Z,R,P,Y", allow_hyphen_values = true)]
        pub camera_mounting: Option<String>,
    }

    impl NodeArgs {
        /// The camera's mounting on `--base-frame` (None without a base frame).
        pub fn mounting(&self) -> anyhow::Result<Option<sg_ros::mounting::Mounting>> {
            match (&self.base_frame, &self.camera_mounting) {
                (None, None) => Ok(None),
                (None, Some(_)) => anyhow::bail!("--camera-mounting needs --base-frame"),
                (Some(base), mounting) => Ok(Some(sg_ros::mounting::Mounting::from_xyz_rpy(
                    base,
                    mounting.as_deref().unwrap_or("0,0,0,0,0,0"),
                )?)),
            }
        }
    }

    /// What a live node did.
    #[derive(Debug, Clone, Default)]
    pub struct NodeSummary {
        /// The system's run summary (None when no frame came).
        pub run: Option<RunSummary>,
        /// Colour / depth / camera info messages received.
        pub received: [usize; 3],
        /// Messages that did not decode.
        pub malformed: usize,
        /// Images with an unsupported encoding or a size other than the camera's.
        pub rejected_images: usize,
        /// Pairs dropped while no camera was known.
        pub waiting_for_camera_info: usize,
        /// Camera infos that were unusable (no calibration, bad numbers).
        pub bad_camera_info: usize,
        /// The pairing's counts.
        pub sync: SyncStats,
        /// Frames given to the system.
        pub frames: usize,
        /// Poses published.
        pub poses_published: usize,
        /// Keyframe clouds published.
        pub keyframe_clouds: usize,
        /// Map snapshots (cloud, objects, grid, OctoMap) published while the run went on.
        pub map_snapshots: usize,
        /// Publishing errors (reported, survived).
        pub publish_errors: usize,
        /// Times the peer stopped answering.
        pub peer_lost: usize,
        /// Times the peer came back restarted (everything re-registered).
        pub peer_restarts: usize,
        /// Global cloud points / objects / grid cells / OctoMap bytes published at the end.
        pub final_outputs: [usize; 4],
    }

    impl NodeSummary {
        /// One line for the console.
        pub fn describe(&self) -> String {
            let (tracked, keyframes) = self
                .run
                .as_ref()
                .map_or((0, 0), |r| (r.tracked, r.keyframes));
            format!(
                "frames {} (tracked {tracked}, keyframes {keyframes}); received colour {} depth {} \
                 camera info {}; malformed {}, rejected images {}, waiting for camera info {}, \
                 unpaired colour {} depth {}; publish errors {}, peer lost {} restarted {}; keyframe clouds {}, \
                 map snapshots {}; final cloud {} points, {} objects, {} grid cells, {} OctoMap bytes",
                self.frames,
                self.received[0],
                self.received[1],
                self.received[2],
                self.malformed,
                self.rejected_images,
                self.waiting_for_camera_info,
                self.sync.unpaired_rgb,
                self.sync.unpaired_depth,
                self.publish_errors,
                self.peer_lost,
                self.peer_restarts,
                self.keyframe_clouds,
                self.map_snapshots,
                self.final_outputs[0],
                self.final_outputs[1],
                self.final_outputs[2],
                self.final_outputs[3],
            )
        }
    }

    /// A Ctrl-C handler setting the returned flag (a second Ctrl-C exits at once).
    pub fn ctrl_c_stop() -> anyhow::Result<Arc<AtomicBool>> {
        let stop = Arc::new(AtomicBool::new(false));
        let handler_stop = Arc::clone(&stop);
        ctrlc::set_handler(move || {
            if handler_stop.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("Ctrl-C: stopping, writing and publishing the outputs");
        })
        .context("installing the Ctrl-C handler")?;
        Ok(stop)
    }

    /// Starts the ROS 1 node (master from ROS_MASTER_URI) and runs [`run_node`] on it.
    #[cfg(feature = "ros1")]
    pub fn run_ros1_node(args: &NodeArgs, stop: Arc<AtomicBool>) -> anyhow::Result<NodeSummary> {
        let (sender, receiver) = std::sync::mpsc::channel();
        let mut node = sg_ros::ros1_node::Ros1Node::start(
            &args.node_name,
            &args.names.topics(),
            &args.cmd_vel_topic,
            &args.inputs.topics(),
            args.queue,
            sender,
        )
        .with_context(|| {
            format!(
                "starting the ROS 1 node (master {})",
                sg_ros::ros1_node::master_uri()
            )
        })?;
        run_node(args, &mut node, &receiver, stop)
    }

    /// Joins ROS 2 DDS domain `domain_id` and runs [`run_node`] on it.
    #[cfg(feature = "ros2")]
    pub fn run_ros2_node(
        args: &NodeArgs,
        domain_id: u16,
        stop: Arc<AtomicBool>,
    ) -> anyhow::Result<NodeSummary> {
        let (sender, receiver) = std::sync::mpsc::channel();
        let mut node = sg_ros::ros2_node::Ros2Node::start(
            domain_id,
            &args.node_name,
            &args.names.topics(),
            &args.cmd_vel_topic,
            &args.inputs.topics(),
            sender,
        )
        .with_context(|| format!("starting the ROS 2 node (domain {domain_id})"))?;
        run_node(args, &mut node, &receiver, stop)
    }

    fn run_args(args: &NodeArgs, config: PathBuf) -> RunArgs {
        RunArgs {
            dataset: args.out.clone(),
            out: args.out.clone(),
            config: Some(config),
            mode: args.mode,
            detector: Some(args.detector.unwrap_or(system::DetectorChoice::None)),
            model: args.model.clone(),
            detect_timeout_ms: None,
            frames: None,
            debug_images: None,
            debug_every: None,
            no_progress: true,
            save_map: None,
            load_map: None,
            localization_only: false,
            synchronous: args.synchronous,
        }
    }

    fn publish(sink: &mut dyn OutputSink, summary: &mut NodeSummary, output: Output<'_>) {
        if let Err(e) = sink.publish(output) {
            summary.publish_errors += 1;
            if summary.publish_errors.is_power_of_two() {
                tracing::warn!("publishing failed ({} so far): {e}", summary.publish_errors);
            }
        }
    }

    fn maintain(sink: &mut dyn OutputSink, summary: &mut NodeSummary) {
        for event in sink.maintain() {
            match event {
                PeerEvent::Lost(why) => {
                    summary.peer_lost += 1;
                    tracing::warn!("the master stopped answering ({why}); going on without it");
                }
                PeerEvent::Restarted => {
                    summary.peer_restarts += 1;
                    tracing::warn!(
                        "the master was restarted: publishers and subscribers registered anew"
                    );
                }
                PeerEvent::Back => tracing::info!("the master answers again"),
            }
        }
    }

    /// Everything the loop holds once the camera is known.
    struct Running {
        system: System,
        /// The mapping thread's live outputs.
        map_updates: crossbeam_channel::Receiver<MapUpdate>,
        width: u32,
        height: u32,
        depth_map_factor: f64,
        trajectory: Trajectory,
    }

    fn start_system(args: &NodeArgs, config: PathBuf) -> anyhow::Result<Running> {
        let settings = super::super::run::settings_for(&run_args(args, config))?;
        let detector = system::open_detector(
            &settings.detection,
            args.annotations.as_deref().unwrap_or(&args.out),
        )?;
        let (width, height) = (settings.camera.camera.width, settings.camera.camera.height);
        let depth_map_factor = settings.camera.depth_map_factor;
        let mut system = System::new(settings, detector)?;
        // Bounded: a middleware that cannot keep up loses map updates (counted by the
        // mapping thread), never slows down tracking.
        let (sender, map_updates) = crossbeam_channel::bounded(64);
        system.subscribe_map_updates(sender, args.maps_every)?;
        Ok(Running {
            system,
            map_updates,
            width,
            height,
            depth_map_factor,
            trajectory: Trajectory::new(Vec::new()),
        })
    }

    /// Runs the node loop on `sink` with input from `receiver` until `args.frames`,
    /// `args.idle_timeout` or `stop`; then shuts the system down (outputs into `args.out`),
    /// publishes the final outputs and serves them for `args.linger` s (or until `stop`).
    pub fn run_node(
        args: &NodeArgs,
        sink: &mut dyn OutputSink,
        receiver: &Receiver<InputMessage>,
        stop: Arc<AtomicBool>,
    ) -> anyhow::Result<NodeSummary> {
        let frames_names = args.names.frames();
        frames_names.validate()?;
        let mounting = args.mounting()?;
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let mut summary = NodeSummary::default();
        let mut running = match &args.config {
            Some(config) => Some(start_system(args, config.clone())?),
            None => None,
        };
        let mut sync = ApproximateSync::new(args.max_difference, args.queue.max(2));
        let poll = Duration::from_millis(args.peer_poll_ms.max(10));
        let mut last_poll = Instant::now();
        let mut last_frame: Option<Instant> = None;
        let mut last_wait_report: Option<Instant> = None;
        let mut first_stamp_sent = false;
        tracing::info!(
            "node {}: colour {}, depth {}, camera info {}",
            args.node_name,
            args.inputs.rgb_topic,
            args.inputs.depth_topic,
            args.inputs.camera_info_topic
        );
        let mut ending = false;
        loop {
            if stop.load(Ordering::Relaxed) && !ending {
                if let Some(r) = running.as_mut() {
                    r.system.mark_stopped_early();
                }
                ending = true;
            }
            if last_poll.elapsed() >= poll {
                last_poll = Instant::now();
                maintain(sink, &mut summary);
            }
            if let Some(r) = running.as_ref() {
                publish_map_updates(&r.map_updates, &frames_names, sink, &mut summary, true)?;
            }
            let idle = args.idle_timeout > 0.0
                && last_frame.is_some_and(|t| t.elapsed().as_secs_f64() > args.idle_timeout);
            let done = args.frames.is_some_and(|n| summary.frames >= n);
            ending |= idle || done;
            let message = if ending {
                None
            } else {
                match receiver.recv_timeout(Duration::from_millis(50)) {
                    Ok(m) => Some(m),
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => {
                        ending = true;
                        None
                    }
                }
            };
            let pairs = match message {
                // The end of the input: what is waiting is paired now.
                None => sync.flush(),
                Some(message) => match message.kind {
                    InputKind::CameraInfo => {
                        summary.received[2] += 1;
                        if running.is_none() {
                            match message
                                .camera_info()
                                .and_then(|info| convert::camera_from_info(&info))
                            {
                                Ok(camera) => {
                                    let path = args.out.join("camera_from_topic.yaml");
                                    std::fs::write(
                                        &path,
                                        convert::orb_settings_yaml(&camera, 5000.0, args.fps),
                                    )
                                    .with_context(|| format!("writing {}", path.display()))?;
                                    tracing::info!(
                                        "camera {}x{} fx {} from {}; settings in {}",
                                        camera.width,
                                        camera.height,
                                        camera.fx,
                                        args.inputs.camera_info_topic,
                                        path.display()
                                    );
                                    running = Some(start_system(args, path)?);
                                }
                                Err(e) => {
                                    summary.bad_camera_info += 1;
                                    tracing::warn!(
                                        "camera info on {}: {e}; ignored",
                                        args.inputs.camera_info_topic
                                    );
                                }
                            }
                        }
                        continue;
                    }
                    InputKind::Rgb | InputKind::Depth => {
                        let is_rgb = message.kind == InputKind::Rgb;
                        summary.received[usize::from(!is_rgb)] += 1;
                        let image = match message.image() {
                            Ok(image) => image,
                            Err(e) => {
                                summary.malformed += 1;
                                tracing::warn!(
                                    "{} message on {}: {e}; skipped",
                                    if is_rgb { "colour" } else { "depth" },
                                    if is_rgb {
                                        &args.inputs.rgb_topic
                                    } else {
                                        &args.inputs.depth_topic
                                    }
                                );
                                continue;
                            }
                        };
                        let stamp = image.header.stamp.as_secs_f64();
                        if is_rgb {
                            sync.push_rgb(stamp, image)
                        } else {
                            sync.push_depth(stamp, image)
                        }
                    }
                },
            };
            for (stamp, rgb, depth) in pairs {
                if args.frames.is_some_and(|n| summary.frames >= n) {
                    break;
                }
                let Some(r) = running.as_mut() else {
                    summary.waiting_for_camera_info += 1;
                    if last_wait_report.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
                        last_wait_report = Some(Instant::now());
                        tracing::warn!(
                            "waiting for camera info on {} ({} frames dropped so far)",
                            args.inputs.camera_info_topic,
                            summary.waiting_for_camera_info
                        );
                    }
                    continue;
                };
                let decoded = convert::rgb_from_image(&rgb).and_then(|c| {
                    convert::depth_from_image(&depth, r.depth_map_factor).map(|d| (c, d))
                });
                let (colour, (raw_depth, _invalid)) = match decoded {
                    Ok(x) => x,
                    Err(e) => {
                        summary.rejected_images += 1;
                        tracing::warn!("frame at {stamp:.6}: {e}; skipped");
                        continue;
                    }
                };
                if colour.dimensions() != (r.width, r.height)
                    || (depth.width, depth.height) != (r.width, r.height)
                {
                    summary.rejected_images += 1;
                    tracing::warn!(
                        "frame at {stamp:.6}: colour {}x{}, depth {}x{}, camera {}x{}; skipped",
                        rgb.width,
                        rgb.height,
                        depth.width,
                        depth.height,
                        r.width,
                        r.height
                    );
                    continue;
                }
                let colour = Arc::new(colour);
                let index = summary.frames as u64;
                summary.frames += 1;
                last_frame = Some(Instant::now());
                let record = r
                    .system
                    .track(index, stamp, Arc::clone(&colour), raw_depth.clone())
                    .with_context(|| format!("tracking the frame at {stamp:.6}"))?;
                let (pose, keyframe) = (record.report.world_from_camera, record.report.keyframe);
                let t = Time::from_secs_f64(stamp);
                if !first_stamp_sent {
                    first_stamp_sent = true;
                    let mut transforms = vec![convert::world_transform(t, &frames_names)];
                    if let Some(m) = &mounting {
                        transforms.push(m.camera_transform(t, &frames_names));
                    }
                    let world = TfMessage { transforms };
                    publish(sink, &mut summary, Output::TfStatic(&world));
                }
                let Some(pose) = pose else { continue };
                r.trajectory.push(stamp, pose);
                publish(
                    sink,
                    &mut summary,
                    Output::Pose(&convert::pose_stamped(&pose, t, &frames_names)),
                );
                summary.poses_published += 1;
                let to_camera = match &mounting {
                    Some(m) => m.base_transform(&pose, t, &frames_names),
                    None => convert::camera_transform(&pose, t, &frames_names),
                };
                let tf = TfMessage {
                    transforms: vec![to_camera],
                };
                publish(sink, &mut summary, Output::Tf(&tf));
                if keyframe {
                    let path = convert::path(&r.trajectory, &frames_names);
                    publish(sink, &mut summary, Output::Path(&path));
                }
            }
            if ending {
                break;
            }
        }
        summary.sync = sync.stats();
        let Some(r) = running else {
            tracing::warn!(
                "no camera info came on {}: nothing tracked, nothing written",
                args.inputs.camera_info_topic
            );
            return Ok(summary);
        };
        let last_stamp = r.trajectory.poses.last().map_or(0.0, |p| p.timestamp);
        let path = convert::path(&r.trajectory, &frames_names);
        let run = r.system.shutdown(&args.out, None, None)?;
        summary.run = Some(run);
        // The last keyframes' clouds; the final maps follow from the run directory.
        publish_map_updates(&r.map_updates, &frames_names, sink, &mut summary, false)?;
        publish(sink, &mut summary, Output::Path(&path));
        publish_run_outputs(
            &args.out,
            Time::from_secs_f64(last_stamp),
            &frames_names,
            sink,
            &mut summary,
        )?;
        tracing::info!("{}", summary.describe());
        let linger_start = Instant::now();
        while !stop.load(Ordering::Relaxed)
            && args
                .linger
                .is_none_or(|s| linger_start.elapsed().as_secs_f64() < s)
        {
            if last_poll.elapsed() >= poll {
                last_poll = Instant::now();
                maintain(sink, &mut summary);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Ok(summary)
    }

    /// Publishes what the mapping thread has sent since the last look: keyframe clouds and
    /// (when `snapshots`) the maps as they stand.
    fn publish_map_updates(
        updates: &crossbeam_channel::Receiver<MapUpdate>,
        frames: &Frames,
        sink: &mut dyn OutputSink,
        summary: &mut NodeSummary,
        snapshots: bool,
    ) -> anyhow::Result<()> {
        for update in updates.try_iter() {
            match update {
                MapUpdate::KeyframeCloud(k) => {
                    let t = Time::from_secs_f64(k.timestamp);
                    let m = convert::point_cloud2(&k.cloud, t, frames);
                    publish(sink, summary, Output::KeyframeCloud(&m));
                    summary.keyframe_clouds += 1;
                }
                MapUpdate::Snapshot(snapshot) if snapshots => {
                    let t = Time::from_secs_f64(snapshot.timestamp);
                    publish_maps(
                        &snapshot.cloud,
                        &snapshot.objects,
                        snapshot.grid.as_ref(),
                        Some(&snapshot.octree),
                        t,
                        frames,
                        sink,
                        summary,
                    );
                    summary.map_snapshots += 1;
                }
                MapUpdate::Snapshot(_) => {}
            }
        }
        Ok(())
    }

    /// Publishes a global cloud, object markers, a grid and an OctoMap; returns the cloud
    /// points, objects, grid cells and OctoMap bytes published.
    #[allow(clippy::too_many_arguments)]
    fn publish_maps(
        cloud: &sg_pointcloud::PointCloud,
        objects: &[sg_semantic::SemanticObject],
        grid: Option<&sg_octree::OccupancyGrid2D>,
        tree: Option<&sg_octree::OcTree>,
        t: Time,
        frames: &Frames,
        sink: &mut dyn OutputSink,
        summary: &mut NodeSummary,
    ) -> [usize; 4] {
        let mut sizes = [cloud.len(), objects.len(), 0, 0];
        publish(
            sink,
            summary,
            Output::Cloud(&convert::point_cloud2(cloud, t, frames)),
        );
        publish(
            sink,
            summary,
            Output::Objects(&convert::object_markers(objects, t, frames)),
        );
        if let Some(grid) = grid {
            sizes[2] = grid.cells.len();
            publish(
                sink,
                summary,
                Output::Grid(&convert::occupancy_grid(grid, t, frames)),
            );
        }
        if let Some(tree) = tree {
            let m = convert::octomap(tree, t, frames);
            sizes[3] = m.data.len();
            publish(sink, summary, Output::Octomap(&m));
        }
        sizes
    }

    /// Publishes the system's final outputs of the run directory: global cloud, objects,
    /// grid (origin as the system built it) and OctoMap.
    fn publish_run_outputs(
        run_dir: &Path,
        t: Time,
        frames: &Frames,
        sink: &mut dyn OutputSink,
        summary: &mut NodeSummary,
    ) -> anyhow::Result<()> {
        let cloud_path = run_dir.join("cloud.ply");
        let cloud = sg_pointcloud::read_ply(&cloud_path)
            .with_context(|| format!("reading {}", cloud_path.display()))?;
        let objects_path = run_dir.join("objects.json");
        let objects: Vec<_> = if objects_path.is_file() {
            let text = std::fs::read_to_string(&objects_path)
                .with_context(|| format!("reading {}", objects_path.display()))?;
            let db = sg_semantic::ObjectDatabase::from_json(
                &text,
                sg_semantic::DatabaseConfig::default(),
                &objects_path,
            )?;
            db.confirmed().cloned().collect()
        } else {
            Vec::new()
        };
        let grid_path = run_dir.join("map.yaml");
        let grid = if grid_path.is_file() && !cloud.is_empty() {
            Some(read_run_grid(&grid_path, &cloud)?)
        } else {
            None
        };
        let octomap_path = run_dir.join("octomap.bt");
        let tree = if octomap_path.is_file() {
            Some(sg_octree::OcTree::read_bt(&octomap_path)?)
        } else {
            None
        };
        summary.final_outputs = publish_maps(
            &cloud,
            &objects,
            grid.as_ref(),
            tree.as_ref(),
            t,
            frames,
            sink,
            summary,
        );
        Ok(())
    }
}

/// Serialises the tests of this binary that run the whole system and compare its trajectory
/// with a folder run: run side by side on 2 cores, the local-mapping thread's timing (and so
/// the trajectories) drifts past their bounds.
#[cfg(test)]
pub(crate) static SYSTEM_RUN_TESTS: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[cfg(test)]
mod tests {
    use super::*;
    use sg_geometry::trajectory::{evaluate, EvaluationOptions};

    /// `sg-slam run` arguments as the command line gives them (`--detector none`).
    fn run_args(dataset: PathBuf, out: PathBuf, config: Option<PathBuf>) -> RunArgs {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            run: RunArgs,
        }
        let mut argv = vec![
            "sg-slam-run".to_string(),
            "--dataset".into(),
            dataset.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--detector".into(),
            "none".into(),
            "--no-progress".into(),
            "--synchronous".into(),
        ];
        if let Some(c) = config {
            argv.extend(["--config".into(), c.display().to_string()]);
        }
        <Cli as clap::Parser>::try_parse_from(argv)
            .expect("run arguments parse")
            .run
    }

    fn write_bag(sequence: &Path, bag: &Path, extra: &[&str]) {
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/sg-ros/tests/py/write_bag.py");
        let out = std::process::Command::new("/usr/bin/python3")
            .arg(&script)
            .arg(sequence)
            .arg(bag)
            .args(extra)
            .output()
            .expect(
                "Debian's python3 runs (scripts/install-system-deps.sh installs python3-rosbag)",
            );
        assert!(
            out.status.success(),
            "write_bag.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }

    /// A bag written by Python's rosbag from an sg-sim sequence holds the folder's frames bit
    /// for bit, and `sg-slam run` on it gives the folder run's trajectory.
    #[test]
    fn a_rosbag_of_an_sg_sim_sequence_runs_like_the_folder() {
        let _serial = SYSTEM_RUN_TESTS.lock().unwrap_or_else(|e| e.into_inner());
        let dir = sg_testdata::scratch_dir("ros1-bag-vs-folder");
        let sequence = dir.join("walking_xyz");
        let mut options = sg_sim::SimOptions::new(sg_sim::Preset::WalkingXyz);
        options.frames = Some(40);
        sg_sim::Simulation::new(options)
            .expect("simulation")
            .write(&sequence)
            .expect("sequence");
        let bag_path = dir.join("walking_xyz.bag");
        write_bag(&sequence, &bag_path, &["--bgr"]);

        // The frames: same stamps, same colour bytes (bgr8 converted back), same raw depth
        // (32FC1 metres back to DepthMapFactor units).
        let camera = sg_geometry::RgbdCameraSettings::from_file(sequence.join("camera.yaml"))
            .expect("camera.yaml");
        let folder = sg_dataset::TumSequence::open_with_settings(&sequence, &camera).expect("open");
        let mut bag = RgbdBag::open(&bag_path, &RgbdTopics::default(), MAX_PAIR_DIFFERENCE)
            .expect("bag opens");
        assert_eq!((bag.len(), bag.unmatched()), (folder.len(), (0, 0)));
        assert_eq!(bag.camera().expect("camera info"), camera.camera);
        for i in 0..folder.len() {
            let a = folder.load_frame(i).expect("folder frame");
            let b = bag
                .load_frame(i, camera.depth_map_factor)
                .expect("bag frame");
            assert!((a.timestamp - b.timestamp).abs() < 1e-6, "frame {i}");
            assert!(
                a.rgb.as_raw() == b.rgb.as_raw(),
                "colour of frame {i} differs"
            );
            assert!(
                a.depth.raw.as_raw() == &b.depth,
                "depth of frame {i} differs"
            );
            assert_eq!(b.invalid_depth, 0);
        }
        drop(bag);

        let stop = || Arc::new(AtomicBool::new(false));
        let folder_out = dir.join("out_folder");
        let folder_run = super::super::run::run_with_stop(
            run_args(sequence.clone(), folder_out.clone(), None),
            stop(),
        )
        .expect("folder run");
        let bag_out = dir.join("out_bag");
        let bag_run = super::super::run::run_with_stop(
            run_args(bag_path.clone(), bag_out.clone(), None),
            stop(),
        )
        .expect("bag run");
        assert_eq!(bag_run.frames, folder_run.frames);
        assert_eq!(bag_run.tracked, folder_run.tracked);
        let read = |d: &Path| {
            sg_dataset::read_tum_trajectory(d.join("CameraTrajectory.txt")).expect("trajectory")
        };
        let (a, b) = (read(&folder_out), read(&bag_out));
        assert_eq!(a.timestamps(), b.timestamps());
        let gt = folder.groundtruth().expect("ground truth");
        let ate = |t| {
            evaluate(gt, t, &EvaluationOptions::default())
                .expect("ATE")
                .ape_translation
                .rmse
        };
        let (ate_folder, ate_bag) = (ate(&a), ate(&b));
        let max_difference = a
            .poses
            .iter()
            .zip(&b.poses)
            .map(|(p, q)| (p.pose.translation.vector - q.pose.translation.vector).norm())
            .fold(0.0f64, f64::max);
        eprintln!(
            "ATE folder {ate_folder:.6} m, bag {ate_bag:.6} m; largest position difference \
             {max_difference:.6} m"
        );
        // The input is identical (checked above, bit for bit) and both runs map on the
        // tracking thread (`--synchronous`), so the trajectories are the same. With the
        // local-mapping thread they differed by its timing: 0.9-6.3 mm on a loaded 2-core
        // machine.
        assert!(max_difference < 1e-9, "{max_difference}");
        assert!(
            (ate_folder - ate_bag).abs() < 1e-9,
            "{ate_folder} vs {ate_bag}"
        );
        // The settings derived from the bag's camera info give the folder's camera.
        let derived =
            sg_geometry::RgbdCameraSettings::from_file(bag_out.join("camera_from_bag.yaml"))
                .expect("derived settings");
        assert_eq!(derived.camera, camera.camera);
        assert!((derived.fps - 30.0).abs() < 0.01, "{}", derived.fps);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bags_without_camera_info_or_frames_are_clear_errors() {
        let dir = sg_testdata::scratch_dir("ros1-bag-errors");
        let sequence = dir.join("static");
        let mut options = sg_sim::SimOptions::new(sg_sim::Preset::Static);
        options.frames = Some(2);
        sg_sim::Simulation::new(options)
            .expect("simulation")
            .write(&sequence)
            .expect("sequence");
        let bag_path = dir.join("no_info.bag");
        write_bag(&sequence, &bag_path, &["--no-camera-info"]);
        let stop = Arc::new(AtomicBool::new(false));
        let err = run_bag(
            run_args(bag_path.clone(), dir.join("out"), None),
            &RgbdTopics::default(),
            stop.clone(),
        )
        .expect_err("no camera info");
        assert!(format!("{err:#}").contains("--config"), "{err:#}");
        let topics = RgbdTopics {
            depth: "/kinect/depth".into(),
            ..RgbdTopics::default()
        };
        let err = run_bag(
            run_args(bag_path.clone(), dir.join("out2"), None),
            &topics,
            stop,
        )
        .expect_err("no such topic");
        assert!(format!("{err:#}").contains("/kinect/depth"), "{err:#}");
        assert!(
            format!("{err:#}").contains("/camera/rgb/image_color"),
            "{err:#}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[cfg(test)]
mod live_tests {
    //! The live node loop on an in-memory sink (no middleware): bad input is reported,
    //! counted and survived; the frames that are good are all tracked.

    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    use sg_ros::msg::{Header, Image, Message, Octomap, PoseStamped, Time};
    use sg_ros::node::{Encoding, InputKind, InputMessage, Output, OutputSink};

    use super::live::{run_node, NodeArgs};

    #[derive(Default)]
    struct Recorder {
        poses: Vec<PoseStamped>,
        keyframe_clouds: usize,
        clouds: Vec<usize>,
        octomap: Option<Octomap>,
        octomaps: usize,
        objects: usize,
        grid_cells: Option<usize>,
    }

    impl OutputSink for Recorder {
        fn publish(&mut self, output: Output<'_>) -> sg_ros::Result<()> {
            match output {
                Output::Pose(m) => self.poses.push(m.clone()),
                Output::KeyframeCloud(_) => self.keyframe_clouds += 1,
                Output::Cloud(m) => self.clouds.push((m.width * m.height) as usize),
                Output::Octomap(m) => {
                    self.octomaps += 1;
                    self.octomap = Some(m.clone());
                }
                Output::Objects(_) => self.objects += 1,
                Output::Grid(m) => self.grid_cells = Some(m.data.len()),
                _ => {}
            }
            Ok(())
        }
    }

    pub(super) fn node_args(out: std::path::PathBuf, extra: &[&str]) -> NodeArgs {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            node: NodeArgs,
        }
        let mut argv = vec![
            "sg-slam-node".to_string(),
            "--out".into(),
            out.display().to_string(),
        ];
        argv.extend(extra.iter().map(|s| s.to_string()));
        <Cli as clap::Parser>::try_parse_from(argv)
            .expect("node arguments parse")
            .node
    }

    fn image(t: f64, w: u32, h: u32, encoding: &str, bytes_per_pixel: u32, data: Vec<u8>) -> Image {
        Image {
            header: Header::new(Time::from_secs_f64(t), "camera"),
            height: h,
            width: w,
            encoding: encoding.into(),
            is_bigendian: 0,
            step: w * bytes_per_pixel,
            data,
        }
    }

    fn input(kind: InputKind, m: &impl Message) -> InputMessage {
        InputMessage {
            kind,
            encoding: Encoding::Ros1,
            bytes: m.to_ros1(),
        }
    }

    #[test]
    fn bad_input_is_reported_counted_and_survived() {
        let dir = sg_testdata::scratch_dir("ros1-live-bad-input");
        let sequence = dir.join("static");
        let mut options = sg_sim::SimOptions::new(sg_sim::Preset::Static);
        options.frames = Some(12);
        sg_sim::Simulation::new(options)
            .expect("simulation")
            .write(&sequence)
            .expect("sequence");
        let camera = sg_geometry::RgbdCameraSettings::from_file(sequence.join("camera.yaml"))
            .expect("camera.yaml");
        let folder = sg_dataset::TumSequence::open_with_settings(&sequence, &camera).expect("open");
        let (w, h) = (camera.camera.width, camera.camera.height);
        let frame_images = |i: usize, t: f64| {
            let f = folder.load_frame(i).expect("frame");
            let rgb = image(t, w, h, "rgb8", 3, f.rgb.as_raw().clone());
            // 16UC1 millimetres from the raw depth (DepthMapFactor units).
            let mm: Vec<u8> = f
                .depth
                .raw
                .as_raw()
                .iter()
                .flat_map(|&d| {
                    ((f64::from(d) / camera.depth_map_factor * 1000.0).round() as u16).to_le_bytes()
                })
                .collect();
            (rgb, image(t, w, h, "16UC1", 2, mm), f.timestamp)
        };
        let (sender, receiver) = std::sync::mpsc::channel();
        let send = |m: InputMessage| sender.send(m).expect("send");
        // Two good pairs before any camera info: dropped while waiting.
        for i in 0..2 {
            let (rgb, depth, _) = frame_images(i, 1.0 + i as f64 * 0.1);
            send(input(InputKind::Rgb, &rgb));
            send(input(InputKind::Depth, &depth));
        }
        // Camera info bytes cut short, then one without calibration: both unusable.
        let info = sg_ros::convert::camera_info(
            &camera.camera,
            Time::from_secs_f64(2.0),
            &sg_ros::Frames::default(),
        );
        let mut cut = input(InputKind::CameraInfo, &info);
        cut.bytes.truncate(40);
        send(cut);
        let mut uncalibrated = info.clone();
        uncalibrated.k = [0.0; 9];
        send(input(InputKind::CameraInfo, &uncalibrated));
        send(input(InputKind::CameraInfo, &info));
        // Malformed bytes, an unknown encoding, too little data, a wrong size.
        let (rgb, depth, _) = frame_images(2, 3.0);
        let mut truncated = input(InputKind::Rgb, &rgb);
        truncated.bytes.truncate(1000);
        send(truncated);
        let mut yuv = rgb.clone();
        yuv.encoding = "yuv422".into();
        send(input(InputKind::Rgb, &yuv));
        send(input(InputKind::Depth, &depth));
        let short = image(3.2, w, h, "rgb8", 3, vec![0; 100]);
        send(input(InputKind::Rgb, &short));
        send(input(
            InputKind::Depth,
            &image(3.2, w, h, "32FC1", 4, vec![0; (w * h * 4) as usize]),
        ));
        send(input(
            InputKind::Rgb,
            &image(3.4, 4, 2, "rgb8", 3, vec![0; 24]),
        ));
        send(input(
            InputKind::Depth,
            &image(3.4, 4, 2, "32FC1", 4, vec![0; 32]),
        ));
        // Then the whole sequence at its own stamps, after all of that.
        for i in 0..folder.len() {
            let t0 = folder.load_frame(0).expect("frame").timestamp;
            let (_, _, t) = frame_images(i, 0.0);
            let (rgb, depth, _) = frame_images(i, 10.0 + (t - t0));
            send(input(InputKind::Rgb, &rgb));
            send(input(InputKind::Depth, &depth));
        }
        drop(sender);
        let out = dir.join("out");
        let args = node_args(
            out.clone(),
            &["--linger", "0", "--detector", "none", "--maps-every", "1"],
        );
        let mut sink = Recorder::default();
        let summary = run_node(
            &args,
            &mut sink,
            &receiver,
            Arc::new(AtomicBool::new(false)),
        )
        .expect("node");
        eprintln!("{}", summary.describe());
        assert_eq!(summary.waiting_for_camera_info, 2);
        assert_eq!(summary.bad_camera_info, 2);
        assert_eq!(summary.malformed, 1, "the truncated colour message");
        // yuv422, too little data, and the 4x2 pair of the wrong size.
        assert_eq!(summary.rejected_images, 3);
        // The last pair of the sequence, waiting for a later message, is paired when the
        // input ends (the channel closes).
        let run = summary.run.as_ref().expect("system ran");
        assert_eq!(summary.frames, folder.len());
        assert_eq!(run.frames, summary.frames);
        assert_eq!(run.tracked, summary.frames, "every good frame is tracked");
        assert_eq!(sink.poses.len(), summary.frames);
        assert!(sink.poses.iter().all(|p| p.header.frame_id == "map"));
        // Every keyframe's cloud from the mapping thread, and the maps after each keyframe
        // (every one of them: the node's queue is large enough here), then the final ones.
        assert!(run.keyframes >= 1);
        assert_eq!(sink.keyframe_clouds as u64, run.keyframes);
        assert_eq!(summary.keyframe_clouds as u64, run.keyframes);
        assert_eq!(summary.map_snapshots as u64, run.keyframes);
        assert_eq!(sink.octomaps, summary.map_snapshots + 1);
        assert_eq!(sink.objects, summary.map_snapshots + 1);
        let cloud = sg_pointcloud::read_ply(out.join("cloud.ply")).expect("cloud.ply");
        assert_eq!(sink.clouds.last().copied(), Some(cloud.len()));
        let octomap = sink.octomap.expect("octomap published");
        assert!(octomap.binary && !octomap.data.is_empty());
        assert!(sink.grid_cells.is_some_and(|n| n > 0));
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[cfg(all(test, feature = "ros1"))]
mod ros1_node_tests {
    //! `sg-slam ros1 node` against Debian's real ROS 1: the test starts its own `rosmaster`
    //! on a free loopback port, plays a bag (written by Python's rosbag from an sg-sim
    //! sequence) with `rosbag play`, and a rospy subscriber checks the node's outputs; then
    //! the master is killed and restarted. Run with
    //! `ROSRUST_MSG_PATH=/usr/share cargo test -p sg-slam --features ros1 ros1_node_tests`.

    use std::io::{BufRead, BufReader, Read};
    use std::path::Path;
    use std::process::{Command, Stdio};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    use sg_geometry::trajectory::{evaluate, EvaluationOptions};

    use super::live::run_ros1_node;
    use super::live_tests::node_args;

    /// Ends the child (by its own pid) when dropped.
    use sg_testdata::ros1::{free_port, ros_command, start_master, Peer};

    /// Starts a rospy listener and waits for its "ready" line; it ends once an OctoMap came
    /// (`until_stdin` false) or once a line is written to its standard input.
    fn listen(
        master_uri: &str,
        home: &Path,
        seconds: u32,
        until_stdin: bool,
    ) -> (Peer, BufReader<std::process::ChildStdout>) {
        let script = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("crates/sg-ros/tests/py/ros1_node_listen.py");
        let until = if until_stdin { "stdin" } else { "octomap" };
        let mut child = ros_command("/usr/bin/python3", master_uri, home)
            .arg(&script)
            .args([
                "/sg_slam",
                &seconds.to_string(),
                until,
                "camera_rgb_optical_frame",
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("python3 rospy listener");
        let mut out = BufReader::new(child.stdout.take().expect("stdout"));
        let mut line = String::new();
        out.read_line(&mut line).expect("listener ready line");
        assert!(line.contains("ready"), "listener: {line}");
        (Peer(child), out)
    }

    fn finish(mut listener: (Peer, BufReader<std::process::ChildStdout>)) -> serde_json::Value {
        let mut text = String::new();
        listener
            .1
            .read_to_string(&mut text)
            .expect("listener output");
        let status = listener.0 .0.wait().expect("listener exit");
        assert!(status.success(), "listener failed: {text}");
        serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"))
    }

    fn f(v: &serde_json::Value) -> f64 {
        v.as_f64().expect("number")
    }

    #[test]
    fn rospy_receives_the_live_outputs_and_a_master_restart_is_survived() {
        let _serial = super::SYSTEM_RUN_TESTS
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let dir = sg_testdata::scratch_dir("ros1-live-node");
        let sequence = dir.join("walking_xyz");
        let mut options = sg_sim::SimOptions::new(sg_sim::Preset::WalkingXyz);
        options.frames = Some(60);
        sg_sim::Simulation::new(options)
            .expect("simulation")
            .write(&sequence)
            .expect("sequence");
        let bag = dir.join("walking_xyz.bag");
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/sg-ros/tests/py/write_bag.py");
        let written = Command::new("/usr/bin/python3")
            .arg(&script)
            .arg(&sequence)
            .arg(&bag)
            .arg("--bgr")
            .output()
            .expect("python3 rosbag");
        assert!(
            written.status.success(),
            "{}",
            String::from_utf8_lossy(&written.stderr)
        );

        // The reference: `sg-slam run` on the folder with the same detector.
        let folder_out = dir.join("out_folder");
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            run: super::RunArgs,
        }
        let folder_args = <Cli as clap::Parser>::try_parse_from([
            "sg-slam-run",
            "--dataset",
            &sequence.display().to_string(),
            "--out",
            &folder_out.display().to_string(),
            "--detector",
            "annotations",
            "--no-progress",
            "--synchronous",
        ])
        .expect("run arguments")
        .run;
        super::super::run::run_with_stop(folder_args, Arc::new(AtomicBool::new(false)))
            .expect("folder run");

        let port = free_port();
        let master_uri = format!("http://127.0.0.1:{port}/");
        let home = dir.join("ros_home");
        std::fs::create_dir_all(&home).expect("ROS_HOME");
        let master = start_master(port, &home);
        // Set before rosrust starts its threads (rosrust reads them at init).
        std::env::set_var("ROS_MASTER_URI", &master_uri);
        std::env::set_var("ROS_IP", "127.0.0.1");
        std::env::set_var("ROS_HOME", &home);
        let mut listener = listen(&master_uri, &home, 180, true);

        let node_out = dir.join("out_node");
        let args = node_args(
            node_out.clone(),
            &[
                "--detector",
                "annotations",
                "--annotations",
                &sequence.display().to_string(),
                "--idle-timeout",
                "4",
                "--peer-poll-ms",
                "300",
                "--rgb-topic",
                "/camera/rgb/image_color",
                "--maps-every",
                "2",
                "--config",
                &sequence.join("camera.yaml").display().to_string(),
                "--synchronous",
                "--base-frame",
                "base_link",
                "--camera-mounting",
                "0.05,0.02,0.6,0,0.25,-0.1",
            ],
        );
        let stop = Arc::new(AtomicBool::new(false));
        let node_stop = Arc::clone(&stop);
        let node = std::thread::spawn(move || run_ros1_node(&args, node_stop));
        // The node subscribes at start; rosbag play waits 2 s after advertising so the
        // connections are made before the first message.
        std::thread::sleep(Duration::from_secs(2));
        let played = ros_command("rosbag", &master_uri, &home)
            .args(["play", "-q", "-d", "2", "-r", "0.5"])
            .arg(&bag)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .output()
            .expect("rosbag play");
        assert!(
            played.status.success(),
            "{}",
            String::from_utf8_lossy(&played.stderr)
        );
        // The node writes its run directory at the end (summary.json last) and then
        // publishes the final maps; the listener stops a few seconds after.
        let waited = Instant::now();
        while !node_out.join("summary.json").is_file() && waited.elapsed().as_secs() < 150 {
            std::thread::sleep(Duration::from_millis(200));
        }
        std::thread::sleep(Duration::from_secs(5));
        if let Some(stdin) = listener.0 .0.stdin.as_mut() {
            use std::io::Write;
            writeln!(stdin, "end").ok();
        }
        let got = finish(listener);
        eprintln!("messages per topic: {}", got["counts"]);

        // The maps came while the frames were still coming, not only at the end: an OctoMap
        // (with cloud, markers and grid) arrived before the last pose, every keyframe's cloud
        // arrived, and the final maps came after the live ones.
        let counts = &got["counts"];
        let first_octomap_at = got["poses_at_first_octomap"].as_u64().expect("an OctoMap");
        assert!(
            first_octomap_at < 60,
            "first OctoMap after {first_octomap_at} poses"
        );
        assert!(counts["octomap"].as_u64() >= Some(2), "{counts}");
        assert_eq!(counts["octomap"], counts["objects"]);
        assert_eq!(counts["octomap"], counts["cloud"]);

        // Poses: one per frame, in `map`, equal (in sg-slam's world) to the node's tracking.
        let poses = got["poses"].as_array().expect("poses");
        assert_eq!(poses.len(), 60, "a pose per frame");
        assert!(poses.iter().all(|p| p["frame_id"] == "map"));
        let world_from_map = sg_ros::map_from_world().inverse();
        let received: Vec<sg_geometry::trajectory::StampedPose> = poses
            .iter()
            .map(|p| {
                let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    f(&p["q"][3]),
                    f(&p["q"][0]),
                    f(&p["q"][1]),
                    f(&p["q"][2]),
                ));
                let map_from_camera = nalgebra::Isometry3::from_parts(
                    nalgebra::Translation3::new(f(&p["p"][0]), f(&p["p"][1]), f(&p["p"][2])),
                    q,
                );
                sg_geometry::trajectory::StampedPose::new(
                    f(&p["stamp"]),
                    world_from_map * map_from_camera,
                )
            })
            .collect();
        let received = sg_geometry::trajectory::Trajectory::new(received);
        // tf2 (Debian's python3-tf2-ros) looks up map -> camera through map -> base_link
        // (/tf) and the mounting base_link -> camera (/tf_static): every pose's own transform.
        let looked_up = got["tf2"].as_array().expect("tf2 lookups");
        assert_eq!(looked_up.len(), poses.len());
        for (t, p) in looked_up.iter().zip(poses) {
            assert!(t.get("error").is_none(), "tf2: {t}");
            assert!((f(&t["stamp"]) - f(&p["stamp"])).abs() < 1e-6);
            for k in 0..3 {
                assert!((f(&t["p"][k]) - f(&p["p"][k])).abs() < 1e-9, "{t} vs {p}");
            }
            let dot: f64 = (0..4).map(|k| f(&t["q"][k]) * f(&p["q"][k])).sum();
            assert!(dot.abs() > 1.0 - 1e-12, "{t} vs {p}");
        }
        let read = |d: &Path| {
            sg_dataset::read_tum_trajectory(d.join("CameraTrajectory.txt")).expect("trajectory")
        };
        let (folder_traj, node_traj) = (read(&folder_out), read(&node_out));
        assert_eq!(folder_traj.timestamps(), node_traj.timestamps());
        let largest = |a: &sg_geometry::trajectory::Trajectory,
                       b: &sg_geometry::trajectory::Trajectory| {
            a.poses
                .iter()
                .zip(&b.poses)
                .map(|(p, q)| {
                    assert!((p.timestamp - q.timestamp).abs() < 1e-6);
                    (p.pose.translation.vector - q.pose.translation.vector).norm()
                })
                .fold(0.0f64, f64::max)
        };
        let node_vs_folder = largest(&folder_traj, &node_traj);
        let live_vs_folder = largest(&folder_traj, &received);
        let truth = sg_dataset::TumSequence::open(&sequence)
            .expect("sequence")
            .groundtruth()
            .expect("ground truth")
            .clone();
        let ate = |t| {
            evaluate(&truth, t, &EvaluationOptions::default())
                .expect("ATE")
                .ape_translation
                .rmse
        };
        let (ate_folder, ate_node, ate_live) = (ate(&folder_traj), ate(&node_traj), ate(&received));
        eprintln!(
            "node vs folder run: largest position difference {node_vs_folder:.6} m, live poses \
             vs folder {live_vs_folder:.6} m; ATE folder {ate_folder:.6} node {ate_node:.6} \
             live {ate_live:.6} m"
        );
        // Same input bit for bit (the bag test) and both runs map on the tracking thread
        // (`--synchronous`): measured 0 m. The bound stays above 0 for the detection thread,
        // whose answers are waited for with a timeout (`Detection.timeout_ms`) that a loaded
        // machine can exceed; the accuracy check is the ATE below.
        assert!(node_vs_folder < 0.01, "{node_vs_folder}");
        assert!(
            (ate_folder - ate_node).abs() < 0.002,
            "{ate_folder} vs {ate_node}"
        );

        // Clouds, markers, grid, OctoMap as the node's run directory holds them.
        let kf = &got["keyframe_cloud"];
        assert_eq!(kf["frame_id"], "map");
        assert_eq!(kf["fields"], serde_json::json!(["x", "y", "z", "rgb"]));
        assert!(kf["n"].as_u64().expect("n") > 100);
        let cloud = sg_pointcloud::read_ply(node_out.join("cloud.ply")).expect("cloud.ply");
        assert_eq!(got["cloud"]["n"].as_u64(), Some(cloud.len() as u64));
        let p = cloud.points()[0];
        let first = &got["cloud"]["first"];
        // map = (z, -x, -y) of sg-slam's world.
        assert!((f(&first[0]) - f64::from(p[2])).abs() < 1e-6);
        assert!((f(&first[1]) + f64::from(p[0])).abs() < 1e-6);
        assert!((f(&first[2]) + f64::from(p[1])).abs() < 1e-6);
        let objects_text = std::fs::read_to_string(node_out.join("objects.json")).expect("objects");
        let path = node_out.join("objects.json");
        let db = sg_semantic::ObjectDatabase::from_json(
            &objects_text,
            sg_semantic::DatabaseConfig::default(),
            &path,
        )
        .expect("objects.json");
        let objects: Vec<_> = db.confirmed().cloned().collect();
        eprintln!("{} confirmed objects", objects.len());
        assert!(
            !objects.is_empty(),
            "walking_xyz has static objects to find"
        );
        let markers = got["objects"].as_array().expect("markers");
        let expected = sg_ros::convert::object_markers(
            &objects,
            sg_ros::msg::Time::default(),
            &sg_ros::Frames::default(),
        );
        assert_eq!(markers.len(), expected.markers.len());
        for (m, e) in markers.iter().zip(&expected.markers) {
            assert_eq!(m["text"], e.text.as_str());
            assert_eq!(m["type"], e.marker_type);
            assert_eq!(m["frame_id"], "map");
            assert!((f(&m["p"][0]) - e.pose.position.x).abs() < 1e-9);
        }
        assert_eq!(got["grid"]["frame_id"], "map");
        let grid = sg_octree::OccupancyGrid2D::read_map_server(node_out.join("map.yaml"))
            .expect("map.yaml");
        assert_eq!(got["grid"]["cells"].as_u64(), Some(grid.cells.len() as u64));
        let octomap = &got["octomap"];
        assert_eq!(octomap["type"], "octomap_msgs/Octomap");
        assert_eq!(octomap["md5sum"], sg_ros::ros1_node::OCTOMAP_MD5);
        assert_eq!(octomap["id"], "OcTree");
        assert_eq!(octomap["binary"], 1);
        assert_eq!(octomap["rest"], 0);
        let tree = sg_octree::OcTree::read_bt(node_out.join("octomap.bt")).expect("octomap.bt");
        let expected =
            sg_ros::convert::octomap(&tree, sg_ros::msg::Time::default(), &Default::default());
        assert_eq!(octomap["bytes"].as_u64(), Some(expected.data.len() as u64));

        // The master goes away and comes back as a new process on the same port: the node
        // reports it, goes on, and registers everything with the new master, so a new
        // subscriber gets the latched outputs and the master lists the node's subscriptions.
        drop(master);
        std::thread::sleep(Duration::from_secs(2));
        let _master = start_master(port, &home);
        std::thread::sleep(Duration::from_secs(2));
        let again = finish(listen(&master_uri, &home, 20, false));
        assert_eq!(again["cloud"]["n"].as_u64(), Some(cloud.len() as u64));
        assert_eq!(
            again["octomap"]["bytes"].as_u64(),
            Some(expected.data.len() as u64)
        );
        let state = ros_command("/usr/bin/python3", &master_uri, &home)
            .args([
                "-c",
                "import sys, xmlrpc.client; s = xmlrpc.client.ServerProxy(sys.argv[1]).getSystemState('/t')[2]; \
                 print([t for t, nodes in s[1] if '/sg_slam' in nodes])",
                &master_uri,
            ])
            .output()
            .expect("python3 xmlrpc");
        let subscribed = String::from_utf8_lossy(&state.stdout).to_string();
        assert!(
            subscribed.contains("/camera/rgb/image_color"),
            "{subscribed}"
        );
        assert!(subscribed.contains("/camera/depth/image"), "{subscribed}");
        stop.store(true, Ordering::Relaxed);
        let summary = node.join().expect("node thread").expect("node");
        eprintln!("{}", summary.describe());
        assert_eq!(summary.frames, 60);
        let run = summary.run.as_ref().expect("the system ran");
        assert_eq!(summary.keyframe_clouds as u64, run.keyframes);
        assert_eq!(
            counts["keyframe_cloud"].as_u64(),
            Some(summary.keyframe_clouds as u64)
        );
        assert_eq!(
            counts["octomap"].as_u64(),
            Some(summary.map_snapshots as u64 + 1)
        );
        assert!(summary.peer_lost >= 1, "the lost master is reported");
        assert_eq!(summary.peer_restarts, 1);
        std::fs::remove_dir_all(&dir).ok();
    }
}
