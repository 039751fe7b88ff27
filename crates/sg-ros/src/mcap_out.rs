//! MCAP output with ROS 2 encodings: every channel has message encoding `cdr` and a schema
//! of encoding `ros2msg` named with the ROS 2 type (`geometry_msgs/msg/PoseStamped`), as
//! `ros2 bag record -s mcap` writes them, so Foxglove, `ros2 bag` and Python's
//! `mcap-ros2-support` read the file. Chunks are not compressed (the `mcap` crate is built
//! without its zstd / lz4 codecs to keep the build light).
//!
//! [`write_run_mcap`] turns the outputs of an `sg-slam run` directory into such a file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use sg_geometry::trajectory::Trajectory;
use sg_octree::{GridProjection, OcTree, OccupancyGrid2D};
use sg_pointcloud::PointCloud;
use sg_semantic::{DatabaseConfig, ObjectDatabase};

use crate::convert::{self, Frames};
use crate::error::{Result, RosError};
use crate::msg::{Message, TfMessage, Time};

/// Topic names of the published outputs (ROS 2 style, no `rt/` prefix).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `geometry_msgs/PoseStamped`, the camera pose per frame.
    pub pose: String,
    /// `nav_msgs/Path`, the trajectory so far.
    pub path: String,
    /// `sensor_msgs/PointCloud2`, one keyframe's cloud.
    pub keyframe_cloud: String,
    /// `sensor_msgs/PointCloud2`, the global cloud.
    pub cloud: String,
    /// `visualization_msgs/MarkerArray`, the semantic objects.
    pub objects: String,
    /// `nav_msgs/OccupancyGrid`, the 2D grid.
    pub grid: String,
    /// `octomap_msgs/Octomap`, the binary OctoMap.
    pub octomap: String,
    /// `tf2_msgs/TFMessage`, `map -> camera`.
    pub tf: String,
    /// `tf2_msgs/TFMessage`, `map -> sg_world`.
    pub tf_static: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            pose: "/sg_slam/pose".into(),
            path: "/sg_slam/path".into(),
            keyframe_cloud: "/sg_slam/keyframe_cloud".into(),
            cloud: "/sg_slam/cloud".into(),
            objects: "/sg_slam/objects".into(),
            grid: "/sg_slam/map".into(),
            octomap: "/sg_slam/octomap".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
        }
    }
}

/// Writes ROS 2 messages into an MCAP file (one channel per topic, registered on first use).
pub struct McapRosWriter<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<String, (u16, &'static str)>,
    sequence: u32,
    messages: u64,
}

impl McapRosWriter<BufWriter<File>> {
    /// Creates `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let file = File::create(path).map_err(|source| RosError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::new(BufWriter::new(file))
    }
}

impl<W: Write + Seek> McapRosWriter<W> {
    /// Writes into `sink`.
    pub fn new(sink: W) -> Result<Self> {
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .library(concat!("sg-ros ", env!("CARGO_PKG_VERSION")));
        Ok(Self {
            writer: mcap::Writer::with_options(sink, options)?,
            channels: BTreeMap::new(),
            sequence: 0,
            messages: 0,
        })
    }

    /// Writes `message` on `topic`, logged at `time`. A topic keeps the type of its first
    /// message; another type on it is an error.
    pub fn write<M: Message>(&mut self, topic: &str, time: Time, message: &M) -> Result<()> {
        let channel = match self.channels.get(topic) {
            Some(&(id, ty)) if ty == M::ROS2_TYPE => id,
            Some(&(_, ty)) => {
                return Err(RosError::Config(format!(
                    "topic {topic} carries {ty}, not {}",
                    M::ROS2_TYPE
                )))
            }
            None => {
                let schema =
                    self.writer
                        .add_schema(M::ROS2_TYPE, "ros2msg", M::ros2_schema().as_bytes())?;
                let id = self
                    .writer
                    .add_channel(schema, topic, "cdr", &BTreeMap::new())?;
                self.channels.insert(topic.to_string(), (id, M::ROS2_TYPE));
                id
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        let t = time.as_nanos();
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: self.sequence,
                log_time: t,
                publish_time: t,
            },
            &message.to_cdr(),
        )?;
        self.messages += 1;
        Ok(())
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Writes the summary and footer.
    pub fn finish(mut self) -> Result<u64> {
        self.writer.finish()?;
        Ok(self.messages)
    }
}

/// What [`write_run_mcap`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMcapStats {
    /// The file.
    pub path: PathBuf,
    /// Messages written.
    pub messages: u64,
    /// Camera poses (one `PoseStamped` and one `/tf` each).
    pub poses: usize,
    /// Points of the global cloud.
    pub cloud_points: usize,
    /// Confirmed objects.
    pub objects: usize,
    /// Grid cells.
    pub grid_cells: usize,
    /// Bytes of the OctoMap's binary stream.
    pub octomap_bytes: usize,
}

/// The 2D grid's frame as sg-slam's system builds it: up is world -y, the floor at the 2nd
/// percentile of the cloud's heights (`map.yaml` keeps only the in-plane origin).
pub fn system_grid_projection(cloud: &PointCloud) -> Result<GridProjection> {
    let mut heights: Vec<f32> = cloud.points().iter().map(|p| -p[1]).collect();
    heights.sort_by(f32::total_cmp);
    let floor = heights.get(heights.len() / 50).copied().unwrap_or(0.0) as f64;
    Ok(GridProjection::with_up(
        -Vector3::y(),
        Point3::new(0.0, -floor, 0.0),
    )?)
}

/// The 2D grid of a run directory's `map.yaml` (+ its PGM) with its `grid_from_world`: the
/// file's own key, or for a file without it the frame [`system_grid_projection`] gives
/// `cloud`.
pub fn read_run_grid(yaml: &Path, cloud: &PointCloud) -> Result<OccupancyGrid2D> {
    let (mut grid, frame) = sg_robot::mapio::read_map_with_frame(yaml)
        .map_err(|e| RosError::Config(format!("the 2D grid: {e}")))?;
    grid.grid_from_world = match frame {
        Some(frame) => frame,
        None => system_grid_projection(cloud)?.grid_from_world,
    };
    Ok(grid)
}

/// Writes the outputs of the run directory `run_dir` (`CameraTrajectory.txt`, `cloud.ply`,
/// `objects.json`, `map.yaml` + `map.pgm`, `octomap.bt`) as an MCAP file: per camera pose a
/// `PoseStamped` and a `/tf` `map -> camera` at the pose's time; at the first pose's time the
/// `/tf_static` `map -> sg_world`; at the last pose's time the `Path`, the global cloud, the
/// object markers, the grid and the OctoMap. A missing optional output (no objects, ...) is
/// skipped; a missing trajectory is an error.
pub fn write_run_mcap(
    run_dir: &Path,
    out: &Path,
    frames: &Frames,
    topics: &Topics,
) -> Result<RunMcapStats> {
    frames.validate()?;
    let trajectory: Trajectory =
        sg_dataset::read_tum_trajectory(run_dir.join("CameraTrajectory.txt"))?;
    let mut w = McapRosWriter::create(out)?;
    let first = trajectory
        .poses
        .first()
        .map_or(Time::default(), |p| Time::from_secs_f64(p.timestamp));
    let last = trajectory
        .poses
        .last()
        .map_or(Time::default(), |p| Time::from_secs_f64(p.timestamp));
    w.write(
        &topics.tf_static,
        first,
        &TfMessage {
            transforms: vec![convert::world_transform(first, frames)],
        },
    )?;
    for p in &trajectory.poses {
        let t = Time::from_secs_f64(p.timestamp);
        w.write(&topics.pose, t, &convert::pose_stamped(&p.pose, t, frames))?;
        w.write(
            &topics.tf,
            t,
            &TfMessage {
                transforms: vec![convert::camera_transform(&p.pose, t, frames)],
            },
        )?;
    }
    w.write(&topics.path, last, &convert::path(&trajectory, frames))?;
    let mut stats = RunMcapStats {
        path: out.to_path_buf(),
        messages: 0,
        poses: trajectory.len(),
        cloud_points: 0,
        objects: 0,
        grid_cells: 0,
        octomap_bytes: 0,
    };
    let cloud_path = run_dir.join("cloud.ply");
    let cloud = if cloud_path.is_file() {
        let cloud = sg_pointcloud::read_ply(&cloud_path)?;
        w.write(
            &topics.cloud,
            last,
            &convert::point_cloud2(&cloud, last, frames),
        )?;
        stats.cloud_points = cloud.len();
        Some(cloud)
    } else {
        None
    };
    let objects_path = run_dir.join("objects.json");
    if objects_path.is_file() {
        let text = std::fs::read_to_string(&objects_path).map_err(|source| RosError::Io {
            path: objects_path.clone(),
            source,
        })?;
        let db = ObjectDatabase::from_json(&text, DatabaseConfig::default(), &objects_path)?;
        let objects: Vec<_> = db.confirmed().cloned().collect();
        stats.objects = objects.len();
        w.write(
            &topics.objects,
            last,
            &convert::object_markers(&objects, last, frames),
        )?;
    }
    let grid_path = run_dir.join("map.yaml");
    if let (true, Some(cloud)) = (grid_path.is_file(), cloud.as_ref()) {
        let grid = read_run_grid(&grid_path, cloud)?;
        stats.grid_cells = grid.cells.len();
        w.write(
            &topics.grid,
            last,
            &convert::occupancy_grid(&grid, last, frames),
        )?;
    }
    let octomap_path = run_dir.join("octomap.bt");
    if octomap_path.is_file() {
        let tree = OcTree::read_bt(&octomap_path)?;
        let msg = convert::octomap(&tree, last, frames);
        stats.octomap_bytes = msg.data.len();
        w.write(&topics.octomap, last, &msg)?;
    }
    stats.messages = w.finish()?;
    Ok(stats)
}
