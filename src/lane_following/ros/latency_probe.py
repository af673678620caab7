"""Node ``latency_probe``: end-to-end latency and CPU use of the running stack (``lanefollow bench-latency``).

Two measurements (``~mode``), each written as JSON when done:

``loop`` (closed loop: simulator camera at 30 Hz -> preprocessor -> lane_detector -> vehicle_controller ->
    simulator), stamp-based: each ``LaneCenter`` carries the camera frame's header, and the controller publishes
    one ``SteeringCmd`` at once from its LaneCenter callback.  ``SteeringCmd`` has no header, so each LaneCenter
    is paired with the first SteeringCmd this node receives after it (and before the next LaneCenter):
    camera stamp -> SteeringCmd received = ``e2e_ms``; LaneCenter received -> SteeringCmd received =
    ``controller_ms``; camera stamp -> LaneCenter published (its ``age`` field) = ``lane_center_ms``.  The
    simulator stamps a frame before rendering it, so ``e2e_ms`` includes the render time, as a camera's capture
    stamp includes exposure and transfer.  Pairing error: a heartbeat re-send published just before the
    controller handled the LaneCenter, yet received here after the LaneCenter, is taken for the response; that
    sample then reads short by at most the delivery skew of the two connections (well below 1 ms here;
    :func:`~lane_following.evaluation.latency.match_lane_to_steering`).  This node's own delivery delay
    (one small message, subscribed with TCP_NODELAY) is included.
``step`` (open loop, no simulator), a black-box step response that trusts no stamps: this node is the camera.
    It publishes frames rendered by :func:`lane_following.synth.render_road` with the lane centre left of the
    image centre (the controller steers left, SteeringCmd angle > 0) until the steering has settled, then
    switches to frames with the centre right (angle < 0), and times, on its own monotonic clock, from just
    before publishing the first switched frame until the first SteeringCmd of the new sign arrives; then back.
    Each switch is one step.  The launch file sets the controller's steering-rate and angle limits so that the
    first command after the new estimate already has the new sign (at the default 300 deg/s the designed ramp
    through zero, |angle| / rate, would be timed instead of the pipeline).
Both modes read each node's CPU time from ``/proc/<pid>/stat`` (utime + stime, all threads) at the start and
the end of the window; the pids come from the master (``lookupNode`` then the node's ``getPid``).  100 % = one
core busy.  Step mode also counts the frames it published in the window (``frames``, ``camera_hz``: below
``~rate`` when a loaded machine delayed the probe) and gives each node's CPU time per frame
(``cpu_ms_per_frame``), which does not shrink when the camera falls behind as the percentage does.  With the
fused node (``lane_pipeline``) both modes also split its CPU between the preprocessor and the detector from its
``~cpu_stages`` messages (``fused_stages``; None with two nodes).

Subscribes:
    lane/center (lane_following/LaneCenter), vehicle/steering_cmd (SteeringCmd), both with TCP_NODELAY;
    vehicle/enable (std_msgs/Empty), vehicle/ulc_cmd (UlcCmd), step mode only: stand in for the DBW, so the
        controller's enable lands and its UlcCmd publishes cost what they cost on a car (one connection).
    lane_detector/cpu_stages (std_msgs/String): the fused node's CPU split, when it runs.
Publishes:
    image_raw (sensor_msgs/Image, bgr8), step mode only, at ``~rate``.
    ~result (std_msgs/String, latched): the JSON result (also written to ``~output``).
Parameters:
    ~mode (str): loop | step.  ~steps (int, 10): steps in step mode.  ~duration (s, 10): loop-mode window.
    ~warmup (s, 2): after the first SteeringCmd, before measuring.  ~rate (Hz, 30): step-mode frame rate.
    ~offset_m (m, 0.3): lateral offset of the step frames.  ~settle (s, 0.3): steady time before each step.
    ~step_timeout (s, 2): a step without a response by then is counted as missed.
    ~ready_timeout (s, 60): for the stack to start answering.  ~nodes (list of str): nodes whose CPU is read.
    ~output (str, ""): JSON file to write.  ~exit_when_done (bool, true): shut down after the result
    (launch/latency.launch makes this node required, so roslaunch then ends everything).
"""
from __future__ import annotations

import json
import math
import os
import threading
import time
import xmlrpc.client
from typing import Any, Dict, List, Optional, Tuple

import rosgraph
import rospy
from sensor_msgs.msg import Image
from std_msgs.msg import Empty, String

from lane_following.evaluation.latency import (
    cpu_percent,
    match_lane_to_steering,
    process_cpu_s,
    summarize_ms,
)
from lane_following.msg import LaneCenter, SteeringCmd, UlcCmd
from lane_following.ros.common import image_msg, stamp_to_sec
from lane_following.synth import RoadScene, render_road

DEFAULT_NODES = ("simulator", "preprocessor", "lane_detector", "vehicle_controller")
SETTLE_COMMANDS = 5  # consecutive SteeringCmds of one sign before a step counts as settled


class ProbeError(RuntimeError):
    """The stack did not answer as expected (not started, wrong sign, no commands)."""


def node_pids(names: Any) -> Dict[str, int]:
    """Pids of the named nodes (on this machine), from the master and each node's ``getPid``; missing ones skip."""
    caller = rospy.get_name()
    master = rosgraph.Master(caller)
    pids: Dict[str, int] = {}
    for name in names:
        full = name if name.startswith("/") else "/" + name
        try:
            uri = master.lookupNode(full)
            code, _, pid = xmlrpc.client.ServerProxy(uri).getPid(caller)
        except (rosgraph.MasterError, OSError, xmlrpc.client.Error):
            continue
        if code == 1:
            pids[name.lstrip("/")] = int(pid)
    return pids


def cpu_snapshot(pids: Dict[str, int]) -> Dict[str, float]:
    out: Dict[str, float] = {}
    for name, pid in pids.items():
        try:
            out[name] = process_cpu_s(pid)
        except (ProcessLookupError, ValueError, PermissionError):
            continue
    return out


class LatencyProbe:
    """The measurements; usable from a test node as well as from :func:`main`."""

    def __init__(self, subscribe_enable: bool = False) -> None:
        self._lock = threading.Lock()
        self.lane: List[Tuple[float, float, float, float, float, float]] = []  # recv wall, perf, stamp, age, cx, midx
        self.cmds: List[Tuple[float, float, float]] = []  # recv wall, recv perf, steering_wheel_angle_cmd
        self._want_sign = 0  # step mode: the sign being waited for (0 = none)
        self._lane_hit: Optional[float] = None
        self._cmd_hit: Optional[float] = None
        self._hit = threading.Event()
        self.sub_lane = rospy.Subscriber("lane/center", LaneCenter, self._on_lane, queue_size=200, tcp_nodelay=True)
        self.sub_cmd = rospy.Subscriber("vehicle/steering_cmd", SteeringCmd, self._on_cmd, queue_size=500,
                                        tcp_nodelay=True)
        self.sub_enable = (rospy.Subscriber("vehicle/enable", Empty, lambda m: None, queue_size=1)
                           if subscribe_enable else None)
        # As the DBW would, take the UlcCmd too: the controller's cost of publishing it (one connection) is
        # then counted as on a car; without a subscriber a publish costs a fraction of that.
        self.sub_ulc = (rospy.Subscriber("vehicle/ulc_cmd", UlcCmd, lambda m: None, queue_size=1)
                        if subscribe_enable else None)
        self.pub_image: Any = None
        # The fused node's split of its CPU between the preprocessor and the detector (absent with two nodes).
        self.stages: List[Dict[str, float]] = []
        self.sub_stages = rospy.Subscriber("lane_detector/cpu_stages", String, self._on_stages, queue_size=10)

    def _on_stages(self, msg: String) -> None:
        try:
            data = json.loads(msg.data)
            row = {k: float(data[k]) for k in ("t", "preprocess_s", "detect_s", "frames")}
        except (ValueError, KeyError, TypeError):
            return
        with self._lock:
            self.stages.append(row)

    def stage_split(self, w0: float, w1: float) -> Optional[Dict[str, Any]]:
        """CPU % and ms a frame of the fused node's components between its first and last ``~cpu_stages``
        message inside ``[w0, w1]`` (``time.monotonic``); None without two such messages."""
        with self._lock:
            rows = [r for r in self.stages if w0 <= r["t"] <= w1]
        if len(rows) < 2 or rows[-1]["t"] - rows[0]["t"] <= 0.0:
            return None
        a, b = rows[0], rows[-1]
        span, frames = b["t"] - a["t"], b["frames"] - a["frames"]
        out: Dict[str, Any] = {"window_s": round(span, 3), "frames": int(frames)}
        for key, name in (("preprocess_s", "preprocess"), ("detect_s", "detect")):
            used = b[key] - a[key]
            out[name + "_percent"] = round(100.0 * used / span, 2)
            out[name + "_ms_per_frame"] = round(1000.0 * used / frames, 3) if frames > 0 else None
        return out

    # -- callbacks -----------------------------------------------------------------------------
    def _on_lane(self, msg: LaneCenter) -> None:
        wall, perf = time.time(), time.perf_counter()
        with self._lock:
            self.lane.append((wall, perf, stamp_to_sec(msg.header.stamp), float(msg.age), float(msg.cx),
                              float(msg.midx)))
            # Lane centre left of the image centre -> steer left (> 0): the same sign convention as the command.
            if self._want_sign and self._lane_hit is None and math.isfinite(msg.cx) and msg.status != msg.NO_LINES:
                if (1 if msg.cx < msg.midx else -1) == self._want_sign:
                    self._lane_hit = perf

    def _on_cmd(self, msg: SteeringCmd) -> None:
        wall, perf = time.time(), time.perf_counter()
        angle = float(msg.steering_wheel_angle_cmd)
        with self._lock:
            self.cmds.append((wall, perf, angle))
            if self._want_sign and self._cmd_hit is None and angle * self._want_sign > 0:
                self._cmd_hit = perf
                self._hit.set()

    def clear(self) -> None:
        with self._lock:
            self.lane, self.cmds = [], []

    def _recent_signs(self, n: int) -> List[int]:
        with self._lock:
            return [(1 if a > 0 else -1 if a < 0 else 0) for _, _, a in self.cmds[-n:]]

    def _wait(self, pred: Any, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not pred():
            if rospy.is_shutdown():
                raise ProbeError("shut down while waiting for %s" % what)
            if time.monotonic() > deadline:
                raise ProbeError("no %s within %.0f s" % (what, timeout))
            time.sleep(0.02)

    # -- (a) closed loop -----------------------------------------------------------------------
    def measure_loop(self, duration: float, warmup: float, nodes: Any, ready_timeout: float) -> Dict[str, Any]:
        """Stamp-based latency over ``duration`` s of the running closed loop (see the module docstring)."""
        self._wait(lambda: bool(self.lane) and bool(self.cmds), ready_timeout, "LaneCenter and SteeringCmd")
        time.sleep(warmup)
        pids = node_pids(nodes)
        self.clear()
        load0 = os.getloadavg()
        cpu0, w0 = cpu_snapshot(pids), time.monotonic()
        time.sleep(duration)
        cpu1, w1 = cpu_snapshot(pids), time.monotonic()
        stages = self.stage_split(w0, w1)
        with self._lock:
            lane, cmds = list(self.lane), list(self.cmds)
        if not lane or not cmds:
            raise ProbeError("no LaneCenter / SteeringCmd during the %.0f s window" % duration)
        e2e, ctrl, unmatched = match_lane_to_steering([x[0] for x in lane], [x[2] for x in lane],
                                                      [c[0] for c in cmds])
        window = w1 - w0
        return {"mode": "loop", "window_s": round(window, 3), "lane_center_hz": round(len(lane) / window, 2),
                "steering_cmd_hz": round(len(cmds) / window, 2), "unmatched": unmatched,
                "e2e_ms": summarize_ms(e2e), "controller_ms": summarize_ms(ctrl),
                "lane_center_ms": summarize_ms([1000.0 * x[3] for x in lane]),
                "cpu_percent": cpu_percent(cpu0, cpu1, window), "pids": pids, "fused_stages": stages,
                "loadavg_start": [round(v, 2) for v in load0], "loadavg_end": [round(v, 2) for v in os.getloadavg()]}

    # -- (b) black-box step --------------------------------------------------------------------
    def measure_steps(self, steps: int, rate: float, offset_m: float, settle: float, step_timeout: float,
                      nodes: Any, ready_timeout: float) -> Dict[str, Any]:
        """Black-box step response (see the module docstring); this node publishes ``image_raw``."""
        if steps < 1 or not (rate > 0 and offset_m > 0 and settle >= 0 and step_timeout > 0):
            raise ProbeError("steps >= 1 and positive rate, offset_m, step_timeout needed")
        # Vehicle right of the lane centre (negative offset) -> the lane centre appears left -> steer left (+1).
        frames = {sign: image_msg(render_road(RoadScene(lateral_offset_m=-sign * offset_m)).image, "bgr8")
                  for sign in (1, -1)}
        for msg in frames.values():
            msg.header.frame_id = "camera"
        self.pub_image = rospy.Publisher("image_raw", Image, queue_size=1)
        period = 1.0 / rate
        state = {"next": time.monotonic(), "seq": 0}

        def tick(sign: int) -> float:
            """Publish the next frame of ``sign`` at its slot; returns the perf time just before publish."""
            delay = state["next"] - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            state["next"] += period
            if state["next"] < time.monotonic():  # fell behind (a loaded machine): no catch-up burst
                state["next"] = time.monotonic() + period
            msg = frames[sign]
            state["seq"] += 1
            msg.header.seq = state["seq"]
            msg.header.stamp = rospy.Time.now()  # the controller's stale check needs a fresh capture stamp
            t = time.perf_counter()
            self.pub_image.publish(msg)
            return t

        def settle_on(sign: int, timeout: float) -> None:
            t_start = time.monotonic()
            while True:
                tick(sign)
                if rospy.is_shutdown():
                    raise ProbeError("shut down")
                if (time.monotonic() - t_start >= settle
                        and self._recent_signs(SETTLE_COMMANDS) == [sign] * SETTLE_COMMANDS):
                    return
                if time.monotonic() - t_start > timeout:
                    raise ProbeError("the steering did not settle to sign %+d within %.0f s (last signs %s)"
                                     % (sign, timeout, self._recent_signs(SETTLE_COMMANDS)))

        settle_on(1, ready_timeout)
        pids = node_pids(nodes)
        load0 = os.getloadavg()
        cpu0, w0 = cpu_snapshot(pids), time.monotonic()
        seq0 = state["seq"]
        sign = 1
        resp: List[Optional[float]] = []
        to_lane: List[Optional[float]] = []
        for _ in range(steps):
            sign = -sign
            with self._lock:
                self._want_sign, self._lane_hit, self._cmd_hit = sign, None, None
                self._hit.clear()
            t0 = tick(sign)
            deadline = time.monotonic() + step_timeout
            while not self._hit.is_set() and time.monotonic() < deadline and not rospy.is_shutdown():
                tick(sign)  # the camera keeps running while the response is awaited
            with self._lock:
                hit_cmd, hit_lane, self._want_sign = self._cmd_hit, self._lane_hit, 0
            resp.append(None if hit_cmd is None else 1000.0 * (hit_cmd - t0))
            to_lane.append(None if hit_lane is None else 1000.0 * (hit_lane - t0))
            settle_on(sign, max(5.0, 10 * settle))
        cpu1, w1 = cpu_snapshot(pids), time.monotonic()
        stages = self.stage_split(w0, w1)
        frames = state["seq"] - seq0
        ok = [r for r in resp if r is not None]
        return {"mode": "step", "steps": steps, "responded": len(ok), "missed": steps - len(ok),
                "step_ms": summarize_ms(ok), "step_ms_each": [None if r is None else round(r, 3) for r in resp],
                "frame_to_lane_center_ms": summarize_ms([r for r in to_lane if r is not None]),
                "rate_hz": rate, "offset_m": offset_m,
                "cpu_percent": cpu_percent(cpu0, cpu1, w1 - w0), "window_s": round(w1 - w0, 3), "pids": pids,
                "frames": frames, "camera_hz": round(frames / (w1 - w0), 2),
                "cpu_ms_per_frame": {k: round(1000.0 * (cpu1[k] - cpu0[k]) / frames, 3)
                                     for k in cpu0 if k in cpu1 and frames > 0},
                "fused_stages": stages,
                "loadavg_start": [round(v, 2) for v in load0], "loadavg_end": [round(v, 2) for v in os.getloadavg()]}


def _write_json(path: str, data: Dict[str, Any]) -> None:
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1)
    os.replace(tmp, path)  # a reader never sees half a file


def main() -> None:
    rospy.init_node("latency_probe")
    mode = str(rospy.get_param("~mode", "step"))
    nodes = list(rospy.get_param("~nodes", list(DEFAULT_NODES)))
    output = str(rospy.get_param("~output", ""))
    pub_result = rospy.Publisher("~result", String, queue_size=1, latch=True)
    probe = LatencyProbe(subscribe_enable=mode == "step")
    ready_timeout = float(rospy.get_param("~ready_timeout", 60.0))
    try:
        if mode == "loop":
            result = probe.measure_loop(float(rospy.get_param("~duration", 10.0)),
                                        float(rospy.get_param("~warmup", 2.0)), nodes, ready_timeout)
        elif mode == "step":
            result = probe.measure_steps(int(rospy.get_param("~steps", 10)), float(rospy.get_param("~rate", 30.0)),
                                         float(rospy.get_param("~offset_m", 0.3)),
                                         float(rospy.get_param("~settle", 0.3)),
                                         float(rospy.get_param("~step_timeout", 2.0)), nodes, ready_timeout)
        else:
            raise ProbeError("~mode must be loop or step, got %r" % mode)
        result["algorithm"] = str(rospy.get_param("/lane_detector/algorithm", ""))
    except ProbeError as exc:
        rospy.logerr("latency_probe: %s", exc)
        result = {"mode": mode, "error": str(exc)}
    if output:
        _write_json(output, result)
    pub_result.publish(String(data=json.dumps(result)))
    rospy.loginfo("latency_probe: %s done%s", mode, (" -> " + output) if output else "")
    if bool(rospy.get_param("~exit_when_done", True)):
        rospy.sleep(0.5)  # let the latched result reach subscribers that are already connected
        rospy.signal_shutdown("measurement done")
    else:
        rospy.spin()
