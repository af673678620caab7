"""``lanefollow dashboard``: the browser dashboard (``scripts/dashboard``) against a running ROS master.

Runs the dashboard node in this process's place (``exec``) with the options as its private parameters;
the access rules (a non-loopback host needs ``--token``) are checked before anything starts.
"""
from __future__ import annotations

import os
import sys
from typing import Any

from lane_following.cli.argtypes import finite_float, int_range
from lane_following.dashboard import DEFAULT_FPS, access_for
from lane_following.params import ConfigError
from lane_following.resources import resource


def register(sub: Any) -> None:
    p = sub.add_parser("dashboard", help="the browser dashboard (reconfigure, live views, plots, e-stop)",
                       description="Serves the dashboard page on http://HOST:PORT for the ROS graph at "
                                   "$ROS_MASTER_URI (start the stack first, e.g. roslaunch lane_following "
                                   "lane_following.launch). A non-loopback --host needs --token; then open "
                                   "http://HOST:PORT/?token=TOKEN.")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1, the loopback)")
    p.add_argument("--port", type=int_range(0, 65535), default=8080, help="TCP port (0: any free port)")
    p.add_argument("--token", default="", help="access token (at least 16 characters; required off the loopback)")
    p.add_argument("--fps", type=finite_float(0.0, 60.0, lo_open=True), default=DEFAULT_FPS,
                   help="live view frame rate limit (frames/s)")
    p.add_argument("--controller", default="/vehicle_controller", help="the vehicle controller node")
    p.set_defaults(func=run)


def _master_online(uri: str) -> bool:
    """Whether a ROS master answers at ``uri`` (its XML-RPC API directly: the CLI imports no ROS module)."""
    import socket
    from xmlrpc.client import ServerProxy

    old = socket.getdefaulttimeout()
    socket.setdefaulttimeout(3.0)
    try:
        code, _, _ = ServerProxy(uri).getPid("/lanefollow_dashboard")
        return code == 1
    except (OSError, ValueError):
        return False
    finally:
        socket.setdefaulttimeout(old)


def run(args: Any) -> int:
    try:
        access_for(args.host, args.token or None)
    except ConfigError as exc:
        print("lanefollow dashboard: %s" % exc, file=sys.stderr)
        return 2
    if not _master_online(os.environ.get("ROS_MASTER_URI", "http://localhost:11311")):
        print("lanefollow dashboard: no ROS master at %s; start the stack first (roslaunch lane_following "
              "lane_following.launch)" % os.environ.get("ROS_MASTER_URI", "(ROS_MASTER_URI unset)"), file=sys.stderr)
        return 1
    script = resource("scripts", "dashboard")
    # Its own node name: a second "/dashboard" would shut down the one a launch file started.
    argv = [sys.executable, script, "__name:=dashboard_%d" % os.getpid(), "_host:=%s" % args.host,
            "_port:=%d" % args.port, "_fps:=%r" % args.fps, "_controller:=%s" % args.controller]
    if args.token:
        argv.append("_token:=%s" % args.token)
    os.execv(sys.executable, argv)
    return 0  # not reached
