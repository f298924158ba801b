#!/usr/bin/env bash
# Build and test plow_slip_ros the ROS way, in a fresh colcon workspace:
#   colcon build --symlink-install; colcon test; colcon test-result --verbose
# Usage: scripts/colcon_check.sh [WORKSPACE]   (default: a new temporary directory)
# VENV (default: .venv of this repository) must hold colcon, the ament linters and the
# package's test dependencies (`pip install colcon-common-extensions -e '.[test,ros]'`);
# on a real ROS install source /opt/ros/jazzy/setup.bash first and set VENV to a
# --system-site-packages venv, or leave VENV empty to use the system's colcon.
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
VENV=${VENV-$REPO/.venv}
WS=${1:-$(mktemp -d /tmp/plow_slip_ws.XXXXXX)}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}

if [ -n "$VENV" ]; then
  [ -x "$VENV/bin/python" ] || { echo "colcon_check: no venv at $VENV" >&2; exit 2; }
  export PATH="$VENV/bin:$PATH"
fi
command -v colcon >/dev/null || { echo "colcon_check: colcon not found (pip install colcon-common-extensions)" >&2; exit 2; }

# A copy of the source tree without the venv and the build products of other tools.
mkdir -p "$WS/src"
rm -rf "$WS/src/plow_slip_ros"
mkdir "$WS/src/plow_slip_ros"
tar -C "$REPO" --exclude=./.venv --exclude=./build --exclude=./install --exclude=./log \
    --exclude=./out --exclude='*.egg-info' --exclude=__pycache__ --exclude=./.git -cf - . \
  | tar -C "$WS/src/plow_slip_ros" -xf -
cd "$WS"
echo "colcon_check: workspace $WS, python $(command -v python3)"

colcon build --symlink-install --event-handlers console_cohesion+
# colcon test runs pytest over test/ against the installed package (install/ on the paths).
colcon test --event-handlers console_direct+ \
  --pytest-args -p no:cacheprovider -n 2 --dist loadfile || true
colcon test-result --verbose
