"""Largest White Contour lane detector (paper section VI-1).

The largest contiguous white region of the preprocessed mask is taken to be the followed lane line
(the right edge line in right-hand traffic); the lane centre is its centroid (``cv2.moments``) moved
by a static offset toward the lane. The baseline of the paper: cheap, but one line only, and easily
misled by a larger white object.

State: none (:meth:`LargestContourDetector.reset` has nothing to clear).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import cv2
import numpy as np

from lane_following.detectors import common
from lane_following.detectors.base import LaneDetector, LaneEstimate, LaneStatus, register
from lane_following.params import ConfigBase, ConfigError, cfg_field

FOLLOW_SIDES = ("right", "left")


@dataclass(frozen=True)
class LargestContourConfig(ConfigBase):
    """Mirrors ``cfg/LargestContour.cfg`` (units there)."""

    CFG = "LargestContour"

    dilate_iterations: int = cfg_field(3, 0, 10)
    dilate_kernel_px: int = cfg_field(5, 1, 31)
    follow_side: str = cfg_field("right")
    search_half_only: bool = cfg_field(True)
    min_area_frac: float = cfg_field(0.002, 0.0, 0.5)
    offset_top_frac: float = cfg_field(0.28, 0.0, 1.0)
    offset_bottom_frac: float = cfg_field(0.53, 0.0, 1.0)
    other_side_fallback: bool = cfg_field(True)

    def check(self) -> None:
        if self.follow_side not in FOLLOW_SIDES:
            raise ConfigError("LargestContourConfig.follow_side must be one of %s, got %r"
                              % (FOLLOW_SIDES, self.follow_side))


@register
class LargestContourDetector(LaneDetector):
    """Largest contour + centroid + static offset (paper section VI-1, REU ``largest_contour`` node).

    Input: the preprocessor's ``(H, W) uint8`` white mask (non-zero = white).
    Output: ``ONE_LINE`` with the offset point, or ``NO_LINES`` when no contour reaches
    ``min_area_frac`` of the image area. ``lines`` holds the line fitted through the chosen contour.
    """

    name = "largest_contour"
    Config = LargestContourConfig

    def __init__(self, config: Optional[LargestContourConfig] = None) -> None:
        super().__init__(config)
        self._kernel_side = -1
        self._kernel = np.ones((1, 1), np.uint8)

    def _dilated(self, image: np.ndarray, x0: int, x1: int) -> np.ndarray:
        """Columns ``x0:x1`` of the dilated mask (a new array; the input is never modified).

        ``dilate_iterations`` passes of a ``k x k`` square equal one pass of a square of side
        ``iterations * (k - 1) + 1`` (a dilation by a rectangle is separable, and rectangles add up),
        and only the searched columns plus the kernel's reach are dilated: the same pixels as
        dilating the whole mask three times, at a third of the cost or less.
        """
        cfg = self.config
        if cfg.dilate_iterations <= 0 or cfg.dilate_kernel_px <= 1:
            return image[:, x0:x1]
        side = cfg.dilate_iterations * (cfg.dilate_kernel_px - 1) + 1
        if self._kernel_side != side:
            self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (side, side))
            self._kernel_side = side
        reach = side // 2
        a, b = max(0, x0 - reach), min(image.shape[1], x1 + reach)
        return cv2.dilate(image[:, a:b], self._kernel)[:, x0 - a: x1 - a]

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        cfg = self.config  # type: LargestContourConfig
        h, w = image.shape
        # Search only the half where the followed line is, so the other lane line or the
        # oncoming lane cannot win (the REU node searched the right half).
        x0, x1 = 0, w
        if cfg.search_half_only:
            if cfg.follow_side == "right":
                x0 = w // 2
            else:
                x1 = w - w // 2
        side = cfg.follow_side
        best, best_area = self._largest(image, x0, x1)
        min_area = cfg.min_area_frac * h * w
        if (best is None or best_area < min_area) and cfg.search_half_only and cfg.other_side_fallback:
            # The followed line is not in its half (washed out by glare, worn away, out of view in a
            # corner): follow the other lane line in the other half, with the offset mirrored.
            o0, o1 = (0, w - w // 2) if side == "right" else (w // 2, w)
            other, other_area = self._largest(image, o0, o1)
            if other is not None and other_area >= min_area:
                best, best_area, x0 = other, other_area, o0
                side = "left" if side == "right" else "right"
        if best is None or best_area < min_area:
            est = LaneEstimate.none(w, h)
            return est, (self._draw(image, est, None, None) if debug else None)
        best = best + np.array([[[x0, 0]]], np.int32)
        m = cv2.moments(best)
        if m["m00"] > 1e-9:
            lx, ly = m["m10"] / m["m00"], m["m01"] / m["m00"]
        else:
            # A zero-area contour (a one-pixel-wide line, possible with min_area_frac = 0): the mean of its points.
            pts = best.reshape(-1, 2).astype(np.float64)
            lx, ly = float(pts[:, 0].mean()), float(pts[:, 1].mean())
        offset = common.lane_offset_px(ly, h, w, cfg.offset_top_frac, cfg.offset_bottom_frac)
        # Right-hand traffic, right line followed: the lane centre is to its left.
        cx = lx - offset if side == "right" else lx + offset
        line = self._contour_line(best)
        est = common.make_estimate(LaneStatus.ONE_LINE, cx, ly, image, (line,))
        return est, (self._draw(image, est, best, (lx, ly)) if debug else None)

    def _largest(self, image: np.ndarray, x0: int, x1: int) -> Tuple[Optional[np.ndarray], float]:
        """The largest external contour of the dilated columns ``x0:x1`` (column offset ``x0`` not added) and its
        area (None, -1.0: none)."""
        region = self._dilated(image, x0, x1)
        # findContours leaves its input alone since OpenCV 3.2 (the contract test checks it).
        contours, _ = cv2.findContours(np.ascontiguousarray(region), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        best = None
        best_area = -1.0
        for c in contours:
            area = cv2.contourArea(c)
            if area > best_area:
                best, best_area = c, area
        return best, best_area

    @staticmethod
    def _contour_line(contour: np.ndarray) -> Tuple[float, float, float, float]:
        """The contour's principal axis, clipped to its vertical extent (a segment in px)."""
        pts = contour.reshape(-1, 2).astype(np.float32)
        vx, vy, x0, y0 = (float(v) for v in cv2.fitLine(pts, cv2.DIST_L2, 0, 0.01, 0.01).reshape(4))
        ymin, ymax = float(pts[:, 1].min()), float(pts[:, 1].max())
        if abs(vy) < 1e-6:
            return float(pts[:, 0].min()), y0, float(pts[:, 0].max()), y0
        xa = x0 + (ymin - y0) * vx / vy
        xb = x0 + (ymax - y0) * vx / vy
        return xa, ymin, xb, ymax

    def _draw(self, image: np.ndarray, est: LaneEstimate, contour: Optional[np.ndarray],
              centroid: Optional[Tuple[float, float]]) -> np.ndarray:
        canvas = common.debug_canvas(image)
        h, w = image.shape
        if self.config.search_half_only:
            xs = w // 2
            cv2.line(canvas, (xs, 0), (xs, h - 1), common.BLUE, 1)
        if contour is not None:
            cv2.drawContours(canvas, [contour], -1, common.RED, 2)
            common.draw_segments(canvas, np.array(est.lines, np.float32), common.YELLOW, 1)
        if centroid is not None:
            cv2.circle(canvas, (int(round(centroid[0])), int(round(centroid[1]))), 5, common.MAGENTA, -1)
        return common.draw_target(canvas, est, self.name)
