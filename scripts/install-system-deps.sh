#!/usr/bin/env bash
# Installs the system libraries the sg-slam workspace needs, idempotently.
#
#  - OpenCV 4.6 development files (the `opencv` crate: tracking, the OpenCV detector backend,
#    the root package) and clang/libclang (the `opencv` crate generates its bindings with it);
#  - PCL (`pcl-sys`, the reference peer of sg-pointcloud);
#  - liboctomap + octomap-tools (`octomap-sys`, the reference peer of sg-octree);
#  - pkg-config and a C++ compiler for the small C++ shims;
#  - opencv-doc and python3-skimage: sample photos sg-sim textures its people and rooms with.
#
# Safe to run many times: when every package is already installed it does nothing and needs
# no network. Set SG_SKIP_SYSTEM_DEPS=1 to skip it entirely (e.g. on a machine you manage).
set -euo pipefail

if [ "${SG_SKIP_SYSTEM_DEPS:-0}" = "1" ]; then
  exit 0
fi

packages=(
  pkg-config build-essential
  clang libclang-dev
  libopencv-dev
  libpcl-dev
  liboctomap-dev octomap-tools
  python3-opencv
  # sg-sim: real photographs its people and rooms are textured with (OpenCV's sample data in
  # opencv-doc, scikit-image's in python3-skimage), read at run time.
  opencv-doc python3-skimage
  # sg-ros tests: Debian's ROS 1 (rosbag writes test bags, roslz4 their lz4 chunks;
  # roscore / rostopic / rospy are the real peers) with the message packages they decode.
  python3-rosbag python3-roslz4 python3-sensor-msgs python3-geometry-msgs python3-nav-msgs
  python3-visualization-msgs python3-tf2-msgs python3-tf2-ros
  python3-pip
  # sg-ros feature `ros1`: rosmaster (the test's peer) and the .msg files rosrust_msg builds
  # from (ROSRUST_MSG_PATH=/usr/share).
  ros-core ros-std-msgs ros-geometry-msgs ros-sensor-msgs ros-visualization-msgs ros-nav-msgs
  ros-tf2-msgs
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

# sg-ros tests: Python's `mcap` + `mcap-ros2-support` (PyPI) decode the MCAP files we write;
# `cyclonedds` (PyPI, wheel with the C library) is the ROS 2 DDS peer of feature `ros2`.
install_python_mcap() {
  if ! python3 -c "import mcap_ros2.decoder, cyclonedds.domain" >/dev/null 2>&1; then
    echo "install-system-deps: pip installing mcap mcap-ros2-support cyclonedds" >&2
    python3 -m pip install -q mcap mcap-ros2-support cyclonedds 2>/dev/null ||
      python3 -m pip install -q --break-system-packages mcap mcap-ros2-support cyclonedds
  fi
}

if [ "${#missing[@]}" -eq 0 ]; then
  install_python_mcap
  exit 0
fi

echo "install-system-deps: installing ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" != "0" ]; then
  SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
install_python_mcap
echo "install-system-deps: done" >&2
