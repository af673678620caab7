"""The metric lane model and the lane tracker (beyond the paper: what Duckietown's lane filter estimates).

A detector's lines (or, without lines, its centre) are back-projected onto the ground with the camera
geometry (:mod:`lane_following.geometry`) and fitted with the lane state, in the vehicle frame::

    d      lateral offset of the vehicle (rear-axle centre) from the lane centre (m), + = vehicle LEFT
    psi    heading error, vehicle yaw - lane tangent yaw (rad), + = vehicle pointing LEFT of the lane
    kappa  lane curvature at the foot point (1/m), + = the lane turns LEFT
    w      lane width (m)

(the signs of ``SimTruth``'s ``cte``, ``heading_error`` and ``curvature``).  The centre line is a circular
arc of curvature ``kappa`` through the foot point; a left line lies ``w / 2`` left of it, a right line
``w / 2`` right.  Each ground point of a line is a measurement "this point lies on that offset arc": its
signed lateral distance from the arc is 0 with a standard deviation growing with range.  The fit is an
iterated extended Kalman update (numeric Jacobian, 4 states), so one code path serves both:

* :func:`measure` -- one frame on its own, from a weak prior (width ``lane_width_m``, curvature 0); the
  status MEASURED.  Two lines at one distance (single-row K-Means) fix the look-ahead point well but not
  ``d`` and ``psi`` apart: the variances say so.
* :class:`LaneTracker` -- a Kalman filter over the same state, predicted between frames with the
  vehicle's travelled distance and yaw change (speed and yaw rate: odometry, the IMU or the command):
  ``d += ds sin(psi)``, ``psi += dyaw - kappa ds cos(psi) / (1 - kappa d)``.  Each line is gated on its
  mean lateral innovation (a line more than ``gate_sigma`` standard deviations off the prediction is
  rejected); confidence decays with the distance driven blind; after ``loss_distance_m`` without an
  accepted line the lane is LOST and the next measurement starts afresh.  ``max_rejected_frames``
  frames in a row whose every line was rejected also start afresh (the lane really moved).

ROS-free.  Times never appear: the motion comes in as distance and yaw change.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import Any, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from lane_following.geometry import CameraGeometry, CameraGeometryConfig
from lane_following.lane import LaneEstimate, LaneStatus
from lane_following.params import ConfigBase, ConfigError, cfg_field, unknown_key_message

_STATE = 4  # d, psi, kappa, w
_SAMPLES_PER_LINE = 6  # ground points taken along each line segment
# The points of one line share most of their error (one fit, one paint edge); they are weighted as if the
# line carried the information of this many independent points.
_EFFECTIVE_POINTS_PER_LINE = 2.0
_FD_EPS = np.array([1e-4, 1e-5, 1e-6, 1e-4])  # finite-difference steps of the Jacobian


class LaneModelStatus(enum.IntEnum):
    """Values equal the ``LaneModel`` message constants."""

    NONE = 0  # nothing measured, no tracker state
    MEASURED = 1  # this frame alone (no tracker)
    TRACKED = 2  # tracker updated with this frame's lines
    PREDICTED = 3  # tracker state carried over a frame without usable lines
    LOST = 4  # tracker: no accepted line for loss_distance_m


@dataclass(frozen=True)
class LaneModelConfig(ConfigBase):
    """Mirror of the ``lane_model`` and ``tracker`` groups of ``cfg/LaneModel.cfg`` (units there)."""

    CFG = "LaneModel"

    tracker: bool = cfg_field(False)
    lane_width_m: float = cfg_field(3.0, 0.5, 10.0)
    lane_width_sigma_m: float = cfg_field(0.5, 0.01, 5.0)
    curvature_sigma: float = cfg_field(0.15, 0.001, 2.0)
    max_range_m: float = cfg_field(14.0, 2.0, 100.0)
    point_sigma_m: float = cfg_field(0.05, 0.001, 2.0)
    point_sigma_per_m: float = cfg_field(0.02, 0.0, 1.0)
    gate_sigma: float = cfg_field(4.0, 1.0, 100.0)
    q_offset: float = cfg_field(0.0025, 0.0, 1.0)
    q_heading: float = cfg_field(0.0005, 0.0, 1.0)
    q_curvature: float = cfg_field(0.004, 0.0, 1.0)
    q_width: float = cfg_field(0.001, 0.0, 1.0)
    confidence_decay_m: float = cfg_field(3.0, 0.1, 100.0)
    loss_distance_m: float = cfg_field(6.0, 0.1, 100.0)
    max_rejected_frames: int = cfg_field(5, 1, 1000)


@dataclass(frozen=True)
class LaneModel:
    """One lane state estimate (see the module docstring for the signs).

    Attributes:
        status: how it was obtained.
        lateral_offset_m, heading_error_rad, curvature, lane_width_m: the state (NaN when NONE / LOST).
        *_var: their variances (m^2, rad^2, 1/m^2, m^2).
        confidence: in [0, 1]; 0 when NONE / LOST.
        lines_used, lines_rejected: this frame's lines accepted / rejected by the gate.
        blind_distance_m: distance driven since the last accepted line (0 when measured now).
    """

    status: LaneModelStatus
    lateral_offset_m: float = float("nan")
    heading_error_rad: float = float("nan")
    curvature: float = float("nan")
    lane_width_m: float = float("nan")
    lateral_offset_var: float = float("nan")
    heading_error_var: float = float("nan")
    curvature_var: float = float("nan")
    lane_width_var: float = float("nan")
    confidence: float = 0.0
    lines_used: int = 0
    lines_rejected: int = 0
    blind_distance_m: float = 0.0

    @property
    def valid(self) -> bool:
        """A usable state (MEASURED, TRACKED or PREDICTED with finite values)."""
        return self.status in (LaneModelStatus.MEASURED, LaneModelStatus.TRACKED, LaneModelStatus.PREDICTED) \
            and all(math.isfinite(v) for v in (self.lateral_offset_m, self.heading_error_rad, self.curvature))

    @staticmethod
    def from_state(status: LaneModelStatus, x: np.ndarray, P: np.ndarray, confidence: float, used: int = 0,
                   rejected: int = 0, blind: float = 0.0) -> "LaneModel":
        return LaneModel(status, float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(P[0, 0]),
                         float(P[1, 1]), float(P[2, 2]), float(P[3, 3]), float(min(max(confidence, 0.0), 1.0)),
                         int(used), int(rejected), float(blind))

    def state(self) -> np.ndarray:
        return np.array([self.lateral_offset_m, self.heading_error_rad, self.curvature, self.lane_width_m])


# --------------------------------------------------------------------------
# Geometry of the state
# --------------------------------------------------------------------------

def _arc_lateral(u: np.ndarray, v: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Signed lateral distance (+ = left) of lane-frame points ``(u, v)`` from the arc of curvature ``k``
    tangent to the u axis at the origin (exact, stable as ``k`` -> 0)."""
    f = 2.0 * v - k * (u * u + v * v)
    return f / (1.0 + np.sqrt(np.maximum(k * k * u * u + (1.0 - k * v) ** 2, 0.0)))


def lateral_residuals(x: np.ndarray, points: np.ndarray, sides: np.ndarray) -> np.ndarray:
    """Signed lateral distance (m, + = left) of vehicle-frame ground points from their line's arc.

    Args:
        x: ``(4,)`` or ``(M, 4)`` state(s) ``(d, psi, kappa, w)``.
        points: ``(N, 2)`` vehicle-frame ground points (m).
        sides: ``(N,)`` +1 left line, -1 right line, 0 the lane centre.

    Returns:
        ``(N,)`` or ``(M, N)`` float64.
    """
    X = np.atleast_2d(x)
    d, psi, k, w = (X[:, i:i + 1] for i in range(4))
    c, s = np.cos(psi), np.sin(psi)
    px, py = points[None, :, 0], points[None, :, 1]
    u = c * px - s * py
    v = d + s * px + c * py
    o = sides[None, :] * 0.5 * w
    denom = np.maximum(1.0 - k * o, 0.05)  # the offset arc of a line inside a very tight curve
    r = _arc_lateral(u, v - o, k / denom)
    return r[0] if np.ndim(x) == 1 else r


def centerline_points(model: LaneModel, s: Sequence[float], offset_m: float = 0.0) -> np.ndarray:
    """Centre-line points ``(N, 2)`` (vehicle frame, m) at arc lengths ``s`` (m) from the foot point; with
    ``offset_m``, the points that far left (+) or right (-) of them along the lane's normal (a line of the
    lane: ``+-w / 2``)."""
    s = np.asarray(s, dtype=np.float64)
    d, psi, k = model.lateral_offset_m, model.heading_error_rad, model.curvature
    if abs(k) < 1e-9:
        lu, lv = s, np.zeros_like(s)
    else:
        lu, lv = np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k
    if offset_m:
        lu, lv = lu - offset_m * np.sin(k * s), lv + offset_m * np.cos(k * s)
    # lane frame -> vehicle frame: p_v = Rot(-psi) (p_lane - (0, d))
    c, sn = math.cos(psi), math.sin(psi)
    lv = lv - d
    return np.column_stack([c * lu + sn * lv, -sn * lu + c * lv])


def line_guides(model: Optional[LaneModel], reach_m: float = 30.0,
                step_m: float = 0.5) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """The model's left and right lines as vehicle-frame ground points ``((N, 2), (N, 2))`` from the foot point
    to ``reach_m`` ahead: where a guided detector searches (:meth:`LaneModelEstimator.predict`); None when the
    model has no usable state."""
    if model is None or not model.valid or not math.isfinite(model.lane_width_m):
        return None
    s = np.arange(0.0, float(reach_m) + 1e-9, float(step_m))
    half = 0.5 * float(model.lane_width_m)
    return centerline_points(model, s, half), centerline_points(model, s, -half)


def guide_detector(detector: Any, prediction: Optional[LaneModel]) -> bool:
    """Hand a guided detector (one with ``set_guide``: ``birdseye_track``) the predicted lines for its next frame;
    returns whether it took a guide.  Other detectors are left alone."""
    set_guide = getattr(detector, "set_guide", None)
    if set_guide is None:
        return False
    lines = line_guides(prediction)
    set_guide(lines)
    return lines is not None


def lookahead_point(model: LaneModel, distance_m: float) -> Tuple[float, float]:
    """The centre-line point ahead at Euclidean distance ``distance_m`` from the rear axle (m, vehicle frame).

    Found by bisection on the arc length (the distance grows along the arc ahead of the foot point while the
    arc stays within half a turn).  Where the vehicle is farther than ``distance_m`` from the line, the
    nearest point ahead is returned.
    """
    L = float(distance_m)
    lo, hi = 0.0, max(2.0 * L + 2.0 * abs(model.lateral_offset_m), 1e-3)
    k = abs(model.curvature)
    if k > 1e-9:
        hi = min(hi, math.pi / k)  # half a circle: beyond it the distance shrinks again

    def dist(s: float) -> float:
        p = centerline_points(model, [s])[0]
        return math.hypot(p[0], p[1]) if p[0] > 0.0 else -math.hypot(p[0], p[1])

    if dist(hi) < L:
        p = centerline_points(model, [hi])[0]
        return float(p[0]), float(p[1])
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if dist(mid) < L:
            lo = mid
        else:
            hi = mid
    p = centerline_points(model, [0.5 * (lo + hi)])[0]
    return float(p[0]), float(p[1])


# --------------------------------------------------------------------------
# Measurements: detector output -> ground points
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class LineObservation:
    """One detector line on the ground: ``points (N, 2)`` (vehicle frame, m) and their sigmas (m)."""

    points: np.ndarray
    sigmas: np.ndarray


def observations(estimate: LaneEstimate, geometry: CameraGeometry, roi_origin: Tuple[float, float],
                 config: LaneModelConfig) -> Tuple[List[LineObservation], Optional[LineObservation]]:
    """Back-project a detector's lines (and its centre) onto the ground.

    Args:
        estimate: the detector's result, in the pixels of its input (the preprocessor's ROI).
        geometry: the camera (full-frame pixels).
        roi_origin: ``(x0, y0)`` of the ROI in the full frame (px).
        config: range and noise.

    Returns:
        the lines with at least two ground points within ``max_range_m``, and the centre as a
        one-point observation (None without a centre).
    """
    x0, y0 = roi_origin
    lines = []
    t = np.linspace(0.0, 1.0, _SAMPLES_PER_LINE)
    for seg in estimate.lines:
        x1, y1, x2, y2 = (float(v) for v in seg)
        uv = np.column_stack([x1 + t * (x2 - x1) + x0, y1 + t * (y2 - y1) + y0])
        g = geometry.image_to_ground(uv)
        ok = np.isfinite(g[:, 0]) & (g[:, 0] > 0.0) & (np.hypot(g[:, 0], g[:, 1]) <= config.max_range_m)
        if np.count_nonzero(ok) < 2:
            continue
        g = g[ok]
        sig = (config.point_sigma_m + config.point_sigma_per_m * np.hypot(g[:, 0], g[:, 1]))
        lines.append(LineObservation(g, sig * math.sqrt(len(g) / _EFFECTIVE_POINTS_PER_LINE)))
    centre = None
    if estimate.has_center:
        g = geometry.image_to_ground([[estimate.cx + x0, estimate.cy + y0]])
        if np.isfinite(g).all() and g[0, 0] > 0.0 and math.hypot(g[0, 0], g[0, 1]) <= config.max_range_m:
            # A detector's centre carries its line's error and its lane-width assumption: twice a point's.
            sig = 2.0 * (config.point_sigma_m + config.point_sigma_per_m * math.hypot(g[0, 0], g[0, 1]))
            centre = LineObservation(g, np.array([sig]))
    return lines, centre


def _assign_sides(x: np.ndarray, lines: Sequence[LineObservation]) -> List[int]:
    """+1 (left) / -1 (right) per line: the side of the predicted centre line that the line's nearest point
    lies on (far points of a right line in a left curve lie left of the vehicle's axis); of two lines on one
    side, the outer one keeps it only if they are more than half a lane apart."""
    means = []
    for ln in lines:
        i = int(np.argmin(np.hypot(ln.points[:, 0], ln.points[:, 1])))
        means.append(float(lateral_residuals(x, ln.points[i:i + 1], np.zeros(1))[0]))
    sides = [1 if m > 0.0 else -1 for m in means]
    if len(lines) == 2 and sides[0] == sides[1]:
        a, b = (0, 1) if means[0] > means[1] else (1, 0)
        if means[a] - means[b] > 0.5 * float(x[3]):
            sides[a], sides[b] = 1, -1
    return sides


def _iekf(x0: np.ndarray, P0: np.ndarray, points: np.ndarray, sides: np.ndarray, sigmas: np.ndarray,
          iterations: int) -> Tuple[np.ndarray, np.ndarray]:
    """Iterated EKF update with the measurement "each point's lateral residual is 0"."""
    R = np.diag(sigmas ** 2)
    x = x0.copy()
    H = np.zeros((len(points), _STATE))
    for _ in range(iterations):
        h = lateral_residuals(x, points, sides)
        X = x[None, :] + np.diag(_FD_EPS)
        H = (lateral_residuals(X, points, sides) - h[None, :]).T / _FD_EPS[None, :]
        S = H @ P0 @ H.T + R
        K = np.linalg.solve(S, H @ P0).T
        x = x0 + K @ (-h - H @ (x0 - x))
    S = H @ P0 @ H.T + R
    K = np.linalg.solve(S, H @ P0).T
    P = (np.eye(_STATE) - K @ H) @ P0
    P = 0.5 * (P + P.T)
    x[3] = max(x[3], 0.1)
    return x, P


def _prior(config: LaneModelConfig) -> Tuple[np.ndarray, np.ndarray]:
    x = np.array([0.0, 0.0, 0.0, config.lane_width_m])
    P = np.diag([2.0 ** 2, 0.5 ** 2, config.curvature_sigma ** 2, config.lane_width_sigma_m ** 2])
    return x, P


def _stack(lines: Sequence[LineObservation], sides: Sequence[int]) -> Tuple[np.ndarray, ...]:
    pts = np.concatenate([ln.points for ln in lines])
    sds = np.concatenate([np.full(len(ln.points), float(s)) for ln, s in zip(lines, sides)])
    sig = np.concatenate([ln.sigmas for ln in lines])
    return pts, sds, sig


def _fresh_fit(config: LaneModelConfig, lines: Sequence[LineObservation], centre: Optional[LineObservation],
               reference: Optional[np.ndarray] = None) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Fit from the prior; the sides are first assigned against ``reference`` (the tracked state when
    restarting after rejections, else the prior), then again from the fitted state until they settle."""
    x0, P0 = _prior(config)
    sides = _assign_sides(x0 if reference is None else reference, lines)
    fit = _fit(x0, P0, lines, sides, centre, iterations=4)
    for _ in range(2):
        if fit is None or not lines:
            break
        again = _assign_sides(fit[0], lines)
        if again == sides:
            break
        sides = again
        fit = _fit(x0, P0, lines, sides, centre, iterations=4)
    return fit


def _fit(x0: np.ndarray, P0: np.ndarray, lines: Sequence[LineObservation], sides: Sequence[int],
         centre: Optional[LineObservation], iterations: int) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    if lines:
        pts, sds, sig = _stack(lines, sides)
    elif centre is not None:
        pts, sds, sig = centre.points, np.zeros(1), centre.sigmas
    else:
        return None
    return _iekf(x0, P0, pts, sds, sig, iterations)


def measure(estimate: LaneEstimate, geometry: CameraGeometry, roi_origin: Tuple[float, float],
            config: Optional[LaneModelConfig] = None) -> LaneModel:
    """The lane model of one frame alone (status MEASURED, or NONE without usable lines or centre).

    The confidence is the detector's.
    """
    config = config if config is not None else LaneModelConfig()
    lines, centre = observations(estimate, geometry, roi_origin, config)
    fit = _fresh_fit(config, lines, centre)
    if fit is None:
        return LaneModel(LaneModelStatus.NONE)
    x, P = fit
    return LaneModel.from_state(LaneModelStatus.MEASURED, x, P, estimate.confidence, used=len(lines))


# --------------------------------------------------------------------------
# The tracker
# --------------------------------------------------------------------------

class LaneTracker:
    """Kalman filter over ``(d, psi, kappa, w)`` in the vehicle frame (see the module docstring).

    State kept between frames: the state and covariance, the distance since the last accepted line, the
    count of frames in a row whose every line was rejected, and the last measured confidence; cleared by
    :meth:`reset`.
    """

    def __init__(self, config: Optional[LaneModelConfig] = None) -> None:
        self.config = config if config is not None else LaneModelConfig()
        self.reset()

    def reset(self) -> None:
        self._x = None  # type: Optional[np.ndarray]
        self._P = None  # type: Optional[np.ndarray]
        self._blind_m = 0.0
        self._rejected_frames = 0
        self._confidence = 0.0
        self._lost = False

    @property
    def initialised(self) -> bool:
        return self._x is not None and not self._lost

    def predict(self, distance_m: float, yaw_change_rad: float) -> None:
        """Move the state by the vehicle's motion since the last call.

        Args:
            distance_m: distance travelled by the rear axle (m, >= 0; a negative value counts as 0).
            yaw_change_rad: change of the vehicle's yaw (rad, + = turned left).
        """
        ds = max(0.0, float(distance_m)) if math.isfinite(distance_m) else 0.0
        dyaw = float(yaw_change_rad) if math.isfinite(yaw_change_rad) else 0.0
        if self._x is None or self._lost:
            return
        cfg = self.config
        d, psi, k, w = self._x
        along = ds * math.cos(psi) / max(1.0 - k * d, 0.1)
        self._x = np.array([d + ds * math.sin(psi), psi + dyaw - k * along, k, w])
        F = np.eye(_STATE)
        F[0, 1] = ds * math.cos(psi)
        F[1, 2] = -along
        F[1, 1] = 1.0 + k * ds * math.sin(psi) / max(1.0 - k * d, 0.1)
        Q = np.diag([cfg.q_offset, cfg.q_heading, cfg.q_curvature, cfg.q_width]) * ds
        assert self._P is not None
        self._P = F @ self._P @ F.T + Q
        self._blind_m += ds
        if self._blind_m >= cfg.loss_distance_m:
            self._lost = True

    def update(self, estimate: Optional[LaneEstimate], geometry: CameraGeometry,
               roi_origin: Tuple[float, float]) -> LaneModel:
        """Fuse one frame (None or NO_LINES: a blind frame); returns the model after it."""
        cfg = self.config
        lines, centre = ([], None) if estimate is None else observations(estimate, geometry, roi_origin, cfg)
        conf_in = 0.0 if estimate is None else float(estimate.confidence)
        if self._x is None or self._lost or self._rejected_frames >= cfg.max_rejected_frames:
            reference = None if self._x is None or self._lost else self._x
            fit = _fresh_fit(cfg, lines, centre, reference)
            if fit is None:
                return self._blind_model(0)
            self._x, self._P = fit
            self._lost = False
            self._blind_m = 0.0
            self._rejected_frames = 0
            self._confidence = conf_in
            return LaneModel.from_state(LaneModelStatus.TRACKED, self._x, self._P, conf_in, used=len(lines))
        assert self._P is not None
        x0, P0 = self._x, self._P
        observed = list(lines) if lines else ([centre] if centre is not None else [])
        sides = _assign_sides(x0, lines) if lines else [0] * len(observed)
        kept, kept_sides, rejected = [], [], 0
        for ln, side in zip(observed, sides):
            sd = np.full(len(ln.points), float(side))
            r = lateral_residuals(x0, ln.points, sd)
            X = x0[None, :] + np.diag(_FD_EPS)
            H = (lateral_residuals(X, ln.points, sd) - r[None, :]).T / _FD_EPS[None, :]
            hm = H.mean(axis=0)
            var = float(hm @ P0 @ hm) + float(np.mean(ln.sigmas ** 2)) / len(ln.points) * _EFFECTIVE_POINTS_PER_LINE
            if abs(float(np.mean(r))) > cfg.gate_sigma * math.sqrt(max(var, 1e-12)):
                rejected += 1
                continue
            kept.append(ln)
            kept_sides.append(side)
        if not kept:
            if observed:
                self._rejected_frames += 1
            return self._blind_model(rejected)
        pts, sds, sig = _stack(kept, kept_sides)
        self._x, self._P = _iekf(x0, P0, pts, sds, sig, iterations=2)
        self._blind_m = 0.0
        self._rejected_frames = 0
        self._confidence = conf_in
        return LaneModel.from_state(LaneModelStatus.TRACKED, self._x, self._P, conf_in, used=len(kept),
                                    rejected=rejected)

    def prediction(self) -> Optional[LaneModel]:
        """The state as predicted now (PREDICTED; None before the first fit and once LOST): what the next
        frame should show."""
        if self._x is None or self._lost:
            return None
        return self._blind_model(0)

    def _blind_model(self, rejected: int) -> LaneModel:
        if self._x is None:
            return LaneModel(LaneModelStatus.NONE, lines_rejected=rejected)
        if self._lost:
            return LaneModel(LaneModelStatus.LOST, lines_rejected=rejected, blind_distance_m=self._blind_m)
        assert self._P is not None
        conf = self._confidence * math.exp(-self._blind_m / self.config.confidence_decay_m)
        return LaneModel.from_state(LaneModelStatus.PREDICTED, self._x, self._P, conf, rejected=rejected,
                                    blind=self._blind_m)


# --------------------------------------------------------------------------
# What the lane detector publishes
# --------------------------------------------------------------------------

class LaneModelEstimator:
    """Per frame: the lane model, and (tracker on) the lane centre the controller sees.

    Without the tracker, the model is :func:`measure`'s and the detector's estimate passes unchanged.
    With it, the model is the tracker's (a detector's own HELD estimate is not fused: it repeats old
    state), and the estimate becomes: the detector's own when the tracker accepted a line of it; HELD at
    the tracked centre line (projected onto the last look-ahead row) with the tracker's decaying confidence
    when the frame was blind or all its lines were rejected; NO_LINES once the tracker declared the lane
    LOST.  The controller's lane-lost logic (``min_confidence``,
    ``no_lines_timeout``) therefore follows the tracker.

    State kept between frames: the tracker and the last look-ahead row; :meth:`reset` clears both.
    """

    def __init__(self, config: Optional[LaneModelConfig] = None) -> None:
        self.config = config if config is not None else LaneModelConfig()
        self.tracker = LaneTracker(self.config)
        self._last_cy = None  # type: Optional[float]

    def configure(self, config: LaneModelConfig) -> None:
        if config.tracker != self.config.tracker:
            self.tracker.reset()
        self.config = config
        self.tracker.config = config

    def reset(self) -> None:
        self.tracker.reset()
        self._last_cy = None

    def predict(self, distance_m: float, yaw_change_rad: float) -> Optional[LaneModel]:
        """Move the tracker by the vehicle's motion since the previous frame BEFORE the detector runs, and return
        the prediction (None without the tracker, before its first fit or once LOST): a guided detector searches
        around its lines (:func:`line_guides`).  The frame's :meth:`process` must then get no motion (0, 0)."""
        if not self.config.tracker:
            return None
        self.tracker.predict(distance_m, yaw_change_rad)
        return self.tracker.prediction()

    def prepare(self, detector: Any, distance_m: float, yaw_change_rad: float) -> Tuple[float, float]:
        """Before the detector runs, once per frame: with the tracker, move it by the motion and hand a guided
        detector the prediction (:func:`guide_detector`); returns the motion left for :meth:`process`
        ((0, 0) then; the motion itself without the tracker).  The lane detector node and the trial share it."""
        if not self.config.tracker:
            return distance_m, yaw_change_rad
        guide_detector(detector, self.predict(distance_m, yaw_change_rad))
        return 0.0, 0.0

    def process(self, estimate: LaneEstimate, geometry: CameraGeometry, roi_origin: Tuple[float, float],
                distance_m: float = 0.0, yaw_change_rad: float = 0.0) -> Tuple[LaneModel, LaneEstimate]:
        """One frame.

        Args:
            estimate: the detector's result.
            geometry: the camera.
            roi_origin: the ROI's origin in the full frame (px).
            distance_m, yaw_change_rad: the vehicle's motion since the previous frame (tracker only; 0 when
                :meth:`predict` already applied it for this frame).

        Returns:
            ``(model, estimate for lane/center)``.
        """
        if estimate.has_center:
            self._last_cy = float(estimate.cy)
        if not self.config.tracker:
            return measure(estimate, geometry, roi_origin, self.config), estimate
        self.tracker.predict(distance_m, yaw_change_rad)
        # A detector's HELD estimate repeats earlier state (K-Means' last centroids): no new measurement.
        fresh = estimate.status in (LaneStatus.ONE_LINE, LaneStatus.TWO_LINES)
        model = self.tracker.update(estimate if fresh else None, geometry, roi_origin)
        if model.status == LaneModelStatus.TRACKED:
            return model, estimate
        if model.status != LaneModelStatus.PREDICTED:
            return model, replace(LaneEstimate.none(estimate.width, estimate.height),
                                  processing_ms=estimate.processing_ms)
        cx, cy = self._held_center(model, geometry, roi_origin, estimate)
        if cx is None:
            return model, replace(LaneEstimate.none(estimate.width, estimate.height),
                                  processing_ms=estimate.processing_ms)
        held = LaneEstimate(LaneStatus.HELD, cx, cy, estimate.width, estimate.height, (), model.confidence,
                            estimate.processing_ms)
        return model, held

    def _held_center(self, model: LaneModel, geometry: CameraGeometry, roi_origin: Tuple[float, float],
                     estimate: LaneEstimate) -> Tuple[Optional[float], float]:
        """The tracked centre line's column (ROI px) at the last look-ahead row."""
        x0, y0 = roi_origin
        cy = self._last_cy if self._last_cy is not None else 0.5 * estimate.height
        uv = geometry.ground_to_image(centerline_points(model, np.arange(0.0, 40.0, 0.25)))
        v = uv[:, 1] - y0
        ok = np.isfinite(v)
        u, v = uv[ok, 0] - x0, v[ok]
        # Along the line ahead the row decreases (farther = higher in the image); take the first crossing.
        idx = np.flatnonzero((v[:-1] >= cy) & (v[1:] < cy))
        if not len(idx):
            return None, cy
        i = int(idx[0])
        f = (v[i] - cy) / (v[i] - v[i + 1])
        cx = float(u[i] + f * (u[i + 1] - u[i]))
        if not abs(cx - 0.5 * estimate.width) <= estimate.width:  # beyond what the controller accepts
            return None, cy
        return cx, cy


def lane_model_configs(values: Optional[Mapping[str, Any]] = None) -> Tuple[CameraGeometryConfig, LaneModelConfig]:
    """Both dataclasses of ``cfg/LaneModel.cfg`` from one mapping (a preset's ``lane_detector.lane_model``).

    Raises:
        ConfigError: an unknown key (with a did-you-mean), a bad value or combination.
    """
    values = dict(values or {})
    known = CameraGeometryConfig.field_names() + LaneModelConfig.field_names()
    unknown = sorted(str(k) for k in values if k not in known)
    if unknown:
        raise ConfigError(unknown_key_message(unknown[0], known, "LaneModel"))
    return CameraGeometryConfig.from_mapping(values), LaneModelConfig.from_mapping(values)
