"""The paper's steering law and the actuator limits, as pure functions (paper section VII).

Sign conventions (REP 103, and Dataspeed's DBW messages): a positive road-wheel
angle, steering wheel angle or yaw rate turns the vehicle LEFT.  Image
coordinates are x right, y down, so a lane centre RIGHT of the image centre
(``cx > midx``, normalised offset > 0) must steer RIGHT, i.e. give a NEGATIVE
angle.

The law (section VII, "Lane Centering with DBW Native Commands"): from the lane
centre ``(cx, cy)``, the image centre ``midx`` and the image height, the
turning angle relative to the image's y axis is::

    offset    = (cx - midx) / midx          # lateral, > 0 = centre right of the image centre
    lookahead = (height - cy) / height      # how far up the image the centre was found
    angle     = -sensitivity * atan2(offset, lookahead)     # rad, REP 103 sign

It is clamped to the road-wheel limit, multiplied by the steering ratio to get
the steering wheel angle of ``SteeringCmd``, and, in twist mode, turned into a
yaw rate with the kinematic bicycle model ``v * tan(delta) / L``.

The message field helpers return plain frozen dataclasses whose ``as_dict()``
keys are the message's field names, so a ROS node does
``SteeringCmd(**fields.as_dict())``.  The message constants are mirrored here
(a test parses ``msg/*.msg`` and checks they agree) so that no core code
imports message modules.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Dict

from lane_following.params import require_finite

# Mirrors of message constants; test/unit/test_msgs_md5.py checks them against the msg/*.msg text.
STEERING_CMD_ANGLE = 0  # msg/SteeringCmd.msg: uint8 CMD_ANGLE=0
STEERING_CMD_TORQUE = 1  # msg/SteeringCmd.msg: uint8 CMD_TORQUE=1
STEERING_ANGLE_MAX = 10.5  # rad, msg/SteeringCmd.msg: float32 ANGLE_MAX=10.5
STEERING_VELOCITY_MAX = 17.5  # rad/s, msg/SteeringCmd.msg: float32 VELOCITY_MAX=17.5
ULC_YAW_RATE_MODE = 0  # msg/UlcCmd.msg: uint8 YAW_RATE_MODE=0
ULC_SPEED_MODE = 0  # msg/UlcCmd.msg: uint8 SPEED_MODE=0

# The bicycle model needs |delta| < 90 deg; the cfg allows at most 60 deg.
_MAX_BICYCLE_ANGLE = math.radians(89.0)  # rad


class ControlInputError(ValueError):
    """A non-finite or out-of-range input to the steering law or a limit."""


def _finite(name: str, value: float) -> float:
    return require_finite(name, value, ControlInputError)


def lane_offset_angle(cx: float, cy: float, midx: float, height: float, sensitivity: float) -> float:
    """The paper's turning angle towards the lane centre (section VII).

    ``-sensitivity * atan2((cx - midx) / midx, (height - cy) / height)``.  The
    lateral offset is not clipped (a one-line estimate may put the centre
    outside the image); atan2 keeps the angle within +-pi/2 before the
    sensitivity.

    Args:
        cx: lane centre x (px, x right).
        cy: look-ahead row of the centre (px, 0 = top row); must lie in ``[0, height]``.
        midx: image centre x (px), > 0.
        height: image height (px), > 0.
        sensitivity: the steering sensitivity multiplier (unitless, >= 0).

    Returns:
        road-wheel angle target (rad), REP 103: > 0 turns left; a centre right
        of ``midx`` gives a negative angle.  Not yet clamped.

    Raises:
        ControlInputError: a non-finite value, ``midx`` or ``height`` <= 0,
            ``cy`` outside ``[0, height]``, or a negative sensitivity.
    """
    cx = _finite("cx", cx)
    cy = _finite("cy", cy)
    midx = _finite("midx", midx)
    height = _finite("height", height)
    sensitivity = _finite("sensitivity", sensitivity)
    if midx <= 0.0:
        raise ControlInputError("midx must be > 0 px, got %r" % midx)
    if height <= 0.0:
        raise ControlInputError("height must be > 0 px, got %r" % height)
    if not 0.0 <= cy <= height:
        # Below the image the look-ahead turns negative and atan2 would point backwards.
        raise ControlInputError("cy=%r px is outside the image rows [0, %r]" % (cy, height))
    if sensitivity < 0.0:
        raise ControlInputError("sensitivity must be >= 0, got %r (a negative value would invert the steering)"
                                % sensitivity)
    offset = (cx - midx) / midx
    lookahead = (height - cy) / height
    return -sensitivity * math.atan2(offset, lookahead)


def clamp_road_wheel_angle(angle: float, max_angle: float) -> float:
    """Clamp a road-wheel angle (rad) to ``[-max_angle, max_angle]``.

    Raises:
        ControlInputError: a non-finite value or a negative ``max_angle``.
    """
    angle = _finite("angle", angle)
    max_angle = _finite("max_angle", max_angle)
    if max_angle < 0.0:
        raise ControlInputError("max_angle must be >= 0 rad, got %r" % max_angle)
    return min(max(angle, -max_angle), max_angle)


def rate_limit(prev: float, target: float, max_rate: float, dt: float) -> float:
    """Move from ``prev`` towards ``target`` by at most ``max_rate * dt``.

    Args:
        prev: the value sent last (e.g. rad).
        target: the wanted value (same unit).
        max_rate: the largest rate of change (unit/s), >= 0.
        dt: time since ``prev`` was sent (s), >= 0.

    Raises:
        ControlInputError: a non-finite value, or a negative ``max_rate`` or ``dt``.
    """
    prev = _finite("prev", prev)
    target = _finite("target", target)
    max_rate = _finite("max_rate", max_rate)
    dt = _finite("dt", dt)
    if max_rate < 0.0:
        raise ControlInputError("max_rate must be >= 0, got %r" % max_rate)
    if dt < 0.0:
        raise ControlInputError("dt must be >= 0 s, got %r" % dt)
    step = max_rate * dt
    return prev + min(max(target - prev, -step), step)


def max_road_wheel_angle(max_road_wheel_angle_rad: float, steering_ratio: float) -> float:
    """The effective road-wheel limit (rad): the configured one, or less where the ratio
    would push the steering wheel past ``SteeringCmd.ANGLE_MAX``, so both angles stay consistent."""
    ratio = _finite("steering_ratio", steering_ratio)
    if ratio <= 0.0:
        raise ControlInputError("steering_ratio must be > 0, got %r" % ratio)
    return min(_finite("max_road_wheel_angle", max_road_wheel_angle_rad), STEERING_ANGLE_MAX / ratio)


def road_to_steering_wheel_angle(road_wheel_angle: float, steering_ratio: float) -> float:
    """Steering wheel angle (rad) = road-wheel angle (rad) * ratio, clamped to ``SteeringCmd.ANGLE_MAX``.

    Raises:
        ControlInputError: a non-finite value or a ratio <= 0.
    """
    angle = _finite("road_wheel_angle", road_wheel_angle)
    ratio = _finite("steering_ratio", steering_ratio)
    if ratio <= 0.0:
        raise ControlInputError("steering_ratio must be > 0, got %r" % ratio)
    return min(max(angle * ratio, -STEERING_ANGLE_MAX), STEERING_ANGLE_MAX)


def steering_wheel_velocity(deg_per_s: float) -> float:
    """The steering wheel angle velocity limit (deg/s) in rad/s, within ``(0, SteeringCmd.VELOCITY_MAX]``.

    0 means "DBW default" in ``SteeringCmd``, so a positive limit is required.
    """
    v = _finite("steering_wheel_velocity_deg", deg_per_s)
    if v <= 0.0:
        raise ControlInputError("steering wheel velocity must be > 0 deg/s, got %r" % v)
    return min(math.radians(v), STEERING_VELOCITY_MAX)


def bicycle_yaw_rate(speed: float, road_wheel_angle: float, wheelbase: float, gain: float = 1.0) -> float:
    """Kinematic bicycle model yaw rate (rad/s) = ``gain * speed * tan(angle) / wheelbase`` (twist mode).

    Args:
        speed: forward speed (m/s).
        road_wheel_angle: rad, REP 103 (> 0 left gives yaw rate > 0 at positive speed); |angle| < 89 deg.
        wheelbase: m, > 0.
        gain: unitless multiplier.

    Raises:
        ControlInputError: a non-finite value, a wheelbase <= 0 or |angle| >= 89 deg.
    """
    speed = _finite("speed", speed)
    angle = _finite("road_wheel_angle", road_wheel_angle)
    wheelbase = _finite("wheelbase", wheelbase)
    gain = _finite("gain", gain)
    if wheelbase <= 0.0:
        raise ControlInputError("wheelbase must be > 0 m, got %r" % wheelbase)
    if abs(angle) > _MAX_BICYCLE_ANGLE:
        raise ControlInputError("road_wheel_angle %r rad is too close to 90 deg for the bicycle model" % angle)
    return gain * speed * math.tan(angle) / wheelbase


# --------------------------------------------------------------------------
# Message field values (the node copies them into the messages)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class _Fields:
    def as_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SteeringCmdFields(_Fields):
    """Field values of ``SteeringCmd`` (msg/SteeringCmd.msg); names equal the message's."""

    steering_wheel_angle_cmd: float  # rad, within +-ANGLE_MAX
    steering_wheel_angle_velocity: float  # rad/s, within (0, VELOCITY_MAX]
    steering_wheel_torque_cmd: float = 0.0  # Nm, unused in CMD_ANGLE
    cmd_type: int = STEERING_CMD_ANGLE
    enable: bool = False
    clear: bool = False
    ignore: bool = False
    calibrate: bool = False
    quiet: bool = False
    alert: bool = False
    count: int = 0  # watchdog counter, uint8


@dataclass(frozen=True)
class UlcCmdFields(_Fields):
    """Field values of ``UlcCmd`` (msg/UlcCmd.msg) in SPEED_MODE; steering stays with SteeringCmd."""

    clear: bool = False
    enable_pedals: bool = False
    enable_steering: bool = False
    enable_shifting: bool = False
    shift_from_park: bool = False
    coast_decel: bool = False
    linear_velocity: float = 0.0  # m/s
    accel_cmd: float = 0.0  # m/s^2, ACCEL_MODE only
    linear_accel: float = 0.0  # m/s^2
    linear_decel: float = 0.0  # m/s^2
    jerk_limit_throttle: float = 0.0  # m/s^3, 0 = ULC default
    jerk_limit_brake: float = 0.0  # m/s^3, 0 = ULC default
    yaw_command: float = 0.0
    angular_accel: float = 0.0
    lateral_accel: float = 0.0
    steering_mode: int = ULC_YAW_RATE_MODE
    pedals_mode: int = ULC_SPEED_MODE


@dataclass(frozen=True)
class TwistFields(_Fields):
    """``geometry_msgs/Twist`` values on ``cmd_vel``: ``linear.x`` (m/s) and ``angular.z`` (rad/s, > 0 left)."""

    linear_x: float = 0.0
    angular_z: float = 0.0


def steering_cmd_fields(steering_wheel_angle: float, velocity: float, enable: bool,
                        count: int = 0) -> SteeringCmdFields:
    """``SteeringCmd`` in CMD_ANGLE mode.

    Args:
        steering_wheel_angle: rad, REP 103 (> 0 left); clamped to +-ANGLE_MAX.
        velocity: steering wheel angle velocity limit (rad/s); clamped to (0, VELOCITY_MAX].
        enable: ``SteeringCmd.enable``.
        count: watchdog counter; taken modulo 256 (uint8).
    """
    angle = min(max(_finite("steering_wheel_angle", steering_wheel_angle), -STEERING_ANGLE_MAX), STEERING_ANGLE_MAX)
    vel = _finite("velocity", velocity)
    if vel <= 0.0:
        raise ControlInputError("velocity must be > 0 rad/s (0 would mean the DBW default), got %r" % vel)
    return SteeringCmdFields(steering_wheel_angle_cmd=angle,
                             steering_wheel_angle_velocity=min(vel, STEERING_VELOCITY_MAX),
                             cmd_type=STEERING_CMD_ANGLE, enable=bool(enable), count=int(count) % 256)


def ulc_cmd_fields(speed: float, enable: bool, linear_accel: float, linear_decel: float,
                   jerk_limit_throttle: float = 0.0, jerk_limit_brake: float = 0.0) -> UlcCmdFields:
    """``UlcCmd`` in SPEED_MODE: ``linear_velocity = speed``; pedals and shifting (out of park) follow ``enable``.

    Args:
        speed: m/s, >= 0 (the controller never reverses).
        enable: sets ``enable_pedals``, ``enable_shifting`` and ``shift_from_park``.
        linear_accel, linear_decel: m/s^2, >= 0; 0 = the ULC's default (what the REU code sent).
        jerk_limit_throttle, jerk_limit_brake: m/s^3, >= 0; 0 = the ULC's default.  As in Dataspeed's
            ULC, the throttle limit bounds the rate at which the acceleration command rises (releasing the
            brake at the end of a stop included), the brake limit the rate at which it falls.
    """
    speed = _finite("speed", speed)
    if speed < 0.0:
        raise ControlInputError("speed must be >= 0 m/s, got %r" % speed)
    accel = _finite("linear_accel", linear_accel)
    decel = _finite("linear_decel", linear_decel)
    if accel < 0.0 or decel < 0.0:
        raise ControlInputError("linear_accel and linear_decel must be >= 0 m/s^2 (0 = the ULC's default), got "
                                "%r, %r" % (accel, decel))
    jt = _finite("jerk_limit_throttle", jerk_limit_throttle)
    jb = _finite("jerk_limit_brake", jerk_limit_brake)
    if jt < 0.0 or jb < 0.0:
        raise ControlInputError("jerk limits must be >= 0 m/s^3 (0 = ULC default), got %r, %r" % (jt, jb))
    on = bool(enable)
    return UlcCmdFields(enable_pedals=on, enable_steering=False, enable_shifting=on, shift_from_park=on,
                        linear_velocity=speed, linear_accel=accel, linear_decel=decel,
                        jerk_limit_throttle=jt, jerk_limit_brake=jb,
                        steering_mode=ULC_YAW_RATE_MODE, pedals_mode=ULC_SPEED_MODE)


def twist_fields(speed: float, yaw_rate: float) -> TwistFields:
    """``Twist`` on ``cmd_vel``: ``linear.x = speed`` (m/s), ``angular.z = yaw_rate`` (rad/s, > 0 left)."""
    return TwistFields(linear_x=_finite("speed", speed), angular_z=_finite("yaw_rate", yaw_rate))
