#!/usr/bin/env bash
# The README's test command: installs the system libraries (idempotent), then builds and runs
# every test of the workspace. Extra arguments go to `cargo test` (e.g. `-p sg-geometry`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-system-deps.sh
if ! command -v cargo >/dev/null 2>&1; then
  echo "error: cargo not found. Install Rust (stable) from https://rustup.rs first." >&2
  exit 1
fi
export SG_SHARED_DIR="${SG_SHARED_DIR:-$(cd .. && pwd)/shared}"
if [ ! -d "$SG_SHARED_DIR" ]; then
  echo "warning: shared data folder $SG_SHARED_DIR not found; tests that need it will fail" >&2
fi
# Incremental caches add gigabytes to a test build of this size and buy nothing on a clean
# clone; set CARGO_INCREMENTAL=1 to keep them for edit-compile loops.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
avail_kb=$(df -Pk . | awk 'NR==2 {print $4}')
if [ -n "$avail_kb" ] && [ "$avail_kb" -lt 8000000 ]; then
  echo "warning: only $((avail_kb / 1024)) MB free here; a clean test build needs about 6 GB" >&2
fi
if [ "$#" -gt 0 ]; then
  exec cargo test "$@"
fi
if [ "${SG_ROS_FEATURE_TESTS:-0}" != "1" ]; then
  exec cargo test --workspace --no-fail-fast
fi
# SG_ROS_FEATURE_TESTS=1 (.ci/run sets it): also the ROS 1 / ROS 2 node tests against real
# peers (they start rosmaster, rosbag play, rospy with tf2 and a cyclonedds peer themselves and
# fail when one is missing). The feature build adds about 20 min on a loaded 2-core machine
# (the ROS crates cold, the workspace built), the tests about 3-4 min; docs/benchmarks.md.
status=0
start=$(date +%s)
cargo test --workspace --no-fail-fast || status=$?
echo "== workspace tests: $(($(date +%s) - start)) s"
start=$(date +%s)
ROSRUST_MSG_PATH=/usr/share cargo test --no-fail-fast -p sg-ros -p sg-slam \
  --features sg-ros/ros1,sg-ros/ros2,sg-slam/ros1,sg-slam/ros2 --lib --bins --test ros1_master --test goto_ros \
  -- ros || status=$?
echo "== ROS feature build and tests: $(($(date +%s) - start)) s"
exit "$status"
