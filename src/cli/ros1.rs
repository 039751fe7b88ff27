//! `sg-slam ros1 ...`: ROS 1 without a ROS installation.
//!
//! - `sg-slam ros1 bag-info --bag FILE`: the topics of a ROS 1 `.bag` (v2.0), the RGB-D
//!   frames it pairs and its camera info.
//! - `sg-slam ros1 run-bag --dataset FILE.bag --out DIR [topic flags] [--mcap FILE]
//!   [every flag of sg-slam run]`: tracks a bag as `sg-slam run` tracks a folder (also
//!   reached by `sg-slam run --dataset FILE.bag` with the TUM topic names), optionally writing
//!   the outputs as an MCAP file.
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
    let mut system = System::new(settings, detector)?;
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
        // The input is identical (checked above, bit for bit). The trajectories still differ
        // by the timing of the local-mapping thread (local BA finishing before or after a
        // given frame is tracked): measured 0.9-3.2 mm here on a loaded 2-core machine, against
        // 0.011 mm between two folder runs started alike. Exact equality needs a synchronous
        // local-mapping setting in the system (sg-tracking has LocalMappingMode::Synchronous).
        assert!(max_difference < 0.005, "{max_difference}");
        assert!(
            (ate_folder - ate_bag).abs() < 0.002,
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
