"""Procedural road frames with known lane geometry (for tests and benchmarks).

A pinhole camera looks at a flat ground plane on which one lane is painted
(paper section III: the Lot H course, two lanes about 3.0 m wide, paint about
0.12 m wide, a dashed centre line with dashes of about 1.5 m).  The defaults are
the ACTor camera of the paper's simulator (``ACTor_camera_robot.yaml``): 2.0 m
high, pitched 36 deg down, focal length 440 px, 640x480, principal point at
the image centre.  It sees the ground from about 1.0 m to 15.4 m ahead of the
camera (2.5 m to 17 m ahead of the rear axle, the camera sits 1.5 m ahead of
it), about 2.8 m wide at the bottom row.

Ground truth is computed analytically from the same geometry as the pixels
(dt-core's ``complete_image_pipeline_tests/synthetic.py`` is the model):
every image row sees one straight line of the ground plane (constant distance
ahead), and the lane lines are circles (or straight lines) in that plane, so
each row's crossing is a closed-form line/circle intersection.

Conventions (all SI, the vehicle frame sits on the ground under the camera):

* ``lateral_offset_m`` > 0: the vehicle is left of the lane centre (the lane
  then appears shifted right in the image).
* ``heading_rad`` > 0: the vehicle points left of the lane direction
  (counter-clockwise yaw, ROS REP 103), so the lane appears to run off to the right.
* ``curvature_1pm`` > 0: the lane curves left.
* Pixel coordinates have pixel centres at integers; ``cx_px``/``cy_px`` default
  to the exact image centre ``((W - 1) / 2, (H - 1) / 2)``, so mirroring the
  image about its vertical centre line is exactly ``image[:, ::-1]``.

Only the part of each lane line that runs forward relative to the camera is
painted (``cos(lane tangent - heading) > 0``): on a very sharp curve the far
side of the circle, which a real corner would not have, is not drawn, so
every row has at most one crossing per line and the ground truth is unique.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import cv2
import numpy as np

__all__ = [
    "LIGHTING_FAMILIES",
    "LINE_TYPES",
    "RoadScene",
    "SceneError",
    "SynthFrame",
    "ground_to_image",
    "headlight_light",
    "lighting_scenes",
    "make_scene_set",
    "render_road",
    "row_ground_distance",
]

LINE_TYPES = ("solid", "dashed", "none")
MAX_RANGE_M = 200.0  # rows seeing ground farther than this are drawn as sky (near-horizon numerics)
_SKY_GREY = 185.0
_TINT_BGR = (1.03, 1.0, 0.96)  # a slightly blue-grey cast, as of asphalt under daylight
NIGHT_AMBIENT = 0.08  # fraction of the daylight brightness left outside the headlight beams at night
HEADLIGHT_FULL_M = 3.0  # m ahead of the camera foot point up to which the beams light the road fully
HEADLIGHT_SPREAD = 0.45  # lateral beam spread: Gaussian sigma (m) per m ahead, plus 1 m


class SceneError(ValueError):
    """An impossible or out-of-range synthetic scene parameter."""


@dataclass(frozen=True)
class RoadScene:
    """One synthetic road frame: lane geometry, appearance and camera.

    Attributes:
        lane_width_m: distance between the two lane-line centres (m).
        line_width_m: painted line width (m).
        lateral_offset_m: vehicle (camera foot point) offset from the lane centre (m, + = vehicle left).
        heading_rad: vehicle heading relative to the lane direction (rad, + = vehicle points left).
        curvature_1pm: lane centre-line curvature (1/m, + = curving left); constant (a circular arc).
        left_line, right_line: "solid", "dashed" or "none".
        outer_left_line: the far line of the neighbouring (opposing) lane, one lane width left
            of ``left_line``: "solid", "dashed" or "none" (an extraneous line detectors must ignore).
        dash_m, gap_m: dash and gap length of dashed lines along the centre line (m).
        dash_phase_m: where the dash pattern starts along the lane (m; animates a drive).
        asphalt_brightness: mean asphalt intensity (0-255).
        asphalt_texture: standard deviation of the asphalt texture (intensity units).
        paint_brightness: paint intensity (0-255; lower = faded paint).
        shadows: number of tree-like shadows on the ground.
        shadow_strength: fraction of brightness a shadow removes (0-1).
        glare: add one bright sun-glare blob.
        shadow_bars: number of hard-edged shadow bands across the road (poles, buildings) on the ground
            the lower 60 % of the image sees, each 10-35 % of that depth wide, at up to 50 deg from
            square across; they darken by ``shadow_strength``.
        specular: number of broad specular reflections of a low sun on a wet road (bright, saturating,
            soft-edged patches in the image).
        paint_wear: 0-1, how much of the paint's contrast wear removes in patches (1 = bare patches).
        headlights: night: the road is lit by the vehicle's headlights only (full up to 3 m ahead,
            falling with the square of the distance beyond, and sideways), ambient light 8 %.
        clutter: number of extraneous white marks on the ground, kept 0.35 m away from the lane lines.
        noise_sigma: per-pixel Gaussian sensor noise (intensity units).
        blur_px: Gaussian optical blur sigma (px); 0 = sharp.
        seed: seed of every random element (texture, shadows, glare, clutter, noise).
        width, height: image size (px).
        camera_height_m: camera height above the ground (m).
        camera_pitch_deg: camera pitch below the horizontal (deg).
        focal_px: focal length (px).
        cx_px, cy_px: principal point (px); None = the image centre ((W - 1) / 2, (H - 1) / 2).
    """

    lane_width_m: float = 3.0
    line_width_m: float = 0.12
    lateral_offset_m: float = 0.0
    heading_rad: float = 0.0
    curvature_1pm: float = 0.0
    left_line: str = "solid"
    right_line: str = "solid"
    outer_left_line: str = "none"
    dash_m: float = 1.5
    gap_m: float = 1.2
    dash_phase_m: float = 0.0
    asphalt_brightness: float = 90.0
    asphalt_texture: float = 8.0
    paint_brightness: float = 225.0
    shadows: int = 0
    shadow_strength: float = 0.5
    glare: bool = False
    shadow_bars: int = 0
    specular: int = 0
    paint_wear: float = 0.0
    headlights: bool = False
    clutter: int = 0
    noise_sigma: float = 2.0
    blur_px: float = 0.0
    seed: int = 0
    width: int = 640
    height: int = 480
    camera_height_m: float = 2.0
    camera_pitch_deg: float = 36.0
    focal_px: float = 440.0
    cx_px: Optional[float] = None
    cy_px: Optional[float] = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise SceneError("RoadScene.%s must be finite, got %r" % (f.name, value))
        _check_range("lane_width_m", self.lane_width_m, 0.5, 10.0)
        _check_range("line_width_m", self.line_width_m, 0.01, 1.0)
        _check_range("lateral_offset_m", self.lateral_offset_m, -10.0, 10.0)
        _check_range("heading_rad", self.heading_rad, -1.2, 1.2)
        for name in ("left_line", "right_line", "outer_left_line"):
            if getattr(self, name) not in LINE_TYPES:
                raise SceneError("RoadScene.%s must be one of %s, got %r" % (name, LINE_TYPES, getattr(self, name)))
        _check_range("dash_m", self.dash_m, 0.05, 100.0)
        _check_range("gap_m", self.gap_m, 0.0, 100.0)
        for name in ("asphalt_brightness", "paint_brightness"):
            _check_range(name, getattr(self, name), 0.0, 255.0)
        _check_range("asphalt_texture", self.asphalt_texture, 0.0, 100.0)
        _check_range("shadow_strength", self.shadow_strength, 0.0, 1.0)
        _check_range("paint_wear", self.paint_wear, 0.0, 1.0)
        for name in ("glare", "headlights"):
            if not isinstance(getattr(self, name), bool):
                raise SceneError("RoadScene.%s must be a bool, got %r" % (name, getattr(self, name)))
        _check_range("noise_sigma", self.noise_sigma, 0.0, 100.0)
        _check_range("blur_px", self.blur_px, 0.0, 20.0)
        for name, lo, hi in (("shadows", 0, 20), ("shadow_bars", 0, 20), ("specular", 0, 10), ("clutter", 0, 50),
                             ("width", 16, 4096), ("height", 16, 4096)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise SceneError("RoadScene.%s must be an int, got %r" % (name, value))
            _check_range(name, value, lo, hi)
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise SceneError("RoadScene.seed must be a non-negative int, got %r" % (self.seed,))
        _check_range("camera_height_m", self.camera_height_m, 0.05, 100.0)
        _check_range("camera_pitch_deg", self.camera_pitch_deg, 0.5, 89.5)
        _check_range("focal_px", self.focal_px, 1.0, 1e5)
        # Offset curves of a circle are circles only while |curvature * offset| < 1; keep a margin.
        # The vehicle must also stay on the near side of the curve's centre.
        reach = self.lane_width_m * (1.5 if self.outer_left_line != "none" else 0.5) + self.line_width_m
        reach = max(reach, abs(self.lateral_offset_m) + 0.5)
        if abs(self.curvature_1pm) * reach >= 0.95:
            raise SceneError("RoadScene.curvature_1pm=%r is too sharp for a %.2f m lane at %.2f m offset "
                             "(|curvature| must be < %.3f)"
                             % (self.curvature_1pm, self.lane_width_m, self.lateral_offset_m, 0.95 / reach))

    @property
    def cx(self) -> float:
        """Principal point x (px)."""
        return (self.width - 1) / 2.0 if self.cx_px is None else float(self.cx_px)

    @property
    def cy(self) -> float:
        """Principal point y (px)."""
        return (self.height - 1) / 2.0 if self.cy_px is None else float(self.cy_px)

    def replace(self, **changes: Any) -> "RoadScene":
        return dataclasses.replace(self, **changes)

    def mirrored(self) -> "RoadScene":
        """The left-right mirror image of this scene (exact only with the default centred ``cx_px``)."""
        if self.outer_left_line != "none":
            raise SceneError("a scene with an outer_left_line has no mirror image in this model")
        return self.replace(lateral_offset_m=-self.lateral_offset_m, heading_rad=-self.heading_rad,
                            curvature_1pm=-self.curvature_1pm, left_line=self.right_line,
                            right_line=self.left_line,
                            cx_px=None if self.cx_px is None else self.width - 1 - self.cx_px)


def _check_range(name: str, value: float, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise SceneError("RoadScene.%s=%r is outside [%g, %g]" % (name, value, lo, hi))


@dataclass(frozen=True, eq=False)  # holds arrays: equality would be ambiguous
class SynthFrame:
    """A rendered frame and its analytic ground truth.

    Attributes:
        image: ``(H, W, 3) uint8`` BGR.
        center_x: ``(H,) float64`` true lane-centre x (px) at each row, NaN where the row sees no
            ground or the lane does not reach that row.  Values may lie outside ``[0, W)``.
        left_x, right_x: ``(H,) float64`` true x (px) of the left/right line centres, same rules;
            given for every row the geometry reaches, painted there or not.
        left_painted, right_painted: ``(H,) bool`` the line has paint at that row (not "none",
            not in a dash gap) and its centre lies inside the image.
        row_distance_m: ``(H,) float64`` ground distance ahead of the camera foot point seen by
            each row (m), NaN above the horizon.
        scene: the scene rendered.
    """

    image: np.ndarray
    center_x: np.ndarray
    left_x: np.ndarray
    right_x: np.ndarray
    left_painted: np.ndarray
    right_painted: np.ndarray
    row_distance_m: np.ndarray
    scene: RoadScene


# --------------------------------------------------------------------------
# Camera geometry
# --------------------------------------------------------------------------

def _row_rays(scene: RoadScene) -> Tuple[np.ndarray, np.ndarray]:
    """Per row: ray length scale ``t`` (m per unit normalised ray) and forward distance (m).

    A ray through pixel (u, v) is ``((u - cx) / f, (v - cy) / f, 1)`` in the camera
    frame; it meets the ground at ``t = h / (sin(pitch) + cos(pitch) * b)`` with
    ``b = (v - cy) / f``, forward ``t * (cos(pitch) - sin(pitch) * b)`` and lateral
    (right) ``t * (u - cx) / f``.  Rows at or above the horizon get NaN.
    """
    pitch = math.radians(scene.camera_pitch_deg)
    s, c = math.sin(pitch), math.cos(pitch)
    b = (np.arange(scene.height, dtype=np.float64) - scene.cy) / scene.focal_px
    den = s + c * b
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(den > 0, scene.camera_height_m / den, np.nan)
    forward = t * (c - s * b)
    far = ~(forward <= MAX_RANGE_M)
    t[far] = np.nan
    forward[far] = np.nan
    return t, forward


def row_ground_distance(scene: RoadScene) -> np.ndarray:
    """``(H,) float64`` forward ground distance (m, from the camera foot point) per row; NaN above the horizon."""
    return _row_rays(scene)[1]


def ground_to_image(scene: RoadScene, forward_m: Any, right_m: Any) -> Tuple[np.ndarray, np.ndarray]:
    """Project ground points (vehicle frame) to pixels.

    Args:
        scene: gives the camera.
        forward_m: distance ahead of the camera foot point (m), array-like.
        right_m: distance to the right (m), array-like of the same shape.

    Returns:
        ``(u, v)`` float64 pixel coordinates; points behind the camera plane get NaN.
    """
    pitch = math.radians(scene.camera_pitch_deg)
    s, c = math.sin(pitch), math.cos(pitch)
    fwd = np.asarray(forward_m, dtype=np.float64)
    right = np.asarray(right_m, dtype=np.float64)
    z = fwd * c + scene.camera_height_m * s
    y = scene.camera_height_m * c - fwd * s
    with np.errstate(divide="ignore", invalid="ignore"):
        zz = np.where(z > 1e-6, z, np.nan)
        return scene.cx + scene.focal_px * right / zz, scene.cy + scene.focal_px * y / zz


def _lane_to_vehicle(scene: RoadScene, qx: Any, qy: Any) -> Tuple[np.ndarray, np.ndarray]:
    """Lane-frame cartesian (x along the lane at the vehicle, y left) -> vehicle (forward, right)."""
    psi, d = scene.heading_rad, scene.lateral_offset_m
    cp, sp = math.cos(psi), math.sin(psi)
    qx, qy = np.asarray(qx, dtype=np.float64), np.asarray(qy, dtype=np.float64)
    forward = cp * qx + sp * (qy - d)
    left = -sp * qx + cp * (qy - d)
    return forward, -left


def _lane_point(scene: RoadScene, sigma: Any, e: Any) -> Tuple[np.ndarray, np.ndarray]:
    """Lane coordinates (arc length along the centre line, lateral offset + left) -> lane cartesian."""
    k = scene.curvature_1pm
    sigma, e = np.asarray(sigma, dtype=np.float64), np.asarray(e, dtype=np.float64)
    if abs(k) < 1e-9:
        return sigma, e
    phi = k * sigma
    radius = 1.0 / k - e
    return radius * np.sin(phi), 1.0 / k - radius * np.cos(phi)


def _line_offsets(scene: RoadScene) -> List[Tuple[float, str]]:
    w = scene.lane_width_m
    return [(0.5 * w, scene.left_line), (-0.5 * w, scene.right_line), (1.5 * w, scene.outer_left_line)]


# --------------------------------------------------------------------------
# Ground truth
# --------------------------------------------------------------------------

def _row_crossing(scene: RoadScene, t: np.ndarray, forward: np.ndarray, e: float
                  ) -> Tuple[np.ndarray, np.ndarray]:
    """x (px) and centre-line arc length (m) where the lane line at lateral offset ``e`` crosses each row.

    Each row sees the ground line ``forward = const``.  Straight lane: solve the
    line equation for the lateral position.  Curved lane: the line is a circle of
    radius ``R = 1/k - e`` about (0, 1/k) in the lane frame; with the lane angle phi
    the forward coordinate is ``R sin(phi - psi) + sin(psi) (1/k - d)``, and the
    near (forward-running) branch is ``phi - psi = asin(...)``.
    """
    psi, d, k = scene.heading_rad, scene.lateral_offset_m, scene.curvature_1pm
    cp, sp = math.cos(psi), math.sin(psi)
    if abs(k) < 1e-9:
        left = (e - d - sp * forward) / cp
        sigma = cp * forward - sp * left
    else:
        radius = 1.0 / k - e
        ratio = (forward - sp * (1.0 / k - d)) / radius
        with np.errstate(invalid="ignore"):
            rel = np.where(np.abs(ratio) <= 1.0, np.arcsin(np.clip(ratio, -1.0, 1.0)), np.nan)
        phi = psi + rel
        left = cp * (1.0 / k - d) - radius * np.cos(rel)
        sigma = phi / k
    x = scene.cx + scene.focal_px * (-left) / t
    return x, sigma


def _dash_on(scene: RoadScene, sigma: np.ndarray) -> np.ndarray:
    period = scene.dash_m + scene.gap_m
    with np.errstate(invalid="ignore"):
        return np.mod(sigma - scene.dash_phase_m, period) < scene.dash_m


def _ground_truth(scene: RoadScene, t: np.ndarray, forward: np.ndarray):
    w = scene.lane_width_m
    center_x, _ = _row_crossing(scene, t, forward, 0.0)
    out = [center_x]
    for e, kind in ((0.5 * w, scene.left_line), (-0.5 * w, scene.right_line)):
        x, sigma = _row_crossing(scene, t, forward, e)
        inside = np.isfinite(x) & (x >= -0.5) & (x <= scene.width - 0.5)
        if kind == "none":
            painted = np.zeros(scene.height, dtype=bool)
        elif kind == "dashed":
            painted = inside & _dash_on(scene, sigma)
        else:
            painted = inside
        out.extend([x, painted])
    return out


# --------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------

def _lane_coords(scene: RoadScene, tr: np.ndarray, fr: np.ndarray, ci: np.ndarray
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lane coordinates of ground pixels: lateral offset e (m, + left), lane-frame qx, qy (m).

    ``tr``/``fr`` are the pixels' row ray scale and forward distance, ``ci`` their column.
    ``e`` uses the stable form ``(2 qy - k (qx^2 + qy^2)) / (1 + |k| rho)`` (rho = distance
    to the circle centre), exact for k = 0 as well.
    """
    psi, d, k = scene.heading_rad, scene.lateral_offset_m, scene.curvature_1pm
    cp, sp = math.cos(psi), math.sin(psi)
    left = -tr * (ci - scene.cx) / scene.focal_px
    qx = cp * fr - sp * left
    qy = d + sp * fr + cp * left
    if abs(k) < 1e-9:
        return qy, qx, qy
    n = np.sqrt((k * qx) ** 2 + (1.0 - k * qy) ** 2)
    return (2.0 * qy - k * (qx * qx + qy * qy)) / (1.0 + n), qx, qy


def _paint_coverage(scene: RoadScene, t: np.ndarray, forward: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``(n_rows, W) float32`` anti-aliased paint coverage in [0, 1] of the lane lines on the ground rows.

    Sparse: on each row a line can only cover the interval between the crossings
    of its two edges (the inner edge replaced by the row's point level with the
    circle centre when the row passes the inner edge's apex); only those pixels
    are evaluated exactly.  The soft edge is one pixel footprint wide.
    """
    psi, k = scene.heading_rad, scene.curvature_1pm
    cp, sp = math.cos(psi), math.sin(psi)
    h, w = rows.size, scene.width
    coverage = np.zeros((h, w), dtype=np.float32)
    if h == 0:
        return coverage
    tr, fr = t[rows], forward[rows]
    foot = tr / scene.focal_px  # m per pixel across the row
    ffoot = np.maximum(np.abs(np.gradient(fr)), 1e-3) if h > 1 else np.ones(1)  # m per pixel along the ground
    half = 0.5 * scene.line_width_m
    cols = np.arange(w, dtype=np.float64)
    if abs(k) >= 1e-9:
        # The valid half-plane ends at the vehicle-frame lateral position of the circle centre (0, 1/k).
        _, centre_right = _lane_to_vehicle(scene, 0.0, 1.0 / k)
        u_centre = scene.cx + scene.focal_px * float(centre_right) / tr
    for offset, kind in _line_offsets(scene):
        if kind == "none":
            continue
        xa, _ = _row_crossing(scene, tr, fr, offset + half + foot)
        xb, _ = _row_crossing(scene, tr, fr, offset - half - foot)
        if abs(k) >= 1e-9:
            xa = np.where(np.isfinite(xa) | ~np.isfinite(xb), xa, u_centre)
            xb = np.where(np.isfinite(xb) | ~np.isfinite(xa), xb, u_centre)
        ok = np.isfinite(xa) & np.isfinite(xb)
        lo = np.where(ok, np.floor(np.minimum(xa, xb)) - 1.0, np.inf)
        hi = np.where(ok, np.ceil(np.maximum(xa, xb)) + 1.0, -np.inf)
        ri, ci = np.nonzero((cols[None, :] >= lo[:, None]) & (cols[None, :] <= hi[:, None]))
        if ri.size == 0:
            continue
        e, qx, qy = _lane_coords(scene, tr[ri], fr[ri], ci.astype(np.float64))
        cov = np.clip((half - np.abs(e - offset)) / foot[ri] + 0.5, 0.0, 1.0)
        if abs(k) >= 1e-9:
            # Forward-running branch only: cos(lane tangent angle - heading) > 0, without trigonometry.
            cov *= ((1.0 - k * qy) * cp + k * qx * sp) > 0.0
        if kind == "dashed" and scene.gap_m > 0.0:
            sigma = qx if abs(k) < 1e-9 else np.arctan2(k * qx, 1.0 - k * qy) / k
            period = scene.dash_m + scene.gap_m
            m = np.mod(sigma - scene.dash_phase_m, period)
            # Signed distance (m) to the nearest dash end: + inside a dash, - in a gap.
            end = np.where(m < scene.dash_m, np.minimum(m, scene.dash_m - m), -np.minimum(m - scene.dash_m, period - m))
            cov *= np.clip(end / ffoot[ri] + 0.5, 0.0, 1.0)
        coverage[ri, ci] = np.maximum(coverage[ri, ci], cov.astype(np.float32))
    return coverage


def _polygon_px(scene: RoadScene, forward: np.ndarray, right: np.ndarray) -> Optional[np.ndarray]:
    u, v = ground_to_image(scene, forward, right)
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        return None
    pts = np.stack([np.clip(u, -1e5, 1e5), np.clip(v, -1e5, 1e5)], axis=1)
    return np.round(pts * 16.0).astype(np.int32)  # 4 fractional bits for cv2.fillPoly(shift=4)


def _shadow_multiplier(scene: RoadScene, rng: np.random.Generator) -> Optional[np.ndarray]:
    if scene.shadows == 0 or scene.shadow_strength == 0.0:
        return None
    mask = np.zeros((scene.height, scene.width), dtype=np.uint8)
    angles = np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)
    for _ in range(scene.shadows):
        f0 = rng.uniform(1.5, 14.0)
        r0 = rng.uniform(-4.0, 4.0)
        # A blob: a circle with a few random low harmonics (a tree crown), then stretched.
        wobble = np.ones_like(angles)
        for harmonic in (2, 3, 5, 7):
            wobble += rng.uniform(0.0, 0.5 / harmonic) * np.cos(harmonic * angles + rng.uniform(0.0, 2.0 * math.pi))
        radius = rng.uniform(0.6, 2.5) * wobble
        stretch = rng.uniform(0.6, 1.6)
        pts = _polygon_px(scene, f0 + radius * np.sin(angles) * stretch, r0 + radius * np.cos(angles))
        if pts is not None:
            cv2.fillPoly(mask, [pts], 255, lineType=cv2.LINE_AA, shift=4)
    soft = cv2.GaussianBlur(mask, (0, 0), 2.0).astype(np.float32) * (scene.shadow_strength / 255.0)
    return 1.0 - soft


def _shadow_bar_multiplier(scene: RoadScene, rng: np.random.Generator) -> Optional[np.ndarray]:
    """``(H, W) float32`` light left by hard-edged shadow bands across the road, or None without any."""
    if scene.shadow_bars == 0 or scene.shadow_strength == 0.0:
        return None
    mask = np.zeros((scene.height, scene.width), dtype=np.uint8)
    # Placed on the ground the lower 60 % of the image sees (where detectors look), 10-35 % of its depth wide.
    forward = row_ground_distance(scene)
    near = float(np.nanmin(forward)) if np.isfinite(forward).any() else 1.0
    far = forward[int(0.4 * scene.height)]
    far = float(far) if np.isfinite(far) else near + 10.0
    for _ in range(scene.shadow_bars):
        f0 = rng.uniform(near, far)
        half = 0.5 * rng.uniform(0.1, 0.35) * (far - near)
        angle = math.radians(rng.uniform(-50.0, 50.0))  # from square across the road
        # Along the bar (lateral direction, rotated) +-12 m; across it +-half; corners kept in front.
        ux, uy = math.sin(angle), math.cos(angle)  # bar direction in (forward, right)
        corners = [(-12.0, -half), (12.0, -half), (12.0, half), (-12.0, half)]
        fwd = np.array([f0 + a * ux - b * uy for a, b in corners])
        right = np.array([a * uy + b * ux for a, b in corners])
        fwd = np.maximum(fwd, 0.3)
        pts = _polygon_px(scene, fwd, right)
        if pts is not None:
            cv2.fillPoly(mask, [pts], 255, lineType=cv2.LINE_AA, shift=4)
    return 1.0 - mask.astype(np.float32) * np.float32(scene.shadow_strength / 255.0)


def _wear_multiplier(scene: RoadScene, rng: np.random.Generator, n_rows: int) -> np.ndarray:
    """``(n_rows, W) float32`` share of the paint's contrast left by wear: patches of 10-40 px, some bare."""
    noise = rng.uniform(0.0, 1.0, size=(max(2, n_rows // 12), max(2, scene.width // 12))).astype(np.float32)
    noise = cv2.resize(noise, (scene.width, n_rows), interpolation=cv2.INTER_CUBIC)
    worn = np.clip(1.8 * noise - 0.4, 0.0, 1.0)
    return 1.0 - np.float32(scene.paint_wear) * worn


def _specular(scene: RoadScene, rng: np.random.Generator, r0: int) -> np.ndarray:
    """``(H, W) float32`` additive specular reflections of a low sun on a wet road (below row ``r0``)."""
    h, w = scene.height, scene.width
    out = np.zeros((h, w), dtype=np.float32)
    yy = np.arange(h, dtype=np.float32)[:, None]
    xx = np.arange(w, dtype=np.float32)[None, :]
    for _ in range(scene.specular):
        gu = rng.uniform(0.15, 0.85) * w
        gv = r0 + rng.uniform(0.2, 0.8) * (h - r0)
        sx = rng.uniform(0.1, 0.18) * w
        sy = rng.uniform(0.15, 0.3) * h
        amp = rng.uniform(220.0, 320.0)
        out += amp * np.exp(-0.5 * ((yy - gv) / sy) ** 2) * np.exp(-0.5 * ((xx - gu) / sx) ** 2)
    return out


def headlight_light(scene: RoadScene) -> np.ndarray:
    """``(H, W) float32`` share of the daylight brightness at night (0-1): :data:`NIGHT_AMBIENT` plus the
    headlight beams on the ground rows, full up to :data:`HEADLIGHT_FULL_M` ahead, then falling with the
    square of the distance, and sideways as a Gaussian widening with the distance."""
    t, forward = _row_rays(scene)
    h, w = scene.height, scene.width
    light = np.full((h, w), NIGHT_AMBIENT, dtype=np.float32)
    rows = np.nonzero(np.isfinite(t))[0]
    if rows.size:
        fr = forward[rows][:, None]
        lateral = t[rows][:, None] * (np.arange(w, dtype=np.float64)[None, :] - scene.cx) / scene.focal_px
        along = np.minimum(1.0, (HEADLIGHT_FULL_M / np.maximum(fr, 1e-3)) ** 2)
        across = np.exp(-0.5 * (lateral / (HEADLIGHT_SPREAD * fr + 1.0)) ** 2)
        light[rows] = (NIGHT_AMBIENT + (1.0 - NIGHT_AMBIENT) * along * across).astype(np.float32)
    return light


def _clutter_mask(scene: RoadScene, rng: np.random.Generator) -> Optional[np.ndarray]:
    if scene.clutter == 0:
        return None
    mask = np.zeros((scene.height, scene.width), dtype=np.uint8)
    w = scene.lane_width_m
    lines = [0.5 * w, -0.5 * w] + ([1.5 * w] if scene.outer_left_line != "none" else [])
    k = scene.curvature_1pm
    for _ in range(scene.clutter):
        for _attempt in range(20):
            e_c = rng.uniform(-0.5 * w - 3.0, 0.5 * w + 3.0)
            length = rng.uniform(0.4, 2.5)
            width = rng.uniform(0.1, 0.25)
            # Keep the whole mark (half its diagonal) 0.35 m from every line centre.
            if all(abs(e_c - e) > 0.35 + 0.5 * math.hypot(length, width) + 0.5 * scene.line_width_m for e in lines):
                break
        else:
            continue
        if abs(k) * abs(e_c) >= 0.9:
            continue
        s_c = rng.uniform(1.0, 16.0)
        angle = rng.uniform(0.0, math.pi)
        ca, sa = math.cos(angle), math.sin(angle)
        corners = np.array([[-length, -width], [length, -width], [length, width], [-length, width]]) * 0.5
        ds = corners[:, 0] * ca - corners[:, 1] * sa
        de = corners[:, 0] * sa + corners[:, 1] * ca
        qx, qy = _lane_point(scene, s_c + ds, e_c + de)
        forward, right = _lane_to_vehicle(scene, qx, qy)
        pts = _polygon_px(scene, forward, right)
        if pts is not None:
            cv2.fillPoly(mask, [pts], 255, lineType=cv2.LINE_AA, shift=4)
    return mask


def _asphalt(scene: RoadScene, rng: np.random.Generator, n_rows: int) -> np.ndarray:
    """``(n_rows, W) float32`` asphalt: 2-px grain plus 40-px blotches (drawn at low resolution: cheap)."""
    base = np.full((n_rows, scene.width), scene.asphalt_brightness, dtype=np.float32)
    if scene.asphalt_texture > 0.0 and n_rows > 0:
        grain = rng.standard_normal(((n_rows + 1) // 2, (scene.width + 1) // 2), dtype=np.float32)
        grain = cv2.resize(grain, (scene.width, n_rows), interpolation=cv2.INTER_LINEAR)
        blotch = rng.standard_normal((max(2, n_rows // 40), max(2, scene.width // 40)), dtype=np.float32)
        blotch = cv2.resize(blotch, (scene.width, n_rows), interpolation=cv2.INTER_CUBIC)
        base += scene.asphalt_texture * (0.8 * grain + 0.8 * blotch)
    return base


def render_road(scene: RoadScene) -> SynthFrame:
    """Render one road frame and its analytic ground truth.

    Steps: ground rays per row -> lane-frame coordinates per pixel -> anti-aliased
    paint coverage of the lines -> asphalt texture, clutter marks, shadows, glare ->
    optical blur -> sensor noise -> ``uint8``.  Rows above the horizon are sky.
    All randomness comes from ``scene.seed``, so a scene always renders the same bytes.

    Args:
        scene: what to draw.

    Returns:
        A :class:`SynthFrame` (image ``(H, W, 3) uint8`` BGR plus per-row ground truth).
    """
    rng = np.random.default_rng(scene.seed)
    t, forward = _row_rays(scene)
    rows = np.nonzero(np.isfinite(t))[0]
    h, w = scene.height, scene.width

    # Everything is composed in one grey channel (a third of the work) and tinted at the end.
    img = np.full((h, w), _SKY_GREY, dtype=np.float32)
    if rows.size:
        r0 = int(rows[0])  # ground rows are one contiguous block at the bottom
        coverage = _paint_coverage(scene, t, forward, rows)
        asphalt = _asphalt(scene, rng, rows.size)
        clutter = _clutter_mask(scene, rng)
        if clutter is not None:
            np.maximum(coverage, clutter[r0:].astype(np.float32) * np.float32(1.0 / 255.0), out=coverage)
        if scene.paint_wear > 0.0:
            # Wear leaves the markings only part of their contrast over the asphalt; drawn from a
            # stream of its own so scenes without the newer effects keep their bytes.
            coverage *= _wear_multiplier(scene, np.random.default_rng([scene.seed, 1]), rows.size)
        asphalt *= 1.0 - coverage
        road = img[r0:]
        np.add(asphalt, coverage * np.float32(scene.paint_brightness), out=road)
        shadow = _shadow_multiplier(scene, rng)
        if shadow is not None:
            road *= shadow[r0:]
        bars = _shadow_bar_multiplier(scene, np.random.default_rng([scene.seed, 2]))
        if bars is not None:
            road *= bars[r0:]
        if scene.specular:
            img += _specular(scene, np.random.default_rng([scene.seed, 3]), r0)
    if scene.headlights:
        img *= headlight_light(scene)
    if scene.glare:
        gu = rng.uniform(0.2, 0.8) * w
        gv = rng.uniform(0.05, 0.5) * h
        radius = rng.uniform(0.12, 0.25) * w
        amp = rng.uniform(120.0, 200.0)
        yy = ((np.arange(h, dtype=np.float32) - gv) ** 2)[:, None]
        xx = ((np.arange(w, dtype=np.float32) - gu) ** 2)[None, :]
        img += amp * np.exp(-(yy + xx) / np.float32(2.0 * radius * radius))
    if scene.blur_px > 0.0:
        img = cv2.GaussianBlur(img, (0, 0), scene.blur_px)
    if scene.noise_sigma > 0.0:
        # Luminance noise, equal in the three channels.
        img += rng.standard_normal((h, w), dtype=np.float32) * np.float32(scene.noise_sigma)
    np.maximum(img, 0.0, out=img)
    # convertScaleAbs rounds and saturates at 255 (img >= 0, so its abs() is harmless).
    image = cv2.merge([cv2.convertScaleAbs(img, alpha=a) for a in _TINT_BGR])

    center_x, left_x, left_painted, right_x, right_painted = _ground_truth(scene, t, forward)
    return SynthFrame(image=image, center_x=center_x, left_x=left_x, right_x=right_x,
                      left_painted=left_painted, right_painted=right_painted,
                      row_distance_m=forward, scene=scene)


# --------------------------------------------------------------------------
# Scene sets for benchmarks
# --------------------------------------------------------------------------

_KINDS = ("straight", "curve_left", "curve_right", "left_missing", "right_missing", "dashed_centre",
          "clutter", "shadows", "glare", "noise", "sharp_curve", "opposing_lane", "faded", "hard")


def make_scene_set(n: int, seed: int = 0, base: Optional[RoadScene] = None,
                   kinds: Optional[Sequence[str]] = None) -> List[RoadScene]:
    """A varied, reproducible list of scenes (for benchmarks and robustness sweeps).

    Cycles through the kinds straight, curves both ways, one line missing (each
    side), dashed centre line, extraneous marks, shadows, glare, heavy noise and
    blur, a sharp (5 m radius) curve, the opposing lane's far line, faded paint and
    a hard mix, each with a random pose (offset within +-0.4 m, heading within
    +-0.06 rad) and its own seed.

    Args:
        n: number of scenes (>= 0).
        seed: seed of the random poses.
        base: scene whose camera and size the set keeps (default: ``RoadScene()``).
        kinds: subset of the kinds to cycle through (default: all).

    Returns:
        ``n`` scenes; ``make_scene_set(n, s)`` is always the same list.
    """
    if n < 0:
        raise SceneError("make_scene_set needs n >= 0, got %d" % n)
    kinds = tuple(kinds) if kinds is not None else _KINDS
    unknown = [k for k in kinds if k not in _KINDS]
    if unknown or not kinds:
        raise SceneError("unknown scene kinds %s (known: %s)" % (unknown, ", ".join(_KINDS)))
    base = base if base is not None else RoadScene()
    rng = np.random.default_rng(seed)
    scenes = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        pose = dict(lateral_offset_m=float(rng.uniform(-0.4, 0.4)), heading_rad=float(rng.uniform(-0.06, 0.06)),
                    dash_phase_m=float(rng.uniform(0.0, 2.7)), seed=int(rng.integers(0, 2 ** 31 - 1)))
        bend = float(rng.uniform(0.02, 0.1))
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        if kind == "straight":
            changes = {}
        elif kind == "curve_left":
            changes = dict(curvature_1pm=bend)
        elif kind == "curve_right":
            changes = dict(curvature_1pm=-bend)
        elif kind == "left_missing":
            changes = dict(left_line="none", curvature_1pm=side * bend * 0.5)
        elif kind == "right_missing":
            changes = dict(right_line="none", curvature_1pm=side * bend * 0.5)
        elif kind == "dashed_centre":
            changes = dict(left_line="dashed", curvature_1pm=side * bend * 0.5)
        elif kind == "clutter":
            changes = dict(clutter=int(rng.integers(3, 8)))
        elif kind == "shadows":
            changes = dict(shadows=int(rng.integers(2, 6)), shadow_strength=float(rng.uniform(0.4, 0.7)))
        elif kind == "glare":
            changes = dict(glare=True)
        elif kind == "noise":
            changes = dict(noise_sigma=float(rng.uniform(8.0, 15.0)), blur_px=float(rng.uniform(0.8, 1.5)))
        elif kind == "sharp_curve":
            changes = dict(curvature_1pm=side * 0.2, left_line="dashed")
        elif kind == "opposing_lane":
            changes = dict(left_line="dashed", outer_left_line="solid")
        elif kind == "faded":
            changes = dict(paint_brightness=float(rng.uniform(130.0, 165.0)), asphalt_texture=12.0)
        else:  # hard
            changes = dict(left_line="dashed", curvature_1pm=side * bend, clutter=3, shadows=3, glare=True,
                           noise_sigma=6.0, blur_px=0.7)
        scenes.append(base.replace(**pose, **changes))
    return scenes


# --------------------------------------------------------------------------
# Lighting families (the light a fixed white threshold cannot serve)
# --------------------------------------------------------------------------

LIGHTING_FAMILIES = ("overcast", "bright_concrete", "dark_asphalt", "wet_glare", "hard_shadows", "worn_paint",
                     "night")


def lighting_scenes(family: str, n: int, seed: int = 0, base: Optional[RoadScene] = None) -> List[RoadScene]:
    """``n`` reproducible scenes of one lighting family, each with a random pose, bend and line types.

    Families (grey levels of the asphalt A and the paint P before tint, noise and blur):

    * ``overcast``: flat light, low contrast: A 110-135, P = A + 15-40.
    * ``bright_concrete``: A 170-200, P = A + 35-55 (at most 250).
    * ``dark_asphalt``: fresh or dusk asphalt, A 25-45, P 115-170.
    * ``wet_glare``: wet asphalt A 40-60, dull wet paint P 110-150, and one or two broad specular
      reflections of a low sun that saturate the camera.
    * ``hard_shadows``: daylight (A 80-100, P 200-230) with 2-4 hard shadow bands across the road
      taking 50-70 % of the light.
    * ``worn_paint``: P 140-185 on A 85-100 with 50-80 % of the contrast worn off in patches, coarse texture.
    * ``night``: A 60-90, P 200-230 in daylight terms, lit only by the headlights (falling with
      distance), sensor noise 3-5.

    Every scene keeps the camera and size of ``base`` (default ``RoadScene()``).  The lane offset is within
    +-0.35 m, heading +-0.05 rad, curvature +-0.05 1/m, the left line dashed on half the scenes.

    Raises:
        SceneError: an unknown family or ``n < 0``.
    """
    if family not in LIGHTING_FAMILIES:
        raise SceneError("unknown lighting family %r (known: %s)" % (family, ", ".join(LIGHTING_FAMILIES)))
    if n < 0:
        raise SceneError("lighting_scenes needs n >= 0, got %d" % n)
    base = base if base is not None else RoadScene()
    rng = np.random.default_rng([seed, LIGHTING_FAMILIES.index(family)])
    scenes = []
    for _ in range(n):
        u = rng.uniform
        pose = dict(lateral_offset_m=float(u(-0.35, 0.35)), heading_rad=float(u(-0.05, 0.05)),
                    curvature_1pm=float(u(-0.05, 0.05)), dash_phase_m=float(u(0.0, 2.7)),
                    left_line="dashed" if u() < 0.5 else "solid", seed=int(rng.integers(0, 2 ** 31 - 1)))
        if family == "overcast":
            a = float(u(110.0, 135.0))
            look = dict(asphalt_brightness=a, paint_brightness=a + float(u(15.0, 40.0)),
                        asphalt_texture=float(u(3.0, 6.0)), blur_px=0.5)
        elif family == "bright_concrete":
            a = float(u(170.0, 200.0))
            look = dict(asphalt_brightness=a, paint_brightness=min(250.0, a + float(u(35.0, 55.0))),
                        asphalt_texture=float(u(3.0, 6.0)))
        elif family == "dark_asphalt":
            look = dict(asphalt_brightness=float(u(25.0, 45.0)), paint_brightness=float(u(115.0, 170.0)),
                        asphalt_texture=float(u(2.0, 5.0)))
        elif family == "wet_glare":
            look = dict(asphalt_brightness=float(u(40.0, 60.0)), paint_brightness=float(u(110.0, 150.0)),
                        asphalt_texture=3.0, specular=int(rng.integers(1, 3)))
        elif family == "hard_shadows":
            look = dict(asphalt_brightness=float(u(80.0, 100.0)), paint_brightness=float(u(200.0, 230.0)),
                        shadow_bars=int(rng.integers(2, 5)), shadow_strength=float(u(0.5, 0.7)))
        elif family == "worn_paint":
            look = dict(asphalt_brightness=float(u(85.0, 100.0)), paint_brightness=float(u(140.0, 185.0)),
                        paint_wear=float(u(0.5, 0.8)), asphalt_texture=10.0)
        else:  # night
            look = dict(asphalt_brightness=float(u(60.0, 90.0)), paint_brightness=float(u(200.0, 230.0)),
                        headlights=True, noise_sigma=float(u(3.0, 5.0)), asphalt_texture=4.0)
        scenes.append(base.replace(**pose, **look))
    return scenes
