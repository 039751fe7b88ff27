//! The one mapping between sg-slam's data and the standard ROS messages.
//!
//! # Axis convention
//!
//! sg-slam's world is the first keyframe's **camera optical frame**: x right, y down,
//! z forward (see the workspace's ARCHITECTURE.md). ROS's `map` frame (REP 103) is x forward,
//! y left, z up. The two are related by a fixed rotation, [`map_from_world`]:
//!
//! | sg-slam world axis | `map` axis |
//! |---|---|
//! | +z (forward) | +x |
//! | +x (right)   | -y |
//! | +y (down)    | -z |
//!
//! i.e. `map = R · world` with `R = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]`, the quaternion
//! `(x, y, z, w) = (-0.5, 0.5, -0.5, 0.5)`: the familiar `base_link -> camera_optical`
//! rotation of ROS camera drivers. Quaternions are published with `w >= 0`. `map`'s z is up when the first keyframe's
//! camera looks horizontally (as a robot's camera does); the 2D grid uses the same "up"
//! (world -y).
//!
//! Everything sg-slam publishes is in `map` (frame ids have no leading slash):
//! - the camera pose: [`pose_stamped`] and the TF `map -> camera` ([`camera_transform`]),
//!   where `camera` is the camera's **optical** frame (x right, y down, z forward, as
//!   `sensor_msgs/CameraInfo` expects), so the pose's rotation is `R · world_from_camera`;
//! - [`path`], [`point_cloud2`] (XYZRGB, points rotated into `map`), [`object_markers`] (boxes
//!   with their edges along `map`'s axes, labels with `map` coordinates), [`occupancy_grid`];
//! - the OctoMap ([`octomap`]) is axis-aligned in sg-slam's world, so it is published in the
//!   frame `world` of [`Frames`] (default `sg_world`), with the static TF
//!   `map -> sg_world` ([`world_transform`]) that RViz / Foxglove apply.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::{BrownConrady, PinholeCamera};
use sg_octree::{OcTree, OccupancyGrid2D};
use sg_pointcloud::PointCloud;
use sg_semantic::SemanticObject;

use crate::error::{Result, RosError};
use crate::msg::{
    self, CameraInfo, ColorRgba, Header, Image, MapMetaData, Marker, MarkerArray, OccupancyGrid,
    Octomap, PointCloud2, PointField, Pose, PoseStamped, Time, TransformStamped,
};

/// Frame ids of the published data (no leading slashes).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frames {
    /// The fixed frame (REP 103 axes), default `map`.
    pub map: String,
    /// The camera's optical frame, default `camera_rgb_optical_frame`.
    pub camera: String,
    /// sg-slam's own world frame (first keyframe's optical frame), default `sg_world`.
    pub world: String,
}

impl Default for Frames {
    fn default() -> Self {
        Self {
            map: "map".into(),
            camera: "camera_rgb_optical_frame".into(),
            world: "sg_world".into(),
        }
    }
}

impl Frames {
    /// Checks every frame id ([`msg::check_frame_id`]).
    pub fn validate(&self) -> Result<()> {
        for f in [&self.map, &self.camera, &self.world] {
            msg::check_frame_id(f)?;
        }
        Ok(())
    }
}

/// The rotation from sg-slam's world (optical axes) to `map` (x forward, y left, z up).
pub fn map_from_world() -> Isometry3<f64> {
    let r = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
    )
}

/// A ROS pose from an isometry (quaternion sign chosen with `w >= 0`).
pub fn pose_from_isometry(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let mut q = iso.rotation.coords; // [i, j, k, w]
    if q[3] < 0.0 {
        q = -q;
    }
    Pose {
        position: msg::Vector3::new(t.x, t.y, t.z),
        orientation: msg::Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        },
    }
}

/// An isometry from a ROS pose (the quaternion is normalised; a zero or non-finite one is an
/// error).
pub fn isometry_from_pose(pose: &Pose) -> Result<Isometry3<f64>> {
    let o = pose.orientation;
    let q = nalgebra::Quaternion::new(o.w, o.x, o.y, o.z);
    let n = q.norm();
    if !(n.is_finite() && n > 1e-12) {
        return Err(RosError::Malformed(format!(
            "orientation {o:?} is not a rotation"
        )));
    }
    let p = pose.position;
    Ok(Isometry3::from_parts(
        Translation3::new(p.x, p.y, p.z),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The camera pose in `map` at `stamp`.
pub fn pose_stamped(
    world_from_camera: &Isometry3<f64>,
    stamp: Time,
    frames: &Frames,
) -> PoseStamped {
    PoseStamped {
        header: Header::new(stamp, &frames.map),
        pose: pose_from_isometry(&(map_from_world() * world_from_camera)),
    }
}

/// The TF `map -> camera` at `stamp`.
pub fn camera_transform(
    world_from_camera: &Isometry3<f64>,
    stamp: Time,
    frames: &Frames,
) -> TransformStamped {
    let pose = pose_from_isometry(&(map_from_world() * world_from_camera));
    TransformStamped {
        header: Header::new(stamp, &frames.map),
        child_frame_id: frames.camera.clone(),
        translation: pose.position,
        rotation: pose.orientation,
    }
}

/// The static TF `map -> world` (sg-slam's world frame, for the OctoMap).
pub fn world_transform(stamp: Time, frames: &Frames) -> TransformStamped {
    let pose = pose_from_isometry(&map_from_world());
    TransformStamped {
        header: Header::new(stamp, &frames.map),
        child_frame_id: frames.world.clone(),
        translation: pose.position,
        rotation: pose.orientation,
    }
}

/// The trajectory as a `nav_msgs/Path` in `map`, stamped with its last pose's time.
pub fn path(trajectory: &Trajectory, frames: &Frames) -> msg::Path {
    let poses: Vec<PoseStamped> = trajectory
        .poses
        .iter()
        .map(|p| pose_stamped(&p.pose, Time::from_secs_f64(p.timestamp), frames))
        .collect();
    let stamp = poses.last().map(|p| p.header.stamp).unwrap_or_default();
    msg::Path {
        header: Header::new(stamp, &frames.map),
        poses,
    }
}

/// Packs a colour as PCL's `rgb` float (bits `0x00RRGGBB`).
pub fn pack_rgb(c: [u8; 3]) -> f32 {
    f32::from_bits((u32::from(c[0]) << 16) | (u32::from(c[1]) << 8) | u32::from(c[2]))
}

/// A cloud in sg-slam's world as an unorganised `sensor_msgs/PointCloud2` in `map`: fields
/// `x y z` (float32, offsets 0 4 8) and `rgb` (float32 at 12, PCL packing; white for an
/// uncoloured cloud), 16 bytes a point, little endian. Non-finite points are dropped.
pub fn point_cloud2(cloud: &PointCloud, stamp: Time, frames: &Frames) -> PointCloud2 {
    let rotation = map_from_world().rotation.to_rotation_matrix();
    let r = rotation.matrix().cast::<f32>();
    let mut data = Vec::with_capacity(cloud.len() * 16);
    let mut n = 0u32;
    for (i, p) in cloud.points().iter().enumerate() {
        if !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        let m = r * nalgebra::Vector3::new(p[0], p[1], p[2]);
        let c = cloud.color(i).unwrap_or([255, 255, 255]);
        for v in [m.x, m.y, m.z, pack_rgb(c)] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        n += 1;
    }
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    PointCloud2 {
        header: Header::new(stamp, &frames.map),
        height: 1,
        width: n,
        fields: vec![
            field("x", 0),
            field("y", 4),
            field("z", 8),
            field("rgb", 12),
        ],
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * n,
        data,
        is_dense: true,
    }
}

/// Reads `x y z` (float32) and, when present, PCL-packed `rgb` back from a `PointCloud2`
/// (little endian); points stay in the message's frame.
pub fn cloud_from_point_cloud2(msg: &PointCloud2) -> Result<PointCloud> {
    if msg.is_bigendian {
        return Err(RosError::Unsupported("big-endian PointCloud2".into()));
    }
    let offset = |name: &str| {
        msg.fields
            .iter()
            .find(|f| f.name == name && f.datatype == PointField::FLOAT32)
            .map(|f| f.offset as usize)
    };
    let (Some(ox), Some(oy), Some(oz)) = (offset("x"), offset("y"), offset("z")) else {
        return Err(RosError::Unsupported(
            "PointCloud2 without float32 x, y and z fields".into(),
        ));
    };
    let orgb = offset("rgb");
    let step = msg.point_step as usize;
    let count = msg.width as usize * msg.height as usize;
    let needed = [ox, oy, oz, orgb.unwrap_or(0)]
        .iter()
        .max()
        .copied()
        .unwrap_or(0)
        + 4;
    if step < needed || msg.data.len() < count.saturating_mul(step) {
        return Err(RosError::Malformed(format!(
            "PointCloud2 of {count} points of {step} bytes has {} data bytes",
            msg.data.len()
        )));
    }
    let f = |base: usize, o: usize| {
        let b = &msg.data[base + o..base + o + 4];
        f32::from_le_bytes([b[0], b[1], b[2], b[3]])
    };
    let mut cloud = if orgb.is_some() {
        PointCloud::new_colored()
    } else {
        PointCloud::new()
    };
    for i in 0..count {
        let base = i * step;
        let p = [f(base, ox), f(base, oy), f(base, oz)];
        match orgb {
            Some(o) => {
                let bits = f(base, o).to_bits();
                cloud.push_colored(p, [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]);
            }
            None => cloud.push(p),
        }
    }
    Ok(cloud)
}

/// A stable colour per class name.
fn class_color(class: &str) -> ColorRgba {
    let mut h: u32 = 2166136261;
    for b in class.bytes() {
        h = (h ^ u32::from(b)).wrapping_mul(16777619);
    }
    let hue = (h % 360) as f32 / 60.0;
    let x = 1.0 - (hue % 2.0 - 1.0).abs();
    let (r, g, b) = match hue as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    ColorRgba { r, g, b, a: 0.5 }
}

/// Semantic objects as markers in `map`: first a `DELETEALL` (so removed objects vanish),
/// then per object a `CUBE` in namespace `objects` (id = object id, edges along `map`'s
/// axes) and a `TEXT_VIEW_FACING` label in namespace `labels` reading
/// `"<class> #<id> (x, y, z)"` with the box centre's `map` coordinates (metres, 2 decimals),
/// placed just above the box.
pub fn object_markers(objects: &[SemanticObject], stamp: Time, frames: &Frames) -> MarkerArray {
    let r = map_from_world();
    let header = Header::new(stamp, &frames.map);
    let mut markers = vec![Marker {
        header: header.clone(),
        action: Marker::DELETEALL,
        ..Marker::default()
    }];
    for o in objects {
        let c = r * Point3::from(o.centre);
        let s = r.rotation * Vector3::from(o.size);
        let id = i32::try_from(o.id).unwrap_or(i32::MAX);
        let position = msg::Vector3::new(c.x, c.y, c.z);
        markers.push(Marker {
            header: header.clone(),
            ns: "objects".into(),
            id,
            marker_type: Marker::CUBE,
            action: Marker::ADD,
            pose: Pose {
                position,
                orientation: msg::Quaternion::default(),
            },
            scale: msg::Vector3::new(s.x.abs(), s.y.abs(), s.z.abs()),
            color: class_color(&o.class),
            ..Marker::default()
        });
        markers.push(Marker {
            header: header.clone(),
            ns: "labels".into(),
            id,
            marker_type: Marker::TEXT_VIEW_FACING,
            action: Marker::ADD,
            pose: Pose {
                position: msg::Vector3::new(c.x, c.y, c.z + s.z.abs() / 2.0 + 0.1),
                orientation: msg::Quaternion::default(),
            },
            scale: msg::Vector3::new(0.0, 0.0, 0.15),
            color: ColorRgba {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            },
            text: format!("{} #{} ({:.2}, {:.2}, {:.2})", o.class, o.id, c.x, c.y, c.z),
            ..Marker::default()
        });
    }
    MarkerArray { markers }
}

/// The 2D grid as a `nav_msgs/OccupancyGrid` in `map`: the cells along `map`'s axes
/// ([`crate::map_grid::grid_in_map`], the grid `map.yaml` + `map.pgm` hold; row-major, row 0
/// at the origin, -1 unknown, 0 free, 100 occupied), the origin the `map` pose of cell
/// (0, 0)'s corner. A grid whose up axis is not `map`'s z keeps its cells and gets the full
/// origin pose.
pub fn occupancy_grid(grid: &OccupancyGrid2D, stamp: Time, frames: &Frames) -> OccupancyGrid {
    let (cells, origin) = match crate::map_grid::grid_in_map(grid, &map_from_world()) {
        Ok(in_map) => (in_map.grid, in_map.origin_in_map),
        Err(_) => {
            let corner_in_grid = Isometry3::translation(grid.origin.x, grid.origin.y, 0.0);
            let map_from_grid = map_from_world() * grid.grid_from_world.inverse();
            (grid.clone(), map_from_grid * corner_in_grid)
        }
    };
    OccupancyGrid {
        header: Header::new(stamp, &frames.map),
        info: MapMetaData {
            map_load_time: stamp,
            resolution: cells.resolution as f32,
            width: cells.width as u32,
            height: cells.height as u32,
            origin: pose_from_isometry(&origin),
        },
        data: cells.cells,
    }
}

/// The tree as a binary `octomap_msgs/Octomap` in sg-slam's world frame (`frames.world`):
/// the data of liboctomap's `writeBinaryData` (the `.bt` file without its header), id
/// `OcTree`, as `octomap_msgs::binaryMapToMsg` fills it.
pub fn octomap(tree: &OcTree, stamp: Time, frames: &Frames) -> Octomap {
    let bt = tree.to_bt_bytes();
    let data = bt_body(&bt).unwrap_or(&[]);
    Octomap {
        header: Header::new(stamp, &frames.world),
        binary: true,
        id: "OcTree".into(),
        resolution: tree.resolution(),
        data: data.iter().map(|&b| b as i8).collect(),
    }
}

/// The node stream of a `.bt` file (after its `data` line).
pub fn bt_body(bt: &[u8]) -> Option<&[u8]> {
    let mut pos = 0;
    while pos < bt.len() {
        let end = bt[pos..].iter().position(|&b| b == b'\n')? + pos;
        if &bt[pos..end] == b"data" {
            return Some(&bt[end + 1..]);
        }
        pos = end + 1;
    }
    None
}

/// A robot command (sg-robot's planar twist: forward, left, yaw rate) as `geometry_msgs/Twist`.
pub fn twist(command: &sg_robot::Twist) -> msg::Twist {
    msg::Twist {
        linear: msg::Vector3::new(command.vx, command.vy, 0.0),
        angular: msg::Vector3::new(0.0, 0.0, command.wz),
    }
}

/// The camera of a `sensor_msgs/CameraInfo` (`K` and, for `plumb_bob` /
/// `rational_polynomial`, the first five of `D`; an empty `D` means no distortion).
pub fn camera_from_info(info: &CameraInfo) -> Result<PinholeCamera> {
    let k = &info.k;
    if k[0] <= 0.0 || k[4] <= 0.0 || !k.iter().all(|v| v.is_finite()) {
        return Err(RosError::Unsupported(format!(
            "CameraInfo without a valid K (fx {}, fy {}): the camera is not calibrated",
            k[0], k[4]
        )));
    }
    let mut camera = PinholeCamera::new(k[0], k[4], k[2], k[5], info.width, info.height)?;
    let d = &info.d;
    if !d.is_empty() {
        match info.distortion_model.as_str() {
            "plumb_bob" | "rational_polynomial" => {
                let g = |i: usize| d.get(i).copied().unwrap_or(0.0);
                camera.distortion = BrownConrady {
                    k1: g(0),
                    k2: g(1),
                    p1: g(2),
                    p2: g(3),
                    k3: g(4),
                };
            }
            other => {
                return Err(RosError::Unsupported(format!(
                    "distortion model {other:?} (plumb_bob or rational_polynomial expected)"
                )))
            }
        }
    }
    Ok(camera)
}

/// A camera as `sensor_msgs/CameraInfo` (plumb_bob, identity `R`, `P = [K | 0]`).
pub fn camera_info(camera: &PinholeCamera, stamp: Time, frames: &Frames) -> CameraInfo {
    let c = camera;
    let d = c.distortion;
    CameraInfo {
        header: Header::new(stamp, &frames.camera),
        height: c.height,
        width: c.width,
        distortion_model: "plumb_bob".into(),
        d: vec![d.k1, d.k2, d.p1, d.p2, d.k3],
        k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        ..CameraInfo::default()
    }
}

/// An ORB-SLAM2-style settings file (`%YAML:1.0`, the keys `sg_geometry::RgbdCameraSettings`
/// reads) for `camera`, with `DepthMapFactor` and `Camera.fps`; `Camera.bf` and `ThDepth`
/// take the TUM values (40, 40), `Camera.RGB` 1 (images are converted to RGB).
pub fn orb_settings_yaml(camera: &PinholeCamera, depth_map_factor: f64, fps: f64) -> String {
    let c = camera;
    let d = c.distortion;
    format!(
        "%YAML:1.0\n# Camera of a sensor_msgs/CameraInfo (written by sg-ros)\n\
         Camera.fx: {}\nCamera.fy: {}\nCamera.cx: {}\nCamera.cy: {}\n\
         Camera.k1: {}\nCamera.k2: {}\nCamera.p1: {}\nCamera.p2: {}\nCamera.k3: {}\n\
         Camera.width: {}\nCamera.height: {}\nCamera.fps: {}\nCamera.bf: 40.0\n\
         Camera.RGB: 1\nThDepth: 40.0\nDepthMapFactor: {}\n",
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        d.k1,
        d.k2,
        d.p1,
        d.p2,
        d.k3,
        c.width,
        c.height,
        fps,
        depth_map_factor
    )
}

fn check_image(image: &Image, bytes_per_pixel: usize) -> Result<usize> {
    let (w, h) = (image.width as usize, image.height as usize);
    let step = image.step as usize;
    if w == 0 || h == 0 {
        return Err(RosError::Unsupported(format!(
            "{} image of size {w}x{h}",
            image.encoding
        )));
    }
    if step < w * bytes_per_pixel || image.data.len() < step * (h - 1) + w * bytes_per_pixel {
        return Err(RosError::Malformed(format!(
            "{} image {w}x{h} with step {step} has {} data bytes",
            image.encoding,
            image.data.len()
        )));
    }
    Ok(step)
}

/// An RGB image from a `sensor_msgs/Image` in `rgb8`, `bgr8`, `rgba8`, `bgra8` or `mono8`.
pub fn rgb_from_image(image: &Image) -> Result<image::RgbImage> {
    let (bpp, order): (usize, [usize; 3]) = match image.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" | "8UC1" => (1, [0, 0, 0]),
        other => {
            return Err(RosError::Unsupported(format!(
                "colour encoding {other:?} (rgb8, bgr8, rgba8, bgra8 or mono8 expected)"
            )))
        }
    };
    let step = check_image(image, bpp)?;
    let (w, h) = (image.width as usize, image.height as usize);
    let mut out = Vec::with_capacity(w * h * 3);
    for row in 0..h {
        let line = &image.data[row * step..row * step + w * bpp];
        for px in line.chunks_exact(bpp) {
            out.extend_from_slice(&[px[order[0]], px[order[1]], px[order[2]]]);
        }
    }
    image::RgbImage::from_raw(image.width, image.height, out)
        .ok_or_else(|| RosError::Malformed("image buffer size".into()))
}

/// Raw depth in sg-slam's units (`depth_map_factor` per metre, e.g. 5000 for TUM) from a
/// `sensor_msgs/Image` in `32FC1` (metres) or `16UC1` (millimetres, REP 118). NaN and zero (no
/// measurement) become 0; so do negative, infinite and out-of-range depths, which the second
/// value counts.
pub fn depth_from_image(image: &Image, depth_map_factor: f64) -> Result<(Vec<u16>, usize)> {
    if !(depth_map_factor.is_finite() && depth_map_factor > 0.0) {
        return Err(RosError::Config(format!(
            "depth map factor {depth_map_factor} must be > 0"
        )));
    }
    let (bpp, metres_per_unit) = match image.encoding.as_str() {
        "32FC1" => (4, 1.0),
        "16UC1" | "mono16" => (2, 1e-3),
        other => {
            return Err(RosError::Unsupported(format!(
                "depth encoding {other:?} (32FC1 or 16UC1 expected)"
            )))
        }
    };
    let step = check_image(image, bpp)?;
    let big = image.is_bigendian != 0;
    let (w, h) = (image.width as usize, image.height as usize);
    let mut out = Vec::with_capacity(w * h);
    let mut invalid = 0usize;
    for row in 0..h {
        let line = &image.data[row * step..row * step + w * bpp];
        for px in line.chunks_exact(bpp) {
            let value = if bpp == 4 {
                let b = [px[0], px[1], px[2], px[3]];
                f64::from(if big {
                    f32::from_be_bytes(b)
                } else {
                    f32::from_le_bytes(b)
                })
            } else {
                let b = [px[0], px[1]];
                f64::from(if big {
                    u16::from_be_bytes(b)
                } else {
                    u16::from_le_bytes(b)
                })
            };
            let raw = (value * metres_per_unit * depth_map_factor).round();
            if raw.is_finite() && raw > 0.0 && raw <= f64::from(u16::MAX) {
                out.push(raw as u16);
            } else {
                if !(value == 0.0 || value.is_nan()) {
                    invalid += 1;
                }
                out.push(0);
            }
        }
    }
    Ok((out, invalid))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx_eq::close;

    mod approx_eq {
        pub fn close(a: f64, b: f64) -> bool {
            (a - b).abs() < 1e-12
        }
    }

    #[test]
    fn world_axes_map_to_ros_axes() {
        let r = map_from_world();
        let cases = [
            (Point3::new(0.0, 0.0, 1.0), Point3::new(1.0, 0.0, 0.0)),
            (Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, -1.0, 0.0)),
            (Point3::new(0.0, 1.0, 0.0), Point3::new(0.0, 0.0, -1.0)),
        ];
        for (world, map) in cases {
            assert!((r * world - map).norm() < 1e-12, "{world} -> {}", r * world);
        }
        // The identity camera pose is the optical rotation (-0.5, 0.5, -0.5, 0.5) in map.
        let p = pose_stamped(&Isometry3::identity(), Time::default(), &Frames::default());
        let q = p.pose.orientation;
        assert!(
            close(q.x, -0.5) && close(q.y, 0.5) && close(q.z, -0.5) && close(q.w, 0.5),
            "{q:?}"
        );
        assert_eq!(p.header.frame_id, "map");
    }

    #[test]
    fn camera_one_metre_forward_is_one_metre_along_map_x() {
        let world_from_camera = Isometry3::translation(0.0, 0.0, 1.0);
        let t = camera_transform(
            &world_from_camera,
            Time { sec: 1, nanosec: 2 },
            &Frames::default(),
        );
        assert!(
            close(t.translation.x, 1.0)
                && close(t.translation.y, 0.0)
                && close(t.translation.z, 0.0)
        );
        assert_eq!(t.child_frame_id, "camera_rgb_optical_frame");
        let back = isometry_from_pose(&Pose {
            position: t.translation,
            orientation: t.rotation,
        })
        .expect("rotation");
        let expected = map_from_world() * world_from_camera;
        assert!((back.to_homogeneous() - expected.to_homogeneous()).norm() < 1e-12);
    }

    #[test]
    fn cloud_points_are_rotated_and_colours_packed() {
        let cloud = PointCloud::from_points_and_colors(
            vec![[1.0, 2.0, 3.0], [f32::NAN, 0.0, 0.0], [0.0, 0.0, -1.5]],
            vec![[255, 0, 0], [1, 2, 3], [10, 20, 30]],
        )
        .expect("cloud");
        let msg = point_cloud2(&cloud, Time::default(), &Frames::default());
        assert_eq!(
            (msg.width, msg.height, msg.point_step, msg.row_step),
            (2, 1, 16, 32)
        );
        assert_eq!(msg.data.len(), 32);
        let back = cloud_from_point_cloud2(&msg).expect("decodes");
        assert_eq!(back.points(), &[[3.0, -1.0, -2.0], [-1.5, 0.0, 0.0]]);
        assert_eq!(back.colors().expect("rgb"), &[[255, 0, 0], [10, 20, 30]]);
        assert_eq!(pack_rgb([255, 0, 0]).to_bits(), 0x00ff_0000);
    }

    #[test]
    fn objects_become_a_box_and_a_label_in_map_coordinates() {
        let chair = SemanticObject {
            id: 4,
            class: "chair".into(),
            centre: [1.0, 0.5, 2.0],
            size: [0.4, 0.8, 0.6],
            observations: 5,
            confidence: 0.9,
            first_keyframe: 0,
            last_keyframe: 3,
        };
        let m = object_markers(&[chair], Time::default(), &Frames::default());
        assert_eq!(m.markers.len(), 3);
        assert_eq!(m.markers[0].action, Marker::DELETEALL);
        let cube = &m.markers[1];
        assert_eq!(
            (cube.ns.as_str(), cube.id, cube.marker_type),
            ("objects", 4, Marker::CUBE)
        );
        assert_eq!(cube.pose.position, msg::Vector3::new(2.0, -1.0, -0.5));
        let s = cube.scale;
        assert!(
            close(s.x, 0.6) && close(s.y, 0.4) && close(s.z, 0.8),
            "{s:?}"
        );
        let label = &m.markers[2];
        assert_eq!(label.text, "chair #4 (2.00, -1.00, -0.50)");
        assert!(close(label.pose.position.z, -0.5 + 0.4 + 0.1));
    }

    #[test]
    fn grid_origin_is_carried_into_map() {
        let projection =
            sg_octree::GridProjection::with_up(-Vector3::y(), Point3::new(0.0, 1.2, 0.0))
                .expect("projection");
        let mut grid =
            OccupancyGrid2D::new(0.05, nalgebra::Point2::new(-1.0, 2.0), 4, 3).expect("grid");
        grid.grid_from_world = projection.grid_from_world;
        grid.set(1, 2, 100);
        let msg = occupancy_grid(&grid, Time::default(), &Frames::default());
        // Grid x (world right) is map -y, grid y (world ahead) map x: the cells turn by -90
        // degrees about z, 4 x 3 becomes 3 wide and 4 high, along map's axes.
        assert_eq!((msg.info.width, msg.info.height), (3, 4));
        // Cell (1, 2): grid x in [-0.95, -0.9] (world x, map y in [0.9, 0.95]), grid y in
        // [2.1, 2.15] (world z, map x).
        assert_eq!(msg.data.iter().filter(|&&v| v == 100).count(), 1);
        assert_eq!(msg.data[2 * 3 + 2], 100);
        // The grid spans world x in [-1, -0.8] (map y in [0.8, 1]), z in [2, 2.15] (map x), at
        // the floor 1.2 m below the camera: the lower-left corner is map (2, 0.8, -1.2).
        let o = msg.info.origin.position;
        assert!(
            close(o.x, 2.0) && close(o.y, 0.8) && close(o.z, -1.2),
            "{o:?}"
        );
        let rot = isometry_from_pose(&msg.info.origin).expect("rotation");
        assert!(rot.rotation.angle() < 1e-12, "{rot}");
    }

    #[test]
    fn octomap_carries_the_bt_node_stream() {
        let mut tree = OcTree::new(0.1).expect("tree");
        tree.insert_scan(
            &[nalgebra::Point3::new(0.0f32, 0.0, 1.0)],
            nalgebra::Point3::origin(),
            None,
        );
        let msg = octomap(&tree, Time::default(), &Frames::default());
        let bt = tree.to_bt_bytes();
        assert!(!msg.data.is_empty());
        assert_eq!(
            msg.data.len() + (bt.len() - bt_body(&bt).expect("body").len()),
            bt.len()
        );
        assert_eq!(
            (msg.id.as_str(), msg.binary, msg.resolution),
            ("OcTree", true, 0.1)
        );
        assert_eq!(msg.header.frame_id, "sg_world");
    }

    #[test]
    fn images_decode_with_their_encodings() {
        let image = |encoding: &str, step: u32, data: Vec<u8>| Image {
            header: Header::default(),
            height: 1,
            width: 2,
            encoding: encoding.into(),
            is_bigendian: 0,
            step,
            data,
        };
        let rgb = rgb_from_image(&image("bgr8", 7, vec![1, 2, 3, 4, 5, 6, 99])).expect("bgr8");
        assert_eq!(rgb.as_raw(), &[3, 2, 1, 6, 5, 4]);
        assert!(rgb_from_image(&image("yuv422", 4, vec![0; 4])).is_err());
        assert!(rgb_from_image(&image("rgb8", 6, vec![0; 5])).is_err());
        let mut metres = Vec::new();
        for v in [1.5f32, f32::NAN] {
            metres.extend_from_slice(&v.to_le_bytes());
        }
        let (depth, invalid) = depth_from_image(&image("32FC1", 8, metres), 5000.0).expect("32FC1");
        assert_eq!((depth, invalid), (vec![7500, 0], 0));
        let mut three = image("32FC1", 12, Vec::new());
        three.width = 3;
        for v in [1.5f32, f32::NAN, -2.0] {
            three.data.extend_from_slice(&v.to_le_bytes());
        }
        let (depth, invalid) = depth_from_image(&three, 5000.0).expect("32FC1");
        assert_eq!((depth, invalid), (vec![7500, 0, 0], 1));
        let mm = [1500u16.to_le_bytes(), 0u16.to_le_bytes()].concat();
        let (depth, invalid) = depth_from_image(&image("16UC1", 4, mm), 5000.0).expect("16UC1");
        assert_eq!((depth, invalid), (vec![7500, 0], 0));
    }

    #[test]
    fn settings_yaml_reads_back_as_the_same_camera() {
        let camera = PinholeCamera::tum_freiburg1();
        let dir = sg_testdata::scratch_dir("sg-ros-settings-yaml");
        let path = dir.join("camera.yaml");
        std::fs::write(&path, orb_settings_yaml(&camera, 5000.0, 29.5)).expect("write");
        let s = sg_geometry::RgbdCameraSettings::from_file(&path).expect("reads");
        assert_eq!(s.camera, camera);
        assert_eq!(
            (s.depth_map_factor, s.fps, s.rgb_order),
            (5000.0, 29.5, true)
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn camera_info_round_trips_and_rejects_uncalibrated() {
        let camera = PinholeCamera::tum_freiburg1();
        let info = camera_info(&camera, Time::default(), &Frames::default());
        let back = camera_from_info(&info).expect("camera");
        assert_eq!(back, camera);
        let mut bad = info.clone();
        bad.k = [0.0; 9];
        assert!(matches!(
            camera_from_info(&bad),
            Err(RosError::Unsupported(_))
        ));
    }
}
