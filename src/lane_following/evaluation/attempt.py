"""When an attempt of the paper's trial (section VIII) ends: one set of rules for every way a trial runs.

The lock-step trial (:mod:`lane_following.evaluation.trial`), the live monitor of a ROS-mode trial
(:mod:`lane_following.ros.trial_runner`) and the scoring of its bag (:mod:`lane_following.evaluation.ros_trial`)
all feed :class:`TruthSample` s to an :class:`AttemptJudge`, so Table I rests on the same rules however the
attempt was driven, and a bag scores exactly as its run was ended.

The only setting that differs is the start-up allowance: under roslaunch the nodes start at different times, so a
ROS-mode attempt gets :data:`STARTUP_TIMEOUT_S` to start moving; the lock-step trial starts every component at
once and gets :data:`LOCKSTEP_STARTUP_TIMEOUT_S`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Tuple

STOP_SPEED = 0.05  # m/s: once moving, below this for more than STOP_TIME ends the attempt as "stopped"
STOP_TIME = 3.0  # s
MOVING_SPEED = 0.3  # m/s: the attempt's clock (time limit, stop rule) starts when the vehicle first reaches this
STARTUP_TIMEOUT_S = 90.0  # s from the first sample, ROS mode: the nodes must get the vehicle moving by then
# s from the first sample, lock-step: every component starts at t = 0; 5 s to accelerate plus STOP_TIME, so a
# vehicle that never moves ends when it did before the judge was shared (8 s)
LOCKSTEP_STARTUP_TIMEOUT_S = 8.0
TIME_LIMIT_MARGIN_S = 20.0  # s added to the time limit (see time_limit_s)
END_REASONS = ("completed", "departure", "stopped", "timeout")


class TrialError(ValueError):
    """A bad trial request (unknown lane or algorithm, laps < 1...) or unusable trial data."""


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
    """The ground truth the judge needs at one instant (SI units, see msg/SimTruth.msg).

    Attributes:
        t: s (simulation time in lock-step; the SimTruth header stamp in ROS mode).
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
        """From a rospy or a rosbags ``lane_following/SimTruth`` message.

        Raises:
            TrialError: a non-finite number (the simulator never publishes one: the data is corrupt).
        """
        sample = cls(t=stamp_seconds(msg.header.stamp), speed=float(msg.speed), cte=float(msg.cte),
                     max_abs_cte=float(msg.max_abs_cte), out_of_lane=bool(msg.out_of_lane),
                     departures=int(msg.departures), laps=int(msg.laps),
                     lap_times=tuple(float(x) for x in msg.lap_times), lap_fraction=float(msg.lap_fraction),
                     distance=float(msg.distance), s=float(msg.s), heading_error=float(msg.heading_error))
        values = (sample.t, sample.speed, sample.cte, sample.max_abs_cte, sample.lap_fraction, sample.distance,
                  sample.s, sample.heading_error)
        if not all(math.isfinite(v) for v in values + sample.lap_times):
            raise TrialError("SimTruth message with a non-finite value at t=%r: %r" % (sample.t, sample))
        return sample

    @classmethod
    def from_state(cls, truth: Any, speed: float) -> "TruthSample":
        """From the simulator's :class:`~lane_following.sim.sensors.TruthState` and the vehicle speed (m/s),
        the same fields the simulator node publishes as SimTruth."""
        return cls(t=float(truth.t), speed=float(speed), cte=float(truth.cte), max_abs_cte=float(truth.max_abs_cte),
                   out_of_lane=bool(truth.out_of_lane), departures=int(truth.departures), laps=int(truth.laps),
                   lap_times=tuple(truth.lap_times), lap_fraction=float(truth.lap_fraction),
                   distance=float(truth.distance), s=float(truth.s), heading_error=float(truth.heading_error))


def time_limit_s(laps: int, lane_length_m: float, speed: float, factor: float = 2.0) -> float:
    """The attempt's time limit (s of driving): ``factor * laps * lane length / speed + 20 s``.

    Raises:
        TrialError: laps < 1, or a length, speed or factor that is not a positive finite number.
    """
    if laps < 1 or not all(math.isfinite(v) and v > 0 for v in (lane_length_m, speed, factor)):
        raise TrialError("time limit needs laps >= 1 and a positive lane length, speed and factor; got %r, %r, %r, %r"
                         % (laps, lane_length_m, speed, factor))
    return factor * laps * lane_length_m / speed + TIME_LIMIT_MARGIN_S


class AttemptJudge:
    """Decides when an attempt ends, from a stream of :class:`TruthSample` s (paper section VIII rules).

    In priority order: a lane departure (any wheel over a boundary: ``departures > 0`` or ``out_of_lane``) ends
    it as ``"departure"``; ``laps`` completed laps as ``"completed"`` (on an open route, given ``route_end_m``:
    reaching the end of the road, arc length ``s >= route_end_m``; laps are not counted there; given
    ``distance_m``: that distance driven, whichever comes first, for short checks); once the vehicle
    has moved (speed >=
    ``moving_speed``), a speed below ``stop_speed`` for more than ``stop_time`` s as ``"stopped"``, and more than
    ``time_limit`` s since it first moved as ``"timeout"``.  A vehicle that never moves within
    ``startup_timeout`` s of the first sample ends as ``"stopped"``.

    Samples must come in time order; an older one is ignored (a message delivered late).  After the end,
    :meth:`update` keeps returning the reason and ignores further samples.
    """

    def __init__(self, laps: int, time_limit: float, startup_timeout: float = STARTUP_TIMEOUT_S,
                 stop_speed: float = STOP_SPEED, stop_time: float = STOP_TIME,
                 moving_speed: float = MOVING_SPEED, route_end_m: Optional[float] = None,
                 distance_m: Optional[float] = None) -> None:
        if laps < 1:
            raise TrialError("laps must be >= 1, got %r" % laps)
        if route_end_m is not None and not (math.isfinite(route_end_m) and route_end_m > 0):
            raise TrialError("route_end_m must be a positive arc length (m), got %r" % (route_end_m,))
        if distance_m is not None and not (math.isfinite(distance_m) and distance_m > 0):
            raise TrialError("distance_m must be a positive distance (m), got %r" % (distance_m,))
        self.route_end_m = None if route_end_m is None else float(route_end_m)
        self.distance_m = None if distance_m is None else float(distance_m)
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
        elif (s.s >= self.route_end_m) if self.route_end_m is not None else (s.laps >= self.laps):
            reason = "completed"
        elif self.distance_m is not None and s.distance >= self.distance_m:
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
        """Fraction of the laps (or of the open route) done (0..1), for a progress bar."""
        if self.last is None:
            return 0.0
        if self.distance_m is not None:
            return min(1.0, max(0.0, self.last.distance / self.distance_m))
        if self.route_end_m is not None:
            return min(1.0, max(0.0, self.last.s / self.route_end_m))
        return min(1.0, (self.last.laps + self.last.lap_fraction) / self.laps)


__all__ = ["END_REASONS", "LOCKSTEP_STARTUP_TIMEOUT_S", "MOVING_SPEED", "STARTUP_TIMEOUT_S", "STOP_SPEED",
           "STOP_TIME", "TIME_LIMIT_MARGIN_S", "AttemptJudge", "TrialError", "TruthSample", "stamp_seconds",
           "time_limit_s"]
