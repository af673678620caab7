"""ROS mode of the paper's trial (section VIII): the ROS-free half (planning a run and scoring its bags).

``lanefollow trial --ros`` runs the real nodes under roslaunch (simulator + preprocessor + lane_detector +
vehicle_controller), records the run with ``rosbag record`` and scores the bag
(:mod:`lane_following.ros.trial_runner` does the ROS part; it calls this module, never the reverse).
Everything here needs no rospy and is unit-tested without a ROS master:

* :func:`plan_from_args`: the validated :class:`RosTrialPlan`;
* :func:`score_bag`: a recorded attempt -> :class:`~lane_following.evaluation.trial.Attempt` (laps and lap
  times from ``sim/truth``, mean/max |cte|, time per frame from ``LaneCenter.processing_ms``), read with the
  pure-Python ``rosbags`` library and judged by the same
  :class:`~lane_following.evaluation.attempt.AttemptJudge` as the live run and the lock-step trial;
  :class:`RosTrialResult` keeps the lock-step :meth:`~lane_following.evaluation.trial.TrialResult.to_dict`
  keys and adds the bags.

Process control lives in :mod:`lane_following.evaluation.processes`, the latency statistics of
``lanefollow bench-latency`` in :mod:`lane_following.evaluation.latency`.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Optional, Tuple

import numpy as np

from lane_following.evaluation.attempt import (
    END_REASONS,
    STARTUP_TIMEOUT_S,
    AttemptJudge,
    TrialError,
    TruthSample,
    stamp_seconds,
)
from lane_following.evaluation.bagread import BagReadError
from lane_following.evaluation.processes import RosModeError
from lane_following.evaluation.trial import DEFAULT_SPEED, Attempt, TrialResult
from lane_following.lane import LaneStatus

SIMTRUTH_TYPE = "lane_following/msg/SimTruth"
LANECENTER_TYPE = "lane_following/msg/LaneCenter"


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
    if os.path.isdir(path):
        raise BagReadError("%s: is a directory, not a bag" % path)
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
        try:
            s = TruthSample.from_msg(m)
        except TrialError as exc:
            raise RosModeError("%s: %s" % (path, exc)) from None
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


def _require_file(path: str, what: str) -> None:
    if os.path.isdir(path):
        raise TrialError("%s %s: is a directory, not a file" % (what, path))
    if not os.path.isfile(path):
        raise TrialError("%s %s: no such file" % (what, path))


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
    if getattr(args, "reduce_speed", 0.0):
        raise TrialError("--reduce-speed is a lock-step option (the ROS-mode runner keeps one speed per trial)")
    if getattr(args, "start_s", None) is not None:
        raise TrialError("--start-s is a lock-step option (in ROS mode: roslaunch simulation.launch start_s:=M)")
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
        _require_file(launch, "launch file")
        launch = os.path.abspath(launch)
    if not bag.endswith(".bag"):
        raise TrialError("--bag must end in .bag, got %r" % bag)
    return RosTrialPlan(algorithm=str(args.algorithm), lane=lane, laps=laps, speed=speed, course=course,
                        condition=condition, attempts=attempts, seed=int(getattr(args, "seed", 0)), preset=preset,
                        out_dir=out_dir, bag=bag, record_camera=bool(getattr(args, "record_camera", False)),
                        launch=launch)


__all__ = ["BagScore", "RosModeError", "RosTrialPlan", "RosTrialResult", "TrialMessages", "plan_from_args",
           "read_trial_messages", "score_bag"]
