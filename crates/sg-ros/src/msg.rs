//! The standard ROS message types sg-slam publishes and reads, as plain Rust structs that
//! serialise to the ROS 1 wire format and to ROS 2 CDR ([`crate::wire`]), with the ROS 2
//! message definitions (`ros2msg` schemas, as MCAP and rosbag2 store them).
//!
//! The structs follow the ROS 2 field names; where the ROS 1 type differs it is in the wire
//! code only: `std_msgs/Header` has a `seq` in ROS 1 ([`Header::seq`], not written in CDR),
//! and `visualization_msgs/Marker` has the texture / mesh-file fields of ROS 2 (Humble and
//! later) only in CDR.

use crate::error::{Result, RosError};
use crate::wire::{Flavor, Reader, Writer};

/// A ROS message: its type names, its ROS 2 definition and its serialisation.
pub trait Message {
    /// ROS 1 type name, e.g. `geometry_msgs/PoseStamped`.
    const ROS1_TYPE: &'static str;
    /// ROS 2 type name, e.g. `geometry_msgs/msg/PoseStamped`.
    const ROS2_TYPE: &'static str;
    /// Writes the fields.
    fn write(&self, w: &mut Writer);

    /// The ROS 2 `.msg` definition with every dependency appended (the `ros2msg` schema
    /// encoding of MCAP and rosbag2).
    fn ros2_schema() -> String {
        ros2_schema(&ros2_short_name(Self::ROS2_TYPE))
    }

    /// The message in the ROS 1 wire format.
    fn to_ros1(&self) -> Vec<u8> {
        let mut w = Writer::new(Flavor::Ros1);
        self.write(&mut w);
        w.into_bytes()
    }

    /// The message as a CDR payload (with its encapsulation header).
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = Writer::new(Flavor::Cdr);
        self.write(&mut w);
        w.into_bytes()
    }
}

/// A message that can also be read back.
pub trait Decode: Sized {
    /// Reads the fields.
    fn read(r: &mut Reader<'_>) -> Result<Self>;

    /// Reads a whole ROS 1 message.
    fn from_ros1(data: &[u8]) -> Result<Self> {
        Self::read(&mut Reader::new(Flavor::Ros1, data)?)
    }

    /// Reads a whole CDR payload.
    fn from_cdr(data: &[u8]) -> Result<Self> {
        Self::read(&mut Reader::new(Flavor::Cdr, data)?)
    }
}

fn ros2_short_name(full: &str) -> String {
    // "pkg/msg/Name" -> "pkg/Name" (the spelling of the `MSG:` lines).
    full.split_once("/msg/")
        .map_or(full.to_string(), |(pkg, name)| format!("{pkg}/{name}"))
}

/// `builtin_interfaces/Time` (ROS 1 `time`): seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// From seconds (e.g. a TUM timestamp); rounds to the nearest nanosecond, clamps to the
    /// representable range (negative and NaN times give zero).
    pub fn from_secs_f64(t: f64) -> Self {
        if !(t.is_finite() && t > 0.0) {
            return Self::default();
        }
        let total = (t * 1e9).round().min(i32::MAX as f64 * 1e9) as u64;
        Self {
            sec: (total / 1_000_000_000) as i32,
            nanosec: (total % 1_000_000_000) as u32,
        }
    }

    /// As seconds.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Nanoseconds since the epoch (the MCAP log time).
    pub fn as_nanos(&self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// ROS 1 sequence number (not part of the ROS 2 header).
    pub seq: u32,
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame, without a leading slash (e.g. `map`).
    pub frame_id: String,
}

impl Header {
    /// A header in `frame_id` at `stamp`.
    pub fn new(stamp: Time, frame_id: &str) -> Self {
        Self {
            seq: 0,
            stamp,
            frame_id: frame_id.to_string(),
        }
    }

    fn write(&self, w: &mut Writer) {
        if w.flavor() == Flavor::Ros1 {
            w.u32(self.seq);
        }
        w.time(self.stamp);
        w.string(&self.frame_id);
    }

    fn read(r: &mut Reader<'_>, flavor: Flavor) -> Result<Self> {
        let seq = if flavor == Flavor::Ros1 { r.u32()? } else { 0 };
        Ok(Self {
            seq,
            stamp: r.time()?,
            frame_id: r.string()?,
        })
    }
}

/// `geometry_msgs/Point` and `geometry_msgs/Vector3` (same fields).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl Vector3 {
    /// From components.
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }

    fn write(&self, w: &mut Writer) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self> {
        Ok(Self {
            x: r.f64()?,
            y: r.f64()?,
            z: r.f64()?,
        })
    }
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (scalar part).
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity.
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    fn write(&self, w: &mut Writer) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
        w.f64(self.w);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self> {
        Ok(Self {
            x: r.f64()?,
            y: r.f64()?,
            z: r.f64()?,
            w: r.f64()?,
        })
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    fn write(&self, w: &mut Writer) {
        self.position.write(w);
        self.orientation.write(w);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self> {
        Ok(Self {
            position: Vector3::read(r)?,
            orientation: Quaternion::read(r)?,
        })
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Header (frame of the pose).
    pub header: Header,
    /// The pose of the child (camera) in `header.frame_id`.
    pub pose: Pose,
}

impl Message for PoseStamped {
    const ROS1_TYPE: &'static str = "geometry_msgs/PoseStamped";
    const ROS2_TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        self.pose.write(w);
    }
}

impl Decode for PoseStamped {
    fn read(r: &mut Reader<'_>) -> Result<Self> {
        let flavor = r_flavor(r);
        Ok(Self {
            header: Header::read(r, flavor)?,
            pose: Pose::read(r)?,
        })
    }
}

fn r_flavor(r: &Reader<'_>) -> Flavor {
    r.flavor()
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// Header (the parent frame).
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// Translation of the child in the parent.
    pub translation: Vector3,
    /// Rotation of the child in the parent.
    pub rotation: Quaternion,
}

impl Message for TransformStamped {
    const ROS1_TYPE: &'static str = "geometry_msgs/TransformStamped";
    const ROS2_TYPE: &'static str = "geometry_msgs/msg/TransformStamped";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.translation.write(w);
        self.rotation.write(w);
    }
}

/// `tf2_msgs/TFMessage` (the `/tf` and `/tf_static` topics).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    /// Transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Message for TfMessage {
    const ROS1_TYPE: &'static str = "tf2_msgs/TFMessage";
    const ROS2_TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    fn write(&self, w: &mut Writer) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.write(w);
        }
    }
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Path {
    /// Header.
    pub header: Header,
    /// Poses in time order.
    pub poses: Vec<PoseStamped>,
}

impl Message for Path {
    const ROS1_TYPE: &'static str = "nav_msgs/Path";
    const ROS2_TYPE: &'static str = "nav_msgs/msg/Path";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.seq_len(self.poses.len());
        for p in &self.poses {
            p.write(w);
        }
    }
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

impl Message for Twist {
    const ROS1_TYPE: &'static str = "geometry_msgs/Twist";
    const ROS2_TYPE: &'static str = "geometry_msgs/msg/Twist";
    fn write(&self, w: &mut Writer) {
        self.linear.write(w);
        self.angular.write(w);
    }
}

impl Decode for Twist {
    fn read(r: &mut Reader<'_>) -> Result<Self> {
        Ok(Self {
            linear: Vector3::read(r)?,
            angular: Vector3::read(r)?,
        })
    }
}

/// `nav_msgs/Odometry`: a base's dead-reckoned pose in `header.frame_id` (`odom`) and its
/// body twist in `child_frame_id` (`base_link`), with covariances (row-major 6x6: x, y, z,
/// rotation about x, y, z).
#[derive(Debug, Clone, PartialEq)]
pub struct Odometry {
    /// Header (the odometry frame).
    pub header: Header,
    /// The base's frame (of the twist).
    pub child_frame_id: String,
    /// Pose of the base in the odometry frame.
    pub pose: Pose,
    /// Covariance of the pose.
    pub pose_covariance: [f64; 36],
    /// Twist of the base in its own frame.
    pub twist: Twist,
    /// Covariance of the twist.
    pub twist_covariance: [f64; 36],
}

impl Default for Odometry {
    fn default() -> Self {
        Self {
            header: Header::default(),
            child_frame_id: String::new(),
            pose: Pose::default(),
            pose_covariance: [0.0; 36],
            twist: Twist::default(),
            twist_covariance: [0.0; 36],
        }
    }
}

impl Message for Odometry {
    const ROS1_TYPE: &'static str = "nav_msgs/Odometry";
    const ROS2_TYPE: &'static str = "nav_msgs/msg/Odometry";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        w.f64_array(&self.pose_covariance);
        self.twist.write(w);
        w.f64_array(&self.twist_covariance);
    }
}

impl Decode for Odometry {
    fn read(r: &mut Reader<'_>) -> Result<Self> {
        let flavor = r_flavor(r);
        Ok(Self {
            header: Header::read(r, flavor)?,
            child_frame_id: r.string()?,
            pose: Pose::read(r)?,
            pose_covariance: r.f64_array()?,
            twist: Twist::read(r)?,
            twist_covariance: r.f64_array()?,
        })
    }
}

/// `sensor_msgs/PointField`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointField {
    /// Field name (`x`, `rgb`, ...).
    pub name: String,
    /// Byte offset in the point.
    pub offset: u32,
    /// Datatype constant ([`PointField::FLOAT32`], ...).
    pub datatype: u8,
    /// Elements in the field.
    pub count: u32,
}

impl PointField {
    /// `UINT8`.
    pub const UINT8: u8 = 2;
    /// `UINT32`.
    pub const UINT32: u8 = 6;
    /// `FLOAT32`.
    pub const FLOAT32: u8 = 7;
    /// `FLOAT64`.
    pub const FLOAT64: u8 = 8;

    fn write(&self, w: &mut Writer) {
        w.string(&self.name);
        w.u32(self.offset);
        w.u8(self.datatype);
        w.u32(self.count);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self> {
        Ok(Self {
            name: r.string()?,
            offset: r.u32()?,
            datatype: r.u8()?,
            count: r.u32()?,
        })
    }
}

/// `sensor_msgs/PointCloud2`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud2 {
    /// Header.
    pub header: Header,
    /// Rows (1 for an unorganised cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Layout of a point.
    pub fields: Vec<PointField>,
    /// Byte order of the data.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// Point data.
    pub data: Vec<u8>,
    /// True when no point is invalid (NaN).
    pub is_dense: bool,
}

impl Message for PointCloud2 {
    const ROS1_TYPE: &'static str = "sensor_msgs/PointCloud2";
    const ROS2_TYPE: &'static str = "sensor_msgs/msg/PointCloud2";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.seq_len(self.fields.len());
        for f in &self.fields {
            f.write(w);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.bytes(&self.data);
        w.bool(self.is_dense);
    }
}

impl Decode for PointCloud2 {
    fn read(r: &mut Reader<'_>) -> Result<Self> {
        let flavor = r_flavor(r);
        let header = Header::read(r, flavor)?;
        let height = r.u32()?;
        let width = r.u32()?;
        let n = r.seq_len(9)?;
        let fields = (0..n).map(|_| PointField::read(r)).collect::<Result<_>>()?;
        Ok(Self {
            header,
            height,
            width,
            fields,
            is_bigendian: r.bool()?,
            point_step: r.u32()?,
            row_step: r.u32()?,
            data: r.bytes()?.to_vec(),
            is_dense: r.bool()?,
        })
    }
}

/// `std_msgs/ColorRGBA`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ColorRgba {
    /// Red, 0..1.
    pub r: f32,
    /// Green, 0..1.
    pub g: f32,
    /// Blue, 0..1.
    pub b: f32,
    /// Alpha, 0..1.
    pub a: f32,
}

impl ColorRgba {
    fn write(&self, w: &mut Writer) {
        w.f32(self.r);
        w.f32(self.g);
        w.f32(self.b);
        w.f32(self.a);
    }
}

/// `visualization_msgs/Marker`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Marker {
    /// Header.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape ([`Marker::CUBE`], [`Marker::TEXT_VIEW_FACING`], ...).
    pub marker_type: i32,
    /// [`Marker::ADD`] or [`Marker::DELETEALL`].
    pub action: i32,
    /// Pose of the shape.
    pub pose: Pose,
    /// Size (a cube's edges; a text's height in z).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// How long the marker lives (zero: forever).
    pub lifetime: Time,
    /// Re-transform every frame.
    pub frame_locked: bool,
    /// Points of line / point shapes.
    pub points: Vec<Vector3>,
    /// Per-point colours.
    pub colors: Vec<ColorRgba>,
    /// Text of a text marker.
    pub text: String,
    /// Mesh of a mesh marker.
    pub mesh_resource: String,
    /// Use the mesh's own materials.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// `CUBE`.
    pub const CUBE: i32 = 1;
    /// `TEXT_VIEW_FACING`.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// `ADD` (and modify).
    pub const ADD: i32 = 0;
    /// `DELETEALL`.
    pub const DELETEALL: i32 = 3;
}

impl Message for Marker {
    const ROS1_TYPE: &'static str = "visualization_msgs/Marker";
    const ROS2_TYPE: &'static str = "visualization_msgs/msg/Marker";
    fn write(&self, w: &mut Writer) {
        let ros2 = w.flavor() == Flavor::Cdr;
        self.header.write(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.marker_type);
        w.i32(self.action);
        self.pose.write(w);
        self.scale.write(w);
        self.color.write(w);
        w.time(self.lifetime);
        w.bool(self.frame_locked);
        w.seq_len(self.points.len());
        for p in &self.points {
            p.write(w);
        }
        w.seq_len(self.colors.len());
        for c in &self.colors {
            c.write(w);
        }
        if ros2 {
            // texture_resource, texture (sensor_msgs/CompressedImage: header, format, data),
            // uv_coordinates: all empty.
            w.string("");
            Header::default().write(w);
            w.string("");
            w.bytes(&[]);
            w.seq_len(0);
        }
        w.string(&self.text);
        w.string(&self.mesh_resource);
        if ros2 {
            // mesh_file (visualization_msgs/MeshFile: filename, data): empty.
            w.string("");
            w.bytes(&[]);
        }
        w.bool(self.mesh_use_embedded_materials);
    }
}

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerArray {
    /// Markers.
    pub markers: Vec<Marker>,
}

impl Message for MarkerArray {
    const ROS1_TYPE: &'static str = "visualization_msgs/MarkerArray";
    const ROS2_TYPE: &'static str = "visualization_msgs/msg/MarkerArray";
    fn write(&self, w: &mut Writer) {
        w.seq_len(self.markers.len());
        for m in &self.markers {
            m.write(w);
        }
    }
}

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MapMetaData {
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell size, metres.
    pub resolution: f32,
    /// Cells per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pose of cell (0, 0)'s corner in the map frame.
    pub origin: Pose,
}

/// `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGrid {
    /// Header.
    pub header: Header,
    /// Geometry of the grid.
    pub info: MapMetaData,
    /// Row-major cells: -1 unknown, 0..100 occupancy probability in percent.
    pub data: Vec<i8>,
}

impl Message for OccupancyGrid {
    const ROS1_TYPE: &'static str = "nav_msgs/OccupancyGrid";
    const ROS2_TYPE: &'static str = "nav_msgs/msg/OccupancyGrid";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.time(self.info.map_load_time);
        w.f32(self.info.resolution);
        w.u32(self.info.width);
        w.u32(self.info.height);
        self.info.origin.write(w);
        w.i8s(&self.data);
    }
}

/// `octomap_msgs/Octomap`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Octomap {
    /// Header.
    pub header: Header,
    /// True: the binary (occupied / free) stream of `writeBinaryData`.
    pub binary: bool,
    /// Tree type, `OcTree`.
    pub id: String,
    /// Leaf size, metres.
    pub resolution: f64,
    /// The serialised tree.
    pub data: Vec<i8>,
}

impl Message for Octomap {
    const ROS1_TYPE: &'static str = "octomap_msgs/Octomap";
    const ROS2_TYPE: &'static str = "octomap_msgs/msg/Octomap";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.bool(self.binary);
        w.string(&self.id);
        w.f64(self.resolution);
        w.i8s(&self.data);
    }
}

/// `sensor_msgs/Image`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Image {
    /// Header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `16UC1`, `32FC1`, ...).
    pub encoding: String,
    /// 1 when multi-byte pixels are big endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// Pixels.
    pub data: Vec<u8>,
}

impl Message for Image {
    const ROS1_TYPE: &'static str = "sensor_msgs/Image";
    const ROS2_TYPE: &'static str = "sensor_msgs/msg/Image";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }
}

impl Decode for Image {
    fn read(r: &mut Reader<'_>) -> Result<Self> {
        let flavor = r_flavor(r);
        Ok(Self {
            header: Header::read(r, flavor)?,
            height: r.u32()?,
            width: r.u32()?,
            encoding: r.string()?,
            is_bigendian: r.u8()?,
            step: r.u32()?,
            data: r.bytes()?.to_vec(),
        })
    }
}

/// `sensor_msgs/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Rectify the region.
    pub do_rectify: bool,
}

/// `sensor_msgs/CameraInfo` (ROS 1 names the matrices `D K R P`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    /// Header (the camera's optical frame).
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `plumb_bob` (k1 k2 t1 t2 k3) or another model.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major.
    pub k: [f64; 9],
    /// Rectification rotation, row-major.
    pub r: [f64; 9],
    /// Projection matrix, row-major 3x4.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

impl Message for CameraInfo {
    const ROS1_TYPE: &'static str = "sensor_msgs/CameraInfo";
    const ROS2_TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64s(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        w.u32(self.roi.x_offset);
        w.u32(self.roi.y_offset);
        w.u32(self.roi.height);
        w.u32(self.roi.width);
        w.bool(self.roi.do_rectify);
    }
}

impl Decode for CameraInfo {
    fn read(r: &mut Reader<'_>) -> Result<Self> {
        let flavor = r_flavor(r);
        Ok(Self {
            header: Header::read(r, flavor)?,
            height: r.u32()?,
            width: r.u32()?,
            distortion_model: r.string()?,
            d: r.f64s()?,
            k: r.f64_array()?,
            r: r.f64_array()?,
            p: r.f64_array()?,
            binning_x: r.u32()?,
            binning_y: r.u32()?,
            roi: RegionOfInterest {
                x_offset: r.u32()?,
                y_offset: r.u32()?,
                height: r.u32()?,
                width: r.u32()?,
                do_rectify: r.bool()?,
            },
        })
    }
}

/// `(name, definition, direct dependencies)` of every ROS 2 type used here.
const DEFINITIONS: &[(&str, &str, &[&str])] = &[
    (
        "builtin_interfaces/Time",
        "int32 sec\nuint32 nanosec\n",
        &[],
    ),
    (
        "builtin_interfaces/Duration",
        "int32 sec\nuint32 nanosec\n",
        &[],
    ),
    (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
        &["builtin_interfaces/Time"],
    ),
    (
        "std_msgs/ColorRGBA",
        "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
        &[],
    ),
    (
        "geometry_msgs/Point",
        "float64 x\nfloat64 y\nfloat64 z\n",
        &[],
    ),
    (
        "geometry_msgs/Vector3",
        "float64 x\nfloat64 y\nfloat64 z\n",
        &[],
    ),
    (
        "geometry_msgs/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        &[],
    ),
    (
        "geometry_msgs/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        &["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    ),
    (
        "geometry_msgs/PoseStamped",
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        &["std_msgs/Header", "geometry_msgs/Pose"],
    ),
    (
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
        &["geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
    ),
    (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
        &["std_msgs/Header", "geometry_msgs/Transform"],
    ),
    (
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
        &["geometry_msgs/Vector3"],
    ),
    (
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
        &["geometry_msgs/Pose"],
    ),
    (
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
        &["geometry_msgs/Twist"],
    ),
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
        &[
            "std_msgs/Header",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/TwistWithCovariance",
        ],
    ),
    (
        "tf2_msgs/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
        &["geometry_msgs/TransformStamped"],
    ),
    (
        "nav_msgs/Path",
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        &["std_msgs/Header", "geometry_msgs/PoseStamped"],
    ),
    (
        "nav_msgs/MapMetaData",
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\n\
         geometry_msgs/Pose origin\n",
        &["builtin_interfaces/Time", "geometry_msgs/Pose"],
    ),
    (
        "nav_msgs/OccupancyGrid",
        "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
        &["std_msgs/Header", "nav_msgs/MapMetaData"],
    ),
    (
        "sensor_msgs/PointField",
        "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n\
         uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\n\
         uint8 datatype\nuint32 count\n",
        &[],
    ),
    (
        "sensor_msgs/PointCloud2",
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n\
         bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        &["std_msgs/Header", "sensor_msgs/PointField"],
    ),
    (
        "sensor_msgs/Image",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
         uint8 is_bigendian\nuint32 step\nuint8[] data\n",
        &["std_msgs/Header"],
    ),
    (
        "sensor_msgs/CompressedImage",
        "std_msgs/Header header\nstring format\nuint8[] data\n",
        &["std_msgs/Header"],
    ),
    (
        "sensor_msgs/RegionOfInterest",
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
        &[],
    ),
    (
        "sensor_msgs/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
         float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n\
         uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
        &["std_msgs/Header", "sensor_msgs/RegionOfInterest"],
    ),
    (
        "visualization_msgs/UVCoordinate",
        "float32 u\nfloat32 v\n",
        &[],
    ),
    (
        "visualization_msgs/MeshFile",
        "string filename\nuint8[] data\n",
        &[],
    ),
    (
        "visualization_msgs/Marker",
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n\
         int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n\
         int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n\
         int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\
         std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
         geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
         builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
         std_msgs/ColorRGBA[] colors\nstring texture_resource\n\
         sensor_msgs/CompressedImage texture\nvisualization_msgs/UVCoordinate[] uv_coordinates\n\
         string text\nstring mesh_resource\nvisualization_msgs/MeshFile mesh_file\n\
         bool mesh_use_embedded_materials\n",
        &[
            "std_msgs/Header",
            "geometry_msgs/Pose",
            "geometry_msgs/Vector3",
            "std_msgs/ColorRGBA",
            "builtin_interfaces/Duration",
            "geometry_msgs/Point",
            "sensor_msgs/CompressedImage",
            "visualization_msgs/UVCoordinate",
            "visualization_msgs/MeshFile",
        ],
    ),
    (
        "visualization_msgs/MarkerArray",
        "visualization_msgs/Marker[] markers\n",
        &["visualization_msgs/Marker"],
    ),
    (
        "octomap_msgs/Octomap",
        "std_msgs/Header header\nbool binary\nstring id\nfloat64 resolution\nint8[] data\n",
        &["std_msgs/Header"],
    ),
];

fn definition(
    name: &str,
) -> Option<&'static (&'static str, &'static str, &'static [&'static str])> {
    DEFINITIONS.iter().find(|(n, _, _)| *n == name)
}

/// The `ros2msg` schema of `name` (`pkg/Name`): its definition, then every dependency once
/// (depth first), each after a line of 80 `=` and a `MSG: pkg/Name` line.
///
/// # Panics
/// Never for the types of this module (a unit test checks every name of the table).
pub fn ros2_schema(name: &str) -> String {
    let mut out = String::new();
    let mut seen: Vec<&str> = Vec::new();
    let Some((_, text, deps)) = definition(name) else {
        return out;
    };
    out.push_str(text);
    let mut stack: Vec<&str> = deps.iter().rev().copied().collect();
    while let Some(dep) = stack.pop() {
        if seen.contains(&dep) {
            continue;
        }
        seen.push(dep);
        if let Some((_, text, deps)) = definition(dep) {
            out.push_str(&"=".repeat(80));
            out.push_str("\nMSG: ");
            out.push_str(dep);
            out.push('\n');
            out.push_str(text);
            stack.extend(deps.iter().rev().copied());
        }
    }
    out
}

/// Checks a frame id: non-empty, no leading slash (tf2 rejects those).
pub fn check_frame_id(frame_id: &str) -> Result<()> {
    if frame_id.is_empty() || frame_id.starts_with('/') {
        return Err(RosError::Config(format!(
            "frame id {frame_id:?} must be non-empty and have no leading slash"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_dependency_of_the_table_is_defined() {
        for (name, _, deps) in DEFINITIONS {
            for d in *deps {
                assert!(definition(d).is_some(), "{name} needs {d}");
            }
            let schema = ros2_schema(name);
            assert!(!schema.is_empty());
        }
        let s = PoseStamped::ros2_schema();
        assert!(s.starts_with("std_msgs/Header header\ngeometry_msgs/Pose pose\n"));
        for dep in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
        ] {
            assert_eq!(s.matches(&format!("\nMSG: {dep}\n")).count(), 1, "{dep}");
        }
    }

    #[test]
    fn time_from_seconds_rounds_to_nanoseconds() {
        let t = Time::from_secs_f64(1305031102.175304);
        assert_eq!(t.sec, 1305031102);
        assert!((i64::from(t.nanosec) - 175_304_000).abs() <= 1000, "{t:?}");
        assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
        assert_eq!(Time::from_secs_f64(-3.0), Time::default());
        assert_eq!(Time::from_secs_f64(2.5).as_nanos(), 2_500_000_000);
    }

    #[test]
    fn pose_stamped_bytes_are_exact_in_both_flavors() {
        let msg = PoseStamped {
            header: Header {
                seq: 9,
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: "map".into(),
            },
            pose: Pose {
                position: Vector3::new(1.0, 2.0, 3.0),
                orientation: Quaternion::default(),
            },
        };
        let mut ros1 = vec![
            9, 0, 0, 0, 3, 0, 0, 0, 4, 0, 0, 0, 3, 0, 0, 0, b'm', b'a', b'p',
        ];
        for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
            ros1.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(msg.to_ros1(), ros1);
        // CDR: stamp (8) + len 4 (4) + "map\0" (4) = 16 bytes, already 8-aligned.
        let mut cdr = vec![
            0, 1, 0, 0, 3, 0, 0, 0, 4, 0, 0, 0, 4, 0, 0, 0, b'm', b'a', b'p', 0,
        ];
        for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
            cdr.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(msg.to_cdr(), cdr);
        let back = PoseStamped::from_cdr(&cdr).expect("decodes");
        assert_eq!(back.pose, msg.pose);
        assert_eq!(back.header.frame_id, "map");
        assert_eq!(PoseStamped::from_ros1(&ros1).expect("decodes"), msg);
    }

    #[test]
    fn frame_ids_without_leading_slash() {
        assert!(check_frame_id("map").is_ok());
        assert!(check_frame_id("/map").is_err());
        assert!(check_frame_id("").is_err());
    }
}
