"""``lanefollow ros-demo``: camera + preprocessor under roslaunch on the built-in recorded frames.

Brings up ``launch/preprocess_demo.launch`` (camera node playing test/data/synthetic_frames.bag ->
preprocessor -> frame_recorder) on a private ROS master port, waits for it to end by itself, and prints
the summary the recorder wrote.
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from typing import Any

from lane_following.cli.argtypes import positive_float


def register(sub: Any) -> None:
    p = sub.add_parser("ros-demo", help="camera + preprocessor nodes under roslaunch on recorded frames",
                       description="Runs launch/preprocess_demo.launch on a free ROS master port: the camera node "
                                   "plays the built-in recorded frames, the preprocessor masks them, the recorder "
                                   "writes PNGs + summary.json to --out; exits by itself.")
    p.add_argument("--out", default="out/preprocess_demo")
    p.add_argument("--source", default=None, help="frames to play (default: test/data/synthetic_frames.bag)")
    p.add_argument("--timeout", type=positive_float, default=120.0, help="s before giving up")
    p.set_defaults(func=run)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run(args: Any) -> int:
    out = os.path.abspath(args.out)
    cmd = ["roslaunch", "-p", str(_free_port()), "lane_following", "preprocess_demo.launch", "out_dir:=" + out]
    if args.source:
        cmd.append("source:=" + os.path.abspath(args.source))
    env = dict(os.environ, ROS_MASTER_URI="http://localhost:%s" % cmd[2])
    print("running: %s" % " ".join(cmd), file=sys.stderr)
    try:
        proc = subprocess.run(cmd, env=env, timeout=args.timeout, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True)
    except subprocess.TimeoutExpired:
        print("ros-demo: roslaunch did not end within %.0f s" % args.timeout, file=sys.stderr)
        return 1
    summary_path = os.path.join(out, "summary.json")
    if not os.path.isfile(summary_path):
        print(proc.stderr[-3000:], file=sys.stderr)
        print("ros-demo: no summary written (roslaunch exit %d)" % proc.returncode, file=sys.stderr)
        return 1
    with open(summary_path) as fh:
        summary = json.load(fh)
    print("frames: %d, rate %.1f Hz, bad messages %d, mean white fraction %.3f -> %s" % (
        summary["frames"], summary["frame_rate_hz"], summary["bad_messages"],
        sum(f["white_frac"] for f in summary["frame_list"]) / max(1, summary["frames"]), out))
    return 0 if summary["frames"] > 0 else 1
