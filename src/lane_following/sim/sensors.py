"""Simulated sensors for the paper's metrics, and the simulator's ground truth.

- :class:`ImuModel`: angular velocity z at ``imu_rate`` (100 Hz) with a constant bias, white noise and the
  real IMU's quantisation (0.0002 rad/s): the comfort metric's input (paper section VIII, Fig. 11/12).
- :class:`GpsModel`: NavSatFix-like fixes at ``gps_rate`` (10 Hz) of the rear-axle centre, with white
  horizontal noise, the course placed on the Earth by a :class:`GeoReference`: the speed / lap-time
  metrics were computed from consecutive GPS fixes on the real cars.
- :class:`GroundTruth`: pose, signed cross-track and heading error to the lane centreline, lap counter and
  lap times (crossing the start line), lane departures (any wheel centre beyond a boundary line),
  distance travelled: the reliability metric (laps completed without leaving the lane).

Geo-referencing convention (``north_angle``, a Gazelle-Sim map yaml key, ``GroundMap.north_angle_rad``):
``north_angle`` is the yaw of true north in the map frame, i.e. the angle counter-clockwise from the map's
+x axis to the direction of true north.  So ``north_angle = 90 deg`` means map +y is north, and the map's
+y axis points ``90 deg - north_angle`` counter-clockwise (west) of true north.  A map yaw ``psi`` is
the ENU yaw ``psi + (pi/2 - north_angle)``.  For Lot H (``north_angle: deg(45)``) fitting the map-frame lane
waypoints to the GPS waypoints recorded on the real course gives a map -> ENU rotation of +44.7 deg (this
convention predicts +45 deg) and places the map origin at 42.4721114 N, 83.2500621 W, the cfg defaults.

ROS-free; noise from a ``numpy.random.Generator`` the caller seeds (deterministic per seed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from lane_following.sim.geometry import Lane, LaneError, LapCounter, wrap_angle

WGS84_A = 6378137.0  # m, semi-major axis
WGS84_E2 = 6.69437999014e-3  # first eccentricity squared
EARTH_MEAN_RADIUS = 6371008.8  # m (haversine)
STATUS_FIX = 0  # sensor_msgs/NavSatStatus.STATUS_FIX
SERVICE_GPS = 1  # sensor_msgs/NavSatStatus.SERVICE_GPS
COVARIANCE_TYPE_DIAGONAL_KNOWN = 2  # sensor_msgs/NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
# m: projection window of the truth; wide enough that wheels beyond a boundary (a departure) still use the
# windowed search (it falls back to the whole lane beyond window / 2 = 4 m from the centreline).
TRUTH_WINDOW = 8.0


class SensorError(ValueError):
    """Invalid sensor parameters or inputs (non-finite, out of range)."""


def _check_finite(**values: float) -> None:
    for k, v in values.items():
        if not math.isfinite(v):
            raise SensorError("%s must be finite, got %r" % (k, v))


# ---------------------------------------------------------------------------------------------- geodesy

class GeoReference:
    """Places the world (map) frame on the WGS84 ellipsoid with a local tangent plane.

    Over a course of ~100 m the flat-Earth approximation (radii of curvature at the origin) is exact to
    well under a millimetre.

    Args:
        latitude_deg, longitude_deg: geodetic position of the world origin (deg).
        altitude_m: ellipsoidal height of the ground plane (m).
        north_angle_rad: yaw of true north in the map frame (rad, see the module docstring).

    Raises:
        SensorError: non-finite values or a latitude beyond +-85 deg (longitude scale degenerates).
    """

    def __init__(self, latitude_deg: float, longitude_deg: float, altitude_m: float = 0.0,
                 north_angle_rad: float = math.pi / 2) -> None:
        _check_finite(latitude_deg=latitude_deg, longitude_deg=longitude_deg, altitude_m=altitude_m,
                      north_angle_rad=north_angle_rad)
        if abs(latitude_deg) > 85.0:
            raise SensorError("origin latitude must be within +-85 deg, got %r" % latitude_deg)
        self.latitude_deg = float(latitude_deg)
        self.longitude_deg = float(longitude_deg)
        self.altitude_m = float(altitude_m)
        self.north_angle_rad = float(north_angle_rad)
        phi = math.radians(latitude_deg)
        w = 1.0 - WGS84_E2 * math.sin(phi) ** 2
        self._m = WGS84_A * (1.0 - WGS84_E2) / w ** 1.5  # meridian radius of curvature (m)
        self._n = WGS84_A / math.sqrt(w)  # prime-vertical radius (m)
        self._cos_phi = math.cos(phi)
        rot = math.pi / 2 - self.north_angle_rad  # map -> ENU rotation (rad, ccw)
        self._c, self._s = math.cos(rot), math.sin(rot)

    @property
    def map_to_enu_rotation_rad(self) -> float:
        """Counter-clockwise rotation taking map vectors to East-North vectors (rad)."""
        return math.pi / 2 - self.north_angle_rad

    def to_enu(self, x: float, y: float) -> Tuple[float, float]:
        """Map metres -> (east, north) metres from the origin."""
        return self._c * x - self._s * y, self._s * x + self._c * y

    def from_enu(self, east: float, north: float) -> Tuple[float, float]:
        """(east, north) metres -> map metres."""
        return self._c * east + self._s * north, -self._s * east + self._c * north

    def to_geodetic(self, x: float, y: float) -> Tuple[float, float]:
        """Map metres -> (latitude, longitude) in degrees."""
        e, n = self.to_enu(x, y)
        return (self.latitude_deg + math.degrees(n / self._m),
                self.longitude_deg + math.degrees(e / (self._n * self._cos_phi)))

    def from_geodetic(self, latitude_deg: float, longitude_deg: float) -> Tuple[float, float]:
        """(latitude, longitude) in degrees -> map metres."""
        n = math.radians(latitude_deg - self.latitude_deg) * self._m
        e = math.radians(longitude_deg - self.longitude_deg) * self._n * self._cos_phi
        return self.from_enu(e, n)

    def map_yaw_to_bearing(self, yaw_rad: float) -> float:
        """Map yaw (ccw from map +x) -> compass bearing (rad, clockwise from true north, in [0, 2 pi))."""
        enu_yaw = yaw_rad + self.map_to_enu_rotation_rad
        return (math.pi / 2 - enu_yaw) % (2 * math.pi)


def haversine_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Great-circle distance (m) between two fixes on a sphere of the mean Earth radius (the usual formula;
    see :func:`local_distance_m` for the ellipsoid)."""
    p1, p2 = math.radians(lat1_deg), math.radians(lat2_deg)
    dp, dl = p2 - p1, math.radians(lon2_deg - lon1_deg)
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * EARTH_MEAN_RADIUS * math.asin(min(1.0, math.sqrt(h)))


def local_distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Distance (m) between two nearby fixes on the WGS84 ellipsoid (local tangent plane at their mean
    latitude; exact to well under a millimetre over a course).

    :func:`haversine_m`'s sphere is up to ~0.5 % off at mid latitudes (0.27 % east-west at Lot H): use this
    one where a GPS speed must match the simulator's odometry.
    """
    phi = math.radians(0.5 * (lat1_deg + lat2_deg))
    w = 1.0 - WGS84_E2 * math.sin(phi) ** 2
    m = WGS84_A * (1.0 - WGS84_E2) / w ** 1.5
    n = WGS84_A / math.sqrt(w)
    return math.hypot(math.radians(lat2_deg - lat1_deg) * m, math.radians(lon2_deg - lon1_deg) * n * math.cos(phi))


def initial_bearing_rad(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Initial great-circle bearing from fix 1 to fix 2 (rad, clockwise from true north, in [0, 2 pi))."""
    p1, p2 = math.radians(lat1_deg), math.radians(lat2_deg)
    dl = math.radians(lon2_deg - lon1_deg)
    y = math.sin(dl) * math.cos(p2)
    x = math.cos(p1) * math.sin(p2) - math.sin(p1) * math.cos(p2) * math.cos(dl)
    return math.atan2(y, x) % (2 * math.pi)


# ---------------------------------------------------------------------------------------------- IMU / GPS

@dataclass(frozen=True)
class ImuSample:
    """One IMU reading: ``t`` (s, simulation time), ``angular_velocity_z`` (rad/s, + = counter-clockwise)."""

    t: float
    angular_velocity_z: float


@dataclass(frozen=True)
class GpsFix:
    """A NavSatFix-like fix.

    Attributes:
        t: simulation time (s).
        latitude, longitude: degrees (+ = north / east).
        altitude: metres above the ellipsoid.
        position_covariance: row-major 3x3 ENU covariance (m^2), diagonal known.
        status: ``NavSatStatus.STATUS_FIX`` (0).
    """

    t: float
    latitude: float
    longitude: float
    altitude: float
    position_covariance: Tuple[float, ...]
    status: int = STATUS_FIX
    service: int = SERVICE_GPS
    position_covariance_type: int = COVARIANCE_TYPE_DIAGONAL_KNOWN


class ImuModel:
    """Yaw-rate gyro: ``round((true + bias + N(0, noise^2)) / quantum) * quantum``.

    Args:
        rate_hz: sample rate (Hz, > 0).
        noise: white noise standard deviation (rad/s, >= 0).
        bias: constant bias (rad/s).
        quantum: quantisation step (rad/s, >= 0; 0 = none).
        rng: noise source.
    """

    def __init__(self, rate_hz: float, noise: float, bias: float, quantum: float,
                 rng: np.random.Generator) -> None:
        _check_finite(rate_hz=rate_hz, noise=noise, bias=bias, quantum=quantum)
        if rate_hz <= 0 or noise < 0 or quantum < 0:
            raise SensorError("IMU needs rate > 0, noise >= 0, quantum >= 0")
        self.rate_hz = float(rate_hz)
        self.noise = float(noise)
        self.bias = float(bias)
        self.quantum = float(quantum)
        self._rng = rng

    def sample(self, t: float, yaw_rate: float) -> ImuSample:
        """Measure the true yaw rate (rad/s) at time ``t`` (s)."""
        w = yaw_rate + self.bias
        if self.noise > 0:
            w += self.noise * float(self._rng.standard_normal())
        if self.quantum > 0:
            w = round(w / self.quantum) * self.quantum
        return ImuSample(float(t), float(w))


class GpsModel:
    """GPS receiver at the rear-axle centre with white horizontal noise.

    Args:
        rate_hz: fix rate (Hz, > 0).
        noise: standard deviation per horizontal axis (m, >= 0).
        georef: the world's placement on the Earth.
        rng: noise source.
    """

    def __init__(self, rate_hz: float, noise: float, georef: GeoReference, rng: np.random.Generator) -> None:
        _check_finite(rate_hz=rate_hz, noise=noise)
        if rate_hz <= 0 or noise < 0:
            raise SensorError("GPS needs rate > 0 and noise >= 0")
        self.rate_hz = float(rate_hz)
        self.noise = float(noise)
        self.georef = georef
        self._rng = rng
        var = max(self.noise, 1e-3) ** 2  # a zero covariance would claim a perfect fix
        self._cov = (var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4.0 * var)

    def sample(self, t: float, x: float, y: float) -> GpsFix:
        """Fix of the map position ``(x, y)`` (m) at time ``t`` (s)."""
        if self.noise > 0:
            dx, dy = self.noise * self._rng.standard_normal(2)
            x, y = x + float(dx), y + float(dy)
        lat, lon = self.georef.to_geodetic(x, y)
        return GpsFix(float(t), lat, lon, self.georef.altitude_m, self._cov)


# ---------------------------------------------------------------------------------------------- truth

@dataclass(frozen=True)
class TruthState:
    """Ground truth at one instant.

    Attributes:
        t: simulation time (s).
        x, y, yaw: rear-axle pose (m, m, rad).
        s: arc length of the rear axle's foot point on the lane (m, [0, length) on a closed lane).
        cte: signed cross-track error of the rear-axle centre (m, + = left of the centreline).
        heading_error: vehicle yaw minus lane tangent yaw (rad, [-pi, pi), + = pointing left).
        curvature: lane curvature at ``s`` (1/m).
        wheel_offsets: signed lateral offsets (m) of the wheel centres from the centreline, in the
            order rear-left, rear-right, front-left, front-right.
        out_of_lane: a wheel centre is beyond a boundary line now (``|offset| > width / 2``).
        departures: number of times the vehicle left the lane since reset.
        max_abs_cte: largest ``|cte|`` since reset (m).
        laps: completed timed laps.
        lap_times: duration of each completed lap (s).
        lap_fraction: fraction of the current lap done.
        progress: distance along the lane past the start line, unwrapped (m).
        distance: distance travelled (m, odometer).
    """

    t: float
    x: float
    y: float
    yaw: float
    s: float
    cte: float
    heading_error: float
    curvature: float
    wheel_offsets: Tuple[float, float, float, float]
    out_of_lane: bool
    departures: int
    max_abs_cte: float
    laps: int
    lap_times: Tuple[float, ...]
    lap_fraction: float
    progress: float
    distance: float

    @property
    def departed(self) -> bool:
        """The vehicle left the lane at least once since reset."""
        return self.departures > 0


class GroundTruth:
    """Tracks the vehicle against one lane (projection with a hint: O(window) per update).

    Args:
        lane: the lane driven.
        line_s: arc length of the start/finish line on that lane (m); used only on a closed lane.
        wheelbase: rear to front axle (m).
        track_width: between left and right wheel centres (m).
    """

    def __init__(self, lane: Lane, line_s: float, wheelbase: float, track_width: float) -> None:
        _check_finite(line_s=line_s, wheelbase=wheelbase, track_width=track_width)
        self.lane = lane
        self.line_s = float(line_s)
        self._L = float(wheelbase)
        self._hw = 0.5 * float(track_width)
        self._laps: Optional[LapCounter] = None
        self._state: Optional[TruthState] = None

    def reset(self, pose: Sequence[float], t: float = 0.0, distance: float = 0.0) -> TruthState:
        """Start tracking at ``pose`` (a full projection, no hint)."""
        x, y, _ = pose
        s0 = float(self.lane.project(float(x), float(y)).s_m)
        self._laps = LapCounter(self.lane, self.line_s, s0, t) if self.lane.closed else None
        self._departures = 0
        self._max_cte = 0.0
        self._out = False
        self._s = s0
        return self.update(pose, t, distance)

    @property
    def state(self) -> TruthState:
        if self._state is None:
            raise LaneError("GroundTruth.reset() must be called first")
        return self._state

    def update(self, pose: Sequence[float], t: float, distance: float) -> TruthState:
        """Evaluate the truth for the vehicle at ``pose`` (rear axle, m/m/rad) at time ``t`` (s)."""
        x, y, yaw = (float(v) for v in pose)
        _check_finite(x=x, y=y, yaw=yaw, t=t)
        c, s = math.cos(yaw), math.sin(yaw)
        # Rear-axle centre, then the four wheel centres (rear-left, rear-right, front-left, front-right).
        px = np.array([x, x - s * self._hw, x + s * self._hw,
                       x + c * self._L - s * self._hw, x + c * self._L + s * self._hw])
        py = np.array([y, y + c * self._hw, y - c * self._hw,
                       y + s * self._L + c * self._hw, y + s * self._L - c * self._hw])
        hint = np.array([self._s, self._s, self._s, self._s + self._L, self._s + self._L])
        p = self.lane.project(px, py, hint_s=hint, window_m=TRUTH_WINDOW)
        s_now = float(p.s_m[0])
        cte = float(p.cte_m[0])
        he = float(wrap_angle(yaw - float(p.heading_rad[0])))
        wheels = tuple(float(v) for v in p.cte_m[1:])
        out = max(abs(w) for w in wheels) > self.lane.half_width_m
        if out and not self._out:
            self._departures += 1
        self._out = out
        self._max_cte = max(self._max_cte, abs(cte))
        self._s = s_now
        if self._laps is not None:
            self._laps.update(s_now, t)
            laps, lap_times = self._laps.laps, tuple(self._laps.lap_times)
            frac, prog = self._laps.lap_fraction, self._laps.progress_m
        else:
            laps, lap_times, frac, prog = 0, (), 0.0, s_now
        self._state = TruthState(float(t), x, y, yaw, s_now, cte, he, float(p.curvature_1pm[0]),
                                 wheels, out, self._departures, self._max_cte, laps, lap_times, frac, prog,
                                 float(distance))
        return self._state
