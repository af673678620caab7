"""sim.world: the lock-step Simulator (laps without departure, determinism, sampling, config bounds)."""
from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest

from lane_following.params import ConfigError
from lane_following.sim.geometry import Lane, stadium_centerline
from lane_following.sim.world import Simulator, SimulatorConfig, SimulatorError


def stadium_course(north_angle_rad: float = math.radians(45.0)):
    lanes = {"outer": Lane("outer", stadium_centerline(20.0, 8.0, "ccw"), "ccw"),
             "inner": Lane("inner", stadium_centerline(20.0, 5.0, "cw"), "cw")}
    return types.SimpleNamespace(name="stadium", lanes=lanes, start={"outer": 0.0, "inner": 0.0},
                                 ground=types.SimpleNamespace(north_angle_rad=north_angle_rad))


@pytest.fixture(scope="module")
def lot_h():
    course = pytest.importorskip("lane_following.sim.course")
    return course.lot_h_replica()


def pursuit_angle(sim: Simulator, lookahead: float) -> float:
    """Test-only driver on the ground truth: pure-pursuit road-wheel angle (rad) to the centreline."""
    st, cfg = sim.state, sim.config
    gx, gy, _ = sim.lane.pose_at(sim.truth.s + lookahead)
    alpha = math.atan2(gy - st.y, gx - st.x) - st.yaw
    return math.atan2(2.0 * cfg.wheelbase * math.sin(alpha), math.hypot(gx - st.x, gy - st.y))


def drive_laps(sim: Simulator, laps: int, speed: float, dt: float = 0.02, lookahead: float = 4.0,
               t_max: float = 400.0) -> None:
    sim.enable()
    while sim.truth.laps < laps and sim.t < t_max:
        sim.apply_steering_cmd(pursuit_angle(sim, lookahead) * sim.config.steering_ratio, 0.0, True)
        sim.apply_ulc_cmd(speed)
        sim.step(dt)


# ------------------------------------------------------------------------------------------ laps

@pytest.mark.parametrize("lane,speed", [("outer", 2.0), ("inner", 1.5)])
def test_pure_pursuit_completes_stadium_laps_without_departure(lane, speed) -> None:
    sim = Simulator(stadium_course(), lane=lane)
    drive_laps(sim, 2, speed)
    tr = sim.truth
    assert tr.laps == 2 and not tr.departed
    assert tr.max_abs_cte < 0.5
    L = sim.lane.length_m
    assert tr.lap_times[1] == pytest.approx(L / speed, rel=0.01)  # flying lap at constant speed
    assert tr.distance == pytest.approx(2 * L, rel=0.02)  # the rear axle cuts the corners a little
    assert sim.state.dbw_enabled


@pytest.mark.parametrize("lane,speed", [("outer", 2.0), ("inner", 1.5)])  # the paper's speeds
def test_pure_pursuit_completes_a_lot_h_replica_lap(lot_h, lane, speed) -> None:
    sim = Simulator(lot_h, lane=lane)
    drive_laps(sim, 1, speed, lookahead=3.0)
    tr = sim.truth
    assert tr.laps == 1 and not tr.departed, (tr.laps, tr.departures, tr.max_abs_cte)
    assert tr.lap_times[0] == pytest.approx(sim.lane.length_m / speed, rel=0.06)


def test_twist_driver_completes_a_lap() -> None:
    sim = Simulator(stadium_course())
    sim.enable()
    v = 2.0
    while sim.truth.laps < 1 and sim.t < 200.0:
        # Yaw rate of the pure-pursuit arc: v * 2 sin(alpha) / lookahead distance.
        delta = pursuit_angle(sim, 4.0)
        sim.apply_twist(v, v * math.tan(delta) / sim.config.wheelbase)
        sim.step(0.02)
    assert sim.truth.laps == 1 and not sim.truth.departed


def test_unattended_vehicle_departs_and_stops() -> None:
    sim = Simulator(stadium_course())
    sim.enable()
    for _ in range(300):  # straight ahead at 3 m/s: leaves the lane in the first curve
        sim.apply_steering_cmd(0.0)
        sim.apply_ulc_cmd(3.0)
        sim.step(0.05)
    assert sim.truth.departed and sim.truth.out_of_lane
    for _ in range(100):  # commands stop: the DBW disengages and the vehicle brakes to a stop
        sim.step(0.05)
    assert not sim.state.dbw_enabled and sim.state.speed == 0.0 and sim.steering_report().timeout


# ------------------------------------------------------------------------------------------ lock-step

def run_scripted(seed: int, dt: float = 0.03):
    sim = Simulator(stadium_course(), seed=seed)
    sim.enable()
    imu, gps, truth = [], [], []
    for k in range(200):
        sim.apply_steering_cmd(1.5 * math.sin(0.05 * k))
        sim.apply_ulc_cmd(2.0)
        truth.append(sim.step(dt))
        imu += sim.imu()
        gps += sim.gps()
    return sim, imu, gps, truth


def test_deterministic_for_a_seed() -> None:
    a = run_scripted(7)
    b = run_scripted(7)
    c = run_scripted(8)
    assert a[1] == b[1] and a[2] == b[2] and a[3] == b[3]
    assert a[1] != c[1]
    assert a[3] == c[3]  # the noise does not touch the physics


def test_samples_on_a_fixed_grid_for_any_step() -> None:
    sim, imu, gps, _ = run_scripted(0, dt=0.037)
    t_end = 200 * 0.037
    assert sim.t == pytest.approx(t_end)
    assert len(imu) == int(t_end * 100 + 1e-9) and len(gps) == int(t_end * 10 + 1e-9)
    np.testing.assert_allclose([s.t for s in imu], 0.01 * np.arange(1, len(imu) + 1), atol=1e-9)
    np.testing.assert_allclose([f.t for f in gps], 0.1 * np.arange(1, len(gps) + 1), atol=1e-9)


def test_imu_reads_the_yaw_rate_of_that_instant() -> None:
    cfg = SimulatorConfig(imu_noise=0.0, imu_bias=0.0, imu_quantum=0.0)
    sim = Simulator(stadium_course(), config=cfg)
    sim.enable()
    for _ in range(50):
        sim.apply_steering_cmd(2.0)
        sim.apply_ulc_cmd(2.0)
        sim.step(0.01)
    assert sim.imu()[-1].angular_velocity_z == pytest.approx(sim.state.yaw_rate, abs=1e-12)


def test_reset_restores_the_start() -> None:
    sim = Simulator(stadium_course(), config=SimulatorConfig(start_s=12.0))
    x0, y0, yaw0 = sim.lane.pose_at(12.0)
    assert sim.state.pose == pytest.approx((x0, y0, yaw0))
    assert sim.truth.s == pytest.approx(12.0, abs=1e-6) and sim.truth.lap_fraction == pytest.approx(
        12.0 / sim.lane.length_m, abs=1e-6)
    drive_laps(sim, 1, 2.5)
    assert sim.truth.laps == 1
    sim.reset(30.0)
    st, tr = sim.state, sim.truth
    assert st.t == 0.0 and st.speed == 0.0 and not st.dbw_enabled
    assert st.pose == pytest.approx(sim.lane.pose_at(30.0))
    assert tr.laps == 0 and tr.distance == 0.0 and tr.departures == 0
    assert sim.imu() == [] and sim.gps() == []


def test_bad_scenarios_raise() -> None:
    course = stadium_course()
    with pytest.raises(SimulatorError, match="no lane"):
        Simulator(course, lane="middle")
    sim = Simulator(course)
    with pytest.raises(SimulatorError):
        sim.step(-0.1)
    with pytest.raises(SimulatorError):
        sim.step(float("nan"))
    with pytest.raises(SimulatorError):
        sim.reset(float("inf"))
    with pytest.raises(ValueError):
        sim.apply_ulc_cmd(float("nan"))


# ------------------------------------------------------------------------------------------ config

def test_config_combinations_are_checked() -> None:
    with pytest.raises(ConfigError):
        SimulatorConfig(default_steering_wheel_velocity=10.0, max_steering_wheel_velocity=5.0)
    with pytest.raises(ConfigError):
        SimulatorConfig(accel_limit=4.0, max_accel=2.0)
    with pytest.raises(ConfigError):
        SimulatorConfig(decel_limit=7.0, max_decel=2.0)
    with pytest.raises(ConfigError):
        SimulatorConfig(lane="Middle lane")  # not a lane name; whether the course has it is the Simulator's check
    with pytest.raises(ConfigError):
        SimulatorConfig(conditions="sunny, Tree Shadows")
    with pytest.raises(ConfigError):
        SimulatorConfig(wheelbase=0.1)
    assert SimulatorConfig(conditions=" sunny,puddles ,, clear").condition_names == ("sunny", "puddles")


def _bound_configs():
    for f in dataclasses.fields(SimulatorConfig):
        lo, hi = f.metadata.get("min"), f.metadata.get("max")
        if lo is None:
            continue
        for value in (lo, hi):
            kw = {f.name: value}
            # Keep the combination checks satisfied at the bound under test.
            if f.name == "max_steering_wheel_velocity":
                kw["default_steering_wheel_velocity"] = min(value, 8.7)
            if f.name == "default_steering_wheel_velocity":
                kw["max_steering_wheel_velocity"] = max(value, 8.7)
            if f.name == "max_accel":
                kw["accel_limit"] = min(value, 1.0)
            if f.name == "accel_limit":
                kw["max_accel"] = max(value, 3.0)
            if f.name == "max_decel":
                kw["decel_limit"] = min(value, 1.5)
            if f.name == "decel_limit":
                kw["max_decel"] = max(value, 5.0)
            yield "%s=%r" % (f.name, value), SimulatorConfig(**kw)


@pytest.mark.parametrize("name,cfg", list(_bound_configs()), ids=lambda v: v if isinstance(v, str) else "")
def test_every_cfg_bound_runs(name, cfg) -> None:
    sim = Simulator(stadium_course(), config=cfg)
    sim.enable()
    for k in range(25):
        sim.apply_steering_cmd(3.0 * math.sin(0.3 * k), 0.0)
        sim.apply_ulc_cmd(3.0)
        sim.step(0.02)
    sim.apply_twist(1.0, 0.5)
    sim.step(0.02)
    st, tr = sim.state, sim.truth
    assert all(math.isfinite(v) for v in (st.x, st.y, st.yaw, st.speed, st.accel, tr.cte, tr.heading_error))
    imu, gps = sim.imu(), sim.gps()
    assert len(imu) == int(sim.t * cfg.imu_rate + 1e-9) and len(gps) == int(sim.t * cfg.gps_rate + 1e-9)
    assert all(math.isfinite(s.angular_velocity_z) for s in imu)
    assert all(math.isfinite(f.latitude) and math.isfinite(f.longitude) for f in gps)


# ------------------------------------------------------------------------------------------ rendering

def test_render_frame_and_camera_rate(lot_h) -> None:
    pytest.importorskip("lane_following.sim.camera")
    sim = Simulator(lot_h)
    assert sim.frame_due
    frame = sim.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # a textured road, not a blank image
    assert not sim.frame_due
    sim.step(0.02)
    assert not sim.frame_due
    sim.step(0.02)  # 40 ms > 1/30 s
    assert sim.frame_due
    info = sim.camera_info()
    assert info["width"] == 640 and info["height"] == 480


def test_render_with_conditions(lot_h) -> None:
    pytest.importorskip("lane_following.sim.camera")
    pytest.importorskip("lane_following.sim.conditions")
    clear = Simulator(lot_h)
    wet = Simulator(lot_h, conditions=("puddles", "sun_glare"), seed=3)
    a, b = clear.render(), wet.render()
    assert b.shape == a.shape and b.dtype == np.uint8
    assert np.mean(np.abs(a.astype(int) - b.astype(int))) > 1.0  # the conditions change the image
    again = Simulator(lot_h, conditions=("puddles", "sun_glare"), seed=3).render()
    assert np.array_equal(b, again)  # deterministic per seed



class FakeConditions:
    """Records the world's calls; a strong pitch jolt and a marker pixel make the wiring visible."""

    def __init__(self, pitch: float) -> None:
        self.pitch = pitch
        self.calls = []

    def ground_map(self, ground, lanes=None):
        self.calls.append(("ground_map", sorted(lanes)))
        return ground

    def jolt(self, s_m, t_s):
        self.calls.append(("jolt", s_m, t_s))
        return self.pitch, 0.0

    def apply(self, frame, t_s, s_m):
        self.calls.append(("apply", t_s, s_m))
        out = frame.copy()
        out[0, 0] = (1, 2, 3)
        return out


def test_conditions_model_is_wired_into_rendering(lot_h) -> None:
    pytest.importorskip("lane_following.sim.camera")
    flat, jolted = FakeConditions(0.0), FakeConditions(0.08)
    a = Simulator(lot_h, conditions=flat)
    b = Simulator(lot_h, conditions=jolted)
    for sim in (a, b):
        sim.reset(20.0)
        sim.step(0.1)
    fa, fb = a.render(), b.render()
    assert tuple(fa[0, 0]) == (1, 2, 3) and tuple(fb[0, 0]) == (1, 2, 3)  # apply() ran on the frame
    assert flat.calls[0] == ("ground_map", ["inner", "outer"])
    assert flat.calls[1] == ("jolt", pytest.approx(a.truth.s), pytest.approx(0.1))
    assert flat.calls[2][0] == "apply"
    # A pitch jolt moves the horizon: the frames differ a lot.
    assert np.mean(np.abs(fa.astype(int) - fb.astype(int))) > 5.0
