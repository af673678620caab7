"""The Vehicle Controller core (paper section VII): lane centre -> steering and speed setpoints, fail-safe.

ROS-free; ``lane_following.ros.controller_node`` adapts it: each ``LaneCenter``
becomes a :class:`~lane_following.detectors.base.LaneEstimate` and a call to
:meth:`VehicleControllerCore.on_lane_center`; a timer calls
:meth:`VehicleControllerCore.on_timer` every :attr:`VehicleControllerCore.timer_period`;
dynamic_reconfigure changes go to :meth:`VehicleControllerCore.set_config`, whose
:class:`Event` list says when to publish ``vehicle/enable`` / ``vehicle/disable``.
Each returned :class:`Command` carries the field values of ``SteeringCmd`` +
``UlcCmd`` (mode ``dbw``) or ``Twist`` (mode ``twist``).  All times are float
seconds passed in by the caller (the core has no clock), on one clock: ``stamp``
is the estimate's capture time (``LaneCenter.header.stamp``), ``now`` the time of
the call.

Behaviour:

* Steering law: :func:`lane_following.control.law.lane_offset_angle`, clamped to
  the road-wheel limit, rate-limited at ``steering_wheel_velocity_deg / steering_ratio``
  per second of road-wheel angle (the same limit is sent to the DBW), times the
  steering ratio for ``SteeringCmd``; in twist mode the bicycle model
  ``yaw_rate_gain * v * tan(delta) / wheelbase`` gives ``angular.z``.
  REP 103 signs: > 0 turns left; a lane centre right of the image centre steers right.
* Timing: a command goes out for every estimate; the timer re-sends when waiting
  for its next tick would leave more than ``heartbeat_period`` between commands,
  or at once when the safety state changed.  The setpoint keeps moving towards its
  target at the rate limit on re-sends, so the steering ramps at the timer rate
  rather than in camera-frame steps.
* Fail-safe (:class:`SafetyReason`, in priority order): ESTOP (latched when
  ``estop_latch``), DRIVE_OFF, a latched fault (``fault_latch``), NO_INPUT_YET,
  INVALID_INPUT (non-finite or out-of-range values, a capture stamp in the
  future by more than the stale timeout), STALE (the estimate's own ``stale``
  flag, or ``now - stamp`` or ``now - receive time`` over ``stale_timeout``),
  NO_LINES_TIMEOUT (NO_LINES since a capture time at least ``no_lines_timeout``
  ago), INTERNAL_ERROR (any exception in the core).  Anything but OK commands
  speed 0.  On faults the steering is held at the last angle sent; with
  DRIVE_OFF it keeps following the lane (the DBW is disabled then, so the
  setpoint is ready when it is enabled).  ``new_reason`` is true on the first
  command of each reason so the node logs it once.
* HELD and ONE_LINE estimates steer like TWO_LINES.  A NO_LINES estimate holds
  the steering target and speed until ``no_lines_timeout``.  An estimate whose
  capture stamp is older than the last one used is dropped (counted in
  :attr:`VehicleControllerCore.dropped_out_of_order`).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, List, Optional, Tuple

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
from lane_following.lane import LaneStatus
from lane_following.params import ConfigBase, ConfigError, cfg_field

MODES = ("dbw", "twist")

# Float noise in timer stamps must not skip a heartbeat.
_TIME_EPS = 1e-9  # s


class SafetyReason(enum.Enum):
    """Why the last command is what it is; anything but OK commands speed 0."""

    OK = "ok"
    DRIVE_OFF = "drive_off"
    NO_INPUT_YET = "no_input_yet"
    STALE = "stale"
    NO_LINES_TIMEOUT = "no_lines_timeout"
    INVALID_INPUT = "invalid_input"
    ESTOP = "estop"
    INTERNAL_ERROR = "internal_error"


# Reasons that stop the vehicle because something went wrong (latched when fault_latch is set).
FAULTS = frozenset([SafetyReason.STALE, SafetyReason.NO_LINES_TIMEOUT, SafetyReason.INVALID_INPUT,
                    SafetyReason.INTERNAL_ERROR])


class Event(enum.Enum):
    """A drive_on transition: publish ``std_msgs/Empty`` on ``vehicle/enable`` or ``vehicle/disable``."""

    ENABLE = "enable"
    DISABLE = "disable"


@dataclass(frozen=True)
class VehicleControllerConfig(ConfigBase):
    """Mirror of ``cfg/VehicleController.cfg`` (units and meaning: see the cfg descriptions).

    Raises:
        ConfigError: a value outside its cfg range, an unknown ``mode``, or ``speed > speed_limit``.
    """

    CFG = "VehicleController"

    # activation
    drive_on: bool = cfg_field(False)
    mode: str = cfg_field("dbw")
    # speed
    speed: float = cfg_field(1.0, 0.0, 11.0)  # m/s
    speed_limit: float = cfg_field(3.0, 0.0, 11.0)  # m/s
    accel_limit: float = cfg_field(0.5, 0.1, 3.0)  # m/s^2
    decel_limit: float = cfg_field(1.0, 0.1, 5.0)  # m/s^2
    stop_decel: float = cfg_field(3.0, 0.1, 5.0)  # m/s^2
    # steering
    sensitivity: float = cfg_field(1.0, 0.0, 5.0)  # unitless
    steering_ratio: float = cfg_field(16.2, 1.0, 30.0)  # unitless
    max_road_wheel_angle_deg: float = cfg_field(37.0, 0.0, 60.0)  # deg
    steering_wheel_velocity_deg: float = cfg_field(300.0, 1.0, 1000.0)  # deg/s
    # twist
    wheelbase: float = cfg_field(1.75, 0.1, 10.0)  # m
    yaw_rate_gain: float = cfg_field(1.0, 0.0, 5.0)  # unitless
    # safety
    stale_timeout: float = cfg_field(0.15, 0.01, 5.0)  # s
    no_lines_timeout: float = cfg_field(1.0, 0.0, 10.0)  # s
    heartbeat_period: float = cfg_field(0.02, 0.005, 0.1)  # s
    estop_latch: bool = cfg_field(True)
    fault_latch: bool = cfg_field(False)

    def check(self) -> None:
        if self.mode not in MODES:
            raise ConfigError("VehicleControllerConfig.mode must be one of %s, got %r" % (", ".join(MODES), self.mode))
        if self.speed > self.speed_limit:
            raise ConfigError("VehicleControllerConfig.speed=%r m/s exceeds speed_limit=%r m/s"
                              % (self.speed, self.speed_limit))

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
        enable: drive_on as announced (``SteeringCmd.enable``, ``UlcCmd.enable_pedals`` / shifting).
        reason: the safety state.
        new_reason: true on the first command with this reason (log it once).
        detail: human-readable cause of a non-OK reason.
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

    @property
    def ok(self) -> bool:
        return self.reason is SafetyReason.OK

    def steering_cmd(self) -> SteeringCmdFields:
        """``SteeringCmd`` field values (CMD_ANGLE)."""
        return steering_cmd_fields(self.steering_wheel_angle_rad, self.steering_wheel_velocity_radps,
                                   self.enable, self.seq)

    def ulc_cmd(self) -> UlcCmdFields:
        """``UlcCmd`` field values (SPEED_MODE, ``linear_velocity = speed_mps``)."""
        return ulc_cmd_fields(self.speed_mps, self.enable, self.linear_accel_mps2, self.linear_decel_mps2)

    def twist(self) -> TwistFields:
        """``Twist`` field values for ``cmd_vel``."""
        return twist_fields(self.speed_mps, self.yaw_rate_radps)


def _is_finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


class VehicleControllerCore:
    """The fail-safe lane-following controller (see the module docstring for the behaviour).

    Args:
        config: initial parameters; its ``drive_on`` arms the controller at once
            (:meth:`initial_events` then returns ``[Event.ENABLE]`` for the node to publish).

    State kept between calls: the latest estimate's stamps and status, the
    steering target and the angle last sent, the no-lines start, the e-stop and
    fault latches, the time, reason and counter of the last command.
    :meth:`reset` forgets the input and timing (use it when the clock jumps back,
    e.g. a bag restarts) but keeps drive_on and the latches.
    """

    def __init__(self, config: Optional[VehicleControllerConfig] = None) -> None:
        config = VehicleControllerConfig() if config is None else config
        _check_config_type(config)
        self._config = config
        self._armed = bool(config.drive_on)
        self._estop_input = False
        self._estop_latched = False
        self._fault_latched = None  # type: Optional[Tuple[SafetyReason, str]]
        self._seq = 0
        self.reset()

    def reset(self) -> None:
        """Forget the input, the steering state and the command timing; keep drive_on and the latches."""
        self._have_input = False
        self._last_stamp = None  # type: Optional[float]
        self._last_receive = None  # type: Optional[float]
        self._input_stale_flag = False
        self._input_error = None  # type: Optional[str]
        self._no_lines_since = None  # type: Optional[float]
        self._target = 0.0  # rad, road wheel, unclamped
        self._angle = 0.0  # rad, road wheel, last sent
        self._last_sent = None  # type: Optional[float]
        self._last_reason = None  # type: Optional[SafetyReason]
        self.dropped_out_of_order = 0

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

    # ------------------------------------------------------------------ inputs

    def initial_events(self) -> List[Event]:
        """``[Event.ENABLE]`` when the constructor's config had drive_on set, else ``[]``."""
        return [Event.ENABLE] if self._armed else []

    def set_config(self, config: VehicleControllerConfig) -> List[Event]:
        """Swap in a new (already validated) config.

        Returns:
            ``[Event.ENABLE]`` when drive_on turns true, ``[Event.DISABLE]`` when it
            turns false, else ``[]``.  Turning drive_on on again clears a fault
            latch and a latched e-stop whose input has been released.

        Raises:
            TypeError: ``config`` is not a :class:`VehicleControllerConfig`.
        """
        _check_config_type(config)
        events = []  # type: List[Event]
        if config.drive_on and not self._armed:
            events.append(Event.ENABLE)
            self._armed = True
            self._fault_latched = None
            if not self._estop_input:
                self._estop_latched = False
        elif not config.drive_on and self._armed:
            events.append(Event.DISABLE)
            self._armed = False
            self._fault_latched = None
        if not config.estop_latch and not self._estop_input:
            self._estop_latched = False
        self._config = config
        return events

    def set_estop(self, active: bool, now: float) -> Command:
        """Set the e-stop input; returns the command to send at once.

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
            if not _is_finite(now):
                return self._safe_command(now, SafetyReason.INVALID_INPUT, "now=%r is not finite" % (now,))
            return self._emit(float(now))
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    def on_lane_center(self, estimate: Any, stamp: float, now: float, stale: bool = False) -> Command:
        """A new lane-centre estimate: returns the command to send at once.

        Args:
            estimate: a :class:`~lane_following.detectors.base.LaneEstimate` (or
                anything with ``status``, ``cx``, ``cy``, ``width``, ``height``; a
                ``stale`` attribute, when present and true, marks it stale).
            stamp: its capture time (s), e.g. ``LaneCenter.header.stamp``.
            now: the current time (s).
            stale: the detector flagged the estimate stale (``LaneCenter.stale``).

        Returns:
            the command; never raises (an exception gives INTERNAL_ERROR, speed 0).
        """
        try:
            if not _is_finite(now):
                return self._safe_command(now, SafetyReason.INVALID_INPUT, "now=%r is not finite" % (now,))
            now = float(now)
            try:
                if not _is_finite(stamp):
                    raise ControlInputError("stamp=%r is not finite" % (stamp,))
                status, target = self._parse(estimate)
            except ControlInputError as exc:
                self._have_input = True
                self._input_error = str(exc)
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
                if status == LaneStatus.NO_LINES:
                    if self._no_lines_since is None:
                        self._no_lines_since = stamp
                else:
                    self._no_lines_since = None
                    assert target is not None
                    self._target = target
            return self._emit(now)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    def on_timer(self, now: float) -> Optional[Command]:
        """Heartbeat, called every :attr:`timer_period` s.

        Returns:
            ``None`` while the last command is recent enough that the next tick
            still keeps the gap within ``heartbeat_period`` and the safety state is
            unchanged; otherwise the command to send (the setpoint re-sent, moved on
            by the rate limit, with the safety checks re-evaluated at ``now``).
        """
        try:
            if not _is_finite(now):
                return self._safe_command(now, SafetyReason.INVALID_INPUT, "now=%r is not finite" % (now,))
            now = float(now)
            if self._last_sent is not None:
                gap = now - self._last_sent
                threshold = self._config.heartbeat_period - self.timer_period
                if 0.0 <= gap < threshold - _TIME_EPS and self._evaluate(now)[0] == self._last_reason:
                    return None
            return self._emit(now)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a stop command
            return self._internal_error(now, exc)

    # ------------------------------------------------------------------ internals

    def _parse(self, estimate: Any) -> Tuple[LaneStatus, Optional[float]]:
        """Validate an estimate; return its status and the (unclamped) road-wheel target, None if NO_LINES."""
        try:
            status = LaneStatus(int(estimate.status))
        except (AttributeError, TypeError, ValueError):
            raise ControlInputError("unknown lane status %r" % (getattr(estimate, "status", None),)) from None
        width = getattr(estimate, "width", None)
        height = getattr(estimate, "height", None)
        if not (_is_finite(width) and _is_finite(height)) or float(width) <= 0 or float(height) <= 0:
            raise ControlInputError("image size must be positive, got width=%r height=%r px" % (width, height))
        for name in ("confidence", "processing_ms"):
            value = getattr(estimate, name, 0.0)
            if not _is_finite(value):
                raise ControlInputError("%s=%r is not finite" % (name, value))
        for segment in getattr(estimate, "lines", ()) or ():
            if not all(_is_finite(v) for v in segment):
                raise ControlInputError("a lane line segment is not finite: %r" % (segment,))
        if status == LaneStatus.NO_LINES:
            return status, None
        if not (_is_finite(estimate.cx) and _is_finite(estimate.cy)):
            raise ControlInputError("%s estimate with non-finite centre cx=%r cy=%r"
                                    % (status.name, estimate.cx, estimate.cy))
        midx = float(width) / 2.0
        angle = lane_offset_angle(float(estimate.cx), float(estimate.cy), midx, float(height),
                                  self._config.sensitivity)
        return status, angle

    def _input_state(self, now: float) -> Tuple[SafetyReason, str]:
        """The reason the input alone gives (no drive_on / e-stop / latch)."""
        cfg = self._config
        if not self._have_input:
            return SafetyReason.NO_INPUT_YET, "no lane centre received yet"
        if self._input_error is not None:
            return SafetyReason.INVALID_INPUT, self._input_error
        if self._input_stale_flag:
            return SafetyReason.STALE, "the detector marked its estimate stale"
        assert self._last_stamp is not None and self._last_receive is not None
        capture_age = now - self._last_stamp
        receive_age = now - self._last_receive
        if capture_age > cfg.stale_timeout:
            return SafetyReason.STALE, ("lane centre captured %.3f s ago (stale_timeout %.3f s)"
                                        % (capture_age, cfg.stale_timeout))
        if receive_age > cfg.stale_timeout:
            return SafetyReason.STALE, ("no lane centre received for %.3f s (stale_timeout %.3f s)"
                                        % (receive_age, cfg.stale_timeout))
        if -capture_age > cfg.stale_timeout or -receive_age > cfg.stale_timeout:
            return SafetyReason.INVALID_INPUT, ("lane centre stamp %.3f s in the future: clocks disagree or time "
                                                "jumped back (reset the controller)" % max(-capture_age, -receive_age))
        if self._no_lines_since is not None:
            blind = now - self._no_lines_since
            if blind >= cfg.no_lines_timeout:
                return SafetyReason.NO_LINES_TIMEOUT, ("no lane lines for %.3f s (no_lines_timeout %.3f s)"
                                                       % (blind, cfg.no_lines_timeout))
        return SafetyReason.OK, ""

    def _evaluate(self, now: float) -> Tuple[SafetyReason, str]:
        if self._estop_input:
            return SafetyReason.ESTOP, "e-stop active"
        if self._estop_latched:
            return SafetyReason.ESTOP, "e-stop latched: switch drive_on off and on again to re-arm"
        if not self._armed:
            reason, detail = self._input_state(now)
            if reason is SafetyReason.OK:
                return SafetyReason.DRIVE_OFF, "drive_on is false"
            return SafetyReason.DRIVE_OFF, "drive_on is false (input: %s: %s)" % (reason.value, detail)
        if self._fault_latched is not None:
            reason, detail = self._fault_latched
            return reason, "latched (fault_latch): %s; switch drive_on off and on again" % detail
        return self._input_state(now)

    def _emit(self, now: float) -> Command:
        cfg = self._config
        reason, detail = self._evaluate(now)
        if reason in FAULTS and cfg.fault_latch and self._armed and self._fault_latched is None:
            self._fault_latched = (reason, detail)
        dt = 0.0 if self._last_sent is None else max(0.0, now - self._last_sent)
        limit = cfg.max_road_wheel_angle_rad
        if reason in (SafetyReason.OK, SafetyReason.DRIVE_OFF):
            target = clamp_road_wheel_angle(self._target, limit)
            angle = rate_limit(self._angle, target, cfg.road_wheel_rate_radps, dt)
        else:
            angle = self._angle  # fail-safe: hold the steering
        # A limit lowered while holding applies at once.
        angle = clamp_road_wheel_angle(angle, limit)
        speed = min(cfg.speed, cfg.speed_limit) if reason is SafetyReason.OK else 0.0
        command = Command(
            now=now,
            seq=self._seq + 1,
            mode=cfg.mode,
            speed_mps=speed,
            road_wheel_angle_rad=angle,
            steering_wheel_angle_rad=road_to_steering_wheel_angle(angle, cfg.steering_ratio),
            steering_wheel_velocity_radps=cfg.steering_wheel_velocity_radps,
            yaw_rate_radps=bicycle_yaw_rate(speed, angle, cfg.wheelbase, cfg.yaw_rate_gain),
            linear_accel_mps2=cfg.accel_limit,
            linear_decel_mps2=cfg.decel_limit if reason is SafetyReason.OK else cfg.stop_decel,
            enable=self._armed,
            reason=reason,
            new_reason=reason != self._last_reason,
            detail=detail,
        )
        self._commit(command)
        return command

    def _commit(self, command: Command) -> None:
        self._seq = command.seq
        self._angle = command.road_wheel_angle_rad
        if _is_finite(command.now):
            self._last_sent = float(command.now)
        self._last_reason = command.reason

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
                          enable=self._armed, reason=reason, new_reason=reason != self._last_reason, detail=detail)
        self._commit(command)
        return command

    def _internal_error(self, now: Any, exc: BaseException) -> Command:
        if self._config.fault_latch and self._armed and self._fault_latched is None:
            self._fault_latched = (SafetyReason.INTERNAL_ERROR, "%s: %s" % (type(exc).__name__, exc))
        return self._safe_command(now, SafetyReason.INTERNAL_ERROR, "%s: %s" % (type(exc).__name__, exc))


def _check_config_type(config: Any) -> None:
    if not isinstance(config, VehicleControllerConfig):
        raise TypeError("expected VehicleControllerConfig, got %s" % type(config).__name__)
