"""A rospy subscriber for the live node test (Debian's python3-rospy): records every pose, the
first keyframe cloud, and the last global cloud, markers, grid and OctoMap (the OctoMap type is
not in Debian, so it is taken as AnyMsg and decoded here by hand), how many messages came on
each topic, and how many poses had come when the first OctoMap came. Exits at the deadline, or
(UNTIL = octomap) once an OctoMap came, or (UNTIL = stdin) once a line comes on standard input;
prints one JSON object.

With a CAMERA_FRAME, a tf2 listener (Debian's python3-tf2-ros) keeps /tf and /tf_static, and
at the end `map -> CAMERA_FRAME` is looked up at every pose's stamp ("tf2": the transform, or
the lookup's error).

usage: ros1_node_listen.py PREFIX SECONDS [octomap|stdin] [CAMERA_FRAME]"""
import json
import struct
import sys
import threading

import rospy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

got = {"poses": [], "counts": {}}


def count(topic):
    got["counts"][topic] = got["counts"].get(topic, 0) + 1


def pose(m):
    p, q = m.pose.position, m.pose.orientation
    got["poses"].append({"frame_id": m.header.frame_id, "stamp": m.header.stamp.to_sec(),
                         "p": [p.x, p.y, p.z], "q": [q.x, q.y, q.z, q.w]})


def cloud_fields(m):
    n = m.width * m.height
    first = list(struct.unpack_from("<fffI", m.data, 0)) if n else None
    return {"frame_id": m.header.frame_id, "fields": [f.name for f in m.fields], "n": n,
            "point_step": m.point_step, "first": first}


def keyframe_cloud(m):
    count("keyframe_cloud")
    if "keyframe_cloud" not in got:
        got["keyframe_cloud"] = cloud_fields(m)


def cloud(m):
    count("cloud")
    got["cloud"] = cloud_fields(m)


def markers(m):
    count("objects")
    got["objects"] = [{"ns": k.ns, "id": k.id, "type": k.type, "text": k.text,
                       "frame_id": k.header.frame_id,
                       "p": [k.pose.position.x, k.pose.position.y, k.pose.position.z],
                       "scale": [k.scale.x, k.scale.y, k.scale.z]} for k in m.markers]


def grid(m):
    count("grid")
    got["grid"] = {"frame_id": m.header.frame_id, "width": m.info.width,
                   "height": m.info.height, "resolution": m.info.resolution,
                   "cells": len(m.data)}


def octomap(m):
    count("octomap")
    if "poses_at_first_octomap" not in got:
        got["poses_at_first_octomap"] = len(got["poses"])
    header = m._connection_header
    b = m._buff
    seq, secs, nsecs, n = struct.unpack_from("<IIII", b, 0)
    at = 16
    frame_id = b[at:at + n].decode()
    at += n
    binary = b[at]
    at += 1
    (n,) = struct.unpack_from("<I", b, at)
    at += 4
    tree_id = b[at:at + n].decode()
    at += n
    (resolution,) = struct.unpack_from("<d", b, at)
    at += 8
    (n,) = struct.unpack_from("<I", b, at)
    at += 4
    got["octomap"] = {"type": header.get("type"), "md5sum": header.get("md5sum"),
                      "frame_id": frame_id, "binary": binary, "id": tree_id,
                      "resolution": resolution, "bytes": n, "rest": len(b) - at - n}


prefix = sys.argv[1]
rospy.init_node("sg_ros_node_listener", anonymous=True, disable_signals=True)
rospy.Subscriber(prefix + "/pose", PoseStamped, pose, queue_size=1000)
rospy.Subscriber(prefix + "/keyframe_cloud", PointCloud2, keyframe_cloud)
rospy.Subscriber(prefix + "/cloud", PointCloud2, cloud)
rospy.Subscriber(prefix + "/objects", MarkerArray, markers)
rospy.Subscriber(prefix + "/map", OccupancyGrid, grid)
rospy.Subscriber(prefix + "/octomap", rospy.AnyMsg, octomap)
camera_frame = sys.argv[4] if len(sys.argv) > 4 else None
if camera_frame:
    import tf2_ros
    tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(3600))
    tf_listener = tf2_ros.TransformListener(tf_buffer)
print(json.dumps({"ready": True}))
sys.stdout.flush()
until = sys.argv[3] if len(sys.argv) > 3 else "octomap"
ended = threading.Event()
if until == "stdin":
    threading.Thread(target=lambda: (sys.stdin.readline(), ended.set()), daemon=True).start()
deadline = rospy.get_time() + float(sys.argv[2])
while not ended.is_set() and rospy.get_time() < deadline:
    if until == "octomap" and "octomap" in got:
        rospy.sleep(1.0)  # the latched outputs published just before the OctoMap
        break
    rospy.sleep(0.05)
if camera_frame:
    got["tf2"] = []
    for p in got["poses"]:
        try:
            tr = tf_buffer.lookup_transform("map", camera_frame, rospy.Time.from_sec(p["stamp"]))
            t, q = tr.transform.translation, tr.transform.rotation
            got["tf2"].append({"stamp": tr.header.stamp.to_sec(), "p": [t.x, t.y, t.z],
                               "q": [q.x, q.y, q.z, q.w]})
        except Exception as e:  # tf2's lookup errors: recorded, the test names them
            got["tf2"].append({"error": str(e)})
print(json.dumps(got))
sys.stdout.flush()
rospy.signal_shutdown("done")
