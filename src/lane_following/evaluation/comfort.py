"""Comfort metrics of a lane-following run (paper section VIII, eq. 2; Fig. 11 and 12).

The paper judges comfort by the steadiness of speed (GPS speed by Haversine distance over measured time steps,
eq. 2, and its forward-difference acceleration, Fig. 11) and by the smoothness of the yaw rate (IMU angular
velocity z, Fig. 12: "smoother peaks proxy better comfort", "negative peaks indicate algorithmic
overcorrection").  This module turns those observations into numbers, per run and per lap:

* speed mean / std / CV and the share of time within +-``target_tolerance_frac`` of the target speed;
* longitudinal acceleration RMS / p95 (forward difference of the ``speed_smoothing_s``-smoothed speed);
* yaw-rate std, RMS of the derivative of the ``yaw_smoothing_s``-smoothed yaw rate;
* counter-steer peaks (overcorrections: sustained yaw rate against the turn direction), turn peaks and
  their width;
* lateral acceleration ``v * omega`` RMS / p95 / max and lateral jerk RMS;
* data-quality counters (GPS glitches removed, holds repaired, IMU publishers, gaps) and notes.

Laps are counted from the integrated, bias-corrected yaw rate (2 pi per lap) inside the motion window (first
to last sustained driving); the sign of the net yaw gives the driving direction (ccw = positive yaw = the
outer lane of Lot H, cw = the inner lane), independent of what a file is called.

Entry points: :func:`analyze_bag` (a ROS 1 bag, read by :mod:`~lane_following.evaluation.bagread`),
:func:`analyze_signals` (in-memory signals, e.g. a simulated trial), :func:`comfort_table_markdown`,
:func:`plot_report` and :func:`plot_comparison`.
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from lane_following.evaluation import signals as sg
from lane_following.evaluation.bagread import BagSignals, FixSeries, read_bag
from lane_following.params import ConfigBase, ConfigError, cfg_field

TWO_PI = 2.0 * math.pi
DIRECTION_CW = "cw"
DIRECTION_CCW = "ccw"
# Lot H, right-hand traffic: the inner (northbound) lane is driven clockwise, the outer (eastbound) one
# counter-clockwise (data README, course facts).
LANE_OF_DIRECTION = {DIRECTION_CW: "inner", DIRECTION_CCW: "outer"}
QUIET_WINDOW_S = 1.0  # s, window of the IMU-only standstill test (imu_quiet_std)


@dataclasses.dataclass(frozen=True)
class ComfortConfig(ConfigBase):
    """Parameters of the comfort analysis; mirrors ``cfg/Comfort.cfg`` (names, defaults, ranges, units)."""

    CFG = "Comfort"

    max_speed: float = cfg_field(20.0, 1.0, 1000.0)
    moving_speed: float = cfg_field(0.3, 0.01, 5.0)
    standstill_speed: float = cfg_field(0.1, 0.0, 5.0)
    onset_speed: float = cfg_field(0.5, 0.01, 5.0)
    motion_min_duration_s: float = cfg_field(5.0, 0.0, 60.0)
    max_stop_s: float = cfg_field(3.0, 0.1, 600.0)
    hold_ratio_min: float = cfg_field(1.5, 1.0, 5.0)
    hold_ratio_max: float = cfg_field(2.6, 1.0, 5.0)
    hold_search_samples: int = cfg_field(3, 1, 10)
    speed_smoothing_s: float = cfg_field(1.0, 0.0, 10.0)
    target_tolerance_frac: float = cfg_field(0.10, 0.0, 1.0)
    yaw_smoothing_s: float = cfg_field(0.5, 0.0, 5.0)
    bias_min_standstill_s: float = cfg_field(1.0, 0.1, 60.0)
    imu_quiet_std: float = cfg_field(0.002, 0.0001, 0.1)
    direction_min_yaw: float = cfg_field(3.14159, 0.1, 100.0)
    turn_threshold: float = cfg_field(0.1, 0.001, 5.0)
    turn_merge_gap_s: float = cfg_field(1.0, 0.0, 30.0)
    counter_steer_threshold: float = cfg_field(0.02, 0.001, 5.0)
    counter_steer_min_duration_s: float = cfg_field(0.3, 0.0, 10.0)
    interleave_detect: bool = cfg_field(True)
    interleave_min_separation: float = cfg_field(0.004, 0.0005, 1.0)
    interleave_min_region_s: float = cfg_field(1.0, 0.1, 60.0)
    gap_factor: float = cfg_field(5.0, 1.5, 1000.0)
    plot_lap: int = cfg_field(2, 1, 100)
    time_base: str = cfg_field("auto")

    def check(self) -> None:
        if self.standstill_speed > self.moving_speed:
            raise ConfigError("standstill_speed (%g) must not exceed moving_speed (%g)"
                              % (self.standstill_speed, self.moving_speed))
        if self.hold_ratio_min > self.hold_ratio_max:
            raise ConfigError("hold_ratio_min (%g) must not exceed hold_ratio_max (%g)"
                              % (self.hold_ratio_min, self.hold_ratio_max))
        if self.time_base not in ("auto", "receive", "header"):
            raise ConfigError("time_base must be auto, receive or header, got %r" % self.time_base)


# --------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SegmentMetrics:
    """Comfort metrics over one time window (the whole motion window or one lap).

    A metric is None when the signal it needs is missing (no speed, no IMU, unknown direction).

    Attributes:
        duration_s: window length, s. distance_m: integral of speed, m.
        speed_mean, speed_std: time-weighted, m/s. speed_cv: std / mean.
        within_target_frac: share of the time with |v - target| <= tolerance * target.
        accel_rms, accel_p95: RMS and 95th percentile of |a| of the smoothed speed's forward difference, m/s^2.
        accel_raw_rms: RMS of the unsmoothed eq. 2 acceleration, m/s^2.
        yaw_rate_std: std of the bias-corrected yaw rate, rad/s.
        yaw_rate_deriv_rms: RMS of the derivative of the smoothed yaw rate, rad/s^2.
        counter_steer_peaks: sustained excursions of the smoothed yaw rate against the turn direction.
        counter_steer_max: the largest of them, rad/s (0 when there are none).
        turn_peaks: excursions toward the turn direction above ``turn_threshold``.
        turn_width_mean_s: mean full width at half maximum of the turn peaks, s.
        turn_peak_mean: mean peak yaw rate of the turns, rad/s (toward the turn direction).
        lat_accel_rms, lat_accel_p95, lat_accel_max: of |v * omega|, m/s^2.
        lat_jerk_rms: RMS of the derivative of the smoothed v * omega, m/s^3.
    """

    duration_s: float
    distance_m: Optional[float] = None
    speed_mean: Optional[float] = None
    speed_std: Optional[float] = None
    speed_cv: Optional[float] = None
    within_target_frac: Optional[float] = None
    accel_rms: Optional[float] = None
    accel_p95: Optional[float] = None
    accel_raw_rms: Optional[float] = None
    yaw_rate_std: Optional[float] = None
    yaw_rate_deriv_rms: Optional[float] = None
    counter_steer_peaks: Optional[int] = None
    counter_steer_max: Optional[float] = None
    turn_peaks: Optional[int] = None
    turn_width_mean_s: Optional[float] = None
    turn_peak_mean: Optional[float] = None
    lat_accel_rms: Optional[float] = None
    lat_accel_p95: Optional[float] = None
    lat_accel_max: Optional[float] = None
    lat_jerk_rms: Optional[float] = None

    def to_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class LapMetrics:
    """One complete lap (2 pi of net yaw).

    Attributes:
        index: 1-based lap number. start_s, end_s: lap bounds, s from the start of the recording.
        metrics: the lap's :class:`SegmentMetrics`.
    """

    index: int
    start_s: float
    end_s: float
    metrics: SegmentMetrics

    def to_dict(self) -> Dict[str, Any]:
        d = {"lap": self.index, "start_s": self.start_s, "end_s": self.end_s}  # type: Dict[str, Any]
        d.update(self.metrics.to_dict())
        return d


@dataclasses.dataclass(frozen=True)
class DataQuality:
    """What was wrong with the data and what was done about it.

    Attributes:
        speed_source: ``gps_fix`` (Haversine, eq. 2), ``velocity_topic``, ``signals`` (given in memory) or
            ``none``.
        imu_source: the IMU topic, ``signals`` or ``none``.
        namespace: detected vehicle namespace (bags only).
        time_base: ``receive`` or ``header`` (bags), ``signals`` otherwise.
        glitches_removed: speed samples or GPS fixes removed as glitches (non-finite, (0,0), > max_speed).
        holds_repaired: GPS sample-and-hold artefacts repaired.
        holds_unpaired: zero speed samples inside motion without a ~2x partner (left as they are).
        imu_streams: publishers found on the IMU topic (1, or 2 when interleaved).
        imu_samples_dropped: samples of the other IMU publisher discarded.
        imu_nonfinite: non-finite IMU samples dropped.
        imu_gaps, speed_gaps: time steps longer than ``gap_factor`` times the median step.
        imu_bias: yaw-rate bias subtracted, rad/s (None without IMU).
        imu_bias_source: ``standstill`` (speed below standstill_speed), ``imu_quiet``, ``none``.
        notes: human-readable data-quality notes (missing topics, empty bag, fallbacks).
    """

    speed_source: str = "none"
    imu_source: str = "none"
    namespace: Optional[str] = None
    time_base: str = "signals"
    glitches_removed: int = 0
    holds_repaired: int = 0
    holds_unpaired: int = 0
    imu_streams: int = 0
    imu_samples_dropped: int = 0
    imu_nonfinite: int = 0
    imu_gaps: int = 0
    speed_gaps: int = 0
    imu_bias: Optional[float] = None
    imu_bias_source: str = "none"
    notes: Tuple[str, ...] = ()

    def to_dict(self) -> Dict[str, Any]:
        d = dataclasses.asdict(self)
        d["notes"] = list(self.notes)
        return d


@dataclasses.dataclass(frozen=True)
class ComfortSeries:
    """The processed signals behind a report (for plots); times in s from the start of the recording.

    Attributes:
        t_v, v: (N,) repaired speed, m/s. v_smooth: (N,) smoothed speed.
        t_a, a_raw: (N-1,) eq. 2 forward-difference acceleration of ``v``, m/s^2.
        t_imu, wz: (M,) bias-corrected yaw rate, rad/s. wz_smooth: (M,) smoothed.
        lap_bounds: (L+1,) start and end times of the complete laps, s.
    """

    t_v: np.ndarray
    v: np.ndarray
    v_smooth: np.ndarray
    t_a: np.ndarray
    a_raw: np.ndarray
    t_imu: np.ndarray
    wz: np.ndarray
    wz_smooth: np.ndarray
    lap_bounds: np.ndarray


@dataclasses.dataclass(frozen=True)
class ComfortReport:
    """Comfort of one run (paper section VIII).

    Attributes:
        name: run name (the bag's file stem). source: the bag path or ``"signals"``.
        laps: net yaw / 2 pi inside the motion window (None without IMU).
        direction: ``cw`` / ``ccw`` from the sign of the net yaw (None when below ``direction_min_yaw``).
        lane: ``inner`` (cw) or ``outer`` (ccw) on Lot H.
        duration_s: driving time: the motion window less its standstills longer than ``max_stop_s``, s.
        recording_s: length of the recording, s.
        motion_start_s, motion_end_s: motion window, s from the start of the recording.
        target_speed: the given target, else the run's median cruising speed, m/s.
        target_given: whether ``target_speed`` was given.
        run: metrics over the motion window. per_lap: one entry per complete lap.
        quality: :class:`DataQuality`.
        series: processed signals for plotting (not part of :meth:`to_dict`).
    """

    name: str
    source: str
    laps: Optional[float]
    direction: Optional[str]
    lane: Optional[str]
    duration_s: Optional[float]
    recording_s: Optional[float]
    motion_start_s: Optional[float]
    motion_end_s: Optional[float]
    target_speed: Optional[float]
    target_given: bool
    run: SegmentMetrics
    per_lap: Tuple[LapMetrics, ...]
    quality: DataQuality
    series: Optional[ComfortSeries] = dataclasses.field(default=None, compare=False, repr=False)

    def to_dict(self) -> Dict[str, Any]:
        """JSON-ready dict: the run's metrics at top level, ``per_lap`` entries, ``quality``."""
        d = {
            "name": self.name, "source": self.source, "laps": self.laps, "direction": self.direction,
            "lane": self.lane, "duration_s": self.duration_s, "recording_s": self.recording_s,
            "motion_start_s": self.motion_start_s, "motion_end_s": self.motion_end_s,
            "target_speed": self.target_speed, "target_given": self.target_given,
        }  # type: Dict[str, Any]
        run = self.run.to_dict()
        run.pop("duration_s")
        d.update(run)
        d["complete_laps"] = len(self.per_lap)
        d["per_lap"] = [lap.to_dict() for lap in self.per_lap]
        d["quality"] = self.quality.to_dict()
        return d


# --------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------

def analyze_signals(t_imu=None, wz=None, t_v=None, v=None, target_speed: Optional[float] = None,
                    config: Optional[ComfortConfig] = None, name: str = "signals",
                    repair: bool = True) -> ComfortReport:
    """Comfort metrics of in-memory signals (a simulated trial, or signals read elsewhere).

    Args:
        t_imu: (M,) yaw-rate sample times, s, non-decreasing; None when there is no IMU.
        wz: (M,) yaw rate (IMU angular velocity z), rad/s, positive = counter-clockwise.
        t_v: (N,) speed sample times, s, non-decreasing; None when there is no speed.
        v: (N,) speed, m/s (e.g. from :func:`~lane_following.evaluation.signals.speed_from_fixes`).
        target_speed: m/s; None = the run's median cruising speed.
        config: analysis parameters (defaults of ``cfg/Comfort.cfg``).
        name: run name in the report.
        repair: remove speed glitches and repair GPS holds (harmless on clean signals).

    Returns:
        A :class:`ComfortReport`.

    Raises:
        SignalError: malformed arrays (shape mismatch, NaN/inf, decreasing times).
        ValueError: a target speed that is not finite and positive.
    """
    cfg = config if config is not None else ComfortConfig()
    _check_target(target_speed)
    notes = []  # type: List[str]
    q = {}  # type: Dict[str, Any]
    imu = None  # type: Optional[Tuple[np.ndarray, np.ndarray]]
    spd = None  # type: Optional[Tuple[np.ndarray, np.ndarray]]
    if t_imu is not None or wz is not None:
        if t_imu is None or wz is None:
            raise sg.SignalError("give both t_imu and wz, or neither")
        imu = sg.as_series(t_imu, wz, "yaw rate")
        q["imu_source"] = "signals"
    if t_v is not None or v is not None:
        if t_v is None or v is None:
            raise sg.SignalError("give both t_v and v, or neither")
        tv, vv = sg.as_series(t_v, v, "speed")
        if np.any(vv < 0):
            raise sg.SignalError("speed: negative values (give the speed magnitude, m/s)")
        spd = (tv, vv)
        q["speed_source"] = "signals"
    present = [s[0] for s in (imu, spd) if s is not None and s[0].size]
    rec = (min(float(x[0]) for x in present), max(float(x[-1]) for x in present)) if present else None
    if spd is not None and repair:
        spd = _repair_speed(spd[0], spd[1], cfg, q)
    return _analyze(name, "signals", imu, spd, cfg, target_speed, notes, q, rec)


def analyze_bag(path: str, target_speed: Optional[float] = None,
                config: Optional[ComfortConfig] = None) -> ComfortReport:
    """Comfort metrics of one ROS 1 bag (ours or the paper's real runs).

    Speed comes from ``sensor_msgs/NavSatFix`` fixes by Haversine distance (eq. 2) when the bag has them,
    else from the recorded velocity topic (after glitch removal and hold repair); a velocity topic that is
    all zero (GPS not updating) counts as missing.  Empty bags and missing topics give a report with notes
    and None metrics.

    Args:
        path: the bag.
        target_speed: m/s; None = the run's median cruising speed.
        config: analysis parameters.

    Returns:
        A :class:`ComfortReport` named after the file stem.

    Raises:
        BagReadError: the file is missing, not a bag, or damaged.
    """
    cfg = config if config is not None else ComfortConfig()
    _check_target(target_speed)
    bag = read_bag(path, time_base=cfg.time_base)
    return analyze_bag_signals(bag, target_speed, cfg)


def analyze_bag_signals(bag: BagSignals, target_speed: Optional[float] = None,
                        config: Optional[ComfortConfig] = None) -> ComfortReport:
    """Comfort metrics of signals already read by :func:`~lane_following.evaluation.bagread.read_bag`."""
    cfg = config if config is not None else ComfortConfig()
    notes = list(bag.notes)
    q = {"namespace": bag.namespace, "time_base": bag.time_base}  # type: Dict[str, Any]
    imu = None  # type: Optional[Tuple[np.ndarray, np.ndarray]]
    present = [s.t for s in (bag.imu, bag.velocity) if s is not None and s.t.size]
    if bag.fixes is not None and bag.fixes.t.size:
        present.append(bag.fixes.t)
    if bag.imu is not None:
        keep = np.isfinite(bag.imu.values)
        q["imu_nonfinite"] = int(keep.size - np.count_nonzero(keep))
        if np.any(keep):
            imu = (bag.imu.t[keep], bag.imu.values[keep])
            q["imu_source"] = bag.imu.topic
        else:
            notes.append("IMU topic %s has no finite samples" % bag.imu.topic)
    spd = _bag_speed(bag, cfg, q, notes)
    name = os.path.splitext(os.path.basename(bag.path))[0]
    rec = None  # type: Optional[Tuple[float, float]]
    if present:
        rec = (min(float(s[0]) for s in present), max(float(s[-1]) for s in present))
    elif bag.start is not None and bag.end is not None:
        rec = (bag.start, bag.end)
    return _analyze(name, bag.path, imu, spd, cfg, target_speed, notes, q, rec)


def _check_target(target_speed: Optional[float]) -> None:
    if target_speed is not None and not (math.isfinite(target_speed) and target_speed > 0):
        raise ValueError("target speed must be a finite positive number of m/s, got %r" % target_speed)


# --------------------------------------------------------------------------
# Speed sources and repairs
# --------------------------------------------------------------------------

def _repair_speed(t: np.ndarray, v: np.ndarray, cfg: ComfortConfig,
                  q: Dict[str, Any]) -> Tuple[np.ndarray, np.ndarray]:
    """Glitch removal and hold repair of a speed series (counters go into ``q``)."""
    t, v, n_glitch = sg.remove_glitches(t, v, cfg.max_speed)
    t, v = sg.merge_duplicate_times(t, v)
    v, n_hold, n_unpaired = sg.repair_holds(v, cfg.moving_speed, cfg.hold_ratio_min, cfg.hold_ratio_max,
                                            cfg.hold_search_samples)
    q["glitches_removed"] = q.get("glitches_removed", 0) + n_glitch
    q["holds_repaired"] = q.get("holds_repaired", 0) + n_hold
    q["holds_unpaired"] = q.get("holds_unpaired", 0) + n_unpaired
    return t, v


def clean_fixes(fixes: FixSeries, cfg: ComfortConfig) -> Tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Remove invalid and held GPS fixes before the Haversine speed of eq. 2.

    * invalid: NavSatStatus -1 (no fix), non-finite, or the (0, 0) "null island" glitch;
    * held: a fix identical to the previous one while the vehicle moves (the receiver repeated it); dropping
      it makes the next step span two periods, so eq. 2 gives the true speed instead of 0 and then 2x;
    * jumps: a fix whose removal brings the neighbouring speeds under ``max_speed``.

    Returns:
        ``(t, lat, lon, n_glitches, n_holds)`` with the kept fixes.
    """
    t, lat, lon, st = fixes.t, fixes.lat, fixes.lon, fixes.status
    ok = np.isfinite(t) & np.isfinite(lat) & np.isfinite(lon) & (st >= 0)
    ok &= ~((np.abs(lat) < 1e-7) & (np.abs(lon) < 1e-7))
    ok &= np.abs(lat) <= 90.0
    n_glitch = int(ok.size - np.count_nonzero(ok))
    t, lat, lon = t[ok], lat[ok], lon[ok]
    # Equal timestamps: keep the first (eq. 2 needs t_i > t_{i-1}).
    if t.size > 1:
        first = np.concatenate(([True], np.diff(t) > 0))
        t, lat, lon = t[first], lat[first], lon[first]
    # Jumps: remove the fix that explains an implausible step.
    for _ in range(t.size):
        if t.size < 3:
            break
        _, vv = sg.speed_from_fixes(t, lat, lon)
        bad = np.flatnonzero(vv > cfg.max_speed)
        if bad.size == 0:
            break
        i = int(bad[0]) + 1  # the step i-1 -> i is implausible
        cand = [c for c in (i, i - 1) if 0 <= c < t.size]
        best, best_max = cand[0], float("inf")
        for c in cand:
            keep = np.ones(t.size, dtype=bool)
            keep[c] = False
            _, v2 = sg.speed_from_fixes(t[keep], lat[keep], lon[keep])
            lo, hi = max(0, c - 2), min(v2.size, c + 1)
            m = float(np.max(v2[lo:hi])) if hi > lo else 0.0
            if m < best_max:
                best, best_max = c, m
        keep = np.ones(t.size, dtype=bool)
        keep[best] = False
        t, lat, lon = t[keep], lat[keep], lon[keep]
        n_glitch += 1
    # Holds: repeated fixes inside motion.
    n_hold = 0
    if t.size >= 3:
        same = np.concatenate(([False], (lat[1:] == lat[:-1]) & (lon[1:] == lon[:-1])))
        drop = np.zeros(t.size, dtype=bool)
        for i in np.flatnonzero(same):
            if i + 1 >= t.size:
                continue
            j = i - 1  # the original fix the held one repeats
            d = float(sg.haversine(lat[j], lon[j], lat[i + 1], lon[i + 1]))
            if d / (t[i + 1] - t[j]) > cfg.moving_speed:
                drop[i] = True
        n_hold = int(np.count_nonzero(drop))
        t, lat, lon = t[~drop], lat[~drop], lon[~drop]
    return t, lat, lon, n_glitch, n_hold


def _bag_speed(bag: BagSignals, cfg: ComfortConfig, q: Dict[str, Any],
               notes: List[str]) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Choose and repair the speed source of a bag: GPS fixes, else the velocity topic.

    A ``<ns>/distance`` topic is not used: in the real bags it is the distance to the next waypoint (a saw
    tooth that falls and rises as waypoints pass), not a distance travelled.
    """
    if bag.fixes is not None:
        t, lat, lon, n_glitch, n_hold = clean_fixes(bag.fixes, cfg)
        q["glitches_removed"] = n_glitch
        q["holds_repaired"] = n_hold
        if t.size >= 2:
            q["speed_source"] = "gps_fix"
            return sg.speed_from_fixes(t, lat, lon)
        notes.append("GPS fix topic %s has fewer than 2 valid fixes" % bag.fixes.topic)
    if bag.velocity is not None:
        t, v = _repair_speed(bag.velocity.t, bag.velocity.values, cfg, q)
        if t.size >= 2 and np.any(v > 0):
            if np.any(v < 0):
                notes.append("velocity topic %s has negative samples; their magnitude is used" % bag.velocity.topic)
                v = np.abs(v)
            q["speed_source"] = "velocity_topic"
            return t, v
        notes.append("velocity topic %s is all zero (GPS not updating): no speed from it" % bag.velocity.topic)
    if bag.imu is not None or bag.velocity is not None:
        notes.append("no usable speed: speed, acceleration and lateral metrics are unavailable")
    return None


# --------------------------------------------------------------------------
# IMU streams, bias, motion window
# --------------------------------------------------------------------------

REF_S = 0.2  # s of signal compared at a segment's ends and taken as the reference beside a dual region
REF_GAP_S = 2.0  # s, how close a segment must start/end to a reference to be compared with it


def _select_imu_stream(t: np.ndarray, wz: np.ndarray, spd: Optional[Tuple[np.ndarray, np.ndarray]],
                       cfg: ComfortConfig, q: Dict[str, Any], notes: List[str]) -> Tuple[np.ndarray, np.ndarray]:
    """Detect two interleaved IMU publishers and keep the vehicle's own one.

    :func:`~lane_following.evaluation.signals.split_interleaved` finds the dual regions and separates them
    into segments with consistent stream labels.  For each segment the vehicle's stream is, in order:

    1. the one continuing the single-publisher signal beside the region (the second publisher appears and
       disappears beside the vehicle's own);
    2. while the vehicle stands (speed below ``standstill_speed``), the clearly quieter one (half the std
       or less): a standing vehicle's IMU does not swing (in the real bag the other publisher turns while
       ours stands);
    3. the assignment under which both streams continue the previous segment's chosen and rejected
       streams; else the one with more samples.

    Samples the split could not attribute (one publisher swinging around the other's level) are dropped.
    """
    q["imu_streams"] = 1
    if not cfg.interleave_detect or t.size < 32:
        return t, wz
    split = sg.split_interleaved(t, wz, cfg.interleave_min_separation, cfg.interleave_min_region_s)
    if split.n_streams == 1:
        return t, wz
    q["imu_streams"] = 2
    lab = split.labels
    keep = lab == sg.LABEL_KEEP
    # A reference is the single-publisher signal beside a core, as a line fitted over REF_S, so that a
    # stream can be compared with it at the same instant even while the yaw rate ramps.
    refs = []  # type: List[Tuple[float, Tuple[float, float, float]]]
    for rs, re_ in split.regions:
        before = (t >= t[rs] - REF_S) & (t < t[rs])
        after = (t > t[re_ - 1]) & (t <= t[re_ - 1] + REF_S)
        if np.count_nonzero(before) >= 2:
            refs.append((float(t[rs]), _edge_line(t[before], wz[before])))
        if np.count_nonzero(after) >= 2:
            refs.append((float(t[re_ - 1]), _edge_line(t[after], wz[after])))
    v_s = None
    if spd is not None and spd[0].size >= 2:
        v_s = sg.moving_average(spd[0], spd[1], cfg.speed_smoothing_s)
    prev = None  # type: Optional[Tuple[float, Tuple[float, float, float], Tuple[float, float, float]]]
    for a, b in split.segments:
        ts, xs, ls = t[a:b], wz[a:b], lab[a:b]
        head, tail, spread = [], [], []  # type: List[Any], List[Any], List[float]
        for k in (0, 1):
            sel = ls == k
            if np.count_nonzero(sel) < 2:
                head.append(None)
                tail.append(None)
                spread.append(float("inf"))
                continue
            h = sel & (ts <= ts[0] + REF_S)
            e = sel & (ts >= ts[-1] - REF_S)
            head.append(_edge_line(ts[h], xs[h]) if np.count_nonzero(h) >= 2 else _edge_line(ts[sel], xs[sel]))
            tail.append(_edge_line(ts[e], xs[e]) if np.count_nonzero(e) >= 2 else _edge_line(ts[sel], xs[sel]))
            spread.append(float(np.std(xs[sel])))
        if head[0] is None or head[1] is None:
            chosen = 0 if head[0] is not None else 1
            keep[a:b] |= ls == chosen
            prev = None
            continue
        cost = [0.0, 0.0]
        have = False
        for tr, ref in refs:
            # Compare a stream's edge line with the reference line halfway between them.
            near_head, near_tail = abs(tr - ts[0]) <= REF_GAP_S, abs(tr - ts[-1]) <= REF_GAP_S
            th, tt_ = (tr + float(ts[0])) / 2.0, (tr + float(ts[-1])) / 2.0
            for k in (0, 1):
                if near_head:
                    cost[k] += abs(_at(head[k], th) - _at(ref, th))
                if near_tail:
                    cost[k] += abs(_at(tail[k], tt_) - _at(ref, tt_))
            have = have or near_head or near_tail
        standing = False
        if v_s is not None:
            v_at = sg.interp_at(ts, spd[0], v_s)
            standing = bool(np.all(np.isfinite(v_at))) and float(np.median(v_at)) < cfg.standstill_speed
        quieter = 0 if spread[0] <= spread[1] else 1
        if have:
            chosen = 0 if cost[0] <= cost[1] else 1
        elif standing and spread[1 - quieter] > 2.0 * spread[quieter]:
            chosen = quieter
        elif prev is not None:
            # Continuity of both streams with the previous segment's chosen and rejected streams, met halfway
            # across the gap; the chosen one counts double (the rejected one may be mid-swing).
            tm = (prev[0] + float(ts[0])) / 2.0
            pc, pr = _at(prev[1], tm), _at(prev[2], tm)
            h0, h1 = _at(head[0], tm), _at(head[1], tm)
            c0 = 2.0 * abs(h0 - pc) + abs(h1 - pr)
            c1 = 2.0 * abs(h1 - pc) + abs(h0 - pr)
            chosen = 0 if c0 <= c1 else 1
        else:
            chosen = 0 if np.count_nonzero(ls == 0) >= np.count_nonzero(ls == 1) else 1
        keep[a:b] |= ls == chosen
        prev = (float(ts[-1]), tail[chosen], tail[1 - chosen])
    q["imu_samples_dropped"] = int(keep.size - np.count_nonzero(keep))
    n_amb = int(np.count_nonzero(lab == sg.LABEL_DROP))
    notes.append("two interleaved IMU publishers in %d region(s): kept the vehicle's stream, dropped %d samples "
                 "(%d of them not attributable)" % (len(split.cores), q["imu_samples_dropped"], n_amb))
    return t[keep], wz[keep]


def _edge_line(t: np.ndarray, x: np.ndarray) -> Tuple[float, float, float]:
    """Least-squares line through a short window: (t_centre, value at t_centre, slope)."""
    tc = float(np.mean(t))
    if t.size < 2 or float(np.ptp(t)) <= 0:
        return tc, float(np.median(x)), 0.0
    slope, icept = np.polyfit(t - tc, x, 1)
    return tc, float(icept), float(slope)


def _at(line: Tuple[float, float, float], t: float) -> float:
    """Value of an :func:`_edge_line` at ``t``, extrapolated at most ``REF_GAP_S`` beyond its centre."""
    tc, value, slope = line
    dt = max(-REF_GAP_S, min(REF_GAP_S, t - tc))
    return value + slope * dt


def _runs(mask: np.ndarray) -> List[Tuple[int, int]]:
    """(start, end_exclusive) of the runs of True."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _long_runs(t: np.ndarray, mask: np.ndarray, min_s: float) -> List[Tuple[int, int]]:
    return [(s, e) for s, e in _runs(mask) if t[e - 1] - t[s] >= min_s]


def _imu_quiet(t: np.ndarray, wz: np.ndarray, cfg: ComfortConfig) -> np.ndarray:
    """Samples whose 1 s neighbourhood has a yaw-rate std below ``imu_quiet_std`` (standing vehicle)."""
    m1 = sg.moving_average(t, wz, QUIET_WINDOW_S)
    m2 = sg.moving_average(t, wz * wz, QUIET_WINDOW_S)
    std = np.sqrt(np.clip(m2 - m1 * m1, 0.0, None))
    return std < cfg.imu_quiet_std


def _motion_window(imu, spd, v_s, cfg: ComfortConfig, notes: List[str]) -> Optional[Tuple[float, float]]:
    """First to last sustained driving: from the smoothed speed, else from IMU activity."""
    if spd is not None:
        # Sustained speed opens the window: GPS noise and single spikes of a standing car (0.03-0.15 m/s, a
        # spike now and then) never hold a 1-s mean above onset_speed for motion_min_duration_s. The window then
        # reaches back / forward to where the speed crossed moving_speed around those runs.
        runs = _long_runs(spd[0], v_s > cfg.onset_speed, cfg.motion_min_duration_s)
        if runs:
            moving = v_s > cfg.moving_speed
            i0, i1 = runs[0][0], runs[-1][1] - 1
            while i0 > 0 and moving[i0 - 1]:
                i0 -= 1
            while i1 < moving.size - 1 and moving[i1 + 1]:
                i1 += 1
            return float(spd[0][i0]), float(spd[0][i1])
        notes.append("the vehicle never drove (speed never above %.2f m/s for %.1f s)"
                     % (cfg.onset_speed, cfg.motion_min_duration_s))
        return None
    if imu is not None:
        t, wz = imu
        runs = _long_runs(t, ~_imu_quiet(t, wz, cfg), cfg.motion_min_duration_s)
        if runs:
            notes.append("motion window from IMU activity (no usable speed)")
            return float(t[runs[0][0]]), float(t[runs[-1][1] - 1])
        notes.append("no driving detected in the IMU signal")
    return None


def _imu_bias(imu, spd, v_s, cfg: ComfortConfig, notes: List[str]) -> Tuple[float, str]:
    """Yaw-rate bias: median over standstills (speed), else over quiet IMU stretches, else 0."""
    t, wz = imu
    if spd is not None:
        v_at = sg.interp_at(t, spd[0], v_s)
        still = np.isfinite(v_at) & (v_at < cfg.standstill_speed)
        runs = _long_runs(t, still, cfg.bias_min_standstill_s)
        if runs:
            sel = np.concatenate([np.arange(s, e) for s, e in runs])
            return float(np.median(wz[sel])), "standstill"
    quiet = _imu_quiet(t, wz, cfg)
    runs = _long_runs(t, quiet, cfg.bias_min_standstill_s)
    if runs:
        sel = np.concatenate([np.arange(s, e) for s, e in runs])
        return float(np.median(wz[sel])), "imu_quiet"
    notes.append("no standstill to estimate the IMU bias: none subtracted")
    return 0.0, "none"


# --------------------------------------------------------------------------
# The analysis
# --------------------------------------------------------------------------

def _opt(x: float) -> Optional[float]:
    return float(x) if x is not None and math.isfinite(x) else None


def _wstats(t: np.ndarray, x: np.ndarray, w: Optional[np.ndarray] = None) -> Tuple[float, float]:
    """Time-weighted mean and std (weights ``w`` given, or from ``t``)."""
    w = sg.time_weights(t) if w is None else w
    if float(np.sum(w)) <= 0:
        w = np.ones_like(x)
    mean = float(np.sum(w * x) / np.sum(w))
    std = float(math.sqrt(max(0.0, float(np.sum(w * (x - mean) ** 2) / np.sum(w)))))
    return mean, std


class _Signals:
    """The processed signals shared by the run and the laps (times absolute, s)."""

    def __init__(self, imu, spd, cfg: ComfortConfig, direction_sign: Optional[int]) -> None:
        self.cfg = cfg
        self.sign = direction_sign
        self.spd = spd
        self.imu = imu
        self.stops = []  # type: List[Tuple[float, float]]
        if spd is not None:
            tv, v = spd
            self.v_s = sg.moving_average(tv, v, cfg.speed_smoothing_s)
            # standstills longer than max_stop_s: not driving (left out of the drive time and the metrics)
            self.stops = [(float(tv[a]), float(tv[b - 1]))
                          for a, b in _long_runs(tv, self.v_s < cfg.moving_speed, cfg.max_stop_s)]
            if tv.size >= 2:
                self.t_a, self.a_s = sg.forward_difference(tv, self.v_s)
                _, self.a_raw = sg.forward_difference(tv, v)
            else:
                self.t_a = self.a_s = self.a_raw = tv[:0]
        if imu is not None:
            ti, wz = imu
            self.wz_s = sg.moving_average(ti, wz, cfg.yaw_smoothing_s)
            if ti.size >= 2:
                self.t_d, self.d_wz = sg.forward_difference(ti, self.wz_s)
            else:
                self.t_d = self.d_wz = ti[:0]
            if spd is not None:
                self.v_at = sg.interp_at(ti, spd[0], self.v_s)
                self.a_lat = self.v_at * wz
                a_lat_s = self.v_at * self.wz_s
                fin = np.isfinite(a_lat_s)
                if np.count_nonzero(fin) >= 2:
                    self.t_j, self.j_lat = sg.forward_difference(ti[fin], a_lat_s[fin])
                else:
                    self.t_j = self.j_lat = ti[:0]

    def _driving(self, t: np.ndarray) -> np.ndarray:
        """True where ``t`` lies outside every long standstill."""
        keep = np.ones(t.shape, dtype=bool)
        for a, b in self.stops:
            keep &= ~((t >= a) & (t <= b))
        return keep

    def stopped_s(self, ta: float, tb: float) -> float:
        """Seconds of long standstill within [ta, tb]."""
        return float(sum(max(0.0, min(b, tb) - max(a, ta)) for a, b in self.stops))

    def segment(self, ta: float, tb: float, target: Optional[float]) -> SegmentMetrics:
        cfg = self.cfg
        out = {"duration_s": float(tb - ta) - self.stopped_s(ta, tb)}  # type: Dict[str, Any]
        if self.spd is not None:
            tv, v = self.spd
            mw = (tv >= ta) & (tv <= tb)
            # weights from the whole window, then the standstills dropped: a sample after a stop must not
            # carry the stop's duration
            w = sg.time_weights(tv[mw])
            keep = self._driving(tv[mw])
            tk, vk, w = tv[mw][keep], v[mw][keep], w[keep]
            if tk.size >= 2:
                mean, std = _wstats(tk, vk, w)
                out["speed_mean"], out["speed_std"] = mean, std
                out["speed_cv"] = std / mean if mean > 0 else None
                out["distance_m"] = sg.integrate_window(tv, v, ta, tb)
                if target is not None:
                    on = np.abs(vk - target) <= cfg.target_tolerance_frac * target
                    out["within_target_frac"] = float(np.sum(w[on]) / np.sum(w)) if np.sum(w) > 0 else None
            ma = (self.t_a >= ta) & (self.t_a < tb) & self._driving(self.t_a)
            if np.any(ma):
                a = np.abs(self.a_s[ma])
                out["accel_rms"] = sg.rms(a)
                out["accel_p95"] = float(np.percentile(a, 95))
                out["accel_raw_rms"] = sg.rms(self.a_raw[ma])
        if self.imu is not None:
            ti, wz = self.imu
            mw = (ti >= ta) & (ti <= tb)
            m = mw & self._driving(ti)
            if np.count_nonzero(m) >= 2:
                out["yaw_rate_std"] = _wstats(ti[m], wz[m], sg.time_weights(ti[mw])[m[mw]])[1]
                md = (self.t_d >= ta) & (self.t_d < tb) & self._driving(self.t_d)
                out["yaw_rate_deriv_rms"] = sg.rms(self.d_wz[md]) if np.any(md) else None
                if self.sign is not None:
                    y = self.sign * self.wz_s[m]
                    turns = sg.find_excursions(ti[m], y, cfg.turn_threshold, merge_gap_s=cfg.turn_merge_gap_s)
                    counter = sg.find_excursions(ti[m], -y, cfg.counter_steer_threshold,
                                                 min_duration_s=cfg.counter_steer_min_duration_s)
                    out["turn_peaks"] = len(turns)
                    out["turn_width_mean_s"] = float(np.mean([x.width_s for x in turns])) if turns else None
                    out["turn_peak_mean"] = float(np.mean([x.peak for x in turns])) if turns else None
                    out["counter_steer_peaks"] = len(counter)
                    out["counter_steer_max"] = float(max([x.peak for x in counter], default=0.0))
                if self.spd is not None:
                    a = np.abs(self.a_lat[m])
                    a = a[np.isfinite(a)]
                    if a.size:
                        out["lat_accel_rms"] = sg.rms(a)
                        out["lat_accel_p95"] = float(np.percentile(a, 95))
                        out["lat_accel_max"] = float(np.max(a))
                    mj = (self.t_j >= ta) & (self.t_j < tb) & self._driving(self.t_j)
                    out["lat_jerk_rms"] = sg.rms(self.j_lat[mj]) if np.any(mj) else None
        for k, val in list(out.items()):
            if isinstance(val, float):
                out[k] = _opt(val)
        return SegmentMetrics(**out)


def _lap_bounds(t: np.ndarray, wz: np.ndarray, sign: int, t0: float) -> Tuple[np.ndarray, float]:
    """Times at which the sign-adjusted net yaw since ``t0`` reaches 2 pi k (k = 0, 1, ...), and the net yaw."""
    m = t >= t0
    tt, yy = t[m], sign * sg.cumulative_trapezoid(t[m], wz[m])
    if tt.size < 2:
        return np.array([t0]), 0.0
    # Use the running maximum so that a counter-steer dip does not end a lap twice.
    ymax = np.maximum.accumulate(yy)
    n = int(math.floor(ymax[-1] / TWO_PI))
    bounds = [t0]
    for k in range(1, n + 1):
        i = int(np.searchsorted(ymax, k * TWO_PI, side="left"))
        if i <= 0:
            bounds.append(float(tt[0]))
            continue
        y0, y1 = ymax[i - 1], ymax[i]
        frac = (k * TWO_PI - y0) / (y1 - y0) if y1 > y0 else 0.0
        bounds.append(float(tt[i - 1] + frac * (tt[i] - tt[i - 1])))
    return np.array(bounds), float(sign * yy[-1])


def _analyze(name: str, source: str, imu, spd, cfg: ComfortConfig, target_speed: Optional[float],
             notes: List[str], q: Dict[str, Any], rec: Optional[Tuple[float, float]]) -> ComfortReport:
    if spd is not None:
        spd = sg.merge_duplicate_times(*spd)
        if spd[0].size < 2:
            notes.append("fewer than 2 speed samples: no speed metrics")
            spd = None
            q["speed_source"] = "none"
        else:
            q["speed_gaps"] = sg.count_gaps(spd[0], cfg.gap_factor)
    if imu is not None:
        imu = sg.merge_duplicate_times(*imu)
        imu = _select_imu_stream(imu[0], imu[1], spd, cfg, q, notes)
        q["imu_gaps"] = sg.count_gaps(imu[0], cfg.gap_factor)
    if imu is not None and imu[0].size < 2:
        notes.append("fewer than 2 IMU samples: no yaw metrics")
        imu = None
    if rec is None:
        times = [s[0] for s in (imu, spd) if s is not None]
        rec = (min(float(x[0]) for x in times), max(float(x[-1]) for x in times)) if times else None
    t0 = rec[0] if rec is not None else 0.0

    v_s = sg.moving_average(spd[0], spd[1], cfg.speed_smoothing_s) if spd is not None else None
    window = _motion_window(imu, spd, v_s, cfg, notes)

    laps = direction = None  # type: Any
    sign = None  # type: Optional[int]
    bounds = np.array([])
    if imu is not None:
        bias, bias_src = _imu_bias(imu, spd, v_s, cfg, notes)
        q["imu_bias"], q["imu_bias_source"] = bias, bias_src
        imu = (imu[0], imu[1] - bias)
        if window is not None:
            m = (imu[0] >= window[0]) & (imu[0] <= window[1])
            net = float(sg.cumulative_trapezoid(imu[0][m], imu[1][m])[-1]) if np.count_nonzero(m) >= 2 else 0.0
            laps = abs(net) / TWO_PI
            if net >= cfg.direction_min_yaw:
                direction, sign = DIRECTION_CCW, 1
            elif net <= -cfg.direction_min_yaw:
                direction, sign = DIRECTION_CW, -1
            else:
                notes.append("net yaw %.2f rad is too small to tell the driving direction" % net)
            if sign is not None:
                tw = imu[0][m]
                bounds, _ = _lap_bounds(tw, imu[1][m], sign, float(tw[0]))
        else:
            laps = 0.0

    target = target_speed
    if target is None and spd is not None and window is not None:
        m = (spd[0] >= window[0]) & (spd[0] <= window[1]) & (v_s > cfg.moving_speed)
        if np.any(m):
            target = float(np.median(spd[1][m]))

    proc = _Signals(imu, spd, cfg, sign)
    if window is not None:
        run = proc.segment(window[0], window[1], target)
        inside = [(a, b) for a, b in proc.stops if b > window[0] and a < window[1]]
        if inside:
            notes.append("%d standstill(s) longer than %.1f s inside the drive (%.1f s in all) left out of the "
                         "drive time and the metrics" % (len(inside), cfg.max_stop_s,
                                                         proc.stopped_s(window[0], window[1])))
    else:
        run = SegmentMetrics(duration_s=0.0)
    per_lap = tuple(LapMetrics(k + 1, float(bounds[k] - t0), float(bounds[k + 1] - t0),
                               proc.segment(float(bounds[k]), float(bounds[k + 1]), target))
                    for k in range(max(0, bounds.size - 1)))
    if imu is None:
        notes.append("no IMU: laps, direction and yaw metrics are unavailable")

    empty = np.zeros(0)
    series = ComfortSeries(
        t_v=spd[0] - t0 if spd is not None else empty, v=spd[1] if spd is not None else empty,
        v_smooth=v_s if v_s is not None else empty,
        t_a=proc.t_a - t0 if spd is not None else empty, a_raw=proc.a_raw if spd is not None else empty,
        t_imu=imu[0] - t0 if imu is not None else empty, wz=imu[1] if imu is not None else empty,
        wz_smooth=proc.wz_s if imu is not None else empty, lap_bounds=bounds - t0)
    q["notes"] = tuple(notes)
    return ComfortReport(
        name=name, source=source, laps=_opt(laps) if laps is not None else None, direction=direction,
        lane=LANE_OF_DIRECTION.get(direction) if direction else None,
        duration_s=run.duration_s if window is not None else None,
        recording_s=float(rec[1] - rec[0]) if rec is not None else None,
        motion_start_s=float(window[0] - t0) if window is not None else None,
        motion_end_s=float(window[1] - t0) if window is not None else None,
        target_speed=target, target_given=target_speed is not None, run=run, per_lap=per_lap,
        quality=DataQuality(**q), series=series)


# --------------------------------------------------------------------------
# Tables and plots
# --------------------------------------------------------------------------

_TABLE_COLUMNS = (  # (header, getter, format)
    ("run", lambda r: r.name, "%s"),
    ("dir", lambda r: r.direction, "%s"),
    ("laps", lambda r: r.laps, "%.2f"),
    ("drive s", lambda r: r.duration_s, "%.0f"),
    ("v mean m/s", lambda r: r.run.speed_mean, "%.2f"),
    ("v std", lambda r: r.run.speed_std, "%.3f"),
    ("v CV", lambda r: r.run.speed_cv, "%.3f"),
    ("on target", lambda r: r.run.within_target_frac, "%.2f"),
    ("a RMS m/s^2", lambda r: r.run.accel_rms, "%.3f"),
    ("a p95", lambda r: r.run.accel_p95, "%.3f"),
    ("yaw std rad/s", lambda r: r.run.yaw_rate_std, "%.3f"),
    ("d(yaw) RMS rad/s^2", lambda r: r.run.yaw_rate_deriv_rms, "%.3f"),
    ("counter-steer", lambda r: r.run.counter_steer_peaks, "%d"),
    ("turns/lap", lambda r: (r.run.turn_peaks / r.laps) if r.run.turn_peaks is not None and r.laps else None,
     "%.1f"),
    ("turn width s", lambda r: r.run.turn_width_mean_s, "%.1f"),
    ("a_lat RMS", lambda r: r.run.lat_accel_rms, "%.3f"),
    ("a_lat max", lambda r: r.run.lat_accel_max, "%.2f"),
    ("j_lat RMS m/s^3", lambda r: r.run.lat_jerk_rms, "%.3f"),
    ("quality", lambda r: _quality_short(r.quality), "%s"),
)


def _quality_short(q: DataQuality) -> str:
    parts = []
    if q.glitches_removed:
        parts.append("%d glitch" % q.glitches_removed)
    if q.holds_repaired:
        parts.append("%d holds" % q.holds_repaired)
    if q.imu_streams > 1:
        parts.append("2 IMU streams")
    if q.speed_source == "none":
        parts.append("no speed")
    if q.imu_source == "none":
        parts.append("no IMU")
    return ", ".join(parts) if parts else "clean"


def comfort_table_markdown(reports: Sequence[ComfortReport]) -> str:
    """A GitHub markdown table of the run-level comfort metrics (one row per report; ``-`` = unavailable)."""
    head = "| " + " | ".join(c[0] for c in _TABLE_COLUMNS) + " |"
    sep = "|" + "|".join("---" if i == 0 or c[0] in ("dir", "quality") else "---:"
                         for i, c in enumerate(_TABLE_COLUMNS)) + "|"
    rows = [head, sep]
    for r in reports:
        cells = []
        for _, get, fmt in _TABLE_COLUMNS:
            val = get(r)
            cells.append("-" if val is None else (fmt % val))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


def _plot_lap_window(report: ComfortReport, cfg: ComfortConfig) -> Tuple[float, float, str]:
    """The lap drawn in the per-bag plots: ``plot_lap`` if complete, else the last complete lap, else the
    first 50 s of the motion window (about one lap at the paper's speeds)."""
    if report.per_lap:
        lap = report.per_lap[min(cfg.plot_lap, len(report.per_lap)) - 1]
        return lap.start_s, lap.end_s, "lap %d" % lap.index
    if report.motion_start_s is not None and report.motion_end_s is not None:
        end = min(report.motion_end_s, report.motion_start_s + 50.0)
        return report.motion_start_s, end, "first %.0f s of driving" % (end - report.motion_start_s)
    s = report.series
    ends = [x for x in (s.t_v, s.t_imu) if x.size] if s is not None else []
    if ends:
        return 0.0, max(float(x[-1]) for x in ends), "whole recording"
    return 0.0, 1.0, "no data"


def _new_figure(rows: int, width: float = 9.0, height: float = 3.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * rows), dpi=100)
    FigureCanvasAgg(fig)  # Agg canvas bound to this figure: no pyplot, no global backend state
    return fig


def plot_report(report: ComfortReport, out_dir: str, config: Optional[ComfortConfig] = None) -> List[str]:
    """Per-run plots of one lap: speed + acceleration (like the paper's Fig. 11) and yaw rate (Fig. 12).

    Args:
        report: a report with :attr:`ComfortReport.series`.
        out_dir: folder for ``<name>_speed.png`` and ``<name>_yaw.png`` (created if needed).
        config: chooses the lap (``plot_lap``).

    Returns:
        The paths written (a plot whose signal is missing is not written).
    """
    cfg = config if config is not None else ComfortConfig()
    s = report.series
    if s is None:
        return []
    os.makedirs(out_dir, exist_ok=True)
    ta, tb, label = _plot_lap_window(report, cfg)
    written = []
    if s.t_v.size:
        fig = _new_figure(2)
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        m = (s.t_v >= ta) & (s.t_v <= tb)
        ax1.plot(s.t_v[m] - ta, s.v[m], lw=0.8, label="GPS speed (eq. 2)")
        ax1.plot(s.t_v[m] - ta, s.v_smooth[m], lw=1.5, label="smoothed %.1f s" % cfg.speed_smoothing_s)
        if report.target_speed:
            ax1.axhline(report.target_speed, color="k", ls="--", lw=0.8, label="target %.2f m/s" % report.target_speed)
        ax1.set_ylabel("speed (m/s)")
        ax1.legend(loc="lower right", fontsize=8)
        ax1.grid(alpha=0.3)
        ma = (s.t_a >= ta) & (s.t_a <= tb)
        ax2.plot(s.t_a[ma] - ta, s.a_raw[ma], lw=0.8, color="tab:red")
        ax2.set_ylabel("acceleration (m/s$^2$)")
        ax2.set_xlabel("time in %s (s)" % label)
        ax2.grid(alpha=0.3)
        fig.suptitle("%s: speed and acceleration, %s" % (report.name, label), fontsize=10)
        fig.tight_layout()
        path = os.path.join(out_dir, "%s_speed.png" % report.name)
        fig.savefig(path)
        written.append(path)
    if s.t_imu.size:
        fig = _new_figure(1, height=3.5)
        ax = fig.subplots(1, 1)
        m = (s.t_imu >= ta) & (s.t_imu <= tb)
        ax.plot(s.t_imu[m] - ta, s.wz[m], lw=0.5, alpha=0.6, label="IMU angular z (bias removed)")
        ax.plot(s.t_imu[m] - ta, s.wz_smooth[m], lw=1.5, label="smoothed %.1f s" % cfg.yaw_smoothing_s)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel("yaw rate (rad/s)")
        ax.set_xlabel("time in %s (s)" % label)
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_title("%s: yaw rate, %s (%s)" % (report.name, label, report.direction or "direction unknown"),
                     fontsize=10)
        fig.tight_layout()
        path = os.path.join(out_dir, "%s_yaw.png" % report.name)
        fig.savefig(path)
        written.append(path)
    return written


def _short_name(name: str) -> str:
    """Run name for a legend: the detector and the date-time, without the lane word the names often get wrong."""
    for junk in ("_northbound", "_eastbound", "lane_follow_"):
        name = name.replace(junk, "")
    return name


def plot_comparison(reports: Sequence[ComfortReport], path: str, config: Optional[ComfortConfig] = None) -> str:
    """One figure comparing runs: smoothed speed and yaw rate over each run's plotted lap (turns drawn
    upward whatever the direction), and a bar chart of speed CV and yaw-rate derivative RMS.  Runs that
    never drove are left out.

    Returns:
        ``path``.
    """
    cfg = config if config is not None else ComfortConfig()
    fig = _new_figure(3, width=11.0, height=3.4)
    ax_v, ax_w, ax_b = fig.subplots(3, 1)
    runs = [r for r in reports if r.series is not None and r.duration_s]
    colors = ["C%d" % (i % 10) for i in range(len(runs))]  # one colour per run in both line panels
    for r, color in zip(runs, colors):
        s = r.series
        ta, tb, _ = _plot_lap_window(r, cfg)
        label = "%s (%s)" % (_short_name(r.name), r.direction or "?")
        if s.t_v.size:
            m = (s.t_v >= ta) & (s.t_v <= tb)
            ax_v.plot(s.t_v[m] - ta, s.v_smooth[m], lw=1.0, color=color, label=label)
        if s.t_imu.size:
            m = (s.t_imu >= ta) & (s.t_imu <= tb)
            sign = -1.0 if r.direction == DIRECTION_CW else 1.0
            ax_w.plot(s.t_imu[m] - ta, sign * s.wz_smooth[m], lw=1.0, color=color, label=label)
    ax_v.set_ylabel("speed, smoothed (m/s)")
    ax_v.set_xlabel("time in lap (s)")
    ax_v.grid(alpha=0.3)
    if runs:
        ax_v.legend(fontsize=6, ncol=2, loc="lower right")
    ax_w.set_ylabel("yaw rate toward turns (rad/s)")
    ax_w.set_xlabel("time in lap (s); below 0 = counter-steer")
    ax_w.axhline(0.0, color="k", lw=0.6)
    ax_w.grid(alpha=0.3)
    x = np.arange(len(runs))
    cv = [r.run.speed_cv if r.run.speed_cv is not None else 0.0 for r in runs]
    dy = [r.run.yaw_rate_deriv_rms if r.run.yaw_rate_deriv_rms is not None else 0.0 for r in runs]
    ax_b.bar(x - 0.2, cv, 0.4, label="speed CV (whole run)")
    ax_b.bar(x + 0.2, dy, 0.4, label="yaw-rate derivative RMS (rad/s$^2$, whole run)")
    ax_b.set_xticks(x)
    ax_b.set_xticklabels([_short_name(r.name) for r in runs], rotation=15, ha="right", fontsize=7)
    ax_b.legend(fontsize=7)
    ax_b.grid(alpha=0.3, axis="y")
    fig.suptitle("Comfort comparison (one lap per run; lower bars = smoother)", fontsize=10)
    fig.tight_layout()
    d = os.path.dirname(path)
    if d:
        os.makedirs(d, exist_ok=True)
    fig.savefig(path)
    return path
