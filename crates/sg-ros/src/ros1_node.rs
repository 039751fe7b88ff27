//! A ROS 1 node (feature `ros1`, the pure-Rust client `rosrust` 0.9) publishing sg-slam's
//! outputs. Messages are serialised by this crate's own ROS 1 code ([`Message::to_ros1`],
//! checked byte for byte against genpy) and sent as rosrust raw messages carrying the type
//! name, MD5 sum and definition of `rosrust_msg`'s generated types (built from Debian's
//! `.msg` files: `ROSRUST_MSG_PATH=/usr/share`), so the one mapping of [`crate::convert`]
//! serves ROS 1, ROS 2 and MCAP alike.
//!
//! The master is found through `ROS_MASTER_URI` (rosrust's rules). A master that goes away
//! is survived (publishing neither panics nor blocks; errors are returned), but rosrust 0.9
//! does not re-register with a *restarted* master: the node must then be restarted.

use rosrust::{Publisher, RawMessage, RawMessageDescription};

use crate::error::{Result, RosError};
use crate::mcap_out::Topics;
use crate::msg::{
    MarkerArray, Message, OccupancyGrid, Path, PointCloud2, PoseStamped, TfMessage, Twist,
};

fn ros_error(context: &str, e: impl std::fmt::Display) -> RosError {
    RosError::Config(format!("ROS 1 {context}: {e}"))
}

/// Publishers of sg-slam's outputs on a ROS 1 master.
pub struct Ros1Publisher {
    pose: Publisher<RawMessage>,
    tf: Publisher<RawMessage>,
    path: Publisher<RawMessage>,
    cloud: Publisher<RawMessage>,
    keyframe_cloud: Publisher<RawMessage>,
    objects: Publisher<RawMessage>,
    grid: Publisher<RawMessage>,
    cmd_vel: Publisher<RawMessage>,
}

fn advertise<R: rosrust::Message>(topic: &str) -> Result<Publisher<RawMessage>> {
    rosrust::publish_with_description::<RawMessage>(
        topic,
        10,
        RawMessageDescription::from_message::<R>(),
    )
    .map_err(|e| ros_error(&format!("advertising {topic}"), e))
}

fn send<M: Message>(publisher: &Publisher<RawMessage>, message: &M) -> Result<()> {
    publisher
        .send(RawMessage(message.to_ros1()))
        .map_err(|e| ros_error(&format!("publishing {}", M::ROS1_TYPE), e))
}

impl Ros1Publisher {
    /// Starts the node `name` (no SIGINT capture: the caller decides) and advertises the
    /// topics; `cmd_vel` is the robot command topic.
    pub fn start(name: &str, topics: &Topics, cmd_vel: &str) -> Result<Self> {
        rosrust::try_init_with_options(name, false).map_err(|e| ros_error("init", e))?;
        use rosrust_msg::{geometry_msgs, nav_msgs, sensor_msgs, tf2_msgs, visualization_msgs};
        Ok(Self {
            pose: advertise::<geometry_msgs::PoseStamped>(&topics.pose)?,
            tf: advertise::<tf2_msgs::TFMessage>(&topics.tf)?,
            path: advertise::<nav_msgs::Path>(&topics.path)?,
            cloud: advertise::<sensor_msgs::PointCloud2>(&topics.cloud)?,
            keyframe_cloud: advertise::<sensor_msgs::PointCloud2>(&topics.keyframe_cloud)?,
            objects: advertise::<visualization_msgs::MarkerArray>(&topics.objects)?,
            grid: advertise::<nav_msgs::OccupancyGrid>(&topics.grid)?,
            cmd_vel: advertise::<geometry_msgs::Twist>(cmd_vel)?,
        })
    }

    /// Subscribers currently connected to the pose topic.
    pub fn pose_subscribers(&self) -> usize {
        self.pose.subscriber_count()
    }

    /// Publishes a camera pose.
    pub fn pose(&self, m: &PoseStamped) -> Result<()> {
        send(&self.pose, m)
    }

    /// Publishes TF.
    pub fn tf(&self, m: &TfMessage) -> Result<()> {
        send(&self.tf, m)
    }

    /// Publishes the path.
    pub fn path(&self, m: &Path) -> Result<()> {
        send(&self.path, m)
    }

    /// Publishes the global cloud.
    pub fn cloud(&self, m: &PointCloud2) -> Result<()> {
        send(&self.cloud, m)
    }

    /// Publishes a keyframe cloud.
    pub fn keyframe_cloud(&self, m: &PointCloud2) -> Result<()> {
        send(&self.keyframe_cloud, m)
    }

    /// Publishes the object markers.
    pub fn objects(&self, m: &MarkerArray) -> Result<()> {
        send(&self.objects, m)
    }

    /// Publishes the 2D grid.
    pub fn grid(&self, m: &OccupancyGrid) -> Result<()> {
        send(&self.grid, m)
    }

    /// Publishes a robot command.
    pub fn cmd_vel(&self, m: &Twist) -> Result<()> {
        send(&self.cmd_vel, m)
    }
}
