"""The lock-step simulator: course + vehicle + sensors + ground truth (+ camera rendering on demand).

A plain Python object with no clock of its own: time advances only by :meth:`Simulator.step`, so a run is
deterministic for a seed and as fast as the CPU allows (``lanefollow bench-sim``).  The ROS node (in
``lane_following.ros``) steps it from a timer at ``sim_rate`` x ``real_time_factor`` and publishes what the
accessors return; tests and trials drive it directly.  It reproduces what the paper's simulators
(section III-A: Gazelle-Sim on the Lot H orthophoto) offered the lane followers, with the real vehicles'
DBW interface (section VII) and the sensors of the comfort metrics (section VIII).

Within a step the vehicle is integrated up to each IMU / GPS sample instant (a fixed grid ``k / rate`` of
simulation time), so samples are exact regardless of ``dt``; the ground truth is evaluated at the end of
each step (lane departures and laps are therefore resolved at the step size).

ROS-free.  The camera and the conditions (``sim.camera``, ``sim.conditions``) are imported only when used.
"""
from __future__ import annotations

import collections
import math
import re
from dataclasses import dataclass
from typing import Any, Deque, List, Optional, Sequence, Tuple

import numpy as np

from lane_following.params import ConfigBase, ConfigError, cfg_field
from lane_following.sim.geometry import Lane
from lane_following.sim.sensors import GeoReference, GpsFix, GpsModel, GroundTruth, ImuModel, ImuSample, TruthState
from lane_following.sim.vehicle import SteeringReport, UlcReport, Vehicle, VehicleError, VehicleState

LANES = ("outer", "inner")  # the lanes of Lot H; other courses name their own (sim.road: forward, reverse, lane)
BUILTIN_COURSES = ("lot_h_replica", "lot_h_real", "oval", "s_bends", "figure_eight", "hairpin", "narrow", "wide",
                   "edge_gaps", "open_road")  # the last eight: sim.road.FAMILIES
QUEUE_MAX = 10000  # samples kept per sensor queue when nobody drains it (bounded memory)
_EPS_T = 1e-9  # s: tolerance when comparing simulation times with sample instants
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


class SimulatorError(ValueError):
    """A bad scenario (unknown lane, course without it) or a bad step."""


@dataclass(frozen=True)
class SimulatorConfig(ConfigBase):
    """Mirror of ``cfg/Simulator.cfg`` (units and meaning in the cfg descriptions)."""

    CFG = "Simulator"

    # vehicle
    wheelbase: float = cfg_field(1.75, 0.5, 5.0)
    track_width: float = cfg_field(1.55, 0.5, 3.0)
    steering_ratio: float = cfg_field(16.2, 1.0, 30.0)
    max_road_wheel_angle_deg: float = cfg_field(37.0, 1.0, 60.0)
    default_steering_wheel_velocity: float = cfg_field(8.7, 0.1, 17.5)
    max_steering_wheel_velocity: float = cfg_field(17.5, 0.1, 17.5)
    steering_lag: float = cfg_field(0.1, 0.0, 1.0)
    accel_limit: float = cfg_field(1.0, 0.05, 5.0)
    decel_limit: float = cfg_field(1.5, 0.05, 8.0)
    jerk_limit: float = cfg_field(2.0, 0.1, 50.0)
    max_accel: float = cfg_field(3.0, 0.05, 5.0)
    max_decel: float = cfg_field(5.0, 0.05, 8.0)
    max_speed: float = cfg_field(11.0, 0.5, 30.0)
    speed_gain: float = cfg_field(1.5, 0.1, 20.0)
    coast_decel: float = cfg_field(0.2, 0.0, 2.0)
    # dbw
    dbw_timeout: float = cfg_field(0.1, 0.01, 1.0)
    disengaged_decel: float = cfg_field(1.5, 0.1, 8.0)
    twist_requires_enable: bool = cfg_field(True)
    # sensors
    imu_rate: float = cfg_field(100.0, 1.0, 1000.0)
    imu_noise: float = cfg_field(0.002, 0.0, 0.1)
    imu_bias: float = cfg_field(0.003, -0.05, 0.05)
    imu_quantum: float = cfg_field(0.0002, 0.0, 0.01)
    gps_rate: float = cfg_field(10.0, 0.1, 100.0)
    gps_noise: float = cfg_field(0.003, 0.0, 10.0)
    origin_latitude_deg: float = cfg_field(42.4721114, -85.0, 85.0)
    origin_longitude_deg: float = cfg_field(-83.2500621, -180.0, 180.0)
    origin_altitude: float = cfg_field(200.0, -500.0, 9000.0)
    camera_rate: float = cfg_field(30.0, 1.0, 120.0)
    # scenario
    course: str = cfg_field("lot_h_replica")
    lane: str = cfg_field("outer")
    start_s: float = cfg_field(0.0, 0.0, 1000.0)
    conditions: str = cfg_field("")
    real_time_factor: float = cfg_field(1.0, 0.1, 100.0)
    sim_rate: float = cfg_field(100.0, 10.0, 1000.0)
    seed: int = cfg_field(0, 0, 2147483647)
    # sync (only the node uses these: the lock-step trial is synchronous by construction)
    sync_to_controller: bool = cfg_field(False)
    sync_latency: float = cfg_field(0.03, 0.0, 1.0)
    sync_timeout: float = cfg_field(10.0, 0.05, 120.0)
    sync_topic: str = cfg_field("vehicle_controller/command_stamp")

    def check(self) -> None:
        if self.default_steering_wheel_velocity > self.max_steering_wheel_velocity:
            raise ConfigError("default_steering_wheel_velocity (%g) exceeds max_steering_wheel_velocity (%g)"
                              % (self.default_steering_wheel_velocity, self.max_steering_wheel_velocity))
        if self.accel_limit > self.max_accel:
            raise ConfigError("accel_limit (%g) exceeds max_accel (%g)" % (self.accel_limit, self.max_accel))
        if self.decel_limit > self.max_decel:
            raise ConfigError("decel_limit (%g) exceeds max_decel (%g)" % (self.decel_limit, self.max_decel))
        if not _NAME.match(self.lane):
            raise ConfigError("lane must be a lane name (lower case: %s on Lot H; the course's own elsewhere), got %r"
                              % ("/".join(LANES), self.lane))
        if not self.course.strip():
            raise ConfigError("course must name a built-in course or a YAML path")
        for name in self.condition_names:
            if not _NAME.match(name):
                raise ConfigError("conditions: %r is not a condition name (comma-separated, lower case)" % name)

    @property
    def condition_names(self) -> Tuple[str, ...]:
        """``conditions`` split at commas, blanks dropped, 'clear' meaning none."""
        names = [n.strip() for n in self.conditions.split(",")]
        return tuple(n for n in names if n and n != "clear")


def make_course(spec: str, seed: int = 0) -> Any:
    """The course named by the cfg's ``course``: a built-in name (:data:`BUILTIN_COURSES`: the Lot H replica, the
    real Lot H photo, the procedural families of ``sim.road``) or a YAML path (``sim.course``).

    Raises:
        SimulatorError: an empty spec; ``sim.course``'s own errors for a bad file.
    """
    from lane_following.sim import course as course_mod  # imported only when needed

    spec = spec.strip()
    if not spec:
        raise SimulatorError("empty course spec")
    if spec == "lot_h_replica":
        return course_mod.lot_h_replica(seed=seed)
    if spec == "lot_h_real":
        return _lot_h_real(course_mod)
    if spec in BUILTIN_COURSES:
        from lane_following.sim import road

        return road.family_course(spec, seed=seed)
    return course_mod.load_course(spec)


def _lot_h_real(course_mod: Any) -> Any:
    """The real Lot H drone photo (not shipped: ``$LANE_FOLLOWING_LOT_H_MAP``, else ``lot_h/lotH.yaml`` in
    :func:`lane_following.resources.shared_data_dir`: ``$LANE_FOLLOWING_DATA`` or ``../shared/data`` beside the
    repository, resolved from the package's real path, not the workspace's link) with the centrelines we
    extracted from it (``config/courses/lot_h_real.yaml``)."""
    import os

    from lane_following.resources import package_root, shared_data_dir

    root = package_root()
    map_yaml = os.environ.get("LANE_FOLLOWING_LOT_H_MAP") or os.path.join(shared_data_dir(), "lot_h", "lotH.yaml")
    if not os.path.isfile(map_yaml):
        raise SimulatorError("course lot_h_real needs the Lot H photo's map yaml (not shipped); set "
                             "LANE_FOLLOWING_LOT_H_MAP or LANE_FOLLOWING_DATA (looked at %s)" % map_yaml)
    return course_mod.load_course(map_yaml, centerline=os.path.join(root, "config", "courses", "lot_h_real.yaml"))


class Simulator:
    """Lock-step simulation of one vehicle on one lane of a course.

    Args:
        course: a ``sim.course.Course`` (``lanes`` dict of :class:`Lane`, ``start`` dict of start-line arc
            lengths, ``ground`` a GroundMap with ``north_angle_rad``); any object with those attributes.
        lane: ``'outer'`` or ``'inner'``; None = ``config.lane``.
        camera: a ``sim.camera.CameraModel``; None = its defaults (only built when rendering).
        conditions: condition names (``sim.conditions.CONDITIONS``), or a ready ``ConditionModel``;
            None = ``config.conditions``.
        seed: noise / conditions seed; None = ``config.seed``.
        config: :class:`SimulatorConfig`.

    Raises:
        SimulatorError: the lane is not in the course or has no start line.
    """

    def __init__(self, course: Any, lane: Optional[str] = None, camera: Any = None,
                 conditions: Optional[Sequence[str]] = None, seed: Optional[int] = None,
                 config: Optional[SimulatorConfig] = None) -> None:
        self.config = config if config is not None else SimulatorConfig()
        c = self.config
        lane_name = c.lane if lane is None else str(lane)
        lanes = getattr(course, "lanes", None)
        if not isinstance(lanes, dict) or lane_name not in lanes:
            raise SimulatorError("course %r has no lane %r (lanes: %s)"
                                 % (getattr(course, "name", "?"), lane_name,
                                    sorted(lanes) if isinstance(lanes, dict) else "none"))
        self.course = course
        self.lane_name = lane_name
        self.lane: Lane = lanes[lane_name]
        if not isinstance(self.lane, Lane):
            raise SimulatorError("course lane %r is not a sim.geometry.Lane" % lane_name)
        start = getattr(course, "start", {}) or {}
        self.line_s = float(start.get(lane_name, 0.0))
        if not math.isfinite(self.line_s):
            raise SimulatorError("start s of lane %r is not finite" % lane_name)
        self.seed = c.seed if seed is None else int(seed)
        self._conditions: Any = None
        if conditions is not None and hasattr(conditions, "jolt") and hasattr(conditions, "apply"):
            self._conditions = conditions  # a ready ConditionModel (or a stand-in with its methods)
            self.condition_names = tuple(getattr(conditions, "names", ()))
        else:
            self.condition_names = c.condition_names if conditions is None else tuple(conditions)
        if self._conditions is None and self.condition_names:
            from lane_following.sim.conditions import ConditionModel
            # Knowing the lane, glare follows its heading and pothole jolts wrap with the lap.
            self._conditions = ConditionModel(self.condition_names, self.seed, lane=self.lane)
        self._camera = camera
        self._renderer: Any = None
        ground = getattr(course, "ground", None)
        north = float(getattr(ground, "north_angle_rad", math.pi / 2))
        self.georef = GeoReference(c.origin_latitude_deg, c.origin_longitude_deg, c.origin_altitude, north)
        self.vehicle = Vehicle(c)
        self._truth = GroundTruth(self.lane, self.line_s, c.wheelbase, c.track_width)
        self._imu_q: Deque[ImuSample] = collections.deque(maxlen=QUEUE_MAX)
        self._gps_q: Deque[GpsFix] = collections.deque(maxlen=QUEUE_MAX)
        self.reset()

    # ------------------------------------------------------------------ lifecycle

    def reset(self, s_m: Optional[float] = None) -> None:
        """Restart at time 0 on the lane centreline, heading along the lane, stopped, DBW disengaged.

        Args:
            s_m: arc length on the lane (m); None = the start line plus ``config.start_s``.
        """
        c = self.config
        s = self.line_s + c.start_s if s_m is None else float(s_m)
        if not math.isfinite(s):
            raise SimulatorError("reset s_m must be finite, got %r" % s_m)
        x, y, yaw = self.lane.pose_at(s)
        self.vehicle.reset((x, y, yaw), 0.0, 0.0)
        imu_ss, gps_ss = np.random.SeedSequence(self.seed).spawn(2)
        self._imu = ImuModel(c.imu_rate, c.imu_noise, c.imu_bias, c.imu_quantum, np.random.default_rng(imu_ss))
        self._gps = GpsModel(c.gps_rate, c.gps_noise, self.georef, np.random.default_rng(gps_ss))
        self._imu_k = 1  # next sample is at k / rate
        self._gps_k = 1
        self._frame_k = 0  # first frame due at t = 0
        self._imu_q.clear()
        self._gps_q.clear()
        self._truth.reset((x, y, yaw), 0.0, 0.0)
        if self._conditions is not None and hasattr(self._conditions, "reset"):
            self._conditions.reset()

    @property
    def t(self) -> float:
        """Simulation time (s)."""
        return self.vehicle.t

    def step(self, dt: float) -> TruthState:
        """Advance the simulation by ``dt`` seconds (>= 0); returns the new ground truth.

        Raises:
            SimulatorError: a negative or non-finite ``dt``.
        """
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise SimulatorError("dt must be a number, got %r" % (dt,)) from None
        if not math.isfinite(dt) or dt < 0:
            raise SimulatorError("dt must be finite and >= 0, got %r" % dt)
        veh = self.vehicle
        t_end = veh.t + dt
        imu_period, gps_period = 1.0 / self._imu.rate_hz, 1.0 / self._gps.rate_hz
        while True:
            t_imu, t_gps = self._imu_k * imu_period, self._gps_k * gps_period
            t_next = min(t_end, t_imu, t_gps)
            h = t_next - veh.t
            if h > _EPS_T:
                veh.step(h)
            if t_imu <= t_next + _EPS_T:
                self._imu_q.append(self._imu.sample(t_imu, veh.yaw_rate))
                self._imu_k += 1
            if t_gps <= t_next + _EPS_T:
                st = veh.state
                self._gps_q.append(self._gps.sample(t_gps, st.x, st.y))
                self._gps_k += 1
            if t_next >= t_end - _EPS_T:
                break
        st = veh.state
        return self._truth.update(st.pose, st.t, st.odometer)

    # ------------------------------------------------------------------ commands (DBW interface)

    def enable(self) -> None:
        """``/vehicle/enable``."""
        self.vehicle.enable()

    def disable(self) -> None:
        """``/vehicle/disable``."""
        self.vehicle.disable()

    def apply_steering_cmd(self, angle_rad: float, velocity_radps: float = 0.0, enable: bool = True) -> None:
        """``SteeringCmd`` (angle mode); see :meth:`Vehicle.apply_steering_cmd`."""
        self.vehicle.apply_steering_cmd(angle_rad, velocity_radps, enable)

    def apply_ulc_cmd(self, speed_mps: float, accel_limit: float = 0.0, decel_limit: float = 0.0,
                      enable_pedals: bool = True, jerk_limit_throttle: float = 0.0,
                      jerk_limit_brake: float = 0.0) -> None:
        """``UlcCmd`` (speed mode); see :meth:`Vehicle.apply_ulc_cmd`."""
        self.vehicle.apply_ulc_cmd(speed_mps, accel_limit, decel_limit, enable_pedals, jerk_limit_throttle,
                                   jerk_limit_brake)

    def apply_twist(self, v: float, yaw_rate: float) -> None:
        """``Twist`` on ``cmd_vel``; see :meth:`Vehicle.apply_twist`."""
        self.vehicle.apply_twist(v, yaw_rate)

    # ------------------------------------------------------------------ outputs

    @property
    def state(self) -> VehicleState:
        """Vehicle state: pose, speed, steering wheel angle, ``dbw_enabled``, ``t``..."""
        return self.vehicle.state

    @property
    def truth(self) -> TruthState:
        """Ground truth at the end of the last step (s, cte, heading error, laps, lap times, departures)."""
        return self._truth.state

    def imu(self) -> List[ImuSample]:
        """IMU samples produced since the previous call, oldest first (at most :data:`QUEUE_MAX`)."""
        out = list(self._imu_q)
        self._imu_q.clear()
        return out

    def gps(self) -> List[GpsFix]:
        """GPS fixes produced since the previous call, oldest first (at most :data:`QUEUE_MAX`)."""
        out = list(self._gps_q)
        self._gps_q.clear()
        return out

    def steering_report(self) -> SteeringReport:
        return self.vehicle.steering_report()

    def ulc_report(self) -> UlcReport:
        return self.vehicle.ulc_report()

    @property
    def frame_due(self) -> bool:
        """A camera frame is due (``camera_rate`` of simulation time since the last :meth:`render`)."""
        return self.t >= self._frame_k / self.config.camera_rate - _EPS_T

    def _ensure_renderer(self) -> Any:
        if self._renderer is None:
            from lane_following.sim.camera import CameraModel, GroundRenderer

            camera = self._camera if self._camera is not None else CameraModel()
            ground = self.course.ground
            if self._conditions is not None:
                # Potholes drawn where the jolts happen (same lanes, same seed).
                ground = self._conditions.ground_map(ground, lanes=self.course.lanes)
            self._renderer = GroundRenderer(ground, camera)
        return self._renderer

    def render(self) -> np.ndarray:
        """The forward camera's frame now: ``(H, W, 3) uint8`` BGR (conditions applied).

        Also marks the frame as taken for :attr:`frame_due`.
        """
        renderer = self._ensure_renderer()
        st = self.vehicle.state
        s = self._truth.state.s
        pitch, roll = (0.0, 0.0)
        if self._conditions is not None:
            pitch, roll = self._conditions.jolt(s, st.t)
        frame = renderer.render(st.pose, pitch, roll)
        if self._conditions is not None:
            frame = self._conditions.apply(frame, st.t, s)
        self._frame_k = int(math.floor(st.t * self.config.camera_rate + _EPS_T)) + 1
        return frame

    def camera_info(self) -> dict:
        """``sensor_msgs/CameraInfo`` fields of the camera (K, D, P, width, height)."""
        return self._ensure_renderer().camera_info()


__all__ = ["SimulatorConfig", "Simulator", "SimulatorError", "VehicleError", "make_course", "LANES"]
