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
