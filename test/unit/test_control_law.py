"""The steering law and the actuator limits (paper section VII), as pure functions.

REP 103 signs: positive angle / yaw rate = turn left; a lane centre right of the
image centre must steer right (negative).
"""
from __future__ import annotations

import math

import pytest

from lane_following.control import law
from lane_following.control.law import (
    ControlInputError,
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

W, H = 640, 480
MIDX = W / 2.0


# ------------------------------------------------------------------ the law

def test_centred_lane_gives_zero_angle() -> None:
    assert lane_offset_angle(MIDX, 300.0, MIDX, H, 1.0) == 0.0


def test_centre_right_of_image_steers_right_negative() -> None:
    assert lane_offset_angle(MIDX + 100.0, 240.0, MIDX, H, 1.0) < 0.0


def test_centre_left_of_image_steers_left_positive() -> None:
    assert lane_offset_angle(MIDX - 100.0, 240.0, MIDX, H, 1.0) > 0.0


def test_angle_is_atan2_of_normalised_offset_over_lookahead() -> None:
    # offset = 160 / 320 = 0.5; lookahead = (480 - 240) / 480 = 0.5 -> 45 deg to the right.
    assert lane_offset_angle(480.0, 240.0, MIDX, H, 1.0) == pytest.approx(-math.pi / 4)


def test_mirror_symmetry() -> None:
    right = lane_offset_angle(MIDX + 57.0, 333.0, MIDX, H, 1.3)
    left = lane_offset_angle(MIDX - 57.0, 333.0, MIDX, H, 1.3)
    assert left == pytest.approx(-right)


def test_sensitivity_multiplies_the_angle() -> None:
    base = lane_offset_angle(400.0, 300.0, MIDX, H, 1.0)
    assert lane_offset_angle(400.0, 300.0, MIDX, H, 2.5) == pytest.approx(2.5 * base)
    assert lane_offset_angle(400.0, 300.0, MIDX, H, 0.0) == 0.0


def test_nearer_lookahead_steers_harder() -> None:
    far = lane_offset_angle(400.0, 100.0, MIDX, H, 1.0)  # centre high in the image
    near = lane_offset_angle(400.0, 450.0, MIDX, H, 1.0)  # centre close to the bumper
    assert abs(near) > abs(far)


def test_centre_on_bottom_row_gives_quarter_turn() -> None:
    assert lane_offset_angle(500.0, float(H), MIDX, H, 1.0) == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("args", [
    (float("nan"), 240.0, MIDX, H, 1.0),
    (400.0, float("inf"), MIDX, H, 1.0),
    (400.0, 240.0, 0.0, H, 1.0),
    (400.0, 240.0, MIDX, 0.0, 1.0),
    (400.0, -1.0, MIDX, H, 1.0),
    (400.0, H + 1.0, MIDX, H, 1.0),
    (400.0, 240.0, MIDX, H, -1.0),
    ("x", 240.0, MIDX, H, 1.0),
])
def test_bad_law_input_raises(args) -> None:
    with pytest.raises(ControlInputError):
        lane_offset_angle(*args)


def test_control_input_error_is_a_value_error() -> None:
    assert issubclass(ControlInputError, ValueError)


# ------------------------------------------------------------------ clamps and ratio

def test_clamp_road_wheel_angle_both_sides() -> None:
    lim = math.radians(37.0)
    assert clamp_road_wheel_angle(1.0, lim) == pytest.approx(lim)
    assert clamp_road_wheel_angle(-1.0, lim) == pytest.approx(-lim)
    assert clamp_road_wheel_angle(0.1, lim) == 0.1


def test_clamp_with_zero_limit_is_straight() -> None:
    assert clamp_road_wheel_angle(0.3, 0.0) == 0.0


def test_clamp_rejects_nan_and_negative_limit() -> None:
    with pytest.raises(ControlInputError):
        clamp_road_wheel_angle(float("nan"), 0.5)
    with pytest.raises(ControlInputError):
        clamp_road_wheel_angle(0.1, -0.5)


def test_steering_ratio_multiplies_road_wheel_angle() -> None:
    assert road_to_steering_wheel_angle(0.1, 16.2) == pytest.approx(1.62)
    assert road_to_steering_wheel_angle(-0.1, 16.2) == pytest.approx(-1.62)


def test_steering_wheel_angle_clamped_to_angle_max() -> None:
    assert road_to_steering_wheel_angle(1.0, 30.0) == law.STEERING_ANGLE_MAX
    assert road_to_steering_wheel_angle(-1.0, 30.0) == -law.STEERING_ANGLE_MAX


def test_actor_limit_fits_within_angle_max() -> None:
    # 37 deg * 16.2 = 599.4 deg = 10.46 rad < 10.5 rad: the ACTor's full lock is reachable.
    lim = max_road_wheel_angle(math.radians(37.0), 16.2)
    assert lim == pytest.approx(math.radians(37.0))
    assert road_to_steering_wheel_angle(lim, 16.2) < law.STEERING_ANGLE_MAX


def test_effective_limit_shrinks_when_ratio_would_exceed_angle_max() -> None:
    lim = max_road_wheel_angle(math.radians(60.0), 30.0)
    assert lim == pytest.approx(law.STEERING_ANGLE_MAX / 30.0)


def test_steering_wheel_velocity_in_radians_capped() -> None:
    assert steering_wheel_velocity(300.0) == pytest.approx(math.radians(300.0))
    assert steering_wheel_velocity(1100.0) == law.STEERING_VELOCITY_MAX  # 1100 deg/s = 19.2 rad/s > 17.5
    with pytest.raises(ControlInputError):
        steering_wheel_velocity(0.0)


# ------------------------------------------------------------------ rate limit

def test_rate_limit_caps_the_step() -> None:
    assert rate_limit(0.0, 1.0, 2.0, 0.1) == pytest.approx(0.2)
    assert rate_limit(0.0, -1.0, 2.0, 0.1) == pytest.approx(-0.2)


def test_rate_limit_reaches_a_near_target() -> None:
    assert rate_limit(0.5, 0.55, 2.0, 0.1) == pytest.approx(0.55)


def test_rate_limit_zero_dt_holds() -> None:
    assert rate_limit(0.3, -0.3, 5.0, 0.0) == 0.3


def test_rate_limit_rejects_bad_arguments() -> None:
    for args in [(0.0, 1.0, -1.0, 0.1), (0.0, 1.0, 1.0, -0.1), (float("nan"), 1.0, 1.0, 0.1),
                 (0.0, 1.0, 1.0, float("inf"))]:
        with pytest.raises(ControlInputError):
            rate_limit(*args)


# ------------------------------------------------------------------ twist (bicycle model)

def test_bicycle_yaw_rate_value_and_sign() -> None:
    yaw = bicycle_yaw_rate(2.0, 0.2, 1.75)
    assert yaw == pytest.approx(2.0 * math.tan(0.2) / 1.75)
    assert bicycle_yaw_rate(2.0, -0.2, 1.75) == pytest.approx(-yaw)  # right steer -> clockwise (negative)


def test_bicycle_yaw_rate_zero_at_standstill_and_gain() -> None:
    assert bicycle_yaw_rate(0.0, 0.3, 1.75) == 0.0
    assert bicycle_yaw_rate(1.0, 0.3, 1.75, gain=2.0) == pytest.approx(2.0 * bicycle_yaw_rate(1.0, 0.3, 1.75))


def test_bicycle_yaw_rate_rejects_zero_wheelbase_and_right_angle() -> None:
    with pytest.raises(ControlInputError):
        bicycle_yaw_rate(1.0, 0.1, 0.0)
    with pytest.raises(ControlInputError):
        bicycle_yaw_rate(1.0, math.pi / 2, 1.75)


# ------------------------------------------------------------------ message field values

def test_steering_cmd_fields_angle_mode_enabled() -> None:
    f = steering_cmd_fields(-1.5, math.radians(300.0), True, count=258)
    assert f.cmd_type == law.STEERING_CMD_ANGLE
    assert f.enable is True
    assert f.steering_wheel_angle_cmd == -1.5
    assert f.steering_wheel_angle_velocity == pytest.approx(math.radians(300.0))
    assert f.count == 2  # uint8 wrap
    assert f.steering_wheel_torque_cmd == 0.0


def test_steering_cmd_fields_clamped_and_reject_zero_velocity() -> None:
    f = steering_cmd_fields(99.0, 99.0, False)
    assert f.steering_wheel_angle_cmd == law.STEERING_ANGLE_MAX
    assert f.steering_wheel_angle_velocity == law.STEERING_VELOCITY_MAX
    with pytest.raises(ControlInputError):
        steering_cmd_fields(0.0, 0.0, True)  # 0 would silently mean "DBW default"


def test_steering_cmd_fields_dict_has_message_field_names() -> None:
    names = set(steering_cmd_fields(0.0, 1.0, True).as_dict())
    assert names == {"steering_wheel_angle_cmd", "steering_wheel_angle_velocity", "steering_wheel_torque_cmd",
                     "cmd_type", "enable", "clear", "ignore", "calibrate", "quiet", "alert", "count"}


def test_ulc_cmd_fields_speed_mode() -> None:
    f = ulc_cmd_fields(2.5, True, 0.5, 1.0)
    assert f.pedals_mode == law.ULC_SPEED_MODE
    assert f.linear_velocity == 2.5
    assert (f.enable_pedals, f.enable_shifting, f.shift_from_park) == (True, True, True)
    assert f.enable_steering is False  # steering goes through SteeringCmd
    assert (f.linear_accel, f.linear_decel) == (0.5, 1.0)


def test_ulc_cmd_fields_disabled_and_rejects_reverse() -> None:
    f = ulc_cmd_fields(0.0, False, 0.5, 1.0)
    assert (f.enable_pedals, f.enable_shifting, f.shift_from_park) == (False, False, False)
    with pytest.raises(ControlInputError):
        ulc_cmd_fields(-1.0, True, 0.5, 1.0)


def test_ulc_cmd_fields_jerk_limits() -> None:
    assert ulc_cmd_fields(0.0, True, 0.5, 3.0).jerk_limit_brake == 0.0  # 0 = the ULC default
    f = ulc_cmd_fields(0.0, True, 0.5, 3.0, jerk_limit_throttle=8.0, jerk_limit_brake=9.0)
    assert (f.jerk_limit_throttle, f.jerk_limit_brake) == (8.0, 9.0)
    for bad in (-1.0, float("nan")):
        with pytest.raises(ControlInputError):
            ulc_cmd_fields(0.0, True, 0.5, 3.0, jerk_limit_brake=bad)


def test_twist_fields() -> None:
    f = twist_fields(1.5, -0.2)
    assert (f.linear_x, f.angular_z) == (1.5, -0.2)
    with pytest.raises(ControlInputError):
        twist_fields(float("nan"), 0.0)
