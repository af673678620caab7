"""Geometric steering laws (control/geometric.py) and their use by the controller core: pure pursuit on a
circle commands 1/R within 2 %, the look-ahead grows with speed within its limits, the road-wheel limit and
rate limit hold, both DBW and Twist modes; the paper law stays the default."""
from __future__ import annotations

import math

import pytest

from lane_following.control.controller import VehicleControllerConfig, VehicleControllerCore
from lane_following.control.geometric import (
    curvature_feedback,
    lookahead_distance,
    pure_pursuit_curvature,
    road_wheel_angle_for_curvature,
)
from lane_following.control.law import ControlInputError
from lane_following.lane import LaneEstimate, LaneStatus
from lane_following.lane_model import LaneModel, LaneModelStatus
from lane_following.params import ConfigError

WB = 1.75  # m, the cfg's default wheelbase


def _circle(radius: float, d: float = 0.0, psi: float = 0.0) -> LaneModel:
    return LaneModel(LaneModelStatus.TRACKED, d, psi, 1.0 / radius, 3.0, confidence=1.0)


@pytest.mark.parametrize("radius", [4.0, 7.0, 15.0, 60.0, -4.0, -10.0])
@pytest.mark.parametrize("lookahead", [2.0, 3.5, 6.0, 8.0])
def test_pure_pursuit_on_a_circle_commands_its_curvature(radius, lookahead) -> None:
    kappa = pure_pursuit_curvature(_circle(radius), lookahead)
    assert abs(kappa - 1.0 / radius) <= 0.02 * abs(1.0 / radius)


def test_pure_pursuit_steers_back_towards_the_centre() -> None:
    straight = LaneModel(LaneModelStatus.TRACKED, 0.5, 0.0, 0.0, 3.0, confidence=1.0)
    assert pure_pursuit_curvature(straight, 4.0) < 0.0  # left of the centre: turn right
    assert pure_pursuit_curvature(LaneModel(LaneModelStatus.TRACKED, 0.0, 0.1, 0.0, 3.0), 4.0) < 0.0
    with pytest.raises(ControlInputError):
        pure_pursuit_curvature(LaneModel(LaneModelStatus.LOST), 4.0)


def test_lookahead_grows_with_speed_within_its_limits() -> None:
    assert lookahead_distance(0.0, 1.5, 3.5, 8.0) == 3.5
    assert lookahead_distance(3.0, 1.5, 3.5, 8.0) == 4.5
    assert lookahead_distance(10.0, 1.5, 3.5, 8.0) == 8.0
    assert lookahead_distance(1.0, 1.5, 9.0, 8.0) == 9.0  # a max below the min: the min
    with pytest.raises(ControlInputError):
        lookahead_distance(1.0, 1.5, 0.0, 8.0)


def test_curvature_law_is_feedforward_plus_feedback() -> None:
    assert curvature_feedback(_circle(10.0), 0.3, 1.2) == pytest.approx(0.1)
    assert curvature_feedback(_circle(10.0, d=0.5, psi=0.1), 0.3, 1.2) == pytest.approx(0.1 - 0.15 - 0.12)


def _core(**kw) -> VehicleControllerCore:
    cfg = VehicleControllerConfig(drive_on=True, speed=2.0, speed_limit=3.0, **kw)
    core = VehicleControllerCore(cfg)
    return core


def _settle(core: VehicleControllerCore, model, seconds: float = 2.0):
    """Frames at 30 Hz with the model, timer ticks between; the last command."""
    est = LaneEstimate(LaneStatus.TWO_LINES, 320.0, 200.0, 640, 264, (), 1.0)
    cmd = None
    t = 0.0
    for i in range(int(seconds * 30)):
        t = i / 30.0
        cmd = core.on_lane_center(est, t, t, model=model)
        for k in range(1, 4):
            c = core.on_timer(t + k * core.timer_period)
            cmd = c or cmd
    return cmd


@pytest.mark.parametrize("mode", ["dbw", "twist"])
@pytest.mark.parametrize("radius", [7.0, -10.0, 25.0])
def test_controller_pure_pursuit_on_a_circle(mode, radius) -> None:
    core = _core(steering_law="pure_pursuit", mode=mode)
    cmd = _settle(core, _circle(radius))
    assert cmd.ok
    kappa_cmd = math.tan(cmd.road_wheel_angle_rad) / WB
    assert abs(kappa_cmd - 1.0 / radius) <= 0.02 / abs(radius)
    if mode == "twist":
        assert abs(cmd.yaw_rate_radps - 2.0 / radius) <= 0.02 * 2.0 / abs(radius)
    else:
        assert cmd.steering_wheel_angle_rad == pytest.approx(cmd.road_wheel_angle_rad * 16.2)


def test_controller_geometric_law_respects_the_limits() -> None:
    core = _core(steering_law="pure_pursuit", max_road_wheel_angle_deg=20.0)
    cmd = _settle(core, _circle(2.0))  # atan(1.75 / 2) = 41 deg wanted
    assert cmd.road_wheel_angle_rad == pytest.approx(math.radians(20.0))
    # the rate limit: 300 deg/s of steering wheel / 16.2 = 18.5 deg/s of road wheel
    core = _core(steering_law="curvature")
    est = LaneEstimate(LaneStatus.TWO_LINES, 320.0, 200.0, 640, 264, (), 1.0)
    core.on_lane_center(est, 0.0, 0.0, model=_circle(1e9))
    c = core.on_lane_center(est, 0.1, 0.1, model=_circle(4.0))
    assert c.road_wheel_angle_rad == pytest.approx(math.radians(300.0 / 16.2) * 0.1)
    assert road_wheel_angle_for_curvature(0.25, WB) == pytest.approx(math.atan(0.4375))


def test_geometric_law_without_a_model_is_blind() -> None:
    core = _core(steering_law="pure_pursuit", no_lines_timeout=0.5)
    est = LaneEstimate(LaneStatus.TWO_LINES, 320.0, 200.0, 640, 264, (), 1.0)
    cmds = [core.on_lane_center(est, i / 30.0, i / 30.0, model=None) for i in range(30)]
    assert cmds[0].road_wheel_angle_rad == 0.0
    assert cmds[-1].reason.name == "NO_LINES_TIMEOUT"
    lost = LaneModel(LaneModelStatus.LOST)
    core = _core(steering_law="pure_pursuit", no_lines_timeout=0.5)
    cmds = [core.on_lane_center(est, i / 30.0, i / 30.0, model=lost) for i in range(30)]
    assert cmds[-1].reason.name == "NO_LINES_TIMEOUT"


def test_paper_law_is_the_default_and_ignores_the_model() -> None:
    assert VehicleControllerConfig().steering_law == "paper"
    est = LaneEstimate(LaneStatus.TWO_LINES, 400.0, 200.0, 640, 264, (), 1.0)
    a = _core().on_lane_center(est, 0.0, 0.0)
    b = _core().on_lane_center(est, 0.0, 0.0, model=_circle(4.0))
    assert a.road_wheel_angle_rad == b.road_wheel_angle_rad


def test_bad_steering_law_config() -> None:
    with pytest.raises(ConfigError):
        VehicleControllerConfig(steering_law="lqr")


def test_lookahead_shrinks_in_tight_curves_when_asked() -> None:
    # 1.5 m/s: 2.25 m by time, 3.5 m by the floor; c / |kappa| with c 0.625
    assert lookahead_distance(1.5, 1.5, 3.5, 8.0, 0.25, 0.625, 2.5) == pytest.approx(2.5)
    assert lookahead_distance(1.5, 1.5, 3.5, 8.0, -0.2, 0.625, 2.5) == pytest.approx(3.125)
    assert lookahead_distance(1.5, 1.5, 3.5, 8.0, 0.1, 0.625, 2.5) == pytest.approx(3.5)  # gentle: unchanged
    assert lookahead_distance(1.5, 1.5, 3.5, 8.0, 0.25, 0.0, 2.5) == pytest.approx(3.5)  # gain 0: off
    assert lookahead_distance(1.5, 1.5, 3.5, 8.0, 1.0, 0.625, 1.0) == pytest.approx(1.0)  # the curve floor
    assert lookahead_distance(1.5, 1.5, 3.5, 8.0, 0.25, 0.625, 5.0) == pytest.approx(3.5)  # never longer
    with pytest.raises(ControlInputError):
        lookahead_distance(1.5, 1.5, 3.5, 8.0, 0.25, -0.1, 2.5)
    with pytest.raises(ControlInputError):
        lookahead_distance(1.5, 1.5, 3.5, 8.0, float("nan"), 0.6, 2.5)


@pytest.mark.parametrize("radius", [4.0, -4.0, 5.0])
def test_curvature_shortened_pure_pursuit_still_commands_1_over_r_and_corrects_harder(radius) -> None:
    from lane_following.control.geometric import geometric_road_wheel_angle

    args = dict(law="pure_pursuit", speed=1.5, wheelbase=WB, lookahead_time_s=1.5, lookahead_min_m=3.5,
                lookahead_max_m=8.0, k_offset=0.3, k_heading=1.2)
    on = geometric_road_wheel_angle(_circle(radius), lookahead_curvature_gain=0.625, lookahead_curve_min_m=2.5,
                                    **args)
    assert math.tan(on) / WB == pytest.approx(1.0 / radius, rel=0.02)
    # 0.3 m left of the centre: the shorter look-ahead turns right harder than the 3.5 m one
    off_long = geometric_road_wheel_angle(_circle(radius, d=0.3), **args)
    off_short = geometric_road_wheel_angle(_circle(radius, d=0.3), lookahead_curvature_gain=0.625,
                                           lookahead_curve_min_m=2.5, **args)
    base = math.atan(WB / radius)
    assert off_short - base < off_long - base < 0.0


@pytest.mark.parametrize("radius", [4.0, -4.0, 10.0, -25.0])
def test_stanley_holds_the_front_axle_on_a_circle(radius) -> None:
    """Front axle on the circle, rear axle on the concentric circle inside it (heading along its own tangent):
    the steady-state angle of a kinematic bicycle on that circle, asin(wheelbase / R)."""
    from lane_following.control.geometric import front_axle_errors, geometric_road_wheel_angle

    R = abs(radius)
    inside = R - math.sqrt(R * R - WB * WB)  # the rear axle's offset towards the centre
    model = _circle(radius, d=math.copysign(inside, radius))
    e_f, psi_f = front_axle_errors(model, WB)
    assert e_f == pytest.approx(0.0, abs=1e-9)
    delta = geometric_road_wheel_angle(model, "stanley", 1.5, WB, 1.5, 3.5, 8.0, 0.3, 1.2)
    assert delta == pytest.approx(math.copysign(math.asin(WB / R), radius), abs=1e-6)


def test_stanley_on_a_straight_lane_is_heading_plus_atan_of_the_front_error() -> None:
    from lane_following.control.geometric import stanley_road_wheel_angle

    m = LaneModel(LaneModelStatus.TRACKED, 0.0, 0.1, 0.0, 3.0, confidence=1.0)
    e_f = WB * math.sin(0.1)
    assert stanley_road_wheel_angle(m, 1.5, WB, 2.5, 1.0) == pytest.approx(-0.1 - math.atan(2.5 * e_f / 2.5))
    left = LaneModel(LaneModelStatus.TRACKED, 0.5, 0.0, 0.0, 3.0, confidence=1.0)
    assert stanley_road_wheel_angle(left, 1.5, WB, 2.5, 1.0) == pytest.approx(-math.atan(2.5 * 0.5 / 2.5))
    # standing still the softening keeps it finite; a gain of 0 leaves the heading term only
    assert stanley_road_wheel_angle(left, 0.0, WB, 2.5, 1.0) == pytest.approx(-math.atan(1.25))
    assert stanley_road_wheel_angle(m, 1.5, WB, 0.0, 1.0) == pytest.approx(-0.1)
    with pytest.raises(ControlInputError):
        stanley_road_wheel_angle(m, 1.5, WB, 2.5, 0.0)
    with pytest.raises(ControlInputError):
        stanley_road_wheel_angle(LaneModel(LaneModelStatus.LOST), 1.5, WB, 2.5, 1.0)


@pytest.mark.parametrize("mode", ["dbw", "twist"])
def test_controller_stanley_steers_back_and_respects_the_road_wheel_limit(mode) -> None:
    core = _core(mode=mode, steering_law="stanley")
    cmd = _settle(core, LaneModel(LaneModelStatus.TRACKED, 0.4, 0.0, 0.0, 3.0, confidence=1.0))
    if mode == "dbw":
        assert cmd.steering_wheel_angle_rad < 0.0  # left of the centre: steer right
    else:
        assert cmd.yaw_rate_radps < 0.0
    far = _settle(_core(mode="dbw", steering_law="stanley"),
                  LaneModel(LaneModelStatus.TRACKED, 1.4, 0.6, 0.0, 3.0, confidence=1.0))
    cfg = VehicleControllerConfig()
    assert abs(far.steering_wheel_angle_rad) <= cfg.max_road_wheel_angle_rad * cfg.steering_ratio + 1e-9
