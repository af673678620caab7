"""Camera geometry: a pinhole camera on a vehicle over a flat ground plane (image point <-> ground point).

The model every metric step uses (the lane model, the tracker, pure pursuit): intrinsics (focal length
``fx``, ``fy`` and principal point ``cx``, ``cy`` in px) and the mounting (height above the ground, downward
pitch, forward and left offset of the lens from the rear-axle centre).  Lens distortion is not modelled
here (a rectified or distortion-free image is assumed; the simulator's default camera has none).

Frames (the simulator's, see :mod:`lane_following.sim.camera`): vehicle ``x`` forward / ``y`` left / ``z``
up, origin at the rear-axle centre on the ground; camera optical frame ``x`` right / ``y`` down / ``z``
along the optical axis; image ``u`` right, ``v`` down, pixel centres at integers.

Sources of the numbers (:class:`CameraGeometryConfig`, ``cfg/LaneModel.cfg``): the cfg's values, with
the intrinsics replaced by a ``sensor_msgs/CameraInfo`` where one is received (:meth:`CameraGeometry.
with_camera_info`) and the mounting replaced by a Gazelle-Sim robot file (the ACTor's
``ACTor_camera_robot.yaml``) where ``robot_file`` names one that exists (:func:`read_robot_file`).
The simulator's own camera gives :meth:`CameraGeometry.from_sim_camera`.

ROS-free; never reads parameters itself (a caller passes the file path).
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, replace
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from lane_following.params import ConfigBase, ConfigError, cfg_field


class GeometryError(ValueError):
    """Invalid camera geometry or a point that has no ground / image counterpart."""


@dataclass(frozen=True)
class CameraGeometry:
    """A pinhole camera mounted on the vehicle, looking at a flat ground.

    Attributes:
        fx, fy: focal lengths (px), > 0.
        cx, cy: principal point (px).
        width, height: image size (px) the intrinsics refer to (the full camera frame).
        height_m: lens height above the ground (m), > 0.
        pitch_rad: downward pitch of the optical axis (rad), in (-pi/2, pi/2).
        x_m: lens ahead of the rear-axle centre (m).
        y_m: lens left of the vehicle's centre line (m).
    """

    fx: float = 440.0
    fy: float = 440.0
    cx: float = 320.0
    cy: float = 240.0
    width: int = 640
    height: int = 480
    height_m: float = 2.0
    pitch_rad: float = math.radians(36.0)
    x_m: float = 1.5
    y_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy", "height_m", "pitch_rad", "x_m", "y_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise GeometryError("CameraGeometry.%s must be a finite number, got %r" % (name, v))
            object.__setattr__(self, name, float(v))
        if self.fx <= 0.0 or self.fy <= 0.0:
            raise GeometryError("CameraGeometry: focal lengths must be > 0 px, got %r, %r" % (self.fx, self.fy))
        if self.height_m <= 0.0:
            raise GeometryError("CameraGeometry.height_m must be > 0 m, got %r" % self.height_m)
        if not abs(self.pitch_rad) < 0.5 * math.pi - 1e-3:
            raise GeometryError("CameraGeometry.pitch_rad must be within +-90 deg, got %r" % self.pitch_rad)
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or not 2 <= int(v) <= 16384:
                raise GeometryError("CameraGeometry.%s must be an integer 2..16384 px, got %r" % (name, v))
            object.__setattr__(self, name, int(v))

    # ------------------------------------------------------------------ constructors

    @staticmethod
    def from_sim_camera(camera: Any) -> "CameraGeometry":
        """The geometry of a :class:`lane_following.sim.camera.CameraModel` (the simulation default)."""
        return CameraGeometry(fx=camera.focal_px, fy=camera.focal_px, cx=camera.cx, cy=camera.cy,
                              width=camera.width, height=camera.height, height_m=camera.z_m,
                              pitch_rad=math.radians(camera.pitch_deg), x_m=camera.x_m, y_m=camera.y_m)

    def with_camera_info(self, K: Sequence[float], width: int, height: int) -> "CameraGeometry":
        """The same mounting with the intrinsics of a ``sensor_msgs/CameraInfo`` (``K``: 9 values, row-major).

        Raises:
            GeometryError: a ``K`` that is not a pinhole matrix with positive focal lengths.
        """
        k = [float(v) for v in K]
        if len(k) != 9 or not all(math.isfinite(v) for v in k) or k[0] <= 0.0 or k[4] <= 0.0:
            raise GeometryError("camera_info K must be 9 finite values with fx, fy > 0, got %r" % (K,))
        return replace(self, fx=k[0], fy=k[4], cx=k[2], cy=k[5], width=int(width), height=int(height))

    # ------------------------------------------------------------------ the mapping

    def _rotation(self) -> np.ndarray:
        """Rows: camera x (right), y (down), z (optical axis) in the vehicle frame (as sim.camera)."""
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        return np.array([[0.0, -1.0, 0.0], [-sp, 0.0, -cp], [cp, 0.0, -sp]])

    def image_from_ground_matrix(self) -> np.ndarray:
        """``(3, 3)`` homography: vehicle-frame ground point ``(x, y, 1)`` (m) -> homogeneous pixel."""
        R = self._rotation()
        K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
        shift = np.array([[1.0, 0.0, -self.x_m], [0.0, 1.0, -self.y_m], [0.0, 0.0, 1.0]])
        M = np.column_stack([R[:, 0], R[:, 1], -self.height_m * R[:, 2]])
        return K @ M @ shift

    def ground_to_image(self, xy: Any) -> np.ndarray:
        """Ground points ``(N, 2)`` (vehicle frame, m) -> pixels ``(N, 2)`` float64 (full frame).

        Points behind the camera or beyond the horizon come back NaN.
        """
        q = _points(xy)
        h = np.column_stack([q, np.ones(len(q))]) @ self.image_from_ground_matrix().T
        out = np.full((len(q), 2), np.nan)
        ok = h[:, 2] > 1e-9
        out[ok] = h[ok, :2] / h[ok, 2:3]
        return out

    def image_to_ground(self, uv: Any) -> np.ndarray:
        """Pixels ``(N, 2)`` (full frame) -> ground points ``(N, 2)`` (vehicle frame, m) float64.

        Pixels at or above the horizon (their ray never meets the ground ahead) come back NaN.
        """
        p = _points(uv)
        R = self._rotation()
        rays_cam = np.column_stack([(p[:, 0] - self.cx) / self.fx, (p[:, 1] - self.cy) / self.fy, np.ones(len(p))])
        rays = rays_cam @ R  # vehicle frame
        down = -rays[:, 2]
        out = np.full((len(p), 2), np.nan)
        ok = down > 1e-6
        t = self.height_m / down[ok]
        out[ok, 0] = self.x_m + rays[ok, 0] * t
        out[ok, 1] = self.y_m + rays[ok, 1] * t
        return out

    @property
    def horizon_v(self) -> float:
        """Image row (px) of the horizon of the ground plane (rows below it see the ground)."""
        return self.cy - self.fy * math.tan(self.pitch_rad)


def _points(a: Any) -> np.ndarray:
    q = np.asarray(a, dtype=np.float64)
    if q.ndim == 1 and q.shape[0] == 2:
        q = q.reshape(1, 2)
    if q.ndim != 2 or q.shape[1] != 2:
        raise GeometryError("points must have shape (N, 2), got %s" % (q.shape,))
    return q


# --------------------------------------------------------------------------
# Gazelle-Sim robot files (the ACTor's camera mounting)
# --------------------------------------------------------------------------

_DEG = re.compile(r"^deg\(\s*([-+0-9.eE]+)\s*\)$")


def read_robot_file(path: str) -> Dict[str, float]:
    """The camera of a Gazelle-Sim robot YAML (``camera_x``, ``camera_y``, ``camera_z`` in m, ``camera_phi``
    (pitch, ``deg(36)`` or radians), ``camera_f`` in px, ``camera_img_width`` / ``camera_img_height``).

    Returns:
        ``{x_m, y_m, height_m, pitch_rad, focal_px[, width, height]}`` for the keys present.

    Raises:
        GeometryError: unreadable, or a camera value that is not a number.
    """
    values: Dict[str, str] = {}
    try:
        with open(path, "r") as fh:
            for line in fh:
                line = line.split("#", 1)[0].strip()
                if ":" not in line:
                    continue
                key, _, val = line.partition(":")
                values[key.strip()] = val.strip().strip("'\"")
    except OSError as exc:
        raise GeometryError("cannot read robot file %s: %s" % (path, exc)) from None

    def num(key: str) -> Optional[float]:
        if key not in values:
            return None
        text = values[key]
        m = _DEG.match(text)
        try:
            v = math.radians(float(m.group(1))) if m else float(text)
        except ValueError:
            raise GeometryError("robot file %s: %s=%r is not a number" % (path, key, text)) from None
        if not math.isfinite(v):
            raise GeometryError("robot file %s: %s=%r is not finite" % (path, key, text))
        return v

    out: Dict[str, float] = {}
    for key, name in (("camera_x", "x_m"), ("camera_y", "y_m"), ("camera_z", "height_m"),
                      ("camera_phi", "pitch_rad"), ("camera_f", "focal_px"),
                      ("camera_img_width", "width"), ("camera_img_height", "height")):
        v = num(key)
        if v is not None:
            out[name] = v
    return out


# --------------------------------------------------------------------------
# Configuration (cfg/LaneModel.cfg, group camera_geometry)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class CameraGeometryConfig(ConfigBase):
    """Mirror of the ``camera_geometry`` group of ``cfg/LaneModel.cfg`` (units in the cfg descriptions).

    The defaults are the simulator's default camera (:class:`lane_following.sim.camera.CameraModel`), a
    640x480 pinhole 2.0 m high pitched 36 deg down 1.5 m ahead of the rear axle.
    """

    CFG = "LaneModel"

    focal_px: float = cfg_field(440.0, 1.0, 20000.0)
    principal_u_px: float = cfg_field(-1.0, -1.0, 16384.0)
    principal_v_px: float = cfg_field(-1.0, -1.0, 16384.0)
    image_width: int = cfg_field(640, 16, 16384)
    image_height: int = cfg_field(480, 16, 16384)
    camera_height_m: float = cfg_field(2.0, 0.05, 10.0)
    camera_pitch_deg: float = cfg_field(36.0, -30.0, 89.0)
    camera_forward_m: float = cfg_field(1.5, -5.0, 10.0)
    camera_left_m: float = cfg_field(0.0, -3.0, 3.0)
    use_camera_info: bool = cfg_field(True)
    robot_file: str = cfg_field("")

    def geometry(self, robot_file_values: Optional[Mapping[str, float]] = None) -> CameraGeometry:
        """The geometry of these values; ``robot_file_values`` (:func:`read_robot_file`) override them.

        Raises:
            ConfigError: a geometry that is not valid (e.g. the robot file's pitch beyond +-90 deg).
        """
        r = dict(robot_file_values or {})
        w = int(r.get("width", self.image_width))
        h = int(r.get("height", self.image_height))
        f = float(r.get("focal_px", self.focal_px))
        cu = 0.5 * w if self.principal_u_px < 0.0 else self.principal_u_px
        cv = 0.5 * h if self.principal_v_px < 0.0 else self.principal_v_px
        try:
            return CameraGeometry(fx=f, fy=f, cx=cu, cy=cv, width=w, height=h,
                                  height_m=float(r.get("height_m", self.camera_height_m)),
                                  pitch_rad=float(r.get("pitch_rad", math.radians(self.camera_pitch_deg))),
                                  x_m=float(r.get("x_m", self.camera_forward_m)),
                                  y_m=float(r.get("y_m", self.camera_left_m)))
        except GeometryError as exc:
            raise ConfigError(str(exc)) from None

    def robot_file_values(self) -> Optional[Dict[str, float]]:
        """:func:`read_robot_file` of ``robot_file`` when it names an existing file, else None."""
        if not self.robot_file or not os.path.isfile(self.robot_file):
            return None
        return read_robot_file(self.robot_file)


def roi_origin(full_size: Tuple[int, int], roi_size: Tuple[int, int]) -> Tuple[float, float]:
    """Where a detector's input image lies in the full camera frame, when only sizes are known.

    The preprocessor crops the top of the frame (``crop_top_frac``) and keeps the bottom and, unless
    configured otherwise, the full width: the ROI is taken to be bottom-aligned and horizontally centred.

    Args:
        full_size: ``(width, height)`` of the camera frame (px).
        roi_size: ``(width, height)`` of the detector's input (px).

    Returns:
        ``(x0, y0)`` (px): full-frame pixel = ROI pixel + ``(x0, y0)``.
    """
    return 0.5 * (full_size[0] - roi_size[0]), float(full_size[1] - roi_size[1])
