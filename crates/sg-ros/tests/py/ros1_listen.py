"""A rospy subscriber (Debian's python3-rospy): waits for one message on each of the pose,
cloud and markers topics and prints their decoded fields as one JSON line each."""
import json
import struct
import sys

import rospy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

got = {}


def keep(name, convert):
    def callback(msg):
        if name not in got:
            got[name] = convert(msg)
    return callback


def pose(m):
    p = m.pose.position
    return {"frame_id": m.header.frame_id, "secs": m.header.stamp.secs,
            "position": [p.x, p.y, p.z]}


def cloud(m):
    pts = [list(struct.unpack_from("<fffI", m.data, i * m.point_step))
           for i in range(m.width * m.height)]
    return {"frame_id": m.header.frame_id, "fields": [f.name for f in m.fields], "points": pts}


def markers(m):
    return {"markers": [{"ns": k.ns, "id": k.id, "type": k.type, "action": k.action,
                         "text": k.text} for k in m.markers]}


rospy.init_node("sg_ros_test_listener", anonymous=True, disable_signals=True)
rospy.Subscriber(sys.argv[1] + "/pose", PoseStamped, keep("pose", pose))
rospy.Subscriber(sys.argv[1] + "/cloud", PointCloud2, keep("cloud", cloud))
rospy.Subscriber(sys.argv[1] + "/objects", MarkerArray, keep("objects", markers))
deadline = rospy.get_time() + float(sys.argv[2])
while len(got) < 3 and rospy.get_time() < deadline:
    rospy.sleep(0.05)
for k in sorted(got):
    print(json.dumps({k: got[k]}))
sys.stdout.flush()
rospy.signal_shutdown("done")
