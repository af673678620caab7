"""The controller core's fail-safes: flicker, confidence, plausibility, future stamps, re-arm,
DBW watch and the enable state machine, e-stop liveness, latches, stop jerk, safety ranges, status.

openpilot test_pid.py style: a fixture, one behaviour per test; synthetic float seconds, 30 Hz camera.
"""
from __future__ import annotations

import json
import math
import re
from typing import Callable, List, Optional

import pytest

from conftest import REPO
from controller_drive import drive_frames
from lane_following.control.controller import (
    ENABLE_RETRY,
    ENABLE_WAIT,
    STEERING_REPORT_FAULTS,
    Command,
    EnableState,
    Event,
    InputFault,
    SafetyReason,
    VehicleControllerConfig,
    VehicleControllerCore,
)
from lane_following.lane import LaneEstimate, LaneStatus
from lane_following.params import ConfigError

W, H = 640, 480
FPS = 30.0
DT = 1.0 / FPS
LINES2 = ((200.0, 479.0, 300.0, 300.0), (440.0, 479.0, 340.0, 300.0))


def lane(cx: float = 360.0, cy: float = 300.0, status: LaneStatus = LaneStatus.TWO_LINES, confidence: float = 1.0,
         width: int = W, height: int = H, lines=()) -> LaneEstimate:
    return LaneEstimate(status, cx, cy, width, height, tuple(lines), confidence)


NO_LINES = LaneEstimate.none(W, H)


def drive(core: VehicleControllerCore, estimate: Callable[[int, float], Optional[LaneEstimate]], start: float,
          duration: float) -> List[Command]:
    """Frames ``estimate(i, t)`` (captured and received at t) at 30 Hz and timer ticks, in time order."""
    return drive_frames(core, estimate, start, int(round(duration * FPS)) + 1, duration, FPS)


def rearm(core: VehicleControllerCore) -> List[Event]:
    core.set_config(core.config.replace(drive_on=False))
    return core.set_config(core.config.replace(drive_on=True))


@pytest.fixture
def config() -> VehicleControllerConfig:
    return VehicleControllerConfig(drive_on=True, speed=2.0, speed_limit=3.0)


@pytest.fixture
def core(config: VehicleControllerConfig) -> VehicleControllerCore:
    return VehicleControllerCore(config)


@pytest.fixture
def unlatched(config: VehicleControllerConfig) -> VehicleControllerCore:
    return VehicleControllerCore(config.replace(fault_latch=False))


def driving(core: VehicleControllerCore, start: float = 0.0, duration: float = 1.0) -> float:
    """Drive on good frames; returns the time of the last frame."""
    cmds = drive(core, lambda i, t: lane(), start, duration)
    assert cmds[-1].reason is SafetyReason.OK
    return start + int(round(duration * FPS)) * DT


# ------------------------------------------------------------------ lane lost cannot be defeated by flicker

@pytest.mark.parametrize("phase", [1, 2, 13, 26])
@pytest.mark.parametrize("latch", [True, False])
def test_flicker_stops_within_no_lines_timeout_and_stays_stopped(config, phase, latch) -> None:
    core = VehicleControllerCore(config.replace(fault_latch=latch))
    t0 = driving(core) + DT  # the first frame of the flicker
    # 26 of 27 frames NO_LINES, one TWO_LINES every 0.9 s (96 %), starting at frame `phase` of the pattern.
    cmds = drive(core, lambda i, t: lane() if (i + phase) % 27 == 0 else NO_LINES, t0, 6.0)
    first_blind = t0 + (0 if phase % 27 else DT)
    stopped = [c for c in cmds if c.reason is SafetyReason.NO_LINES_TIMEOUT]
    assert stopped, "flicker kept the car driving"
    t_stop = stopped[0].now
    assert t_stop <= first_blind + config.no_lines_timeout + 2 * DT + core.timer_period + 1e-9
    after = [c for c in cmds if c.now >= t_stop]
    assert all(c.speed_mps == 0.0 for c in after), "a good frame restarted the car"


def test_single_dropouts_do_not_stop(core) -> None:
    t0 = driving(core) + DT
    cmds = drive(core, lambda i, t: NO_LINES if i % 10 == 0 else lane(), t0, 5.0)  # 10 % dropouts
    assert all(c.reason is SafetyReason.OK and c.speed_mps == 2.0 for c in cmds)


def test_short_outage_then_lines_keeps_driving(core) -> None:
    t0 = driving(core) + DT
    cmds = drive(core, lambda i, t: NO_LINES if i < 12 else lane(), t0, 3.0)  # 0.4 s blind
    assert all(c.reason is SafetyReason.OK for c in cmds)
    assert core.status(t0 + 3.0).blind_s is None


def test_good_share_counts_the_window(core, config) -> None:
    t0 = driving(core) + DT
    drive(core, lambda i, t: NO_LINES if i % 2 else lane(), t0, 1.0)
    assert core.good_share() == pytest.approx(0.5, abs=0.05)


# ------------------------------------------------------------------ confidence

@pytest.mark.parametrize("confidence", [0.0, 0.05])
def test_low_confidence_frame_is_blind_and_holds_the_target(core, confidence) -> None:
    drive(core, lambda i, t: lane(cx=320.0), 0.0, 1.0)  # straight ahead
    t0 = 1.0 + DT
    cmds = drive(core, lambda i, t: lane(cx=600.0, confidence=confidence), t0, 1.5)
    assert cmds[0].reason is SafetyReason.OK
    assert any(c.reason is SafetyReason.NO_LINES_TIMEOUT for c in cmds)
    assert all(c.road_wheel_angle_rad == 0.0 for c in cmds), "a low-confidence centre must not steer"


@pytest.mark.parametrize("confidence", [-5.0, 1.5, float("nan"), float("inf")])
def test_confidence_outside_unit_interval_is_invalid(core, confidence) -> None:
    t0 = driving(core) + DT
    c = core.on_lane_center(lane(confidence=confidence), t0, t0)
    assert c.reason is SafetyReason.INVALID_INPUT and c.speed_mps == 0.0
    assert c.input_fault in (InputFault.CONFIDENCE, InputFault.NOT_FINITE)


def test_confidence_zero_is_never_good_at_the_lowest_min_confidence(config) -> None:
    core = VehicleControllerCore(config.replace(min_confidence=0.01, no_lines_timeout=0.0))
    assert core.on_lane_center(lane(confidence=0.0), 0.0, 0.0).reason is SafetyReason.NO_LINES_TIMEOUT


def test_held_and_one_line_confidences_are_good_by_default(core) -> None:
    assert core.on_lane_center(lane(status=LaneStatus.HELD, confidence=0.25), 0.0, 0.0).ok
    assert core.on_lane_center(lane(status=LaneStatus.ONE_LINE, confidence=0.5), DT, DT).ok


# ------------------------------------------------------------------ plausibility

IMPLAUSIBLE = [
    pytest.param(lane(width=2), InputFault.IMAGE_SIZE, id="width_2"),
    pytest.param(lane(width=2 ** 32 - 1), InputFault.IMAGE_SIZE, id="width_2^32-1"),
    pytest.param(lane(height=2 ** 32 - 1), InputFault.IMAGE_SIZE, id="height_2^32-1"),
    pytest.param(lane(cx=1e30), InputFault.CX_RANGE, id="cx_+1e30"),
    pytest.param(lane(cx=-1e30), InputFault.CX_RANGE, id="cx_-1e30"),
    pytest.param(lane(cx=5000.0, status=LaneStatus.ONE_LINE, confidence=0.5), InputFault.CX_RANGE,
                 id="one_line_cx_5000"),
    pytest.param(lane(cy=-1.0), InputFault.CY_RANGE, id="cy_above_image"),
    pytest.param(lane(lines=LINES2[:1]), InputFault.LINE_COUNT, id="two_lines_with_one_line"),
    pytest.param(lane(status=LaneStatus.ONE_LINE, confidence=0.5, lines=LINES2), InputFault.LINE_COUNT,
                 id="one_line_with_two_lines"),
    pytest.param(LaneEstimate(LaneStatus.NO_LINES, float("nan"), float("nan"), W, H, LINES2), InputFault.LINE_COUNT,
                 id="no_lines_with_lines"),
    pytest.param(lane(width=641), InputFault.IMAGE_SIZE_CHANGED, id="size_changed"),
]


@pytest.mark.parametrize("bad,fault", IMPLAUSIBLE)
def test_implausible_estimate_is_rejected_with_its_reason(core, bad, fault) -> None:
    t0 = driving(core) + DT
    held = core.on_lane_center(lane(), t0, t0).road_wheel_angle_rad
    c = core.on_lane_center(bad, t0 + DT, t0 + DT)
    assert c.reason is SafetyReason.INVALID_INPUT and c.speed_mps == 0.0
    assert c.input_fault is fault and c.detail.startswith(fault.value)
    assert c.road_wheel_angle_rad == held
    follow = drive(core, lambda i, t: bad, t0 + 2 * DT, 1.0)
    assert all(abs(f.road_wheel_angle_rad) < 0.5 * core.config.max_road_wheel_angle_rad for f in follow), \
        "an implausible estimate must never steer to full lock"


def test_midx_inconsistent_with_width_is_rejected(core) -> None:
    c = core.on_lane_center(lane(), 0.0, 0.0, midx=100.0)
    assert c.reason is SafetyReason.INVALID_INPUT and c.input_fault is InputFault.MIDX


def test_line_count_inconsistent_with_lines_is_rejected(core) -> None:
    c = core.on_lane_center(lane(lines=LINES2), 0.0, 0.0, line_count=3)
    assert c.reason is SafetyReason.INVALID_INPUT and c.input_fault is InputFault.LINE_COUNT


def test_consistent_message_fields_are_accepted(core) -> None:
    assert core.on_lane_center(lane(lines=LINES2), 0.0, 0.0, midx=W / 2.0, line_count=2).ok


def test_malformed_lines_are_named(core) -> None:
    class Raw:  # a LaneCenter whose flat lines did not convert
        status, cx, cy, width, height, confidence, lines = 2, 360.0, 300.0, W, H, 1.0, [1.0, 2.0, 3.0]

    c = core.on_lane_center(Raw(), 0.0, 0.0)
    assert c.reason is SafetyReason.INVALID_INPUT and c.input_fault is InputFault.LINE_COUNT


def test_size_change_is_a_fault_until_rearm(unlatched) -> None:
    core = unlatched
    driving(core)
    t = 2.0
    assert core.on_lane_center(lane(width=800), t, t).input_fault is InputFault.IMAGE_SIZE_CHANGED
    assert core.on_lane_center(lane(width=800), t + DT, t + DT).input_fault is InputFault.IMAGE_SIZE_CHANGED
    rearm(core)
    assert core.on_lane_center(lane(cx=450.0, width=800), t + 2 * DT, t + 2 * DT).ok


def test_a_cx_within_max_lane_offset_outside_the_image_is_accepted(core) -> None:
    # A one-line estimate may put the centre off the image (line at the edge + half a lane width).
    assert core.on_lane_center(lane(cx=-200.0, status=LaneStatus.ONE_LINE, confidence=0.5), 0.0, 0.0).ok


# ------------------------------------------------------------------ future stamps and re-arm

def test_future_stamp_is_rejected_without_poisoning_later_frames(unlatched) -> None:
    core = unlatched
    t0 = driving(core) + DT
    c = core.on_lane_center(lane(), t0 + 1e6, t0)
    assert c.reason is SafetyReason.INVALID_INPUT and c.input_fault is InputFault.STAMP_FUTURE
    cmds = drive(core, lambda i, t: lane(), t0 + DT, 1.0)
    assert cmds[0].reason is SafetyReason.OK and cmds[-1].reason is SafetyReason.OK
    assert core.dropped_out_of_order == 0


def test_future_stamp_latched_recovers_after_rearm(core) -> None:
    t0 = driving(core) + DT
    core.on_lane_center(lane(), t0 + 1e6, t0)
    assert core.on_lane_center(lane(), t0 + DT, t0 + DT).reason is SafetyReason.INVALID_INPUT
    rearm(core)
    assert core.on_lane_center(lane(), t0 + 2 * DT, t0 + 2 * DT).ok
    assert core.dropped_out_of_order == 0


def test_rearm_forgets_the_input_history(core) -> None:
    driving(core, start=100.0)
    rearm(core)
    # An earlier capture time than anything before the re-arm (e.g. a replayed bag) is a fresh start.
    assert core.on_lane_center(lane(), 50.0, 50.0).ok
    assert core.dropped_out_of_order == 0


def test_rearm_clears_every_latch(config) -> None:
    core = VehicleControllerCore(config.replace(estop_timeout=0.2))
    core.set_estop(False, 0.0)
    core.on_dbw_enabled(True, 0.0)
    driving(core, duration=0.1)
    core.on_lane_center(lane(cx=float("nan")), 0.11, 0.11)  # fault latch
    core.on_dbw_enabled(False, 0.12)  # DBW latch
    assert core.on_timer(0.5).reason is SafetyReason.ESTOP_SILENT  # e-stop silence latch
    core.set_estop(True, 0.6)  # e-stop latch
    core.set_estop(False, 0.61)
    assert rearm(core) == [Event.ENABLE]
    core.on_dbw_enabled(True, 0.62)
    assert core.on_lane_center(lane(), 0.63, 0.63).ok


# ------------------------------------------------------------------ the enable state machine

def test_enable_resent_until_the_dbw_reports_enabled() -> None:
    core = VehicleControllerCore(VehicleControllerConfig())
    assert core.set_config(core.config.replace(drive_on=True)) == [Event.ENABLE]
    assert core.enable_state is EnableState.PENDING
    sent = [t for t in [0.01 * k for k in range(160)] if core.enable_events(t)]
    assert sent == pytest.approx([0.0, 0.5, 1.0, 1.5])
    core.on_dbw_enabled(True, 1.6)
    assert core.enable_state is EnableState.CONFIRMED
    assert core.enable_events(2.0) == []


def test_enable_waits_for_a_subscriber() -> None:
    core = VehicleControllerCore(VehicleControllerConfig(drive_on=True))
    assert core.enable_events(0.0, connected=False) == []
    assert core.enable_events(0.1, connected=True) == [Event.ENABLE]


def test_enable_gives_up_after_enable_wait() -> None:
    core = VehicleControllerCore(VehicleControllerConfig(drive_on=True))
    core.enable_events(0.0)
    assert core.enable_events(ENABLE_WAIT + ENABLE_RETRY) == []
    assert core.enable_state is EnableState.GAVE_UP


def test_drive_off_ends_the_enable_request() -> None:
    core = VehicleControllerCore(VehicleControllerConfig(drive_on=True))
    core.enable_events(0.0)
    assert core.set_config(core.config.replace(drive_on=False)) == [Event.DISABLE]
    assert core.enable_state is EnableState.IDLE and core.enable_events(1.0) == []


def test_enabled_report_before_rearm_does_not_confirm_the_new_enable(core) -> None:
    core.on_dbw_enabled(True, 0.0)
    rearm(core)
    assert core.enable_state is EnableState.PENDING
    assert core.enable_events(0.1) == [Event.ENABLE]


# ------------------------------------------------------------------ DBW watch

def test_dbw_disengaged_mid_drive_stops_and_releases_the_pedals(core) -> None:
    core.on_dbw_enabled(True, 0.0)
    t0 = driving(core)
    c = core.on_dbw_enabled(False, t0 + 0.005)
    assert c.reason is SafetyReason.DBW_DISENGAGED and c.new_reason
    assert c.speed_mps == 0.0 and c.enable is False
    assert c.ulc_cmd().enable_pedals is False and c.steering_cmd().enable is False
    cmds = drive(core, lambda i, t: lane(), t0 + DT, 1.0)
    assert all(x.reason is SafetyReason.DBW_DISENGAGED and x.speed_mps == 0.0 and not x.new_reason for x in cmds)


def test_dbw_reengaged_by_itself_does_not_resume(core) -> None:
    core.on_dbw_enabled(True, 0.0)
    t0 = driving(core)
    core.on_dbw_enabled(False, t0)
    assert core.on_dbw_enabled(True, t0 + 0.1).reason is SafetyReason.DBW_DISENGAGED


def test_dbw_disengaged_needs_rearm_even_without_fault_latch(unlatched) -> None:
    core = unlatched
    core.on_dbw_enabled(True, 0.0)
    t0 = driving(core)
    core.on_dbw_enabled(False, t0)
    assert core.on_lane_center(lane(), t0 + DT, t0 + DT).reason is SafetyReason.DBW_DISENGAGED
    rearm(core)
    core.on_dbw_enabled(True, t0 + 2 * DT)
    assert core.on_lane_center(lane(), t0 + 3 * DT, t0 + 3 * DT).ok


def test_dbw_disabled_before_the_enable_is_confirmed_is_not_a_fault(core) -> None:
    core.on_dbw_enabled(False, 0.0)  # the DBW's latched report from before drive_on
    assert core.on_lane_center(lane(), 0.01, 0.01).ok


def test_dbw_disabled_while_drive_off_is_not_a_fault(config) -> None:
    core = VehicleControllerCore(config.replace(drive_on=False))
    core.on_dbw_enabled(True, 0.0)
    core.on_dbw_enabled(False, 0.1)
    core.set_config(config)
    assert core.on_lane_center(lane(), 0.2, 0.2).ok


def test_driver_override_in_the_steering_report_stops(core) -> None:
    t0 = driving(core)
    c = core.on_steering_report(True, (), t0)
    assert c.reason is SafetyReason.DRIVER_OVERRIDE and c.speed_mps == 0.0 and not c.ulc_cmd().enable_pedals
    assert core.on_steering_report(False, (), t0 + 0.02).reason is SafetyReason.DRIVER_OVERRIDE


def test_steering_report_fault_flag_stops(core) -> None:
    t0 = driving(core)
    c = core.on_steering_report(False, ("fault_bus1",), t0)
    assert c.reason is SafetyReason.DBW_FAULT and "fault_bus1" in c.detail and c.enable is False


def test_clean_steering_report_keeps_driving(core) -> None:
    t0 = driving(core)
    assert core.on_steering_report(False, (), t0).ok


def test_steering_report_faults_mirror_the_message() -> None:
    text = (REPO / "msg" / "SteeringReport.msg").read_text()
    assert tuple(re.findall(r"^bool (fault_\w+)", text, re.M)) == STEERING_REPORT_FAULTS


# ------------------------------------------------------------------ e-stop liveness

@pytest.fixture
def live(config: VehicleControllerConfig) -> VehicleControllerCore:
    return VehicleControllerCore(config.replace(estop_timeout=0.2))


def test_estop_silence_stops_until_rearm(live) -> None:
    live.set_estop(False, 0.0)
    cmds = drive(live, lambda i, t: lane(), DT, 1.0)
    silent = [c for c in cmds if c.reason is SafetyReason.ESTOP_SILENT]
    assert silent and silent[0].now == pytest.approx(0.2, abs=live.timer_period + DT + 1e-9)
    assert silent[0].speed_mps == 0.0 and silent[0].enable is True  # brake and hold, DBW stays on
    assert all(c.speed_mps == 0.0 for c in cmds if c.now >= silent[0].now)
    live.set_estop(False, 1.05)  # the publisher is back: still stopped
    assert live.on_lane_center(lane(), 1.06, 1.06).reason is SafetyReason.ESTOP_SILENT
    rearm(live)
    assert live.on_lane_center(lane(), 1.07, 1.07).ok


def test_rearm_while_still_silent_stops_again(live) -> None:
    live.set_estop(False, 0.0)
    live.on_lane_center(lane(), 0.5, 0.5)
    rearm(live)
    assert live.on_lane_center(lane(), 0.55, 0.55).reason is SafetyReason.ESTOP_SILENT


def test_regular_estop_heartbeat_keeps_driving(live) -> None:
    def frame(i: int, t: float) -> LaneEstimate:
        if i % 3 == 0:  # 10 Hz e-stop heartbeat
            live.set_estop(False, t)
        return lane()

    cmds = drive(live, frame, 0.0, 2.0)
    assert all(c.ok for c in cmds[1:])


def test_no_estop_publisher_is_fine_unless_required(live, config) -> None:
    assert drive(live, lambda i, t: lane(), 0.0, 1.0)[-1].ok
    req = VehicleControllerCore(config.replace(estop_timeout=0.2, estop_required=True))
    assert req.on_lane_center(lane(), 0.0, 0.0).reason is SafetyReason.ESTOP_SILENT
    req.set_estop(False, DT)
    assert req.on_lane_center(lane(), 2 * DT, 2 * DT).ok


def test_estop_timeout_zero_disables_the_check(core) -> None:
    core.set_estop(False, 0.0)
    assert drive(core, lambda i, t: lane(), DT, 2.0)[-1].ok


def test_estop_required_needs_a_timeout() -> None:
    with pytest.raises(ConfigError):
        VehicleControllerConfig(estop_required=True, estop_timeout=0.0)


# ------------------------------------------------------------------ latches

def test_fault_latch_is_the_default() -> None:
    assert VehicleControllerConfig().fault_latch is True


@pytest.mark.parametrize("fault", ["stale", "no_lines", "invalid"])
def test_faults_latch_until_rearm(core, fault) -> None:
    t0 = driving(core) + DT
    if fault == "stale":
        first = core.on_timer(t0 + 0.5)
        expected = SafetyReason.STALE
    elif fault == "no_lines":
        first = drive(core, lambda i, t: NO_LINES, t0, 1.5)[-1]
        expected = SafetyReason.NO_LINES_TIMEOUT
        t0 += 1.5
    else:
        first = core.on_lane_center(lane(cx=1e30), t0, t0)
        expected = SafetyReason.INVALID_INPUT
    assert first is not None and first.reason is expected
    t1 = t0 + 0.6
    cmds = drive(core, lambda i, t: lane(), t1, 1.0)
    assert all(c.reason is expected and c.speed_mps == 0.0 and "latched" in c.detail for c in cmds)
    rearm(core)
    assert core.on_lane_center(lane(), t1 + 1.1, t1 + 1.1).ok


# ------------------------------------------------------------------ stop jerk

def test_stop_carries_the_jerk_limits_and_driving_the_ulc_default(core, config) -> None:
    ok = core.on_lane_center(lane(), 0.0, 0.0)
    assert ok.ulc_cmd().jerk_limit_brake == 0.0 and ok.ulc_cmd().jerk_limit_throttle == 0.0
    stop = core.on_timer(0.5)
    u = stop.ulc_cmd()
    assert stop.speed_mps == 0.0 and u.linear_decel == config.stop_decel
    assert u.jerk_limit_brake == config.stop_jerk and u.jerk_limit_throttle == config.stop_jerk


def _time_to_standstill(send_jerk: bool) -> float:
    """Drive the simulator's vehicle at 2 m/s through the core, cut the input, time the stop (s).

    ``send_jerk`` false sends the stop's jerk limits as 0 (the ULC's default), as the controller once did.
    """
    from lane_following.sim.vehicle import Vehicle
    from lane_following.sim.world import SimulatorConfig

    core = VehicleControllerCore(VehicleControllerConfig(drive_on=True, speed=2.0, accel_limit=3.0))
    veh = Vehicle(SimulatorConfig())
    veh.enable()

    def apply(c: Optional[Command], jerk: bool) -> None:
        if c is None:
            return
        u = c.ulc_cmd()
        veh.apply_steering_cmd(c.steering_wheel_angle_rad, c.steering_wheel_velocity_radps, c.enable)
        veh.apply_ulc_cmd(u.linear_velocity, u.linear_accel, u.linear_decel, u.enable_pedals,
                          u.jerk_limit_throttle if jerk else 0.0, u.jerk_limit_brake if jerk else 0.0)

    t, cut = 0.0, 10.0
    t_stop = None
    while t < cut + 5.0:
        if t < cut and abs(t * FPS - round(t * FPS)) < 1e-6:
            apply(core.on_lane_center(lane(cx=320.0), t, t), True)
        apply(core.on_timer(t), send_jerk)
        veh.step(0.005)
        t = round(t + 0.005, 6)
        if t > cut and t_stop is None and core.last_reason is not SafetyReason.OK:
            t_stop = t  # the first stop command went out in the step before
            assert veh.state.speed == pytest.approx(2.0, abs=0.01)
        if t_stop is not None and veh.state.speed == 0.0:
            return t - t_stop
    raise AssertionError("no standstill")


def test_stop_from_2_mps_within_1_2_s_in_the_simulator() -> None:
    seconds = _time_to_standstill(True)  # the cfg default stop_jerk
    print("standstill from 2 m/s after the stop command: %.3f s" % seconds)
    assert seconds <= 1.2


def test_without_the_jerk_limit_the_simulated_stop_is_slower() -> None:
    assert _time_to_standstill(False) > 1.2


# ------------------------------------------------------------------ safety ranges

@pytest.mark.parametrize("kw", [dict(sensitivity=0.0), dict(sensitivity=-1.0), dict(heartbeat_period=0.1),
                                dict(stale_timeout=5.0), dict(stale_timeout=0.01), dict(no_lines_timeout=10.0),
                                dict(min_confidence=0.0), dict(estop_timeout=-1.0)],
                         ids=lambda kw: ",".join("%s=%s" % kv for kv in kw.items()))
def test_unsafe_values_are_rejected(kw) -> None:
    with pytest.raises(ConfigError):
        VehicleControllerConfig(**kw)


def test_heartbeat_well_under_the_dbw_timeout() -> None:
    import dataclasses

    hb = {f.name: f for f in dataclasses.fields(VehicleControllerConfig)}["heartbeat_period"]
    assert hb.metadata["max"] <= 0.05  # s; the DBW disengages after 0.1 s without commands


# ------------------------------------------------------------------ status

def test_status_names_the_reason_and_the_fault(core) -> None:
    core.on_lane_center(lane(width=2), 0.0, 0.0)
    st = core.status(0.01)
    assert st.reason is SafetyReason.INVALID_INPUT and st.input_fault is InputFault.IMAGE_SIZE
    d = json.loads(json.dumps(st.as_dict()))
    assert d["reason"] == "INVALID_INPUT" and d["input_fault"] == "IMAGE_SIZE" and d["armed"] is True
    assert d["enable_state"] == "PENDING" and math.isclose(d["now"], 0.01)
