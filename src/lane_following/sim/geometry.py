"""Lane centreline geometry for the simulator's ground truth.

A :class:`Lane` is a driving-ordered centreline polyline in the world frame (metres, x right / y up in the
map image frame, yaw counter-clockwise from +x; see the simulator interface), resampled uniformly so that
projection, arc-length lookup and curvature are cheap and vectorised.  The simulator uses it for the ground
truth the paper's reliability metric needs (section VIII: a lap completed without leaving the lane): signed
cross-track error, heading error, progress along the lane, lap counting (:class:`LapCounter`).

Pure numpy; no ROS.
"""
from __future__ import annotations

import math
from typing import List, NamedTuple, Optional, Tuple, Union

import numpy as np

ArrayLike = Union[float, np.ndarray]

DEFAULT_SPACING = 0.1  # m, resampling step of the centreline
DEFAULT_SMOOTH = 1.0  # m, moving-average window of the curvature (digitised waypoints are noisy)
DEFAULT_WINDOW = 3.0  # m, half-width of the arc-length window searched around a hint
_CHUNK = 2_000_000  # elements of a (points x segments) distance matrix per block (memory bound)


class LaneError(ValueError):
    """An invalid lane definition or query (non-finite, too short, wrong direction...)."""


class Projection(NamedTuple):
    """The foot point of a query point on a lane centreline.

    Scalars for a scalar query, arrays of the query's shape otherwise.

    Attributes:
        s_m: arc length of the foot point from the first centreline point (m), in ``[0, length)`` on a
            closed lane; may be negative / beyond the length on an open lane (the end segments extend).
        cte_m: signed cross-track distance (m), positive when the point is LEFT of the centreline with
            respect to the driving direction.
        heading_rad: lane tangent yaw at the foot point (rad, counter-clockwise from +x, in ``(-pi, pi]``).
        curvature_1pm: smoothed signed curvature at the foot point (1/m, positive = turning left).
    """

    s_m: ArrayLike
    cte_m: ArrayLike
    heading_rad: ArrayLike
    curvature_1pm: ArrayLike


def wrap_angle(a: ArrayLike) -> ArrayLike:
    """Wrap angles to ``[-pi, pi)`` (rad); scalar in, scalar out."""
    out = (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi
    return float(out) if np.ndim(out) == 0 else out


def _as_points(centerline: np.ndarray) -> np.ndarray:
    try:
        pts = np.array(centerline, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LaneError("centerline must be an (N, 2) array of metres: %s" % exc) from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise LaneError("centerline must have shape (N, 2), got %s" % (pts.shape,))
    if not np.all(np.isfinite(pts)):
        raise LaneError("centerline contains NaN or infinite coordinates")
    return pts


def polygon_area(points: np.ndarray) -> float:
    """Signed area of a closed polygon (m^2, shoelace formula); positive when counter-clockwise.

    Args:
        points: ``(N, 2)`` float vertices in order (the closing edge is implied).
    """
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _catmull_rom(pts: np.ndarray, closed: bool, step: float) -> np.ndarray:
    """Densify a polyline with a centripetal Catmull-Rom spline (Barry-Goldman evaluation).

    Args:
        pts: ``(N, 2)`` float distinct consecutive points.
        closed: wrap the control points around (a loop) instead of mirroring the end points.
        step: approximate spacing of the output samples (m).

    Returns:
        ``(K, 2)`` float points on the spline through every input point, in order (no repeated end).
    """
    n = len(pts)
    if closed:
        ctrl = np.vstack([pts[-1:], pts, pts[:2]])
        nseg = n
    else:
        ctrl = np.vstack([2 * pts[0] - pts[1], pts, 2 * pts[-1] - pts[-2]])
        nseg = n - 1
    p = [ctrl[k:k + nseg] for k in range(4)]  # P0..P3 of each segment, (nseg, 2) each
    dt = [np.sqrt(np.hypot(*(p[k + 1] - p[k]).T)) for k in range(3)]  # centripetal: |dP|^0.5
    t1 = dt[0]
    t2 = t1 + dt[1]
    t3 = t2 + dt[2]
    seg_len = np.hypot(*(p[2] - p[1]).T)
    m = np.maximum(1, np.ceil(seg_len / step).astype(np.int64))
    idx = np.repeat(np.arange(nseg), m)
    u = (np.arange(len(idx)) - np.repeat(np.cumsum(m) - m, m)) / np.repeat(m, m)
    P0, P1, P2, P3 = (pk[idx] for pk in p)
    T1, T2, T3 = t1[idx, None], t2[idx, None], t3[idx, None]
    t = T1 + u[:, None] * (T2 - T1)
    a1 = ((T1 - t) * P0 + t * P1) / T1
    a2 = ((T2 - t) * P1 + (t - T1) * P2) / (T2 - T1)
    a3 = ((T3 - t) * P2 + (t - T2) * P3) / (T3 - T2)
    b1 = ((T2 - t) * a1 + t * a2) / T2
    b2 = ((T3 - t) * a2 + (t - T1) * a3) / (T3 - T1)
    c = ((T2 - t) * b1 + (t - T1) * b2) / (T2 - T1)
    return c if closed else np.vstack([c, pts[-1:]])


DIRECTIONS = ("ccw", "cw", "none")  # 'none': a loop that crosses itself (a figure-eight) has no turning sense


class Lane:
    """A lane's centreline, resampled uniformly, with projection and arc-length queries.

    Args:
        name: lane name (``'outer'``, ``'inner'``...).
        centerline: ``(N, 2)`` float centreline points (m, world frame) in driving order.  On a closed lane
            a repeated first point at the end is dropped; consecutive duplicates are removed.
        direction: ``'ccw'`` or ``'cw'``, the turning sense of a closed lane (checked against the points'
            signed area, so a lane given in the wrong order is caught); informational on an open lane;
            ``'none'`` for a loop without one turning sense (a figure-eight that crosses itself: not checked).
        width_m: lane width (m) between the boundary lines' centres.
        closed: whether the lane is a loop (lap counting needs one).
        spacing_m: resampling step (m).
        smooth_m: curvature smoothing window (m).
        interpolation: ``'catmull_rom'`` (default: a centripetal Catmull-Rom spline through the points, so
            coarse waypoints give a smooth heading and curvature; it does not overshoot or self-intersect)
            or ``'linear'`` (the polyline itself).

    Raises:
        LaneError: non-finite or too few points, zero length, bad direction or width.
    """

    def __init__(self, name: str, centerline: np.ndarray, direction: str, width_m: float = 3.0,
                 closed: bool = True, spacing_m: float = DEFAULT_SPACING,
                 smooth_m: float = DEFAULT_SMOOTH, interpolation: str = "catmull_rom") -> None:
        if direction not in DIRECTIONS:
            raise LaneError("lane %r: direction must be 'cw', 'ccw' or 'none', got %r" % (name, direction))
        try:
            width = float(width_m)
        except (TypeError, ValueError):
            width = math.nan
        if isinstance(width_m, bool) or not (math.isfinite(width) and width > 0):
            raise LaneError("lane %r: width_m must be a positive finite number, got %r" % (name, width_m))
        if not (math.isfinite(spacing_m) and spacing_m > 0) or not (math.isfinite(smooth_m) and smooth_m >= 0):
            raise LaneError("lane %r: spacing_m must be > 0 and smooth_m >= 0" % name)
        if interpolation not in ("catmull_rom", "linear"):
            raise LaneError("lane %r: interpolation must be 'catmull_rom' or 'linear', got %r"
                            % (name, interpolation))
        pts = _as_points(centerline)
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.any(np.abs(np.diff(pts, axis=0)) > 1e-9, axis=1)
        pts = pts[keep]
        if closed and len(pts) > 1 and np.all(np.abs(pts[-1] - pts[0]) <= 1e-9):
            pts = pts[:-1]
        if len(pts) < (3 if closed else 2):
            raise LaneError("lane %r: needs at least %d distinct points, got %d"
                            % (name, 3 if closed else 2, len(pts)))
        if closed and direction != "none":
            area = polygon_area(pts)
            if abs(area) < 1e-9:
                raise LaneError("lane %r: closed centreline encloses no area" % name)
            if (area > 0) != (direction == "ccw"):
                raise LaneError("lane %r: points run %s but direction=%r (points must be in driving order)"
                                % (name, "counter-clockwise" if area > 0 else "clockwise", direction))
        self.name = str(name)
        self.direction = direction
        self.width_m = width
        self.closed = bool(closed)
        dense = _catmull_rom(pts, self.closed, 0.25 * float(spacing_m)) if interpolation == "catmull_rom" else pts
        self._resample(dense, float(spacing_m))
        self._build_tangents(float(smooth_m))

    # ------------------------------------------------------------------ construction

    def _resample(self, pts: np.ndarray, spacing: float) -> None:
        if self.closed and np.all(np.abs(pts[-1] - pts[0]) <= 1e-9):
            pts = pts[:-1]
        ring = np.vstack([pts, pts[:1]]) if self.closed else pts
        seg = np.diff(ring, axis=0)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        length = float(cum[-1])
        if length <= 1e-6:
            raise LaneError("lane %r has zero length" % self.name)
        n = max(int(math.ceil(length / spacing)), 3 if self.closed else 1)
        s = np.arange(n + (0 if self.closed else 1)) * (length / n)
        self._pts = np.column_stack([np.interp(s, cum, ring[:, 0]), np.interp(s, cum, ring[:, 1])])
        self._length = length
        self._ds = length / n
        self._s = s  # arc length of each resampled point
        ring2 = np.vstack([self._pts, self._pts[:1]]) if self.closed else self._pts
        self._p0 = ring2[:-1]  # (S, 2) segment starts
        self._d = np.diff(ring2, axis=0)  # (S, 2) segment vectors
        self._len2 = np.maximum(np.einsum("ij,ij->i", self._d, self._d), 1e-18)
        self._nseg = len(self._p0)
        # Component arrays for the projection's hot loop (contiguous, no (.., 2) gathers).
        self._p0x, self._p0y = self._p0[:, 0].copy(), self._p0[:, 1].copy()
        self._dx, self._dy = self._d[:, 0].copy(), self._d[:, 1].copy()
        self._inv_len2 = 1.0 / self._len2

    def _build_tangents(self, smooth: float) -> None:
        seg_yaw = np.arctan2(self._d[:, 1], self._d[:, 0])
        u = self._d / np.sqrt(self._len2)[:, None]
        # A vertex tangent is the mean of the adjacent segment directions: exact for points on a circle.
        if self.closed:
            t = u + np.roll(u, 1, axis=0)
        else:
            t = np.vstack([u[:1], u[:-1] + u[1:], u[-1:]])
        self._yaw = np.arctan2(t[:, 1], t[:, 0])  # (M,) vertex tangent yaw
        # Turning angle per vertex over the spacing, then a moving average over `smooth` metres.
        if self.closed:
            turn = wrap_angle(seg_yaw - np.roll(seg_yaw, 1))
        else:
            turn = np.concatenate([[0.0], wrap_angle(np.diff(seg_yaw)), [0.0]])
        kappa = np.asarray(turn, dtype=float) / self._ds
        w = max(1, int(round(smooth / self._ds)))
        if w > 1:
            w = min(w, len(kappa))
            kernel = np.ones(w) / w
            pad_l, pad_r = w // 2, w - 1 - w // 2
            if self.closed:
                padded = np.concatenate([kappa[len(kappa) - pad_l:], kappa, kappa[:pad_r]])
            else:
                padded = np.concatenate([np.full(pad_l, kappa[0]), kappa, np.full(pad_r, kappa[-1])])
            kappa = np.convolve(padded, kernel, mode="valid")
        self._kappa = kappa  # (M,) smoothed signed curvature at the vertices (1/m)
        kmax = float(np.max(np.abs(kappa)))
        self._min_radius = math.inf if kmax < 1e-9 else 1.0 / kmax

    # ------------------------------------------------------------------ properties

    @property
    def length_m(self) -> float:
        """Centreline length (m); on a closed lane the lap length."""
        return self._length

    @property
    def points(self) -> np.ndarray:
        """``(M, 2)`` float64 resampled centreline points (m), driving order, a copy."""
        return self._pts.copy()

    @property
    def spacing_m(self) -> float:
        """Actual resampling step (m)."""
        return self._ds

    @property
    def min_radius_m(self) -> float:
        """Smallest turn radius of the smoothed curvature (m); ``inf`` for a straight lane."""
        return self._min_radius

    @property
    def half_width_m(self) -> float:
        return 0.5 * self.width_m

    def __repr__(self) -> str:
        return "Lane(%r, %s, %.2f m, width %.2f m, %s)" % (self.name, self.direction, self._length,
                                                            self.width_m, "closed" if self.closed else "open")

    # ------------------------------------------------------------------ arc-length lookups

    def wrap_s(self, s_m: ArrayLike) -> ArrayLike:
        """Arc length wrapped into ``[0, length)`` on a closed lane (unchanged on an open one)."""
        s = np.asarray(s_m, dtype=float)
        if self.closed:
            s = np.mod(s, self._length)
            s = np.where(s >= self._length, 0.0, s)
        return float(s) if s.ndim == 0 else s

    def delta_s(self, s_from: ArrayLike, s_to: ArrayLike) -> ArrayLike:
        """Signed progress from ``s_from`` to ``s_to`` (m); the shorter way round, in ``[-L/2, L/2)``,
        on a closed lane."""
        d = np.asarray(s_to, dtype=float) - np.asarray(s_from, dtype=float)
        if self.closed:
            d = (d + 0.5 * self._length) % self._length - 0.5 * self._length
        return float(d) if d.ndim == 0 else d

    def _locate(self, s_m: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        s = np.asarray(s_m, dtype=float)
        if not np.all(np.isfinite(s)):
            raise LaneError("lane %r: arc length must be finite, got %r" % (self.name, s_m))
        scalar = s.ndim == 0
        s = np.atleast_1d(s)
        if self.closed:
            s = np.mod(s, self._length)
        u = s / self._ds
        i = np.minimum(np.maximum(np.floor(u), 0), self._nseg - 1).astype(np.int64)
        t = u - i  # in [0, 1) inside, beyond on an open lane's ends (extrapolation)
        return s, i, t, scalar

    def _interp_vertex(self, values: np.ndarray, i: np.ndarray, t: np.ndarray, angle: bool = False) -> np.ndarray:
        # np.minimum/np.maximum rather than np.clip: the hot path sees tiny arrays, np.clip's overhead dominates.
        j = (i + 1) % len(values) if self.closed else np.minimum(i + 1, len(values) - 1)
        a, b = values[i], values[j]
        tt = np.minimum(np.maximum(t, 0.0), 1.0)
        if angle:
            two_pi = 2.0 * math.pi
            diff = (b - a + math.pi) % two_pi - math.pi
            return (a + tt * diff + math.pi) % two_pi - math.pi
        return a + tt * (b - a)

    def pose_at(self, s_m: ArrayLike) -> Tuple[ArrayLike, ArrayLike, ArrayLike]:
        """Centreline pose at arc length ``s_m``.

        Args:
            s_m: arc length (m), scalar or array; wrapped on a closed lane, extrapolated along the end
                segments on an open one.

        Returns:
            ``(x, y, yaw)`` in metres / rad (scalars for a scalar query).
        """
        s, i, t, scalar = self._locate(s_m)
        xy = self._p0[i] + t[:, None] * self._d[i]
        yaw = self._interp_vertex(self._yaw, i, t, angle=True)
        if scalar:
            return float(xy[0, 0]), float(xy[0, 1]), float(yaw[0])
        shape = np.shape(s_m)
        return xy[:, 0].reshape(shape), xy[:, 1].reshape(shape), yaw.reshape(shape)

    def heading_at(self, s_m: ArrayLike) -> ArrayLike:
        """Lane tangent yaw (rad) at arc length ``s_m``."""
        return self.pose_at(s_m)[2]

    def curvature_at(self, s_m: ArrayLike) -> ArrayLike:
        """Smoothed signed curvature (1/m, positive = left turn) at arc length ``s_m``."""
        s, i, t, scalar = self._locate(s_m)
        k = self._interp_vertex(self._kappa, i, t)
        return float(k[0]) if scalar else k.reshape(np.shape(s_m))

    def heading_error(self, yaw: ArrayLike, s_m: ArrayLike) -> ArrayLike:
        """Vehicle yaw minus lane tangent yaw at ``s_m``, wrapped to ``[-pi, pi)`` (rad; + = pointing left)."""
        return wrap_angle(np.asarray(yaw, dtype=float) - np.asarray(self.heading_at(s_m)))

    def offset_points(self, offset_m: float) -> np.ndarray:
        """The centreline shifted sideways (e.g. a boundary line at ``+-width/2``).

        Args:
            offset_m: lateral offset (m), positive to the left of the driving direction.

        Returns:
            ``(M, 2)`` float64 points (m), same order as :attr:`points`.
        """
        n = np.column_stack([-np.sin(self._yaw), np.cos(self._yaw)])
        return self._pts + float(offset_m) * n

    # ------------------------------------------------------------------ projection

    def project(self, x: ArrayLike, y: ArrayLike, hint_s: Optional[ArrayLike] = None,
                window_m: float = DEFAULT_WINDOW) -> Projection:
        """Project world points onto the centreline (nearest foot point).

        Args:
            x, y: point coordinates (m), scalars or arrays of one shape.
            hint_s: optional arc length(s) near the expected answer (a scalar or one per point, e.g. the
                previous step's ``s``).  With a hint only segments within ``window_m`` of it are searched
                (O(window)); if the best foot lies on the window's edge or farther than ``window_m / 2``
                from the point, the full lane is searched instead.
            window_m: half-width of the searched arc-length window (m).

        Returns:
            :class:`Projection` (scalars for scalar input, else arrays of the input's shape).

        Raises:
            LaneError: non-finite coordinates or hint, or mismatched shapes.
        """
        xa = np.asarray(x, dtype=float)
        ya = np.asarray(y, dtype=float)
        if xa.shape != ya.shape:
            raise LaneError("x and y must have the same shape, got %s and %s" % (xa.shape, ya.shape))
        scalar = xa.ndim == 0
        shape = xa.shape
        n = xa.size
        q = np.empty((n, 2))
        q[:, 0] = xa.ravel()
        q[:, 1] = ya.ravel()
        if not np.isfinite(q).all():
            raise LaneError("lane %r: cannot project a non-finite point" % self.name)
        seg = np.empty(n, dtype=np.int64)
        tt = np.empty(n)
        todo = np.ones(n, dtype=bool)
        if hint_s is not None:
            h = np.asarray(hint_s, dtype=float)
            h = np.full(n, float(h)) if h.ndim == 0 else np.broadcast_to(h, shape).ravel()
            if not np.isfinite(h).all():
                raise LaneError("lane %r: hint_s must be finite" % self.name)
            if not (math.isfinite(window_m) and window_m > 0):
                raise LaneError("window_m must be positive, got %r" % window_m)
            nw = max(2, int(math.ceil(window_m / self._ds)))
            if self.closed:  # unwrap around the first hint
                half = 0.5 * self._length
                h = h[0] + ((h - h[0] + half) % self._length - half)
            h_lo, h_hi = float(h.min()), float(h.max())
            if 2 * nw + 1 + (h_hi - h_lo) / self._ds < self._nseg:
                # One shared window covers every point's hint (e.g. a vehicle's axles and wheels).
                i_lo = int(math.floor(h_lo / self._ds)) - nw
                i_hi = int(math.floor(h_hi / self._ds)) + nw
                if not self.closed:
                    i_lo, i_hi = max(i_lo, 0), min(i_hi, self._nseg - 1)
                if self.closed and (i_lo < 0 or i_hi >= self._nseg):
                    idx = np.arange(i_lo, i_hi + 1) % self._nseg  # the window wraps round the start
                else:
                    idx = slice(i_lo, i_hi + 1)  # a view: no gathers in the hot path
                count = i_hi - i_lo + 1
                if count >= 2:
                    k, t, d2 = self._best_segment(q, idx)
                    best = idx[k] if isinstance(idx, np.ndarray) else i_lo + k
                    edge = (k == 0) | (k == count - 1)
                    if not self.closed:
                        edge &= (best != 0) & (best != self._nseg - 1)  # a lane end is a true edge
                    # A foot farther than half the window may be a local minimum only (a wrong hint).
                    ok = ~edge & (d2 <= (0.5 * window_m) ** 2)
                    seg[ok], tt[ok] = best[ok], t[ok]
                    todo = ~ok
        if np.any(todo):
            rows = np.flatnonzero(todo)
            step = max(1, _CHUNK // self._nseg)
            for a in range(0, len(rows), step):
                r = rows[a:a + step]
                k, t, _ = self._best_segment(q[r], slice(0, self._nseg))
                seg[r], tt[r] = k, t
        return self._result(q, seg, tt, scalar, shape)

    def _best_segment(self, q: np.ndarray, idx: Union[np.ndarray, slice]
                      ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest of the candidate segments ``idx`` (``(K,)`` indices or a slice) for each point ``q`` ``(n, 2)``.

        Returns:
            ``(k, t, dist2)``: index into ``idx`` ``(n,) int``, segment parameter ``(n,)`` and squared
            distance ``(n,)`` (m^2) of each point's nearest foot.
        """
        dx, dy = self._dx[idx], self._dy[idx]
        wx = q[:, 0:1] - self._p0x[idx]  # (n, K)
        wy = q[:, 1:2] - self._p0y[idx]
        t = (wx * dx + wy * dy) * self._inv_len2[idx]
        if self.closed:
            t = np.clip(t, 0.0, 1.0)
        else:
            # The end segments extend beyond the lane's ends so cte stays perpendicular there.
            ids = np.arange(self._nseg)[idx]
            lo = np.where(ids == 0, -np.inf, 0.0)
            hi = np.where(ids == self._nseg - 1, np.inf, 1.0)
            t = np.minimum(np.maximum(t, lo), hi)
        rx = wx - t * dx
        ry = wy - t * dy
        dist2 = rx * rx + ry * ry
        k = np.argmin(dist2, axis=1)
        rows = np.arange(len(q))
        return k, t[rows, k], dist2[rows, k]

    def _result(self, q: np.ndarray, seg: np.ndarray, t: np.ndarray, scalar: bool, shape: tuple) -> Projection:
        p0, d = self._p0[seg], self._d[seg]
        foot = p0 + t[:, None] * d
        r = q - foot
        cross = d[:, 0] * (q[:, 1] - p0[:, 1]) - d[:, 1] * (q[:, 0] - p0[:, 0])
        cte = np.copysign(np.hypot(r[:, 0], r[:, 1]), cross)
        s = self._s[seg] + t * self._ds
        if self.closed:
            s = np.mod(s, self._length)
        yaw = self._interp_vertex(self._yaw, seg, t, angle=True)
        kappa = self._interp_vertex(self._kappa, seg, t)
        if scalar:
            return Projection(float(s[0]), float(cte[0]), float(yaw[0]), float(kappa[0]))
        return Projection(s.reshape(shape), cte.reshape(shape), yaw.reshape(shape), kappa.reshape(shape))


class LapCounter:
    """Counts laps of a closed lane by the unwrapped progress past a start line.

    Progress accumulates the signed, wrapped change of ``s`` between updates (so it must be updated more
    often than half a lap).  A lap is counted each time the progress first reaches a new multiple of the
    lap length past the start line; driving backwards over the line and forwards again does not count
    twice.  When the vehicle starts off the line, the first crossing only starts the lap timer.

    Args:
        lane: a closed :class:`Lane`.
        line_s: arc length of the start/finish line (m).
        s0: the vehicle's arc length at ``t0`` (m).
        t0: start time (s).

    Raises:
        LaneError: on an open lane or non-finite inputs.
    """

    ON_LINE_TOL = 1e-6  # m: a start this close to the line counts as on it

    def __init__(self, lane: Lane, line_s: float, s0: float, t0: float = 0.0) -> None:
        if not lane.closed:
            raise LaneError("lap counting needs a closed lane, %r is open" % lane.name)
        if not all(math.isfinite(v) for v in (line_s, s0, t0)):
            raise LaneError("LapCounter needs finite line_s, s0 and t0")
        self.lane = lane
        self.line_s = float(lane.wrap_s(line_s))
        L = lane.length_m
        p0 = float(np.mod(s0 - self.line_s, L))
        if p0 < self.ON_LINE_TOL or L - p0 < self.ON_LINE_TOL:
            p0 = 0.0
        self._progress = p0  # m past the line, unwrapped
        self._s = float(lane.wrap_s(s0))
        self._t = float(t0)
        self._next = 1  # next multiple of L to reach
        self._timing = p0 == 0.0
        self._t_lap_start = float(t0) if self._timing else math.nan
        self.lap_times: List[float] = []

    @property
    def laps(self) -> int:
        """Completed timed laps."""
        return len(self.lap_times)

    @property
    def progress_m(self) -> float:
        """Unwrapped distance along the lane past the start line (m)."""
        return self._progress

    @property
    def lap_fraction(self) -> float:
        """Fraction of the current lap done, in [0, 1)."""
        return float(np.mod(self._progress, self.lane.length_m) / self.lane.length_m)

    def update(self, s_m: float, t_s: float) -> bool:
        """Feed the vehicle's arc length at time ``t_s``; returns True when a lap was completed."""
        if not (math.isfinite(s_m) and math.isfinite(t_s)):
            raise LaneError("LapCounter.update needs finite s and t")
        ds = float(self.lane.delta_s(self._s, s_m))
        p_prev, t_prev = self._progress, self._t
        self._progress += ds
        self._s = float(self.lane.wrap_s(s_m))
        self._t = float(t_s)
        done = False
        L = self.lane.length_m
        while self._progress >= self._next * L:
            # Interpolate the crossing instant within the update for sub-step lap times.
            target = self._next * L
            frac = (target - p_prev) / ds if ds > 0 else 1.0
            t_cross = t_prev + min(max(frac, 0.0), 1.0) * (t_s - t_prev)
            if self._timing:
                self.lap_times.append(t_cross - self._t_lap_start)
                done = True
            self._timing = True
            self._t_lap_start = t_cross
            self._next += 1
        return done


def stadium_centerline(straight_m: float = 20.0, radius_m: float = 8.0, direction: str = "ccw",
                       spacing_m: float = DEFAULT_SPACING, center: Tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Points of a stadium (two straights joined by half circles), a simple closed test course.

    It starts at the middle of the bottom straight (``y = center_y - radius``); for ``'ccw'`` it runs
    towards +x first, for ``'cw'`` towards -x.

    Args:
        straight_m: length of each straight (m, >= 0).
        radius_m: radius of the half circles (m, > 0).
        direction: ``'ccw'`` or ``'cw'``.
        spacing_m: approximate point spacing (m, > 0).
        center: centre of the stadium (m).

    Returns:
        ``(N, 2)`` float64 points (m) in driving order, not closed (no repeated first point).

    Raises:
        LaneError: non-positive radius or spacing, negative straight, bad direction.
    """
    if direction not in ("cw", "ccw"):
        raise LaneError("direction must be 'cw' or 'ccw', got %r" % direction)
    if not (radius_m > 0 and straight_m >= 0 and spacing_m > 0) or not all(
            math.isfinite(v) for v in (radius_m, straight_m, spacing_m)):
        raise LaneError("stadium needs radius > 0, straight >= 0, spacing > 0")
    a, r = 0.5 * straight_m, radius_m
    total = 2 * straight_m + 2 * math.pi * r
    u = np.arange(int(math.ceil(total / spacing_m))) * (total / math.ceil(total / spacing_m))
    # Arc length from the bottom straight's middle, counter-clockwise.
    b1, b2, b3 = a, a + math.pi * r, a + math.pi * r + straight_m
    b4 = b3 + math.pi * r
    x = np.empty_like(u)
    y = np.empty_like(u)
    m = u < b1
    x[m], y[m] = u[m], -r
    m = (u >= b1) & (u < b2)
    ang = -math.pi / 2 + (u[m] - b1) / r
    x[m], y[m] = a + r * np.cos(ang), r * np.sin(ang)
    m = (u >= b2) & (u < b3)
    x[m], y[m] = a - (u[m] - b2), r
    m = (u >= b3) & (u < b4)
    ang = math.pi / 2 + (u[m] - b3) / r
    x[m], y[m] = -a + r * np.cos(ang), r * np.sin(ang)
    m = u >= b4
    x[m], y[m] = -a + (u[m] - b4), -r
    pts = np.column_stack([x + center[0], y + center[1]])
    if direction == "cw":
        pts = np.vstack([pts[:1], pts[:0:-1]])
    return pts
