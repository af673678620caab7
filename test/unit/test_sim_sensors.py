"""sim.sensors: geo-referencing and GPS fixes, IMU noise model and yaw integration, ground truth."""
from __future__ import annotations

import math
import types

import numpy as np
import pytest

from lane_following.sim.geometry import Lane, stadium_centerline
from lane_following.sim.sensors import (GeoReference, GpsModel, GroundTruth, ImuModel, SensorError, haversine_m,
                                        initial_bearing_rad, local_distance_m)
from lane_following.sim.world import Simulator, SimulatorConfig

LOT_H_NORTH = math.radians(45.0)  # lotH.yaml: north_angle: deg(45)


def make_course(lanes, north_angle_rad=LOT_H_NORTH, start=None):
    lanes = {lane.name: lane for lane in lanes}
    return types.SimpleNamespace(name="test", lanes=lanes, start=start or {k: 0.0 for k in lanes},
                                 ground=types.SimpleNamespace(north_angle_rad=north_angle_rad))


def pure_pursuit(sim: Simulator, speed: float, lookahead: float = 4.0) -> None:
    """Test-only driver on the ground truth: pure pursuit to the centreline point ``lookahead`` ahead."""
    st, tr, cfg = sim.state, sim.truth, sim.config
    gx, gy, _ = sim.lane.pose_at(tr.s + lookahead)
    alpha = math.atan2(gy - st.y, gx - st.x) - st.yaw
    delta = math.atan2(2.0 * cfg.wheelbase * math.sin(alpha), math.hypot(gx - st.x, gy - st.y))
    sim.apply_steering_cmd(delta * cfg.steering_ratio, 0.0, True)
    sim.apply_ulc_cmd(speed)


# ------------------------------------------------------------------------------------------ geodesy

def test_north_angle_convention() -> None:
    g = GeoReference(42.47, -83.25, 200.0, north_angle_rad=math.pi / 2)  # map +y is north
    assert g.to_enu(0.0, 10.0) == pytest.approx((0.0, 10.0))
    lot = GeoReference(42.47, -83.25, 200.0, north_angle_rad=LOT_H_NORTH)
    e, n = lot.to_enu(10.0, 0.0)  # map +x points north-east when north is at 45 deg
    assert (e, n) == pytest.approx((10 / math.sqrt(2), 10 / math.sqrt(2)))
    assert math.degrees(lot.map_yaw_to_bearing(0.0)) == pytest.approx(45.0)
    assert math.degrees(lot.map_yaw_to_bearing(math.pi / 2)) == pytest.approx(315.0)


def test_geodetic_round_trip_and_scale() -> None:
    g = GeoReference(42.4721114, -83.2500621, 200.0, LOT_H_NORTH)
    for x, y in [(0.0, 0.0), (35.0, -12.0), (-80.0, 60.0)]:
        lat, lon = g.to_geodetic(x, y)
        assert g.from_geodetic(lat, lon) == pytest.approx((x, y), abs=1e-6)
        assert local_distance_m(42.4721114, -83.2500621, lat, lon) == pytest.approx(math.hypot(x, y), abs=1e-3)
        # The haversine's sphere is a few tenths of a percent off the ellipsoid here.
        assert haversine_m(42.4721114, -83.2500621, lat, lon) == pytest.approx(math.hypot(x, y), rel=5e-3)
    with pytest.raises(SensorError):
        GeoReference(89.5, 0.0)
    with pytest.raises(SensorError):
        GeoReference(float("nan"), 0.0)


def test_gps_100m_eastward_drive_distance_and_bearing() -> None:
    east_yaw = LOT_H_NORTH - math.pi / 2  # map yaw of true east
    start = np.array([5.0, 5.0])
    d = np.array([math.cos(east_yaw), math.sin(east_yaw)])
    lane = Lane("outer", np.vstack([start, start + 200.0 * d]), "ccw", closed=False)
    sim = Simulator(make_course([lane]), config=SimulatorConfig(gps_noise=0.02))
    sim.enable()
    fixes, odo = [], []
    while sim.truth.distance < 110.0:
        sim.apply_steering_cmd(0.0)
        sim.apply_ulc_cmd(5.0)
        sim.step(0.1)  # one fix per step, at the step's end
        new = sim.gps()
        assert len(new) == 1 and new[0].t == pytest.approx(sim.t)
        fixes.append(new[0])
        odo.append(sim.truth.distance)
    i0 = next(i for i, o in enumerate(odo) if o > 2.0)
    i1 = next(i for i, o in enumerate(odo) if o - odo[i0] >= 100.0)
    a, b = fixes[i0], fixes[i1]
    dist = local_distance_m(a.latitude, a.longitude, b.latitude, b.longitude)
    assert dist == pytest.approx(odo[i1] - odo[i0], abs=0.1)  # 0.02 m noise per fix
    assert 99.9 < dist < 101.0
    # The haversine (mean-radius sphere) reads 0.27 % short east-west at this latitude.
    assert haversine_m(a.latitude, a.longitude, b.latitude, b.longitude) == pytest.approx(dist, rel=5e-3)
    assert math.degrees(initial_bearing_rad(a.latitude, a.longitude, b.latitude, b.longitude)) == \
        pytest.approx(90.0, abs=0.1)
    assert b.altitude == pytest.approx(200.0) and len(b.position_covariance) == 9
    # Lot H sits at about 42.47 N, 83.25 W.
    assert a.latitude == pytest.approx(42.472, abs=0.003) and a.longitude == pytest.approx(-83.250, abs=0.003)


def test_gps_noise_statistics() -> None:
    g = GeoReference(42.47, -83.25, 0.0)
    gps = GpsModel(10.0, 0.5, g, np.random.default_rng(3))
    xy = np.array([g.from_geodetic(f.latitude, f.longitude) for f in (gps.sample(0.1 * k, 3.0, 4.0)
                                                                      for k in range(2000))])
    assert np.mean(xy, axis=0) == pytest.approx([3.0, 4.0], abs=0.05)
    assert np.std(xy, axis=0) == pytest.approx([0.5, 0.5], rel=0.08)


# ------------------------------------------------------------------------------------------ IMU

def test_imu_noise_bias_and_quantisation() -> None:
    imu = ImuModel(100.0, 0.002, 0.003, 0.0002, np.random.default_rng(0))
    w = np.array([imu.sample(0.01 * k, 0.1).angular_velocity_z for k in range(5000)])
    q = w / 0.0002
    assert np.allclose(q, np.round(q), atol=1e-6)  # quantised like the real IMU
    assert np.mean(w) == pytest.approx(0.103, abs=2e-4)  # true + bias
    assert np.std(w) == pytest.approx(0.002, rel=0.1)
    with pytest.raises(SensorError):
        ImuModel(0.0, 0.0, 0.0, 0.0, np.random.default_rng(0))


def test_imu_rate_and_standstill_bias() -> None:
    sim = Simulator(make_course([Lane("outer", stadium_centerline(), "ccw")]))
    sim.step(1.0)
    samples = sim.imu()
    assert len(samples) == 100  # 100 Hz
    assert [s.t for s in samples] == pytest.approx([0.01 * (k + 1) for k in range(100)])
    assert np.mean([s.angular_velocity_z for s in samples]) == pytest.approx(sim.config.imu_bias, abs=6e-4)
    assert sim.imu() == []  # drained


@pytest.mark.parametrize("direction,sign", [("ccw", 1.0), ("cw", -1.0)])
def test_imu_integrates_to_two_pi_per_lap(direction, sign) -> None:
    lane = Lane("outer", stadium_centerline(15.0, 7.0, direction), direction)
    sim = Simulator(make_course([lane]))
    sim.enable()
    t_lap = None
    integral = 0.0
    while sim.truth.laps < 1 and sim.t < 120.0:
        pure_pursuit(sim, 2.5)
        sim.step(0.02)
        integral += sum(s.angular_velocity_z for s in sim.imu()) / sim.config.imu_rate
    t_lap = sim.truth.lap_times[0]
    assert sim.truth.laps == 1 and not sim.truth.departed
    # Rectangle rule over the samples; the bias adds bias * lap time.
    assert integral == pytest.approx(sign * 2 * math.pi + sim.config.imu_bias * sim.t, abs=0.03)
    assert integral == pytest.approx(sign * 2 * math.pi, abs=0.25)
    a = sim.config.accel_limit  # standing start: about v / (2 a) lost to the acceleration
    assert t_lap == pytest.approx(lane.length_m / 2.5 + 2.5 / (2 * a), abs=0.5)


def test_sensor_noise_is_deterministic_per_seed() -> None:
    course = make_course([Lane("outer", stadium_centerline(), "ccw")])
    runs = []
    for seed in (4, 4, 5):
        sim = Simulator(course, seed=seed)
        sim.step(0.5)
        runs.append(([s.angular_velocity_z for s in sim.imu()], [(f.latitude, f.longitude) for f in sim.gps()]))
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


# ------------------------------------------------------------------------------------------ ground truth

def test_truth_cte_heading_error_and_departure() -> None:
    lane = Lane("s", [[0.0, 0.0], [100.0, 0.0]], "ccw", width_m=3.0, closed=False)
    gt = GroundTruth(lane, 0.0, wheelbase=1.75, track_width=1.55)
    st = gt.reset((10.0, 0.2, 0.05), 0.0)
    assert st.cte == pytest.approx(0.2) and st.heading_error == pytest.approx(0.05)
    assert st.s == pytest.approx(10.0)
    rl, rr, fl, fr = st.wheel_offsets
    assert rl == pytest.approx(0.2 + 0.775 * math.cos(0.05), abs=1e-9)
    assert rr == pytest.approx(0.2 - 0.775 * math.cos(0.05), abs=1e-9)
    assert fl == pytest.approx(0.2 + 1.75 * math.sin(0.05) + 0.775 * math.cos(0.05), abs=1e-9)
    assert not st.out_of_lane and st.departures == 0
    # Rear axle 0.6 m left of centre: the left rear wheel (0.6 + 0.775 = 1.375 m) is inside 1.5 m...
    st = gt.update((12.0, 0.6, 0.0), 0.1, 2.0)
    assert not st.out_of_lane
    # ...at 0.8 m it is over the boundary (1.575 m): one departure, counted once while it stays out.
    st = gt.update((12.5, 0.8, 0.0), 0.2, 2.5)
    assert st.out_of_lane and st.departures == 1 and st.departed
    st = gt.update((13.0, 0.9, 0.0), 0.3, 3.0)
    assert st.departures == 1
    st = gt.update((13.5, 0.0, 0.0), 0.4, 3.5)
    assert not st.out_of_lane and st.departed
    st = gt.update((14.0, 0.0, 0.6), 0.5, 4.0)  # yawed: the front-left wheel crosses first
    assert st.wheel_offsets[2] > 1.5 and st.out_of_lane and st.departures == 2
    assert st.max_abs_cte == pytest.approx(0.9)
    assert st.distance == 4.0


def test_default_georeference_matches_the_real_course() -> None:
    """The cfg's origin and the north-angle convention put Lot H's map-frame lanes on its GPS waypoints."""
    from pathlib import Path

    yaml = pytest.importorskip("yaml")
    data = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "lot_h"
    if not data.is_dir():
        pytest.skip("../shared/data/lot_h is absent (real data is optional)")
    cfg = SimulatorConfig()
    g = GeoReference(cfg.origin_latitude_deg, cfg.origin_longitude_deg, cfg.origin_altitude, LOT_H_NORTH)
    for name, direction in (("eastbound", "ccw"), ("northbound", "cw")):
        sim_pts = np.array([w[:2] for w in yaml.safe_load((data / "waypoints_sim" / (name + ".yaml")).read_text())
                            ["waypoints"]], float)
        gps_ll = np.array([w[:2] for w in yaml.safe_load((data / "waypoints_gps" / (name + ".yaml")).read_text())
                           ["waypoints"]], float)
        gps_lane = Lane(name, np.array([g.from_geodetic(lat, lon) for lat, lon in gps_ll]), direction)
        p = gps_lane.project(sim_pts[:, 0], sim_pts[:, 1])
        # The GPS points were logged 0.5-0.8 m right of the lane centre: about a metre apart, not tens.
        assert float(np.sqrt(np.mean(np.asarray(p.cte_m) ** 2))) < 1.5, name
