"""Writes a TUM-layout RGB-D sequence (rgb.txt, depth.txt, camera.yaml) as a ROS 1 bag with
Debian's python3-rosbag, the way the TUM benchmark bags are laid out:
/camera/rgb/image_color (sensor_msgs/Image, rgb8 or bgr8), /camera/depth/image
(sensor_msgs/Image, 32FC1 metres = PNG value / DepthMapFactor), /camera/rgb/camera_info.

usage: write_bag.py SEQUENCE_DIR OUT.bag [--bgr] [--frames N] [--no-camera-info]"""
import re
import sys

import cv2
import numpy as np
import rosbag
import rospy
from sensor_msgs.msg import CameraInfo, Image


def read_list(path):
    out = []
    for line in open(path):
        line = line.strip()
        if line and not line.startswith("#"):
            t, name = line.split()[:2]
            out.append((float(t), name))
    return out


def settings(path):
    values = {}
    for line in open(path):
        m = re.match(r"\s*([A-Za-z0-9_.]+)\s*:\s*([-+0-9.eE]+)\s*$", line)
        if m:
            values[m.group(1)] = float(m.group(2))
    return values


def main():
    args = sys.argv[1:]
    seq, out = args[0], args[1]
    bgr = "--bgr" in args
    frames = int(args[args.index("--frames") + 1]) if "--frames" in args else None
    s = settings(seq + "/camera.yaml")
    factor = s.get("DepthMapFactor", 5000.0)
    rgb = read_list(seq + "/rgb.txt")
    depth = read_list(seq + "/depth.txt")
    if frames is not None:
        rgb, depth = rgb[:frames], depth[:frames]
    bag = rosbag.Bag(out, "w")
    try:
        for i, (t, name) in enumerate(rgb):
            image = cv2.imread(seq + "/" + name, cv2.IMREAD_COLOR)
            msg = Image()
            msg.header.seq = i
            msg.header.stamp = rospy.Time.from_sec(t)
            msg.header.frame_id = "openni_rgb_optical_frame"
            msg.height, msg.width = image.shape[:2]
            msg.encoding = "bgr8" if bgr else "rgb8"
            pixels = image if bgr else image[:, :, ::-1]
            msg.step = msg.width * 3
            msg.data = np.ascontiguousarray(pixels).tobytes()
            bag.write("/camera/rgb/image_color", msg, msg.header.stamp)
            if "--no-camera-info" not in args:
                info = CameraInfo()
                info.header = msg.header
                info.height, info.width = msg.height, msg.width
                info.distortion_model = "plumb_bob"
                info.D = [s.get("Camera.k1", 0.0), s.get("Camera.k2", 0.0),
                          s.get("Camera.p1", 0.0), s.get("Camera.p2", 0.0),
                          s.get("Camera.k3", 0.0)]
                fx, fy, cx, cy = (s["Camera.fx"], s["Camera.fy"], s["Camera.cx"], s["Camera.cy"])
                info.K = [fx, 0, cx, 0, fy, cy, 0, 0, 1]
                info.R = [1, 0, 0, 0, 1, 0, 0, 0, 1]
                info.P = [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]
                bag.write("/camera/rgb/camera_info", info, msg.header.stamp)
        for i, (t, name) in enumerate(depth):
            raw = cv2.imread(seq + "/" + name, cv2.IMREAD_UNCHANGED)
            metres = (raw.astype(np.float32) / np.float32(factor)).astype("<f4")
            metres[raw == 0] = np.nan
            msg = Image()
            msg.header.seq = i
            msg.header.stamp = rospy.Time.from_sec(t)
            msg.header.frame_id = "openni_depth_optical_frame"
            msg.height, msg.width = raw.shape
            msg.encoding = "32FC1"
            msg.step = msg.width * 4
            msg.data = metres.tobytes()
            bag.write("/camera/depth/image", msg, msg.header.stamp)
    finally:
        bag.close()
    print(len(rgb), len(depth))


main()
