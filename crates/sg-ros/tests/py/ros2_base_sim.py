"""A holonomic robot base on ROS 2 for the goto test, without ROS 2: Python's `cyclonedds` with
the ROS 2 DDS conventions (the message types of ros2_peer.py). It integrates the
geometry_msgs/Twist commands it receives on rt/CMD_VEL (body frame, REP 103) in real time at
100 Hz and publishes nav_msgs/Odometry on rt/ODOM at 50 Hz in its own odometry frame, starting
at X Y THETA; every 100th odometry message carries NaN (a glitching driver). Prints
{"ready": true}, then, once a line comes on standard input, its pose, a trajectory sample
(every 10th step) and its counts as one JSON object.

usage: ros2_base_sim.py DOMAIN CMD_VEL ODOM X Y THETA"""
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ros2_peer import Header, Point, Pose, Quaternion, Time  # noqa: E402

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float64  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class TwistWithCovariance(IdlStruct,
                          typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


def main():
    domain, cmd_topic, odom_topic = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    x, y, theta = (float(v) for v in sys.argv[4:7])
    dp = DomainParticipant(domain)
    xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)
    reliable = Policy.Reliability.Reliable(max_blocking_time=1_000_000_000)
    qos = Qos(reliable, Policy.History.KeepLast(10), Policy.Durability.Volatile, xcdr1)
    commands = DataReader(dp, Topic(dp, "rt" + cmd_topic, Twist), qos=qos)
    odom = DataWriter(dp, Topic(dp, "rt" + odom_topic, Odometry), qos=qos)
    ended = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.readline(), ended.set()), daemon=True).start()
    print(json.dumps({"ready": True}))
    sys.stdout.flush()
    counts = {"commands": 0, "odometry": 0, "nan_odometry": 0}
    vx = vy = wz = 0.0
    trajectory = []
    step = 0
    start = last = time.monotonic()
    while not ended.is_set():
        time.sleep(0.01)
        for m in commands.take(N=100):
            if hasattr(m, "linear"):
                vx, vy, wz = m.linear.x, m.linear.y, m.angular.z
                counts["commands"] += 1
        now = time.monotonic()
        dt, last = now - last, now
        # Midpoint rule over the step (the heading changes by at most 0.01 rad per step).
        mid = theta + 0.5 * wz * dt
        x += (vx * math.cos(mid) - vy * math.sin(mid)) * dt
        y += (vx * math.sin(mid) + vy * math.cos(mid)) * dt
        theta = math.atan2(math.sin(theta + wz * dt), math.cos(theta + wz * dt))
        if step % 10 == 0:
            trajectory.append([x, y, theta])
        if step % 2 == 0:
            counts["odometry"] += 1
            glitch = counts["odometry"] % 100 == 0
            counts["nan_odometry"] += int(glitch)
            t = now - start
            sec = int(t)
            odom.write(Odometry(
                header=Header(stamp=Time(sec=sec, nanosec=int((t - sec) * 1e9)),
                              frame_id="odom"),
                child_frame_id="base_link",
                pose=PoseWithCovariance(
                    pose=Pose(position=Point(x=float("nan") if glitch else x, y=y, z=0.0),
                              orientation=Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2),
                                                     w=math.cos(theta / 2))),
                    covariance=[0.0] * 36),
                twist=TwistWithCovariance(
                    twist=Twist(linear=Vector3(x=vx, y=vy, z=0.0),
                                angular=Vector3(x=0.0, y=0.0, z=wz)),
                    covariance=[0.0] * 36)))
        step += 1
    print(json.dumps({"pose": [x, y, theta], "trajectory": trajectory, **counts}))
    sys.stdout.flush()
    os._exit(0)


main()
