"""The Vehicle Controller core (paper section VII): lane centre -> steering and speed setpoints, fail-safe.

ROS-free; ``lane_following.ros.controller_node`` adapts it: each ``LaneCenter``
becomes a :class:`~lane_following.lane.LaneEstimate` and a call to
:meth:`VehicleControllerCore.on_lane_center`; a timer calls
:meth:`VehicleControllerCore.on_timer` every :attr:`VehicleControllerCore.timer_period`
and publishes what :meth:`VehicleControllerCore.enable_events` returns;
``vehicle/dbw_enabled``, ``vehicle/steering_report`` and the e-stop go to
:meth:`~VehicleControllerCore.on_dbw_enabled`, :meth:`~VehicleControllerCore.on_steering_report`
and :meth:`~VehicleControllerCore.set_estop`; dynamic_reconfigure changes go to
:meth:`VehicleControllerCore.set_config`, whose :class:`Event` list says when
drive_on turned on or off.  Each returned :class:`Command` carries the field
values of ``SteeringCmd`` + ``UlcCmd`` (mode ``dbw``) or ``Twist`` (mode
``twist``).  All times are float seconds passed in by the caller (the core has
no clock), on one clock: ``stamp`` is the estimate's capture time
(``LaneCenter.header.stamp``), ``now`` the time of the call.

Behaviour:

* Steering law: :func:`lane_following.control.law.lane_offset_angle`, clamped to
  the road-wheel limit, rate-limited at ``steering_wheel_velocity_deg / steering_ratio``
  per second of road-wheel angle (the same limit is sent to the DBW), times the
  steering ratio for ``SteeringCmd``; in twist mode the bicycle model
  ``yaw_rate_gain * v * tan(delta) / wheelbase`` gives ``angular.z`` (``twist_law: ours``), or the
  original REU controller's ``-atan2(offset, lookahead) * twist_multiplier`` of the last good estimate
  (``twist_law: reu``, :mod:`lane_following.control.reu`; not rate-limited, 0 whenever the speed is 0).
  REP 103 signs: > 0 turns left; a lane centre right of the image centre steers right.
  With ``steering_law`` pure_pursuit or curvature (:mod:`lane_following.control.geometric`) the target is
  instead ``atan(wheelbase * kappa)`` of the law's curvature on the frame's lane model (the ``model``
  argument of :meth:`VehicleControllerCore.on_lane_center`); a frame without a valid model is blind.
* Timing: a command goes out for every estimate; the timer re-sends when waiting
  for its next tick would leave more than ``heartbeat_period`` between commands,
  or at once when the safety state changed.  On wall time the node's timer is no
  grid: it wakes at :meth:`VehicleControllerCore.next_send_due`, ``heartbeat_margin``
  before the heartbeat would run out.  The setpoint keeps moving towards its
  target at the rate limit on re-sends, so the steering ramps at the timer rate
  rather than in camera-frame steps.
* Safety state (:class:`SafetyReason`, in priority order): ESTOP (the e-stop
  input; latched when ``estop_latch``), ESTOP_SILENT (e-stop liveness, below),
  DRIVE_OFF, DBW_DISENGAGED / DRIVER_OVERRIDE / DBW_FAULT (below), a latched
  fault (``fault_latch``), NO_INPUT_YET, INVALID_INPUT, STALE (the estimate's own
  ``stale`` flag, or ``now - stamp`` or ``now - receive time`` over
  ``stale_timeout``), NO_LINES_TIMEOUT, INTERNAL_ERROR (any exception in the
  core).  Anything but OK commands speed 0, and a stop carries ``stop_decel`` and
  ``stop_jerk`` (UlcCmd ``linear_decel``, ``jerk_limit_brake`` and
  ``jerk_limit_throttle``: a stop from 2 m/s is at standstill within 1.0 s in the
  simulator).  On faults the steering is held at the last angle sent; with
  DRIVE_OFF it keeps following the lane (the DBW is disabled then, so the
  setpoint is ready when it is enabled).  ``new_reason`` is true on the first
  command of each reason so the node logs it once.
* Re-arm: switching drive_on off and on again clears every latch (faults,
  a released e-stop, e-stop silence, DBW disengagement) and forgets the input
  history (stamps, the good-frame window, the expected image size).
* Latches: with ``fault_latch`` (default) STALE, NO_LINES_TIMEOUT, INVALID_INPUT
  and INTERNAL_ERROR while armed stop the car until re-arm; without it driving
  resumes when good input returns.  DBW disengagement and e-stop silence always
  need a re-arm (nothing but the operator may re-engage a car that a driver or
  the DBW took back).
* Input plausibility (INVALID_INPUT, the :class:`InputFault` named in the
  command): a known status; finite values; width and height within
  ``[MIN_IMAGE_PX, MAX_IMAGE_PX]`` and equal to the size of the first accepted
  estimate since the last re-arm (the detector's input size is fixed by the
  preprocessor's crop: a different size is a fault until re-arm); ``midx``
  (when given) within ``MIDX_TOLERANCE_PX`` of ``width / 2``; ``cy`` within the
  image rows; ``|cx - midx| / midx`` at most ``max_lane_offset``; ``confidence``
  within [0, 1]; ``line_count`` (when given) equal to the lines received and
  consistent with the status (NO_LINES: 0, ONE_LINE: 0 or 1, TWO_LINES: 0 or
  >= 2, 0 meaning "not reported"); a capture stamp at most ``stale_timeout`` in
  the future.  A rejected estimate never becomes the time reference: later good
  frames are judged on their own.
* Lane lost (NO_LINES_TIMEOUT): a frame is *good* when it has a centre (ONE_LINE,
  TWO_LINES, HELD) and ``confidence >= min_confidence``; otherwise (NO_LINES, or a
  low confidence) it is *blind* and holds the steering target and speed.  The
  first blind frame starts a blind period; it ends only when, among the frames
  captured since it started and within the last ``good_window_s``, the share of
  good frames reaches ``min_good_share``.  A blind period of ``no_lines_timeout``
  stops the car.  One good frame among blind ones therefore cannot restart the
  timer: 96 % NO_LINES with a TWO_LINES every 0.9 s stops at ``no_lines_timeout``
  after the first NO_LINES and stays stopped.
* E-stop liveness: with ``estop_timeout`` > 0, once any e-stop message has been
  received (the publisher is expected to repeat its state, e.g. Bool false at
  10 Hz), a silence longer than ``estop_timeout`` while armed is ESTOP_SILENT
  until re-arm (and a re-arm while still silent stops again at once); with
  ``estop_required`` driving needs an e-stop message first.  Once heard, the
  publisher stays expected until ``estop_timeout`` is set to 0.
* DBW: after drive_on turns on, :meth:`VehicleControllerCore.enable_events`
  (re-)sends ``vehicle/enable`` every ``ENABLE_RETRY`` s until the DBW reports
  ``dbw_enabled`` true, for ``ENABLE_WAIT`` s at most (``vehicle/enable`` is not
  latched, so an enable sent before the DBW subscribed is lost).  Once the DBW
  has reported enabled, a report of false (driver override, DBW timeout) is
  DBW_DISENGAGED; a SteeringReport with ``override`` or a fault flag while armed
  is DRIVER_OVERRIDE / DBW_FAULT.  These command speed 0 with ``enable`` false
  (pedals, shifting and steering released to the driver) and are never
  re-enabled here: the operator re-arms with drive_on.
* HELD and ONE_LINE estimates steer like TWO_LINES.  An estimate whose capture
  stamp is older than the last one used is dropped (counted in
  :attr:`VehicleControllerCore.dropped_out_of_order`).
"""
from __future__ import annotations

import collections
import enum
import math
from dataclasses import dataclass
from typing import Any, Deque, Dict, List, Optional, Sequence, Tuple

from lane_following.control.law import (
    ControlInputError,
    SteeringCmdFields,
    TwistFields,
    UlcCmdFields,
    bicycle_yaw_rate,
    clamp_road_wheel_angle,
    lane_offset_angle,
    max_road_wheel_angle,
    rate_limit,
    road_to_steering_wheel_angle,
    steering_cmd_fields,
    steering_wheel_velocity,
    twist_fields,
    ulc_cmd_fields,
)
from lane_following.control.geometric import STEERING_LAWS, geometric_road_wheel_angle
from lane_following.control.reu import reu_twist_yaw_rate
from lane_following.lane import LaneStatus
from lane_following.params import ConfigBase, ConfigError, cfg_field

MODES = ("dbw", "twist")
TWIST_LAWS = ("ours", "reu")

# Float noise in timer stamps must not skip a heartbeat.
_TIME_EPS = 1e-9  # s

ENABLE_WAIT = 10.0  # s: how long an enable is retried until the DBW reports enabled
ENABLE_RETRY = 0.5  # s: between two enables while waiting

# Plausible detector input sizes: the preprocessor's crop of a camera frame.
MIN_IMAGE_PX = 16  # px, each side
MAX_IMAGE_PX = 8192  # px, each side
# LaneCenter.midx is float32 width / 2; a detector using (width - 1) / 2 is still consistent.
MIDX_TOLERANCE_PX = 1.0  # px
# The most line segments a LaneCenter may report (the detectors report at most 2).
MAX_LINES = 16

# Mirrors of msg/SteeringReport.msg's fault flags (checked against the .msg by test/unit/test_controller.py).
STEERING_REPORT_FAULTS = ("fault_wdc", "fault_bus1", "fault_bus2", "fault_calibration", "fault_power")


class SafetyReason(enum.Enum):
    """Why the last command is what it is; anything but OK commands speed 0."""

    OK = "ok"
    DRIVE_OFF = "drive_off"
    NO_INPUT_YET = "no_input_yet"
    STALE = "stale"
    NO_LINES_TIMEOUT = "no_lines_timeout"
    INVALID_INPUT = "invalid_input"
    ESTOP = "estop"
    ESTOP_SILENT = "estop_silent"
    DBW_DISENGAGED = "dbw_disengaged"
    DRIVER_OVERRIDE = "driver_override"
    DBW_FAULT = "dbw_fault"
    INTERNAL_ERROR = "internal_error"


# Reasons that stop the vehicle because the input or the core went wrong (latched when fault_latch is set).
FAULTS = frozenset([SafetyReason.STALE, SafetyReason.NO_LINES_TIMEOUT, SafetyReason.INVALID_INPUT,
                    SafetyReason.INTERNAL_ERROR])
# Reasons that hand the vehicle back to the driver: the command releases the pedals and the steering.
DBW_REASONS = frozenset([SafetyReason.DBW_DISENGAGED, SafetyReason.DRIVER_OVERRIDE, SafetyReason.DBW_FAULT])


class InputFault(enum.Enum):
    """The named reason an estimate was rejected (INVALID_INPUT)."""

    STATUS = "status"  # not a LaneStatus value
    NOT_FINITE = "not_finite"  # NaN / inf / not a number in a field or the stamp
    IMAGE_SIZE = "image_size"  # width or height outside [MIN_IMAGE_PX, MAX_IMAGE_PX]
    IMAGE_SIZE_CHANGED = "image_size_changed"  # differs from the first estimate since re-arm
    MIDX = "midx"  # midx inconsistent with width
    CX_RANGE = "cx_range"  # |cx - midx| / midx above max_lane_offset
    CY_RANGE = "cy_range"  # cy outside the image rows
    CONFIDENCE = "confidence"  # outside [0, 1]
    LINE_COUNT = "line_count"  # inconsistent with the lines sent or the status
    STAMP_FUTURE = "stamp_future"  # captured more than stale_timeout after now


class Event(enum.Enum):
    """Something for the node to publish: ``std_msgs/Empty`` on ``vehicle/enable`` or ``vehicle/disable``.

    :meth:`VehicleControllerCore.set_config` returns ENABLE when drive_on turns on (a caller whose enable
    cannot be lost, such as the lock-step simulator, enables at once; a ROS node publishes the ENABLEs of
    :meth:`VehicleControllerCore.enable_events` instead, which retries) and DISABLE when it turns off.
    """

    ENABLE = "enable"
    DISABLE = "disable"


class EnableState(enum.Enum):
    """Progress of the enable request made by the last drive_on."""

    IDLE = "idle"  # drive_on is off
    PENDING = "pending"  # (re-)sending vehicle/enable until the DBW reports enabled
    CONFIRMED = "confirmed"  # the DBW reported enabled since the last drive_on
    GAVE_UP = "gave_up"  # no report within ENABLE_WAIT s


class _Rejected(ControlInputError):
    """An estimate failed a plausibility check."""

    def __init__(self, fault: InputFault, message: str) -> None:
        super().__init__(message)
        self.fault = fault


@dataclass(frozen=True)
class VehicleControllerConfig(ConfigBase):
    """Mirror of ``cfg/VehicleController.cfg`` (units and meaning: see the cfg descriptions).

    Raises:
        ConfigError: a value outside its cfg range, an unknown ``mode``, ``speed > speed_limit``, or
            ``estop_required`` without an ``estop_timeout``.
    """

    CFG = "VehicleController"

    # activation
    drive_on: bool = cfg_field(False)
    mode: str = cfg_field("dbw")
    # speed
    speed: float = cfg_field(1.0, 0.0, 11.0)  # m/s
    speed_limit: float = cfg_field(3.0, 0.0, 11.0)  # m/s
    accel_limit: float = cfg_field(0.5, 0.0, 3.0)  # m/s^2, 0 = the ULC's default
    decel_limit: float = cfg_field(1.0, 0.0, 5.0)  # m/s^2, 0 = the ULC's default
    stop_decel: float = cfg_field(3.0, 0.1, 5.0)  # m/s^2
    stop_jerk: float = cfg_field(8.0, 1.0, 50.0)  # m/s^3
    # steering
    sensitivity: float = cfg_field(1.0, 0.05, 5.0)  # unitless
    steering_ratio: float = cfg_field(16.2, 1.0, 30.0)  # unitless
    max_road_wheel_angle_deg: float = cfg_field(37.0, 0.0, 60.0)  # deg
    steering_wheel_velocity_deg: float = cfg_field(300.0, 1.0, 1000.0)  # deg/s
    # twist
    wheelbase: float = cfg_field(1.75, 0.1, 10.0)  # m
    yaw_rate_gain: float = cfg_field(1.0, 0.0, 5.0)  # unitless
    # twist_law
    twist_law: str = cfg_field("ours")
    twist_multiplier: float = cfg_field(1.0, 0.0, 2.0)  # rad/s per rad
    # safety
    stale_timeout: float = cfg_field(0.15, 0.02, 0.5)  # s
    no_lines_timeout: float = cfg_field(1.0, 0.0, 3.0)  # s
    good_window_s: float = cfg_field(0.5, 0.05, 3.0)  # s
    min_good_share: float = cfg_field(0.6, 0.1, 1.0)  # unitless
    min_confidence: float = cfg_field(0.1, 0.01, 1.0)  # unitless
    max_lane_offset: float = cfg_field(2.0, 0.5, 5.0)  # unitless, |cx - midx| / midx
    heartbeat_period: float = cfg_field(0.02, 0.005, 0.05)  # s
    heartbeat_margin: float = cfg_field(0.003, 0.001, 0.025)  # s, at most 0.4 heartbeat_period in effect
    estop_timeout: float = cfg_field(0.0, 0.0, 2.0)  # s, 0 = off
    estop_required: bool = cfg_field(False)
    estop_latch: bool = cfg_field(True)
    fault_latch: bool = cfg_field(True)
    # steering_law (issue 12: geometric steering on the lane model; control/geometric.py)
    steering_law: str = cfg_field("paper")
    lookahead_time_s: float = cfg_field(1.5, 0.0, 10.0)  # s
    lookahead_min_m: float = cfg_field(3.5, 0.5, 50.0)  # m
    lookahead_max_m: float = cfg_field(8.0, 0.5, 50.0)  # m
    curvature_k_offset: float = cfg_field(0.3, 0.0, 5.0)  # 1/m^2
    curvature_k_heading: float = cfg_field(1.2, 0.0, 10.0)  # 1/m
    lookahead_curvature_gain: float = cfg_field(0.0, 0.0, 5.0)  # unitless, 0 = off
    lookahead_curve_min_m: float = cfg_field(2.5, 0.5, 50.0)  # m
    stanley_gain: float = cfg_field(2.5, 0.0, 20.0)  # unitless (1/s per m/s)
    stanley_softening: float = cfg_field(1.0, 0.01, 10.0)  # m/s

    def check(self) -> None:
        self._check_steering_law()
        if self.mode not in MODES:
            raise ConfigError("VehicleControllerConfig.mode must be one of %s, got %r" % (", ".join(MODES), self.mode))
        if self.twist_law not in TWIST_LAWS:
            raise ConfigError("VehicleControllerConfig.twist_law must be one of %s, got %r"
                              % (", ".join(TWIST_LAWS), self.twist_law))
        if self.speed > self.speed_limit:
            raise ConfigError("VehicleControllerConfig.speed=%r m/s exceeds speed_limit=%r m/s"
                              % (self.speed, self.speed_limit))
        if self.estop_required and self.estop_timeout <= 0.0:
            raise ConfigError("VehicleControllerConfig.estop_required needs estop_timeout > 0 s")

    def _check_steering_law(self) -> None:
        if self.steering_law not in STEERING_LAWS:
            raise ConfigError("VehicleControllerConfig.steering_law must be one of %s, got %r"
                              % (", ".join(STEERING_LAWS), self.steering_law))

    @property
    def max_road_wheel_angle_rad(self) -> float:
        """Effective road-wheel limit (rad): the cfg's, or less where the ratio would exceed ANGLE_MAX."""
        return max_road_wheel_angle(math.radians(self.max_road_wheel_angle_deg), self.steering_ratio)

    @property
    def steering_wheel_velocity_radps(self) -> float:
        """Steering wheel angle velocity limit (rad/s), at most ``SteeringCmd.VELOCITY_MAX``."""
        return steering_wheel_velocity(self.steering_wheel_velocity_deg)

    @property
    def road_wheel_rate_radps(self) -> float:
        """Road-wheel angle rate limit (rad/s) implied by the steering wheel velocity and the ratio."""
        return self.steering_wheel_velocity_radps / self.steering_ratio


@dataclass(frozen=True)
class Command:
    """One controller output; the node copies :meth:`steering_cmd` + :meth:`ulc_cmd` or :meth:`twist`.

    Attributes:
        now: time the command was made (s, the caller's clock).
        seq: command counter (starts at 1); ``SteeringCmd.count`` is ``seq % 256``.
        mode: ``"dbw"`` or ``"twist"``: which messages to publish.
        speed_mps: commanded speed (m/s, >= 0); 0 unless ``reason`` is OK.
        road_wheel_angle_rad: rad, REP 103 (> 0 left), clamped and rate-limited.
        steering_wheel_angle_rad: ``road_wheel_angle_rad * steering_ratio`` (rad, within +-ANGLE_MAX).
        steering_wheel_velocity_radps: the DBW's steering wheel velocity limit (rad/s).
        yaw_rate_radps: bicycle-model yaw rate (rad/s, > 0 left) for ``Twist.angular.z``.
        linear_accel_mps2, linear_decel_mps2: UlcCmd limits (m/s^2); the decel is ``stop_decel`` unless OK.
        enable: ``SteeringCmd.enable`` and ``UlcCmd.enable_pedals`` / shifting: drive_on, false once the DBW
            handed the car back to the driver.
        reason: the safety state.
        new_reason: true on the first command with this reason (log it once).
        detail: human-readable cause of a non-OK reason.
        jerk_limit_mps3: UlcCmd ``jerk_limit_brake`` and ``jerk_limit_throttle`` (m/s^3): ``stop_jerk`` on a
            stop, 0 (the ULC's default) while driving.
        input_fault: the plausibility check an INVALID_INPUT estimate failed, else None.
    """

    now: float
    seq: int
    mode: str
    speed_mps: float
    road_wheel_angle_rad: float
    steering_wheel_angle_rad: float
    steering_wheel_velocity_radps: float
    yaw_rate_radps: float
    linear_accel_mps2: float
    linear_decel_mps2: float
    enable: bool
    reason: SafetyReason
    new_reason: bool
    detail: str = ""
    jerk_limit_mps3: float = 0.0
    input_fault: Optional[InputFault] = None

    @property
    def ok(self) -> bool:
        return self.reason is SafetyReason.OK

    def steering_cmd(self) -> SteeringCmdFields:
        """``SteeringCmd`` field values (CMD_ANGLE)."""
        return steering_cmd_fields(self.steering_wheel_angle_rad, self.steering_wheel_velocity_radps,
                                   self.enable, self.seq)

    def ulc_cmd(self) -> UlcCmdFields:
        """``UlcCmd`` field values (SPEED_MODE, ``linear_velocity = speed_mps``)."""
        return ulc_cmd_fields(self.speed_mps, self.enable, self.linear_accel_mps2, self.linear_decel_mps2,
                              self.jerk_limit_mps3, self.jerk_limit_mps3)

    def twist(self) -> TwistFields:
        """``Twist`` field values for ``cmd_vel``."""
        return twist_fields(self.speed_mps, self.yaw_rate_radps)


@dataclass(frozen=True)
class ControllerStatus:
    """The safety state for a status topic or a dashboard (:meth:`VehicleControllerCore.status`).

    Attributes:
        reason: the last command's reason (None before the first command); ``detail`` its cause.
        input_fault: the failed plausibility check of the last INVALID_INPUT, else None.
        armed: drive_on; ``enable``: the last command's enable flag; ``speed_mps`` its speed.
        enable_state: progress of the enable request; ``dbw_enabled``: the DBW's last report (None: none
            since drive_on).
        good_share: share of good frames over the last ``good_window_s`` (None: no frames).
        blind_s: how long the current blind period has lasted (s, None: not blind).
        dropped_out_of_order: estimates dropped because an older one came after a newer one.
    """

    now: float
    reason: Optional[SafetyReason]
    detail: str
    input_fault: Optional[InputFault]
    armed: bool
    enable: bool
    speed_mps: float
    enable_state: EnableState
    dbw_enabled: Optional[bool]
    estop_latched: bool
    good_share: Optional[float]
    blind_s: Optional[float]
    dropped_out_of_order: int

    def as_dict(self) -> Dict[str, Any]:
        """Plain values (enums as their names) for JSON."""
        return {"now": self.now, "reason": None if self.reason is None else self.reason.name,
                "detail": self.detail, "input_fault": None if self.input_fault is None else self.input_fault.name,
                "armed": self.armed, "enable": self.enable, "speed_mps": self.speed_mps,
                "enable_state": self.enable_state.name, "dbw_enabled": self.dbw_enabled,
                "estop_latched": self.estop_latched, "good_share": self.good_share, "blind_s": self.blind_s,
                "dropped_out_of_order": self.dropped_out_of_order}


def _is_finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _require(ok: bool, fault: InputFault, message: str) -> None:
    if not ok:
        raise _Rejected(fault, message)


MARGIN_CAP_FRACTION = 0.4  # of heartbeat_period: the largest heartbeat margin (VehicleControllerCore.margin_cap)
LATE_FACTOR = 2.0  # the heartbeat margin is at least this times the wake-ups' recent worst lateness


class VehicleControllerCore:
    """The fail-safe lane-following controller (see the module docstring for the behaviour).

    Args:
        config: initial parameters; its ``drive_on`` arms the controller at once
            (:meth:`initial_events` then returns ``[Event.ENABLE]`` for the caller to act on).

    State kept between calls: the latest accepted estimate's stamps and status, the
    good-frame window and blind period, the expected image size, the steering target
    and the angle last sent, the e-stop, DBW and fault latches, the enable request,
    the time, reason and counter of the last command.  :meth:`reset` forgets the
    input and timing (use it when the clock jumps back, e.g. a bag restarts) but
    keeps drive_on and the latches; a re-arm (drive_on off -> on) clears both.
    """

    def __init__(self, config: Optional[VehicleControllerConfig] = None) -> None:
        config = VehicleControllerConfig() if config is None else config
        _check_config_type(config)
        self._config = config
        self._armed = bool(config.drive_on)
        self._estop_input = False
        self._estop_latched = False
        self._estop_heard_at = None  # type: Optional[float]
        self._estop_silent = None  # type: Optional[str]
        self._fault_latched = None  # type: Optional[Tuple[SafetyReason, str, Optional[InputFault]]]
        self._dbw_fault = None  # type: Optional[Tuple[SafetyReason, str]]
        self._dbw_enabled = None  # type: Optional[bool]
        self._enable_state = EnableState.PENDING if self._armed else EnableState.IDLE
        self._enable_started = None  # type: Optional[float]
        self._enable_sent_at = None  # type: Optional[float]
        self._seq = 0
        self._last_command = None  # type: Optional[Command]
        self.dropped_out_of_order = 0
        self.reset()

    def reset(self) -> None:
        """Forget the input, the steering state and the command timing; keep drive_on and the latches."""
        self._clear_input()
        self._target = 0.0  # rad, road wheel, unclamped
        self._target_xy = (0.0, 1.0)  # (offset, lookahead) of the last good estimate, for twist_law reu
        self._parsed_xy = (0.0, 1.0)  # the same of the estimate _parse accepted last
        self._angle = 0.0  # rad, road wheel, last sent
        self._last_sent = None  # type: Optional[float]
        self._last_reason = None  # type: Optional[SafetyReason]

    def _clear_input(self) -> None:
        self._have_input = False
        self._last_stamp = None  # type: Optional[float]
        self._last_receive = None  # type: Optional[float]
        self._input_stale_flag = False
        self._input_error = None  # type: Optional[Tuple[InputFault, str]]
        self._image_size = None  # type: Optional[Tuple[int, int]]
        self._window: Deque[Tuple[float, bool]] = collections.deque()  # (capture stamp, good)
        self._blind_since = None  # type: Optional[float]

    # ------------------------------------------------------------------ properties

    @property
    def config(self) -> VehicleControllerConfig:
        return self._config

    @property
    def armed(self) -> bool:
        """drive_on as last announced by an :class:`Event` (or the initial config)."""
        return self._armed

    @property
    def estop_latched(self) -> bool:
        return self._estop_latched

    @property
    def enable_state(self) -> EnableState:
        return self._enable_state

    @property
    def timer_period(self) -> float:
        """Period (s) at which the node must call :meth:`on_timer`: ``heartbeat_period / 2``.

        Sending when the next tick would be too late keeps every gap within
        ``heartbeat_period``; a timer at the heartbeat rate itself could only
        guarantee twice that.
        """
        return self._config.heartbeat_period / 2.0

    @property
    def last_reason(self) -> Optional[SafetyReason]:
        return self._last_reason

    def good_share(self) -> Optional[float]:
        """Share of good frames among those captured within ``good_window_s`` of the newest (None: none)."""
        if not self._window:
            return None
        return sum(1 for _, good in self._window if good) / float(len(self._window))

    def status(self, now: float) -> ControllerStatus:
        """The safety state after the last command (for a status topic)."""
        c = self._last_command
        blind = None if self._blind_since is None or not _is_finite(now) else max(0.0, now - self._blind_since)
        return ControllerStatus(now=float(now) if _is_finite(now) else float("nan"),
                                reason=None if c is None else c.reason, detail="" if c is None else c.detail,
                                input_fault=None if c is None else c.input_fault, armed=self._armed,
                                enable=False if c is None else c.enable, speed_mps=0.0 if c is None else c.speed_mps,
                                enable_state=self._enable_state, dbw_enabled=self._dbw_enabled,
                                estop_latched=self._estop_latched, good_share=self.good_share(), blind_s=blind,
                                dropped_out_of_order=self.dropped_out_of_order)

    # ------------------------------------------------------------------ configuration and DBW

    def initial_events(self) -> List[Event]:
        """``[Event.ENABLE]`` when the constructor's config had drive_on set, else ``[]``."""
        return [Event.ENABLE] if self._armed else []

    def set_config(self, config: VehicleControllerConfig) -> List[Event]:
        """Swap in a new (already validated) config.

        Returns:
            ``[Event.ENABLE]`` when drive_on turns true (the re-arm: every latch
            whose cause is gone is cleared and the input history forgotten; the
            enable request starts, see :meth:`enable_events`), ``[Event.DISABLE]``
            when it turns false, else ``[]``.

        Raises:
            TypeError: ``config`` is not a :class:`VehicleControllerConfig`.
        """
        _check_config_type(config)
        events = []  # type: List[Event]
        if config.drive_on and not self._armed:
            events.append(Event.ENABLE)
            self._armed = True
            self._fault_latched = None
            self._dbw_fault = None
            self._estop_silent = None
            if not self._estop_input:
                self._estop_latched = False
            self._clear_input()
            self._dbw_enabled = None  # wait for a fresh report of this enable
            self._enable_state = EnableState.PENDING
            self._enable_started = None
            self._enable_sent_at = None
        elif not config.drive_on and self._armed:
            events.append(Event.DISABLE)
            self._armed = False
            self._fault_latched = None
            self._enable_state = EnableState.IDLE
        if not config.estop_latch and not self._estop_input:
            self._estop_latched = False
        if config.estop_timeout <= 0.0:
            self._estop_heard_at = None  # the operator switched the liveness check off
            self._estop_silent = None
        self._config = config
        return events

    def enable_events(self, now: float, connected: bool = True) -> List[Event]:
        """The enables to publish now while an enable request is pending (call it from the timer).

        Args:
            now: the current time (s).
            connected: whether ``vehicle/enable`` has a subscriber (a message sent to nobody is lost).

        Returns:
            ``[Event.ENABLE]`` at the first call after drive_on (when connected) and every
            ``ENABLE_RETRY`` s after, until the DBW reports enabled or ``ENABLE_WAIT`` s have
            passed (:attr:`enable_state` becomes CONFIRMED or GAVE_UP); else ``[]``.
        """
        if self._enable_state is not EnableState.PENDING or not _is_finite(now):
            return []
        now = float(now)
        if self._dbw_enabled:
            self._enable_state = EnableState.CONFIRMED
            return []
        if self._enable_started is None or now < self._enable_started:
            self._enable_started = now
        if now - self._enable_started > ENABLE_WAIT:
            self._enable_state = EnableState.GAVE_UP
            return []
        if connected and (self._enable_sent_at is None or not 0.0 <= now - self._enable_sent_at < ENABLE_RETRY):
            self._enable_sent_at = now
            return [Event.ENABLE]
        return []

    def on_dbw_enabled(self, enabled: bool, now: float) -> Command:
        """``vehicle/dbw_enabled``: returns the command to send at once.

        true confirms the enable; false after a confirmation since the last drive_on is
        DBW_DISENGAGED (driver override or DBW timeout) until re-arm.
        """
        try:
            enabled = bool(enabled)
            self._dbw_enabled = enabled
            if enabled and self._armed and self._enable_state in (EnableState.PENDING, EnableState.GAVE_UP):
                self._enable_state = EnableState.CONFIRMED
            elif not enabled and self._armed and self._enable_state is EnableState.CONFIRMED:
                if self._dbw_fault is None:
                    self._dbw_fault = (SafetyReason.DBW_DISENGAGED,
                                       "the DBW reported disabled (driver override or command timeout); "
                                       "switch drive_on off and on again to re-arm")
            return self._emit_checked(now)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    def on_steering_report(self, override: bool, faults: Sequence[str], now: float) -> Command:
        """``vehicle/steering_report``: returns the command to send at once.

        Args:
            override: ``SteeringReport.override`` (the driver turned the wheel).
            faults: the names of the ``fault_*`` flags that are set (see ``STEERING_REPORT_FAULTS``).
            now: the current time (s).

        While armed, an override is DRIVER_OVERRIDE and any fault DBW_FAULT, until re-arm.
        """
        try:
            faults = tuple(str(f) for f in faults)
            if self._armed and self._dbw_fault is None:
                if override:
                    self._dbw_fault = (SafetyReason.DRIVER_OVERRIDE,
                                       "SteeringReport.override: the driver took over; switch drive_on off and on "
                                       "again to re-arm")
                elif faults:
                    self._dbw_fault = (SafetyReason.DBW_FAULT,
                                       "SteeringReport %s; switch drive_on off and on again to re-arm"
                                       % ", ".join(faults))
            return self._emit_checked(now)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    # ------------------------------------------------------------------ inputs

    def set_estop(self, active: bool, now: float) -> Command:
        """Set the e-stop input (each message also proves the e-stop publisher alive); returns the command.

        With ``estop_latch`` the stop stays after ``active`` turns false, until
        drive_on is switched off and on again.  An e-stop commands speed 0 with the
        pedals still enabled (the ULC brakes to a halt and holds); it does not
        disable the DBW, which would release the brakes.
        """
        try:
            self._estop_input = bool(active)
            if self._estop_input and self._config.estop_latch:
                self._estop_latched = True
            if not self._estop_input and not self._config.estop_latch:
                self._estop_latched = False
            if _is_finite(now) and self._config.estop_timeout > 0.0:
                self._estop_heard_at = float(now)
            return self._emit_checked(now)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    def on_lane_center(self, estimate: Any, stamp: float, now: float, stale: bool = False,
                       midx: Optional[float] = None, line_count: Optional[int] = None,
                       model: Any = None) -> Command:
        """A new lane-centre estimate: returns the command to send at once.

        Args:
            estimate: a :class:`~lane_following.lane.LaneEstimate` (or anything with
                ``status``, ``cx``, ``cy``, ``width``, ``height``, optionally
                ``confidence`` and ``lines``; a ``stale`` attribute, when present and
                true, marks it stale).
            stamp: its capture time (s), e.g. ``LaneCenter.header.stamp``.
            now: the current time (s).
            stale: the detector flagged the estimate stale (``LaneCenter.stale``).
            midx: the message's image centre x (px), checked against ``width / 2``.
            line_count: the message's ``line_count``, checked against the lines and the status.
            model: the frame's :class:`~lane_following.lane_model.LaneModel` (``lane/model``, same stamp);
                the geometric ``steering_law`` steers on it, and a frame without a valid one is blind.

        Returns:
            the command; never raises (an exception gives INTERNAL_ERROR, speed 0).
        """
        try:
            if not _is_finite(now):
                return self._safe_command(now, SafetyReason.INVALID_INPUT, "now=%r is not finite" % (now,))
            now = float(now)
            try:
                _require(_is_finite(stamp), InputFault.NOT_FINITE, "stamp=%r is not finite" % (stamp,))
                ahead = float(stamp) - now
                _require(ahead <= self._config.stale_timeout, InputFault.STAMP_FUTURE,
                         "lane centre stamped %.3f s in the future (more than stale_timeout %.3f s): clocks "
                         "disagree; the estimate is ignored" % (ahead, self._config.stale_timeout))
                status, target, good = self._parse(estimate, midx, line_count, model)
            except _Rejected as exc:
                self._have_input = True
                self._input_error = (exc.fault, "%s: %s" % (exc.fault.value, exc))
                self._last_receive = now
                return self._emit(now)
            stamp = float(stamp)
            if self._last_stamp is not None and stamp < self._last_stamp:
                # An async detector may finish an older frame after a newer one: never steer backwards in time.
                self.dropped_out_of_order += 1
                return self._emit(now)
            self._have_input = True
            self._input_error = None
            self._last_stamp = stamp
            self._last_receive = now
            self._input_stale_flag = bool(stale) or bool(getattr(estimate, "stale", False))
            if not self._input_stale_flag:
                self._record_frame(stamp, good)
                if good:  # a blind frame (no centre, or a low confidence) holds the target
                    assert target is not None
                    self._target = target
                    self._target_xy = self._parsed_xy
            return self._emit(now)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    @property
    def margin_cap(self) -> float:
        """The largest margin (s) a node waking at :meth:`next_send_due` uses: 0.4 ``heartbeat_period``.

        A re-send every ``0.6 heartbeat_period`` is still fewer commands than the fixed grid of
        :attr:`timer_period` sends between estimates (at a 20 ms heartbeat and a 30 Hz camera 2 re-sends a
        frame, against the grid's 2.3 on average), and its slack for a late wake-up is the margin itself at
        every command, where the grid's is anything from 0 to ``timer_period`` depending on where an
        estimate fell between two ticks.
        """
        return MARGIN_CAP_FRACTION * self._config.heartbeat_period

    @property
    def send_margin(self) -> float:
        """Margin (s) kept before the heartbeat deadline by a node that wakes at :meth:`next_send_due`:
        ``heartbeat_margin``, at most :attr:`margin_cap`."""
        return min(self._config.heartbeat_margin, self.margin_cap)

    def margin_for(self, late_s: float) -> float:
        """The margin (s) for a node whose wake-ups were lately up to ``late_s`` s late: :attr:`send_margin`,
        widened to ``LATE_FACTOR * late_s`` on a loaded machine, at most :attr:`margin_cap` (a value that is
        not a finite number counts as the worst: the cap)."""
        late = float(late_s) if _is_finite(late_s) else float("inf")
        return min(self.margin_cap, max(self.send_margin, LATE_FACTOR * late))

    def next_send_due(self, margin: Optional[float] = None) -> Optional[float]:
        """When (on the ``now`` clock) the next heartbeat command is due: ``heartbeat_period - margin`` after
        the last command (``margin`` defaults to :attr:`send_margin`); ``None`` before the first command.

        A node that sleeps until then and calls :meth:`on_timer` with the same ``margin`` sends a heartbeat
        only where the gap would otherwise grow past ``heartbeat_period - margin``: about one command per
        ``heartbeat_period - margin`` without estimates, instead of one per :attr:`timer_period` tick; the
        margin absorbs the wake-up's lateness.
        """
        if self._last_sent is None:
            return None
        return self._last_sent + self._config.heartbeat_period - (self.send_margin if margin is None else margin)

    def on_timer(self, now: float, margin: Optional[float] = None) -> Optional[Command]:
        """Heartbeat: called every :attr:`timer_period` s (``margin`` None: the fixed grid), or at
        :meth:`next_send_due` (``margin`` as passed there).

        Returns:
            ``None`` while the last command is recent enough (less than ``heartbeat_period - margin`` ago;
            on the grid the margin is the grid's period, so that the next tick still keeps the gap within
            ``heartbeat_period``) and the safety state is unchanged; otherwise the command to send (the
            setpoint re-sent, moved on by the rate limit, with the safety checks re-evaluated at ``now``).
        """
        try:
            if not _is_finite(now):
                return self._safe_command(now, SafetyReason.INVALID_INPUT, "now=%r is not finite" % (now,))
            now = float(now)
            if self._last_sent is not None:
                gap = now - self._last_sent
                threshold = self._config.heartbeat_period - (self.timer_period if margin is None else margin)
                if 0.0 <= gap < threshold - _TIME_EPS and self._evaluate(now)[0] == self._last_reason:
                    return None
            return self._emit(now)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    # ------------------------------------------------------------------ internals

    def _parse(self, estimate: Any, midx: Optional[float], line_count: Optional[int],
               model: Any = None) -> Tuple[LaneStatus, Optional[float], bool]:
        """Check an estimate; return its status, its (unclamped) road-wheel target (None if none) and
        whether it is a good frame.

        Raises:
            _Rejected: a failed plausibility check (see the module docstring).
        """
        cfg = self._config
        try:
            status = LaneStatus(int(estimate.status))
        except (AttributeError, TypeError, ValueError, OverflowError):
            raise _Rejected(InputFault.STATUS,
                            "unknown lane status %r" % (getattr(estimate, "status", None),)) from None
        width = getattr(estimate, "width", None)
        height = getattr(estimate, "height", None)
        _require(_is_finite(width) and _is_finite(height), InputFault.NOT_FINITE,
                 "image size width=%r height=%r px is not a number" % (width, height))
        w, h = float(width), float(height)
        _require(MIN_IMAGE_PX <= w <= MAX_IMAGE_PX and MIN_IMAGE_PX <= h <= MAX_IMAGE_PX
                 and w == int(w) and h == int(h), InputFault.IMAGE_SIZE,
                 "image size %rx%r px is not a detector input (each side %d..%d px)"
                 % (width, height, MIN_IMAGE_PX, MAX_IMAGE_PX))
        size = (int(w), int(h))
        _require(self._image_size is None or size == self._image_size, InputFault.IMAGE_SIZE_CHANGED,
                 "image size %dx%d px differs from %dx%d px of the first estimate since drive_on (re-arm to "
                 "accept the new size)" % (size + (self._image_size or (0, 0))))
        if midx is not None:
            _require(_is_finite(midx), InputFault.NOT_FINITE, "midx=%r is not finite" % (midx,))
            _require(abs(float(midx) - w / 2.0) <= MIDX_TOLERANCE_PX, InputFault.MIDX,
                     "midx=%r px is not width / 2 = %r px" % (midx, w / 2.0))
        confidence = getattr(estimate, "confidence", 0.0)
        _require(_is_finite(confidence), InputFault.NOT_FINITE, "confidence=%r is not finite" % (confidence,))
        _require(0.0 <= float(confidence) <= 1.0, InputFault.CONFIDENCE,
                 "confidence=%r is outside [0, 1]" % (confidence,))
        processing_ms = getattr(estimate, "processing_ms", 0.0)
        _require(_is_finite(processing_ms), InputFault.NOT_FINITE,
                 "processing_ms=%r is not finite" % (processing_ms,))
        n_lines = self._check_lines(getattr(estimate, "lines", ()) or ())
        if line_count is not None:
            _require(_is_finite(line_count) and int(line_count) == n_lines, InputFault.LINE_COUNT,
                     "line_count=%r but %d line segments were sent" % (line_count, n_lines))
        _require(n_lines <= MAX_LINES, InputFault.LINE_COUNT, "%d line segments (at most %d)" % (n_lines, MAX_LINES))
        consistent = {LaneStatus.NO_LINES: n_lines == 0, LaneStatus.ONE_LINE: n_lines <= 1,
                      LaneStatus.TWO_LINES: n_lines != 1, LaneStatus.HELD: True}[status]
        _require(consistent, InputFault.LINE_COUNT, "%d line segments contradict status %s" % (n_lines, status.name))
        if status == LaneStatus.NO_LINES:
            self._image_size = size
            return status, None, False
        cx, cy = getattr(estimate, "cx", None), getattr(estimate, "cy", None)
        _require(_is_finite(cx) and _is_finite(cy), InputFault.NOT_FINITE,
                 "%s estimate with non-finite centre cx=%r cy=%r" % (status.name, cx, cy))
        cx, cy = float(cx), float(cy)
        _require(0.0 <= cy <= h, InputFault.CY_RANGE, "cy=%r px is outside the image rows [0, %r]" % (cy, h))
        centre = w / 2.0
        offset = abs(cx - centre) / centre
        _require(offset <= cfg.max_lane_offset, InputFault.CX_RANGE,
                 "cx=%r px is %.3g half-widths from the image centre (max_lane_offset %.2f)"
                 % (cx, offset, cfg.max_lane_offset))
        try:
            angle = lane_offset_angle(cx, cy, centre, h, cfg.sensitivity)
        except ControlInputError as exc:  # the checks above make this unreachable; keep a named reason anyway
            raise _Rejected(InputFault.NOT_FINITE, str(exc)) from None
        self._image_size = size
        self._parsed_xy = ((cx - centre) / centre, (h - cy) / h)
        if cfg.steering_law != "paper":
            geometric = self._geometric_target(model)
            if geometric is None:
                return status, None, False  # no metric lane for this frame: blind
            angle = geometric
        return status, angle, float(confidence) >= cfg.min_confidence

    def _geometric_target(self, model: Any) -> Optional[float]:
        """The road-wheel target (rad) of the geometric ``steering_law`` on ``model``; None without a valid one."""
        cfg = self._config
        if model is None or not getattr(model, "valid", False):
            return None
        try:
            return geometric_road_wheel_angle(model, cfg.steering_law, min(cfg.speed, cfg.speed_limit),
                                              cfg.wheelbase, cfg.lookahead_time_s, cfg.lookahead_min_m,
                                              cfg.lookahead_max_m, cfg.curvature_k_offset,
                                              cfg.curvature_k_heading, cfg.lookahead_curvature_gain,
                                              cfg.lookahead_curve_min_m, cfg.stanley_gain, cfg.stanley_softening)
        except ControlInputError:
            return None

    @staticmethod
    def _check_lines(lines: Any) -> int:
        n = 0
        try:
            for segment in lines:
                _require(len(segment) == 4 and all(_is_finite(v) for v in segment), InputFault.NOT_FINITE,
                         "a lane line segment is not 4 finite numbers: %r" % (segment,))
                n += 1
        except TypeError:
            raise _Rejected(InputFault.LINE_COUNT, "lines is not a list of segments: %r" % (lines,)) from None
        return n

    def _record_frame(self, stamp: float, good: bool) -> None:
        """Add a frame to the good-frame window and update the blind period."""
        cfg = self._config
        self._window.append((stamp, good))
        while self._window and self._window[0][0] < stamp - cfg.good_window_s:
            self._window.popleft()
        if not good:
            if self._blind_since is None:
                self._blind_since = stamp
            return
        if self._blind_since is not None:
            since = [g for t, g in self._window if t >= self._blind_since]
            if since and sum(1 for g in since if g) >= cfg.min_good_share * len(since) - 1e-9:
                self._blind_since = None

    def _input_state(self, now: float) -> Tuple[SafetyReason, str, Optional[InputFault]]:
        """The reason the input alone gives (no drive_on / e-stop / latch)."""
        cfg = self._config
        if not self._have_input:
            return SafetyReason.NO_INPUT_YET, "no lane centre received yet", None
        if self._input_error is not None:
            fault, detail = self._input_error
            return SafetyReason.INVALID_INPUT, detail, fault
        if self._input_stale_flag:
            return SafetyReason.STALE, "the detector marked its estimate stale", None
        assert self._last_stamp is not None and self._last_receive is not None
        capture_age = now - self._last_stamp
        receive_age = now - self._last_receive
        if capture_age > cfg.stale_timeout:
            return SafetyReason.STALE, ("lane centre captured %.3f s ago (stale_timeout %.3f s)"
                                        % (capture_age, cfg.stale_timeout)), None
        if receive_age > cfg.stale_timeout:
            return SafetyReason.STALE, ("no lane centre received for %.3f s (stale_timeout %.3f s)"
                                        % (receive_age, cfg.stale_timeout)), None
        if -capture_age > cfg.stale_timeout or -receive_age > cfg.stale_timeout:
            return SafetyReason.INVALID_INPUT, ("lane centre stamp %.3f s in the future: clocks disagree or time "
                                                "jumped back (reset the controller)"
                                                % max(-capture_age, -receive_age)), InputFault.STAMP_FUTURE
        if self._blind_since is not None:
            blind = now - self._blind_since
            if blind >= cfg.no_lines_timeout:
                share = self.good_share()
                return SafetyReason.NO_LINES_TIMEOUT, (
                    "no usable lane lines for %.3f s (no_lines_timeout %.3f s; good frames %.0f %% of the last "
                    "%.2f s, min_good_share %.0f %%)" % (blind, cfg.no_lines_timeout, 100.0 * (share or 0.0),
                                                        cfg.good_window_s, 100.0 * cfg.min_good_share)), None
        return SafetyReason.OK, "", None

    def _estop_silence(self, now: float) -> Optional[str]:
        """Why the e-stop liveness fails at ``now`` (None: alive or not checked)."""
        cfg = self._config
        if cfg.estop_timeout <= 0.0:
            return None
        if self._estop_heard_at is None:
            return "no e-stop message heard yet (estop_required)" if cfg.estop_required else None
        silence = now - self._estop_heard_at
        # A clock that jumped back by more than the timeout cannot prove the publisher alive either.
        if abs(silence) > cfg.estop_timeout:
            return ("no e-stop message for %.3f s (estop_timeout %.3f s); switch drive_on off and on again once it "
                    "is back" % (silence, cfg.estop_timeout))
        return None

    def _evaluate(self, now: float) -> Tuple[SafetyReason, str, Optional[InputFault]]:
        if self._estop_input:
            return SafetyReason.ESTOP, "e-stop active", None
        if self._estop_latched:
            return SafetyReason.ESTOP, "e-stop latched: switch drive_on off and on again to re-arm", None
        if self._armed:
            if self._estop_silent is not None:
                return SafetyReason.ESTOP_SILENT, "latched: " + self._estop_silent, None
            silent = self._estop_silence(now)
            if silent is not None:
                return SafetyReason.ESTOP_SILENT, silent, None
        if not self._armed:
            reason, detail, fault = self._input_state(now)
            if reason is SafetyReason.OK:
                return SafetyReason.DRIVE_OFF, "drive_on is false", None
            return SafetyReason.DRIVE_OFF, "drive_on is false (input: %s: %s)" % (reason.value, detail), fault
        if self._dbw_fault is not None:
            reason, detail = self._dbw_fault
            return reason, detail, None
        if self._fault_latched is not None:
            reason, detail, fault = self._fault_latched
            return reason, "latched (fault_latch): %s; switch drive_on off and on again" % detail, fault
        return self._input_state(now)

    def _emit_checked(self, now: Any) -> Command:
        if not _is_finite(now):
            return self._safe_command(now, SafetyReason.INVALID_INPUT, "now=%r is not finite" % (now,))
        return self._emit(float(now))

    def _emit(self, now: float) -> Command:
        cfg = self._config
        reason, detail, fault = self._evaluate(now)
        if self._armed:
            if reason in FAULTS and cfg.fault_latch and self._fault_latched is None:
                self._fault_latched = (reason, detail, fault)
            if reason is SafetyReason.ESTOP_SILENT and self._estop_silent is None and self._estop_heard_at is not None:
                self._estop_silent = detail  # lost after it was heard (never heard, with estop_required: no latch)
        dt = 0.0 if self._last_sent is None else max(0.0, now - self._last_sent)
        limit = cfg.max_road_wheel_angle_rad
        if reason in (SafetyReason.OK, SafetyReason.DRIVE_OFF):
            target = clamp_road_wheel_angle(self._target, limit)
            angle = rate_limit(self._angle, target, cfg.road_wheel_rate_radps, dt)
        else:
            angle = self._angle  # fail-safe: hold the steering
        # A limit lowered while holding applies at once.
        angle = clamp_road_wheel_angle(angle, limit)
        ok = reason is SafetyReason.OK
        speed = min(cfg.speed, cfg.speed_limit) if ok else 0.0
        command = Command(
            now=now,
            seq=self._seq + 1,
            mode=cfg.mode,
            speed_mps=speed,
            road_wheel_angle_rad=angle,
            steering_wheel_angle_rad=road_to_steering_wheel_angle(angle, cfg.steering_ratio),
            steering_wheel_velocity_radps=cfg.steering_wheel_velocity_radps,
            yaw_rate_radps=self._yaw_rate(speed, angle),
            linear_accel_mps2=cfg.accel_limit,
            linear_decel_mps2=cfg.decel_limit if ok else cfg.stop_decel,
            enable=self._armed and reason not in DBW_REASONS,
            reason=reason,
            new_reason=reason != self._last_reason,
            detail=detail,
            jerk_limit_mps3=0.0 if ok else cfg.stop_jerk,
            input_fault=fault if reason in (SafetyReason.INVALID_INPUT, SafetyReason.DRIVE_OFF) else None,
        )
        self._commit(command)
        return command

    def _yaw_rate(self, speed: float, angle: float) -> float:
        """Twist ``angular.z`` (rad/s): the bicycle model of ``angle``, or the REU law of the last good centre."""
        cfg = self._config
        if cfg.twist_law == "reu":
            return reu_twist_yaw_rate(*self._target_xy, cfg.twist_multiplier) if speed > 0.0 else 0.0
        return bicycle_yaw_rate(speed, angle, cfg.wheelbase, cfg.yaw_rate_gain)

    def _commit(self, command: Command) -> None:
        self._seq = command.seq
        self._angle = command.road_wheel_angle_rad
        if _is_finite(command.now):
            self._last_sent = float(command.now)
        self._last_reason = command.reason
        self._last_command = command

    def _safe_command(self, now: Any, reason: SafetyReason, detail: str) -> Command:
        """Speed 0, steering held: built from plain arithmetic so that it cannot fail itself."""
        cfg = self._config
        angle = self._angle if _is_finite(self._angle) else 0.0
        ratio = cfg.steering_ratio
        swa = min(max(angle * ratio, -10.5), 10.5)  # SteeringCmd.ANGLE_MAX, literal so nothing can raise
        try:
            t = float(now)
        except (TypeError, ValueError):
            t = float("nan")
        command = Command(now=t, seq=self._seq + 1, mode=cfg.mode, speed_mps=0.0, road_wheel_angle_rad=angle,
                          steering_wheel_angle_rad=swa,
                          steering_wheel_velocity_radps=min(math.radians(cfg.steering_wheel_velocity_deg), 17.5),
                          yaw_rate_radps=0.0, linear_accel_mps2=cfg.accel_limit, linear_decel_mps2=cfg.stop_decel,
                          enable=self._armed and self._dbw_fault is None, reason=reason,
                          new_reason=reason != self._last_reason, detail=detail, jerk_limit_mps3=cfg.stop_jerk)
        self._commit(command)
        return command

    def _internal_error(self, now: Any, exc: BaseException) -> Command:
        detail = "%s: %s" % (type(exc).__name__, exc)
        if self._config.fault_latch and self._armed and self._fault_latched is None:
            self._fault_latched = (SafetyReason.INTERNAL_ERROR, detail, None)
        return self._safe_command(now, SafetyReason.INTERNAL_ERROR, detail)


def _check_config_type(config: Any) -> None:
    if not isinstance(config, VehicleControllerConfig):
        raise TypeError("expected VehicleControllerConfig, got %s" % type(config).__name__)
