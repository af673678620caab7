"""Standing starts (issue 12): N lock-step trials, each from rest at a random place of a lane, one lap each.

The paper's trials all start on the start line; a car that was stopped somewhere (a retry, a stop for a
pedestrian) must also drive away from rest wherever it stands, in a corner too, where the camera sees the
lines at an angle and the detector has no history.  :func:`start_positions` draws the places: most uniformly
over the lane, ``corner_share`` of them uniformly inside the lane's tightest corner (the stretch whose
curvature is at least ``CORNER_FRACTION`` of the lane's largest; on Lot H's inner lane the 4 m corner).
:func:`run_standing_starts` drives one lap's distance from each (one attempt, the trial's lane speed), the
judge and the metrics of :func:`lane_following.evaluation.trial.run_trial`.

Deterministic for a seed with a fixed ``latency_ms``.
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from lane_following.evaluation.attempt import TrialError
from lane_following.evaluation.trial import TrialResult, TrialSetup, run_trial
from lane_following.sim.world import make_course

CORNER_FRACTION = 0.8  # a place is "in the tightest corner" where |curvature| >= this * the lane's largest
DEFAULT_CORNER_SHARE = 0.25  # of the places drawn inside the tightest corner


@dataclass(frozen=True)
class StartPlace:
    """One standing start: ``s`` (m past the lane's start line), whether it lies in the tightest corner, and the
    lane's curvature there (1/m)."""

    s: float
    in_corner: bool
    curvature: float


def corner_mask(curvature: np.ndarray, fraction: float = CORNER_FRACTION) -> np.ndarray:
    """Samples in the tightest corner: ``|k| >= fraction * max|k|`` with the sign of the largest |k|."""
    k = np.asarray(curvature, float)
    if k.size == 0 or not np.all(np.isfinite(k)):
        raise TrialError("curvature samples must be finite and non-empty")
    i = int(np.argmax(np.abs(k)))
    if abs(k[i]) < 1e-9:
        return np.zeros(k.shape, bool)
    return (np.sign(k) == np.sign(k[i])) & (np.abs(k) >= fraction * abs(k[i]))


def start_positions(lane: Any, line_s: float, n: int, seed: int = 0,
                    corner_share: float = DEFAULT_CORNER_SHARE) -> List[StartPlace]:
    """``n`` start places on ``lane`` (closed), ``round(n * corner_share)`` (at least 1 when ``corner_share`` >
    0) inside the tightest corner, the rest uniform over the lap; sorted by ``s``.

    Args:
        lane: a :class:`lane_following.sim.geometry.Lane`.
        line_s: the lane's start line (arc length, m): the places are measured from it.
        n: how many (>= 1).
        seed: the draw.
        corner_share: 0..1.
    """
    if n < 1:
        raise TrialError("n must be >= 1, got %r" % (n,))
    if not (math.isfinite(corner_share) and 0.0 <= corner_share <= 1.0):
        raise TrialError("corner_share must be in [0, 1], got %r" % (corner_share,))
    L = float(lane.length_m)
    grid = np.arange(0.0, L, 0.05)
    k_grid = np.asarray(lane.curvature_at(np.mod(line_s + grid, L)), float)
    corner = corner_mask(k_grid)
    n_corner = 0 if corner_share == 0.0 else min(n, max(1, int(round(n * corner_share))))
    if n_corner and not corner.any():
        raise TrialError("lane %r has no corner" % (getattr(lane, "name", "?"),))
    rng = np.random.default_rng(seed)
    places = list(rng.choice(grid[corner], size=n_corner, replace=True)) if n_corner else []
    places += list(rng.uniform(0.0, L, size=n - n_corner))
    out = []
    for s in sorted(float(v) for v in places):
        idx = min(int(round(s / 0.05)), len(grid) - 1)
        out.append(StartPlace(s, bool(corner[idx]), float(k_grid[idx])))
    return out


@dataclass(frozen=True)
class StandingStartResult:
    """One standing start and its trial (one attempt, one lap's distance)."""

    place: StartPlace
    result: TrialResult

    @property
    def completed(self) -> bool:
        return self.result.completed

    def row(self) -> Dict[str, Any]:
        a = self.result.final
        return {"start_s": round(self.place.s, 2), "corner": "yes" if self.place.in_corner else "",
                "curvature": round(self.place.curvature, 3), "completed": a.completed,
                "end": a.end_reason, "distance_m": round(a.distance_m, 1),
                "mean_cte_m": round(a.mean_abs_cte_m, 3), "max_cte_m": round(a.max_abs_cte_m, 3),
                "detail": "" if a.completed else a.end_detail}


def _one(args: Tuple[TrialSetup, Dict[str, Any], StartPlace]) -> StandingStartResult:
    setup, preset, place = args
    return StandingStartResult(place, run_trial(setup, preset))


def run_standing_starts(setup: TrialSetup, preset: Optional[Mapping[str, Any]] = None, n: int = 20,
                        seed: int = 0, corner_share: float = DEFAULT_CORNER_SHARE, processes: int = 1,
                        places: Optional[Sequence[StartPlace]] = None) -> List[StandingStartResult]:
    """Drive one lap's distance from rest at each of ``n`` places (see the module docstring).

    Args:
        setup: the trial (algorithm, lane, speed, latency, ...); ``attempts``, ``laps``, ``distance_m`` and
            ``start_s`` are set here (1, 1, the lane's length, each place).
        preset: as for :func:`run_trial`.
        n, seed, corner_share: the draw of :func:`start_positions` (unless ``places`` are given).
        processes: worker processes (1 = in this process).

    Returns:
        one result per place, in the order of the places.
    """
    course = make_course(setup.course, seed=setup.seed)
    if setup.lane not in course.lanes:
        raise TrialError("course %r has no lane %r" % (setup.course, setup.lane))
    lane = course.lanes[setup.lane]
    if not lane.closed:
        raise TrialError("standing starts need a closed lane (a lap), %r is open" % (setup.lane,))
    line_s = float(course.start.get(setup.lane, 0.0))
    if places is None:
        places = start_positions(lane, line_s, n, seed=seed, corner_share=corner_share)
    preset = dict(preset or {})
    jobs = [(replace(setup, attempts=1, laps=1, distance_m=float(lane.length_m), start_s=p.s,
                     record_signals=False), preset, p) for p in places]
    if processes <= 1:
        return [_one(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=processes) as pool:
        return list(pool.map(_one, jobs))
