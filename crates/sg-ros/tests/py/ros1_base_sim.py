"""A holonomic robot base on ROS 1 for the goto test (Debian's python3-rospy): it integrates the
geometry_msgs/Twist commands it receives on CMD_VEL (body frame, REP 103: linear.x forward,
linear.y left, angular.z yaw rate) in real time at 100 Hz, and publishes nav_msgs/Odometry on
ODOM at 50 Hz in its own odometry frame, starting at X Y THETA; every 100th odometry message
carries NaN (a glitching driver). Prints {"ready": true}, then, once a line comes on standard
input, its pose, a trajectory sample (every 10th step) and its counts as one JSON object.

usage: ros1_base_sim.py CMD_VEL ODOM X Y THETA"""
import json
import math
import sys
import threading
import time

import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry

cmd_topic, odom_topic = sys.argv[1], sys.argv[2]
x, y, theta = (float(v) for v in sys.argv[3:6])
lock = threading.Lock()
twist = [0.0, 0.0, 0.0]
counts = {"commands": 0, "odometry": 0, "nan_odometry": 0}


def command(m):
    with lock:
        twist[:] = [m.linear.x, m.linear.y, m.angular.z]
        counts["commands"] += 1


rospy.init_node("sg_base_sim", anonymous=True, disable_signals=True)
rospy.Subscriber(cmd_topic, Twist, command, queue_size=10)
odom = rospy.Publisher(odom_topic, Odometry, queue_size=10)
ended = threading.Event()
threading.Thread(target=lambda: (sys.stdin.readline(), ended.set()), daemon=True).start()
print(json.dumps({"ready": True}))
sys.stdout.flush()
trajectory = []
step = 0
last = time.monotonic()
while not ended.is_set():
    time.sleep(0.01)
    now = time.monotonic()
    dt, last = now - last, now
    with lock:
        vx, vy, wz = twist
    # Midpoint rule over the step (the heading changes by at most 0.01 rad per step).
    mid = theta + 0.5 * wz * dt
    x += (vx * math.cos(mid) - vy * math.sin(mid)) * dt
    y += (vx * math.sin(mid) + vy * math.cos(mid)) * dt
    theta = math.atan2(math.sin(theta + wz * dt), math.cos(theta + wz * dt))
    if step % 10 == 0:
        trajectory.append([x, y, theta])
    if step % 2 == 0:
        m = Odometry()
        m.header.stamp = rospy.Time.now()
        m.header.frame_id = "odom"
        m.child_frame_id = "base_link"
        counts["odometry"] += 1
        glitch = counts["odometry"] % 100 == 0
        counts["nan_odometry"] += int(glitch)
        m.pose.pose.position.x = float("nan") if glitch else x
        m.pose.pose.position.y = y
        m.pose.pose.orientation.z = math.sin(theta / 2)
        m.pose.pose.orientation.w = math.cos(theta / 2)
        m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z = vx, vy, wz
        odom.publish(m)
    step += 1
print(json.dumps({"pose": [x, y, theta], "trajectory": trajectory, **counts}))
sys.stdout.flush()
rospy.signal_shutdown("done")
