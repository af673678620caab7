"""sim.vehicle: kinematic bicycle, steering rate limit and lag, ULC speed loop, DBW enable/timeout, Twist."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lane_following.sim.vehicle import ANGLE_MAX, CMD_ANGLE, Vehicle, VehicleError
from lane_following.sim.world import SimulatorConfig


@pytest.fixture
def cfg() -> SimulatorConfig:
    return SimulatorConfig()


def engaged(cfg: SimulatorConfig, **kw) -> Vehicle:
    veh = Vehicle(cfg, **kw)
    veh.enable()
    return veh


def drive(veh: Vehicle, seconds: float, dt: float, swa: float = None, speed: float = None,
          rate: float = 0.0, record=None) -> None:
    """Send commands every step (keepalive) and step; optionally record states."""
    for _ in range(int(round(seconds / dt))):
        if swa is not None:
            veh.apply_steering_cmd(swa, rate, True)
        if speed is not None:
            veh.apply_ulc_cmd(speed)
        veh.step(dt)
        if record is not None:
            record.append(veh.state)


def fit_circle(xy: np.ndarray):
    """Algebraic (Kasa) circle fit: centre (m) and radius (m)."""
    x, y = xy[:, 0], xy[:, 1]
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    (cx, cy, c), *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    return cx, cy, math.sqrt(c + cx * cx + cy * cy)


# ------------------------------------------------------------------------------------------ kinematics

@pytest.mark.parametrize("dt", [0.005, 0.02, 0.25])
@pytest.mark.parametrize("delta_deg", [5.0, 20.0, -30.0])
def test_constant_steering_gives_bicycle_circle(dt, delta_deg) -> None:
    cfg = SimulatorConfig(dbw_timeout=1.0)  # commands once per step: the keepalive must span dt
    delta = math.radians(delta_deg)
    veh = engaged(cfg)
    drive(veh, 6.0, 0.01, swa=delta * cfg.steering_ratio, speed=2.0)  # settle steering and speed
    st0 = veh.state
    assert st0.road_wheel_angle == pytest.approx(delta, rel=1e-4)
    states = []
    drive(veh, 40.0, dt, swa=delta * cfg.steering_ratio, speed=2.0, record=states)
    xy = np.array([(s.x, s.y) for s in states])
    _, _, r = fit_circle(xy)
    expected = cfg.wheelbase / math.tan(abs(delta))
    assert r == pytest.approx(expected, rel=0.01)
    # Yaw rate agrees with v * tan(delta) / L and turns the right way.
    assert states[-1].yaw_rate == pytest.approx(2.0 * math.tan(delta) / cfg.wheelbase, rel=1e-3)


def test_straight_line_keeps_heading(cfg) -> None:
    veh = engaged(cfg, pose=(1.0, 2.0, 0.5))
    drive(veh, 5.0, 0.02, swa=0.0, speed=3.0)
    st = veh.state
    assert st.yaw == pytest.approx(0.5, abs=1e-12)
    assert math.atan2(st.y - 2.0, st.x - 1.0) == pytest.approx(0.5, abs=1e-9)
    assert math.hypot(st.x - 1.0, st.y - 2.0) == pytest.approx(st.odometer, rel=1e-9)


def test_road_wheel_angle_is_limited(cfg) -> None:
    veh = engaged(cfg)
    drive(veh, 3.0, 0.01, swa=ANGLE_MAX, speed=1.0, rate=17.5)
    assert veh.state.road_wheel_angle == pytest.approx(math.radians(cfg.max_road_wheel_angle_deg), rel=1e-3)
    small = SimulatorConfig(max_road_wheel_angle_deg=10.0)
    veh = engaged(small)
    drive(veh, 3.0, 0.01, swa=-ANGLE_MAX, speed=1.0, rate=17.5)
    assert veh.state.road_wheel_angle == pytest.approx(-math.radians(10.0), rel=1e-3)


# ------------------------------------------------------------------------------------------ steering actuator

@pytest.mark.parametrize("rate", [0.0, 1.0, 5.0, 100.0])
def test_steering_rate_limit_respected(cfg, rate) -> None:
    veh = engaged(cfg)
    states = []
    dt = 0.005
    limit = cfg.default_steering_wheel_velocity if rate == 0 else min(rate, cfg.max_steering_wheel_velocity)
    drive(veh, 6.0 / limit + 1.0, dt, swa=6.0, speed=0.0, rate=rate, record=states)
    swa = np.array([s.steering_wheel_angle for s in states])
    max_rate = np.max(np.abs(np.diff(swa))) / dt
    assert max_rate <= limit * (1 + 1e-9)
    # The limit is reached (not merely respected by a sluggish actuator) unless the lag dominates.
    assert max_rate > 0.6 * min(limit, 6.0 / cfg.steering_lag)
    assert swa[-1] == pytest.approx(6.0, abs=0.05)


def test_steering_lag_first_order(cfg) -> None:
    tau = cfg.steering_lag
    rate = cfg.max_steering_wheel_velocity
    step = 0.2  # rad: ramps in 11 ms, then a pure first-order response
    veh = engaged(cfg)
    states = []
    dt = 0.001
    drive(veh, 0.5, dt, swa=step, rate=rate, record=states)
    T = step / rate
    y_T = rate * (T - tau * (1 - math.exp(-T / tau)))  # lag response to the ramp at its end
    for t_check in (0.05, tau, 0.2, 0.4):
        k = int(round(t_check / dt)) - 1
        expect = step + (y_T - step) * math.exp(-(t_check - T) / tau)
        assert states[k].steering_wheel_angle == pytest.approx(expect, abs=2e-3)
    assert states[int(round(tau / dt)) - 1].steering_wheel_angle == pytest.approx(
        step * (1 - math.exp(-1)), rel=0.05)


def test_zero_lag_follows_rate_limited_reference() -> None:
    cfg = SimulatorConfig(steering_lag=0.0)
    veh = engaged(cfg)
    drive(veh, 0.1, 0.01, swa=3.0, rate=10.0)
    assert veh.state.steering_wheel_angle == pytest.approx(1.0, abs=1e-9)  # 10 rad/s for 0.1 s


# ------------------------------------------------------------------------------------------ speed loop

@pytest.mark.parametrize("target,acc,dec", [(2.0, 0.0, 0.0), (5.0, 0.5, 0.0), (1.5, 2.0, 0.0)])
def test_speed_reaches_set_speed_within_accel_and_jerk_limits(cfg, target, acc, dec) -> None:
    veh = engaged(cfg)
    states = []
    dt = 0.01
    for _ in range(int(30.0 / dt)):
        veh.apply_ulc_cmd(target, acc, dec)
        veh.step(dt)
        states.append(veh.state)
    v = np.array([s.speed for s in states])
    a = np.array([s.accel for s in states])
    a_lim = acc if acc > 0 else cfg.accel_limit
    assert v[-1] == pytest.approx(target, rel=0.005)
    assert np.max(v) <= target * 1.01  # no overshoot worth the name
    assert np.max(a) <= a_lim + 1e-9
    if a_lim <= 1.0:
        assert np.max(a) >= 0.95 * a_lim  # the limit is used, not merely respected
    jerk = np.abs(np.diff(a)) / dt
    assert np.max(jerk) <= cfg.jerk_limit * (1 + 1e-9)
    # The speed integrates the acceleration (m/s).
    assert np.allclose(np.diff(v), 0.5 * (a[1:] + a[:-1]) * dt, atol=1e-9)


def test_deceleration_limit_and_stop(cfg) -> None:
    veh = engaged(cfg, speed=4.0)
    states = []
    for _ in range(1500):
        veh.apply_ulc_cmd(0.0, 0.0, 0.8)
        veh.step(0.01)
        states.append(veh.state)
    a = np.array([s.accel for s in states])
    assert np.min(a) >= -0.8 - 1e-9
    assert np.min(a) < -0.75
    assert states[-1].speed == 0.0 and states[-1].accel == 0.0
    assert min(s.speed for s in states) >= 0.0  # never reverses


def test_ulc_limits_capped_by_vehicle_capability(cfg) -> None:
    veh = engaged(cfg)
    states = []
    drive(veh, 0.0, 0.01)
    for _ in range(500):
        veh.apply_ulc_cmd(10.0, 50.0, 0.0)  # asks for 50 m/s^2
        veh.step(0.01)
        states.append(veh.state)
    assert max(s.accel for s in states) <= cfg.max_accel + 1e-9


def test_pedals_not_driven_coasts(cfg) -> None:
    veh = engaged(cfg, speed=2.0)
    for _ in range(100):
        veh.apply_ulc_cmd(2.0, enable_pedals=False)
        veh.step(0.01)
    assert veh.state.speed < 2.0
    assert veh.state.accel == pytest.approx(-cfg.coast_decel, abs=1e-9)
    assert veh.ulc_report().coasting


# ------------------------------------------------------------------------------------------ DBW

def test_no_motion_while_disabled(cfg) -> None:
    veh = Vehicle(cfg, pose=(3.0, 4.0, 1.0))
    drive(veh, 3.0, 0.01, swa=2.0, speed=2.0)
    st = veh.state
    assert not st.dbw_enabled
    assert (st.x, st.y, st.yaw, st.speed) == (3.0, 4.0, 1.0, 0.0)
    assert st.steering_wheel_angle == 0.0  # steering not driven


def test_enable_disable(cfg) -> None:
    veh = Vehicle(cfg)
    veh.enable()
    assert veh.state.dbw_enabled and veh.steering_report().enabled
    drive(veh, 2.0, 0.01, swa=1.0, speed=2.0)
    assert veh.state.speed > 1.0
    swa = veh.state.steering_wheel_angle
    veh.disable()
    assert not veh.state.dbw_enabled
    states = []
    drive(veh, 4.0, 0.01, swa=-3.0, speed=2.0, record=states)  # commands while disabled are ignored
    assert states[-1].speed == 0.0
    assert all(s.steering_wheel_angle == pytest.approx(swa, abs=1e-12) for s in states)  # held, not driven
    a = np.array([s.accel for s in states])
    assert np.min(a) >= -cfg.disengaged_decel - 1e-9
    assert not states[-1].timeout  # a disable is not a timeout


def test_timeout_disengages_after_100ms(cfg) -> None:
    veh = engaged(cfg)
    drive(veh, 2.0, 0.01, swa=0.5, speed=2.0)  # commands every 10 ms: stays engaged
    assert veh.state.dbw_enabled
    t_last = veh.t
    veh.step(0.09)
    assert veh.state.dbw_enabled  # 90 ms without commands: still fine
    while veh.state.dbw_enabled and veh.t < t_last + 1.0:
        veh.step(0.005)
    assert veh.t - t_last == pytest.approx(cfg.dbw_timeout, abs=0.011)
    st = veh.state
    assert st.timeout and veh.steering_report().timeout and veh.ulc_report().timeout
    # Stays disengaged while commands resume, until the next enable.
    drive(veh, 0.5, 0.01, swa=0.5, speed=2.0)
    assert not veh.state.dbw_enabled
    veh.enable()
    assert veh.state.dbw_enabled and not veh.state.timeout


def test_one_stale_stream_disengages(cfg) -> None:
    veh = engaged(cfg)
    drive(veh, 1.0, 0.01, swa=0.2, speed=1.0)
    for _ in range(30):  # steering continues, the ULC stream stopped
        veh.apply_steering_cmd(0.2)
        veh.step(0.01)
    assert not veh.state.dbw_enabled and veh.state.timeout


def test_enable_without_any_command_times_out(cfg) -> None:
    veh = engaged(cfg)
    veh.step(0.05)
    assert veh.state.dbw_enabled
    veh.step(0.1)
    assert not veh.state.dbw_enabled and veh.state.timeout


def test_longer_timeout_from_cfg() -> None:
    cfg = SimulatorConfig(dbw_timeout=0.5)
    veh = engaged(cfg)
    drive(veh, 0.5, 0.01, swa=0.0, speed=1.0)
    veh.step(0.45)
    assert veh.state.dbw_enabled
    veh.step(0.1)
    assert not veh.state.dbw_enabled


# ------------------------------------------------------------------------------------------ Twist

def test_twist_yaw_rate_is_converted_with_the_bicycle_model(cfg) -> None:
    veh = engaged(cfg)
    for _ in range(1000):
        veh.apply_twist(2.0, 0.4)
        veh.step(0.01)
    st = veh.state
    assert st.speed == pytest.approx(2.0, rel=1e-3)
    assert st.yaw_rate == pytest.approx(0.4, rel=1e-3)
    assert st.road_wheel_angle == pytest.approx(math.atan(cfg.wheelbase * 0.4 / 2.0), rel=1e-3)
    assert veh.ulc_report().steering_enabled


def test_twist_needs_keepalive_and_enable(cfg) -> None:
    veh = Vehicle(cfg)
    for _ in range(100):
        veh.apply_twist(2.0, 0.0)
        veh.step(0.01)
    assert veh.state.speed == 0.0  # twist_requires_enable
    veh.enable()
    for _ in range(100):
        veh.apply_twist(2.0, 0.0)
        veh.step(0.01)
    assert veh.state.speed > 0.5
    veh.step(0.2)
    assert not veh.state.dbw_enabled and veh.state.timeout
    gazelle = Vehicle(SimulatorConfig(twist_requires_enable=False))
    for _ in range(100):
        gazelle.apply_twist(2.0, 0.0)
        gazelle.step(0.01)
    assert gazelle.state.speed > 0.5
    for _ in range(400):  # no more Twists: after the keepalive the vehicle brakes to a stop
        gazelle.step(0.01)
    assert gazelle.state.speed == 0.0


# ------------------------------------------------------------------------------------------ bad input, reports

@pytest.mark.parametrize("call", [
    lambda v: v.apply_steering_cmd(float("nan")),
    lambda v: v.apply_steering_cmd(0.1, -1.0),
    lambda v: v.apply_ulc_cmd(-1.0),
    lambda v: v.apply_ulc_cmd(1.0, float("inf")),
    lambda v: v.apply_twist(float("nan"), 0.0),
    lambda v: v.apply_twist(-0.5, 0.0),
    lambda v: v.step(-0.01),
    lambda v: v.step(float("nan")),
    lambda v: v.reset((0.0, float("nan"), 0.0)),
])
def test_bad_commands_raise(cfg, call) -> None:
    veh = engaged(cfg)
    with pytest.raises(VehicleError):
        call(veh)


def test_reports_mirror_message_fields(cfg) -> None:
    veh = engaged(cfg)
    drive(veh, 1.0, 0.01, swa=1.0, speed=1.0)
    rep = veh.steering_report()
    assert rep.steering_wheel_cmd == pytest.approx(1.0)
    assert rep.steering_wheel_angle == pytest.approx(veh.state.steering_wheel_angle)
    assert rep.steering_wheel_cmd_type == CMD_ANGLE
    assert rep.speed == pytest.approx(veh.state.speed) and rep.enabled and not rep.timeout
    ulc = veh.ulc_report()
    assert ulc.pedals_enabled and ulc.speed_ref == 1.0
    assert ulc.speed_meas == pytest.approx(veh.state.speed)
    assert ulc.max_steering_angle == pytest.approx(
        min(ANGLE_MAX, cfg.steering_ratio * math.radians(cfg.max_road_wheel_angle_deg)))
