"""ROS mode of the paper's trial (section VIII) and of the end-to-end latency benchmark: the ROS-free half.

``lanefollow trial --ros`` runs the real nodes under roslaunch (simulator + preprocessor + lane_detector +
vehicle_controller), records the run with ``rosbag record`` and scores the bag.  Everything that needs no
rospy lives here so that it can be unit-tested without a ROS master:

* :class:`AttemptJudge`: when an attempt ends (a lane departure, the laps done, a stop, the time limit), fed
  with :class:`TruthSample` s from ``sim/truth`` (``lane_following/SimTruth``).  The live monitor
  (:mod:`lane_following.ros.trial_runner`) and the offline scoring use the same judge, so a bag scores
  exactly as the run was ended.
* :func:`score_bag`: a recorded attempt -> :class:`~lane_following.evaluation.trial.Attempt` (laps and lap
  times from ``sim/truth``, mean/max |cte|, time per frame from ``LaneCenter.processing_ms``), read with the
  pure-Python ``rosbags`` library; :class:`RosTrialResult` keeps the lock-step
  :meth:`~lane_following.evaluation.trial.TrialResult.to_dict` keys and adds the bags.
* the latency analysis of :mod:`lane_following.ros.latency_probe`: :func:`match_lane_to_steering`,
  :func:`summarize_ms`, :func:`parse_proc_stat_cpu_s`;
* process plumbing shared by the trial runner and ``lanefollow bench-latency``: :func:`free_port`,
  :func:`ros_environment`, :class:`ManagedProcess` (its own process group, stopped by SIGINT, then SIGTERM,
  then SIGKILL, so that no roslaunch / rosbag / master outlives the run).

:func:`run_ros_trial` imports the ROS side lazily: importing this module never imports rospy.
"""
from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from typing import IO, Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from lane_following.lane import LaneStatus
from lane_following.evaluation.bagread import BagReadError
from lane_following.evaluation.trial import (
    DEFAULT_SPEED,
    STOP_SPEED,
    STOP_TIME,
    Attempt,
    TrialError,
    TrialResult,
)

MOVING_SPEED = 0.3  # m/s: the attempt's clock starts when the vehicle first reaches this
STARTUP_TIMEOUT_S = 90.0  # s from the first sim/truth message: the nodes must get the vehicle moving by then
TIME_LIMIT_MARGIN_S = 20.0  # s, as the lock-step trial's limit
SIMTRUTH_TYPE = "lane_following/msg/SimTruth"
LANECENTER_TYPE = "lane_following/msg/LaneCenter"
END_REASONS = ("completed", "departure", "stopped", "timeout")


class RosModeError(TrialError):
    """ROS mode cannot run or went wrong: no workspace, a process died, nothing was published, a bad bag."""


# --------------------------------------------------------------------------
# Judging an attempt
# --------------------------------------------------------------------------

def stamp_seconds(stamp: Any) -> float:
    """A ROS time as float seconds: rospy (``secs``/``nsecs``) or rosbags (``sec``/``nanosec``) style."""
    sec = getattr(stamp, "secs", None)
    if sec is None:
        sec = stamp.sec
    nsec = getattr(stamp, "nsecs", None)
    if nsec is None:
        nsec = getattr(stamp, "nanosec", 0)
    return float(sec) + 1e-9 * float(nsec)


@dataclass(frozen=True)
class TruthSample:
    """The fields of one ``lane_following/SimTruth`` the trial needs (SI units, see msg/SimTruth.msg).

    Attributes:
        t: header stamp, s (wall clock when the simulator runs without /use_sim_time).
        speed: m/s. cte: m, signed cross-track error of the rear axle. max_abs_cte: m, since the start.
        out_of_lane: a wheel is over a lane boundary now. departures: lane departures since the start.
        laps: completed laps. lap_times: s, one per completed lap. lap_fraction: of the current lap.
        distance: m travelled. s: m, arc length on the lane. heading_error: rad, + = pointing left of the lane.
    """

    t: float
    speed: float
    cte: float
    max_abs_cte: float
    out_of_lane: bool
    departures: int
    laps: int
    lap_times: Tuple[float, ...]
    lap_fraction: float
    distance: float
    s: float = 0.0
    heading_error: float = 0.0

    @classmethod
    def from_msg(cls, msg: Any) -> "TruthSample":
        """From a rospy or a rosbags SimTruth message.

        Raises:
            RosModeError: a non-finite number (the simulator never publishes one: the data is corrupt).
        """
        sample = cls(t=stamp_seconds(msg.header.stamp), speed=float(msg.speed), cte=float(msg.cte),
                     max_abs_cte=float(msg.max_abs_cte), out_of_lane=bool(msg.out_of_lane),
                     departures=int(msg.departures), laps=int(msg.laps),
                     lap_times=tuple(float(x) for x in msg.lap_times), lap_fraction=float(msg.lap_fraction),
                     distance=float(msg.distance), s=float(msg.s), heading_error=float(msg.heading_error))
        values = (sample.t, sample.speed, sample.cte, sample.max_abs_cte, sample.lap_fraction, sample.distance,
                  sample.s, sample.heading_error)
        if not all(math.isfinite(v) for v in values + sample.lap_times):
            raise RosModeError("SimTruth message with a non-finite value at t=%r: %r" % (sample.t, sample))
        return sample


def time_limit_s(laps: int, lane_length_m: float, speed: float, factor: float = 2.0) -> float:
    """The lock-step trial's time limit (s of driving): ``factor * laps * lane length / speed + 20 s``."""
    if laps < 1 or not (lane_length_m > 0 and speed > 0 and factor > 0):
        raise TrialError("time limit needs laps >= 1 and a positive lane length, speed and factor; got %r, %r, %r, %r"
                         % (laps, lane_length_m, speed, factor))
    return factor * laps * lane_length_m / speed + TIME_LIMIT_MARGIN_S


class AttemptJudge:
    """Decides when an attempt ends, from the ``sim/truth`` stream (paper section VIII rules).

    In priority order: a lane departure (any wheel over a boundary: ``departures > 0`` or ``out_of_lane``) ends
    it as ``"departure"``; ``laps`` completed laps as ``"completed"``; once the vehicle has moved (speed >=
    ``moving_speed``), a speed below ``stop_speed`` for more than ``stop_time`` s as ``"stopped"``, and more than
    ``time_limit`` s since it first moved as ``"timeout"``.  A vehicle that never moves within
    ``startup_timeout`` s of the first sample ends as ``"stopped"``: the nodes start at different times under
    roslaunch, so the lock-step trial's fixed 5 s grace would be unfair here.

    Samples must come in time order; an older one is ignored (a message delivered late).  After the end,
    :meth:`update` keeps returning the reason and ignores further samples.
    """

    def __init__(self, laps: int, time_limit: float, startup_timeout: float = STARTUP_TIMEOUT_S,
                 stop_speed: float = STOP_SPEED, stop_time: float = STOP_TIME,
                 moving_speed: float = MOVING_SPEED) -> None:
        if laps < 1:
            raise TrialError("laps must be >= 1, got %r" % laps)
        for name, value in (("time_limit", time_limit), ("startup_timeout", startup_timeout),
                            ("stop_time", stop_time), ("moving_speed", moving_speed)):
            if not (math.isfinite(value) and value > 0):
                raise TrialError("%s must be a positive number of s or m/s, got %r" % (name, value))
        if not (math.isfinite(stop_speed) and 0 <= stop_speed < moving_speed):
            raise TrialError("stop_speed must lie in [0, moving_speed), got %r" % stop_speed)
        self.laps = int(laps)
        self.time_limit = float(time_limit)
        self.startup_timeout = float(startup_timeout)
        self.stop_speed = float(stop_speed)
        self.stop_time = float(stop_time)
        self.moving_speed = float(moving_speed)
        self.first_t: Optional[float] = None
        self.motion_t: Optional[float] = None
        self.end_reason: Optional[str] = None
        self.end_t: Optional[float] = None
        self.last: Optional[TruthSample] = None
        self._slow_since: Optional[float] = None

    def update(self, s: TruthSample) -> Optional[str]:
        """Feed one sample; returns the end reason once the attempt has ended, else None."""
        if self.end_reason is not None:
            return self.end_reason
        if self.last is not None and s.t < self.last.t:
            return None
        self.last = s
        if self.first_t is None:
            self.first_t = s.t
        if self.motion_t is None and s.speed >= self.moving_speed:
            self.motion_t = s.t
        reason = None  # type: Optional[str]
        if s.departures > 0 or s.out_of_lane:
            reason = "departure"
        elif s.laps >= self.laps:
            reason = "completed"
        elif self.motion_t is None:
            if s.t - self.first_t > self.startup_timeout:
                reason = "stopped"
        else:
            if s.speed < self.stop_speed:
                self._slow_since = s.t if self._slow_since is None else self._slow_since
                if s.t - self._slow_since > self.stop_time:
                    reason = "stopped"
            else:
                self._slow_since = None
            if reason is None and s.t - self.motion_t > self.time_limit:
                reason = "timeout"
        if reason is not None:
            self.end_reason, self.end_t = reason, s.t
        return reason

    def progress(self) -> float:
        """Fraction of the laps done (0..1), for a progress bar."""
        if self.last is None:
            return 0.0
        return min(1.0, (self.last.laps + self.last.lap_fraction) / self.laps)


# --------------------------------------------------------------------------
# Scoring a recorded attempt
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class BagScore:
    """One attempt scored from its bag.

    Attributes:
        attempt: the lock-step trial's :class:`~lane_following.evaluation.trial.Attempt` (``signals`` holds
            ``t``, ``speed``, ``cte`` of the ``sim/truth`` samples; ``frame_ms`` the detector's
            ``LaneCenter.processing_ms``).
        bag: the bag file.
        judged: True when replaying the bag through :class:`AttemptJudge` ended it (False: the bag stops
            before the end, e.g. an interrupted run, and ``end_reason`` is the one passed in, or
            ``"timeout"``).
        truth_messages, lane_center_messages: counts within the attempt.
        pipeline_ms: ``LaneCenter.age`` in ms (camera stamp -> LaneCenter publication: preprocessor +
            transport + detector), one per frame.
        max_command_gap_s: longest gap between recorded ``SteeringCmd`` s within the attempt (s; the DBW
            disengages above its 0.1 s timeout), None without commands in the bag.
    """

    attempt: Attempt
    bag: str
    judged: bool
    truth_messages: int
    lane_center_messages: int
    pipeline_ms: Tuple[float, ...] = field(repr=False, default=())
    max_command_gap_s: Optional[float] = None


def _register_bag_types(store: Any, connections: Iterable[Any]) -> None:
    """Message types the bag defines but the store lacks (lane_following's own) from the bag's definitions."""
    from rosbags.typesys import get_types_from_msg

    for conn in connections:
        if conn.msgtype in store.types:
            continue
        msgdef = getattr(conn, "msgdef", None)
        text = getattr(msgdef, "data", msgdef)
        if not text:
            raise RosModeError("bag connection %s (%s) carries no message definition" % (conn.topic, conn.msgtype))
        try:
            store.register(get_types_from_msg(text, conn.msgtype))
        except Exception as exc:  # noqa: BLE001 - rosbags raises several types for a bad definition
            raise RosModeError("cannot parse the %s definition in the bag: %s" % (conn.msgtype, exc)) from None


@dataclass(frozen=True)
class TrialMessages:
    """What :func:`score_bag` reads from a bag.

    Attributes:
        truth: ``lane_following/SimTruth`` messages (rosbags objects), in recording order.
        centers: ``lane_following/LaneCenter`` messages.
        dbw_enabled: ``(bag receive time s, data)`` of ``std_msgs/Bool`` topics named ``.../dbw_enabled``.
        steering_t: bag times (s) of the ``SteeringCmd`` messages (any package's type of that name).
    """

    truth: List[Any]
    centers: List[Any]
    dbw_enabled: List[Tuple[float, bool]]
    steering_t: List[float]


def read_trial_messages(path: str) -> TrialMessages:
    """The trial's messages of a bag (``SimTruth``/``LaneCenter`` chosen by type, on any topic).

    Raises:
        BagReadError: the file is missing, not a bag, or damaged.
        RosModeError: a lane_following message definition in the bag cannot be parsed.
    """
    try:
        from rosbags.rosbag1 import Reader, ReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - rosbags is a pinned dependency
        raise BagReadError("the rosbags library is needed to read bags (%s)" % exc) from None
    if not os.path.isfile(path):
        raise BagReadError("%s: no such file" % path)
    store = get_typestore(Stores.ROS1_NOETIC)
    out = TrialMessages([], [], [], [])
    try:
        with Reader(path) as reader:
            wanted = [c for c in reader.connections if c.msgtype in (SIMTRUTH_TYPE, LANECENTER_TYPE)]
            dbw = [c for c in reader.connections
                   if c.msgtype == "std_msgs/msg/Bool" and c.topic.rstrip("/").endswith("dbw_enabled")]
            steer = [c for c in reader.connections if c.msgtype.endswith("/msg/SteeringCmd")]
            _register_bag_types(store, wanted)
            for conn, ts, data in reader.messages(connections=wanted + dbw + steer):
                if conn in steer:
                    out.steering_t.append(ts * 1e-9)  # the time alone: no need to know the type
                    continue
                msg = store.deserialize_ros1(data, conn.msgtype)
                if conn.msgtype == SIMTRUTH_TYPE:
                    out.truth.append(msg)
                elif conn.msgtype == LANECENTER_TYPE:
                    out.centers.append(msg)
                else:
                    out.dbw_enabled.append((ts * 1e-9, bool(msg.data)))
    except ReaderError as exc:
        raise BagReadError("%s: not a readable ROS 1 bag (%s)" % (path, exc)) from None
    except (OSError, EOFError, KeyError, IndexError, ValueError) as exc:
        if isinstance(exc, RosModeError):
            raise
        raise BagReadError("%s: damaged bag (%s: %s)" % (path, type(exc).__name__, exc)) from None
    return out


def score_bag(path: str, laps: int, time_limit: float, seed: int = 0, start_s: float = 0.0,
              startup_timeout: float = STARTUP_TIMEOUT_S, end_reason: Optional[str] = None) -> BagScore:
    """Score one recorded attempt (paper section VIII: laps, lap times, departures, |cte|, time per frame).

    The ``sim/truth`` samples are replayed through :class:`AttemptJudge` with the same rules as the live run;
    only what happened up to the judged end counts (the recorder stops a moment later).  ``duration_s`` runs
    from the first motion (the nodes start at different times under roslaunch) to the end; mean |cte| is over
    the 50 Hz ``sim/truth`` samples; ``end_detail`` notes a DBW disengagement (a command gap over the DBW's
    timeout), and :attr:`BagScore.max_command_gap_s` the longest recorded gap between SteeringCmds.

    Args:
        path: the bag (``rosbag record`` of ``sim/truth`` and ``lane/center``, at least).
        laps, time_limit, startup_timeout: the judge's settings (see :class:`AttemptJudge`).
        seed, start_s: recorded in the attempt (simulator seed, start arc length in m).
        end_reason: the live run's end, used when the bag stops before the judge ends the attempt (an
            interrupted recording); None = ``"timeout"`` then.

    Raises:
        BagReadError: not a readable bag.
        RosModeError: no ``SimTruth`` messages (the simulator did not run), or corrupt values.
    """
    if end_reason is not None and end_reason not in END_REASONS:
        raise TrialError("end_reason must be one of %s, got %r" % (", ".join(END_REASONS), end_reason))
    bag = read_trial_messages(path)
    truth_msgs, center_msgs = bag.truth, bag.centers
    if not truth_msgs:
        raise RosModeError("%s has no lane_following/SimTruth messages: was the simulator running?" % path)
    judge = AttemptJudge(laps, time_limit, startup_timeout=startup_timeout)
    samples: List[TruthSample] = []
    for m in truth_msgs:
        s = TruthSample.from_msg(m)
        if judge.last is not None and s.t < judge.last.t:
            continue
        samples.append(s)
        if judge.update(s) is not None:
            break
    judged = judge.end_reason is not None
    reason = judge.end_reason if judged else (end_reason or "timeout")
    t_first, t_end = samples[0].t, samples[-1].t
    last = samples[-1]
    abs_cte = np.abs(np.array([s.cte for s in samples], np.float64))
    moving = [s.t for s in samples if s.speed > 0.0]
    t_drive0 = moving[0] if moving else t_first
    frame_ms: List[float] = []
    pipeline_ms: List[float] = []
    status_counts: Dict[str, int] = {}
    n_centers = 0
    for m in center_msgs:
        t = stamp_seconds(m.header.stamp)
        if t < t_first or t > t_end:
            continue
        n_centers += 1
        ms, age = float(m.processing_ms), float(m.age)
        if math.isfinite(ms):
            frame_ms.append(ms)
        if math.isfinite(age):
            pipeline_ms.append(1000.0 * age)
        try:
            name = LaneStatus(int(m.status)).name
        except ValueError:
            name = "UNKNOWN_%d" % int(m.status)
        status_counts[name] = status_counts.get(name, 0) + 1
    signals = {"t": np.array([s.t - t_first for s in samples]), "speed": np.array([s.speed for s in samples]),
               "cte": np.array([s.cte for s in samples])}
    detail = "t %.1f s, s %.1f m, cte %+.2f m, heading error %+.1f deg" % (
        t_end - t_drive0, last.s, last.cte, math.degrees(last.heading_error))
    engaged = [t for t, on in bag.dbw_enabled if on and t <= t_end]
    dropped = [t for t, on in bag.dbw_enabled if not on and engaged and engaged[0] < t <= t_end]
    if dropped:
        # The DBW (simulated as the real one) disengages after dbw_timeout without commands: on a loaded
        # machine the controller's heartbeat can stall that long; the vehicle then brakes to a stop.
        detail += "; DBW disengaged at t %.1f s (command gap over the DBW timeout)" % (dropped[0] - t_drive0)
    steer_t = np.array([t for t in bag.steering_t if t_first <= t <= t_end], np.float64)
    max_gap = float(np.max(np.diff(steer_t))) if steer_t.size > 1 else None
    attempt = Attempt(seed=int(seed), start_s=float(start_s), completed=reason == "completed", end_reason=reason,
                      end_detail=detail,
                      laps_completed=int(last.laps), lap_times_s=tuple(last.lap_times),
                      duration_s=float(t_end - t_drive0), mean_abs_cte_m=float(np.mean(abs_cte)),
                      max_abs_cte_m=float(max(last.max_abs_cte, float(np.max(abs_cte)))),
                      departures=1 if reason == "departure" else 0,
                      top_speed_mps=float(max(s.speed for s in samples)), frame_ms=tuple(frame_ms),
                      status_counts=status_counts, signals=signals)
    return BagScore(attempt=attempt, bag=str(path), judged=judged, truth_messages=len(samples),
                    lane_center_messages=n_centers, pipeline_ms=tuple(pipeline_ms), max_command_gap_s=max_gap)


@dataclass(frozen=True)
class RosTrialResult(TrialResult):
    """A ROS-mode trial: the lock-step :class:`TrialResult` plus the bags and the pipeline delay.

    Attributes:
        bags: one bag per attempt.
        pipeline_ms: ``LaneCenter.age`` samples of all attempts, ms.
        max_command_gap_s: per attempt, the longest gap between recorded SteeringCmds (s).
    """

    bags: Tuple[str, ...] = ()
    pipeline_ms: Tuple[float, ...] = field(default=(), repr=False)
    max_command_gap_s: Tuple[Optional[float], ...] = ()

    def to_dict(self) -> Dict[str, Any]:
        d = super().to_dict()
        age = np.asarray(self.pipeline_ms, float)
        d.update(mode="ros", bags=list(self.bags),
                 max_command_gap_s=[None if g is None else round(g, 3) for g in self.max_command_gap_s],
                 frame_ms_source="LaneCenter.processing_ms (detector only; preprocessing runs in its own node)",
                 pipeline_ms_p50=_pct(age, 50), pipeline_ms_p99=_pct(age, 99))
        return d


def _pct(values: np.ndarray, q: float) -> Optional[float]:
    return round(float(np.percentile(values, q)), 3) if values.size else None


@dataclass(frozen=True)
class RosTrialPlan:
    """A validated ``lanefollow trial --ros`` request (see :func:`plan_from_args`)."""

    algorithm: str
    lane: str
    laps: int
    speed: float
    course: str
    condition: str
    attempts: int
    seed: int
    preset: Optional[str]
    out_dir: str
    bag: str
    record_camera: bool
    time_limit_factor: float = 2.0
    launch: str = "lane_following.launch"  # a launch file of the package, or a path to one with the same args

    def bag_path(self, attempt_index: int) -> str:
        """Attempt 0 records to :attr:`bag`; attempt k > 0 to ``<stem>_<k+1>.bag``."""
        if attempt_index == 0:
            return self.bag
        stem = self.bag[:-4] if self.bag.endswith(".bag") else self.bag
        return "%s_%d.bag" % (stem, attempt_index + 1)


def plan_from_args(args: Any) -> RosTrialPlan:
    """Validate the ``lanefollow trial`` arguments for ROS mode.

    Raises:
        TrialError: a bad value, or an option that has no meaning in real time (``--latency-ms``).
    """
    lane = str(getattr(args, "lane", "outer"))
    if lane not in DEFAULT_SPEED:
        raise TrialError("lane must be outer or inner, got %r" % lane)
    laps, attempts = int(getattr(args, "laps", 5)), int(getattr(args, "attempts", 5))
    if laps < 1 or attempts < 1:
        raise TrialError("laps and attempts must be >= 1, got %d and %d" % (laps, attempts))
    speed = getattr(args, "speed", None)
    speed = float(DEFAULT_SPEED[lane] if speed is None else speed)
    if not (math.isfinite(speed) and 0 < speed <= 11.0):
        raise TrialError("speed must be in (0, 11] m/s (the controller's cfg range), got %r" % speed)
    if getattr(args, "latency_ms", None) is not None:
        raise TrialError("--latency-ms fixes the lock-step trial's delay; in ROS mode the nodes' real timing applies")
    course = str(getattr(args, "course", "lot_h_replica"))
    if os.path.isfile(course):
        course = os.path.abspath(course)  # roslaunch runs elsewhere
    preset = getattr(args, "preset", None)
    if preset is not None:
        from lane_following.presets import PresetError, load_preset, preset_path

        try:
            preset = os.path.abspath(preset_path(str(args.algorithm), preset))  # a file or a setting name
            load_preset(str(args.algorithm), preset)  # strict: a bad key fails here, naming it, not in a node
        except PresetError as exc:
            raise TrialError(str(exc)) from None
    condition = ",".join(c.strip() for c in str(getattr(args, "condition", "") or "").split(",")
                         if c.strip() and c.strip() != "clear")
    out_dir = os.path.abspath(str(getattr(args, "out", None) or "out/trial"))
    bag = getattr(args, "bag", None)
    bag = os.path.abspath(bag) if bag else os.path.join(out_dir, "trial.bag")
    launch = str(getattr(args, "launch", None) or "lane_following.launch")
    if os.sep in launch:
        if not os.path.isfile(launch):
            raise TrialError("launch file %s: no such file" % launch)
        launch = os.path.abspath(launch)
    if not bag.endswith(".bag"):
        raise TrialError("--bag must end in .bag, got %r" % bag)
    return RosTrialPlan(algorithm=str(args.algorithm), lane=lane, laps=laps, speed=speed, course=course,
                        condition=condition, attempts=attempts, seed=int(getattr(args, "seed", 0)), preset=preset,
                        out_dir=out_dir, bag=bag, record_camera=bool(getattr(args, "record_camera", False)),
                        launch=launch)


def run_ros_trial(args: Any) -> RosTrialResult:
    """``lanefollow trial --ros``: see :func:`lane_following.ros.trial_runner.run_ros_trial`.

    Raises:
        RosModeError: ROS (rospy, the built workspace) is not available, or the run failed.
    """
    plan = plan_from_args(args)
    try:
        from lane_following.ros import trial_runner
    except ImportError as exc:
        raise RosModeError("ROS mode needs rospy and the built catkin workspace (%s): run scripts/lanefollow, or "
                           "source .ws/devel/setup.bash first" % exc) from None
    return trial_runner.run_ros_trial(plan, quiet=bool(getattr(args, "json", False)))


# --------------------------------------------------------------------------
# Latency analysis (lanefollow bench-latency, lane_following.ros.latency_probe)
# --------------------------------------------------------------------------

def summarize_ms(values: Sequence[float]) -> Dict[str, Any]:
    """``n``, ``p50``, ``p99``, ``max``, ``mean`` of a sample in ms (None when empty), rounded to 3 decimals."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], np.float64)
    if not a.size:
        return {"n": 0, "p50": None, "p99": None, "max": None, "mean": None}
    return {"n": int(a.size), "p50": round(float(np.percentile(a, 50)), 3),
            "p99": round(float(np.percentile(a, 99)), 3), "max": round(float(a.max()), 3),
            "mean": round(float(a.mean()), 3)}


def match_lane_to_steering(lane_recv: Sequence[float], lane_stamp: Sequence[float], cmd_recv: Sequence[float],
                           max_gap_s: float = 0.1) -> Tuple[List[float], List[float], int]:
    """Pair each LaneCenter with the SteeringCmd the controller published on receiving it.

    ``SteeringCmd`` has no header, so the k-th LaneCenter (received by the probe at ``lane_recv[k]``, camera
    stamp ``lane_stamp[k]``) is paired with the first SteeringCmd the probe receives after it and before the
    next LaneCenter (and within ``max_gap_s``).  The controller publishes that command at once from its
    LaneCenter callback; the pairing errs only when a heartbeat re-send (at most every ``heartbeat_period``)
    was published just before the controller's callback ran but reached the probe after the LaneCenter did:
    then the measured delay is short by at most that delivery skew (below a millisecond on one machine).

    Args:
        lane_recv, lane_stamp: (N,) s, one clock (the wall clock on one machine), sorted by ``lane_recv``.
        cmd_recv: (M,) s, sorted.
        max_gap_s: s.

    Returns:
        (camera stamp -> SteeringCmd received, ms; LaneCenter received -> SteeringCmd received, ms; number of
        LaneCenters without a command).

    Raises:
        ValueError: lengths differ, a value is not finite, or the times are not sorted.
    """
    lr = np.asarray(lane_recv, np.float64)
    ls = np.asarray(lane_stamp, np.float64)
    cr = np.asarray(cmd_recv, np.float64)
    if lr.shape != ls.shape or lr.ndim != 1 or cr.ndim != 1:
        raise ValueError("lane_recv and lane_stamp must be 1-D of equal length, got %s and %s" % (lr.shape, ls.shape))
    for name, a in (("lane_recv", lr), ("lane_stamp", ls), ("cmd_recv", cr)):
        if not np.all(np.isfinite(a)):
            raise ValueError("%s has non-finite times" % name)
    for name, a in (("lane_recv", lr), ("cmd_recv", cr)):
        if a.size > 1 and np.any(np.diff(a) < 0):
            raise ValueError("%s must be sorted" % name)
    idx = np.searchsorted(cr, lr, side="right")  # first command strictly after each LaneCenter
    e2e: List[float] = []
    ctrl: List[float] = []
    unmatched = 0
    for k in range(lr.size):
        j = int(idx[k])
        nxt = lr[k + 1] if k + 1 < lr.size else math.inf
        if j >= cr.size or cr[j] >= nxt or cr[j] - lr[k] > max_gap_s:
            unmatched += 1
            continue
        e2e.append(1000.0 * (cr[j] - ls[k]))
        ctrl.append(1000.0 * (cr[j] - lr[k]))
    return e2e, ctrl, unmatched


def parse_proc_stat_cpu_s(text: str, clock_ticks: Optional[int] = None) -> float:
    """User + system CPU time (s) of a process from the text of ``/proc/<pid>/stat`` (proc(5)).

    The command name (field 2) is in parentheses and may contain spaces, so fields are counted after the last
    ``)``: utime and stime are fields 14 and 15.

    Raises:
        ValueError: the text is not a stat line.
    """
    ticks = clock_ticks if clock_ticks is not None else os.sysconf("SC_CLK_TCK")
    end = text.rfind(")")
    fields = text[end + 1:].split() if end >= 0 else []
    if end < 0 or len(fields) < 13:
        raise ValueError("not a /proc/<pid>/stat line: %r" % text[:80])
    try:
        utime, stime = int(fields[11]), int(fields[12])
    except ValueError:
        raise ValueError("utime/stime are not integers in %r" % text[:120]) from None
    return (utime + stime) / float(ticks)


def process_cpu_s(pid: int) -> float:
    """CPU time (s) used so far by process ``pid`` (all its threads).

    Raises:
        ProcessLookupError: no such process.
    """
    try:
        with open("/proc/%d/stat" % int(pid)) as fh:
            return parse_proc_stat_cpu_s(fh.read())
    except FileNotFoundError:
        raise ProcessLookupError("no process %d" % pid) from None


def cpu_percent(before: Mapping[str, float], after: Mapping[str, float], wall_s: float) -> Dict[str, float]:
    """Per name, 100 * CPU seconds used / wall seconds (100 = one core busy); names missing from either skip."""
    if not (math.isfinite(wall_s) and wall_s > 0):
        raise ValueError("wall_s must be > 0, got %r" % wall_s)
    return {k: round(100.0 * (after[k] - before[k]) / wall_s, 1) for k in before if k in after}


# --------------------------------------------------------------------------
# Processes
# --------------------------------------------------------------------------

def free_port() -> int:
    """A TCP port free on localhost now (for a private ROS master)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _repo_root() -> str:
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


def ros_environment(base: Optional[Mapping[str, str]] = None) -> Dict[str, str]:
    """An environment in which ``roslaunch lane_following ...`` works.

    ``base`` (default ``os.environ``) when its ``ROS_PACKAGE_PATH`` already leads to lane_following; else the
    repository's catkin workspace (``.ws/devel/setup.bash``) sourced over it, the venv first on ``PATH``.

    Raises:
        RosModeError: no workspace is built.
    """
    env = dict(os.environ if base is None else base)
    for d in env.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if d and (os.path.isfile(os.path.join(d, "lane_following", "package.xml"))
                  or os.path.isfile(os.path.join(d, "package.xml")) and os.path.basename(d) == "lane_following"):
            return env
    repo = _repo_root()
    setup = os.path.join(repo, ".ws", "devel", "setup.bash")
    if not os.path.isfile(setup):
        raise RosModeError("no catkin workspace at %s: run bash %s/scripts/setup.sh" % (setup, repo))
    try:
        out = subprocess.check_output(["bash", "-c", 'source "$0" >/dev/null 2>&1; env -0', setup], env=env,
                                      stderr=subprocess.DEVNULL, timeout=60)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise RosModeError("sourcing %s failed: %s" % (setup, exc)) from None
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    venv_bin = os.path.join(repo, ".venv", "bin")
    if os.path.isdir(venv_bin):
        env["PATH"] = venv_bin + os.pathsep + env.get("PATH", "")
    return env


def master_uri(port: int) -> str:
    return "http://127.0.0.1:%d" % int(port)


def wait_for_master(uri: str, timeout: float = 30.0, alive: Optional["ManagedProcess"] = None) -> None:
    """Block until the ROS master at ``uri`` answers.

    Raises:
        RosModeError: it does not within ``timeout`` s, or ``alive`` exited meanwhile.
    """
    import xmlrpc.client

    deadline = time.monotonic() + timeout
    while True:
        try:
            code, _, _ = xmlrpc.client.ServerProxy(uri).getPid("/lanefollow")
            if code == 1:
                return
        except OSError:
            pass
        if alive is not None and alive.poll() is not None:
            raise RosModeError("%s exited with code %s before the master came up (log: %s)"
                               % (alive.name, alive.poll(), alive.log_path))
        if time.monotonic() > deadline:
            raise RosModeError("no ROS master at %s after %.0f s" % (uri, timeout))
        time.sleep(0.2)


def _child_setup(libc: Any) -> Any:
    """The ``preexec_fn`` of a managed child: its own session, default signals, SIGTERM when the runner dies.

    A new session: a Ctrl-C on the terminal reaches the runner only, which then stops the children in order
    (the recorder must close its bag).  SIGINT and SIGTERM back to their defaults: a runner started in the
    background of a non-interactive shell has SIGINT ignored, which a child would inherit and then ignore the
    SIGINT that :meth:`ManagedProcess.stop` sends.  ``PR_SET_PDEATHSIG``: a child must not outlive a runner
    killed without cleanup (SIGKILL).  The libc functions are resolved in the parent, so the child (forked
    from a process that may run rospy threads) only makes system calls before exec.
    """

    def setup() -> None:  # pragma: no cover - runs in the child between fork and exec
        os.setsid()
        if libc is not None:
            libc.signal(int(signal.SIGINT), 0)  # SIG_DFL
            libc.signal(int(signal.SIGTERM), 0)
            libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG = 1

    return setup


def _libc() -> Any:
    try:
        import ctypes

        lib = ctypes.CDLL(None, use_errno=True)
        lib.signal, lib.prctl  # noqa: B018 - resolve both now, not in the child
        return lib
    except (OSError, AttributeError):  # not Linux / glibc: no parent-death signal, cleanup still runs
        return None


def group_members(pgid: int) -> List[int]:
    """Pids of the live (not zombie) processes of process group ``pgid``, from ``/proc`` (Linux)."""
    pids: List[int] = []
    try:
        entries = os.listdir("/proc")
    except OSError:  # pragma: no cover - no procfs
        return pids
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open("/proc/%s/stat" % name) as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 2 and fields[0] != "Z" and int(fields[2]) == pgid:
            pids.append(int(name))
    return pids


class ManagedProcess:
    """A child process in its own process group (roscore, roslaunch, rosbag record) that is always reaped.

    :meth:`stop` sends SIGINT to the whole group (roslaunch and rosbag shut down cleanly on it: nodes get their
    shutdown hooks, the bag is closed and indexed), then SIGTERM, then SIGKILL, waiting between them.
    """

    def __init__(self, name: str, argv: Sequence[str], env: Mapping[str, str], log_path: Optional[str] = None,
                 cwd: Optional[str] = None) -> None:
        self.name = name
        self.argv = list(argv)
        self.log_path = log_path
        self._log: Optional[IO[bytes]] = open(log_path, "wb") if log_path else None
        self.proc = subprocess.Popen(self.argv, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                                     stdout=self._log if self._log else subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                     preexec_fn=_child_setup(_libc()))

    @property
    def pid(self) -> int:
        return int(self.proc.pid)

    def poll(self) -> Optional[int]:
        return self.proc.poll()

    def wait(self, timeout: float) -> Optional[int]:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace_s: float = 15.0) -> Optional[int]:
        """Stop the whole group; returns the leader's exit code.

        SIGINT, then after ``grace_s`` SIGTERM, then after 5 s SIGKILL; between them it waits for every member
        of the group, not only the leader (a wrapper may exit while its child is still closing a bag, and
        roslaunch's nodes may outlive it).
        """
        try:
            pgid = self.proc.pid
            for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
                if self.proc.poll() is not None and not group_members(pgid):
                    break
                try:
                    os.killpg(pgid, sig)
                except ProcessLookupError:
                    break
                deadline = time.monotonic() + wait_s
                while time.monotonic() < deadline:
                    self.wait(0.05)
                    if self.proc.poll() is not None and not group_members(pgid):
                        break
            return self.proc.poll()
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None

    def log_tail(self, n_chars: int = 2000) -> str:
        if not self.log_path or not os.path.isfile(self.log_path):
            return ""
        with open(self.log_path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - n_chars))
            return fh.read().decode("utf-8", "replace")


__all__ = ["AttemptJudge", "BagScore", "ManagedProcess", "RosModeError", "RosTrialPlan", "RosTrialResult",
           "TrialMessages", "TruthSample", "cpu_percent", "free_port", "match_lane_to_steering", "master_uri",
           "parse_proc_stat_cpu_s", "plan_from_args", "process_cpu_s", "read_trial_messages", "ros_environment",
           "run_ros_trial", "score_bag", "summarize_ms", "time_limit_s", "wait_for_master"]
