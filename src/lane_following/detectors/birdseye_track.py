"""Bird's-eye tracking lane detector (beyond the paper, issue 12 item 5): built for a small CPU budget.

The other detectors search the perspective image, where a lane line's width, spacing and slope change with
the row; this one works in metres on the ground, where the lane is two near-parallel curves a lane width apart:

1. **Bird's-eye grid.**  The preprocessor's mask (its adaptive paint extraction, ``threshold_mode: adaptive``)
   is remapped onto a ``bev_height_px x bev_width_px`` grid of the flat ground in the vehicle frame (``x``
   forward from the ROI's nearest to its farthest ground row, ``y`` left within +-``lateral_half_m``), with
   ``cv2.remap`` and fixed-point maps computed from the camera geometry
   (:class:`lane_following.geometry.CameraGeometry`, ``cfg/LaneModel.cfg``'s ``camera_geometry``) once, and
   again only when the geometry, the input size or the grid's parameters change.  Cells at or above
   ``paint_level`` are paint points ``(x, y)`` in metres.
2. **Guided search.**  Each line is looked for within +-``window_half_m`` of its guide, so clutter beyond the
   windows costs nothing and cannot be chosen.  The guide is the lane tracker's prediction of the line for this
   frame where there is one (:meth:`BirdseyeTrackDetector.set_guide`, ``guide_from_tracker``: the tracked lane
   moved on by the vehicle's motion since the last frame, held through blind stretches until the tracker
   declares the lane lost), else the line's previous fit (of the last frame it was seen in, for up to
   ``hold_frames`` frames; a line inferred from the width prior is a guide too).
3. **Full search** when neither line is found near its guide (or there is none: the first frame, a lane
   lost): a column histogram of the near half of the grid, the best pair of peaks a lane width apart
   (+-``width_tolerance_m``) on either side of the vehicle, else the strongest peak alone; from each, sliding
   windows (``search_windows``, +-``search_half_m``) up the grid follow the line.
4. **Robust fit.**  ``y = c0 + c1 t + c2 t^2`` (``t = x`` minus the grid's middle distance, ``poly_order`` 1
   or 2) by iteratively re-weighted least squares with Huber weights (``huber_m``), a ridge on ``c2``
   (``curvature_ridge``: 2 m of ground fix a curvature poorly); a line needs ``min_points`` inliers within
   ``inlier_m`` covering ``min_coverage`` of the grid rows.
5. **Lane-width prior.**  Two lines whose distance at the near or the far end differs from the lane width by
   more than ``width_tolerance_m`` (or cross) are inconsistent: the one with fewer inliers is dropped.  One
   line seen: the other is inferred one lane width away (the running width: ``lane_width_m`` adapted by
   ``width_adapt`` on consistent two-line frames) and searched for next frame around that place.

Output (the contract of :mod:`lane_following.detectors.base`, in the input image's pixels): ``TWO_LINES``
with both measured lines as segments, ``ONE_LINE`` with the measured one (the inferred line is not sent: the
lane model applies its own width prior), ``NO_LINES``.  ``cx`` is the lane centre at row ``lookahead_frac``
of the input, projected back from the ground; the confidence is the status's (1.0 / 0.5) scaled by how much
of the grid the lines cover (down to half of it).

The camera: :meth:`BirdseyeTrackDetector.set_camera` (the lane detector node passes the lane model's geometry,
``camera_info`` included; the lock-step trial and the CLI the preset's ``lane_detector.lane_model``); without
it, the cfg defaults of ``cfg/LaneModel.cfg`` (the simulator's and the ACTor's camera).  The input is the
preprocessor's ROI of that camera's frame: bottom-aligned and horizontally centred unless ``set_camera`` is
given its origin.  The preprocessor's own perspective warp (``warp_enable``) must be off.

State kept between frames: each line's last fit (the search guide), the frames since it was seen, and the
running lane width; :meth:`reset` clears them.  The maps are a cache, not state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, List, Optional, Tuple

import cv2
import numpy as np

from lane_following.detectors import common
from lane_following.detectors.base import LaneDetector, LaneEstimate, LaneStatus, register
from lane_following.geometry import CameraGeometry, CameraGeometryConfig, GeometryError, roi_origin
from lane_following.params import ConfigBase, cfg_field

LEFT, RIGHT = 0, 1
_SIDES = (LEFT, RIGHT)
_SIGN = (1.0, -1.0)  # LEFT lies at +width/2, RIGHT at -width/2 from the lane centre (y is + left)
_MIN_DEPTH_M = 0.05  # shortest stretch of ground (m) the grid spans
_MAX_WIDTH_SHARE = 0.45  # windows and the width tolerance are clamped below this share of the lane width
_HIST_SMOOTH_M = 0.12  # histogram smoothing width (m): about one paint width
_HIST_FAR_WEIGHT = 0.5  # weight of the far half's cells in the full search's histogram (the near half: 1)
_SHORT_EXTENT = 0.4  # a line seen over less than this share of the grid's length is short (see _fit_line)
# Of two lines, one covering less than _PARALLEL_SHORT of the grid's length and one at least _PARALLEL_LONG: the
# first is taken as the second's parallel through its cells (see _parallel).
_PARALLEL_SHORT, _PARALLEL_LONG = 0.4, 0.4
_REFIT_OUTLIER_SHARE = 0.05  # a fit whose candidates hold more outliers than this share is refitted on its inliers
_SHORT_SLOPE_RIDGE = 0.05  # m^2 per point: the pull of a short line's direction toward its prior


@dataclass(frozen=True)
class BirdseyeTrackConfig(ConfigBase):
    """Mirrors ``cfg/BirdseyeTrack.cfg`` (units there)."""

    CFG = "BirdseyeTrack"

    bev_width_px: int = cfg_field(160, 16, 1024)
    bev_height_px: int = cfg_field(96, 8, 1024)
    lateral_half_m: float = cfg_field(2.6, 0.5, 20.0)
    max_range_m: float = cfg_field(20.0, 2.0, 200.0)
    paint_level: int = cfg_field(96, 1, 255)
    window_half_m: float = cfg_field(0.35, 0.02, 3.0)
    guide_from_tracker: bool = cfg_field(True)
    hold_frames: int = cfg_field(5, 0, 1000)
    search_windows: int = cfg_field(6, 1, 50)
    search_half_m: float = cfg_field(0.4, 0.02, 3.0)
    min_points: int = cfg_field(12, 2, 100000)
    min_coverage: float = cfg_field(0.12, 0.0, 1.0)
    poly_order: int = cfg_field(2, 1, 2)
    curvature_ridge: float = cfg_field(0.02, 0.0, 100.0)
    huber_m: float = cfg_field(0.04, 0.002, 1.0)
    irls_iterations: int = cfg_field(3, 1, 20)
    inlier_m: float = cfg_field(0.12, 0.01, 2.0)
    lane_width_m: float = cfg_field(3.0, 0.5, 10.0)
    width_tolerance_m: float = cfg_field(0.6, 0.05, 5.0)
    width_adapt: float = cfg_field(0.05, 0.0, 1.0)
    lookahead_frac: float = cfg_field(0.5, 0.0, 1.0)
    segments_per_line: int = cfg_field(4, 1, 8)
    border_fallback: bool = cfg_field(True)

    # Combinations: a tolerance or a window of half the lane width or more would let one window take both lines;
    # they are clamped where used (_MAX_WIDTH_SHARE of the lane width), so that every value the cfg allows runs.


@dataclass(frozen=True)
class LineFit:
    """One line on the ground: ``y = c[0] + c[1] t + c[2] t^2`` (m), ``t = x - x_ref``.

    Attributes:
        coeffs: ``(3,)`` float64.
        inliers: paint cells within ``inlier_m`` of the fit.
        coverage: share of the grid rows those cells reach.
        x_lo, x_hi: extent of the inliers along the road (m, vehicle frame).
        measured: seen in this frame (False: inferred from the other line and the width prior, or held).
    """

    coeffs: np.ndarray
    inliers: int = 0
    coverage: float = 0.0
    x_lo: float = float("nan")
    x_hi: float = float("nan")
    measured: bool = True
    short: bool = False
    points: Optional[Tuple[np.ndarray, np.ndarray]] = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class _Grid:
    """The cached bird's-eye grid for one (geometry, ROI, config)."""

    map1: np.ndarray
    map2: np.ndarray
    x_of_row: np.ndarray  # (bev_height,) m, row 0 = farthest
    y_of_col: np.ndarray  # (bev_width,) m, column 0 = leftmost
    x_ref: float
    x_near: float
    x_far: float
    homography: np.ndarray  # ground (x, y, 1) -> input-image pixel (homogeneous)
    near_rows: int  # the rows of the near half (the histogram's)
    border: Optional[np.ndarray]  # (bev_height, bev_width) bool: cells beside the input's left/right border
    empty: bool = False  # the ground the input sees lies beyond max_range_m: every frame is NO_LINES
    inverse: Optional[np.ndarray] = None  # input-image pixel (homogeneous) -> ground (x, y, 1)


def scaled_geometry(geometry: CameraGeometry, width: int, height: int) -> CameraGeometry:
    """``geometry`` for a frame of ``width x height`` px: the intrinsics scaled by the size ratio (the same
    camera saved at another resolution); unchanged when the size is the geometry's."""
    if (int(width), int(height)) == (geometry.width, geometry.height):
        return geometry
    sx, sy = float(width) / geometry.width, float(height) / geometry.height
    return replace(geometry, fx=geometry.fx * sx, fy=geometry.fy * sy, cx=geometry.cx * sx, cy=geometry.cy * sy,
                   width=int(width), height=int(height))


def _poly(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    return c[0] + t * (c[1] + t * c[2])


def _shifted(c: np.ndarray, dy: float) -> np.ndarray:
    """The curve ``dy`` (m, + = left) away from ``y = c(t)``, measured along its normal at ``t = 0``.

    The offset of a parabola is not a parabola; near ``t = 0`` (the grid's middle) it is, to second order:
    the lateral shift grows by ``sqrt(1 + c1^2)`` and the curvature of a curve offset toward its centre
    grows (``k' = k / (1 - k d)``)."""
    c = np.asarray(c, np.float64)
    n = math.sqrt(1.0 + c[1] * c[1])
    k = 2.0 * c[2] / n ** 3  # signed curvature at t = 0 (+ = bends left)
    denom = 1.0 - k * dy
    k2 = k / denom if abs(denom) > 0.2 else k
    out = c.copy()
    out[0] = c[0] + dy * n
    out[2] = 0.5 * k2 * n ** 3
    return out


def robust_fit(t: np.ndarray, y: np.ndarray, order: int, huber_m: float, iterations: int,
               ridge: float, slope_ridge: float = 0.0, slope_prior: float = 0.0,
               init: Optional[np.ndarray] = None) -> np.ndarray:
    """Huber IRLS fit of ``y = c0 + c1 t + c2 t^2`` (``c2 = 0`` for ``order`` 1).

    Args:
        t, y: ``(N,)`` float64 (m), N >= order + 1.
        ridge: weight of ``c2^2`` in the cost, per point (a prior of a straight line).
        slope_ridge, slope_prior: weight (per point) of ``(c1 - slope_prior)^2`` (a short piece of line fixes
            its direction poorly: it is pulled toward the guide's).
        init: ``(3,)`` coefficients to weight the first solve by (the guide); None = unweighted.
        iterations: weighted solves (at least 1; one more without ``init``).

    Returns:
        ``(3,)`` coefficients.
    """
    n = len(t)
    cols = order + 1
    A = np.empty((n, cols))
    A[:, 0] = 1.0
    A[:, 1] = t
    if cols == 3:
        A[:, 2] = t * t
    reg = np.zeros((cols, cols))
    reg[0, 0] = 1e-9
    reg[1, 1] = slope_ridge * n + 1e-9
    if cols == 3:
        reg[2, 2] = ridge * n + 1e-9
    prior = np.zeros(cols)
    prior[1] = slope_ridge * n * slope_prior
    if init is None:
        w = np.ones(n)
        solves = max(1, iterations) + 1
    else:
        w = _huber_weights(np.abs(y - _poly(init, t)), huber_m)
        solves = max(1, iterations)
    c = np.zeros(cols)
    for k in range(solves):
        Aw = A * w[:, None]
        c = np.linalg.solve(A.T @ Aw + reg, Aw.T @ y + prior)
        if k + 1 < solves:
            w = _huber_weights(np.abs(y - A @ c), huber_m)
    out = np.zeros(3)
    out[:cols] = c
    return out


def _huber_weights(r: np.ndarray, k: float) -> np.ndarray:
    return np.minimum(1.0, k / np.maximum(r, 1e-12))


def _drop_border_runs(paint: np.ndarray, border: np.ndarray) -> np.ndarray:
    """``paint`` without the runs (along grid rows) that reach a border cell: a line cut by the image's side
    border keeps only part of its width, which would pull its fit inward."""
    touch = paint & border
    if not touch.any():
        return paint
    starts = paint.copy()
    starts[:, 1:] &= ~paint[:, :-1]
    ids = np.cumsum(starts.ravel()).reshape(paint.shape)  # run ids (a run never spans two rows)
    bad = np.zeros(int(ids[-1, -1]) + 2, bool)
    bad[ids[touch]] = True
    return paint & ~bad[ids]


@register
class BirdseyeTrackDetector(LaneDetector):
    """Bird's-eye grid + guided window search + Huber polynomial per line + lane-width prior (module docstring).

    Input: the preprocessor's ``(H, W) uint8`` white mask (non-zero = paint) of the camera's ROI.
    Output: ``TWO_LINES`` / ``ONE_LINE`` (the other line inferred) / ``NO_LINES``.
    """

    name = "birdseye_track"
    Config = BirdseyeTrackConfig

    def __init__(self, config: Optional[BirdseyeTrackConfig] = None) -> None:
        self._geometry = CameraGeometryConfig().geometry()
        self._origin = None  # type: Optional[Tuple[float, float]]
        self._grid = None  # type: Optional[_Grid]
        self._grid_key = None  # type: Any
        super().__init__(config)

    # ------------------------------------------------------------------ state and camera

    def reset(self) -> None:
        self._guide = [None, None]  # type: List[Optional[LineFit]]
        self._tracker_guide = None  # type: Optional[Tuple[np.ndarray, np.ndarray]]
        self._missed = [0, 0]
        self._width = float(self.config.lane_width_m)
        self.last_search = "none"  # "guided" | "full" | "border" | "none": how the last frame's lines were found
        self.last_guide = "none"  # "tracker" | "own" | "none": what guided the last frame's search

    def configure(self, config: ConfigBase) -> None:
        old = self.config
        super().configure(config)
        if config.lane_width_m != old.lane_width_m:  # type: ignore[attr-defined]
            self._width = float(config.lane_width_m)  # type: ignore[attr-defined]

    def set_camera(self, geometry: CameraGeometry, origin: Optional[Tuple[float, float]] = None,
                   frame_size: Optional[Tuple[int, int]] = None) -> None:
        """The camera whose frame the input is cut from.

        Args:
            geometry: the camera (the lane model's, ``cfg/LaneModel.cfg``).
            origin: the ROI's origin in the frame (px; None = bottom-aligned and horizontally centred, as
                :func:`lane_following.geometry.roi_origin`).
            frame_size: ``(width, height)`` of the frame when it differs from the geometry's (the same camera
                at another resolution: the intrinsics are scaled, :func:`scaled_geometry`).

        The grid is recomputed at the next frame only if something changed.
        """
        if not isinstance(geometry, CameraGeometry):
            raise TypeError("set_camera expects a CameraGeometry, got %s" % type(geometry).__name__)
        if frame_size is not None:
            geometry = scaled_geometry(geometry, int(frame_size[0]), int(frame_size[1]))
        self._geometry = geometry
        self._origin = None if origin is None else (float(origin[0]), float(origin[1]))

    def set_guide(self, lines: Optional[Tuple[np.ndarray, np.ndarray]]) -> None:
        """The lane tracker's prediction of the left and right lines for the NEXT frame: vehicle-frame ground
        points ``((N, 2), (N, 2))`` (m, :func:`lane_following.lane_model.line_guides`), or None (no tracked
        lane: the previous fits guide).  Used once, by the next :meth:`detect`, when ``guide_from_tracker``.

        Raises:
            ValueError: not two ``(N, 2)`` arrays of finite numbers.
        """
        if lines is None:
            self._tracker_guide = None
            return
        try:
            left, right = (np.asarray(a, dtype=np.float64) for a in lines)
        except (TypeError, ValueError):
            raise ValueError("set_guide expects (left, right) point arrays or None") from None
        for a in (left, right):
            if a.ndim != 2 or a.shape[1] != 2 or not np.isfinite(a).all():
                raise ValueError("set_guide: each line must be an (N, 2) array of finite ground points (m), "
                                 "got shape %s" % (a.shape,))
        self._tracker_guide = (left, right)

    def _guides_from_tracker(self, grid: _Grid) -> Optional[List[Optional[LineFit]]]:
        """The tracker's lines as guides on this grid (a quadratic in ``t`` over the grid's range), or None."""
        lines, self._tracker_guide = self._tracker_guide, None
        if lines is None or not self.config.guide_from_tracker:  # type: ignore[attr-defined]
            return None
        out = []  # type: List[Optional[LineFit]]
        for pts in lines:
            inside = (pts[:, 0] >= grid.x_near - 1.0) & (pts[:, 0] <= grid.x_far + 1.0)
            # Only the first pass through the grid's range: a line along a tight curve comes back into it
            # farther along (the far side of the circle), which is not the stretch the grid sees.
            idx = np.flatnonzero(inside)
            if len(idx) < 3:
                return None  # the prediction does not reach the grid (e.g. a tight turn): no guide from it
            stop = np.flatnonzero(np.diff(idx) != 1)
            run = idx[:stop[0] + 1] if len(stop) else idx
            if len(run) < 3:
                return None
            c = np.polyfit(pts[run, 0] - grid.x_ref, pts[run, 1], 2)[::-1]
            out.append(LineFit(np.ascontiguousarray(c), 0, 0.0, grid.x_near, grid.x_far, False))
        return out

    def limits(self) -> Tuple[float, float, float]:
        """``window_half_m``, ``search_half_m`` and ``width_tolerance_m`` as used: each clamped below
        ``_MAX_WIDTH_SHARE`` of the lane width (a window of half a lane width would take both lines)."""
        cfg = self.config  # type: BirdseyeTrackConfig
        cap = _MAX_WIDTH_SHARE * min(cfg.lane_width_m, self._width)
        return min(cfg.window_half_m, cap), min(cfg.search_half_m, cap), min(cfg.width_tolerance_m, cap)

    @property
    def geometry(self) -> CameraGeometry:
        return self._geometry

    def grid_for(self, shape: Tuple[int, int]) -> _Grid:
        """The bird's-eye grid for an input of ``shape`` (cached; see the module docstring).

        Raises:
            ValueError: the input does not fit the camera frame, or its rows see no ground ahead.
        """
        cfg = self.config  # type: BirdseyeTrackConfig
        h, w = int(shape[0]), int(shape[1])
        key = (self._geometry, self._origin, h, w, cfg.bev_width_px, cfg.bev_height_px, cfg.lateral_half_m,
               cfg.max_range_m)
        if key != self._grid_key or self._grid is None:
            self._grid = self._make_grid(h, w)
            self._grid_key = key
        return self._grid

    def _make_grid(self, h: int, w: int) -> _Grid:
        cfg = self.config  # type: BirdseyeTrackConfig
        g = self._geometry
        if self._origin is None:
            if w > g.width or h > g.height:
                raise ValueError("birdseye_track: input %dx%d is larger than the camera frame %dx%d; give the "
                                 "detector the camera's geometry (set_camera, cfg/LaneModel.cfg camera_geometry)"
                                 % (w, h, g.width, g.height))
            x0, y0 = roi_origin((g.width, g.height), (w, h))
        else:
            x0, y0 = self._origin
        # Ground distance of the ROI's bottom and top rows (at the principal column).
        rows = np.array([[g.cx, y0 + h - 1.0], [g.cx, y0]])
        try:
            gnd = g.image_to_ground(rows)
        except GeometryError as exc:
            raise ValueError("birdseye_track: %s" % exc) from None
        if not np.isfinite(gnd[0, 0]):
            raise ValueError("birdseye_track: the input's bottom row (frame row %.0f) sees no ground: the camera "
                             "geometry (pitch %.1f deg) does not fit this image" % (y0 + h - 1.0,
                                                                                   math.degrees(g.pitch_rad)))
        x_near = float(gnd[0, 0])
        x_far = float(gnd[1, 0]) if np.isfinite(gnd[1, 0]) and gnd[1, 0] > x_near else float(cfg.max_range_m)
        x_far = min(x_far, float(cfg.max_range_m))
        if x_far <= x_near + _MIN_DEPTH_M:  # all the ground it sees lies beyond max_range_m: nothing to search
            x_far = x_near + _MIN_DEPTH_M
            empty = True
        else:
            empty = False
        bh, bw = cfg.bev_height_px, cfg.bev_width_px
        dr = (x_far - x_near) / bh
        dc = 2.0 * cfg.lateral_half_m / bw
        x_of_row = x_far - (np.arange(bh) + 0.5) * dr
        y_of_col = cfg.lateral_half_m - (np.arange(bw) + 0.5) * dc
        T = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        H = T @ g.image_from_ground_matrix()
        X, Y = np.meshgrid(x_of_row, y_of_col, indexing="ij")
        q = np.stack([X.ravel(), Y.ravel(), np.ones(X.size)]) if X.size else np.zeros((3, 0))
        p = H @ q
        ok = p[2] > 1e-9
        u = np.full(X.size, -10.0)
        v = np.full(X.size, -10.0)
        u[ok] = p[0, ok] / p[2, ok]
        v[ok] = p[1, ok] / p[2, ok]
        mx = u.reshape(bh, bw).astype(np.float32)
        my = v.reshape(bh, bw).astype(np.float32)
        # (an input too small to hold the grid, e.g. 2x2, is searched anyway: it gives no lines)
        map1, map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        near_rows = max(1, bh // 2)
        # Cells whose source is beyond the input's side borders (a pixel's margin: bilinear blending), and their
        # neighbours along the grid row: paint there is cut by the border.
        outside = (mx < 1.0) | (mx > w - 2.0)
        border = outside.copy()
        border[:, 1:] |= outside[:, :-1]
        border[:, :-1] |= outside[:, 1:]
        return _Grid(map1, map2, x_of_row, y_of_col, 0.5 * (x_near + x_far), x_near, x_far, H, near_rows,
                     border if border.any() else None, empty, np.linalg.inv(H))

    def birdseye(self, image: np.ndarray) -> np.ndarray:
        """The remapped mask ``(bev_height_px, bev_width_px) uint8`` (row 0 farthest, column 0 leftmost)."""
        grid = self.grid_for(image.shape)
        return cv2.remap(image, grid.map1, grid.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0)

    # ------------------------------------------------------------------ detection

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        cfg = self.config  # type: BirdseyeTrackConfig
        grid = self.grid_for(image.shape)
        bev = cv2.remap(image, grid.map1, grid.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=0)
        paint = bev >= cfg.paint_level
        if grid.empty:
            paint[...] = False
        all_paint = paint
        if grid.border is not None:
            paint = _drop_border_runs(paint, grid.border)
        ri, ci = np.nonzero(paint)
        px = grid.x_of_row[ri]
        py = grid.y_of_col[ci]
        pt = px - grid.x_ref
        windows = []  # type: List[Any]  # for the debug image

        found = [None, None]  # type: List[Optional[LineFit]]
        guides = self._guides_from_tracker(grid) or self._guide
        self.last_guide = "tracker" if guides is not self._guide else ("own" if any(guides) else "none")
        guided = any(guides[s] is not None for s in _SIDES)
        if guided:
            for s in _SIDES:
                guide = guides[s]
                if guide is None:
                    continue
                sel = np.abs(py - _poly(guide.coeffs, pt)) < self.limits()[0]
                windows.append(("band", guide.coeffs))
                found[s] = self._fit_line(pt[sel], py[sel], ri[sel], grid, float(guide.coeffs[1]), guide.coeffs)
        search = "guided" if guided and (found[LEFT] or found[RIGHT]) else "none"
        if found[LEFT] is None and found[RIGHT] is None:
            found = self._full_search(pt, py, ri, grid, windows)
            search = "full" if (found[LEFT] or found[RIGHT]) else "none"
        if found[LEFT] is None and found[RIGHT] is None and cfg.border_fallback and paint is not all_paint:
            # Nothing without the paint cut by the image's side border (a tight curve takes the only line there):
            # a line fitted to cut paint lies a little inward, which is better than no line at all.
            ri, ci = np.nonzero(all_paint)
            found = self._full_search(grid.x_of_row[ri] - grid.x_ref, grid.y_of_col[ci], ri, grid, windows)
            search = "border" if (found[LEFT] or found[RIGHT]) else "none"
        found = self._check_width(self._parallel(found, grid), grid)
        self.last_search = search
        est, lines = self._estimate(found, grid, image)
        dbg = self._draw(image, bev, grid, est, lines, windows) if debug else None
        return est, dbg

    def _fit_line(self, t: np.ndarray, y: np.ndarray, rows: np.ndarray, grid: _Grid,
                  slope_prior: float = 0.0, init: Optional[np.ndarray] = None) -> Optional[LineFit]:
        """Robust fit of one line's candidate cells, or None when they are too few or too short.

        A line seen over less than ``_SHORT_EXTENT`` of the grid's length (a dash, a line cut by glare) is
        fitted straight, its direction pulled toward ``slope_prior`` (the guide's, or straight ahead): a
        short piece extrapolated as a parabola, or with its own noisy direction, misplaces the lane centre."""
        cfg = self.config  # type: BirdseyeTrackConfig
        if len(t) < max(cfg.min_points, cfg.poly_order + 1):
            return None
        c = robust_fit(t, y, cfg.poly_order, cfg.huber_m, cfg.irls_iterations, cfg.curvature_ridge, init=init)
        inl = np.abs(y - _poly(c, t)) < cfg.inlier_m
        n = int(np.count_nonzero(inl))
        if n < cfg.min_points:
            return None
        hit = np.flatnonzero(np.bincount(rows[inl], minlength=len(grid.x_of_row)))
        coverage = len(hit) / float(len(grid.x_of_row))
        if coverage < cfg.min_coverage:
            return None
        x_lo = float(grid.x_of_row[hit[-1]])
        x_hi = float(grid.x_of_row[hit[0]])
        short = (x_hi - x_lo) < _SHORT_EXTENT * (grid.x_far - grid.x_near)
        # Refit on the inliers alone where outliers were many (their Huber pull is gone then), or a short line.
        if n < (1.0 - _REFIT_OUTLIER_SHARE) * len(t) or short:
            order = 1 if short else cfg.poly_order
            c = robust_fit(t[inl], y[inl], order, cfg.huber_m, cfg.irls_iterations, cfg.curvature_ridge,
                           _SHORT_SLOPE_RIDGE if short else 0.0, slope_prior)
        return LineFit(c, n, coverage, x_lo, x_hi, True, short, (t[inl], y[inl]))

    def _parallel(self, found: List[Optional[LineFit]], grid: _Grid) -> List[Optional[LineFit]]:
        """A short line beside a long one becomes the long one's parallel through the short one's cells (lane
        lines are parallel: the short piece fixes the width, not the direction or the bend)."""
        a, b = found
        if a is None or b is None:
            return found
        span = grid.x_far - grid.x_near
        ea, eb = (a.x_hi - a.x_lo) / span, (b.x_hi - b.x_lo) / span
        if not (min(ea, eb) < _PARALLEL_SHORT and max(ea, eb) >= _PARALLEL_LONG):
            return found
        short, long_ = (a, b) if ea < eb else (b, a)
        assert short.points is not None
        t, y = short.points
        tm = 0.5 * (short.x_lo + short.x_hi) - grid.x_ref
        slope = float(long_.coeffs[1] + 2.0 * long_.coeffs[2] * tm)
        dy = float(np.median(y - _poly(long_.coeffs, t)))  # lateral gap at the short piece (m)
        c = _shifted(long_.coeffs, dy / math.sqrt(1.0 + slope * slope))
        c[0] += float(np.median(y - _poly(c, t)))  # through the short piece exactly (the shift is 2nd order)
        out = list(found)
        out[0 if ea < eb else 1] = replace(short, coeffs=c)
        return out

    def _full_search(self, t: np.ndarray, y: np.ndarray, rows: np.ndarray, grid: _Grid,
                     windows: List[Any]) -> List[Optional[LineFit]]:
        """Histogram of the near half, the best peak pair (or peak), sliding windows from each."""
        cfg = self.config  # type: BirdseyeTrackConfig
        out = [None, None]  # type: List[Optional[LineFit]]
        bh, bw = len(grid.x_of_row), len(grid.y_of_col)
        # The whole grid, the near half counting double: a line may show only far away (glare, a dash gap).
        weight = np.where(rows >= bh - grid.near_rows, 1.0, _HIST_FAR_WEIGHT)
        dc = float(grid.y_of_col[0] - grid.y_of_col[1]) if bw > 1 else 1.0
        cols = np.clip(np.round((grid.y_of_col[0] - y) / dc).astype(np.int64), 0, bw - 1)
        hist = np.bincount(cols, weights=weight, minlength=bw)
        k = max(1, int(round(_HIST_SMOOTH_M / dc)))
        if k > 1:
            hist = np.convolve(hist, np.ones(k) / k, mode="same")
        floor = max(1.0, 0.25 * cfg.min_points / max(k, 1))
        peaks = [i for i in range(bw) if hist[i] >= floor and (i == 0 or hist[i] > hist[i - 1])
                 and (i == bw - 1 or hist[i] >= hist[i + 1])]
        if not peaks:
            return out
        ys = grid.y_of_col
        best = None  # type: Optional[Tuple[float, int, int]]
        for a in peaks:  # a: left candidate (larger y)
            for b in peaks:
                if ys[a] <= 0.0 or ys[b] >= 0.0:
                    continue
                if abs((ys[a] - ys[b]) - self._width) > self.limits()[2]:
                    continue
                score = hist[a] + hist[b]
                if best is None or score > best[0]:
                    best = (score, a, b)
        starts = []  # type: List[Tuple[int, float]]
        if best is not None:
            starts = [(LEFT, float(ys[best[1]])), (RIGHT, float(ys[best[2]]))]
        else:
            top = max(peaks, key=lambda i: (hist[i], -abs(ys[i])))
            starts = [(LEFT if ys[top] > 0.0 else RIGHT, float(ys[top]))]
        for side, y0 in starts:
            sel = self._slide(t, y, rows, grid, y0, windows)
            out[side] = self._fit_line(t[sel], y[sel], rows[sel], grid)
        return out

    def _slide(self, t: np.ndarray, y: np.ndarray, rows: np.ndarray, grid: _Grid, y0: float,
               windows: List[Any]) -> np.ndarray:
        """Cells picked by sliding windows from the nearest grid row up, starting at lateral ``y0`` (m)."""
        cfg = self.config  # type: BirdseyeTrackConfig
        bh = len(grid.x_of_row)
        n = max(1, min(cfg.search_windows, bh))
        edges = np.linspace(bh, 0, n + 1).round().astype(int)  # row bands, nearest first
        sel = np.zeros(len(t), bool)
        yc, slope, last_t = y0, 0.0, None  # type: float, float, Optional[float]
        for k in range(n):
            r_hi, r_lo = edges[k], edges[k + 1]
            band = (rows < r_hi) & (rows >= r_lo)
            tb = float(grid.x_of_row[min(bh - 1, (r_lo + r_hi) // 2)] - grid.x_ref)
            if last_t is not None:
                yc += slope * (tb - last_t)
            inw = band & (np.abs(y - yc) < self.limits()[1])
            windows.append(("window", (float(grid.x_of_row[min(bh - 1, r_hi - 1)]),
                                       float(grid.x_of_row[r_lo]), yc)))
            if np.count_nonzero(inw) >= 3:
                new = float(np.mean(y[inw]))
                if last_t is not None and k > 0:
                    slope = 0.5 * slope + 0.5 * (new - (yc - slope * (tb - last_t))) / max(tb - last_t, 1e-6)
                yc = new
                sel |= inw
            last_t = tb
        return sel

    def _check_width(self, found: List[Optional[LineFit]], grid: _Grid) -> List[Optional[LineFit]]:
        """The lane-width prior: drop the weaker of two inconsistent lines; update the running width."""
        cfg = self.config  # type: BirdseyeTrackConfig
        left, right = found
        if left is not None and right is not None:
            tn, tf = grid.x_near - grid.x_ref, grid.x_far - grid.x_ref
            w_near = float(_poly(left.coeffs, np.array(tn)) - _poly(right.coeffs, np.array(tn)))
            w_far = float(_poly(left.coeffs, np.array(tf)) - _poly(right.coeffs, np.array(tf)))
            if max(abs(w_near - self._width), abs(w_far - self._width)) > self.limits()[2]:
                weaker = LEFT if left.inliers < right.inliers else RIGHT
                found = list(found)
                found[weaker] = None
            elif cfg.width_adapt > 0.0:
                w_mid = float(left.coeffs[0] - right.coeffs[0])
                self._width += cfg.width_adapt * (w_mid - self._width)
                lo, hi = cfg.lane_width_m - self.limits()[2], cfg.lane_width_m + self.limits()[2]
                self._width = min(max(self._width, lo), hi)
        return found

    def _estimate(self, found: List[Optional[LineFit]], grid: _Grid,
                  image: np.ndarray) -> Tuple[LaneEstimate, List[Optional[LineFit]]]:
        """The estimate, the lines used (measured or inferred), and the guides for the next frame."""
        cfg = self.config  # type: BirdseyeTrackConfig
        h, w = image.shape
        seen = [s for s in _SIDES if found[s] is not None]
        if not seen:
            for s in _SIDES:
                self._missed[s] += 1
                if self._missed[s] > cfg.hold_frames:
                    self._guide[s] = None
            return LaneEstimate.none(w, h), [None, None]
        lines = list(found)
        if len(seen) == 1:
            s = seen[0]
            o = 1 - s
            fit = found[s]
            assert fit is not None
            lines[o] = LineFit(_shifted(fit.coeffs, (_SIGN[o] - _SIGN[s]) * 0.5 * self._width), 0, 0.0,
                               fit.x_lo, fit.x_hi, False)
        for s in _SIDES:
            self._guide[s] = lines[s]
            self._missed[s] = 0 if found[s] is not None else self._missed[s] + 1
        left, right = lines
        assert left is not None and right is not None
        row = cfg.lookahead_frac * (h - 1)
        x_look = self._row_ground_x(grid, row)
        # Within the stretch the measured lines cover (both of them where they overlap, as DBSCAN's common row):
        # a centre extrapolated beyond them is a guess.
        lo = max(found[s].x_lo for s in seen)  # type: ignore[union-attr]
        hi = min(found[s].x_hi for s in seen)  # type: ignore[union-attr]
        if lo > hi:
            lo = min(found[s].x_lo for s in seen)  # type: ignore[union-attr]
            hi = max(found[s].x_hi for s in seen)  # type: ignore[union-attr]
        x_look = min(max(x_look, lo), hi)
        tl = x_look - grid.x_ref
        if len(seen) == 2:
            yc = 0.5 * float(_poly(left.coeffs, np.array(tl)) + _poly(right.coeffs, np.array(tl)))
        else:  # half a lane width from the seen line, along its normal (a slanted line is wider across x)
            s = seen[0]
            c = lines[s].coeffs  # type: ignore[union-attr]
            slope = c[1] + 2.0 * c[2] * tl
            yc = float(_poly(c, np.array(tl))) - _SIGN[s] * 0.5 * self._width * math.sqrt(1.0 + slope * slope)
        cx, cy = self._to_image(grid, x_look, yc)
        segs = []
        pieces = cfg.segments_per_line if len(seen) == 2 else 1  # ONE_LINE: one segment (the controller's rule)
        for s in seen:
            fit = found[s]
            assert fit is not None
            xs = np.linspace(fit.x_lo, fit.x_hi, pieces + 1)
            q = grid.homography @ np.stack([xs, _poly(fit.coeffs, xs - grid.x_ref), np.ones_like(xs)])
            u, v = (q[:2] / np.where(q[2] > 1e-9, q[2], np.nan)).tolist()
            segs.extend((u[k], v[k], u[k + 1], v[k + 1]) for k in range(pieces))
        status = LaneStatus.TWO_LINES if len(seen) == 2 else LaneStatus.ONE_LINE
        if not (math.isfinite(cx) and math.isfinite(cy)):
            return LaneEstimate.none(w, h), lines
        est = common.make_estimate(status, cx, cy, image, segs)
        cover = float(np.mean([found[s].coverage for s in seen]))  # type: ignore[union-attr]
        quality = min(1.0, 0.5 + cover)
        return replace(est, confidence=float(est.confidence * quality)), lines

    @staticmethod
    def _to_image(grid: _Grid, x: float, y: float) -> Tuple[float, float]:
        p = grid.homography @ np.array([x, y, 1.0])
        if p[2] <= 1e-9:
            return float("nan"), float("nan")
        return float(p[0] / p[2]), float(p[1] / p[2])

    def _row_ground_x(self, grid: _Grid, row: float) -> float:
        """Forward distance (m) that input row ``row`` sees (rows are lines of constant distance: no roll)."""
        q = grid.inverse @ np.array([0.0, row, 1.0])  # any column: a row sees one distance
        if q[2] == 0.0 or not np.isfinite(q).all():
            return grid.x_ref
        x = float(q[0] / q[2])
        return min(max(x, grid.x_near), grid.x_far)

    # ------------------------------------------------------------------ debug

    def _draw(self, image: np.ndarray, bev: np.ndarray, grid: _Grid, est: LaneEstimate,
              lines: List[Optional[LineFit]], windows: List[Any]) -> np.ndarray:
        """The input with the lines and the target, beside the bird's-eye grid (far at the top, left at the
        left) with the search windows (blue), measured lines (green left / red right) and inferred ones
        (yellow)."""
        canvas = common.debug_canvas(image)
        common.draw_segments(canvas, np.array(est.lines, np.float32).reshape(-1, 4), common.YELLOW, 2)
        common.draw_target(canvas, est, self.name)
        scale = 3
        bh, bw = bev.shape
        top = cv2.cvtColor(cv2.resize(bev, (bw * scale, bh * scale), interpolation=cv2.INTER_NEAREST),
                           cv2.COLOR_GRAY2BGR)
        top //= 2
        dr = (grid.x_far - grid.x_near) / bh
        dc = float(grid.y_of_col[0] - grid.y_of_col[1]) if bw > 1 else 1.0

        def cell(x: float, y: float) -> Tuple[int, int]:
            col = (grid.y_of_col[0] - y) / dc + 0.5
            row = (grid.x_far - x) / dr
            return int(round(col * scale)), int(round(row * scale))

        xs = np.linspace(grid.x_near, grid.x_far, 24)
        for kind, val in windows:
            if kind == "band":
                for sgn in (-1.0, 1.0):
                    ys = _poly(val, xs - grid.x_ref) + sgn * self.limits()[0]
                    pts = np.array([cell(x, y) for x, y in zip(xs, ys)], np.int32)
                    cv2.polylines(top, [pts], False, common.BLUE, 1)
            else:
                x_lo, x_hi, yc = val
                a = cell(x_hi, yc + self.limits()[1])
                b = cell(x_lo, yc - self.limits()[1])
                cv2.rectangle(top, a, b, common.BLUE, 1)
        for s, fit in enumerate(lines):
            if fit is None:
                continue
            colour = (common.GREEN if s == LEFT else common.RED) if fit.measured else common.YELLOW
            ys = _poly(fit.coeffs, xs - grid.x_ref)
            pts = np.array([cell(x, y) for x, y in zip(xs, ys)], np.int32)
            cv2.polylines(top, [pts], False, colour, 2)
        if est.has_center:
            q = grid.inverse @ np.array([est.cx, est.cy, 1.0])
            if abs(q[2]) > 1e-12:
                cv2.circle(top, cell(float(q[0] / q[2]), float(q[1] / q[2])), 5, common.WHITE, -1)
        cv2.putText(top, "%s %.1f-%.1f m" % (self.last_search, grid.x_near, grid.x_far), (4, 14),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, common.CYAN, 1, cv2.LINE_AA)
        return common.side_by_side(canvas, top)
