"""Kinematic bicycle model of the ACTor (Polaris GEM e2) with a Dataspeed-like drive-by-wire emulation.

The paper's vehicles (section III) are steered through a Dataspeed DBW kit: ``SteeringCmd`` sets the
steering wheel angle (and its rate), ``UlcCmd`` the speed with acceleration limits, ``/vehicle/enable`` and
``/vehicle/disable`` engage and disengage the system (section VII, "DBW native commands").  The older
controller sent a ROS ``Twist`` (speed + yaw rate), converted here with the bicycle model as Gazelle-Sim
does.  This module emulates that interface on a kinematic bicycle about the rear axle:

- steering: command -> clamp to the steering wheel range -> rate limit (``steering_wheel_angle_velocity``,
  0 = the cfg default, capped by the cfg maximum) -> first-order actuator lag -> road-wheel angle
  ``delta = steering_wheel_angle / steering_ratio`` (clamped to the road-wheel limit);
- speed (ULC-like): a jerk-limited acceleration towards a proportional / jerk-optimal approach of the set
  speed, accel and decel limits from the command when > 0 (else the cfg defaults), capped by the
  vehicle's maxima; no reverse;
- DBW: commands act only while enabled; the system disengages when a command stream that was in use since
  the last enable stops for longer than ``dbw_timeout`` (0.1 s, as the real DBW does), or when nothing at
  all arrives within ``dbw_timeout`` of enabling; it stays disengaged until the next :meth:`Vehicle.enable`.
  Disengaged: the steering is not driven (it holds its angle) and the vehicle brakes to a stop at
  ``disengaged_decel``.  Enabled without a pedal command: the vehicle coasts (``coast_decel``).
- kinematics: within a sub-step the curvature ``tan(delta)/L`` is constant and the pose moves exactly along
  the arc, so a constant steering angle gives a circle of radius ``L / tan(delta)`` at any step size.

ROS-free; the messages' constants are mirrored below (their packages cannot be imported by core code).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional, Tuple

from lane_following.params import require_finite

if TYPE_CHECKING:  # pragma: no cover
    from lane_following.sim.world import SimulatorConfig

# Mirrors of the message constants (msg/SteeringCmd.msg, msg/UlcCmd.msg, msg/UlcReport.msg).
CMD_ANGLE = 0  # SteeringCmd.CMD_ANGLE / SteeringReport.CMD_ANGLE
ANGLE_MAX = 10.5  # rad, SteeringCmd.ANGLE_MAX
VELOCITY_MAX = 17.5  # rad/s, SteeringCmd.VELOCITY_MAX
SPEED_MODE = 0  # UlcCmd.SPEED_MODE
YAW_RATE_MODE = 0  # UlcCmd.YAW_RATE_MODE

MAX_SUBSTEP = 0.01  # s: integration sub-step (lag 0.1 s, jerk loop and arcs are exact or resolved at this)
TWIST_MIN_SPEED = 0.1  # m/s: yaw rate -> curvature divides by max(|v_cmd|, this) (no division by zero)


class VehicleError(ValueError):
    """A malformed command (NaN, reverse speed, negative limit) or a bad step."""


def _finite(name: str, value: float) -> float:
    return require_finite(name, value, VehicleError)


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


@dataclass(frozen=True)
class VehicleState:
    """A snapshot of the vehicle.

    Attributes:
        t: simulation time (s).
        x, y, yaw: rear-axle centre pose (m, m, rad counter-clockwise from +x, wrapped to [-pi, pi)).
        speed: forward speed (m/s, >= 0).
        accel: longitudinal acceleration (m/s^2).
        yaw_rate: ``speed * tan(road_wheel_angle) / wheelbase`` (rad/s).
        road_wheel_angle: actual front road-wheel angle (rad, + = left).
        steering_wheel_angle: actual steering wheel angle (rad).
        steering_wheel_cmd: steering wheel angle being commanded (rad; the last accepted command).
        dbw_enabled: whether the DBW system is engaged.
        timeout: latched when the DBW disengaged on a command timeout (cleared by enable).
        odometer: distance travelled since reset (m).
    """

    t: float
    x: float
    y: float
    yaw: float
    speed: float
    accel: float
    yaw_rate: float
    road_wheel_angle: float
    steering_wheel_angle: float
    steering_wheel_cmd: float
    dbw_enabled: bool
    timeout: bool
    odometer: float

    @property
    def pose(self) -> Tuple[float, float, float]:
        """``(x, y, yaw)`` of the rear-axle centre (m, m, rad)."""
        return (self.x, self.y, self.yaw)


@dataclass(frozen=True)
class SteeringReport:
    """The fields of ``SteeringReport.msg`` (without the header), for the node to copy one by one."""

    steering_wheel_angle: float  # rad
    steering_wheel_cmd: float  # rad
    speed: float  # m/s
    enabled: bool
    timeout: bool
    steering_wheel_torque: float = 0.0  # Nm (not modelled)
    steering_wheel_cmd_type: int = CMD_ANGLE
    override: bool = False
    fault_wdc: bool = False
    fault_bus1: bool = False
    fault_bus2: bool = False
    fault_calibration: bool = False
    fault_power: bool = False


@dataclass(frozen=True)
class UlcReport:
    """The fields of ``UlcReport.msg`` (without the header)."""

    pedals_enabled: bool
    steering_enabled: bool
    coasting: bool
    timeout: bool
    speed_ref: float  # m/s
    speed_meas: float  # m/s
    accel_ref: float  # m/s^2
    accel_meas: float  # m/s^2
    max_steering_angle: float  # rad (steering wheel)
    max_steering_vel: float  # rad/s (steering wheel)
    speed_preempted: bool = False
    steering_preempted: bool = False
    override_latched: bool = False
    steering_mode: int = YAW_RATE_MODE
    pedals_mode: int = SPEED_MODE


class Vehicle:
    """Kinematic bicycle + DBW emulation (see the module docstring).

    Args:
        config: the simulator configuration (:class:`lane_following.sim.world.SimulatorConfig`); the vehicle
            and dbw groups are used.
        pose: initial rear-axle pose ``(x, y, yaw)`` (m, m, rad).
        speed: initial speed (m/s).
        t: initial time (s).
    """

    def __init__(self, config: "SimulatorConfig", pose: Tuple[float, float, float] = (0.0, 0.0, 0.0),
                 speed: float = 0.0, t: float = 0.0) -> None:
        self.config = config
        self._L = config.wheelbase
        self._ratio = config.steering_ratio
        self._max_rwa = math.radians(config.max_road_wheel_angle_deg)
        self._max_swa = min(ANGLE_MAX, self._max_rwa * self._ratio)
        self.reset(pose, speed, t)

    # ------------------------------------------------------------------ state

    def reset(self, pose: Tuple[float, float, float], speed: float = 0.0, t: float = 0.0) -> None:
        """Place the vehicle (DBW disengaged, steering straight, no commands)."""
        x, y, yaw = (_finite("pose", v) for v in pose)
        speed = _finite("speed", speed)
        if speed < 0:
            raise VehicleError("speed must be >= 0 (no reverse), got %r" % speed)
        self._t = _finite("t", t)
        self._x, self._y, self._yaw = x, y, math.remainder(yaw, 2 * math.pi)
        self._v = min(speed, self.config.max_speed)
        self._a = 0.0
        self._a_des = 0.0
        self._swa = 0.0  # actual steering wheel angle (rad)
        self._swa_ref = 0.0  # rate-limited reference fed to the actuator lag (rad)
        self._odo = 0.0
        self._enabled = False
        self._enabled_at = -math.inf
        self._timeout = False
        # Latest commands and their arrival times (None: none since reset).
        self._steer: Optional[Tuple[float, float, bool]] = None  # (swa, rate, enable)
        self._steer_t: Optional[float] = None
        self._ulc: Optional[Tuple[float, float, float, float, float, bool]] = None
        self._ulc_t: Optional[float] = None
        self._twist: Optional[Tuple[float, float]] = None  # (v, curvature)
        self._twist_t: Optional[float] = None
        self._lat_mode: Optional[str] = None  # 'steer' | 'twist': the latest lateral command
        self._lon_mode: Optional[str] = None  # 'ulc' | 'twist'

    @property
    def t(self) -> float:
        return self._t

    @property
    def yaw_rate(self) -> float:
        """Instantaneous yaw rate (rad/s) of the bicycle model."""
        return self._v * math.tan(self._swa / self._ratio) / self._L

    @property
    def road_wheel_angle(self) -> float:
        return _clamp(self._swa / self._ratio, -self._max_rwa, self._max_rwa)

    @property
    def dbw_enabled(self) -> bool:
        return self._enabled

    @property
    def max_steering_wheel_angle(self) -> float:
        """Largest steering wheel angle the emulation accepts (rad)."""
        return self._max_swa

    @property
    def state(self) -> VehicleState:
        return VehicleState(self._t, self._x, self._y, self._yaw, self._v, self._a, self.yaw_rate,
                            self.road_wheel_angle, self._swa, self._steer_cmd_angle(), self._enabled,
                            self._timeout, self._odo)

    def _steer_cmd_angle(self) -> float:
        if self._lat_mode == "twist" and self._twist is not None:
            return self._twist_swa()
        return self._steer[0] if self._steer is not None else 0.0

    # ------------------------------------------------------------------ DBW interface

    def enable(self) -> None:
        """``/vehicle/enable``: engage (clears a latched timeout)."""
        if not self._enabled:
            self._enabled = True
            self._enabled_at = self._t
        self._timeout = False

    def disable(self) -> None:
        """``/vehicle/disable``: disengage."""
        self._enabled = False

    def apply_steering_cmd(self, angle_rad: float, velocity_radps: float = 0.0, enable: bool = True) -> None:
        """A ``SteeringCmd`` in angle mode (``cmd_type = CMD_ANGLE``).

        Args:
            angle_rad: ``steering_wheel_angle_cmd`` (rad, + = left); clamped to ``+-min(ANGLE_MAX,
                steering_ratio * max road-wheel angle)``.
            velocity_radps: ``steering_wheel_angle_velocity`` (rad/s, >= 0); 0 = the cfg default; capped by
                the cfg maximum.
            enable: the message's ``enable`` flag: False keeps the DBW alive but does not drive steering.

        Raises:
            VehicleError: non-finite angle/velocity or a negative velocity.
        """
        angle = _finite("steering_wheel_angle_cmd", angle_rad)
        vel = _finite("steering_wheel_angle_velocity", velocity_radps)
        if vel < 0:
            raise VehicleError("steering_wheel_angle_velocity must be >= 0 (0 = default), got %r" % vel)
        rate = self.config.default_steering_wheel_velocity if vel == 0 else vel
        rate = min(rate, self.config.max_steering_wheel_velocity)
        self._steer = (_clamp(angle, -self._max_swa, self._max_swa), rate, bool(enable))
        self._steer_t = self._t
        self._lat_mode = "steer"

    def apply_ulc_cmd(self, speed_mps: float, accel_limit: float = 0.0, decel_limit: float = 0.0,
                      enable_pedals: bool = True, jerk_limit_throttle: float = 0.0,
                      jerk_limit_brake: float = 0.0) -> None:
        """A ``UlcCmd`` in speed mode (``pedals_mode = SPEED_MODE``).

        Args:
            speed_mps: ``linear_velocity`` (m/s, >= 0; reverse is not emulated); capped by ``max_speed``.
            accel_limit, decel_limit: ``linear_accel`` / ``linear_decel`` (m/s^2); <= 0 = the cfg default;
                capped by ``max_accel`` / ``max_decel``.
            enable_pedals: drive the pedals (False: the vehicle coasts while enabled).
            jerk_limit_throttle, jerk_limit_brake: (m/s^3) <= 0 = the cfg ``jerk_limit``.

        Raises:
            VehicleError: non-finite values or a negative speed.
        """
        v = _finite("linear_velocity", speed_mps)
        if v < 0:
            raise VehicleError("linear_velocity must be >= 0 (reverse is not emulated), got %r" % v)
        c = self.config
        acc = _finite("linear_accel", accel_limit)
        dec = _finite("linear_decel", decel_limit)
        jt = _finite("jerk_limit_throttle", jerk_limit_throttle)
        jb = _finite("jerk_limit_brake", jerk_limit_brake)
        self._ulc = (min(v, c.max_speed),
                     min(acc, c.max_accel) if acc > 0 else c.accel_limit,
                     min(dec, c.max_decel) if dec > 0 else c.decel_limit,
                     jt if jt > 0 else c.jerk_limit,
                     jb if jb > 0 else c.jerk_limit,
                     bool(enable_pedals))
        self._ulc_t = self._t
        self._lon_mode = "ulc"

    def apply_twist(self, v: float, yaw_rate: float) -> None:
        """A ``Twist`` (``cmd_vel``): speed (m/s) and yaw rate (rad/s), as Gazelle-Sim.

        The yaw rate becomes a road-wheel angle ``atan(L * yaw_rate / max(v, TWIST_MIN_SPEED))`` (bicycle
        model at the commanded speed), driven through the same rate limit (cfg default rate) and lag; the
        speed through the speed loop with the cfg default limits.  Needs the same keepalive and, when
        ``twist_requires_enable`` (default), an engaged DBW.

        Raises:
            VehicleError: non-finite values or a negative speed.
        """
        vv = _finite("linear.x", v)
        w = _finite("angular.z", yaw_rate)
        if vv < 0:
            raise VehicleError("Twist linear.x must be >= 0 (reverse is not emulated), got %r" % vv)
        self._twist = (min(vv, self.config.max_speed), w / max(vv, TWIST_MIN_SPEED))
        self._twist_t = self._t
        self._lat_mode = "twist"
        self._lon_mode = "twist"

    def _twist_swa(self) -> float:
        assert self._twist is not None
        delta = math.atan(self._L * self._twist[1])
        return _clamp(delta * self._ratio, -self._max_swa, self._max_swa)

    def _check_timeout(self) -> None:
        if not self._enabled:
            return
        limit = self.config.dbw_timeout
        streams = [ts for ts in (self._steer_t, self._ulc_t, self._twist_t)
                   if ts is not None and ts >= self._enabled_at]
        if streams:
            stale = any(self._t - ts > limit + 1e-9 for ts in streams)
        else:
            stale = self._t - self._enabled_at > limit + 1e-9
        if stale:
            self._enabled = False
            self._timeout = True

    def _twist_active(self) -> bool:
        if self._twist is None or self._twist_t is None:
            return False
        if self._enabled:
            return True  # staleness is the DBW timeout's business
        # Gazelle-Sim style (no enable needed): the keepalive still applies, a stale Twist stops driving.
        return not self.config.twist_requires_enable and self._t - self._twist_t <= self.config.dbw_timeout + 1e-9

    # ------------------------------------------------------------------ integration

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds (sub-stepped at :data:`MAX_SUBSTEP`).

        Raises:
            VehicleError: a negative or non-finite ``dt``.
        """
        dt = _finite("dt", dt)
        if dt < 0:
            raise VehicleError("dt must be >= 0, got %r" % dt)
        n = max(1, int(math.ceil(dt / MAX_SUBSTEP - 1e-9)))
        h = dt / n
        for _ in range(n):
            if h > 0:
                self._substep(h)

    def _substep(self, h: float) -> None:
        c = self.config
        self._check_timeout()
        twist_on = self._twist_active()
        # ---- steering target
        target: Optional[float] = None
        rate = c.default_steering_wheel_velocity
        if self._lat_mode == "twist" and twist_on:
            target = self._twist_swa()
        elif self._lat_mode == "steer" and self._enabled and self._steer is not None and self._steer[2]:
            target, rate = self._steer[0], self._steer[1]
        if target is None:
            self._swa_ref = self._swa  # not driven: hold, and no jump when driven again
        else:
            self._swa_ref += _clamp(target - self._swa_ref, -rate * h, rate * h)
        swa0 = self._swa
        if c.steering_lag > 0:
            self._swa += (self._swa_ref - self._swa) * (1.0 - math.exp(-h / c.steering_lag))
        else:
            self._swa = self._swa_ref
        # ---- longitudinal
        if not self._enabled and not (twist_on and self._lon_mode == "twist"):
            v_ref, a_up, a_dn, j_up, j_dn = 0.0, c.accel_limit, c.disengaged_decel, c.jerk_limit, c.jerk_limit
            driven = True
        elif self._lon_mode == "twist" and twist_on:
            assert self._twist is not None
            v_ref, a_up, a_dn, j_up, j_dn = self._twist[0], c.accel_limit, c.decel_limit, c.jerk_limit, c.jerk_limit
            driven = True
        elif self._lon_mode == "ulc" and self._ulc is not None and self._ulc[5]:
            v_ref, a_up, a_dn, j_up, j_dn = self._ulc[:5]
            driven = True
        else:
            v_ref, a_up, a_dn, j_up, j_dn = 0.0, 0.0, c.coast_decel, c.jerk_limit, c.jerk_limit
            driven = False
        v0, a0 = self._v, self._a
        e = v_ref - v0
        if not driven:
            a_des = -c.coast_decel if v0 > 0 else 0.0
        elif e >= 0:
            # Jerk-optimal approach: accel can fall back to 0 (at j) exactly as the error reaches 0; the
            # proportional term takes over near the set speed (no limit cycle from the sqrt's slope).
            a_des = min(a_up, c.speed_gain * e, math.sqrt(2.0 * j_dn * e))
        elif v_ref > 0:
            a_des = -min(a_dn, -c.speed_gain * e, math.sqrt(-2.0 * j_up * e))
        else:
            # Stopping: the jerk-optimal profile alone reaches standstill in finite time (a brake hold).
            a_des = -min(a_dn, math.sqrt(-2.0 * j_up * e))
        self._a_des = a_des
        j = j_up if a_des > a0 else j_dn
        a1 = a0 + _clamp(a_des - a0, -j * h, j * h)
        v1 = v0 + 0.5 * (a0 + a1) * h
        if v1 <= 0.0:
            v1, a1 = 0.0, max(a1, 0.0) if v_ref > 0 else 0.0
        elif v1 > c.max_speed:
            v1, a1 = c.max_speed, min(a1, 0.0)
        self._a = a1
        self._v = v1
        # ---- kinematics: constant curvature within the sub-step, exact arc
        delta = _clamp(0.5 * (swa0 + self._swa) / self._ratio, -self._max_rwa, self._max_rwa)
        kappa = math.tan(delta) / self._L
        ds = 0.5 * (v0 + v1) * h
        dth = kappa * ds
        yaw0 = self._yaw
        if abs(dth) < 1e-9:
            self._x += ds * math.cos(yaw0 + 0.5 * dth)
            self._y += ds * math.sin(yaw0 + 0.5 * dth)
        else:
            self._x += (math.sin(yaw0 + dth) - math.sin(yaw0)) / kappa
            self._y += (math.cos(yaw0) - math.cos(yaw0 + dth)) / kappa
        self._yaw = math.remainder(yaw0 + dth, 2 * math.pi)
        self._odo += abs(ds)
        self._t += h

    # ------------------------------------------------------------------ reports

    def steering_report(self) -> SteeringReport:
        """``SteeringReport`` fields (rad, m/s)."""
        return SteeringReport(steering_wheel_angle=self._swa, steering_wheel_cmd=self._steer_cmd_angle(),
                              speed=self._v, enabled=self._enabled, timeout=self._timeout)

    def ulc_report(self) -> UlcReport:
        """``UlcReport`` fields."""
        pedals = self._enabled and ((self._lon_mode == "ulc" and self._ulc is not None and self._ulc[5])
                                    or (self._lon_mode == "twist" and self._twist is not None))
        if self._lon_mode == "twist" and self._twist is not None:
            v_ref = self._twist[0]
        elif self._ulc is not None:
            v_ref = self._ulc[0]
        else:
            v_ref = 0.0
        return UlcReport(pedals_enabled=bool(pedals),
                         steering_enabled=bool(self._enabled and self._lat_mode == "twist"),
                         coasting=bool(self._enabled and not pedals and self._v > 0),
                         timeout=self._timeout, speed_ref=v_ref, speed_meas=self._v,
                         accel_ref=self._a_des, accel_meas=self._a, max_steering_angle=self._max_swa,
                         max_steering_vel=self.config.max_steering_wheel_velocity)
