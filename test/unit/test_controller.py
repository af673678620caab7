"""The Vehicle Controller core (paper section VII): fail-safe state machine, timing, limits.

openpilot test_pid.py style: a fixture, one behaviour per test.  Times are
synthetic float seconds; the camera runs at 30 Hz unless a test says otherwise.
"""
from __future__ import annotations

import dataclasses
import math
import random
from types import SimpleNamespace
from typing import Callable, List, Optional

import pytest

from controller_drive import drive_frames
from lane_following.control.controller import (
    Command,
    Event,
    SafetyReason,
    VehicleControllerConfig,
    VehicleControllerCore,
)
from lane_following.control.law import STEERING_CMD_ANGLE, ULC_SPEED_MODE, lane_offset_angle
from lane_following.detectors.base import LaneEstimate, LaneStatus
from lane_following.params import ConfigError

W, H = 640, 480
FPS = 30.0


def lane(cx: float = 320.0, cy: float = 300.0, status: LaneStatus = LaneStatus.TWO_LINES,
         confidence: float = 1.0) -> LaneEstimate:
    return LaneEstimate(status, cx, cy, W, H, confidence=confidence)


NO_LINES = LaneEstimate.none(W, H)


def drive(core: VehicleControllerCore, estimate: Callable[[float], Optional[LaneEstimate]], start: float,
          duration: float, fps: float = FPS) -> List[Command]:
    """Feed camera estimates (captured and received at the same instant) and timer ticks in time order.

    ``estimate(t)`` returns the estimate captured at ``t``, or None for a dropped frame.
    """
    return drive_frames(core, lambda i, t: estimate(t), start, int(duration * fps) + 1, duration, fps)


@pytest.fixture
def config() -> VehicleControllerConfig:
    return VehicleControllerConfig(drive_on=True, speed=2.0, stale_timeout=0.3)  # the timing tests assume 0.3 s


@pytest.fixture
def core(config: VehicleControllerConfig) -> VehicleControllerCore:
    return VehicleControllerCore(config)


# ------------------------------------------------------------------ nominal driving

def test_estimate_sends_a_command_at_once(core) -> None:
    c = core.on_lane_center(lane(), 0.0, 0.0)
    assert c.reason is SafetyReason.OK
    assert c.speed_mps == 2.0
    assert c.enable is True


def test_no_input_yet_commands_speed_zero(core) -> None:
    c = core.on_timer(0.0)
    assert c is not None and c.reason is SafetyReason.NO_INPUT_YET
    assert c.speed_mps == 0.0


def test_centre_right_steers_right(core) -> None:
    cmds = drive(core, lambda t: lane(cx=420.0), 0.0, 1.0)
    assert cmds[-1].road_wheel_angle_rad < 0.0
    assert cmds[-1].steering_wheel_angle_rad < 0.0
    assert cmds[-1].yaw_rate_radps < 0.0


def test_centre_left_steers_left(core) -> None:
    cmds = drive(core, lambda t: lane(cx=220.0), 0.0, 1.0)
    assert cmds[-1].road_wheel_angle_rad > 0.0


def test_settles_on_the_law_times_the_ratio(core, config) -> None:
    cmds = drive(core, lambda t: lane(cx=400.0, cy=300.0), 0.0, 3.0)  # 0.59 rad at 0.32 rad/s: ~1.8 s
    expected = lane_offset_angle(400.0, 300.0, W / 2.0, H, config.sensitivity)
    assert cmds[-1].road_wheel_angle_rad == pytest.approx(expected)
    assert cmds[-1].steering_wheel_angle_rad == pytest.approx(expected * config.steering_ratio)


def test_road_wheel_angle_clamped(core) -> None:
    cmds = drive(core, lambda t: lane(cx=639.0, cy=479.0), 0.0, 3.0)
    assert cmds[-1].road_wheel_angle_rad == pytest.approx(-math.radians(37.0))


def test_steering_rate_limited_per_command(core, config) -> None:
    cmds = drive(core, lambda t: lane(cx=639.0, cy=479.0), 0.0, 0.5)
    rate = math.radians(config.steering_wheel_velocity_deg)  # steering wheel rad/s
    for a, b in zip(cmds, cmds[1:]):
        step = abs(b.steering_wheel_angle_rad - a.steering_wheel_angle_rad)
        assert step <= rate * (b.now - a.now) + 1e-9
    assert cmds[5].road_wheel_angle_rad > -math.radians(37.0)  # not yet at the limit: the ramp is real


def test_speed_zero_with_speed_parameter_zero() -> None:
    core = VehicleControllerCore(VehicleControllerConfig(drive_on=True, speed=0.0))
    assert core.on_lane_center(lane(), 0.0, 0.0).speed_mps == 0.0


def test_dbw_fields(core, config) -> None:
    c = core.on_lane_center(lane(cx=400.0), 0.0, 0.0)
    s, u = c.steering_cmd(), c.ulc_cmd()
    assert s.cmd_type == STEERING_CMD_ANGLE and s.enable is True
    assert s.steering_wheel_angle_velocity == pytest.approx(math.radians(300.0))
    assert s.count == c.seq % 256
    assert u.pedals_mode == ULC_SPEED_MODE and u.linear_velocity == 2.0
    assert u.enable_pedals and u.enable_shifting and u.shift_from_park
    assert (u.linear_accel, u.linear_decel) == (config.accel_limit, config.decel_limit)


def test_twist_mode_bicycle_yaw_rate(config) -> None:
    core = VehicleControllerCore(config.replace(mode="twist"))
    cmds = drive(core, lambda t: lane(cx=420.0), 0.0, 1.0)
    c = cmds[-1]
    assert c.mode == "twist"
    assert c.twist().linear_x == 2.0
    assert c.twist().angular_z == pytest.approx(2.0 * math.tan(c.road_wheel_angle_rad) / config.wheelbase)
    assert c.twist().angular_z < 0.0


@pytest.mark.parametrize("status", [LaneStatus.ONE_LINE, LaneStatus.HELD])
def test_one_line_and_held_are_usable(core, status) -> None:
    cmds = drive(core, lambda t: lane(cx=420.0, status=status), 0.0, 0.5)
    assert cmds[-1].reason is SafetyReason.OK and cmds[-1].speed_mps == 2.0
    assert cmds[-1].road_wheel_angle_rad < 0.0


# ------------------------------------------------------------------ drive_on and events

def test_drive_off_commands_speed_zero_and_disable(config) -> None:
    core = VehicleControllerCore(config.replace(drive_on=False))
    c = core.on_lane_center(lane(), 0.0, 0.0)
    assert c.reason is SafetyReason.DRIVE_OFF
    assert c.speed_mps == 0.0 and c.enable is False
    assert c.ulc_cmd().enable_pedals is False and c.steering_cmd().enable is False


def test_drive_off_keeps_following_the_lane(config) -> None:
    core = VehicleControllerCore(config.replace(drive_on=False))
    cmds = drive(core, lambda t: lane(cx=420.0), 0.0, 1.0)
    assert cmds[-1].road_wheel_angle_rad < 0.0 and cmds[-1].speed_mps == 0.0


def test_drive_on_transitions_give_events(config) -> None:
    core = VehicleControllerCore(config.replace(drive_on=False))
    assert core.initial_events() == []
    assert core.set_config(config.replace(drive_on=True)) == [Event.ENABLE]
    assert core.set_config(config.replace(drive_on=True, speed=1.5)) == []
    assert core.set_config(config.replace(drive_on=False)) == [Event.DISABLE]
    assert core.set_config(config.replace(drive_on=False)) == []


def test_initial_events_when_built_armed(core) -> None:
    assert core.initial_events() == [Event.ENABLE]


def test_drive_off_mid_run_stops(core, config) -> None:
    drive(core, lambda t: lane(), 0.0, 0.2)
    core.set_config(config.replace(drive_on=False))
    c = core.on_timer(0.2 + 0.001)  # reason changed: sent at once, not a heartbeat later
    assert c is not None and c.reason is SafetyReason.DRIVE_OFF and c.speed_mps == 0.0


def test_set_config_rejects_other_types(core) -> None:
    with pytest.raises(TypeError):
        core.set_config({"drive_on": True})  # type: ignore[arg-type]


# ------------------------------------------------------------------ stale input

def test_stale_capture_stamp_stops_and_holds_steering(core) -> None:
    cmds = drive(core, lambda t: lane(cx=420.0), 0.0, 1.0)
    held = cmds[-1].road_wheel_angle_rad
    c = core.on_lane_center(lane(cx=220.0), 1.01, 1.01 + 0.5)  # captured 0.5 s ago > 0.3 s
    assert c.reason is SafetyReason.STALE and c.speed_mps == 0.0
    assert "captured" in c.detail
    assert c.road_wheel_angle_rad == held


def test_silence_goes_stale_on_the_timer(core) -> None:
    core.on_lane_center(lane(), 0.0, 0.0)
    c = None
    t = 0.0
    while t < 0.5 and (c is None or c.reason is SafetyReason.OK):
        t += core.timer_period
        c = core.on_timer(t)
    assert c is not None and c.reason is SafetyReason.STALE
    assert 0.3 < t <= 0.3 + core.timer_period + 1e-9


def test_late_delivery_is_stale_by_receive_time(core) -> None:
    # Stamp in the future relative to the receiver (another clock): only the receive age can catch silence.
    core.on_lane_center(lane(), 10.2, 10.0)
    c = core.on_timer(10.35)
    assert c is not None and c.reason is SafetyReason.STALE
    assert "received" in c.detail


def test_detector_stale_flag_argument(core) -> None:
    c = core.on_lane_center(lane(), 0.0, 0.0, stale=True)
    assert c.reason is SafetyReason.STALE and c.speed_mps == 0.0


def test_detector_stale_attribute(core) -> None:
    e = SimpleNamespace(**dataclasses.asdict(lane()), stale=True)
    c = core.on_lane_center(e, 0.0, 0.0)
    assert c.reason is SafetyReason.STALE


def test_stamp_far_in_future_is_invalid(core) -> None:
    c = core.on_lane_center(lane(), 5.0, 1.0)
    assert c.reason is SafetyReason.INVALID_INPUT and "future" in c.detail


def test_out_of_order_estimate_is_dropped(core) -> None:
    drive(core, lambda t: lane(cx=380.0), 0.0, 3.0)  # settled on the cx=380 target
    c = core.on_lane_center(lane(cx=100.0), 2.5, 3.02)  # an older frame finished late
    assert core.dropped_out_of_order == 1
    assert c.reason is SafetyReason.OK
    assert c.road_wheel_angle_rad == pytest.approx(lane_offset_angle(380.0, 300.0, W / 2.0, H, 1.0))


# ------------------------------------------------------------------ invalid input and errors

@pytest.mark.parametrize("bad", [
    lane(cx=float("nan")),
    lane(cy=float("inf")),
    LaneEstimate(LaneStatus.TWO_LINES, 320.0, 300.0, W, H, confidence=float("nan")),
    LaneEstimate(LaneStatus.TWO_LINES, 320.0, 300.0, W, H, lines=((0.0, 1.0, float("nan"), 2.0),)),
    LaneEstimate(LaneStatus.TWO_LINES, 320.0, 300.0, 0, H),
    lane(cy=H + 10.0),
    SimpleNamespace(status=7, cx=320.0, cy=300.0, width=W, height=H),
], ids=["nan_cx", "inf_cy", "nan_confidence", "nan_line", "zero_width", "cy_below_image", "bad_status"])
def test_invalid_estimate_stops_and_holds_steering(core, bad) -> None:
    cmds = drive(core, lambda t: lane(cx=420.0), 0.0, 1.0)
    held = cmds[-1].road_wheel_angle_rad
    c = core.on_lane_center(bad, 1.01, 1.01)
    assert c.reason is SafetyReason.INVALID_INPUT and c.speed_mps == 0.0
    assert c.road_wheel_angle_rad == held
    assert math.isfinite(c.steering_wheel_angle_rad)


def test_nan_stamp_is_invalid(core) -> None:
    assert core.on_lane_center(lane(), float("nan"), 0.0).reason is SafetyReason.INVALID_INPUT


def test_nan_now_gives_a_stop_command(core) -> None:
    core.on_lane_center(lane(), 0.0, 0.0)
    c = core.on_timer(float("nan"))
    assert c is not None and c.reason is SafetyReason.INVALID_INPUT and c.speed_mps == 0.0


def test_recovers_when_good_input_returns(config) -> None:
    core = VehicleControllerCore(config.replace(fault_latch=False))
    core.on_lane_center(lane(cx=float("nan")), 0.0, 0.0)
    c = core.on_lane_center(lane(), 0.033, 0.033)
    assert c.reason is SafetyReason.OK and c.speed_mps == 2.0


def test_fault_latch_holds_the_stop_until_rearmed(config) -> None:
    core = VehicleControllerCore(config.replace(fault_latch=True))
    core.on_lane_center(lane(cx=float("nan")), 0.0, 0.0)
    c = core.on_lane_center(lane(), 0.033, 0.033)
    assert c.reason is SafetyReason.INVALID_INPUT and c.speed_mps == 0.0 and "latched" in c.detail
    core.set_config(config.replace(fault_latch=True, drive_on=False))
    core.set_config(config.replace(fault_latch=True, drive_on=True))
    assert core.on_lane_center(lane(), 0.066, 0.066).reason is SafetyReason.OK


def test_exception_gives_internal_error_stop(core, monkeypatch) -> None:
    cmds = drive(core, lambda t: lane(cx=420.0), 0.0, 1.0)
    held = cmds[-1].road_wheel_angle_rad

    def boom(now: float) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(core, "_input_state", boom)
    c = core.on_lane_center(lane(), 1.01, 1.01)
    assert c.reason is SafetyReason.INTERNAL_ERROR and c.speed_mps == 0.0
    assert c.road_wheel_angle_rad == held and "boom" in c.detail
    t = core.on_timer(1.05)
    assert t is not None and t.reason is SafetyReason.INTERNAL_ERROR and t.new_reason is False


def test_new_reason_reported_once(core) -> None:
    c1 = core.on_lane_center(lane(), 0.0, 0.0)
    c2 = core.on_lane_center(lane(), 0.033, 0.033)
    c3 = core.on_lane_center(lane(), 0.066, 0.066 + 1.0)
    c4 = core.on_timer(1.1)
    assert [c1.new_reason, c2.new_reason, c3.new_reason, c4.new_reason] == [True, False, True, False]
    assert c3.reason is SafetyReason.STALE and c4.reason is SafetyReason.STALE


# ------------------------------------------------------------------ no lines

def test_no_lines_within_timeout_keeps_speed_and_holds_target(core) -> None:
    drive(core, lambda t: lane(cx=380.0), 0.0, 3.0)
    cmds = drive(core, lambda t: NO_LINES, 3.0 + 1 / FPS, 0.5)
    assert all(c.reason is SafetyReason.OK and c.speed_mps == 2.0 for c in cmds)
    assert cmds[-1].road_wheel_angle_rad == pytest.approx(lane_offset_angle(380.0, 300.0, W / 2.0, H, 1.0))


def test_no_lines_timeout_stops(core) -> None:
    drive(core, lambda t: lane(cx=420.0), 0.0, 1.0)
    start = 1.0 + 1 / FPS
    cmds = drive(core, lambda t: NO_LINES, start, 1.5)
    stopped = [c for c in cmds if c.reason is SafetyReason.NO_LINES_TIMEOUT]
    assert stopped and all(c.speed_mps == 0.0 for c in stopped)
    assert stopped[0].now == pytest.approx(start + 1.0, abs=core.timer_period + 1e-9)
    assert stopped[0].new_reason and not any(c.new_reason for c in stopped[1:])


def test_no_lines_timeout_zero_stops_at_once(config) -> None:
    core = VehicleControllerCore(config.replace(no_lines_timeout=0.0))
    assert core.on_lane_center(NO_LINES, 0.0, 0.0).reason is SafetyReason.NO_LINES_TIMEOUT


def test_lines_back_resume_driving_once_the_window_is_good(config) -> None:
    core = VehicleControllerCore(config.replace(fault_latch=False))
    drive(core, lambda t: NO_LINES, 0.0, 1.5)
    first = core.on_lane_center(lane(), 1.55, 1.55)
    assert first.reason is SafetyReason.NO_LINES_TIMEOUT  # one good frame does not end the blind period
    cmds = drive(core, lambda t: lane(), 1.55 + 1 / FPS, 1.0)
    resumed = [c for c in cmds if c.reason is SafetyReason.OK]
    assert resumed and resumed[-1] is cmds[-1] and cmds[-1].speed_mps == 2.0
    # min_good_share 0.6 of the frames within good_window_s 0.5 s: about 0.3 s of good frames
    assert resumed[0].now - 1.55 == pytest.approx(0.6 * config.good_window_s, abs=2 / FPS)


# ------------------------------------------------------------------ e-stop

def test_estop_latches_until_rearmed(core, config) -> None:
    core.on_lane_center(lane(), 0.0, 0.0)
    c = core.set_estop(True, 0.01)
    assert c.reason is SafetyReason.ESTOP and c.speed_mps == 0.0
    assert c.enable is True and c.linear_decel_mps2 == config.stop_decel  # brakes, DBW stays enabled
    core.set_estop(False, 0.02)
    assert core.on_lane_center(lane(), 0.033, 0.033).reason is SafetyReason.ESTOP
    core.set_config(config.replace(drive_on=False))
    core.set_config(config)
    assert core.on_lane_center(lane(), 0.066, 0.066).reason is SafetyReason.OK


def test_estop_rearm_refused_while_input_active(core, config) -> None:
    core.set_estop(True, 0.0)
    core.set_config(config.replace(drive_on=False))
    core.set_config(config)
    assert core.on_lane_center(lane(), 0.033, 0.033).reason is SafetyReason.ESTOP


def test_estop_without_latch_clears_with_input(config) -> None:
    core = VehicleControllerCore(config.replace(estop_latch=False))
    core.on_lane_center(lane(), 0.0, 0.0)
    assert core.set_estop(True, 0.01).reason is SafetyReason.ESTOP
    assert core.set_estop(False, 0.02).reason is SafetyReason.OK


# ------------------------------------------------------------------ heartbeat

def test_timer_silent_right_after_a_command(core, config) -> None:
    core.on_lane_center(lane(), 0.0, 0.0)
    half = config.heartbeat_period / 2.0
    assert core.on_timer(0.001) is None
    assert core.on_timer(half - 0.001) is None


def test_timer_resends_after_silence(core, config) -> None:
    first = core.on_lane_center(lane(cx=420.0), 0.0, 0.0)
    c = core.on_timer(config.heartbeat_period / 2.0)
    assert c is not None and c.reason is SafetyReason.OK and c.seq == first.seq + 1
    assert c.road_wheel_angle_rad < first.road_wheel_angle_rad  # the ramp continues on re-sends


def test_timer_sends_again_after_time_jumps_back(core) -> None:
    core.on_lane_center(lane(), 100.0, 100.0)
    assert core.on_timer(50.0) is not None


def test_scheduled_heartbeat_sends_only_at_its_deadline(core, config) -> None:
    """The wall-time node wakes at next_send_due(margin): each command pushes the deadline back; a wake-up
    before it (the deadline moved meanwhile) sends nothing, one at it sends."""
    margin = core.send_margin
    assert margin == pytest.approx(min(config.heartbeat_margin, 0.4 * config.heartbeat_period))
    assert core.next_send_due(margin) is None  # nothing sent yet: the node wakes a margin later
    core.on_lane_center(lane(), 0.0, 0.0)
    due = core.next_send_due(margin)
    assert due == pytest.approx(config.heartbeat_period - margin)
    assert core.next_send_due() == pytest.approx(due)  # the default margin is send_margin
    assert core.on_timer(due - 0.002, margin) is None
    c = core.on_timer(due, margin)
    assert c is not None and c.reason is SafetyReason.OK
    assert core.next_send_due(margin) == pytest.approx(due + config.heartbeat_period - margin)
    core.on_lane_center(lane(), due + 0.005, due + 0.005)  # an estimate moves the deadline on
    assert core.next_send_due(margin) == pytest.approx(due + 0.005 + config.heartbeat_period - margin)


def test_margin_widens_with_late_wake_ups_up_to_its_cap(config) -> None:
    core = VehicleControllerCore(config.replace(heartbeat_period=0.02, heartbeat_margin=0.003))
    assert core.margin_for(0.0) == pytest.approx(0.003)  # punctual: the cfg's margin
    assert core.margin_for(0.0025) == pytest.approx(0.005)  # twice the lateness
    assert core.margin_for(0.015) == pytest.approx(0.008)  # at most 0.4 heartbeat_period
    assert core.margin_for(float("nan")) == pytest.approx(0.008)


def test_margin_is_at_most_its_cap(config) -> None:
    core = VehicleControllerCore(config.replace(heartbeat_period=0.01, heartbeat_margin=0.02))
    assert core.margin_cap == pytest.approx(0.004)
    assert core.send_margin == pytest.approx(0.004)


def test_scheduled_heartbeat_keeps_the_gap_with_fewer_commands(config) -> None:
    """A 30 Hz camera, the node waking at each deadline up to 2 ms late: every gap within heartbeat_period,
    and two commands a frame instead of the 10 ms grid's three to four (one per estimate plus the re-sends)."""
    rng = random.Random(5)

    def run(scheduled: bool) -> List[float]:
        core = VehicleControllerCore(config)
        margin = core.send_margin
        frames = [k / 30.0 for k in range(1, 61)]
        sent: List[float] = []
        core.on_lane_center(lane(), 0.0, 0.0)
        sent.append(0.0)
        tick = core.timer_period
        while frames:
            if scheduled:
                wake = core.next_send_due(margin) + rng.uniform(0.0, 0.002)
            else:
                wake = tick
                tick += core.timer_period
            if frames[0] <= wake:
                t = frames.pop(0)
                core.on_lane_center(lane(), t, t)
                sent.append(t)
                continue
            c = core.on_timer(wake, margin if scheduled else None)
            if c is not None:
                sent.append(wake)
        return sent

    per_frame = {}
    for scheduled in (True, False):
        sent = run(scheduled)
        gaps = [b - a for a, b in zip(sent, sent[1:])]
        assert max(gaps) <= config.heartbeat_period + 1e-9, (scheduled, max(gaps))
        per_frame[scheduled] = len(sent) / 60.0
    assert per_frame[True] == pytest.approx(2.0, abs=0.05), per_frame
    assert per_frame[False] >= 3.0, per_frame


def test_gap_between_commands_never_exceeds_heartbeat(core, config) -> None:
    rng = random.Random(3)

    def jittery(t: float) -> Optional[LaneEstimate]:
        return None if rng.random() < 0.2 else lane(cx=rng.uniform(300.0, 340.0))

    cmds = drive(core, jittery, 0.0, 2.0, fps=27.0)
    gaps = [b.now - a.now for a, b in zip(cmds, cmds[1:])]
    assert max(gaps) <= config.heartbeat_period + 1e-9
    assert min(gaps) >= 0.0


# ------------------------------------------------------------------ config

def test_speed_above_limit_is_rejected() -> None:
    with pytest.raises(ConfigError):
        VehicleControllerConfig(speed=4.0, speed_limit=3.0)


def test_unknown_mode_is_rejected() -> None:
    with pytest.raises(ConfigError):
        VehicleControllerConfig(mode="ackermann")


def test_out_of_range_is_rejected() -> None:
    with pytest.raises(ConfigError):
        VehicleControllerConfig(steering_ratio=0.0)


def _bound_configs():
    out = []
    for f in dataclasses.fields(VehicleControllerConfig):
        for key in ("min", "max"):
            value = f.metadata.get(key)
            if value is None:
                continue
            kw = {f.name: value}
            if f.name == "speed":
                kw["speed_limit"] = max(value, 3.0)
            if f.name == "speed_limit":
                kw["speed"] = min(value, 1.0)
            for mode in ("dbw", "twist"):
                out.append(pytest.param(dict(kw, mode=mode, drive_on=True), id="%s=%s-%s" % (f.name, value, mode)))
    return out


@pytest.mark.parametrize("kw", _bound_configs())
def test_every_cfg_bound_runs(kw) -> None:
    core = VehicleControllerCore(VehicleControllerConfig(**kw))
    cmds = drive(core, lambda t: lane(cx=600.0, cy=470.0) if t < 0.3 else NO_LINES, 0.0, 0.6)
    assert cmds
    for c in cmds:
        assert c.reason is not SafetyReason.INTERNAL_ERROR, c.detail
        assert all(math.isfinite(v) for v in (c.speed_mps, c.road_wheel_angle_rad, c.steering_wheel_angle_rad,
                                               c.yaw_rate_radps))
        c.steering_cmd()
        c.ulc_cmd()
        c.twist()
