"""ROS-mode trial and latency benchmark, the ROS-free parts (evaluation.attempt, .ros_trial, .latency, .processes).

Bags are written here with rosbags from the repository's own msg/ definitions, with known laps, lap times,
cross-track errors and processing times; no ROS master is involved.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any, List, Optional

import numpy as np
import pytest

from lane_following.evaluation.attempt import AttemptJudge, TruthSample, time_limit_s
from lane_following.evaluation.bagread import BagReadError
from lane_following.evaluation.latency import (
    cpu_percent,
    match_lane_to_steering,
    parse_proc_stat_cpu_s,
    process_cpu_s,
    summarize_ms,
)
from lane_following.evaluation.processes import ManagedProcess, RosModeError, ros_environment
from lane_following.evaluation.ros_trial import RosTrialResult, plan_from_args, score_bag
from lane_following.evaluation.trial import Attempt, TrialError, TrialResult

REPO = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000.0  # s, wall-clock-like stamps as the simulator publishes


def sample(t: float, speed: float = 2.0, cte: float = 0.0, laps: int = 0, lap_times=(), departures: int = 0,
           out_of_lane: bool = False, max_abs_cte: Optional[float] = None) -> TruthSample:
    return TruthSample(t=t, speed=speed, cte=cte, max_abs_cte=abs(cte) if max_abs_cte is None else max_abs_cte,
                       out_of_lane=out_of_lane, departures=departures, laps=laps, lap_times=tuple(lap_times),
                       lap_fraction=0.0, distance=speed * t)


# --------------------------------------------------------------------------- judge

@pytest.fixture
def judge() -> AttemptJudge:
    return AttemptJudge(laps=2, time_limit=100.0, startup_timeout=30.0)


def test_judge_completes_on_the_last_lap(judge: AttemptJudge) -> None:
    assert judge.update(sample(0.0, speed=0.0)) is None
    assert judge.update(sample(1.0, laps=1, lap_times=(40.0,))) is None
    assert judge.update(sample(2.0, laps=2, lap_times=(40.0, 41.0))) == "completed"
    assert judge.end_t == 2.0
    # after the end further samples change nothing
    assert judge.update(sample(3.0, departures=1)) == "completed"


def test_judge_departure_wins_over_laps(judge: AttemptJudge) -> None:
    assert judge.update(sample(0.0, laps=2, departures=1)) == "departure"


def test_judge_out_of_lane_is_a_departure(judge: AttemptJudge) -> None:
    judge.update(sample(0.0))
    assert judge.update(sample(0.1, out_of_lane=True)) == "departure"


def test_judge_stop_counts_only_after_motion_and_after_stop_time(judge: AttemptJudge) -> None:
    for k in range(25):  # 25 s standing at the start: the nodes are still coming up, no stop yet
        assert judge.update(sample(float(k), speed=0.0)) is None
    judge.update(sample(26.0, speed=1.0))
    assert judge.motion_t == 26.0
    assert judge.update(sample(27.0, speed=0.01)) is None
    assert judge.update(sample(29.9, speed=0.01)) is None  # 2.9 s slow: not yet (STOP_TIME = 3 s)
    assert judge.update(sample(30.1, speed=0.01)) == "stopped"


def test_judge_slow_spell_resets_when_moving_again(judge: AttemptJudge) -> None:
    judge.update(sample(0.0, speed=1.0))
    judge.update(sample(1.0, speed=0.0))
    judge.update(sample(3.5, speed=1.0))
    assert judge.update(sample(4.5, speed=0.0)) is None
    assert judge.update(sample(6.0, speed=0.0)) is None


def test_judge_never_moving_is_stopped_after_startup_timeout(judge: AttemptJudge) -> None:
    judge.update(sample(0.0, speed=0.0))
    assert judge.update(sample(29.0, speed=0.0)) is None
    assert judge.update(sample(30.5, speed=0.0)) == "stopped"


def test_judge_time_limit_counts_from_first_motion(judge: AttemptJudge) -> None:
    judge.update(sample(0.0, speed=0.0))
    judge.update(sample(10.0, speed=2.0))
    assert judge.update(sample(109.0)) is None
    assert judge.update(sample(110.5)) == "timeout"


def test_judge_ignores_late_samples(judge: AttemptJudge) -> None:
    judge.update(sample(5.0))
    assert judge.update(sample(4.0, departures=1)) is None
    assert judge.last is not None and judge.last.t == 5.0


def test_judge_progress(judge: AttemptJudge) -> None:
    assert judge.progress() == 0.0
    judge.update(sample(1.0, laps=1))
    assert judge.progress() == pytest.approx(0.5)


@pytest.mark.parametrize("kwargs", [dict(laps=0, time_limit=10.0), dict(laps=1, time_limit=0.0),
                                    dict(laps=1, time_limit=math.nan), dict(laps=1, time_limit=1.0, stop_speed=0.5)])
def test_judge_rejects_bad_settings(kwargs: Any) -> None:
    with pytest.raises(TrialError):
        AttemptJudge(**kwargs)


def test_time_limit_matches_lock_step_formula() -> None:
    assert time_limit_s(5, 100.0, 2.0) == pytest.approx(2.0 * 5 * 100.0 / 2.0 + 20.0)
    with pytest.raises(TrialError):
        time_limit_s(1, 100.0, 0.0)


# --------------------------------------------------------------------------- bags

def _store() -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    for name in ("SimTruth", "LaneCenter", "SteeringCmd"):
        text = (REPO / "msg" / ("%s.msg" % name)).read_text()
        store.register(get_types_from_msg(text, "lane_following/msg/%s" % name))
    return store


def _header(store: Any, t: float) -> Any:
    time_t = store.types["builtin_interfaces/msg/Time"]
    sec = int(t)
    return store.types["std_msgs/msg/Header"](seq=0, stamp=time_t(sec=sec, nanosec=int(round((t - sec) * 1e9))),
                                              frame_id="")


def _truth(store: Any, s: TruthSample) -> Any:
    return store.types["lane_following/msg/SimTruth"](
        header=_header(store, s.t), lane="outer", s=0.0, cte=s.cte, heading_error=0.0, curvature=0.0, speed=s.speed,
        out_of_lane=s.out_of_lane, departures=s.departures, max_abs_cte=s.max_abs_cte, laps=s.laps,
        lap_times=np.array(s.lap_times, np.float64), lap_fraction=s.lap_fraction, distance=s.distance)


def _center(store: Any, t: float, ms: float, status: int = 2, age: float = 0.012) -> Any:
    return store.types["lane_following/msg/LaneCenter"](
        header=_header(store, t), algorithm="dbscan", status=status, cx=330.0, cy=400.0, width=640, height=264,
        midx=320.0, offset=10.0 / 320.0, lookahead=0.2, line_count=0, lines=np.zeros(0, np.float32),
        confidence=1.0, processing_ms=ms, age=age, stale=False)


def write_bag(path: Path, truths: List[TruthSample], centers: List[Any] = (), store: Any = None,
              dbw: List[Any] = (), steering_t: List[float] = ()) -> Path:
    """A bag of SimTruth + LaneCenter (+ dbw_enabled ``(t, bool)`` and SteeringCmd times), stamps = bag times."""
    from rosbags.rosbag1 import Writer

    store = store or _store()
    with Writer(path) as w:
        ct = w.add_connection("/sim/truth", "lane_following/msg/SimTruth", typestore=store)
        cc = w.add_connection("/lane/center", "lane_following/msg/LaneCenter", typestore=store)
        cd = w.add_connection("/vehicle/dbw_enabled", "std_msgs/msg/Bool", typestore=store)
        cs = w.add_connection("/vehicle/steering_cmd", "lane_following/msg/SteeringCmd", typestore=store)
        rows = [(s.t, ct, _truth(store, s), "lane_following/msg/SimTruth") for s in truths]
        rows += [(stamp_of(m), cc, m, "lane_following/msg/LaneCenter") for m in centers]
        rows += [(t, cd, store.types["std_msgs/msg/Bool"](data=on), "std_msgs/msg/Bool") for t, on in dbw]
        steer = store.types["lane_following/msg/SteeringCmd"](
            steering_wheel_angle_cmd=0.1, steering_wheel_angle_velocity=5.0, steering_wheel_torque_cmd=0.0,
            cmd_type=0, enable=True, clear=False, ignore=False, calibrate=False, quiet=False, alert=False, count=0)
        rows += [(t, cs, steer, "lane_following/msg/SteeringCmd") for t in steering_t]
        for t, conn, msg, typ in sorted(rows, key=lambda r: r[0]):
            w.write(conn, int(t * 1e9), store.serialize_ros1(msg, typ))
    return path


def stamp_of(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def two_lap_run(store: Any, end_extra: bool = True):
    """50 Hz truth: 2 s standing, then driving with cte = 0.1 sin; laps at +40 s and +81 s; then a departure
    3 s later that must not count (the attempt ended with the second lap)."""
    truths, centers = [], []
    n = int(90.0 * 50)
    for k in range(n):
        t = T0 + k / 50.0
        rel = k / 50.0
        speed = 0.0 if rel < 2.0 else 2.0
        laps = 0 if rel < 42.0 else (1 if rel < 83.0 else 2)
        lap_times = [40.0, 41.0][:laps]
        dep = 1 if (end_extra and rel >= 86.0) else 0
        truths.append(sample(t, speed=speed, cte=0.1 * math.sin(rel), laps=laps, lap_times=lap_times,
                             departures=dep, max_abs_cte=0.1))
    for k in range(int(90.0 * 30)):  # 30 Hz LaneCenter, processing 5 ms, every 10th 9 ms
        centers.append(_center(store, T0 + k / 30.0 + 0.001, 9.0 if k % 10 == 0 else 5.0))
    return truths, centers


def test_score_bag_two_laps(tmp_path: Path) -> None:
    store = _store()
    truths, centers = two_lap_run(store)
    bag = write_bag(tmp_path / "run.bag", truths, centers, store)
    sc = score_bag(str(bag), laps=2, time_limit=500.0, seed=7, start_s=12.5)
    a = sc.attempt
    assert sc.judged and a.end_reason == "completed" and a.completed
    assert a.laps_completed == 2 and a.lap_times_s == (40.0, 41.0)
    assert a.departures == 0  # the departure after the end is not counted
    assert (a.seed, a.start_s) == (7, 12.5)
    used = [s for s in truths if s.t <= T0 + 83.0 + 1e-9]
    assert sc.truth_messages == len(used)
    assert a.mean_abs_cte_m == pytest.approx(np.mean([abs(s.cte) for s in used]), rel=1e-6)
    assert a.max_abs_cte_m == pytest.approx(0.1, abs=1e-9)
    assert a.top_speed_mps == pytest.approx(2.0)
    assert a.duration_s == pytest.approx(81.0, abs=0.05)  # from the first motion (t = 2 s) to the end (83 s)
    # LaneCenters inside the attempt only; known processing times
    assert sc.lane_center_messages == len(a.frame_ms) == sum(1 for m in centers if stamp_of(m) <= T0 + 83.0)
    assert np.median(a.frame_ms) == pytest.approx(5.0)
    assert max(a.frame_ms) == pytest.approx(9.0)
    assert a.status_counts == {"TWO_LINES": sc.lane_center_messages}
    assert np.median(sc.pipeline_ms) == pytest.approx(12.0, abs=1e-3)


def test_score_bag_departure_ends_attempt(tmp_path: Path) -> None:
    truths = [sample(T0 + k * 0.02, cte=0.0) for k in range(100)]
    truths += [sample(T0 + 2.0 + k * 0.02, cte=1.6, departures=1, out_of_lane=True, max_abs_cte=1.6)
               for k in range(10)]
    sc = score_bag(str(write_bag(tmp_path / "dep.bag", truths)), laps=1, time_limit=100.0)
    assert sc.attempt.end_reason == "departure" and not sc.attempt.completed
    assert sc.attempt.departures == 1
    assert sc.attempt.max_abs_cte_m == pytest.approx(1.6)
    assert sc.truth_messages == 101  # the first departed sample ends it


def test_score_bag_reports_a_dbw_disengagement_and_command_gaps(tmp_path: Path) -> None:
    truths = [sample(T0 + k * 0.02, speed=2.0 if k < 300 else max(0.0, 2.0 - 0.03 * (k - 300))) for k in range(600)]
    steering = [T0 + k * 0.02 for k in range(300)] + [T0 + 6.25 + k * 0.02 for k in range(100)]  # 0.27 s gap
    dbw = [(T0 + 0.5, False), (T0 + 1.0, True), (T0 + 6.1, False)]
    sc = score_bag(str(write_bag(tmp_path / "dbw.bag", truths, dbw=dbw, steering_t=steering)), laps=1,
                   time_limit=100.0)
    assert sc.attempt.end_reason == "stopped"
    assert "DBW disengaged at t 6.1 s" in sc.attempt.end_detail
    assert sc.max_command_gap_s == pytest.approx(0.27, abs=1e-6)
    # engaged throughout: no such note; a bag without commands has no gap
    sc2 = score_bag(str(write_bag(tmp_path / "ok.bag", truths[:100], dbw=[(T0 + 0.1, True)])), laps=1,
                    time_limit=100.0)
    assert "DBW" not in sc2.attempt.end_detail and sc2.max_command_gap_s is None


def test_score_bag_truncated_uses_the_live_reason(tmp_path: Path) -> None:
    truths = [sample(T0 + k * 0.02) for k in range(50)]
    bag = str(write_bag(tmp_path / "cut.bag", truths))
    sc = score_bag(bag, laps=5, time_limit=100.0, end_reason="stopped")
    assert not sc.judged and sc.attempt.end_reason == "stopped"
    assert score_bag(bag, laps=5, time_limit=100.0).attempt.end_reason == "timeout"
    with pytest.raises(TrialError):
        score_bag(bag, laps=5, time_limit=100.0, end_reason="crashed")


def test_score_bag_rejects_nan_truth(tmp_path: Path) -> None:
    truths = [sample(T0), sample(T0 + 0.02, cte=float("nan"))]
    with pytest.raises(RosModeError, match="non-finite"):
        score_bag(str(write_bag(tmp_path / "nan.bag", truths)), laps=1, time_limit=10.0)


def test_score_bag_without_truth(tmp_path: Path) -> None:
    store = _store()
    bag = write_bag(tmp_path / "none.bag", [], [_center(store, T0, 5.0)], store)
    with pytest.raises(RosModeError, match="SimTruth"):
        score_bag(str(bag), laps=1, time_limit=10.0)


def test_score_bag_not_a_bag(tmp_path: Path) -> None:
    p = tmp_path / "junk.bag"
    p.write_bytes(b"#ROSBAG V2.0\n" + os.urandom(200))
    with pytest.raises(BagReadError):
        score_bag(str(p), laps=1, time_limit=10.0)
    with pytest.raises(BagReadError):
        score_bag(str(tmp_path / "missing.bag"), laps=1, time_limit=10.0)


def test_ros_result_has_the_lock_step_keys(tmp_path: Path) -> None:
    store = _store()
    truths, centers = two_lap_run(store)
    sc = score_bag(str(write_bag(tmp_path / "run.bag", truths, centers, store)), laps=2, time_limit=500.0)
    kwargs = dict(algorithm="dbscan", lane="outer", speed=2.0, laps=2, course="lot_h_replica", conditions=(),
                  attempts=1, completed=True, attempt_results=(sc.attempt,), comfort={})
    ros = RosTrialResult(bags=(sc.bag,), pipeline_ms=sc.pipeline_ms, **kwargs).to_dict()
    lock = TrialResult(**kwargs).to_dict()
    assert set(lock) <= set(ros)
    for key in ("algorithm", "lane", "speed", "attempts", "completed", "laps_completed", "lap_times_s",
                "mean_abs_cte_m", "max_abs_cte_m", "frame_ms_p50", "frame_ms_p99"):
        assert ros[key] == lock[key]
    assert ros["mode"] == "ros" and ros["bags"] == [sc.bag]
    assert ros["frame_ms_p50"] == pytest.approx(5.0)
    assert ros["lap_times_s"] == [40.0, 41.0]


def test_truth_sample_from_rospy_style_message() -> None:
    class Stamp:
        secs, nsecs = 12, 500_000_000

    class Header:
        stamp = Stamp()

    class Msg:
        header = Header()
        speed, cte, max_abs_cte, out_of_lane, departures, laps = 1.0, -0.2, 0.3, False, 0, 1
        lap_times, lap_fraction, distance, s, heading_error = [42.0], 0.25, 120.0, 33.0, 0.01

    s = TruthSample.from_msg(Msg())
    assert s.t == pytest.approx(12.5) and s.lap_times == (42.0,) and s.cte == -0.2 and s.s == 33.0


# --------------------------------------------------------------------------- plan

def _args(**kw: Any) -> argparse.Namespace:
    base = dict(algorithm="dbscan", lane="outer", laps=1, speed=None, course="lot_h_replica", condition="",
                attempts=2, seed=3, preset=None, latency_ms=None, json=False, ros=True, record_camera=False,
                bag=None, out="out/x")
    base.update(kw)
    return argparse.Namespace(**base)


def test_plan_defaults_and_bag_names(tmp_path: Path) -> None:
    plan = plan_from_args(_args(lane="inner", out=str(tmp_path), condition="clear, tree_shadows,"))
    assert plan.speed == 1.5 and plan.condition == "tree_shadows"
    assert plan.bag == str(tmp_path / "trial.bag")
    assert plan.bag_path(0) == str(tmp_path / "trial.bag")
    assert plan.bag_path(2) == str(tmp_path / "trial_3.bag")


@pytest.mark.parametrize("kw", [dict(latency_ms=5.0), dict(start_s=10.0), dict(laps=0), dict(attempts=0),
                                dict(lane="middle"),
                                dict(speed=0.0), dict(speed=float("nan")), dict(speed=20.0), dict(bag="x.mcap"),
                                dict(preset="/nonexistent/preset.yaml")])
def test_plan_rejects(kw: Any) -> None:
    with pytest.raises(TrialError):
        plan_from_args(_args(**kw))


# --------------------------------------------------------------------------- latency analysis

def test_match_lane_to_steering_known_pairs() -> None:
    lane_recv = [10.000, 10.033, 10.066, 10.100]
    lane_stamp = [9.990, 10.023, 10.056, 10.090]
    cmd_recv = [9.995, 10.0005, 10.010, 10.0336, 10.050, 10.120]  # none between 10.066 and 10.100
    e2e, ctrl, unmatched = match_lane_to_steering(lane_recv, lane_stamp, cmd_recv)
    assert unmatched == 1
    assert e2e == pytest.approx([10.5, 10.6, 30.0])
    assert ctrl == pytest.approx([0.5, 0.6, 20.0])


def test_match_lane_to_steering_gap_and_errors() -> None:
    _, _, unmatched = match_lane_to_steering([1.0], [0.99], [1.5], max_gap_s=0.1)
    assert unmatched == 1
    with pytest.raises(ValueError):
        match_lane_to_steering([1.0, 2.0], [1.0], [1.5])
    with pytest.raises(ValueError):
        match_lane_to_steering([2.0, 1.0], [1.0, 1.0], [1.5])
    with pytest.raises(ValueError):
        match_lane_to_steering([1.0], [float("nan")], [1.5])


def test_summarize_ms() -> None:
    s = summarize_ms([1.0, 2.0, 3.0, 4.0, float("nan")])
    assert s["n"] == 4 and s["p50"] == 2.5 and s["max"] == 4.0 and s["mean"] == 2.5
    assert summarize_ms([])["p50"] is None


def test_parse_proc_stat_with_spaces_in_the_name() -> None:
    fields = ["S"] + ["0"] * 10 + ["250", "150"] + ["0"] * 30  # state, fields 4..13, utime=250, stime=150
    text = "4242 (python3 (x) y) " + " ".join(fields)
    assert parse_proc_stat_cpu_s(text, clock_ticks=100) == pytest.approx(4.0)
    with pytest.raises(ValueError):
        parse_proc_stat_cpu_s("garbage", clock_ticks=100)
    with pytest.raises(ValueError):
        parse_proc_stat_cpu_s("1 (a) S x y", clock_ticks=100)


def test_process_cpu_of_this_process_grows() -> None:
    before = process_cpu_s(os.getpid())
    t = time.process_time()
    while time.process_time() - t < 0.15:
        sum(i * i for i in range(1000))
    after = process_cpu_s(os.getpid())
    assert after - before >= 0.05
    assert cpu_percent({"me": before}, {"me": after}, 1.0)["me"] == pytest.approx(100.0 * (after - before), abs=0.1)
    with pytest.raises(ProcessLookupError):
        process_cpu_s(2 ** 22 + 12345)
    with pytest.raises(ValueError):
        cpu_percent({}, {}, 0.0)


# --------------------------------------------------------------------------- processes

def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purpose
        with open("/proc/%d/stat" % pid) as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_managed_process_stops_its_whole_group(tmp_path: Path) -> None:
    pidfile = tmp_path / "child.pid"
    # A parent that ignores SIGINT (escalation needed) with a grandchild that must not survive it.
    script = ("import os, signal, subprocess, sys, time\n"
              "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
              "c = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
              "open(sys.argv[1], 'w').write(str(c.pid))\n"
              "time.sleep(60)\n")
    proc = ManagedProcess("holder", [sys.executable, "-c", script, str(pidfile)], os.environ,
                          log_path=str(tmp_path / "holder.log"))
    deadline = time.monotonic() + 10.0
    while not (pidfile.exists() and pidfile.read_text()) and time.monotonic() < deadline:
        time.sleep(0.05)
    child = int(pidfile.read_text())
    assert proc.poll() is None and _alive(child)
    assert os.getpgid(proc.pid) == proc.pid  # its own group, so a terminal Ctrl-C does not reach it directly
    t = time.monotonic()
    code = proc.stop(grace_s=0.5)
    assert code == -signal.SIGTERM
    assert time.monotonic() - t < 8.0
    time.sleep(0.1)
    assert not _alive(child)


def test_managed_process_waits_for_a_child_still_closing(tmp_path: Path) -> None:
    """Like ``rosbag record``'s wrapper: the leader exits at once on SIGINT, its child needs a moment to finish
    (closing a bag); stop() must let the child finish rather than kill it when the leader is gone."""
    done = tmp_path / "closed"
    ready = tmp_path / "ready"
    child = ("import signal, sys, time\n"
             "def bye(*a):\n"
             "    time.sleep(0.8)\n"
             "    open(sys.argv[1], 'w').write('ok')\n"
             "    sys.exit(0)\n"
             "signal.signal(signal.SIGINT, bye)\n"
             "open(sys.argv[2], 'w').write('ready')\n"
             "time.sleep(60)\n")
    leader = ("import subprocess, sys, time\n"
              "subprocess.Popen([sys.executable, '-c', sys.argv[1], sys.argv[2], sys.argv[3]])\n"
              "time.sleep(60)\n")
    proc = ManagedProcess("wrapper", [sys.executable, "-c", leader, child, str(done), str(ready)], os.environ)
    deadline = time.monotonic() + 10.0
    while not ready.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ready.exists()
    proc.stop(grace_s=5.0)
    assert done.exists() and done.read_text() == "ok"


def test_ros_environment_keeps_a_ready_environment(tmp_path: Path) -> None:
    pkg = tmp_path / "ws" / "lane_following"
    pkg.mkdir(parents=True)
    (pkg / "package.xml").write_text("<package/>")
    env = {"ROS_PACKAGE_PATH": str(tmp_path / "ws"), "PATH": "/usr/bin", "MARK": "1"}
    assert ros_environment(env) == env


def test_attempt_type_is_the_lock_step_one(tmp_path: Path) -> None:
    truths = [sample(T0 + k * 0.02) for k in range(10)]
    assert isinstance(score_bag(str(write_bag(tmp_path / "a.bag", truths)), laps=1, time_limit=10.0).attempt, Attempt)


# --------------------------------------------------------------------------- lanefollow bench-latency

def _step(p50: float, mx: float, missed: int = 0) -> Any:
    return {"mode": "step", "steps": 10, "responded": 10 - missed, "missed": missed,
            "step_ms": {"n": 10, "p50": p50, "p99": mx, "max": mx, "mean": p50}, "cpu_percent": {"lane_detector": 9.0}}


def test_bench_latency_table_judges_the_target() -> None:
    from lane_following.cli.cmd_latency import format_tables

    text = format_tables({"dbscan": {"step": _step(7.5, 19.0)}, "kmeans": {"step": _step(8.5, 12.0)},
                          "lsrl": {"step": _step(5.0, 25.0)}, "largest_contour": {"step": _step(5.0, 9.0, missed=1)},
                          "deeplsd": {"step": _step(40.0, 90.0)}, "x": {"loop": {"mode": "loop", "error": "boom"}}})
    latency_table = text.split("\n\n")[0]
    rows = {line.split()[0]: line for line in latency_table.splitlines()[3:]}
    assert rows["dbscan"].rstrip().endswith(" ok")
    assert rows["kmeans"].rstrip().endswith(" over")  # p50 over 8 ms
    assert rows["lsrl"].rstrip().endswith(" over")  # max over 20 ms
    assert rows["largest_contour"].rstrip().endswith(" no response")
    assert rows["deeplsd"].rstrip().endswith(" n/a")  # the target is for the classical detectors
    assert "x loop: boom" in text


def test_bench_latency_cli_is_registered_and_validates() -> None:
    from lane_following.cli.main import build_parser

    args = build_parser().parse_args(["bench-latency", "--algorithms", "dbscan", "--steps", "3", "--json"])
    assert args.algorithms == ["dbscan"] and args.steps == 3 and args.json
    with pytest.raises(ValueError):
        args.func(argparse.Namespace(**dict(vars(args), steps=0)))


def test_bench_latency_fused_rows_sum_the_nodes_they_ran() -> None:
    from lane_following.cli.cmd_latency import FUSED, format_tables

    nodes = _step(7.0, 15.0)
    nodes["cpu_percent"] = {"preprocessor": 9.0, "lane_detector": 8.0, "vehicle_controller": 4.0}
    fused = _step(6.0, 12.0)
    fused["cpu_percent"] = {"lane_detector": 14.0, "vehicle_controller": 4.0}  # the preprocessor is inside
    half = _step(6.0, 12.0)
    half["cpu_percent"] = {"lane_detector": 8.0, "vehicle_controller": 4.0}  # two nodes, one not measured
    text = format_tables({"dbscan": {"step": nodes}, "dbscan" + FUSED: {"step": fused}, "kmeans": {"step": half}})
    latency_table, cpu_table = text.split("\n\n")[:2]
    verdicts = {line.rsplit(None, 1)[0].split("  ")[0]: line.split()[-1] for line in latency_table.splitlines()[3:]}
    assert verdicts == {"dbscan": "ok", "dbscan [fused]": "ok", "kmeans": "ok"}
    sums = {}
    for line in cpu_table.splitlines()[3:]:
        label, rest = line[:15].strip(), line[15:].split()
        sums[label] = rest[7]  # sim pre det ctrl step:pre step:det step:ctrl step:sum
    assert sums == {"dbscan": "21.0", "dbscan [fused]": "18.0", "kmeans": "-"}


def test_bench_latency_prints_the_fused_split() -> None:
    from lane_following.cli.cmd_latency import FUSED, format_tables

    fused = _step(6.0, 12.0)
    fused["cpu_percent"] = {"lane_detector": 9.0, "vehicle_controller": 3.0}
    fused["fused_stages"] = {"window_s": 7.0, "frames": 210, "preprocess_percent": 4.5, "preprocess_ms_per_frame": 1.5,
                             "detect_percent": 2.0, "detect_ms_per_frame": 0.667}
    nodes = _step(7.0, 15.0)
    nodes["fused_stages"] = None  # two nodes: no split
    text = format_tables({"kmeans" + FUSED: {"step": fused}, "kmeans": {"step": nodes}})
    split = text.split("\n\n")[2].splitlines()
    assert split[0].startswith("Fused node split")
    rows = [line.split() for line in split[3:]]
    assert rows == [["kmeans", "[fused]", "step", "4.5", "2.0", "2.5", "1.50/0.67"]]  # rest = 9 - 4.5 - 2


def test_bench_latency_layout_option() -> None:
    from lane_following.cli.main import build_parser

    args = build_parser().parse_args(["bench-latency", "--layout", "both"])
    assert args.layout == "both"
    assert build_parser().parse_args(["bench-latency"]).layout == "nodes"
