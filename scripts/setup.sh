#!/usr/bin/env bash
# Idempotent setup of lane_following on Debian 12 (as root):
#   1. apt: ROS 1 from Debian's packages      2. .venv (system site packages) + pinned pip requirements
#   3. catkin workspace .ws/: .ws/src/lane_following links to the repository's entries; built with catkin_make.
# A second run installs nothing that is already there. Each step is named; the first failure stops the run.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$REPO/.venv"
WS="$REPO/.ws"
STAMP_DIR="$REPO/.venv/.lane_following"
step() { echo "[setup] $*"; }
fail() { echo "[setup] FAILED at step: $CURRENT_STEP" >&2; exit 1; }
trap fail ERR

APT_PACKAGES=(catkin ros-core-dev ros-message-generation ros-message-runtime python3-rospy python3-rosmaster
  python3-roslaunch python3-rostest python3-rosbag python3-rostopic python3-rosnode python3-rosparam
  python3-rosservice rosbash python3-dynamic-reconfigure libdynamic-reconfigure-config-init-mutex-dev
  python3-std-msgs python3-sensor-msgs python3-geometry-msgs python3-nav-msgs python3-tf2-ros
  ros-std-msgs ros-sensor-msgs ros-geometry-msgs ros-nav-msgs python3-venv python3-dev python3-yaml python3-genmsg
  chromium chromium-driver)  # chromium: the dashboard's browser test (selenium drives /usr/bin/chromedriver)

CURRENT_STEP="apt: ROS 1 Debian packages"
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  step "$CURRENT_STEP: installing ${#missing[@]} missing (${missing[*]:0:6} ...)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  step "$CURRENT_STEP: all ${#APT_PACKAGES[@]} present"
fi

CURRENT_STEP="venv: $VENV"
if [ ! -x "$VENV/bin/python" ]; then
  step "$CURRENT_STEP: creating from /usr/bin/python3 with system site packages"
  /usr/bin/python3 -m venv --system-site-packages "$VENV"
else
  step "$CURRENT_STEP: present"
fi
mkdir -p "$STAMP_DIR"

CURRENT_STEP="pip: requirements.txt"
req_hash="$(sha256sum "$REPO/requirements.txt" | cut -d' ' -f1)"
if [ "$(cat "$STAMP_DIR/requirements.sha256" 2>/dev/null || true)" != "$req_hash" ]; then
  step "$CURRENT_STEP: installing pinned packages (torch==2.13.0 is the CPU build)"
  # (pip's notes about this machine's missing local index folders are harmless and filtered out)
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$REPO/requirements.txt" 2>&1 \
    | { grep -v "is ignored: it is neither a file nor a directory" || true; }
  "$VENV/bin/python" -c "import numpy, cv2, sklearn, torch, rosbags, rospy, dynamic_reconfigure"
  echo "$req_hash" > "$STAMP_DIR/requirements.sha256"
else
  step "$CURRENT_STEP: up to date"
fi

CURRENT_STEP="catkin workspace: $WS"
# The package in the workspace is a real directory whose entries link to the repository's top-level
# entries, all but the workspace and the venv themselves (and .git, out/): a link to the whole repository
# put .ws/devel inside the package's own directory, so rospack's `find -L` looped back into it and rosrun
# found every script twice ("non-unique executable"). Entries are re-linked on every run (cheap), so a
# top-level file or folder added later is in the package too; links whose entry is gone are removed.
PKG="$WS/src/lane_following"
mkdir -p "$WS/src"
[ -L "$PKG" ] && rm -f "$PKG"  # the old layout: one link to the whole repository
mkdir -p "$PKG"
for entry in "$REPO"/* "$REPO"/.[!.]*; do
  name="$(basename "$entry")"
  case "$name" in .ws|.venv|.git|out|'.[!.]*'|'*') continue ;; esac
  [ -e "$entry" ] || continue
  [ "$(readlink "$PKG/$name" 2>/dev/null || true)" = "$entry" ] || ln -sfn "$entry" "$PKG/$name"
done
for link in "$PKG"/* "$PKG"/.[!.]*; do
  [ -L "$link" ] && [ ! -e "$link" ] && rm -f "$link"
done
# Rebuild only when a build input changed (package files, msg, cfg, CMake, scripts list).
build_hash="$( (cd "$REPO" && ls scripts test/rostest 2>/dev/null; cat package.xml CMakeLists.txt setup.py msg/*.msg cfg/*.cfg) | sha256sum | cut -d' ' -f1)"
# The stamp lives in the workspace it describes (not in the venv, which worktrees may share).
if [ "$(cat "$WS/.build.sha256" 2>/dev/null || true)" != "$build_hash" ] || [ ! -f "$WS/devel/setup.bash" ]; then
  step "$CURRENT_STEP: catkin_make (venv python)"
  (
    export PATH="$VENV/bin:$PATH"
    cd "$WS"
    # --force-cmake: the msg/ and cfg/ globs are evaluated at configure time, so a new .msg needs a cmake run.
    catkin_make --force-cmake -DPYTHON_EXECUTABLE="$VENV/bin/python" -DCMAKE_BUILD_TYPE=Release > "$WS/catkin_make.log" 2>&1 \
      || { tail -40 "$WS/catkin_make.log" >&2; exit 1; }
  )
  echo "$build_hash" > "$WS/.build.sha256"
else
  step "$CURRENT_STEP: built and up to date"
fi
trap - ERR
step "done: source $WS/devel/setup.bash, or call $REPO/scripts/lanefollow directly"
