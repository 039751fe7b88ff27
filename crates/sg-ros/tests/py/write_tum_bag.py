"""Writes a TUM RGB-D folder (rgb.txt, depth.txt, groundtruth.txt) as a ROS 1 bag with
Debian's python3-rosbag in the layout of the TUM benchmark's own bags:

- /camera/rgb/image_color: sensor_msgs/Image, rgb8, frame openni_rgb_optical_frame
- /camera/depth/image: sensor_msgs/Image, 32FC1 metres (PNG value / 5000, NaN where 0),
  frame openni_depth_optical_frame
- /camera/rgb/camera_info: sensor_msgs/CameraInfo with every colour image
- /tf: tf2_msgs/TFMessage, the motion-capture pose world -> kinect of every ground-truth line
  between the first and the last image

Every message is written at its header stamp as receive time, in time order.

usage: write_tum_bag.py SEQUENCE_DIR OUT.bag none|bz2|lz4 fx fy cx cy k1 k2 p1 p2 k3 [RAW_DIR]

With RAW_DIR the colour pixels of rgb.txt's line i come from RAW_DIR/NNNNNN.rgb (rgb8 bytes,
i with six digits) instead of decoding the listed image: a JPEG-recompressed copy of a sequence
decodes differently in different JPEG decoders, so the test hands over the pixels its own
decoder saw.

Prints one JSON line: colour, depth, camera info and tf message counts."""
import json
import sys

import cv2
import numpy as np
import rosbag
import rospy
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage

DEPTH_FACTOR = 5000.0


def read_list(path):
    out = []
    for line in open(path):
        line = line.strip()
        if line and not line.startswith("#"):
            out.append(line.split())
    return out


def colour_pixels(seq, name, raw_dir, i, shape):
    if raw_dir is None:
        bgr = cv2.imread(seq + "/" + name, cv2.IMREAD_COLOR)
        return np.ascontiguousarray(bgr[:, :, ::-1])
    raw = np.frombuffer(open("%s/%06d.rgb" % (raw_dir, i), "rb").read(), dtype=np.uint8)
    return raw.reshape(shape[0], shape[1], 3)


def colour_messages(seq, rgb, k, d, raw_dir, shape):
    fx, fy, cx, cy = k
    for i, (t, name) in enumerate(rgb):
        pixels = colour_pixels(seq, name, raw_dir, i, shape)
        msg = Image()
        msg.header.seq = i
        msg.header.stamp = rospy.Time.from_sec(float(t))
        msg.header.frame_id = "openni_rgb_optical_frame"
        msg.height, msg.width = pixels.shape[:2]
        msg.encoding = "rgb8"
        msg.step = msg.width * 3
        msg.data = pixels.tobytes()
        yield float(t), "/camera/rgb/image_color", msg
        info = CameraInfo()
        info.header = msg.header
        info.height, info.width = msg.height, msg.width
        info.distortion_model = "plumb_bob"
        info.D = list(d)
        info.K = [fx, 0, cx, 0, fy, cy, 0, 0, 1]
        info.R = [1, 0, 0, 0, 1, 0, 0, 0, 1]
        info.P = [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]
        yield float(t), "/camera/rgb/camera_info", info


def depth_messages(seq, depth):
    for i, (t, name) in enumerate(depth):
        raw = cv2.imread(seq + "/" + name, cv2.IMREAD_UNCHANGED)
        metres = (raw.astype(np.float32) / np.float32(DEPTH_FACTOR)).astype("<f4")
        metres[raw == 0] = np.nan
        msg = Image()
        msg.header.seq = i
        msg.header.stamp = rospy.Time.from_sec(float(t))
        msg.header.frame_id = "openni_depth_optical_frame"
        msg.height, msg.width = raw.shape
        msg.encoding = "32FC1"
        msg.step = msg.width * 4
        msg.data = metres.tobytes()
        yield float(t), "/camera/depth/image", msg


def tf_messages(groundtruth, first, last):
    for i, row in enumerate(groundtruth):
        t = float(row[0])
        if t < first or t > last:
            continue
        tx, ty, tz, qx, qy, qz, qw = (float(v) for v in row[1:8])
        tr = TransformStamped()
        tr.header.seq = i
        tr.header.stamp = rospy.Time.from_sec(t)
        tr.header.frame_id = "/world"
        tr.child_frame_id = "/kinect"
        tr.transform.translation.x, tr.transform.translation.y = tx, ty
        tr.transform.translation.z = tz
        r = tr.transform.rotation
        r.x, r.y, r.z, r.w = qx, qy, qz, qw
        yield t, "/tf", TFMessage(transforms=[tr])


def main():
    seq, out, compression = sys.argv[1], sys.argv[2], sys.argv[3]
    numbers = [float(v) for v in sys.argv[4:13]]
    k, d = numbers[:4], numbers[4:9]
    raw_dir = sys.argv[13] if len(sys.argv) > 13 else None
    rgb = [r[:2] for r in read_list(seq + "/rgb.txt")]
    depth = [r[:2] for r in read_list(seq + "/depth.txt")]
    stamps = [float(t) for t, _ in rgb + depth]
    shape = cv2.imread(seq + "/" + depth[0][1], cv2.IMREAD_UNCHANGED).shape
    messages = list(colour_messages(seq, rgb, k, d, raw_dir, shape))
    messages += list(depth_messages(seq, depth))
    messages += list(tf_messages(read_list(seq + "/groundtruth.txt"), min(stamps), max(stamps)))
    messages.sort(key=lambda m: m[0])
    counts = {}
    bag = rosbag.Bag(out, "w", compression=compression)
    try:
        for t, topic, msg in messages:
            bag.write(topic, msg, rospy.Time.from_sec(t))
            counts[topic] = counts.get(topic, 0) + 1
    finally:
        bag.close()
    print(json.dumps(counts))


main()
