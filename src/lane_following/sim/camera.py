"""Pinhole camera over a flat ground map: the simulator's camera (paper section III-A, Gazelle-Sim style).

The ACTor's lane camera (Gazelle-Sim robot file): 1.5 m ahead of the rear axle, 2.0 m high, pitched 36 deg
down, focal length 440 px, 640x480 at 30 Hz.  With these numbers it sees the ground from about 2.5 m to
17 m ahead of the rear axle (the horizon lies above the image).

Frames (see the simulator interface): world x right / y up (m, map image frame), yaw counter-clockwise from
+x; vehicle x forward / y left / z up, origin at the rear-axle centre on the ground; camera optical frame
x right / y down / z along the optical axis; image ``u`` right, ``v`` down, pixel centres at integers.

Rendering (:class:`GroundRenderer`) maps the ground plane to the image by a homography and samples the map
with ``cv2.warpPerspective`` (bilinear).  A far image row covers many map pixels along the viewing direction
(about 1.5 px across and 10 px along at the top row of the default camera on a 50 px/m map), so sampling the
map directly would alias.  The renderer pre-filters instead, like anisotropic mip-mapping: it keeps a
``cv2.pyrDown`` pyramid of the map, splits the image into bands of rows, picks for each band the pyramid level
whose texels match the across-footprint, and takes ``n`` (a power of two, at most ``max_supersample``)
samples per pixel along the image column, averaged by exact 2:1 halvings (a box filter over the pixel's
footprint).  A warp's cost is set by the destination pixels it computes, not by the size of the source, so
only the visible ground is ever sampled and the map needs no cropping; far rows read the small coarse levels,
which keeps their scattered reads in cache.  Homographies are composed from cached parts per frame (the
level-from-world matrices of the pyramid are fixed); the band layout is cached for the un-jolted camera and
recomputed (about 0.2 ms) for a jolted one.  Rows beyond ``max_range_m`` (and above the horizon) are painted
a plain sky colour; ground beyond the map's edge takes the map's border colour.

Optional radial lens distortion (``k1``, ``k2``, plumb-bob) is applied with ``cv2.remap`` from a cached
fixed-point map after rendering an undistorted image large enough to cover it.

Measured (``lanefollow bench-render``, this 2-core machine under load from other jobs): p50 about 1.6 ms per
640x480 frame on the 50 px/m Lot H replica and on the 93 px/m Lot H photo.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from lane_following.sim.course import GroundMap

SKY_BGR = (230, 208, 186)  # plain pale sky / background above the horizon
_MAX_LEVELS = 7
# Texels per sample along the viewing direction before another sample is added: measured against a 16x
# supersampled reference, 2.0 with 2 samples is within 0.1-0.4 grey levels RMS of 4 samples at 60 % of the cost.
_TARGET_TEXELS = 2.0


class CameraError(ValueError):
    """Invalid camera parameters or pose."""


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise CameraError("%s must be a number, got %r" % (name, value))
    v = float(value)
    if not math.isfinite(v):
        raise CameraError("%s must be finite, got %r" % (name, value))
    return v


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """A forward-looking pinhole camera on the vehicle (defaults: the ACTor's).

    Attributes:
        x_m: mount ahead of the rear axle (m).
        y_m: mount left of the centre line (m).
        z_m: mount height above the ground (m), > 0.
        pitch_deg: downward pitch of the optical axis (deg), -89..89.
        focal_px: focal length (px), > 0 (square pixels).
        width: image width (px), 16..4096.
        height: image height (px), 16..4096.
        k1: radial distortion coefficient (plumb-bob), -1..1.
        k2: radial distortion coefficient (plumb-bob), -1..1.
        rate_hz: frame rate (Hz), > 0 (informational; the simulator decides when to render).
        max_range_m: ground is drawn up to this forward distance from the camera (m), beyond it sky; 1..1000.

    The principal point is the image centre ``(width / 2, height / 2)``.

    Raises:
        CameraError: a value outside its range.
    """

    x_m: float = 1.5
    y_m: float = 0.0
    z_m: float = 2.0
    pitch_deg: float = 36.0
    focal_px: float = 440.0
    width: int = 640
    height: int = 480
    k1: float = 0.0
    k2: float = 0.0
    rate_hz: float = 30.0
    max_range_m: float = 60.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("width", "height"):
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 16 <= int(v) <= 4096:
                    raise CameraError("%s must be an integer in 16..4096 px, got %r" % (f.name, v))
                object.__setattr__(self, f.name, int(v))
            else:
                object.__setattr__(self, f.name, _finite(f.name, v))
        checks = ((self.z_m > 0, "z_m must be > 0 m"), (-89.0 <= self.pitch_deg <= 89.0, "pitch_deg must be -89..89"),
                  (self.focal_px > 0, "focal_px must be > 0 px"), (-1.0 <= self.k1 <= 1.0, "k1 must be -1..1"),
                  (-1.0 <= self.k2 <= 1.0, "k2 must be -1..1"), (self.rate_hz > 0, "rate_hz must be > 0 Hz"),
                  (1.0 <= self.max_range_m <= 1000.0, "max_range_m must be 1..1000 m"))
        for ok, msg in checks:
            if not ok:
                raise CameraError("CameraModel: %s" % msg)
        if self.has_distortion:
            _distortion_limit(self.k1, self.k2, self.max_normalized_radius)

    # ------------------------------------------------------------------ intrinsics

    @property
    def cx(self) -> float:
        return 0.5 * self.width

    @property
    def cy(self) -> float:
        return 0.5 * self.height

    @property
    def has_distortion(self) -> bool:
        return self.k1 != 0.0 or self.k2 != 0.0

    @property
    def max_normalized_radius(self) -> float:
        """Normalised image radius of the image corners (focal lengths)."""
        return math.hypot(self.cx + 0.5, self.cy + 0.5) / self.focal_px

    def K(self) -> np.ndarray:
        """``(3, 3)`` float64 intrinsic matrix."""
        return np.array([[self.focal_px, 0.0, self.cx], [0.0, self.focal_px, self.cy], [0.0, 0.0, 1.0]])

    def camera_info(self) -> Dict[str, Any]:
        """The fields of a sensor_msgs/CameraInfo (plain lists; ``plumb_bob`` distortion).

        Returns:
            ``{width, height, distortion_model, D (5), K (9), R (9), P (12), rate_hz}``.
        """
        k = self.K()
        p = np.hstack([k, np.zeros((3, 1))])
        return {"width": self.width, "height": self.height, "distortion_model": "plumb_bob",
                "D": [self.k1, self.k2, 0.0, 0.0, 0.0], "K": [float(v) for v in k.ravel()],
                "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], "P": [float(v) for v in p.ravel()],
                "rate_hz": self.rate_hz}

    # ------------------------------------------------------------------ extrinsics

    def rotation(self, pitch_jolt_rad: float = 0.0, roll_jolt_rad: float = 0.0) -> np.ndarray:
        """Camera axes in the vehicle frame.

        Args:
            pitch_jolt_rad: extra body pitch (rad), positive nose down (the camera looks further down).
            roll_jolt_rad: body roll about the vehicle x axis (rad), positive right side down.

        Returns:
            ``(3, 3)`` float64 whose rows are the camera x (right), y (down) and z (optical axis) axes
            expressed in the vehicle frame, i.e. ``p_cam = R @ p_vehicle``.
        """
        p = math.radians(self.pitch_deg) + float(pitch_jolt_rad)
        cp, sp = math.cos(p), math.sin(p)
        base = np.array([[0.0, -1.0, 0.0],  # right
                         [-sp, 0.0, -cp],  # down
                         [cp, 0.0, -sp]])  # forward, pitched down
        r = float(roll_jolt_rad)
        if r == 0.0:
            return base
        cr, sr = math.cos(r), math.sin(r)
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        return base @ rx.T

    def vehicle_from_world(self, pose: Sequence[float]) -> np.ndarray:
        """``(3, 3)`` homogeneous 2-D transform world ``(x, y, 1)`` -> camera-relative ground point in the
        vehicle frame ``(x_v - x_m, y_v - y_m, 1)``."""
        x, y, yaw = _pose(pose)
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[c, s, -c * x - s * y - self.x_m],
                         [-s, c, s * x - c * y - self.y_m],
                         [0.0, 0.0, 1.0]])

    def image_from_vehicle_ground(self, pitch_jolt_rad: float = 0.0, roll_jolt_rad: float = 0.0,
                                  K: Optional[np.ndarray] = None) -> np.ndarray:
        """``(3, 3)`` homography: camera-relative ground point ``(dx, dy, 1)`` (vehicle frame, m) -> ideal
        (undistorted) homogeneous pixel."""
        R = self.rotation(pitch_jolt_rad, roll_jolt_rad)
        # p_cam = R @ (dx, dy, -z): the ground plane's columns are R[:, 0], R[:, 1] and -z * R[:, 2].
        M = np.column_stack([R[:, 0], R[:, 1], -self.z_m * R[:, 2]])
        return (self.K() if K is None else K) @ M

    def homography(self, pose: Sequence[float], pitch_jolt_rad: float = 0.0, roll_jolt_rad: float = 0.0) -> np.ndarray:
        """``(3, 3)`` float64: world ground point ``(x, y, 1)`` (m) -> ideal homogeneous pixel."""
        return self.image_from_vehicle_ground(pitch_jolt_rad, roll_jolt_rad) @ self.vehicle_from_world(pose)

    def project_world(self, pose: Sequence[float], points_xy: np.ndarray, pitch_jolt_rad: float = 0.0,
                      roll_jolt_rad: float = 0.0) -> np.ndarray:
        """Project ground points into the image (with lens distortion when configured).

        Args:
            pose: vehicle ``(x, y, yaw)`` (m, m, rad), rear-axle centre.
            points_xy: ``(N, 2)`` ground points in the world frame (m).
            pitch_jolt_rad, roll_jolt_rad: body jolts, see :meth:`rotation`.

        Returns:
            ``(N, 2)`` float64 pixels ``(u, v)``; NaN for points behind the camera or at/above the horizon.
            Points outside the image are returned unclipped.
        """
        q = np.asarray(points_xy, dtype=np.float64)
        if q.ndim == 1 and q.shape[0] == 2:
            q = q.reshape(1, 2)
        if q.ndim != 2 or q.shape[1] != 2:
            raise CameraError("points_xy must have shape (N, 2), got %s" % (q.shape,))
        H = self.homography(pose, pitch_jolt_rad, roll_jolt_rad)
        h = np.column_stack([q, np.ones(len(q))]) @ H.T
        out = np.full((len(q), 2), np.nan)
        ok = h[:, 2] > 1e-9
        out[ok] = h[ok, :2] / h[ok, 2:3]
        if self.has_distortion:
            out[ok] = self.distort_pixels(out[ok])
        return out

    def distort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Ideal pixels ``(N, 2)`` -> distorted pixels (plumb-bob radial ``k1``, ``k2``)."""
        f, cx, cy = self.focal_px, self.cx, self.cy
        x = (uv[:, 0] - cx) / f
        y = (uv[:, 1] - cy) / f
        r2 = x * x + y * y
        g = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
        return np.column_stack([x * g * f + cx, y * g * f + cy])

    def undistort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(N, 2)`` -> ideal pixels (Newton iterations on the radius)."""
        f, cx, cy = self.focal_px, self.cx, self.cy
        x = (np.asarray(uv[:, 0], np.float64) - cx) / f
        y = (np.asarray(uv[:, 1], np.float64) - cy) / f
        rd = np.hypot(x, y)
        ru = _undistort_radius(rd, self.k1, self.k2)
        scale = np.where(rd > 1e-12, ru / np.maximum(rd, 1e-12), 1.0)
        return np.column_stack([x * scale * f + cx, y * scale * f + cy])


def _pose(pose: Sequence[float]) -> Tuple[float, float, float]:
    try:
        vals = [float(v) for v in pose]
    except (TypeError, ValueError):
        raise CameraError("pose must be (x, y, yaw) numbers, got %r" % (pose,)) from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise CameraError("pose must be three finite numbers (x m, y m, yaw rad), got %r" % (pose,))
    return vals[0], vals[1], vals[2]


def _distortion_limit(k1: float, k2: float, rd_needed: float) -> float:
    """Largest undistorted radius where ``r (1 + k1 r^2 + k2 r^4)`` still increases; raises if the image
    corners (distorted radius ``rd_needed``) lie beyond the fold."""
    r = np.linspace(0.0, 20.0, 20001)
    deriv = 1.0 + 3.0 * k1 * r ** 2 + 5.0 * k2 * r ** 4
    bad = np.flatnonzero(deriv <= 0.0)
    r_fold = float(r[bad[0]]) if len(bad) else float(r[-1])
    rd_fold = r_fold * (1.0 + k1 * r_fold ** 2 + k2 * r_fold ** 4)
    if rd_fold < rd_needed:
        raise CameraError("distortion k1=%g, k2=%g folds the image inside its corners (radius %.3f < %.3f "
                          "focal lengths)" % (k1, k2, rd_fold, rd_needed))
    return r_fold


def _undistort_radius(rd: np.ndarray, k1: float, k2: float) -> np.ndarray:
    ru = rd.copy()
    for _ in range(30):
        r2 = ru * ru
        fval = ru * (1.0 + k1 * r2 + k2 * r2 * r2) - rd
        deriv = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2
        ru = ru - fval / np.maximum(deriv, 1e-6)
        ru = np.maximum(ru, 0.0)
    return ru


# --------------------------------------------------------------------------
# Renderer
# --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Band:
    """Rows ``[v0, v1)`` of the (virtual) image rendered from pyramid ``level`` with ``n`` samples per pixel
    along the column."""

    v0: int
    v1: int
    level: int
    n: int


class GroundRenderer:
    """Renders camera frames of a flat ground map.

    Args:
        ground: the top-down map.
        camera: the camera.
        sky_bgr: colour above the horizon / beyond ``camera.max_range_m``.
        max_supersample: most samples per pixel along an image column (1, 2, 4 or 8); 1 = plain mip-mapping.

    Raises:
        CameraError: bad ``max_supersample``.
    """

    def __init__(self, ground: GroundMap, camera: Optional[CameraModel] = None,
                 sky_bgr: Tuple[int, int, int] = SKY_BGR, max_supersample: int = 2) -> None:
        if max_supersample not in (1, 2, 4, 8):
            raise CameraError("max_supersample must be 1, 2, 4 or 8, got %r" % (max_supersample,))
        if not isinstance(ground, GroundMap):
            raise CameraError("ground must be a GroundMap, got %s" % type(ground).__name__)
        self.ground = ground
        self.camera = camera if camera is not None else CameraModel()
        self.sky_bgr = tuple(int(c) for c in sky_bgr)
        self.max_supersample = int(max_supersample)
        self._background = tuple(float(c) for c in ground.background_bgr)
        self._levels = [ground.image]  # type: List[np.ndarray]
        while len(self._levels) < _MAX_LEVELS and min(self._levels[-1].shape[:2]) >= 32:
            self._levels.append(cv2.pyrDown(self._levels[-1]))
        # Level k pixel a has its centre at level-0 coordinate 2^k a + (2^k - 1) / 2.
        self._world_from_level = []  # type: List[np.ndarray]
        for k in range(len(self._levels)):
            s = float(1 << k)
            self._world_from_level.append(ground.world_from_pixel_matrix @ np.array(
                [[s, 0.0, 0.5 * (s - 1.0)], [0.0, s, 0.5 * (s - 1.0)], [0.0, 0.0, 1.0]]))
        self._level_from_world = [np.linalg.inv(m) for m in self._world_from_level]
        self._setup_virtual_canvas()
        self._layout0 = self._layout(0.0, 0.0)
        self._scratch = {}  # type: Dict[Tuple[int, int], np.ndarray]

    # ------------------------------------------------------------------ set-up

    def _setup_virtual_canvas(self) -> None:
        cam = self.camera
        self._dist_maps = None  # type: Optional[Tuple[np.ndarray, np.ndarray]]
        if not cam.has_distortion:
            self._vw, self._vh, self._vcx, self._vcy = cam.width, cam.height, cam.cx, cam.cy
        else:
            vv, uu = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
            ideal = cam.undistort_pixels(np.column_stack([uu.ravel(), vv.ravel()]))
            lo = np.floor(ideal.min(axis=0)) - 1.0
            hi = np.ceil(ideal.max(axis=0)) + 2.0
            # Bound the ideal canvas (strong barrel distortion maps corners far out): 3x the image each way.
            lo = np.maximum(lo, [-cam.width, -cam.height])
            hi = np.minimum(hi, [2.0 * cam.width, 2.0 * cam.height])
            self._vw, self._vh = int(hi[0] - lo[0]), int(hi[1] - lo[1])
            self._vcx, self._vcy = cam.cx - lo[0], cam.cy - lo[1]
            mx = (ideal[:, 0] - lo[0]).reshape(cam.height, cam.width).astype(np.float32)
            my = (ideal[:, 1] - lo[1]).reshape(cam.height, cam.width).astype(np.float32)
            self._dist_maps = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        self._K_virtual = np.array([[cam.focal_px, 0.0, self._vcx], [0.0, cam.focal_px, self._vcy],
                                    [0.0, 0.0, 1.0]])

    def _ground_points(self, us: np.ndarray, vs: np.ndarray, pitch: float, roll: float) -> Tuple[np.ndarray, ...]:
        """Vehicle-frame camera-relative ground hits ``(dx, dy)`` of virtual pixels, and a validity mask."""
        cam = self.camera
        R = cam.rotation(pitch, roll)
        rays_cam = np.stack([(us - self._vcx) / cam.focal_px, (vs - self._vcy) / cam.focal_px,
                             np.ones_like(us)], axis=-1)
        rays = rays_cam @ R  # vehicle frame (R rows are camera axes)
        down = -rays[..., 2]
        ok = down > 1e-9
        t = np.where(ok, cam.z_m / np.where(ok, down, 1.0), np.nan)
        dx, dy = rays[..., 0] * t, rays[..., 1] * t
        ok &= dx <= cam.max_range_m
        return dx, dy, ok

    def _layout(self, pitch: float, roll: float) -> List[Band]:
        """Bands of rows with their pyramid level and supersampling, for the given body jolt."""
        ppm = self.ground.pixels_per_meter
        v = np.arange(self._vh, dtype=np.float64)
        cols = np.array([0.0, self._vcx, self._vw - 1.0])
        du = np.array([-0.5, 0.5, 0.0, 0.0])[:, None, None]
        dv = np.array([0.0, 0.0, -0.5, 0.5])[:, None, None]
        us = np.broadcast_to(cols[None, :, None] + du, (4, 3, self._vh))
        vs = np.broadcast_to(v[None, None, :] + dv, (4, 3, self._vh))
        x, y, ok = self._ground_points(us, vs, pitch, roll)  # (4 offsets, 3 columns, rows)
        both = ok.all(axis=0)
        lat = np.where(both, np.hypot(x[1] - x[0], y[1] - y[0]) * ppm, 0.0).max(axis=0)
        lon = np.where(both, np.hypot(x[3] - x[2], y[3] - y[2]) * ppm, 0.0).max(axis=0)
        # A row is drawn if any sample of it sees ground within range (the rest is overpainted as sky).
        valid = ok.any(axis=(0, 1))
        top = len(self._levels) - 1
        # Level: texels across a pixel closest to 1; then samples along the column for the footprint along
        # the viewing direction; more than max_supersample moves up a level instead (blur over aliasing).
        level = np.where(lat > 1.0, np.round(np.log2(np.maximum(lat, 1e-6))), 0.0)
        level = np.clip(level, 0, top).astype(np.int64)
        need = lon / (np.exp2(level) * _TARGET_TEXELS)
        extra = np.ceil(np.log2(np.maximum(need / self.max_supersample, 1.0)) - 1e-9).astype(np.int64)
        level = np.minimum(level + extra, top)
        need = lon / (np.exp2(level) * _TARGET_TEXELS)
        n = np.exp2(np.ceil(np.log2(np.maximum(need, 1.0)) - 1e-9)).astype(np.int64)
        n = np.minimum(n, self.max_supersample)
        key = np.where(valid, level * 64 + n, -1)
        starts = np.flatnonzero(np.diff(np.concatenate([[-2], key])) != 0)
        ends = np.concatenate([starts[1:], [self._vh]])
        return [Band(int(a), int(b), int(level[a]), int(n[a])) for a, b in zip(starts, ends) if key[a] >= 0]

    @property
    def bands(self) -> List[Band]:
        """The cached band layout of the un-jolted camera (virtual-image rows)."""
        return list(self._layout0)

    @property
    def levels(self) -> int:
        """Number of pyramid levels kept."""
        return len(self._levels)

    # ------------------------------------------------------------------ rendering

    def camera_info(self) -> Dict[str, Any]:
        """sensor_msgs/CameraInfo fields of the camera (see :meth:`CameraModel.camera_info`)."""
        return self.camera.camera_info()

    def project_world(self, pose: Sequence[float], points_xy: np.ndarray, pitch_jolt_rad: float = 0.0,
                      roll_jolt_rad: float = 0.0) -> np.ndarray:
        """Ground points ``(N, 2)`` (m) -> pixels ``(N, 2)``; see :meth:`CameraModel.project_world`."""
        return self.camera.project_world(pose, points_xy, pitch_jolt_rad, roll_jolt_rad)

    def render(self, pose: Sequence[float], pitch_jolt_rad: float = 0.0, roll_jolt_rad: float = 0.0) -> np.ndarray:
        """Render the camera frame at a vehicle pose.

        Args:
            pose: vehicle ``(x, y, yaw)`` (m, m, rad), rear-axle centre, world frame.
            pitch_jolt_rad: body pitch jolt (rad, positive nose down), e.g. from a pothole.
            roll_jolt_rad: body roll jolt (rad, positive right side down).

        Returns:
            ``(height, width, 3) uint8`` BGR, a new array.

        Raises:
            CameraError: a non-finite pose or jolt.
        """
        pitch = _finite("pitch_jolt_rad", pitch_jolt_rad)
        roll = _finite("roll_jolt_rad", roll_jolt_rad)
        if abs(pitch) > 0.5 or abs(roll) > 0.5:
            raise CameraError("jolts beyond 0.5 rad are not a pothole (pitch %r, roll %r)" % (pitch, roll))
        cam = self.camera
        bands = self._layout0 if pitch == 0.0 and roll == 0.0 else self._layout(pitch, roll)
        img_from_vg = cam.image_from_vehicle_ground(pitch, roll, self._K_virtual)
        world_from_img = np.linalg.inv(img_from_vg @ cam.vehicle_from_world(pose))
        out = np.empty((self._vh, self._vw, 3), np.uint8)
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        covered = 0  # rows [0, covered) are drawn or filled
        for b in bands:
            if b.v0 > covered:
                out[covered:b.v0] = self.sky_bgr
            covered = b.v1
            rows = b.v1 - b.v0
            # Buffer row j is image row v0 + (j + 0.5) / n - 0.5: n samples spread over each pixel's height.
            img_from_buf = np.array([[1.0, 0.0, 0.0], [0.0, 1.0 / b.n, b.v0 + 0.5 / b.n - 0.5], [0.0, 0.0, 1.0]])
            m = self._level_from_world[b.level] @ world_from_img @ img_from_buf
            src = self._levels[b.level]
            if b.n == 1:
                cv2.warpPerspective(src, m, (self._vw, rows), dst=out[b.v0:b.v1], flags=flags,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=self._background)
                continue
            buf = self._buffer(rows * b.n)
            cv2.warpPerspective(src, m, (self._vw, rows * b.n), dst=buf, flags=flags,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=self._background)
            n = b.n
            while n > 2:
                # Exact 2:1 halving: INTER_LINEAR at a scale of 1/2 averages row pairs with equal weights.
                buf = cv2.resize(buf, (self._vw, buf.shape[0] // 2), interpolation=cv2.INTER_LINEAR)
                n //= 2
            cv2.resize(buf, (self._vw, rows), dst=out[b.v0:b.v1], interpolation=cv2.INTER_LINEAR)
        if covered < self._vh:
            out[covered:] = self.sky_bgr
        self._paint_sky(out, img_from_vg)
        if self._dist_maps is not None:
            out = cv2.remap(out, self._dist_maps[0], self._dist_maps[1], cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=self.sky_bgr)
        return out

    def _buffer(self, rows: int) -> np.ndarray:
        key = (rows, self._vw)
        buf = self._scratch.get(key)
        if buf is None:
            buf = np.empty((rows, self._vw, 3), np.uint8)
            self._scratch[key] = buf
        return buf

    def _paint_sky(self, out: np.ndarray, img_from_vg: np.ndarray) -> None:
        """Overpaint the image half-plane beyond ``max_range_m``; it contains the horizon and the sky.

        The ground line ``dx = R`` (camera-relative, vehicle frame), ``l = (1, 0, -R)``, maps into the image
        as ``l' = A^-T l`` with ``A`` the image-from-ground homography.  For a pixel ``p``,
        ``l'.p = (l.g) / w`` where ``g`` is its ground point and ``w`` its depth sign: positive both for
        ground beyond ``R`` and for pixels above the horizon (their ray hits the ground behind the camera).
        """
        line = np.linalg.solve(img_from_vg.T, np.array([1.0, 0.0, -self.camera.max_range_m]))
        h, w = out.shape[:2]
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
        poly = _clip_halfplane(corners, line)
        if len(poly) >= 3:
            cv2.fillPoly(out, [np.round(poly * 8.0).astype(np.int32).reshape(-1, 1, 2)], self.sky_bgr,
                         cv2.LINE_AA, 3)


def _clip_halfplane(poly: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of a convex polygon ``(K, 2)`` where ``a u + b v + c > 0``."""
    def f(p: np.ndarray) -> float:
        return float(line[0] * p[0] + line[1] * p[1] + line[2])

    out = []
    k = len(poly)
    for i in range(k):
        p, q = poly[i], poly[(i + 1) % k]
        fp, fq = f(p), f(q)
        if fp > 0:
            out.append(p)
        if (fp > 0) != (fq > 0):
            t = fp / (fp - fq)
            out.append(p + t * (q - p))
    return np.array(out).reshape(-1, 2)
