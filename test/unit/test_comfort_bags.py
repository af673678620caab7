"""Comfort metrics on the paper's real ROS 1 bags (../shared/data/comfort_bags; skipped when absent).

Facts checked come from the data README and from the recordings themselves: about 5 laps on each ~5-lap
run, the driving direction from the yaw (not the file name), the defects (GPS glitch, holds, interleaved IMU
publishers, empty bags, missing topics) reported rather than crashed on, and the authors' CSV export agreeing
with the bag once aligned by timestamps.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Dict

import numpy as np
import pytest

from lane_following.evaluation.bagread import read_bag
from lane_following.evaluation.comfort import ComfortReport, analyze_bag, analyze_signals

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
BAGS = DATA / "comfort_bags"

FIVE_LAP_RUNS = ("largest_contour_northbound_2024-07-13-13-30-43", "dbscan_northbound_2024-07-13-13-51-36",
                 "kmeans_northbound_2024-07-13-14-34-06", "deeplsd_northbound_2024-07-14-14-28-13")


def _need_data() -> None:
    if not BAGS.is_dir() or not list(BAGS.glob("*.bag")):
        pytest.skip("../shared/data/comfort_bags is absent (the paper's real bags are optional)")


@pytest.fixture(scope="module")
def reports() -> Dict[str, ComfortReport]:
    _need_data()
    return {p.stem: analyze_bag(str(p)) for p in sorted(BAGS.glob("*.bag"))}


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``lanefollow comfort --json --plots DIR`` on every real bag, run once."""
    _need_data()
    import contextlib
    import io

    from lane_following.cli.main import main

    out_dir = tmp_path_factory.mktemp("comfort_plots")
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        rc = main(["comfort", "--json", "--plots", str(out_dir)] + [str(p) for p in sorted(BAGS.glob("*.bag"))])
    return rc, json.loads(buf.getvalue()), out_dir


def test_cli_processes_every_bag_without_failure(cli_run) -> None:
    rc, entries, _ = cli_run
    names = sorted(p.stem for p in BAGS.glob("*.bag"))
    assert rc == 0
    assert sorted(e["name"] for e in entries) == names
    assert not any("error" in e for e in entries)
    for e in entries:
        for key in ("laps", "direction", "duration_s", "speed_mean", "speed_std", "yaw_rate_std",
                    "yaw_rate_deriv_rms", "counter_steer_peaks", "per_lap", "quality"):
            assert key in e, (e["name"], key)


@pytest.mark.parametrize("name", FIVE_LAP_RUNS)
def test_five_lap_runs_have_five_clockwise_laps(reports, name) -> None:
    rep = reports[name]
    assert rep.laps == pytest.approx(5.0, abs=0.6)
    assert rep.direction == "cw" and rep.lane == "inner"
    assert len(rep.per_lap) >= 4
    # A lap of the inner lane: about 73 m of GPS distance, about 49-53 s (data README), four corners.
    for lap in rep.per_lap[1:]:
        assert 60.0 < lap.metrics.distance_m < 85.0
        assert 40.0 < lap.metrics.duration_s < 62.0
        assert 3 <= lap.metrics.turn_peaks <= 6
    assert 1.2 < rep.run.speed_mean < 1.6


def test_direction_comes_from_the_data_not_the_name(reports) -> None:
    # Named "northbound" but driven counter-clockwise (the outer lane).
    rep = reports["birdseye_northbound_2024-07-14-14-11-17"]
    assert rep.direction == "ccw" and rep.lane == "outer"
    assert rep.laps > 1.5
    assert reports["lsrl_birds_eye_correctinner"].direction == "cw"


def test_known_defects_are_repaired_and_counted(reports) -> None:
    assert reports["deeplsd_northbound_2024-07-14-14-28-13"].quality.glitches_removed == 1
    inter = reports["birdseye_northbound_2024-07-14-13-53-04"]
    assert inter.quality.imu_streams == 2 and inter.quality.glitches_removed == 1
    assert inter.quality.imu_samples_dropped > 5000
    lc = reports["largest_contour_northbound_2024-07-13-13-30-43"].quality
    assert lc.holds_repaired > 100
    assert reports["kmeans_northbound_2024-07-13-14-34-06"].quality.holds_repaired == 0
    for name in FIVE_LAP_RUNS:
        q = reports[name].quality
        assert q.imu_streams == 1
        assert q.imu_bias is not None and abs(q.imu_bias) < 0.01 and q.imu_bias_source == "standstill"
        assert reports[name].run.speed_std < 0.2  # repaired holds no longer dominate the spread


def test_the_interleaved_bag_keeps_the_driving_stream(reports) -> None:
    rep = reports["birdseye_northbound_2024-07-14-13-53-04"]
    s = rep.series
    # The vehicle stands until ~146 s; its IMU (the stream kept) stays near zero while the other publisher
    # turns (138 s, 143 s), then shows the vehicle's own left turn peaking at ~0.3 rad/s near 152 s.
    stand = (s.t_imu > 100.0) & (s.t_imu < 132.0)
    assert np.max(np.abs(s.wz[stand])) < 0.01
    turn = (s.t_imu > 150.0) & (s.t_imu < 153.0)
    assert np.max(s.wz[turn]) > 0.25
    assert rep.motion_start_s == pytest.approx(146.5, abs=1.0)


def test_empty_and_odd_bags_are_reported(reports) -> None:
    empty = reports["birdseye_northbound_2024-07-14-10-33-24"]
    assert empty.laps is None and any("empty bag" in n for n in empty.quality.notes)
    no_imu = reports["birdseye_northbound_2024-07-14-13-48-47"]
    assert no_imu.quality.imu_source == "none" and any("no IMU" in n for n in no_imu.quality.notes)
    no_vel = reports["lane_follow_comfort_2024-07-12-18-23-56"]
    assert no_vel.quality.speed_source == "none"
    assert any("no GPS fix or velocity topic" in n for n in no_vel.quality.notes)
    robot = reports["lane_follow_comfort_2024-07-12-18-23-45"]
    assert robot.quality.namespace == "/robot1" and robot.laps is None
    nested = reports["1_outer"]
    assert nested.quality.namespace == "/actor2/actor2"
    assert any("all zero" in n for n in nested.quality.notes)
    zero_gps = reports["birdseye_northbound_2024-07-14-10-50-31"]
    assert zero_gps.quality.speed_source == "none" and zero_gps.quality.imu_source == "/actor1/imu"
    assert zero_gps.run.yaw_rate_std is not None  # IMU-only metrics still come out


def test_plots_written_for_every_driving_bag(cli_run) -> None:
    _, entries, out_dir = cli_run
    assert (out_dir / "comparison.png").stat().st_size > 20000
    for e in entries:
        if e["laps"] and e["laps"] > 1:
            for kind in ("speed", "yaw"):
                png = out_dir / ("%s_%s.png" % (e["name"], kind))
                assert png.read_bytes()[:4] == b"\x89PNG", png


def _read_csv(path: Path):
    t, vel, acc, imu = [], [], [], []
    with open(str(path), newline="") as f:
        rows = csv.reader(f)
        header = next(rows)
        for r in rows:
            if r[0]:
                t.append(float(r[0]))
                vel.append(float(r[1]))
                acc.append(float(r[2]))
            if r[3]:
                imu.append(float(r[3]))
    return header, np.array(t), np.array(vel), np.array(acc), np.array(imu)


def test_csv_export_agrees_with_the_bag_by_timestamp() -> None:
    _need_data()
    header, t, vel, acc, imu = _read_csv(BAGS / "csv" / "kmeans_northbound.csv")
    assert header[1].endswith("velocity_data")
    bag = read_bag(str(BAGS / "kmeans_northbound_2024-07-13-14-34-06.bag"))
    # The time column is the velocity topic's receive time: matched by timestamp, the values agree.
    j = np.searchsorted(bag.velocity.t, t)
    j = np.clip(j, 0, bag.velocity.t.size - 1)
    j = np.where(np.abs(bag.velocity.t[j - 1] - t) < np.abs(bag.velocity.t[j] - t), j - 1, j)
    assert np.max(np.abs(bag.velocity.t[j] - t)) < 1e-5
    np.testing.assert_array_equal(vel, bag.velocity.values[j])
    # The recorded acceleration is (v_i - v_{i-1}) / 0.1 s, a fixed step rather than the measured one.
    np.testing.assert_allclose(acc[1:], np.diff(vel) / 0.1, rtol=1e-9, atol=1e-9)
    # The IMU column is every IMU message in order, but row i is NOT at time t_i: by row it disagrees with
    # the IMU at the row's time by about the signal's own spread.
    np.testing.assert_array_equal(imu, bag.imu.values)
    at_time = np.interp(t, bag.imu.t, bag.imu.values)
    assert np.mean(np.abs(imu[:t.size] - at_time)) > 0.05
    # Speed metrics from the CSV's own (time, velocity) pairs equal the bag's.
    from_csv = analyze_signals(t_v=t, v=vel)
    from_bag = analyze_bag(str(BAGS / "kmeans_northbound_2024-07-13-14-34-06.bag"))
    # (the CSV rounds times to ~0.1 us, which moves the motion window by as much)
    assert from_csv.run.speed_mean == pytest.approx(from_bag.run.speed_mean, rel=1e-6)
    assert from_csv.run.accel_rms == pytest.approx(from_bag.run.accel_rms, rel=1e-4)


def test_test_acc_csv_confirms_zero_gps_speed() -> None:
    _need_data()
    rows = np.loadtxt(str(BAGS / "test_acc.csv"), delimiter=",", skiprows=1)
    bag = read_bag(str(BAGS / "birdseye_northbound_2024-07-14-10-50-31.bag"))
    assert rows.shape[0] == bag.acceleration.t.size
    np.testing.assert_allclose(rows[:, 0] * 1e-9, bag.acceleration.t, atol=1e-6)
    assert not np.any(rows[:, 1]) and not np.any(bag.velocity.values)
