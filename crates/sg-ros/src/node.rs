//! What a live node (ROS 1 or ROS 2) exchanges with the SLAM loop, independent of the
//! middleware: raw input messages in ([`InputMessage`], decoded here with this crate's
//! readers), sg-slam's outputs out through an [`OutputSink`], and the peer's health
//! ([`PeerEvent`]) so the loop can report a master that went away or came back.

use crate::error::Result;
use crate::msg::{
    CameraInfo, Decode, Image, MarkerArray, OccupancyGrid, Octomap, Path, PointCloud2, PoseStamped,
    TfMessage,
};

/// Which input topic a message came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// Colour `sensor_msgs/Image`.
    Rgb,
    /// Depth `sensor_msgs/Image`.
    Depth,
    /// `sensor_msgs/CameraInfo`.
    CameraInfo,
}

/// The serialisation of a raw message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 1 wire format.
    Ros1,
    /// ROS 2 CDR (with its encapsulation header).
    Cdr,
}

/// One raw message as received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputMessage {
    /// The topic it came on.
    pub kind: InputKind,
    /// How it is serialised.
    pub encoding: Encoding,
    /// The bytes.
    pub bytes: Vec<u8>,
}

impl InputMessage {
    /// Decodes an image message.
    pub fn image(&self) -> Result<Image> {
        decode(self)
    }

    /// Decodes a camera info message.
    pub fn camera_info(&self) -> Result<CameraInfo> {
        decode(self)
    }
}

fn decode<M: Decode>(m: &InputMessage) -> Result<M> {
    match m.encoding {
        Encoding::Ros1 => M::from_ros1(&m.bytes),
        Encoding::Cdr => M::from_cdr(&m.bytes),
    }
}

/// One output message of the node.
#[derive(Debug, Clone, Copy)]
pub enum Output<'a> {
    /// The camera pose of a frame.
    Pose(&'a PoseStamped),
    /// `map -> camera`.
    Tf(&'a TfMessage),
    /// `map -> sg_world` (static).
    TfStatic(&'a TfMessage),
    /// The trajectory so far.
    Path(&'a Path),
    /// The global cloud.
    Cloud(&'a PointCloud2),
    /// One keyframe's cloud.
    KeyframeCloud(&'a PointCloud2),
    /// Object markers.
    Objects(&'a MarkerArray),
    /// The 2D grid.
    Grid(&'a OccupancyGrid),
    /// The OctoMap.
    Octomap(&'a Octomap),
}

/// What happened to the node's peer (the ROS 1 master) since the last look.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerEvent {
    /// The peer stopped answering (the reason).
    Lost(String),
    /// The peer answers again as another process (a restarted master): everything was
    /// registered anew.
    Restarted,
    /// The peer answers again as the same process.
    Back,
}

/// Where the node's outputs go (a ROS 1 node, a ROS 2 node, a test recorder).
pub trait OutputSink {
    /// Publishes one output.
    fn publish(&mut self, output: Output<'_>) -> Result<()>;

    /// Looks after the connection to the peer (called about every `poll` of the loop); the
    /// default has nothing to look after.
    fn maintain(&mut self) -> Vec<PeerEvent> {
        Vec::new()
    }
}
