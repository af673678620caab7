"""Training data and loop for the bundled DeepLSD lane model (paper section VI-5).

The paper used the authors' DeepLSD weights unchanged; this package ships a
small model trained by the code below instead (no download at run time, fast
enough for a CPU).  Frames are rendered procedurally from the ACTor camera
model (focal 440 px at 640x480, 2.0 m high, pitched 36 deg down; see
``shared/data/lot_h/ACTor_camera_robot.yaml``) looking at a two-lane road
(lanes 2.8-3.6 m, paint 0.08-0.18 m, solid edges and a dashed centre line,
arcs of radius down to 4 m in both directions), and the ground truth is
computed from the geometry, not from the pixels:

- ``df``: distance (px, at the training resolution) from every pixel to the
  nearest painted line *centre* (the projected centre polyline of each paint
  stripe or dash), saturated at ``line_neighborhood``;
- ``line_level``: direction of that nearest centre segment, ``atan2(dy, dx)
  mod pi`` (rad, image coordinates, y down), the DeepLSD convention.

Augmentation: gain/gamma (lighting), tree-like shadows in ground coordinates,
sun glare, faded paint, asphalt texture with cracks and patches (distractors
the network must learn to ignore, the paper's failure mode), Gaussian noise,
Gaussian/motion blur, horizontal flips (both curve directions and both driving
sides), camera pose jitter, and some frames without paint.

This renderer is private to training.  ``lane_following.synth`` (the team's
test renderer) gives per-row crossings of the two lane lines only; training
needs the centre polyline of *every* painted stripe (the opposing lane's far
line and stop bars included, else the network is taught to ignore real
paint), camera pose jitter and crack/pothole distractors.  The benchmark
(``lanefollow bench-deeplsd``) scores the model on ``synth`` frames instead,
a renderer it never saw, so the numbers measure generalisation, not fit.

Evaluation helpers for the benchmark are at the end of the module
(:func:`segment_precision_recall`, :func:`synth_line_polylines`).

ROS-free; nothing here prints.  The CLI (``lanefollow train-deeplsd``) prints.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np
import torch

from lane_following.detectors.deeplsd_net import SMALL_ARCH, DeepLSDNet, NetArch, build_net

DATA_RECIPE = "lf-road-v1"  # bump when the renderer or augmentation changes (recorded in the weights)

# ACTor camera (shared/data/lot_h/ACTor_camera_robot.yaml), at 640x480.
CAMERA_F_PX = 440.0
CAMERA_HEIGHT_M = 2.0
CAMERA_PITCH_DEG = 36.0
FULL_WIDTH_PX = 640


# --------------------------------------------------------------------------
# Ground-truth fields from line geometry
# --------------------------------------------------------------------------

def line_fields(polylines: Sequence[np.ndarray], shape: Tuple[int, int],
                neighborhood: float = 5.0) -> Tuple[np.ndarray, np.ndarray]:
    """Exact distance and angle fields of a set of polylines.

    Args:
        polylines: each ``(K, 2) float`` vertices (x, y) in px (pixel centres at integers), ``K >= 2``.
        shape: ``(H, W)`` of the fields.
        neighborhood: saturation distance (px); pixels farther from every line get ``df = neighborhood``.

    Returns:
        ``df`` ``(H, W) float32`` (px, in ``[0, neighborhood]``) and ``line_level`` ``(H, W) float32``
        (rad in ``[0, pi)``, direction of the nearest segment; 0 where ``df`` saturates).
    """
    h, w = int(shape[0]), int(shape[1])
    df = np.full((h, w), float(neighborhood), dtype=np.float32)
    ang = np.zeros((h, w), dtype=np.float32)
    r = float(neighborhood)
    for pl in polylines:
        pl = np.asarray(pl, dtype=np.float64)
        if pl.ndim != 2 or pl.shape[0] < 2 or pl.shape[1] != 2:
            raise ValueError("a polyline must be (K>=2, 2), got %s" % (pl.shape,))
        for (x1, y1), (x2, y2) in zip(pl[:-1], pl[1:]):
            dx, dy = x2 - x1, y2 - y1
            ll = dx * dx + dy * dy
            if ll < 1e-12:
                continue
            x0 = max(int(math.floor(min(x1, x2) - r)), 0)
            x3 = min(int(math.ceil(max(x1, x2) + r)) + 1, w)
            y0 = max(int(math.floor(min(y1, y2) - r)), 0)
            y3 = min(int(math.ceil(max(y1, y2) + r)) + 1, h)
            if x0 >= x3 or y0 >= y3:
                continue
            xs = np.arange(x0, x3, dtype=np.float64)[None, :]
            ys = np.arange(y0, y3, dtype=np.float64)[:, None]
            t = np.clip(((xs - x1) * dx + (ys - y1) * dy) / ll, 0.0, 1.0)
            d = np.hypot(xs - (x1 + t * dx), ys - (y1 + t * dy)).astype(np.float32)
            win = df[y0:y3, x0:x3]
            closer = d < win
            if closer.any():
                win[closer] = d[closer]
                ang[y0:y3, x0:x3][closer] = math.atan2(dy, dx) % math.pi
    ang[df >= neighborhood] = 0.0
    return df, ang


# --------------------------------------------------------------------------
# Procedural road frames
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class RoadScene:
    """One random road view (vehicle frame: x forward, y left, metres).

    Attributes:
        curvature: of the lane centre (1/m, > 0 turns left).
        offset_m: vehicle lateral position from its lane centre (m, > 0 = left of centre).
        heading_rad: vehicle yaw relative to the road tangent (rad, > 0 = pointing left).
        lane_width_m, paint_width_m: road geometry.
        dash_m, gap_m, dash_phase_m: centre-line dash pattern.
        lines: lateral positions of the painted lines relative to the lane centre (m); the second
            is the dashed centre line.
        stop_bar_s_m: arc length of a transverse stop bar (m), or < 0 for none.
        pitch_deg, height_m, focal_scale: camera pose / intrinsics jitter.
    """

    curvature: float
    offset_m: float
    heading_rad: float
    lane_width_m: float
    paint_width_m: float
    dash_m: float
    gap_m: float
    dash_phase_m: float
    lines: Tuple[float, ...]
    stop_bar_s_m: float
    pitch_deg: float
    height_m: float
    focal_scale: float


def random_scene(rng: np.random.Generator) -> RoadScene:
    """Draw a scene: mostly gentle curves, some down to 4 m radius, both directions."""
    u = rng.random()
    if u < 0.3:
        curv = 0.0
    elif u < 0.8:
        curv = float(rng.uniform(-1.0 / 15.0, 1.0 / 15.0))
    else:
        curv = float(rng.choice([-1.0, 1.0]) * rng.uniform(1.0 / 15.0, 1.0 / 4.0))
    lw = float(rng.uniform(2.8, 3.6))
    lines = (-lw / 2.0, lw / 2.0, 1.5 * lw) if rng.random() < 0.8 else (-lw / 2.0, lw / 2.0)
    return RoadScene(
        curvature=curv, offset_m=float(rng.uniform(-0.7, 0.7)), heading_rad=float(rng.normal(0.0, 0.12)),
        lane_width_m=lw, paint_width_m=float(rng.uniform(0.08, 0.18)),
        dash_m=float(rng.uniform(1.2, 3.0)), gap_m=float(rng.uniform(0.8, 3.0)),
        dash_phase_m=float(rng.uniform(0.0, 6.0)), lines=lines,
        stop_bar_s_m=float(rng.uniform(4.0, 14.0)) if rng.random() < 0.1 else -1.0,
        pitch_deg=CAMERA_PITCH_DEG + float(rng.uniform(-5.0, 5.0)),
        height_m=CAMERA_HEIGHT_M + float(rng.uniform(-0.3, 0.3)), focal_scale=float(rng.uniform(0.85, 1.15)))


class _Camera:
    """Pinhole camera over flat ground (x_c right, y_c down, z_c forward)."""

    def __init__(self, width: int, height: int, scene: RoadScene) -> None:
        self.w, self.h = int(width), int(height)
        self.f = CAMERA_F_PX * self.w / FULL_WIDTH_PX * scene.focal_scale
        self.cx, self.cy = (self.w - 1) / 2.0, (self.h - 1) / 2.0
        self.th = math.radians(scene.pitch_deg)
        self.hc = scene.height_m

    def ground_of_pixels(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ground (X fwd, Y left) of every pixel centre; ``valid`` where the ray hits the ground ahead."""
        u, v = np.meshgrid(np.arange(self.w, dtype=np.float64), np.arange(self.h, dtype=np.float64))
        a, b = (u - self.cx) / self.f, (v - self.cy) / self.f
        st, ct = math.sin(self.th), math.cos(self.th)
        dx, dy, dz = ct - b * st, -a, -b * ct - st  # ray in the vehicle frame (x fwd, y left, z up)
        valid = dz < -1e-3
        t = np.where(valid, self.hc / np.where(valid, -dz, 1.0), 0.0)
        return t * dx, t * dy, valid

    def project(self, x: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel (u, v) and depth along the optical axis (m) of ground points."""
        st, ct = math.sin(self.th), math.cos(self.th)
        xc = -y
        yc = -x * st + self.hc * ct
        zc = x * ct + self.hc * st
        zs = np.where(zc > 1e-3, zc, 1e-3)
        return self.cx + self.f * xc / zs, self.cy + self.f * yc / zs, zc


def _road_coords(x: np.ndarray, y: np.ndarray, sc: RoadScene) -> Tuple[np.ndarray, np.ndarray]:
    """Arc length s and left-positive lateral d (m) of vehicle-frame points on the scene's arc."""
    c, s_ = math.cos(sc.heading_rad), math.sin(sc.heading_rad)
    xr = c * x - s_ * y
    yr = s_ * x + c * y + sc.offset_m
    k = sc.curvature
    if abs(k) < 1e-6:
        return xr, yr
    s = np.arctan2(k * xr, 1.0 - k * yr) / k
    d = (1.0 - np.hypot(k * xr, 1.0 - k * yr)) / k
    return s, d


def _vehicle_of_road(s: np.ndarray, d: np.ndarray, sc: RoadScene) -> Tuple[np.ndarray, np.ndarray]:
    k = sc.curvature
    if abs(k) < 1e-6:
        xr, yr = s, d
    else:
        xr = np.sin(k * s) * (1.0 - k * d) / k
        yr = (1.0 - np.cos(k * s) * (1.0 - k * d)) / k
    yr = yr - sc.offset_m
    c, s_ = math.cos(sc.heading_rad), math.sin(sc.heading_rad)
    return c * xr + s_ * yr, -s_ * xr + c * yr


def _dash_on(s: np.ndarray, sc: RoadScene) -> np.ndarray:
    return np.mod(s + sc.dash_phase_m, sc.dash_m + sc.gap_m) < sc.dash_m


def _smooth_noise(rng: np.random.Generator, shape: Tuple[int, int], cells: int) -> np.ndarray:
    """Zero-mean, unit-ish smooth noise ``(H, W) float32`` with about ``cells`` features across."""
    h, w = shape
    small = rng.standard_normal((max(2, cells * h // max(w, 1) + 2), cells + 2)).astype(np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)


def _ground_texture(rng: np.random.Generator, xg: np.ndarray, yg: np.ndarray
                    ) -> Tuple[np.ndarray, np.ndarray, float]:
    """Asphalt albedo and shadow factor sampled at ground points (perspective-consistent texture).

    Returns ``(albedo, shadow, base)``: albedo ``(H, W) float32`` in gray levels, shadow ``(H, W) float32``
    in (0, 1], and the mean asphalt gray level.
    """
    res = 0.08  # m per texel (finer grain is added in image space by augment())
    gw, gh = 400, 500  # texels: 32 m wide (y in [-16, 16]), 40 m long (x in [0, 40])
    base = float(rng.uniform(55.0, 150.0))
    tex = base + rng.uniform(4.0, 18.0) * _smooth_noise(rng, (gh, gw), 12)
    tex += rng.uniform(2.0, 8.0) * _smooth_noise(rng, (gh, gw), 60)
    tex += rng.normal(0.0, rng.uniform(2.0, 9.0), (gh, gw)).astype(np.float32)
    for _ in range(int(rng.integers(0, 4))):  # repaired patches: polygons of another gray
        cx_, cy_ = rng.uniform(0, gw), rng.uniform(0, gh * 0.6)
        pts = np.stack([cx_ + rng.uniform(-50, 50, 5), cy_ + rng.uniform(-50, 50, 5)], 1).astype(np.int32)
        mask = np.zeros((gh, gw), np.uint8)
        cv2.fillPoly(mask, [cv2.convexHull(pts)], 1)
        tex[mask > 0] += float(rng.uniform(-35.0, 30.0))
    for _ in range(int(rng.integers(0, 7))):  # cracks: thin dark random walks (not lines)
        p = np.array([rng.uniform(0, gw), rng.uniform(0, gh * 0.7)])
        heading = rng.uniform(0, 2 * math.pi)
        pts = [p.copy()]
        for _ in range(int(rng.integers(5, 30))):
            heading += rng.normal(0.0, 0.5)
            p = p + rng.uniform(2.0, 8.0) * np.array([math.cos(heading), math.sin(heading)])
            pts.append(p.copy())
        cv2.polylines(tex, [np.array(pts, np.int32)], False, float(base - rng.uniform(20.0, 60.0)),
                      int(rng.integers(1, 3)))
    for _ in range(int(rng.integers(0, 3))):  # potholes / puddles: dark blobs
        cv2.ellipse(tex, (int(rng.uniform(0, gw)), int(rng.uniform(0, gh * 0.6))),
                    (int(rng.uniform(3, 19)), int(rng.uniform(3, 12))), float(rng.uniform(0, 180)), 0, 360,
                    float(base - rng.uniform(15.0, 50.0)), -1)
    shadow = np.ones((gh, gw), np.float32)
    if rng.random() < 0.5:  # tree shadows: thresholded smooth noise, soft edges
        blob = _smooth_noise(rng, (gh, gw), int(rng.integers(3, 10)))
        mask = (blob > rng.uniform(0.0, 1.0)).astype(np.float32)
        mask = cv2.GaussianBlur(mask, (0, 0), float(rng.uniform(1.0, 6.0)))
        shadow -= float(rng.uniform(0.3, 0.65)) * mask
    mapx = (yg / res + gw / 2.0).astype(np.float32)
    mapy = (xg / res).astype(np.float32)
    alb = cv2.remap(tex, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    sh = cv2.remap(shadow, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return alb, sh, base


def render_frame(scene: RoadScene, rng: np.random.Generator, width: int = 160, height: int = 120,
                 supersample: int = 2, paint: bool = True,
                 min_paint_px: float = 0.8) -> Tuple[np.ndarray, List[np.ndarray]]:
    """Render one gray road frame and the centre polylines of its painted lines.

    Args:
        scene: the geometry.
        rng: randomness for texture and paint appearance.
        width, height: output size (px); the camera is scaled from 640 px wide.
        supersample: render at this factor and area-downsample (anti-aliasing).
        paint: False renders bare asphalt (no lines, empty ground truth).
        min_paint_px: centre polylines are kept only where the paint is at least this wide in the image
            (px), i.e. where the line is visible at all.

    Returns:
        ``(H, W) uint8`` frame before augmentation, and a list of ``(K, 2) float64`` polylines (x, y px).
    """
    ss = max(1, int(supersample))
    cam = _Camera(width * ss, height * ss, scene)
    xg, yg, valid = cam.ground_of_pixels()
    xg = np.where(valid, xg, 1e3)
    yg = np.where(valid, yg, 0.0)
    alb, shadow, base = _ground_texture(rng, xg, yg)
    s, d = _road_coords(xg, yg, scene)
    cover = np.zeros_like(alb)
    paint_gray = min(255.0, base + float(rng.uniform(45.0, 150.0)))
    if paint:
        half = scene.paint_width_m / 2.0
        # Paint edges antialiased over the ground footprint of one supersampled pixel.
        zc = xg * math.cos(cam.th) + cam.hc * math.sin(cam.th)
        foot = np.maximum(zc / cam.f, 0.002)  # m per px across the line
        for i, dl in enumerate(scene.lines):
            c = np.clip(0.5 + (half - np.abs(d - dl)) / foot, 0.0, 1.0)
            if i == 1:
                c = c * _dash_on(s, scene)
            cover = np.maximum(cover, c)
        if scene.stop_bar_s_m > 0:
            bar = np.clip(0.5 + (0.15 - np.abs(s - scene.stop_bar_s_m)) / foot, 0.0, 1.0)
            bar *= (d > -scene.lane_width_m / 2.0) & (d < scene.lane_width_m / 2.0)
            cover = np.maximum(cover, bar)
        # Worn paint, but never below about half contrast: invisible paint must not be labelled a line.
        fade = np.clip(1.0 - rng.uniform(0.0, 0.5) * np.clip(_smooth_noise(rng, cover.shape, 6), 0, None), 0.5, 1.0)
        cover *= fade
    img = (alb * (1.0 - cover) + paint_gray * cover) * shadow
    img[~valid] = float(rng.uniform(120.0, 230.0))  # sky (only with strong pitch jitter)
    img = cv2.resize(img.astype(np.float32), (width, height), interpolation=cv2.INTER_AREA)
    frame = np.clip(img, 0, 255).astype(np.uint8)
    polylines = _centre_polylines(scene, width, height, min_paint_px) if paint else []
    return frame, polylines


def _centre_polylines(scene: RoadScene, width: int, height: int, min_paint_px: float) -> List[np.ndarray]:
    cam = _Camera(width, height, scene)
    step = 0.05  # m along the line
    s = np.arange(0.0, 45.0, step)
    out = []  # type: List[np.ndarray]
    margin = 6.0  # px outside the image still kept (fields near the border need them)

    def add_runs(u: np.ndarray, v: np.ndarray, keep: np.ndarray) -> None:
        idx = np.flatnonzero(keep)
        if idx.size < 2:
            return
        breaks = np.flatnonzero(np.diff(idx) > 1)
        for run in np.split(idx, breaks + 1):
            if run.size >= 2:
                pts = np.stack([u[run], v[run]], axis=1).astype(np.float32)
                # Sub-pixel simplification: the fields stay exact to 0.05 px with far fewer segments.
                simple = cv2.approxPolyDP(pts[:, None, :], 0.05, False)[:, 0, :]
                out.append(simple.astype(np.float64) if len(simple) >= 2 else pts[[0, -1]].astype(np.float64))

    for i, dl in enumerate(scene.lines):
        # Lines behind the vehicle's footprint are outside the view; start 0.5 m ahead of the camera foot.
        x, y = _vehicle_of_road(s, np.full_like(s, dl), scene)
        u, v, z = cam.project(x, y)
        keep = (x > 0.5) & (z > 0.5) & (cam.f * scene.paint_width_m / np.maximum(z, 1e-3) >= min_paint_px)
        keep &= (u > -margin) & (u < width - 1 + margin) & (v > -margin) & (v < height - 1 + margin)
        if i == 1:
            keep &= _dash_on(s, scene)
        add_runs(u, v, keep)
    if scene.stop_bar_s_m > 0:
        dd = np.linspace(-scene.lane_width_m / 2.0, scene.lane_width_m / 2.0, 80)
        x, y = _vehicle_of_road(np.full_like(dd, scene.stop_bar_s_m), dd, scene)
        u, v, z = cam.project(x, y)
        keep = (x > 0.5) & (z > 0.5) & (cam.f * 0.3 / np.maximum(z, 1e-3) >= min_paint_px)
        add_runs(u, v, keep)
    return out


def augment(frame: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Photometric augmentation of a ``(H, W) uint8`` frame (lighting, glare, noise, blur); returns a new array."""
    img = frame.astype(np.float32)
    h, w = img.shape
    img = img * float(rng.uniform(0.55, 1.5)) + float(rng.uniform(-30.0, 30.0))
    if rng.random() < 0.3:  # sun glare: a bright soft blob, often saturating
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        cx_, cy_ = rng.uniform(0, w), rng.uniform(-0.3 * h, 0.6 * h)
        r = float(rng.uniform(0.2, 0.7)) * w
        img += float(rng.uniform(60.0, 200.0)) * np.exp(-((xx - cx_) ** 2 + (yy - cy_) ** 2) / (2 * r * r))
    img = np.clip(img, 0.0, 255.0)
    gamma = float(np.exp(rng.uniform(-0.4, 0.4)))
    img = 255.0 * (img / 255.0) ** gamma
    u = rng.random()
    if u < 0.3:
        img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.4, 1.2)))
    elif u < 0.45:
        k = int(rng.integers(3, 6))
        kern = np.zeros((k, k), np.float32)
        kern[k // 2, :] = 1.0 / k
        rot = cv2.getRotationMatrix2D(((k - 1) / 2.0, (k - 1) / 2.0), float(rng.uniform(0, 180)), 1.0)
        kern = cv2.warpAffine(kern, rot, (k, k))
        img = cv2.filter2D(img, -1, kern / max(float(kern.sum()), 1e-6))
    img += rng.normal(0.0, float(rng.uniform(0.0, 8.0)), img.shape).astype(np.float32)
    out = np.clip(img, 0, 255).astype(np.uint8)
    if rng.random() < 0.3:  # compressed camera streams (CompressedImage topics)
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(30, 90))])
        if ok:
            out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    return out


def training_sample(rng: np.random.Generator, width: int = 160, height: int = 120,
                    neighborhood: float = 5.0) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One augmented frame with its fields: ``(H, W) uint8``, ``df`` and ``line_level`` ``(H, W) float32``."""
    scene = random_scene(rng)
    frame, polylines = render_frame(scene, rng, width, height, paint=rng.random() > 0.07)
    if rng.random() < 0.03:  # featureless frames (the contract's blank image) must give no lines
        frame = np.full((height, width), int(rng.integers(0, 256)), np.uint8)
        polylines = []
    frame = augment(frame, rng)
    if rng.random() < 0.5:  # mirror: the other curve direction and driving side
        frame = frame[:, ::-1].copy()
        polylines = [np.stack([width - 1 - p[:, 0], p[:, 1]], axis=1) for p in polylines]
    df, ang = line_fields(polylines, (height, width), neighborhood)
    return frame, df, ang


# --------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class TrainConfig:
    """Training recipe (CLI arguments, recorded in the weights file's ``meta``).

    Attributes:
        steps: optimiser steps.
        batch: frames per step.
        width, height: rendered frame size (px); 160x120 = a 640x480 frame at input_scale 0.25.
        crop_width, crop_height: every batch is a random crop of this size out of the rendered frames
            (the network is fully convolutional; crops cut the cost and vary the borders); 0 = no crop.
        lr: peak Adam learning rate (cosine decay to 5 % of it).
        seed: seeds numpy (data) and torch (weights).
        threads: torch CPU threads (1 while teammates share the cores).
        sizes, head_channels: network widths.
    """

    steps: int = 3000
    batch: int = 8
    width: int = 160
    height: int = 120
    crop_width: int = 128
    crop_height: int = 96
    lr: float = 3e-3
    seed: int = 0
    threads: int = 1
    sizes: Tuple[int, int, int, int] = SMALL_ARCH.sizes
    head_channels: int = SMALL_ARCH.head_channels

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch < 1 or self.threads < 1:
            raise ValueError("steps, batch and threads must be >= 1")
        if self.width < 16 or self.height < 16:
            raise ValueError("training frames must be at least 16x16 px")
        if not (0 <= self.crop_width <= self.width and 0 <= self.crop_height <= self.height):
            raise ValueError("crop_width/crop_height must be within the frame size (0 = no crop)")
        if 0 < self.crop_width < 16 or 0 < self.crop_height < 16:
            raise ValueError("crops must be at least 16x16 px")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError("lr must be > 0")


def deeplsd_loss(net: DeepLSDNet, df_norm: torch.Tensor, line_level: torch.Tensor, gt_df: torch.Tensor,
                 gt_angle: torch.Tensor) -> Tuple[torch.Tensor, Dict[str, float]]:
    """DeepLSD's loss: L1 on the normalised df, pi-periodic L2 on the angle near lines.

    Unlike the original (which supervises only the line neighbourhood, its ground truth being dense),
    the df is also supervised away from lines (target: saturated) with an equal-weight second average,
    so bare asphalt and blank frames give no lines.
    """
    near = (gt_df < net.arch.line_neighborhood * 0.999).float()
    far = 1.0 - near
    l1 = (df_norm - net.normalize_df(gt_df)).abs()
    n_near = near.sum().clamp(min=1.0)
    df_near = (l1 * near).sum() / n_near
    df_far = (l1 * far).sum() / far.sum().clamp(min=1.0)
    diff = (line_level - gt_angle).abs()
    ang = torch.minimum(diff, math.pi - diff) ** 2
    ang_loss = (ang * near).sum() / n_near
    loss = df_near + df_far + ang_loss
    parts = {"df_near": float(df_near.detach()), "df_far": float(df_far.detach()), "angle": float(ang_loss.detach())}
    return loss, parts


def make_batch(rng: np.random.Generator, cfg: TrainConfig, neighborhood: float
               ) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    imgs, dfs, angs = [], [], []
    for _ in range(cfg.batch):
        f, d, a = training_sample(rng, cfg.width, cfg.height, neighborhood)
        imgs.append(f)
        dfs.append(d)
        angs.append(a)
    x = np.stack(imgs).astype(np.float32) / 255.0
    df, ang = np.stack(dfs), np.stack(angs)
    cw = cfg.crop_width or cfg.width
    ch = cfg.crop_height or cfg.height
    if (cw, ch) != (cfg.width, cfg.height):
        x0 = int(rng.integers(0, cfg.width - cw + 1))
        y0 = int(rng.integers(0, cfg.height - ch + 1))
        x, df, ang = (a[:, y0:y0 + ch, x0:x0 + cw] for a in (x, df, ang))
    return (torch.from_numpy(np.ascontiguousarray(x))[:, None], torch.from_numpy(np.ascontiguousarray(df)),
            torch.from_numpy(np.ascontiguousarray(ang)))


def train(cfg: TrainConfig, progress: Optional[Callable[[int, Dict[str, float]], None]] = None,
          progress_every: int = 100) -> Tuple[DeepLSDNet, Dict[str, object]]:
    """Train a DeepLSD network from scratch on rendered frames.

    Deterministic for a given ``cfg`` on one machine (seeded numpy and torch, fixed thread count).

    Args:
        cfg: the recipe.
        progress: called as ``progress(step, losses)`` every ``progress_every`` steps (the CLI prints).

    Returns:
        the trained network (eval mode) and the ``meta`` dict to store with it.
    """
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(int(cfg.threads))
    try:
        rng = np.random.default_rng(int(cfg.seed))
        net = build_net(NetArch(tuple(cfg.sizes), int(cfg.head_channels)), seed=int(cfg.seed))  # type: ignore[arg-type]
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda k: 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(k, cfg.steps) / cfg.steps)))
        t0 = time.perf_counter()
        avg = {}  # type: Dict[str, float]
        for step in range(1, cfg.steps + 1):
            x, gt_df, gt_ang = make_batch(rng, cfg, net.arch.line_neighborhood)
            df_norm, _, line_level = net(x)
            loss, parts = deeplsd_loss(net, df_norm, line_level, gt_df, gt_ang)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            parts["loss"] = float(loss.detach())
            for k, v in parts.items():
                avg[k] = v if k not in avg else 0.95 * avg[k] + 0.05 * v
            if progress is not None and (step % progress_every == 0 or step == cfg.steps):
                progress(step, dict(avg, seconds=time.perf_counter() - t0))
        net.eval()
        meta = {
            "trained_by": "lane_following.detectors.deeplsd_train",
            "data_recipe": DATA_RECIPE,
            "train_config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
            "final_losses": {k: float(v) for k, v in avg.items()},
            "train_seconds": float(time.perf_counter() - t0),
            "torch_version": str(torch.__version__),
        }
        return net, meta
    finally:
        torch.set_num_threads(prev_threads)


# --------------------------------------------------------------------------
# Evaluation against ground truth (benchmark)
# --------------------------------------------------------------------------

def points_to_segments_distance(points: np.ndarray, segs: np.ndarray, chunk: int = 1_000_000) -> np.ndarray:
    """``(M,) float64`` distance (px) from each of ``(M, 2)`` points to the nearest of ``(S, 4)`` segments.

    ``inf`` for every point when there are no segments.
    """
    points = np.asarray(points, np.float64).reshape(-1, 2)
    segs = np.asarray(segs, np.float64).reshape(-1, 4)
    out = np.full(len(points), np.inf)
    if len(points) == 0 or len(segs) == 0:
        return out
    a, b = segs[:, 0:2], segs[:, 2:4]
    d = b - a
    ll = np.maximum((d * d).sum(axis=1), 1e-12)
    step = max(1, chunk // max(len(segs), 1))
    for i in range(0, len(points), step):
        p = points[i:i + step, None, :]
        t = np.clip(((p - a) * d).sum(axis=2) / ll, 0.0, 1.0)
        dist = np.hypot(*np.moveaxis(p - (a + t[..., None] * d), 2, 0))
        out[i:i + step] = dist.min(axis=1)
    return out


def polylines_to_segments(polylines: Sequence[np.ndarray]) -> np.ndarray:
    """``(S, 4) float64`` segments of a list of ``(K, 2)`` polylines."""
    parts = [np.concatenate([p[:-1], p[1:]], axis=1) for p in polylines if len(p) >= 2]
    return np.concatenate(parts, axis=0) if parts else np.zeros((0, 4))


def segment_precision_recall(segs: np.ndarray, gt_polylines: Sequence[np.ndarray], tol_px,
                             step_px: float = 2.0) -> Tuple[float, float, int, int]:
    """Length-weighted segment precision and recall against ground-truth line centres.

    Precision: fraction of points sampled every ``step_px`` along the detected segments that lie within
    the tolerance of a ground-truth centre polyline.  Recall: fraction of the ground-truth polyline
    vertices (typically one per image row) within the tolerance of a detected segment.

    Args:
        segs: ``(N, 4)`` detected segments (px).
        gt_polylines: ``(K, 2)`` line centres (px).
        tol_px: tolerance (px), a scalar or an ``(H,)`` array indexed by the point's row (the paint half
            width plus a margin grows towards the bottom of a perspective image).
        step_px: sampling step along detections (px).

    Returns:
        ``(precision, recall, n_detected_points, n_gt_points)``; precision is ``nan`` without detections
        and recall ``nan`` without ground truth.
    """
    from lane_following.detectors import common

    gt_pts = np.concatenate([np.asarray(p, np.float64) for p in gt_polylines], axis=0) if gt_polylines else \
        np.zeros((0, 2))
    gt_segs = polylines_to_segments(gt_polylines)
    det_pts = common.sample_segments(np.asarray(segs, np.float32).reshape(-1, 4), step_px)[0].astype(np.float64)

    def tol_at(pts: np.ndarray) -> np.ndarray:
        if np.ndim(tol_px) == 0:
            return np.full(len(pts), float(tol_px))
        arr = np.asarray(tol_px, np.float64)
        return arr[np.clip(np.rint(pts[:, 1]).astype(np.int64), 0, len(arr) - 1)]

    prec = float("nan")
    if len(det_pts):
        prec = float(np.mean(points_to_segments_distance(det_pts, gt_segs) <= tol_at(det_pts)))
    rec = float("nan")
    if len(gt_pts):
        rec = float(np.mean(points_to_segments_distance(gt_pts, segs) <= tol_at(gt_pts)))
    return prec, rec, int(len(det_pts)), int(len(gt_pts))


def synth_line_polylines(xs: np.ndarray, painted: np.ndarray, row0: int = 0, row1: Optional[int] = None
                         ) -> List[np.ndarray]:
    """Polylines ``(K, 2)`` (x, y - row0) from per-row line crossings (``lane_following.synth`` ground truth).

    Args:
        xs: ``(H,)`` x (px) of one line's centre per row (NaN where absent).
        painted: ``(H,) bool`` rows where that line has paint inside the image.
        row0, row1: the row range kept (a crop); ``y`` is returned relative to ``row0``.
    """
    h = len(xs)
    row1 = h if row1 is None else int(row1)
    ok = np.zeros(h, bool)
    ok[row0:row1] = True
    ok &= np.asarray(painted, bool) & np.isfinite(xs)
    idx = np.flatnonzero(ok)
    out = []  # type: List[np.ndarray]
    if idx.size < 2:
        return out
    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        if run.size >= 2:
            out.append(np.stack([xs[run], run.astype(np.float64) - row0], axis=1))
    return out
