"""Bird's-eye view + Least Squares Regression Line lane detector, LSRL (paper section VI-2).

1. A perspective transform of a source quad (four corners given as fractions of the input) onto a
   rectangle straightens the converging lane lines (bird's-eye view); the matrix is cached.
2. Canny edges, then probabilistic Hough segments, filtered on minimum length and slope (near
   horizontal segments are dropped).
3. Segments are split left/right at a dynamic midpoint: the lane centre line of the previous frame
   (the image centre at start), so the split follows the lane through curves.
4. One least-squares line per side (paper eq. 1, fitted as ``x = m y + b`` so that the near-vertical
   lines of a bird's-eye view are well conditioned). A side without enough points, or whose line
   crosses to the wrong side of the midpoint, is replaced by a fallback: the seen line shifted by the
   lane width (lines are parallel in a bird's-eye view; the width is measured on two-line frames), or
   a line at the image edge (the paper's fallback, ``fallback = edge``).
5. The lane centre is the midpoint of the two lines at the look-ahead row, mapped back to the input
   image (``cx``, ``cy`` are input pixels, not bird's-eye pixels).
6. Optionally (``angle_law = reu``) the original bird's-eye node's own law replaces the centre: the angle
   (deg) of the line from the bird's-eye bottom centre to that midpoint becomes a steering value
   ``s`` (:func:`lane_following.control.reu.lsrl_reu_steering`: ``deg / 2 * 8 / 180`` clamped to +-1, a
   dead-band of ``dead_band``), reported as a centre at normalised offset ``s`` (``cx = midx * (1 + s)``)
   on the same row, so the controller (either Twist law, or the DBW law) steers by ``s``; inside the
   dead-band the car drives straight. Optional segment extension (``extension_factor``, the original's
   1.5x) runs before the fit.
7. Optionally, as the original bird's-eye node: only the line points inside a centred band of
   ``crop_lines_hor`` of the width and below ``crop_lines_ver`` of the height are fitted (1.0 / 0.0 = off),
   and with ``triangle_mask`` a triangle in the upper corner of that window is masked out, on the side the
   previous frame's lines leaned to (mean slope ``m = dx/dy`` of the fitted lines, a missing side counting 0,
   as the original): for ``m < 0`` the upper-left triangle (0, r/2), (-m r/2, 0), (0, 0), for ``m >= 0`` its
   mirror image in the upper-right corner (``r`` the window's height).

State (cleared by :meth:`LsrlDetector.reset`): the dynamic midpoint line ``x = m y + b`` and the lane
width, in bird's-eye pixels, both updated on frames where both lines were fitted; the triangle mask's slope
(updated on every frame with a line).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import cv2
import numpy as np

from lane_following.control.reu import lsrl_reu_steering
from lane_following.detectors import common
from lane_following.detectors.base import LaneDetector, LaneEstimate, LaneStatus, register
from lane_following.params import ConfigBase, ConfigError, cfg_field

SAMPLE_STEP_PX = 2.0  # points sampled along each kept segment for the fit: weight by length, not count
MIN_WARP_PX = 8  # smallest bird's-eye side (px), whatever the fractions and the input size
MAX_MIDPOINT_SLOPE = 1.0  # |dx/dy| of the stored midpoint line; steeper means a bad fit, not a lane
FALLBACKS = ("lane_width", "edge")
ANGLE_LAWS = ("centre", "reu")


@dataclass(frozen=True)
class LsrlConfig(ConfigBase):
    """Mirrors ``cfg/Lsrl.cfg`` (units there)."""

    CFG = "Lsrl"

    src_top_y_frac: float = cfg_field(0.0, 0.0, 0.9)
    src_bottom_y_frac: float = cfg_field(1.0, 0.1, 1.0)
    src_top_center_x_frac: float = cfg_field(0.5, -1.0, 2.0)
    src_top_half_width_frac: float = cfg_field(0.422, 0.005, 2.0)
    src_bottom_center_x_frac: float = cfg_field(0.5, -1.0, 2.0)
    src_bottom_half_width_frac: float = cfg_field(0.796, 0.005, 2.0)
    warp_width_frac: float = cfg_field(0.5, 0.05, 2.0)
    warp_height_frac: float = cfg_field(1.0, 0.05, 2.0)
    canny_low: int = cfg_field(50, 0, 1000)
    canny_high: int = cfg_field(150, 0, 1000)
    hough_rho_px: float = cfg_field(1.0, 0.5, 20.0)
    hough_theta_deg: float = cfg_field(1.0, 0.5, 30.0)
    hough_threshold: int = cfg_field(15, 0, 500)
    min_line_length_px: int = cfg_field(10, 0, 1000)
    max_line_gap_px: int = cfg_field(10, 0, 1000)
    min_abs_slope: float = cfg_field(1.5, 0.0, 100.0)
    extension_factor: float = cfg_field(1.0, 1.0, 5.0)
    min_side_points: int = cfg_field(10, 2, 10000)
    lookahead_frac: float = cfg_field(0.5, 0.0, 1.0)
    dynamic_midpoint: bool = cfg_field(True)
    fallback: str = cfg_field("lane_width")
    lane_width_frac: float = cfg_field(0.667, 0.05, 2.0)
    angle_law: str = cfg_field("centre")
    dead_band: float = cfg_field(0.15, 0.0, 1.0)
    crop_lines_hor: float = cfg_field(1.0, 0.05, 1.0)
    crop_lines_ver: float = cfg_field(0.0, 0.0, 0.95)
    triangle_mask: bool = cfg_field(False)

    def check(self) -> None:
        name = type(self).__name__
        if self.fallback not in FALLBACKS:
            raise ConfigError("%s.fallback must be one of %s, got %r" % (name, FALLBACKS, self.fallback))
        if self.angle_law not in ANGLE_LAWS:
            raise ConfigError("%s.angle_law must be one of %s, got %r" % (name, ANGLE_LAWS, self.angle_law))
        # A trapezoid with horizontal top and bottom edges of positive length is convex: the warp is valid.
        if self.src_bottom_y_frac - self.src_top_y_frac < 0.05:
            raise ConfigError("%s: src_bottom_y_frac (%g) must exceed src_top_y_frac (%g) by at least 0.05"
                              % (name, self.src_bottom_y_frac, self.src_top_y_frac))

    def source_quad(self, height: int, width: int) -> np.ndarray:
        """``(4, 2) float64`` source corners TL, TR, BR, BL (px) in a ``height`` x ``width`` input.

        Fractions are of ``(W - 1, H - 1)`` so that a mirrored quad gives exactly mirrored pixels.
        """
        sx, sy = float(width - 1), float(height - 1)
        ty, by = self.src_top_y_frac * sy, self.src_bottom_y_frac * sy
        tc, th = self.src_top_center_x_frac * sx, self.src_top_half_width_frac * sx
        bc, bh = self.src_bottom_center_x_frac * sx, self.src_bottom_half_width_frac * sx
        return np.array([[tc - th, ty], [tc + th, ty], [bc + bh, by], [bc - bh, by]], np.float64)


@register
class LsrlDetector(LaneDetector):
    """Bird's-eye + Hough + least squares per side (paper section VI-2, REU ``birdseye`` node).

    Input: the preprocessor's ``(H, W) uint8`` white mask (non-zero = white).
    Output: ``TWO_LINES`` (both sides fitted), ``ONE_LINE`` (one side fitted, the other at the image
    edge), ``NO_LINES``. ``cx``, ``cy`` and ``lines`` are in input pixels.
    """

    name = "lsrl"
    Config = LsrlConfig

    def __init__(self, config: Optional[LsrlConfig] = None) -> None:
        self._cache_key = None  # type: Optional[tuple]
        self._warp = np.eye(3)
        self._unwarp = np.eye(3)
        self._size = (MIN_WARP_PX, MIN_WARP_PX)
        super().__init__(config)

    def reset(self) -> None:
        self._midline = None  # type: Optional[Tuple[float, float]]
        self._lane_width = None  # type: Optional[float]  # bird's-eye px, measured on TWO_LINES frames
        self._mask_slope = None  # type: Optional[float]  # triangle_mask: mean dx/dy of the last frame's lines

    # -- geometry -------------------------------------------------------------

    def _matrices(self, h: int, w: int) -> None:
        """(Re)compute the warp for this input size and config; cached because it rarely changes."""
        cfg = self.config
        key = (h, w, cfg.src_top_y_frac, cfg.src_bottom_y_frac, cfg.src_top_center_x_frac, cfg.src_top_half_width_frac,
               cfg.src_bottom_center_x_frac, cfg.src_bottom_half_width_frac, cfg.warp_width_frac, cfg.warp_height_frac)
        if key == self._cache_key:
            return
        bw = max(MIN_WARP_PX, int(round(cfg.warp_width_frac * w)))
        bh = max(MIN_WARP_PX, int(round(cfg.warp_height_frac * h)))
        src = cfg.source_quad(h, w)
        dst = np.array([[0.0, 0.0], [bw - 1.0, 0.0], [bw - 1.0, bh - 1.0], [0.0, bh - 1.0]])
        if src[3, 1] - src[0, 1] < 1.0 or min(src[1, 0] - src[0, 0], src[2, 0] - src[3, 0]) < 1.0:
            # Valid fractions on a tiny input can still give a sub-pixel quad: grow it to one pixel.
            src = src + np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
        self._warp, self._unwarp = common.perspective_matrices(src, dst)
        self._size = (bw, bh)
        self._cache_key = key

    def birds_eye(self, image: np.ndarray) -> np.ndarray:
        """The bird's-eye view ``(Hb, Wb) uint8`` of a ``(H, W) uint8`` input (a new array)."""
        self._matrices(*image.shape[:2])
        return cv2.warpPerspective(image, self._warp, self._size, flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    # -- detection ------------------------------------------------------------

    def _segments(self, bev: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        edges = common.canny(bev, cfg.canny_low, cfg.canny_high)
        raw = common.hough_segments(edges, cfg.hough_rho_px, cfg.hough_theta_deg, cfg.hough_threshold,
                                    cfg.min_line_length_px, cfg.max_line_gap_px)
        kept = common.filter_segments(raw, cfg.min_line_length_px, cfg.min_abs_slope)
        if cfg.extension_factor > 1.0:
            kept = common.extend_segments(kept, cfg.extension_factor, float("inf"))
        return raw, kept

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        cfg = self.config  # type: LsrlConfig
        bev = self.birds_eye(image)
        bw, bh = self._size
        raw, segs = self._segments(bev)
        y_look = cfg.lookahead_frac * (bh - 1)
        centre_x = (bw - 1) / 2.0
        mid_m, mid_b = self._midline if (cfg.dynamic_midpoint and self._midline is not None) else (0.0, centre_x)

        # Classify whole segments (by their midpoint) so one segment never feeds both sides.
        seg_mid = 0.5 * (segs[:, 0:2] + segs[:, 2:4])
        is_left = seg_mid[:, 0] < mid_m * seg_mid[:, 1] + mid_b
        left_segs, right_segs = segs[is_left], segs[~is_left]
        window = self._fit_window(bw, bh)
        left_fit, right_fit = (self._fit_side(side, window) for side in (left_segs, right_segs))
        if cfg.triangle_mask and (left_fit is not None or right_fit is not None):
            self._mask_slope = 0.5 * ((left_fit[0] if left_fit is not None else 0.0)
                                      + (right_fit[0] if right_fit is not None else 0.0))
        mid_at_look = mid_m * y_look + mid_b
        # A line crossing to the wrong side of the midpoint at the look-ahead row is not that side's line.
        if left_fit is not None and left_fit[0] * y_look + left_fit[1] > mid_at_look:
            left_fit = None
        if right_fit is not None and right_fit[0] * y_look + right_fit[1] < mid_at_look:
            right_fit = None
        n_found = (left_fit is not None) + (right_fit is not None)
        if n_found == 0:
            est = LaneEstimate.none(image.shape[1], image.shape[0])
            return est, (self._draw(image, bev, est, raw, left_segs, right_segs, None, None, y_look,
                                    (mid_m, mid_b)) if debug else None)
        left, right = self._fallback(left_fit, right_fit, bw)
        xl = left[0] * y_look + left[1]
        xr = right[0] * y_look + right[1]
        bev_centre = np.array([[0.5 * (xl + xr), y_look]])
        cx, cy = common.transform_points(self._unwarp, bev_centre)[0]
        if cfg.angle_law == "reu":
            cx = self.reu_centre_x(float(bev_centre[0, 0]), y_look, bw, bh, image.shape[1])
        if n_found == 2:
            # Lines are parallel in a bird's-eye view: one width holds at every row. A width far from
            # the configured one is a misdetection, not a new lane: it is not remembered.
            nominal = cfg.lane_width_frac * bw
            if 0.5 * nominal <= xr - xl <= 1.5 * nominal:
                self._lane_width = float(xr - xl)
            if cfg.dynamic_midpoint:
                m = float(np.clip(0.5 * (left[0] + right[0]), -MAX_MIDPOINT_SLOPE, MAX_MIDPOINT_SLOPE))
                # Keep the midpoint through the centre found at the look-ahead row.
                self._midline = (m, float(0.5 * (xl + xr) - m * y_look))
        lines = []
        for fit in (left_fit, right_fit):
            if fit is not None:
                ends = np.array([[fit[1], 0.0], [fit[0] * (bh - 1.0) + fit[1], bh - 1.0]])
                p = common.transform_points(self._unwarp, ends)
                lines.append((float(p[0, 0]), float(p[0, 1]), float(p[1, 0]), float(p[1, 1])))
        status = LaneStatus.TWO_LINES if n_found == 2 else LaneStatus.ONE_LINE
        est = common.make_estimate(status, float(cx), float(cy), image, lines)
        dbg = None
        if debug:
            dbg = self._draw(image, bev, est, raw, left_segs, right_segs, left, right, y_look, (mid_m, mid_b),
                             (left_fit is not None, right_fit is not None))
        return est, dbg

    def reu_centre_x(self, xc: float, y_look: float, bw: int, bh: int, width: int) -> float:
        """``angle_law = reu``: the input-pixel ``cx`` whose normalised offset is the REU steering value.

        The angle is that of the line from the bird's-eye bottom centre to ``(xc, y_look)`` (deg, > 0 = the
        centre lies right, so ``s > 0`` steers right like a centre right of ``midx``).
        """
        heading_deg = float(np.degrees(np.arctan2(xc - (bw - 1) / 2.0, max(bh - 1.0 - y_look, 1.0))))
        s = lsrl_reu_steering(heading_deg, self.config.dead_band)
        midx = width / 2.0
        return midx + s * midx

    def _fit_window(self, bw: int, bh: int) -> Optional[Tuple[float, float, float, float, Optional[float]]]:
        """``(x0, x1, y0, y1, mask_slope)`` of the fitted window (bird's-eye px), or None when it is all of it."""
        cfg = self.config
        slope = self._mask_slope if cfg.triangle_mask else None
        if cfg.crop_lines_hor >= 1.0 and cfg.crop_lines_ver <= 0.0 and slope is None:
            return None
        half = 0.5 * cfg.crop_lines_hor * bw
        return (bw / 2.0 - half, bw / 2.0 + half, cfg.crop_lines_ver * bh, float(bh), slope)

    @staticmethod
    def window_points(pts: np.ndarray, window: Tuple[float, float, float, float, Optional[float]]) -> np.ndarray:
        """The points of ``(N, 2)`` ``pts`` inside the window and outside its triangle mask."""
        x0, x1, y0, y1, slope = window
        x, y = pts[:, 0], pts[:, 1]
        keep = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        if slope is not None and slope != 0.0:
            r2 = 0.5 * (y1 - y0)  # the triangle's height: half the window's
            base = abs(slope) * r2  # and its width along the top edge
            u = (x - x0) if slope < 0 else (x1 - x)  # distance from the masked corner's side
            keep &= ~((u / base + (y - y0) / r2) <= 1.0)
        return pts[keep]

    def _fit_side(self, segs: np.ndarray, window=None) -> Optional[Tuple[float, float]]:
        """Least-squares ``x = m y + b`` through points sampled along one side's segments (None if too few)."""
        pts, _ = common.sample_segments(segs, SAMPLE_STEP_PX)
        if window is not None and len(pts):
            pts = self.window_points(pts, window)
        return common.fit_x_of_y(pts) if len(pts) >= self.config.min_side_points else None

    def _fallback(self, left_fit: Optional[Tuple[float, float]], right_fit: Optional[Tuple[float, float]],
                  bw: int) -> Tuple[Tuple[float, float], Tuple[float, float]]:
        """Both lines ``(m, b)``, the missing one (at most one) replaced per ``config.fallback``."""
        if left_fit is not None and right_fit is not None:
            return left_fit, right_fit
        if self.config.fallback == "edge":
            return (left_fit if left_fit is not None else (0.0, 0.0),
                    right_fit if right_fit is not None else (0.0, bw - 1.0))
        width = self._lane_width if self._lane_width is not None else self.config.lane_width_frac * bw
        if left_fit is not None:
            return left_fit, (left_fit[0], left_fit[1] + width)
        assert right_fit is not None
        return (right_fit[0], right_fit[1] - width), right_fit

    def _draw(self, image, bev, est, raw, left_segs, right_segs, left, right, y_look, midline,
              found=(False, False)) -> np.ndarray:
        """Input with the lines and target (left) beside the bird's-eye view with segments and fits (right)."""
        canvas = common.debug_canvas(image)
        bw, bh = self._size
        quad = common.transform_points(self._unwarp, np.array([[0, 0], [bw - 1, 0], [bw - 1, bh - 1], [0, bh - 1]]))
        cv2.polylines(canvas, [np.rint(quad).astype(np.int32)], True, common.BLUE, 1)
        for i, seg in enumerate(est.lines):
            common.draw_segments(canvas, np.array([seg], np.float32), common.GREEN if i == 0 else common.RED, 2)
        common.draw_target(canvas, est, self.name)
        top = common.debug_canvas(bev)
        common.draw_segments(top, raw, common.GREY, 1)
        common.draw_segments(top, left_segs, common.GREEN, 2)
        common.draw_segments(top, right_segs, common.RED, 2)
        common.draw_line_x_of_y(top, midline[0], midline[1], common.BLUE, 1)
        window = self._fit_window(bw, bh)
        if window is not None:  # the REU fit window (and its triangle mask, for the next frame)
            x0, x1, y0, y1, slope = window
            cv2.rectangle(top, (int(round(x0)), int(round(y0))), (int(round(x1)) - 1, int(round(y1)) - 1),
                          common.ORANGE, 1)
            if slope:
                r2, base = 0.5 * (y1 - y0), abs(slope) * 0.5 * (y1 - y0)
                xc = x0 if slope < 0 else x1
                tri = np.array([[xc, y0 + r2], [xc + (base if slope < 0 else -base), y0], [xc, y0]])
                cv2.polylines(top, [np.rint(tri).astype(np.int32)], True, common.ORANGE, 1)
        common.draw_row(top, y_look, common.CYAN, 1)
        if left is not None and right is not None:
            common.draw_line_x_of_y(top, left[0], left[1], common.YELLOW if found[0] else common.ORANGE, 2)
            common.draw_line_x_of_y(top, right[0], right[1], common.YELLOW if found[1] else common.ORANGE, 2)
            xc = 0.5 * (left[0] * y_look + left[1] + right[0] * y_look + right[1])
            common.draw_points(top, np.array([[xc, y_look]]), common.WHITE, 5)
        return common.side_by_side(canvas, top)
