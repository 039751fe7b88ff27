//! A ROS 2 node (feature `ros2`) on `ros2-client` 0.12, a pure-Rust DDS/RTPS stack
//! (RustDDS): no ROS 2 installation is needed, and any DDS peer that speaks the ROS 2
//! conventions (topics `rt/<name>`, types `pkg::msg::dds_::Type_`) talks to it.
//!
//! Out: the messages of [`crate::convert`], serialised by this crate's CDR code
//! ([`Message::to_cdr`], checked against `mcap-ros2-support`) and handed to the DDS writer as
//! pre-encoded bytes, so ROS 1, ROS 2 and MCAP share one mapping. Pose, TF and the keyframe
//! cloud are reliable and volatile (keep last 10); path, global cloud, objects, grid, OctoMap
//! and `/tf_static` are reliable and transient-local (keep last 1, the ROS 2 "latched"
//! idiom), so a late subscriber asking for transient-local gets the last one.
//!
//! In: `sensor_msgs/Image` (colour, depth) and `sensor_msgs/CameraInfo` subscriptions
//! (best-effort, volatile: they match camera drivers' `SensorDataQoS` images and volatile
//! camera info, and reliable or transient-local publishers too),
//! decoded by serde mirrors of the ROS 2 types and handed to a channel as
//! [`InputMessage`]s (re-encoded as CDR, read back by this crate's readers).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile,
};
use serde::{Deserialize, Serialize, Serializer};

use crate::bag::RgbdTopics;
use crate::error::{Result, RosError};
use crate::mcap_out::Topics;
use crate::msg::{self, Message};
use crate::node::{Encoding, InputKind, InputMessage, Output, OutputSink};

fn dds_error(context: &str, e: impl std::fmt::Debug) -> RosError {
    RosError::Config(format!("ROS 2 {context}: {e:?}"))
}

/// A message already in CDR: the body after the 4-byte encapsulation header, written as
/// it is (a tuple of bytes has no length prefix and no padding in CDR).
struct PreEncoded(Vec<u8>);

impl std::fmt::Debug for PreEncoded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} CDR bytes", self.0.len())
    }
}

impl Serialize for PreEncoded {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = serializer.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

/// The ROS 2 name of a topic `/a/b/c`: namespace `/a/b`, base `c`.
pub fn ros2_name(topic: &str) -> Result<Name> {
    let trimmed = topic.trim_end_matches('/');
    let absolute = if trimmed.starts_with('/') {
        trimmed.to_string()
    } else {
        format!("/{trimmed}")
    };
    let (namespace, base) = absolute
        .rsplit_once('/')
        .ok_or_else(|| RosError::Config(format!("topic {topic:?}")))?;
    let namespace = if namespace.is_empty() { "/" } else { namespace };
    Name::new(namespace, base).map_err(|e| dds_error(&format!("topic name {topic:?}"), e))
}

/// The ROS 2 type name of a message (`geometry_msgs/msg/PoseStamped`).
fn type_name<M: Message>() -> MessageTypeName {
    let mut parts = M::ROS2_TYPE.split('/');
    let package = parts.next().unwrap_or_default();
    let name = parts.next_back().unwrap_or_default();
    MessageTypeName::new(package, name)
}

fn volatile_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// The inputs' subscriptions (images, camera info): best-effort and volatile, the weakest
/// offer a reader can ask for, so they match camera drivers (ROS 2 `SensorDataQoS`:
/// best-effort, volatile; camera info volatile) as well as reliable or transient-local
/// publishers (DDS matches a writer whose offer is at least the reader's request).
fn input_qos(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

fn latched_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

struct Writer {
    publisher: Publisher<PreEncoded>,
}

impl Writer {
    fn new<M: Message>(node: &mut Node, topic: &str, qos: QosProfile) -> Result<Self> {
        let dds_topic = node
            .create_topic(&ros2_name(topic)?, type_name::<M>(), &qos)
            .map_err(|e| dds_error(&format!("topic {topic}"), e))?;
        let publisher = node
            .create_publisher::<PreEncoded>(&dds_topic, Some(qos))
            .map_err(|e| dds_error(&format!("publisher {topic}"), e))?;
        Ok(Self { publisher })
    }

    fn send<M: Message>(&self, m: &M) -> Result<()> {
        let cdr = m.to_cdr();
        self.publisher
            .publish(PreEncoded(cdr[4..].to_vec()))
            .map_err(|e| dds_error(&format!("publishing {}", M::ROS2_TYPE), e))
    }
}

/// Publishers of sg-slam's outputs on a ROS 2 domain.
pub struct Ros2Publisher {
    pose: Writer,
    tf: Writer,
    tf_static: Writer,
    path: Writer,
    cloud: Writer,
    keyframe_cloud: Writer,
    objects: Writer,
    grid: Writer,
    octomap: Writer,
    cmd_vel: Writer,
}

impl Ros2Publisher {
    /// Creates the publishers of `topics` (and `cmd_vel`) on `node`.
    pub fn new(node: &mut Node, topics: &Topics, cmd_vel: &str) -> Result<Self> {
        Ok(Self {
            pose: Writer::new::<msg::PoseStamped>(node, &topics.pose, volatile_qos())?,
            tf: Writer::new::<msg::TfMessage>(node, &topics.tf, volatile_qos())?,
            tf_static: Writer::new::<msg::TfMessage>(node, &topics.tf_static, latched_qos())?,
            path: Writer::new::<msg::Path>(node, &topics.path, latched_qos())?,
            cloud: Writer::new::<msg::PointCloud2>(node, &topics.cloud, latched_qos())?,
            keyframe_cloud: Writer::new::<msg::PointCloud2>(
                node,
                &topics.keyframe_cloud,
                volatile_qos(),
            )?,
            objects: Writer::new::<msg::MarkerArray>(node, &topics.objects, latched_qos())?,
            grid: Writer::new::<msg::OccupancyGrid>(node, &topics.grid, latched_qos())?,
            octomap: Writer::new::<msg::Octomap>(node, &topics.octomap, latched_qos())?,
            cmd_vel: Writer::new::<msg::Twist>(node, cmd_vel, volatile_qos())?,
        })
    }

    /// Publishes a robot command.
    pub fn cmd_vel(&self, m: &msg::Twist) -> Result<()> {
        self.cmd_vel.send(m)
    }
}

// serde mirrors of the ROS 2 input types, for the DDS reader.

#[derive(Deserialize)]
struct TimeDds {
    sec: i32,
    nanosec: u32,
}

#[derive(Deserialize)]
struct HeaderDds {
    stamp: TimeDds,
    frame_id: String,
}

impl HeaderDds {
    fn header(self) -> msg::Header {
        msg::Header {
            seq: 0,
            stamp: msg::Time {
                sec: self.stamp.sec,
                nanosec: self.stamp.nanosec,
            },
            frame_id: self.frame_id,
        }
    }
}

#[derive(Deserialize)]
struct ImageDds {
    header: HeaderDds,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    data: Vec<u8>,
}

#[derive(Deserialize)]
struct RoiDds {
    x_offset: u32,
    y_offset: u32,
    height: u32,
    width: u32,
    do_rectify: bool,
}

#[derive(Deserialize)]
struct CameraInfoDds {
    header: HeaderDds,
    height: u32,
    width: u32,
    distortion_model: String,
    d: Vec<f64>,
    k: [f64; 9],
    r: [f64; 9],
    p: [f64; 12],
    binning_x: u32,
    binning_y: u32,
    roi: RoiDds,
}

impl From<ImageDds> for msg::Image {
    fn from(m: ImageDds) -> Self {
        msg::Image {
            header: m.header.header(),
            height: m.height,
            width: m.width,
            encoding: m.encoding,
            is_bigendian: m.is_bigendian,
            step: m.step,
            data: m.data,
        }
    }
}

impl From<CameraInfoDds> for msg::CameraInfo {
    fn from(m: CameraInfoDds) -> Self {
        msg::CameraInfo {
            header: m.header.header(),
            height: m.height,
            width: m.width,
            distortion_model: m.distortion_model,
            d: m.d,
            k: m.k,
            r: m.r,
            p: m.p,
            binning_x: m.binning_x,
            binning_y: m.binning_y,
            roi: msg::RegionOfInterest {
                x_offset: m.roi.x_offset,
                y_offset: m.roi.y_offset,
                height: m.roi.height,
                width: m.roi.width,
                do_rectify: m.roi.do_rectify,
            },
        }
    }
}

/// A ROS 2 node for the SLAM loop: the output publishers and the input subscriptions
/// (read on a thread of their own, feeding the channel).
pub struct Ros2Node {
    publisher: Ros2Publisher,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    _node: Node,
    _context: Context,
}

impl Ros2Node {
    /// Joins DDS domain `domain_id` as node `name`, creates the publishers of `topics` and
    /// `cmd_vel`, and subscribes to `inputs` (sending what arrives to `sender`).
    pub fn start(
        domain_id: u16,
        name: &str,
        topics: &Topics,
        cmd_vel: &str,
        inputs: &RgbdTopics,
        sender: Sender<InputMessage>,
    ) -> Result<Self> {
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|e| dds_error("context", e))?;
        let node_name = NodeName::new("/", name).map_err(|e| dds_error("node name", e))?;
        let mut node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| dds_error("node", e))?;
        let publisher = Ros2Publisher::new(&mut node, topics, cmd_vel)?;
        let sensor_qos = input_qos(100);
        let info_qos = input_qos(10);
        let subscribe = |topic: &str, qos: QosProfile, type_name: MessageTypeName| {
            let t = node
                .create_topic(&ros2_name(topic)?, type_name, &qos)
                .map_err(|e| dds_error(&format!("topic {topic}"), e))?;
            Ok::<_, RosError>((t, qos))
        };
        let (rgb_topic, rgb_qos) =
            subscribe(&inputs.rgb, sensor_qos.clone(), type_name::<msg::Image>())?;
        let (depth_topic, depth_qos) =
            subscribe(&inputs.depth, sensor_qos, type_name::<msg::Image>())?;
        let (info_topic, info_qos) = subscribe(
            &inputs.camera_info,
            info_qos,
            type_name::<msg::CameraInfo>(),
        )?;
        let rgb = node
            .create_subscription::<ImageDds>(&rgb_topic, Some(rgb_qos))
            .map_err(|e| dds_error("colour subscription", e))?;
        let depth = node
            .create_subscription::<ImageDds>(&depth_topic, Some(depth_qos))
            .map_err(|e| dds_error("depth subscription", e))?;
        let info = node
            .create_subscription::<CameraInfoDds>(&info_topic, Some(info_qos))
            .map_err(|e| dds_error("camera info subscription", e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let reader_stop = Arc::clone(&stop);
        let reader = std::thread::Builder::new()
            .name("sg-ros2-input".into())
            .spawn(move || {
                let send = |kind: InputKind, cdr: Vec<u8>| {
                    sender
                        .send(InputMessage {
                            kind,
                            encoding: Encoding::Cdr,
                            bytes: cdr,
                        })
                        .is_ok()
                };
                while !reader_stop.load(Ordering::Relaxed) {
                    let mut any = false;
                    // A sample that does not deserialise is dropped by the reader (an
                    // error here): it is skipped, the loop goes on.
                    while let Ok(Some((m, _))) = info.take() {
                        any = true;
                        if !send(InputKind::CameraInfo, msg::CameraInfo::from(m).to_cdr()) {
                            return;
                        }
                    }
                    while let Ok(Some((m, _))) = rgb.take() {
                        any = true;
                        if !send(InputKind::Rgb, msg::Image::from(m).to_cdr()) {
                            return;
                        }
                    }
                    while let Ok(Some((m, _))) = depth.take() {
                        any = true;
                        if !send(InputKind::Depth, msg::Image::from(m).to_cdr()) {
                            return;
                        }
                    }
                    if !any {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
            })
            .map_err(|e| dds_error("input thread", e))?;
        Ok(Self {
            publisher,
            stop,
            reader: Some(reader),
            _node: node,
            _context: context,
        })
    }

    /// The publishers.
    pub fn publisher(&self) -> &Ros2Publisher {
        &self.publisher
    }
}

impl Drop for Ros2Node {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

impl OutputSink for Ros2Node {
    fn publish(&mut self, output: Output<'_>) -> Result<()> {
        let p = &self.publisher;
        match output {
            Output::Pose(m) => p.pose.send(m),
            Output::Tf(m) => p.tf.send(m),
            Output::TfStatic(m) => p.tf_static.send(m),
            Output::Path(m) => p.path.send(m),
            Output::Cloud(m) => p.cloud.send(m),
            Output::KeyframeCloud(m) => p.keyframe_cloud.send(m),
            Output::Objects(m) => p.objects.send(m),
            Output::Grid(m) => p.grid.send(m),
            Output::Octomap(m) => p.octomap.send(m),
        }
    }
}

// serde mirrors of nav_msgs/Odometry, for the base's odometry reader. serde has no arrays
// longer than 32; in CDR a fixed array is its elements one after the other, so 32 + 4 is
// the same bytes as 36.

#[derive(Deserialize)]
struct Vector3Dds {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Deserialize)]
struct QuaternionDds {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Deserialize)]
struct Covariance36Dds {
    first: [f64; 32],
    rest: [f64; 4],
}

impl Covariance36Dds {
    fn array(&self) -> [f64; 36] {
        let mut a = [0.0; 36];
        a[..32].copy_from_slice(&self.first);
        a[32..].copy_from_slice(&self.rest);
        a
    }
}

#[derive(Deserialize)]
struct PoseWithCovarianceDds {
    position: Vector3Dds,
    orientation: QuaternionDds,
    covariance: Covariance36Dds,
}

#[derive(Deserialize)]
struct TwistWithCovarianceDds {
    linear: Vector3Dds,
    angular: Vector3Dds,
    covariance: Covariance36Dds,
}

#[derive(Deserialize)]
struct OdometryDds {
    header: HeaderDds,
    child_frame_id: String,
    pose: PoseWithCovarianceDds,
    twist: TwistWithCovarianceDds,
}

impl From<Vector3Dds> for msg::Vector3 {
    fn from(v: Vector3Dds) -> Self {
        msg::Vector3::new(v.x, v.y, v.z)
    }
}

impl From<OdometryDds> for msg::Odometry {
    fn from(m: OdometryDds) -> Self {
        let q = m.pose.orientation;
        msg::Odometry {
            header: m.header.header(),
            child_frame_id: m.child_frame_id,
            pose_covariance: m.pose.covariance.array(),
            twist_covariance: m.twist.covariance.array(),
            pose: msg::Pose {
                position: m.pose.position.into(),
                orientation: msg::Quaternion {
                    x: q.x,
                    y: q.y,
                    z: q.z,
                    w: q.w,
                },
            },
            twist: msg::Twist {
                linear: m.twist.linear.into(),
                angular: m.twist.angular.into(),
            },
        }
    }
}

/// The ROS 2 side of a [`crate::base::RosBase`]: a `geometry_msgs/Twist` writer and a
/// `nav_msgs/Odometry` subscription read on a thread of its own (stopped on drop).
pub struct Ros2BaseLink {
    cmd_vel: Writer,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    _node: Node,
    _context: Context,
}

impl crate::base::TwistTransport for Ros2BaseLink {
    fn send_twist(&mut self, twist: &msg::Twist) -> Result<()> {
        self.cmd_vel.send(twist)
    }
}

impl Drop for Ros2BaseLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

/// A robot base on ROS 2 domain `domain_id` (node `name`): commands to `cmd_vel` (reliable,
/// volatile), odometry from `odometry` (a sample that does not deserialise is dropped by the
/// DDS reader; one with non-finite numbers is counted by the base).
pub fn ros2_base(
    domain_id: u16,
    name: &str,
    cmd_vel: &str,
    odometry: &str,
    config: crate::base::RosBaseConfig,
) -> Result<crate::base::RosBase<Ros2BaseLink>> {
    let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
        .map_err(|e| dds_error("context", e))?;
    let node_name = NodeName::new("/", name).map_err(|e| dds_error("node name", e))?;
    let mut node = context
        .new_node(node_name, NodeOptions::new().enable_rosout(false))
        .map_err(|e| dds_error("node", e))?;
    let cmd_vel = Writer::new::<msg::Twist>(&mut node, cmd_vel, volatile_qos())?;
    let qos = QosProfile::subscription_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 10 });
    let topic = node
        .create_topic(&ros2_name(odometry)?, type_name::<msg::Odometry>(), &qos)
        .map_err(|e| dds_error(&format!("topic {odometry}"), e))?;
    let reader = node
        .create_subscription::<OdometryDds>(&topic, Some(qos))
        .map_err(|e| dds_error("odometry subscription", e))?;
    let (sender, receiver) = std::sync::mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    let reader_stop = Arc::clone(&stop);
    let thread = std::thread::Builder::new()
        .name("sg-ros2-odometry".into())
        .spawn(move || {
            while !reader_stop.load(Ordering::Relaxed) {
                let mut any = false;
                while let Ok(Some((m, _))) = reader.take() {
                    any = true;
                    let raw = crate::base::RawOdometry {
                        encoding: Encoding::Cdr,
                        bytes: msg::Odometry::from(m).to_cdr(),
                    };
                    if sender.send(raw).is_err() {
                        return;
                    }
                }
                if !any {
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
        })
        .map_err(|e| dds_error("odometry thread", e))?;
    let link = Ros2BaseLink {
        cmd_vel,
        stop,
        reader: Some(thread),
        _node: node,
        _context: context,
    };
    Ok(crate::base::RosBase::new(link, receiver, config))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_and_type_names_follow_ros2() {
        let n = ros2_name("/sg_slam/pose").expect("name");
        assert_eq!(
            n.to_dds_name("rt", &NodeName::new("/", "x").expect("node"), ""),
            "rt/sg_slam/pose"
        );
        let n = ros2_name("/tf").expect("name");
        assert_eq!(
            n.to_dds_name("rt", &NodeName::new("/", "x").expect("node"), ""),
            "rt/tf"
        );
        assert_eq!(
            type_name::<msg::PoseStamped>().dds_msg_type(),
            "geometry_msgs::msg::dds_::PoseStamped_"
        );
        assert_eq!(
            type_name::<msg::PointCloud2>().dds_msg_type(),
            "sensor_msgs::msg::dds_::PointCloud2_"
        );
    }
}
