"""Comfort signals on the car, one message at a time (the ``comfort_metrics`` node's core).

The original REU code recorded, on the vehicle, the speed from consecutive GPS fixes (paper eq. 2:
distance by the Haversine formula over the time between the fixes), the acceleration by forward
difference of that speed, and the IMU yaw rate, as ``std_msgs/Float64`` topics in a rosbag; the
offline tool (``lanefollow comfort``, :mod:`lane_following.evaluation.comfort`) computes its metrics
from such bags, or from the raw fixes.

:class:`OnlineSpeed` applies the offline tool's fix repairs (:func:`~lane_following.evaluation.comfort.clean_fixes`)
causally, so that the online and the offline speed of the same fixes agree:

* invalid fixes (NavSatStatus -1, non-finite, |lat| > 90, the (0, 0) glitch) and repeated timestamps are dropped;
* a *held* fix (the receiver repeated the previous position) is kept back until the next fix: while moving
  (the step across it faster than ``moving_speed``) it is dropped, so eq. 2 spans both periods and gives
  the true speed instead of 0 and then 2x; at a standstill it is kept (speed 0);
* a *jump* (a step faster than ``max_speed``) drops the new fix; if the next ``JUMP_REANCHOR`` fixes all
  jump from the kept one, the kept one was the bad fix and the newest becomes the reference.

Acceleration is the forward difference ``a_i = (v_{i+1} - v_i) / (t_{i+1} - t_i)`` stamped at ``t_i``
(:func:`~lane_following.evaluation.signals.forward_difference`), so it is published one speed sample late.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

from lane_following.evaluation import signals as sg

JUMP_REANCHOR = 3  # consecutive jumps from the kept fix after which the kept fix is taken as the bad one

Sample = Tuple[float, float]  # (t s, value)


@dataclass(frozen=True)
class _Fix:
    t: float
    lat: float
    lon: float


class OnlineSpeed:
    """Speed from GPS fixes (paper eq. 2) with the offline tool's glitch and hold repairs, fix by fix.

    Args:
        max_speed: a step faster than this (m/s) is a GPS jump (``Comfort.cfg`` ``max_speed``).
        moving_speed: above this (m/s) a repeated fix is a hold, not a standstill (``moving_speed``).

    Attributes:
        glitches: fixes dropped as invalid or as jumps.
        holds: held fixes dropped while moving.
    """

    def __init__(self, max_speed: float = 20.0, moving_speed: float = 0.3) -> None:
        if not (max_speed > 0.0 and moving_speed > 0.0):
            raise ValueError("max_speed and moving_speed must be > 0 m/s, got %r, %r" % (max_speed, moving_speed))
        self.max_speed = float(max_speed)
        self.moving_speed = float(moving_speed)
        self.reset()

    def reset(self) -> None:
        """Forget every fix (a new recording)."""
        self._last = None  # type: Optional[_Fix]  # the last fix a speed was computed to (or the first one)
        self._held = None  # type: Optional[_Fix]  # a repeat of _last waiting for the next fix
        self._jumps = 0
        self.glitches = 0
        self.holds = 0

    def add_fix(self, t: float, lat: float, lon: float, status: int = 0) -> List[Sample]:
        """One NavSatFix (``t`` s, degrees, ``NavSatStatus.status``); returns the speed samples it completes.

        Returns:
            ``[(t_i, v_i), ...]`` (m/s) in time order: none (the first fix, a dropped or a held one), one,
            or two (a standstill hold released: its 0 and the step after it).
        """
        if not (math.isfinite(t) and math.isfinite(lat) and math.isfinite(lon)) or status < 0 \
                or abs(lat) > 90.0 or (abs(lat) < 1e-7 and abs(lon) < 1e-7):
            self.glitches += 1
            return []
        fix = _Fix(float(t), float(lat), float(lon))
        last = self._last
        if last is None:
            self._last = fix
            return []
        newest = self._held if self._held is not None else last
        if fix.t <= newest.t:
            return []  # equal or older timestamp: keep the first (eq. 2 needs t_i > t_{i-1})
        if fix.lat == newest.lat and fix.lon == newest.lon:
            if self._held is None:
                self._held = fix
                return []
            # a second repeat: the first one is a standstill sample for sure (offline keeps it: no motion across)
            out = self._step(last, self._held)
            self._last, self._held = self._held, fix
            return out
        v = self._speed(last, fix)
        if v > self.max_speed:
            self._jumps += 1
            self.glitches += 1
            if self._jumps >= JUMP_REANCHOR:
                self._last, self._held, self._jumps = fix, None, 0
            return []
        self._jumps = 0
        out = []  # type: List[Sample]
        if self._held is not None:
            if v > self.moving_speed:
                self.holds += 1  # drop the held fix: the step spans both periods
            else:
                out.extend(self._step(last, self._held))
                last = self._held
            self._held = None
        out.extend(self._step(last, fix))
        self._last = fix
        return out

    @staticmethod
    def _speed(a: _Fix, b: _Fix) -> float:
        return float(sg.haversine(a.lat, a.lon, b.lat, b.lon)) / (b.t - a.t)

    def _step(self, a: _Fix, b: _Fix) -> List[Sample]:
        return [(b.t, self._speed(a, b))]


class OnlineAcceleration:
    """Forward difference of a speed series, sample by sample: ``a_i = (v_{i+1} - v_i) / (t_{i+1} - t_i)``."""

    def __init__(self) -> None:
        self._prev = None  # type: Optional[Sample]

    def reset(self) -> None:
        self._prev = None

    def add(self, t: float, v: float) -> Optional[Sample]:
        """One speed sample; returns ``(t_prev, a)`` (m/s^2) once a previous sample exists, else None."""
        prev, self._prev = self._prev, (float(t), float(v))
        if prev is None or t <= prev[0]:
            return None
        return prev[0], (float(v) - prev[1]) / (float(t) - prev[0])
