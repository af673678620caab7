"""The original REU code's control laws (issue 15): the Twist law and LSRL's angle law with its dead-band."""
from __future__ import annotations

import math

import pytest

from lane_following.control.controller import VehicleControllerConfig, VehicleControllerCore
from lane_following.control.reu import LSRL_DEAD_BAND, ReuLawError, lsrl_reu_steering, reu_twist_yaw_rate
from lane_following.detectors.base import LaneEstimate, LaneStatus
from lane_following.params import ConfigError

W, H = 640, 480


# ------------------------------------------------------------------ the Twist law

def test_issue_example_gives_0_38_rad_per_s() -> None:
    # x = -0.2 (centre left of the image centre), y = 0.5: the original gives 0.38 rad/s (turn left).
    assert reu_twist_yaw_rate(-0.2, 0.5, 1.0) == pytest.approx(0.38, abs=0.01)
    assert reu_twist_yaw_rate(-0.2, 0.5, 1.0) == pytest.approx(math.atan(0.4))


def test_twist_law_is_odd_and_scales_with_the_multiplier() -> None:
    assert reu_twist_yaw_rate(0.2, 0.5, 1.0) == pytest.approx(-reu_twist_yaw_rate(-0.2, 0.5, 1.0))
    assert reu_twist_yaw_rate(0.3, 0.4, 2.0) == pytest.approx(2.0 * reu_twist_yaw_rate(0.3, 0.4, 1.0))
    assert reu_twist_yaw_rate(0.0, 0.7, 1.5) == 0.0


@pytest.mark.parametrize("args", [(float("nan"), 0.5, 1.0), (0.1, float("inf"), 1.0), (0.1, 0.5, -1.0)])
def test_twist_law_refuses_bad_input(args) -> None:
    with pytest.raises(ReuLawError):
        reu_twist_yaw_rate(*args)


def _estimate(x: float, y: float) -> LaneEstimate:
    """A TWO_LINES estimate whose LaneCenter.offset / lookahead are (x, y)."""
    midx = W / 2.0
    return LaneEstimate(LaneStatus.TWO_LINES, midx + x * midx, H - y * H, W, H, confidence=1.0)


def _twist(config: VehicleControllerConfig, x: float, y: float):
    core = VehicleControllerCore(config)
    cmd = None
    for i in range(90):  # 3 s at 30 Hz: ours is rate-limited (18.5 deg/s of road-wheel angle)
        cmd = core.on_lane_center(_estimate(x, y), i / 30.0, i / 30.0)
    assert cmd is not None and cmd.ok
    return cmd.twist()


def test_controller_twist_law_reu_against_ours_at_2_mps() -> None:
    base = VehicleControllerConfig(drive_on=True, mode="twist", speed=2.0, speed_limit=3.0)
    reu = _twist(base.replace(twist_law="reu"), -0.2, 0.5)
    ours = _twist(base, -0.2, 0.5)
    assert reu.linear_x == ours.linear_x == 2.0
    assert reu.angular_z == pytest.approx(0.381, abs=0.001)
    # ours: the same angle through the bicycle model at 2 m/s, 1.75 m wheelbase (the issue's 0.46)
    assert ours.angular_z == pytest.approx(2.0 * math.tan(math.atan(0.4)) / 1.75, abs=1e-6)
    assert ours.angular_z == pytest.approx(0.457, abs=0.001)


def test_controller_twist_law_reu_independent_of_speed_and_uses_multiplier() -> None:
    base = VehicleControllerConfig(drive_on=True, mode="twist", twist_law="reu", speed_limit=5.0)
    slow = _twist(base.replace(speed=0.5), 0.3, 0.6)
    fast = _twist(base.replace(speed=4.0, twist_multiplier=2.0), 0.3, 0.6)
    assert slow.angular_z == pytest.approx(-math.atan2(0.3, 0.6))
    assert fast.angular_z == pytest.approx(2.0 * slow.angular_z)


def test_controller_twist_law_reu_stopped_gives_no_yaw_rate() -> None:
    core = VehicleControllerCore(VehicleControllerConfig(drive_on=False, mode="twist", twist_law="reu"))
    cmd = core.on_lane_center(_estimate(-0.5, 0.5), 0.0, 0.0)
    assert cmd.speed_mps == 0.0 and cmd.twist().angular_z == 0.0


def test_twist_law_is_checked() -> None:
    with pytest.raises(ConfigError):
        VehicleControllerConfig(twist_law="bicycle_ish")
    assert VehicleControllerConfig().twist_law == "ours"  # today's default stays


def test_ulc_limits_may_be_zero_the_ulc_default() -> None:
    core = VehicleControllerCore(VehicleControllerConfig(drive_on=True, accel_limit=0.0, decel_limit=0.0))
    ulc = core.on_lane_center(_estimate(0.0, 0.5), 0.0, 0.0).ulc_cmd()
    assert (ulc.linear_accel, ulc.linear_decel) == (0.0, 0.0)


# ------------------------------------------------------------------ LSRL's angle law

def test_lsrl_angle_law_scale_and_clamp() -> None:
    assert lsrl_reu_steering(9.0, 0.0) == pytest.approx(9.0 / 2.0 * 8.0 / 180.0)  # 0.2
    assert lsrl_reu_steering(-9.0, 0.0) == pytest.approx(-0.2)
    assert lsrl_reu_steering(90.0) == 1.0 and lsrl_reu_steering(-200.0) == -1.0


def test_lsrl_angle_law_dead_band() -> None:
    # 0.15 corresponds to 6.75 deg: below it the original drove straight.
    assert LSRL_DEAD_BAND == 0.15
    assert lsrl_reu_steering(6.7) == 0.0 and lsrl_reu_steering(-6.7) == 0.0
    assert lsrl_reu_steering(6.8) == pytest.approx(6.8 * 8.0 / 360.0)
    assert lsrl_reu_steering(-6.8) == pytest.approx(-6.8 * 8.0 / 360.0)
    assert lsrl_reu_steering(3.0, dead_band=0.0) == pytest.approx(3.0 * 8.0 / 360.0)


@pytest.mark.parametrize("args", [(float("nan"), 0.15), (1.0, -0.1), (1.0, float("inf"))])
def test_lsrl_angle_law_refuses_bad_input(args) -> None:
    with pytest.raises(ReuLawError):
        lsrl_reu_steering(*args)


# ------------------------------------------------------------------ LSRL's angle law in the detector

def _lsrl(config: dict, scene):
    import detector_frames as F
    from lane_following.detectors import create

    det = create("lsrl", config)
    for _ in range(3):
        est = det.detect(F.lane_mask(scene)).estimate
    return est


def test_lsrl_detector_reu_angle_law_dead_band_keeps_a_centred_lane_straight() -> None:
    import detector_frames as F

    # A lane offset a little to the left: the centre law reports it left of midx, the REU law's dead-band
    # reports exactly midx (straight ahead).
    scene = F.LaneScene(lateral_m=0.2)
    centre = _lsrl({}, scene)
    reu = _lsrl({"angle_law": "reu"}, scene)
    assert centre.status == reu.status == LaneStatus.TWO_LINES
    assert centre.cx < centre.midx - 3.0
    assert reu.cx == reu.midx and reu.cy == centre.cy
    # Without the dead-band the same frame steers left by a small s: 0 < -offset < dead_band.
    no_band = _lsrl({"angle_law": "reu", "dead_band": 0.0}, scene)
    assert -0.15 < no_band.offset < 0.0


def test_lsrl_detector_reu_angle_law_outside_the_dead_band_steers_by_s() -> None:
    import detector_frames as F

    scene = F.LaneScene(lateral_m=-0.6, heading_rad=math.radians(5.0))  # lane well to the right
    reu = _lsrl({"angle_law": "reu"}, scene)
    assert reu.has_center
    assert 0.15 <= reu.offset <= 1.0  # steers right, by at least the dead-band, at most the clamp
    # s = deg * 8 / 360 exactly: the reported offset is a value of the law, never between 0 and the band.
    deg = reu.offset * 360.0 / 8.0
    assert lsrl_reu_steering(deg) == pytest.approx(reu.offset)
