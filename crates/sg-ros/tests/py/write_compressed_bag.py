"""Writes a small RGB-D bag with Debian's python3-rosbag and prints, one JSON line per
message, what rosbag itself reads back from it.

usage: write_compressed_bag.py OUT.bag none|bz2|lz4 [COLOUR_ENCODING]

The bag holds FRAMES colour images (rgb8 unless COLOUR_ENCODING is given, WIDTH x HEIGHT, pixel (x, y) of frame i =
((x + i) % 256, (y * 3) % 256, (x + y + 7 * i) % 256)), as many 32FC1 depth images (metres =
0.5 + 0.01 * (x + y) + i, NaN where (x + y + i) % 11 == 0), a camera info per frame and a
std_msgs/String per frame, every message at its own receive time. A chunk threshold of 4 KiB
puts them in many chunks, each compressed with the given compression (lz4 needs
python3-roslz4). Printed per message, in rosbag's read order: topic, type, md5sum, receive
time (sec, nsec), the serialised bytes in hex; then a last line with the chunk count and
compressions rosbag recorded."""
import json
import sys

import numpy as np
import rosbag
import rospy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String

WIDTH, HEIGHT, FRAMES = 24, 16, 12
T0 = 1305031102.0


def main():
    out, compression = sys.argv[1], sys.argv[2]
    colour_encoding = sys.argv[3] if len(sys.argv) > 3 else "rgb8"
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH]
    bag = rosbag.Bag(out, "w", compression=compression, chunk_threshold=4096)
    try:
        for i in range(FRAMES):
            stamp = rospy.Time.from_sec(T0 + i / 30.0)
            rgb = np.stack([(xs + i) % 256, (ys * 3) % 256, (xs + ys + 7 * i) % 256], axis=-1)
            msg = Image()
            msg.header.seq = i
            msg.header.stamp = stamp
            msg.header.frame_id = "camera_rgb_optical_frame"
            msg.height, msg.width = HEIGHT, WIDTH
            msg.encoding = colour_encoding
            msg.step = WIDTH * 3
            msg.data = rgb.astype(np.uint8).tobytes()
            bag.write("/camera/rgb/image_color", msg, stamp)

            info = CameraInfo()
            info.header = msg.header
            info.height, info.width = HEIGHT, WIDTH
            info.distortion_model = "plumb_bob"
            info.D = [0.0] * 5
            info.K = [20.0, 0, 12.0, 0, 20.0, 8.0, 0, 0, 1]
            info.R = [1, 0, 0, 0, 1, 0, 0, 0, 1]
            info.P = [20.0, 0, 12.0, 0, 0, 20.0, 8.0, 0, 0, 0, 1, 0]
            bag.write("/camera/rgb/camera_info", info, stamp + rospy.Duration(0, 1000))

            metres = (0.5 + 0.01 * (xs + ys) + i).astype("<f4")
            metres[(xs + ys + i) % 11 == 0] = np.nan
            depth = Image()
            depth.header.seq = i
            depth.header.stamp = stamp + rospy.Duration(0, 2000000)
            depth.header.frame_id = "camera_depth_optical_frame"
            depth.height, depth.width = HEIGHT, WIDTH
            depth.encoding = "32FC1"
            depth.step = WIDTH * 4
            depth.data = metres.tobytes()
            bag.write("/camera/depth/image", depth, depth.header.stamp)

            bag.write("/note", String(data="frame %d" % i), stamp + rospy.Duration(0, 3000000))
    finally:
        bag.close()

    bag = rosbag.Bag(out)
    try:
        for topic, (datatype, data, md5sum, _pos, _pytype), t in bag.read_messages(raw=True):
            print(json.dumps({"topic": topic, "type": datatype, "md5sum": md5sum,
                              "sec": t.secs, "nsec": t.nsecs, "data": data.hex()}))
        chunks = [c.compression for c in bag._chunk_headers.values()]
        print(json.dumps({"chunks": len(bag._chunks),
                          "compressions": sorted(set(chunks))}))
    finally:
        bag.close()


main()
