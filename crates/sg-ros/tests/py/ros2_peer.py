"""A ROS 2 peer without ROS 2: Python's `cyclonedds` (PyPI) with the ROS 2 DDS conventions
(topics rt/<name>, types pkg::msg::dds_::Type_, XCDR1). Publishes an RGB-D sequence (raw frames
written by the test: NNNNNN.rgb rgb8, NNNNNN.depth 32FC1 metres, frames.json) on the TUM topic
names with its camera info, and records what sg-slam's ROS 2 node publishes: every pose, the
first keyframe cloud, the global cloud (transient-local, as the node offers it) and every
transform of rt/tf and rt/tf_static (transient-local). Prints one JSON object.

The inputs are published as a camera driver does (RealSense `realsense2_camera`, OpenNI
`openni2_camera` on ROS 2): images with `SensorDataQoS` (best-effort, volatile, keep last 5)
and a camera info with every colour image (volatile). With `--reliable` they are published
reliable instead (keep last 100), the camera info once, transient-local (a "latched" info).

With FIRST LAST only frames FIRST..LAST-1 are sent; with `crash` the peer prints what it got
1.5 s after its last frame and ends at once, without leaving the domain (a crashed process:
the node is not told, its remote readers and writers just stop answering).

usage: ros2_peer.py [--reliable] DOMAIN FRAMES_DIR RATE_HZ SECONDS [FIRST LAST [crash]]"""
import json
import os
import struct
import sys
import time
from dataclasses import dataclass

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: uint32
    y_offset: uint32
    height: uint32
    width: uint32
    do_rectify: bool


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header
    height: uint32
    width: uint32
    distortion_model: str
    d: sequence[float64]
    k: array[float64, 9]
    r: array[float64, 9]
    p: array[float64, 12]
    binning_x: uint32
    binning_y: uint32
    roi: RegionOfInterest


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped]


@dataclass
class PointField(IdlStruct, typename="sensor_msgs::msg::dds_::PointField_"):
    name: str
    offset: uint32
    datatype: uint8
    count: uint32


@dataclass
class PointCloud2(IdlStruct, typename="sensor_msgs::msg::dds_::PointCloud2_"):
    header: Header
    height: uint32
    width: uint32
    fields: sequence[PointField]
    is_bigendian: bool
    point_step: uint32
    row_step: uint32
    data: sequence[uint8]
    is_dense: bool


def stamp(t):
    sec = int(t)
    return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)))


def cloud_summary(m):
    n = m.width * m.height
    data = bytes(m.data)
    first = list(struct.unpack_from("<fffI", data, 0)) if n else None
    return {"frame_id": m.header.frame_id, "fields": [f.name for f in m.fields], "n": n,
            "point_step": m.point_step, "bytes": len(data), "first": first}


def main():
    argv = [a for a in sys.argv[1:] if a != "--reliable"]
    driver_qos = "--reliable" not in sys.argv[1:]
    domain, frames_dir, rate, seconds = (int(argv[0]), argv[1], float(argv[2]), float(argv[3]))
    meta = json.load(open(frames_dir + "/frames.json"))
    first = int(argv[4]) if len(argv) > 4 else 0
    last = int(argv[5]) if len(argv) > 5 else len(meta["frames"])
    crash = len(argv) > 6 and argv[6] == "crash"
    dp = DomainParticipant(domain)
    xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)
    reliable = Policy.Reliability.Reliable(max_blocking_time=1_000_000_000)
    latched_qos = Qos(reliable, Policy.History.KeepLast(1), Policy.Durability.TransientLocal,
                      xcdr1)
    out_qos = Qos(reliable, Policy.History.KeepLast(1000), Policy.Durability.Volatile, xcdr1)
    if driver_qos:
        # rclcpp::SensorDataQoS(): best-effort, volatile, keep last 5.
        sensor_qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5),
                         Policy.Durability.Volatile, xcdr1)
        info_qos = sensor_qos
    else:
        sensor_qos = Qos(reliable, Policy.History.KeepLast(100), Policy.Durability.Volatile,
                         xcdr1)
        info_qos = latched_qos
    rgb_w = DataWriter(dp, Topic(dp, "rt/camera/rgb/image_color", Image), qos=sensor_qos)
    depth_w = DataWriter(dp, Topic(dp, "rt/camera/depth/image", Image), qos=sensor_qos)
    info_w = DataWriter(dp, Topic(dp, "rt/camera/rgb/camera_info", CameraInfo), qos=info_qos)
    pose_r = DataReader(dp, Topic(dp, "rt/sg_slam/pose", PoseStamped), qos=out_qos)
    kf_r = DataReader(dp, Topic(dp, "rt/sg_slam/keyframe_cloud", PointCloud2), qos=out_qos)
    cloud_r = DataReader(dp, Topic(dp, "rt/sg_slam/cloud", PointCloud2), qos=latched_qos)
    tf_r = DataReader(dp, Topic(dp, "rt/tf", TFMessage), qos=out_qos)
    tf_static_r = DataReader(dp, Topic(dp, "rt/tf_static", TFMessage), qos=latched_qos)
    got = {"poses": [], "clouds": [], "tf": [], "tf_static": []}

    def transforms(m, into):
        for tr in m.transforms:
            t, q = tr.transform.translation, tr.transform.rotation
            into.append({"parent": tr.header.frame_id, "child": tr.child_frame_id,
                         "stamp": tr.header.stamp.sec + tr.header.stamp.nanosec * 1e-9,
                         "p": [t.x, t.y, t.z], "q": [q.x, q.y, q.z, q.w]})

    def drain():
        # Invalid samples (no data: the node's writers going away) are skipped.
        for m in pose_r.take(N=1000):
            if not hasattr(m, "pose"):
                continue
            p, q = m.pose.position, m.pose.orientation
            got["poses"].append({"frame_id": m.header.frame_id,
                                 "stamp": m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                 "p": [p.x, p.y, p.z], "q": [q.x, q.y, q.z, q.w]})
        for m in kf_r.take(N=10):
            if hasattr(m, "fields") and "keyframe_cloud" not in got:
                got["keyframe_cloud"] = cloud_summary(m)
        for m in cloud_r.take(N=10):
            if hasattr(m, "fields"):
                got["clouds"].append(cloud_summary(m))
        for m in tf_r.take(N=1000):
            if hasattr(m, "transforms"):
                transforms(m, got["tf"])
        for m in tf_static_r.take(N=10):
            if hasattr(m, "transforms"):
                transforms(m, got["tf_static"])

    # Discovery: wait until the node's readers match our writers and its writers our readers.
    deadline = time.time() + seconds
    while time.time() < deadline and not (
            rgb_w.get_publication_matched_status().current_count > 0
            and depth_w.get_publication_matched_status().current_count > 0
            and pose_r.get_subscription_matched_status().current_count > 0):
        time.sleep(0.05)
    got["matched"] = pose_r.get_subscription_matched_status().current_count > 0
    k = meta["K"]
    w, h = meta["width"], meta["height"]
    info = CameraInfo(header=Header(stamp=stamp(meta["frames"][0]["t"]), frame_id="camera"),
                      height=h, width=w, distortion_model="plumb_bob", d=meta["D"],
                      k=[k[0], 0.0, k[2], 0.0, k[1], k[3], 0.0, 0.0, 1.0],
                      r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                      p=[k[0], 0.0, k[2], 0.0, 0.0, k[1], k[3], 0.0, 0.0, 0.0, 1.0, 0.0],
                      binning_x=0, binning_y=0,
                      roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0,
                                           do_rectify=False))
    info_w.write(info)
    time.sleep(0.5)
    for f in meta["frames"][first:last]:
        hdr = Header(stamp=stamp(f["t"]), frame_id="camera")
        rgb = open("%s/%s.rgb" % (frames_dir, f["name"]), "rb").read()
        depth = open("%s/%s.depth" % (frames_dir, f["name"]), "rb").read()
        if driver_qos:
            info.header = hdr
            info_w.write(info)
        rgb_w.write(Image(header=hdr, height=h, width=w, encoding="rgb8", is_bigendian=0,
                          step=w * 3, data=rgb))
        depth_w.write(Image(header=hdr, height=h, width=w, encoding="32FC1", is_bigendian=0,
                            step=w * 4, data=depth))
        drain()
        time.sleep(1.0 / rate)
    if crash:
        end = time.time() + 1.5
        while time.time() < end:
            drain()
            time.sleep(0.05)
        print(json.dumps(got))
        sys.stdout.flush()
        os._exit(0)
    # The node ends after its idle timeout and publishes the system's global cloud last; the
    # test then creates FRAMES_DIR/done.
    while time.time() < deadline and not os.path.exists(frames_dir + "/done"):
        drain()
        time.sleep(0.05)
    time.sleep(0.5)
    drain()
    print(json.dumps(got))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
