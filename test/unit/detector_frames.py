"""Exact synthetic lane masks for the detector tests (dt-core ``synthetic.py`` is the model).

A flat road seen by the ACTor course camera (640x480, focal 440 px, principal point at the image
centre, 2.0 m high, pitched 36 deg down) is drawn with ``cv2.fillPoly`` straight into the
preprocessor's output format: a ``(264, 640) uint8`` white mask of image rows 216..479 (the default
ROI, rows 45%..100%). Lines converge with perspective, and the true lane centre is known at every
row: on flat ground the row fixes the forward distance, and the pixel column is linear in the lateral
distance at a fixed row, so the projected lane centre is exactly the midpoint of the two lines.

The lane centre line in vehicle coordinates (X right, Y forward, m) is
``X_c(Y) = -lateral_m + tan(heading) * Y + curvature / 2 * Y^2`` (curvature > 0 bends right);
the left (centre, dashed) and right (edge) lines lie half a lane width either side.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import List, Optional, Sequence, Tuple

import cv2
import numpy as np

WIDTH = 640
HEIGHT = 480
FOCAL_PX = 440.0
PITCH_RAD = math.radians(36.0)
CAMERA_HEIGHT_M = 2.0
CU = (WIDTH - 1) / 2.0
CV = (HEIGHT - 1) / 2.0
ROI_TOP = int(round(0.45 * HEIGHT))  # 216: the preprocessor's default crop_top_frac
ROI_HEIGHT = HEIGHT - ROI_TOP  # 264

LINE_STYLES = ("solid", "dashed", "none")


@dataclass(frozen=True)
class LaneScene:
    """One road scene; every length in metres, angles in radians."""

    lateral_m: float = 0.0  # vehicle right of the lane centre (> 0: the lane appears shifted left)
    heading_rad: float = 0.0  # lane direction relative to the vehicle (> 0: lane heads right)
    curvature: float = 0.0  # 1/m, > 0 bends right
    lane_width_m: float = 3.0
    line_width_m: float = 0.12
    left: str = "dashed"  # the dashed centre line of the course
    right: str = "solid"  # the right edge line
    dash_m: float = 1.5
    gap_m: float = 1.2
    dash_phase_m: float = 0.0  # where along Y the first dash starts
    stop_bar_y_m: Optional[float] = None  # a 0.3 m deep white bar across the lane at this distance
    crack: bool = False  # a thin white diagonal crack across the lane
    blob: bool = False  # a large white blob outside the lane (a white car, glare on a roof)
    noise_density: float = 0.0  # fraction of pixels set white at random (salt noise)
    seed: int = 0


def ground_to_image(x_m: np.ndarray, y_m: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Project ground points (X right, Y forward, m) to full-image pixels ``(u, v)``."""
    s, c = math.sin(PITCH_RAD), math.cos(PITCH_RAD)
    xc = np.asarray(x_m, np.float64)
    yc = -np.asarray(y_m, np.float64) * s + CAMERA_HEIGHT_M * c
    zc = np.asarray(y_m, np.float64) * c + CAMERA_HEIGHT_M * s
    return CU + FOCAL_PX * xc / zc, CV + FOCAL_PX * yc / zc


def row_ground(v: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """For full-image rows ``v``: forward distance ``Y`` (m) and ray scale ``t`` (m) of the ground point."""
    s, c = math.sin(PITCH_RAD), math.cos(PITCH_RAD)
    b = (np.asarray(v, np.float64) - CV) / FOCAL_PX
    t = CAMERA_HEIGHT_M / (s + b * c)
    return t * (c - b * s), t


def centre_x_m(scene: LaneScene, y_m: np.ndarray) -> np.ndarray:
    y = np.asarray(y_m, np.float64)
    return -scene.lateral_m + math.tan(scene.heading_rad) * y + 0.5 * scene.curvature * y * y


def true_centre_px(scene: LaneScene) -> np.ndarray:
    """``(ROI_HEIGHT,) float64``: true lane-centre column (px) at each row of the ROI mask."""
    y_m, t = row_ground(np.arange(ROI_TOP, HEIGHT))
    return CU + FOCAL_PX * centre_x_m(scene, y_m) / t


def true_line_px(scene: LaneScene, side: str) -> np.ndarray:
    """``(ROI_HEIGHT,)`` column (px) of the left or right line's middle at each ROI row."""
    y_m, t = row_ground(np.arange(ROI_TOP, HEIGHT))
    sign = -1.0 if side == "left" else 1.0
    return CU + FOCAL_PX * (centre_x_m(scene, y_m) + sign * scene.lane_width_m / 2.0) / t


def truth_at(centre: np.ndarray, cy: float) -> float:
    """True centre at (fractional) ROI row ``cy``, linearly interpolated."""
    return float(np.interp(cy, np.arange(len(centre)), centre))


# Ground range rendered: a little nearer than the bottom row and beyond the top row of the ROI.
_Y_NEAR, _ = row_ground(np.array([HEIGHT + 20]))
_Y_FAR, _ = row_ground(np.array([ROI_TOP - 20]))
Y_NEAR_M = float(_Y_NEAR[0])
Y_FAR_M = float(_Y_FAR[0])


def _fill_band(mask: np.ndarray, scene: LaneScene, y0: float, y1: float, x_of_y, half_width_m: float) -> None:
    """Fill a painted band between forward distances y0..y1 whose middle is ``x_of_y(Y)``."""
    ys = np.linspace(y0, y1, max(2, int(math.ceil((y1 - y0) / 0.02)) + 1))
    xm = x_of_y(ys)
    ul, vl = ground_to_image(xm - half_width_m, ys)
    ur, vr = ground_to_image(xm + half_width_m, ys)
    poly = np.concatenate([np.stack([ul, vl - ROI_TOP], 1), np.stack([ur, vr - ROI_TOP], 1)[::-1]])
    # 4 fractional bits: sub-pixel vertices so the painted centre is unbiased.
    cv2.fillPoly(mask, [np.rint(poly * 16).astype(np.int32)], 255, lineType=cv2.LINE_8, shift=4)


def _line_intervals(scene: LaneScene, style: str) -> List[Tuple[float, float]]:
    if style == "none":
        return []
    if style == "solid":
        return [(Y_NEAR_M, Y_FAR_M)]
    period = scene.dash_m + scene.gap_m
    out = []
    start = Y_NEAR_M - ((Y_NEAR_M - scene.dash_phase_m) % period)
    while start < Y_FAR_M:
        a, b = max(start, Y_NEAR_M), min(start + scene.dash_m, Y_FAR_M)
        if b > a:
            out.append((a, b))
        start += period
    return out


def lane_mask(scene: LaneScene) -> np.ndarray:
    """``(ROI_HEIGHT, WIDTH) uint8`` mask (255 = paint) of ``scene``, as the preprocessor would output it."""
    mask = np.zeros((ROI_HEIGHT, WIDTH), np.uint8)
    half = scene.line_width_m / 2.0
    for side, style in (("left", scene.left), ("right", scene.right)):
        if style not in LINE_STYLES:
            raise ValueError("line style must be one of %s, got %r" % (LINE_STYLES, style))
        sign = -1.0 if side == "left" else 1.0

        def x_of_y(y, sign=sign):
            return centre_x_m(scene, y) + sign * scene.lane_width_m / 2.0

        for y0, y1 in _line_intervals(scene, style):
            _fill_band(mask, scene, y0, y1, x_of_y, half)
    if scene.stop_bar_y_m is not None:
        ys = np.linspace(scene.stop_bar_y_m, scene.stop_bar_y_m + 0.3, 8)
        xc = centre_x_m(scene, ys)
        w2 = scene.lane_width_m / 2.0 - 0.1
        ul, vl = ground_to_image(xc - w2, ys)
        ur, vr = ground_to_image(xc + w2, ys)
        poly = np.concatenate([np.stack([ul, vl - ROI_TOP], 1), np.stack([ur, vr - ROI_TOP], 1)[::-1]])
        cv2.fillPoly(mask, [np.rint(poly * 16).astype(np.int32)], 255, shift=4)
    if scene.crack:
        cv2.line(mask, (200, 40), (430, 200), 255, 2)
    if scene.blob:
        # Outside the lane, above the left line (where the course's grass/curb glare appears).
        cv2.ellipse(mask, (40, 20), (35, 18), 0, 0, 360, 255, -1)
    if scene.noise_density > 0:
        rng = np.random.default_rng(scene.seed)
        mask[rng.random(mask.shape) < scene.noise_density] = 255
    return mask


@dataclass(frozen=True)
class Case:
    """A named accuracy case: the scene and the (ROI) mask drawn from it."""

    name: str
    scene: LaneScene
    warmup: Sequence[LaneScene] = field(default=())  # frames shown first (state for K-Means)

    @property
    def mask(self) -> np.ndarray:
        return lane_mask(self.scene)

    @property
    def centre(self) -> np.ndarray:
        return true_centre_px(self.scene)


BASE = LaneScene()

CASES = (
    Case("straight", BASE),
    Case("straight_solid", replace(BASE, left="solid")),
    Case("offset_right", replace(BASE, left="solid", lateral_m=0.4)),
    Case("offset_left", replace(BASE, left="solid", lateral_m=-0.4)),
    Case("curve_left", replace(BASE, left="solid", curvature=-1.0 / 15.0)),
    Case("curve_right", replace(BASE, left="solid", curvature=1.0 / 15.0)),
    Case("curve_left_r8", replace(BASE, left="solid", curvature=-1.0 / 8.0)),
    Case("curve_right_r8", replace(BASE, left="solid", curvature=1.0 / 8.0)),
    Case("heading", replace(BASE, left="solid", heading_rad=0.1)),
    Case("heading_dashed", replace(BASE, heading_rad=-0.1, dash_phase_m=0.5)),
    Case("dashed_phase", replace(BASE, dash_phase_m=0.9)),
    Case("stop_bar", replace(BASE, left="solid", stop_bar_y_m=2.0)),
    Case("crack", replace(BASE, left="solid", crack=True)),
    Case("blob", replace(BASE, left="solid", blob=True)),
    Case("noise", replace(BASE, left="solid", noise_density=0.002)),
    Case("right_only", replace(BASE, left="none"), warmup=(replace(BASE, left="solid"),)),
    Case("left_only", replace(BASE, left="solid", right="none"), warmup=(replace(BASE, left="solid"),)),
)


def case(name: str) -> Case:
    for c in CASES:
        if c.name == name:
            return c
    raise KeyError(name)
