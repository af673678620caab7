"""Latency statistics of the ROS pipeline (``lanefollow bench-latency``, :mod:`lane_following.ros.latency_probe`).

ROS-free: pairing of LaneCenter and SteeringCmd receive times, percentile summaries, and process CPU time read
from ``/proc`` (Linux).
"""
from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np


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


__all__ = ["cpu_percent", "match_lane_to_steering", "parse_proc_stat_cpu_s", "process_cpu_s", "summarize_ms"]
