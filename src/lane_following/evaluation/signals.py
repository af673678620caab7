"""Pure signal helpers for the comfort metrics (paper section VIII, eq. 2).

Everything here works on 1-D numpy arrays of sample times (s, float64, non-decreasing) and values, and
knows nothing about bags or ROS.  The comfort analysis (:mod:`lane_following.evaluation.comfort`) chains
them: GPS fixes -> Haversine speed (eq. 2) -> glitch removal and sample-and-hold repair -> smoothing ->
forward differences (eq. 2) -> excursions (turn peaks, counter-steer peaks).

Every function raises :class:`SignalError` (a ``ValueError``) on malformed input rather than returning a
silently wrong result.
"""
from __future__ import annotations

import dataclasses
import math
from typing import List, Optional, Tuple  # noqa: F401 - Optional is used in type comments

import numpy as np

EARTH_RADIUS_M = 6371008.8  # m, IUGG mean Earth radius (the usual Haversine radius)


class SignalError(ValueError):
    """A malformed signal (wrong shape, NaN time, decreasing time, bad parameter)."""


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------

def as_series(t, x, name: str = "signal", allow_nan_values: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """Validate a time series and return it as two float64 arrays.

    Args:
        t: sample times, shape (N,), s, non-decreasing, finite.
        x: values, shape (N,).
        name: used in error messages.
        allow_nan_values: when False, NaN or inf in ``x`` raises.

    Returns:
        ``(t, x)`` as contiguous float64 arrays of shape (N,).

    Raises:
        SignalError: on a shape mismatch, non-finite or decreasing times, or non-finite values.
    """
    try:
        ta = np.asarray(t, dtype=np.float64)
        xa = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SignalError("%s: times and values must be numeric arrays (%s)" % (name, exc)) from None
    if ta.ndim != 1 or xa.ndim != 1:
        raise SignalError("%s: times and values must be 1-D, got shapes %s and %s" % (name, ta.shape, xa.shape))
    if ta.shape != xa.shape:
        raise SignalError("%s: %d times but %d values" % (name, ta.size, xa.size))
    if not np.all(np.isfinite(ta)):
        raise SignalError("%s: times contain NaN or inf" % name)
    if ta.size > 1 and np.any(np.diff(ta) < 0):
        raise SignalError("%s: times decrease (sort the samples by time first)" % name)
    if not allow_nan_values and not np.all(np.isfinite(xa)):
        raise SignalError("%s: values contain NaN or inf" % name)
    return np.ascontiguousarray(ta), np.ascontiguousarray(xa)


def merge_duplicate_times(t: np.ndarray, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Average samples that share one timestamp, so that every time step is positive.

    Bags stamped by receive time hold bursts of messages delivered in the same instant; a difference
    quotient over a zero time step would divide by zero.

    Args:
        t: (N,) float64 s, non-decreasing.
        x: (N,) float64.

    Returns:
        ``(t_unique, x_mean)``, (M,) float64 each, M <= N, strictly increasing times.
    """
    if t.size < 2 or np.all(np.diff(t) > 0):
        return t, x
    tu, inverse, counts = np.unique(t, return_inverse=True, return_counts=True)
    sums = np.zeros(tu.size, dtype=np.float64)
    np.add.at(sums, inverse, x)
    return tu, sums / counts


# --------------------------------------------------------------------------
# Paper eq. 2: Haversine speed and forward differences
# --------------------------------------------------------------------------

def haversine(lat1, lon1, lat2, lon2, radius: float = EARTH_RADIUS_M) -> np.ndarray:
    """Great-circle distance by the Haversine formula (paper section VIII).

    Args:
        lat1, lon1, lat2, lon2: latitudes and longitudes in degrees (scalars or broadcastable arrays).
        radius: sphere radius in m.

    Returns:
        Distance in m, float64, broadcast shape of the inputs (a 0-d array for scalars).

    Raises:
        SignalError: on non-finite coordinates or |lat| > 90 deg.
    """
    a = [np.asarray(v, dtype=np.float64) for v in (lat1, lon1, lat2, lon2)]
    if not all(np.all(np.isfinite(v)) for v in a):
        raise SignalError("haversine: coordinates contain NaN or inf")
    if np.any(np.abs(a[0]) > 90.0) or np.any(np.abs(a[2]) > 90.0):
        raise SignalError("haversine: latitude outside [-90, 90] deg")
    p1, l1, p2, l2 = [np.radians(v) for v in a]
    h = np.sin((p2 - p1) / 2.0) ** 2 + np.cos(p1) * np.cos(p2) * np.sin((l2 - l1) / 2.0) ** 2
    # Rounding can push h a hair above 1 for antipodal points; arcsin would then return NaN.
    return 2.0 * radius * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def speed_from_fixes(t, lat, lon) -> Tuple[np.ndarray, np.ndarray]:
    """Speed from consecutive GPS fixes, paper eq. 2: ``v_i = d_i / (t_i - t_{i-1})``.

    Args:
        t: fix times, (N,) s, strictly increasing.
        lat, lon: (N,) degrees.

    Returns:
        ``(t[1:], v)``: (N-1,) float64 times (s) and speeds (m/s), ``v_i`` stamped at ``t_i``.

    Raises:
        SignalError: on mismatched shapes, NaN, or a non-increasing time step.
    """
    t, lat = as_series(t, lat, "gps latitude")
    _, lon = as_series(t, lon, "gps longitude")
    if t.size < 2:
        return t[:0], t[:0]
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise SignalError("gps fixes: two fixes share a timestamp; eq. 2 needs t_i > t_{i-1}")
    d = haversine(lat[:-1], lon[:-1], lat[1:], lon[1:])
    return t[1:], d / dt


def forward_difference(t, x) -> Tuple[np.ndarray, np.ndarray]:
    """The paper's forward difference over measured time steps (eq. 2): ``a_i = (x_{i+1}-x_i)/(t_{i+1}-t_i)``.

    Args:
        t: (N,) s, strictly increasing (use :func:`merge_duplicate_times` first).
        x: (N,) values.

    Returns:
        ``(t[:-1], dx/dt)``: (N-1,) float64 each, ``a_i`` stamped at ``t_i``.

    Raises:
        SignalError: on a zero or negative time step.
    """
    t, x = as_series(t, x, "forward difference")
    if t.size < 2:
        return t[:0], x[:0]
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise SignalError("forward difference: time steps must be positive")
    return t[:-1], np.diff(x) / dt


# --------------------------------------------------------------------------
# Smoothing, integration, interpolation
# --------------------------------------------------------------------------

def moving_average(t, x, window_s: float) -> np.ndarray:
    """Centred boxcar average over a time window (robust to irregular sampling).

    Each output sample is the mean of the input samples with ``|t_j - t_i| <= window_s / 2``; near the
    ends the window shrinks to what exists.  ``window_s <= 0`` returns a copy.

    Args:
        t: (N,) s, non-decreasing.
        x: (N,) values.
        window_s: full window length, s.

    Returns:
        (N,) float64 smoothed values.
    """
    t, x = as_series(t, x, "moving average")
    if not math.isfinite(window_s):
        raise SignalError("moving average: window must be finite, got %r" % window_s)
    if window_s <= 0 or t.size < 2:
        return x.copy()
    # The 1 us slack keeps a window symmetric when t +- half lands on a sample up to rounding (bag times
    # near 1.7e9 s resolve ~0.2 us).
    half = window_s / 2.0 + 1e-6
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right")
    c = np.concatenate(([0.0], np.cumsum(x)))
    return (c[hi] - c[lo]) / (hi - lo)


def cumulative_trapezoid(t, x) -> np.ndarray:
    """Running integral of ``x`` over ``t`` by the trapezoid rule, starting at 0.

    Args:
        t: (N,) s, non-decreasing.
        x: (N,) values (e.g. yaw rate, rad/s).

    Returns:
        (N,) float64 integral (e.g. yaw, rad).
    """
    t, x = as_series(t, x, "integral")
    if t.size == 0:
        return x.copy()
    steps = np.diff(t) * (x[1:] + x[:-1]) / 2.0
    return np.concatenate(([0.0], np.cumsum(steps)))


def interp_at(t_query, t, x) -> np.ndarray:
    """Linear interpolation of ``x(t)`` at ``t_query`` by timestamps (never by row).

    Queries outside ``[t[0], t[-1]]`` get NaN rather than a held end value, so that a caller cannot
    mistake a missing speed for a constant one.

    Returns:
        float64 array shaped like ``t_query``.
    """
    tq = np.asarray(t_query, dtype=np.float64)
    if t.size == 0:
        return np.full(tq.shape, np.nan)
    out = np.interp(tq, t, x)
    out[(tq < t[0]) | (tq > t[-1])] = np.nan
    return out


def integrate_window(t: np.ndarray, x: np.ndarray, ta: float, tb: float) -> float:
    """Trapezoid integral of ``x(t)`` over exactly ``[ta, tb]`` (ends linearly interpolated), e.g. m from m/s.

    Args:
        t: (N,) s, non-decreasing. x: (N,). ta, tb: window, s; clipped to ``[t[0], t[-1]]``.
    """
    if t.size < 2 or tb <= ta:
        return 0.0
    ta, tb = max(ta, float(t[0])), min(tb, float(t[-1]))
    if tb <= ta:
        return 0.0
    inner = (t > ta) & (t < tb)
    tt = np.concatenate(([ta], t[inner], [tb]))
    xx = np.concatenate(([np.interp(ta, t, x)], x[inner], [np.interp(tb, t, x)]))
    return float(np.sum(np.diff(tt) * (xx[1:] + xx[:-1]) / 2.0))


def rms(x) -> float:
    """Root mean square of the finite entries (NaN when there are none)."""
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")


def time_weights(t: np.ndarray) -> np.ndarray:
    """Per-sample durations (s) for time-weighted statistics: half the gaps on either side.

    Args:
        t: (N,) s, non-decreasing.

    Returns:
        (N,) float64 weights summing to ``t[-1] - t[0]`` (all ones for N == 1).
    """
    if t.size < 2:
        return np.ones(t.size)
    d = np.diff(t)
    w = np.empty(t.size)
    w[0] = d[0] / 2.0
    w[-1] = d[-1] / 2.0
    w[1:-1] = (d[:-1] + d[1:]) / 2.0
    return w


def count_gaps(t: np.ndarray, factor: float) -> int:
    """Number of time steps longer than ``factor`` times the median step (dropped messages, pauses)."""
    if t.size < 3:
        return 0
    d = np.diff(t)
    med = float(np.median(d))
    if med <= 0:
        pos = d[d > 0]
        if pos.size == 0:
            return 0
        med = float(np.median(pos))
    return int(np.count_nonzero(d > factor * med))


# --------------------------------------------------------------------------
# Repairs of real GPS speed (paper data defects)
# --------------------------------------------------------------------------

def remove_glitches(t, v, max_abs: float) -> Tuple[np.ndarray, np.ndarray, int]:
    """Drop samples that are non-finite or whose magnitude exceeds ``max_abs``.

    A GPS fix at (0, 0) gives one speed sample of ~9.5e7 m/s (the distance to the real position over
    0.1 s); such a sample carries no information and is removed, leaving a gap in time that the forward
    differences of eq. 2 then span with the measured time step.

    Args:
        t: (N,) s. v: (N,) values. max_abs: largest plausible magnitude (same unit as ``v``).

    Returns:
        ``(t_kept, v_kept, n_removed)``.
    """
    t, v = as_series(t, v, "glitch removal", allow_nan_values=True)
    if not max_abs > 0:
        raise SignalError("glitch removal: max_abs must be > 0, got %r" % max_abs)
    keep = np.isfinite(v) & (np.abs(v) <= max_abs)
    return t[keep], v[keep], int(keep.size - np.count_nonzero(keep))


def repair_holds(v, moving_speed: float, ratio_min: float = 1.5, ratio_max: float = 2.6,
                 search: int = 3, context: int = 5) -> Tuple[np.ndarray, int, int]:
    """Repair GPS sample-and-hold artefacts in a speed series.

    When the GPS repeats a fix, the speed derived from it reads 0 for one step and about twice the true
    speed on a nearby step (the distance of two steps over one).  Each 0 sample inside motion is paired
    with a sample within ``search`` steps whose value is ``ratio_min``..``ratio_max`` times the local speed;
    both become their mean, which preserves the distance travelled exactly.  Adjacent pairs are matched
    first, then pairs two steps apart, and so on, so that in a burst of holds (0, 2v, 0, 2v, ...) every 0
    gets its own partner.  The local speed is the mean over ``context`` samples either side *including* the
    zeros: holds move distance between samples but do not change it, so the mean is unbiased by them.

    Args:
        v: (N,) speeds, m/s, finite.
        moving_speed: a 0 is a hold only where the local speed exceeds this, m/s (a 0 at standstill is real).
        ratio_min, ratio_max: accepted range of the partner's ratio to the local speed.
        search: how many steps either side to look for the partner.
        context: half-width (samples) of the local-speed mean.

    Returns:
        ``(v_repaired, n_repaired, n_unpaired)``: a new (N,) float64 array, the number of holds repaired,
        and the number of zeros inside motion that found no partner (left as they are).

    Raises:
        SignalError: on NaN/inf, a non-1-D array, or an invalid ratio range.
    """
    a = np.array(v, dtype=np.float64)
    if a.ndim != 1:
        raise SignalError("hold repair: speed must be 1-D")
    if not np.all(np.isfinite(a)):
        raise SignalError("hold repair: speed contains NaN or inf (remove glitches first)")
    if not 0 < ratio_min <= ratio_max:
        raise SignalError("hold repair: need 0 < ratio_min <= ratio_max")
    if search < 1 or context < 1:
        raise SignalError("hold repair: search and context must be >= 1 samples")
    n = a.size
    if n < 3:
        return a, 0, 0
    c = np.concatenate(([0.0], np.cumsum(a)))
    lo = np.clip(np.arange(n) - context, 0, n)
    hi = np.clip(np.arange(n) + context + 1, 0, n)
    local = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
    zeros = [int(k) for k in np.flatnonzero(a == 0.0) if local[k] > moving_speed]
    used = np.zeros(n, dtype=bool)
    orig = a.copy()
    repaired = 0
    for d in range(1, search + 1):
        for k in zeros:
            if used[k]:
                continue
            best, best_err = -1, float("inf")
            for j in (k - d, k + d):
                if j < 0 or j >= n or used[j] or orig[j] == 0.0:
                    continue
                ratio = orig[j] / local[k]
                if ratio_min <= ratio <= ratio_max and abs(ratio - 2.0) < best_err:
                    best, best_err = j, abs(ratio - 2.0)
            if best >= 0:
                a[k] = a[best] = (orig[k] + orig[best]) / 2.0
                used[k] = used[best] = True
                repaired += 1
    unpaired = sum(1 for k in zeros if not used[k])
    return a, repaired, unpaired


# --------------------------------------------------------------------------
# Excursions: turn peaks and counter-steer peaks
# --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Excursion:
    """One interval where a signal stays above a threshold.

    Attributes:
        t_start, t_end: first and last sample time above the threshold, s.
        t_peak: time of the maximum, s.
        peak: the maximum value.
        width_s: full width at half of ``peak`` around the maximum, s (the turn's width).
    """

    t_start: float
    t_end: float
    t_peak: float
    peak: float
    width_s: float

    @property
    def duration_s(self) -> float:
        return self.t_end - self.t_start


def find_excursions(t, x, threshold: float, min_duration_s: float = 0.0,
                    merge_gap_s: float = 0.0) -> List[Excursion]:
    """Intervals where ``x > threshold``, merged across short dips, kept when long enough.

    Args:
        t: (N,) s, non-decreasing. x: (N,) values (e.g. sign-adjusted, smoothed yaw rate, rad/s).
        threshold: level to exceed.
        min_duration_s: drop intervals shorter than this (s); "sustained".
        merge_gap_s: intervals separated by less than this (s) count as one.

    Returns:
        The excursions in time order.
    """
    t, x = as_series(t, x, "excursions")
    if t.size == 0:
        return []
    above = x > threshold
    if not np.any(above):
        return []
    edges = np.diff(np.concatenate(([0], above.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1  # inclusive
    runs = []  # type: List[List[int]]
    for s, e in zip(starts, ends):
        if runs and t[s] - t[runs[-1][1]] < merge_gap_s:
            runs[-1][1] = e
        else:
            runs.append([int(s), int(e)])
    out = []  # type: List[Excursion]
    for s, e in runs:
        if t[e] - t[s] < min_duration_s:
            continue
        seg = x[s:e + 1]
        p = s + int(np.argmax(seg))
        out.append(Excursion(float(t[s]), float(t[e]), float(t[p]), float(x[p]), _half_width(t, x, p)))
    return out


def _half_width(t: np.ndarray, x: np.ndarray, p: int) -> float:
    """Full width at half maximum around sample ``p`` (linear interpolation at the crossings)."""
    half = x[p] / 2.0
    i = p
    while i > 0 and x[i - 1] > half:
        i -= 1
    j = p
    while j < x.size - 1 and x[j + 1] > half:
        j += 1
    left = t[i]
    if i > 0 and x[i] != x[i - 1]:
        left = t[i - 1] + (half - x[i - 1]) * (t[i] - t[i - 1]) / (x[i] - x[i - 1])
    right = t[j]
    if j < x.size - 1 and x[j] != x[j + 1]:
        right = t[j] + (x[j] - half) * (t[j + 1] - t[j]) / (x[j] - x[j + 1])
    return float(right - left)


# --------------------------------------------------------------------------
# Interleaved publishers
# --------------------------------------------------------------------------

def rolling_median(x: np.ndarray, half: int) -> np.ndarray:
    """Median over ``x[i-half : i+half+1]`` (clipped at the ends); (N,) float64."""
    n = x.size
    if n == 0 or half <= 0:
        return np.array(x, dtype=np.float64)
    pad = np.ascontiguousarray(np.pad(np.asarray(x, dtype=np.float64), half, mode="edge"))
    # as_strided rather than sliding_window_view (numpy >= 1.20; Noetic's Ubuntu 20.04 ships 1.17).
    win = np.lib.stride_tricks.as_strided(pad, shape=(n, 2 * half + 1), strides=(pad.strides[0],) * 2,
                                          writeable=False)
    return np.median(win, axis=1)


LABEL_KEEP = -1  # one publisher, or two that agree within min_separation: keep the sample
LABEL_DROP = -2  # two publishers that cannot be told apart (one swinging around the other): drop


@dataclasses.dataclass(frozen=True)
class InterleaveSplit:
    """Result of :func:`split_interleaved`.

    Attributes:
        labels: (N,) int8: ``LABEL_KEEP`` where one publisher is present (or two that agree), ``LABEL_DROP``
            where two publishers cannot be told apart, else 0 or 1 for the two streams; 0 and 1 mean the
            same publisher within one segment, not across segments.
        segments: (start, end_exclusive) sample ranges with consistent 0/1 labels, in time order.
        regions: (start, end_exclusive) of each dual region, widened by the detection window: the
            single-publisher signal just outside a region is the reference a stream can be compared with.
        cores: the same regions as detected, before widening.
        n_streams: 1 or 2.
    """

    labels: np.ndarray
    segments: Tuple[Tuple[int, int], ...]
    regions: Tuple[Tuple[int, int], ...]
    cores: Tuple[Tuple[int, int], ...]
    n_streams: int


CHUNK_S = 0.5  # s, chunk over which the two stream levels are estimated


def split_interleaved(t, x, min_separation: float, min_region_s: float = 1.0,
                      window_s: float = 1.0) -> InterleaveSplit:
    """Detect and separate two publishers interleaved on one topic.

    Two IMU publishers on one topic (the real bags hold one at ~195 Hz) show up as two offset signals
    alternating, roughly, sample by sample.

    1. Detection: consecutive samples are taken in pairs and a two-state Viterbi pass decides, pair by
       pair, which sample continues which stream (smallest squared jumps).  Where the two resulting streams
       differ by more than ``min_separation`` (median over ``window_s`` of ``|A - B|``, B interpolated at
       A's times so that a slope does not count) for ``min_region_s`` or longer, the region holds two
       publishers (widened by ``window_s`` on each side, since the median blurs the edges); elsewhere the
       split is odd/even samples of one publisher and every sample is kept.
    2. Separation inside a region, per ``CHUNK_S`` chunk: two lines in time are fitted to the chunk's
       values (two-line k-means).  Lines closer than ``min_separation`` on average, one of them holding
       less than a quarter of the samples, or samples switching lines less often than one in four (one
       publisher, or two that agree; one publisher's peak split into its flanks): keep every sample.
       Lines apart and each followed closely (robust residual spread below a quarter of the separation):
       a clean chunk, each sample labelled by its line.  Otherwise (one publisher swinging
       around the other's level, which no split by value can undo): drop the chunk's samples.
    3. Identity: consecutive clean chunks form a segment; each chunk's lines start from the previous
       chunk's lines extrapolated, so 0 and 1 name the same publisher throughout the segment, also where
       one stream crosses the other.  Which of the two is the wanted one is for the caller to decide (it
       knows the vehicle's speed).

    Args:
        t: (N,) s, non-decreasing. x: (N,) values.
        min_separation: smallest stream difference treated as two publishers (value units), > 0.
        min_region_s: shortest dual region kept, s.
        window_s: median window for the difference, s.

    Returns:
        An :class:`InterleaveSplit`.
    """
    t, x = as_series(t, x, "interleave split")
    if not min_separation > 0:
        raise SignalError("interleave split: min_separation must be > 0")
    n = t.size
    none = InterleaveSplit(np.full(n, LABEL_KEEP, dtype=np.int8), (), (), (), 1)
    m = n // 2
    if m < 8:
        return none
    a_first = _viterbi_pairs(x[0:2 * m:2], x[1:2 * m:2])
    lab = np.zeros(n, dtype=np.int8)
    lab[0:2 * m:2] = np.where(a_first, 0, 1)
    lab[1:2 * m:2] = np.where(a_first, 1, 0)
    if n % 2:
        lab[-1] = lab[-3] if n >= 3 else 0
    ia, ib = np.flatnonzero(lab == 0), np.flatnonzero(lab == 1)
    if ia.size < 2 or ib.size < 2:
        return none
    diff_a = np.abs(x[ia] - np.interp(t[ia], t[ib], x[ib]))
    dt = float(np.median(np.diff(t[ia])))
    half = int(round(window_s / 2.0 / dt)) if dt > 0 else 1
    dual_a = rolling_median(diff_a, max(1, half)) > min_separation
    # Spread the per-A-sample decision to every sample by the nearest A sample in time.
    pos = np.clip(np.searchsorted(t[ia], t), 0, ia.size - 1)
    dual = dual_a[pos]
    edges = np.diff(np.concatenate(([0], dual.astype(np.int8), [0])))
    found = [(int(s), int(e)) for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))
             if t[e - 1] - t[s] >= min_region_s]
    if not found:
        return none
    merged = []  # type: List[List[int]]  # [start, end, core_start, core_end]
    for s, e in found:
        s2 = int(np.searchsorted(t, t[s] - window_s, side="left"))
        e2 = int(np.searchsorted(t, t[e - 1] + window_s, side="right"))
        if merged and s2 <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], e2)
            merged[-1][3] = e
        else:
            merged.append([s2, e2, s, e])
    out = np.full(n, LABEL_KEEP, dtype=np.int8)
    segments = []  # type: List[Tuple[int, int]]
    for s, e, _, _ in merged:
        seg_lab, segs = _separate_region(t[s:e], x[s:e], min_separation)
        out[s:e] = seg_lab
        segments.extend((s + a, s + b) for a, b in segs)
    regions = tuple((s, e) for s, e, _, _ in merged)
    cores = tuple((cs, ce) for _, _, cs, ce in merged)
    return InterleaveSplit(out, tuple(segments), regions, cores, 2)


def _two_levels(v: np.ndarray) -> Tuple[float, float]:
    """Medians (low, high) of the two clusters of the best 1-D two-means split of ``v`` (lowest SSE)."""
    a = np.sort(v)
    n = a.size
    if n < 2:
        return float(a[0]), float(a[0])
    c1 = np.cumsum(a)
    c2 = np.cumsum(a * a)
    k = np.arange(1, n)  # left cluster a[:k]
    left = c2[k - 1] - c1[k - 1] ** 2 / k
    right = (c2[-1] - c2[k - 1]) - (c1[-1] - c1[k - 1]) ** 2 / (n - k)
    best = int(k[np.argmin(left + right)])
    return float(np.median(a[:best])), float(np.median(a[best:]))


def _fit_line(tt: np.ndarray, x: np.ndarray) -> Tuple[float, float]:
    """Least-squares line ``x = a + b * tt`` (``tt`` centred on the chunk); (a, b)."""
    if x.size < 2 or float(np.ptp(tt)) <= 0:
        return float(np.mean(x)), 0.0
    b, a = np.polyfit(tt, x, 1)
    return float(a), float(b)


LINE_ITERATIONS = 6


def _separate_region(t: np.ndarray, x: np.ndarray,
                     min_separation: float) -> Tuple[np.ndarray, List[Tuple[int, int]]]:
    """Steps 2 and 3 of :func:`split_interleaved` for one region; segments are relative indices.

    Each chunk is explained by two lines in time (two-line k-means), started from the previous clean
    chunk's lines extrapolated (so label k keeps following line k, also where one stream crosses the
    other), or from a two-means split of the values at the start of a segment.
    """
    lab = np.full(t.size, LABEL_KEEP, dtype=np.int8)
    idx = np.floor((t - t[0]) / CHUNK_S).astype(np.int64)
    bounds = np.searchsorted(idx, np.arange(int(idx[-1]) + 2))
    segments = []  # type: List[Tuple[int, int]]
    prev = None  # type: Optional[Tuple[float, Tuple[float, float], Tuple[float, float]]]  # tc, line 0, line 1
    seg_start = -1
    for c in range(bounds.size - 1):
        a, b = int(bounds[c]), int(bounds[c + 1])
        kind = "keep"
        if b - a >= 8:
            xa = x[a:b]
            tc = float(np.mean(t[a:b]))
            tt = t[a:b] - tc
            if prev is not None:
                dtc = tc - prev[0]
                lines = [(prev[k][0] + prev[k][1] * dtc, prev[k][1]) for k in (1, 2)]
            else:
                lo, hi = _two_levels(xa)
                lines = [(lo, 0.0), (hi, 0.0)]
            first = np.ones(xa.size, dtype=bool)
            for _ in range(LINE_ITERATIONS):
                r0 = np.abs(xa - (lines[0][0] + lines[0][1] * tt))
                r1 = np.abs(xa - (lines[1][0] + lines[1][1] * tt))
                first = r0 <= r1
                if min(np.count_nonzero(first), np.count_nonzero(~first)) < 2:
                    break
                lines = [_fit_line(tt[first], xa[first]), _fit_line(tt[~first], xa[~first])]
            n0 = int(np.count_nonzero(first))
            sep = float(np.mean(np.abs((lines[0][0] - lines[1][0]) + (lines[0][1] - lines[1][1]) * tt)))
            # Two publishers interleave sample by sample; one publisher's curve split into two lines (the
            # two flanks of a peak) switches line once.
            switches = int(np.count_nonzero(first[1:] != first[:-1]))
            if (sep >= min_separation and min(n0, xa.size - n0) >= xa.size / 4.0
                    and switches >= xa.size / 4.0):
                # Both publishers present and apart; clean when each follows its line closely (a ramp is
                # fine), else one swings around the other and the samples cannot be attributed.
                res = np.where(first, xa - (lines[0][0] + lines[0][1] * tt), xa - (lines[1][0] + lines[1][1] * tt))
                spread = max(_mad(res[first]), _mad(res[~first]))
                kind = "clean" if spread < sep / 4.0 else "drop"
        if kind != "clean":
            if seg_start >= 0:
                segments.append((seg_start, a))
                seg_start = -1
            prev = None
            if kind == "drop":
                lab[a:b] = LABEL_DROP
            continue
        lab[a:b] = np.where(first, 0, 1)
        prev = (tc, lines[0], lines[1])
        if seg_start < 0:
            seg_start = a
    if seg_start >= 0:
        segments.append((seg_start, t.size))
    return lab, segments


def _mad(v: np.ndarray) -> float:
    """1.4826 * median absolute deviation (a robust std); 0 for an empty array."""
    return 1.4826 * float(np.median(np.abs(v - np.median(v)))) if v.size else 0.0


def _viterbi_pairs(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """For pairs ``(p_k, q_k)`` decide whether ``p_k`` belongs to stream A (True) or B (False).

    State 0: ``p -> A, q -> B``; state 1: swapped.  The cost of a path is the sum of squared jumps of both
    streams from pair to pair; a forward pass with back-pointers finds the cheapest path exactly.
    """
    m = p.size
    back = np.zeros((m, 2), dtype=np.int8)
    p, q = p.tolist(), q.tolist()  # Python floats: this loop is scalar work
    cost = [0.0, 0.0]
    for k in range(1, m):
        # Stream values of pair k-1 under each previous state, and of pair k under each new state.
        pa, pb = (p[k - 1], q[k - 1]), (q[k - 1], p[k - 1])
        na, nb = (p[k], q[k]), (q[k], p[k])
        new = [0.0, 0.0]
        for s in (0, 1):
            c0 = cost[0] + (na[s] - pa[0]) ** 2 + (nb[s] - pb[0]) ** 2
            c1 = cost[1] + (na[s] - pa[1]) ** 2 + (nb[s] - pb[1]) ** 2
            if c0 <= c1:
                new[s], back[k, s] = c0, 0
            else:
                new[s], back[k, s] = c1, 1
        cost = new
    states = np.zeros(m, dtype=np.int8)
    states[-1] = 0 if cost[0] <= cost[1] else 1
    for k in range(m - 1, 0, -1):
        states[k - 1] = back[k, states[k]]
    return states == 0
