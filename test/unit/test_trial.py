"""Lock-step trials (paper section VIII): a working detector completes a lap, one that sees nothing fails.

Fixed latency makes the runs deterministic, so the assertions are exact where they can be.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
import pytest

from lane_following.detectors.base import LaneDetector, LaneEstimate
from lane_following.evaluation.study import StudyPlan, markdown_report, plan_jobs, summarize
from lane_following.evaluation import attempt as attempt_mod
from lane_following.evaluation import trial as trial_mod
from lane_following.evaluation.trial import TrialError, TrialSetup, run_trial
from lane_following.evaluation.trial import trial_summary_row as trial_module_summary
from lane_following.params import ConfigBase, cfg_field
from lane_following.presets import load_preset


class _Blind(LaneDetector):
    """Never sees a line: the controller must stop the car (NO_LINES timeout)."""

    name = "blind"
    Config = ConfigBase

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        return LaneEstimate.none(image.shape[1], image.shape[0]), None


@dataclass(frozen=True)
class _CappedConfig(ConfigBase):
    inference_rate_hz: float = cfg_field(2.0, 0.0, 200.0)


class _CappedBlind(_Blind):
    """:class:`_Blind` with an asynchronous detector's inference cap (DeepLSD's inference_rate_hz)."""

    Config = _CappedConfig


@pytest.fixture(scope="module")
def kmeans_lap():
    setup = TrialSetup(algorithm="kmeans", lane="outer", laps=1, attempts=1, latency_ms=5.0)
    return run_trial(setup, preset=load_preset("kmeans"))


def test_working_detector_completes_a_lap(kmeans_lap) -> None:
    d = kmeans_lap.to_dict()
    assert d["completed"] and d["laps_completed"] == 1 and d["attempts"] == 1
    assert d["end_reason"] == "completed" and d["departures"] == 0
    # ~99 m at 2 m/s plus the start-up: the lap time is the course length over the speed, give or take.
    assert 45.0 < d["lap_times_s"][0] < 60.0
    assert d["max_abs_cte_m"] < 1.5 - 0.775  # the wheels stayed inside the 3 m lane (track 1.55 m)
    assert d["frame_ms_p50"] > 0


def test_trial_comfort_metrics_come_from_the_simulated_imu_and_gps(kmeans_lap) -> None:
    c = kmeans_lap.to_dict()["comfort"]
    assert c["direction"] == "ccw"  # the outer lane is driven counter-clockwise
    assert abs(c["laps"] - 1.0) < 0.15  # integrated yaw ~ 2 pi
    assert abs(c["speed_mean"] - 2.0) < 0.2
    # the printed summary carries the comfort figure the beyond-the-paper targets compare (issue 12)
    row = trial_module_summary(kmeans_lap)
    assert row["yaw_rate_deriv_rms"] == c["yaw_rate_deriv_rms"] and row["yaw_rate_deriv_rms"] > 0.0


def test_blind_detector_fails_every_attempt() -> None:
    setup = TrialSetup(algorithm="blind", lane="inner", laps=1, attempts=2, latency_ms=5.0, record_signals=False)
    res = run_trial(setup, detector_factory=_Blind)
    d = res.to_dict()
    assert not d["completed"] and d["attempts"] == 2
    assert d["laps_completed"] == 0
    assert all(a["end_reason"] == "stopped" for a in d["attempt_log"])
    assert d["status_counts"] == {"NO_LINES": sum(d["status_counts"].values())}


def test_lock_step_attempts_are_ended_by_the_shared_judge(monkeypatch) -> None:
    """Table I rests on one set of rules: the lock-step trial feeds the same AttemptJudge as ROS mode."""
    judges = []

    class Recording(attempt_mod.AttemptJudge):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            judges.append(self)

    monkeypatch.setattr(trial_mod, "AttemptJudge", Recording)
    setup = TrialSetup(algorithm="blind", lane="inner", laps=1, attempts=1, latency_ms=5.0, record_signals=False)
    res = run_trial(setup, detector_factory=_Blind)
    assert len(judges) == 1
    judge, final = judges[0], res.final
    assert judge.end_reason == final.end_reason == "stopped"
    assert judge.end_t == pytest.approx(final.duration_s)
    assert judge.motion_t is not None  # it drove off, then the lane-lost stop held it still for STOP_TIME
    assert judge.end_t - judge._slow_since > attempt_mod.STOP_TIME
    assert judge.startup_timeout == attempt_mod.LOCKSTEP_STARTUP_TIMEOUT_S
    lane_len = trial_mod.make_course("lot_h_replica").lanes["inner"].length_m
    assert judge.time_limit == pytest.approx(attempt_mod.time_limit_s(1, lane_len, 1.5, setup.time_limit_factor))


@pytest.mark.parametrize("rate_hz", [2.0, 0.0])
def test_inference_rate_cap_drops_the_frames_between_starts(rate_hz: float) -> None:
    setup = TrialSetup(algorithm="blind", lane="inner", laps=1, attempts=1, latency_ms=5.0, record_signals=False)
    final = run_trial(setup, detector_factory=lambda: _CappedBlind(_CappedConfig(rate_hz))).final
    processed = len(final.frame_ms)
    assert final.duration_s > 3.0
    if rate_hz:  # one frame every 0.5 s of simulation time
        assert abs(processed - rate_hz * final.duration_s) <= 2, (processed, final.duration_s)
    else:  # every camera frame (the detector takes 5 ms)
        assert processed > 10 * final.duration_s, (processed, final.duration_s)


def test_fixed_latency_trial_is_deterministic() -> None:
    setup = TrialSetup(algorithm="kmeans", lane="inner", laps=1, attempts=1, latency_ms=20.0, record_signals=False,
                       time_limit_factor=0.2)  # a short window is enough to compare two runs
    a = run_trial(setup, preset=load_preset("kmeans")).final
    b = run_trial(setup, preset=load_preset("kmeans")).final
    assert a.duration_s == b.duration_s and a.mean_abs_cte_m == b.mean_abs_cte_m
    assert a.status_counts == b.status_counts


def test_bad_requests_are_rejected() -> None:
    with pytest.raises(TrialError):
        run_trial(TrialSetup(algorithm="kmeans", lane="middle"))
    with pytest.raises(TrialError):
        run_trial(TrialSetup(algorithm="kmeans", laps=0))
    with pytest.raises(TrialError):
        run_trial(TrialSetup(algorithm="kmeans", speed=float("nan")))


def test_study_plan_and_summary_without_running(kmeans_lap) -> None:
    plan = StudyPlan(algorithms=("kmeans",), lanes=("outer",), laps=1, conditions=("tree_shadows",),
                     top_speeds={"outer": (2.0, 2.5, 3.0)})
    kinds = [k for k, _, _ in plan_jobs(plan)]
    assert kinds.count("table") == 1 and kinds.count("condition") == 1
    assert kinds.count("top_speed") == 2  # 2.0 m/s is the Table I run itself
    fake_top = [("top_speed", s, kmeans_lap) for k, s, _ in plan_jobs(plan) if k == "top_speed"]
    summary = summarize([("table", TrialSetup(algorithm="kmeans", lane="outer"), kmeans_lap)] + fake_top, plan)
    assert summary["table"]["kmeans"]["outer"]["completed"]
    assert math.isclose(summary["top_speed"]["kmeans"]["outer"], 3.0)
    md = markdown_report(summary)
    assert "Table I" in md and "| outer | 1 / 1 |" in md


def test_study_seeds_repeat_the_table_cells_and_report_the_spread(kmeans_lap) -> None:
    import dataclasses

    plan = StudyPlan(algorithms=("kmeans",), lanes=("outer",), laps=1, conditions=(), top_speeds={}, seed=4,
                     seeds=3)
    jobs = plan_jobs(plan)
    assert [(k, s.seed) for k, s, _ in jobs] == [("table", 4), ("table_seed", 5), ("table_seed", 6)]
    outcomes = [kmeans_lap, dataclasses.replace(kmeans_lap, attempts=2),
                dataclasses.replace(kmeans_lap, attempts=5, completed=False)]
    summary = summarize([(k, s, r) for (k, s, _), r in zip(jobs, outcomes)], plan)
    st = summary["seeds"]["kmeans"]["outer"]
    assert st["seeds"] == [4, 5, 6] and st["attempts"] == {"1": 1, "2": 1, "failed": 1}
    assert math.isclose(st["completed_share"], 2.0 / 3.0)
    cte = kmeans_lap.to_dict()["mean_abs_cte_m"]
    assert st["mean_abs_cte_m"][0] == pytest.approx(cte) and st["mean_abs_cte_m"][1] == pytest.approx(0.0, abs=1e-12)
    assert summary["table"]["kmeans"]["outer"]["attempts"] == 1  # Table I itself: the first seed
    md = markdown_report(summary)
    assert "over 3 seeds (seed 4 on)" in md and "| kmeans | outer | 1: 1, 2: 1, failed: 1 | 67% |" in md
    assert "## Table I over" not in markdown_report(summarize([(k, s, kmeans_lap) for k, s, _ in jobs[:1]],
                                                   dataclasses.replace(plan, seeds=1)))


def test_every_algorithm_has_a_preset_with_valid_values() -> None:
    from lane_following.control.controller import VehicleControllerConfig
    from lane_following.detectors import DETECTORS
    from lane_following.preprocess import PreprocessConfig

    for name in ("largest_contour", "lsrl", "kmeans", "dbscan", "deeplsd", "birdseye_track"):
        p = load_preset(name)
        assert set(p) <= {"preprocessor", "lane_detector", "vehicle_controller", "simulator"}, name
        PreprocessConfig.from_mapping(p.get("preprocessor", {}))
        VehicleControllerConfig.from_mapping(p.get("vehicle_controller", {}))
        cls = DETECTORS[name]
        unknown = set(p.get("lane_detector", {})) - set(cls.Config.field_names())
        assert not unknown, (name, unknown)
        cls.Config.from_mapping(p.get("lane_detector", {}))


def test_a_lap_on_the_real_lot_h_photo(shared_data) -> None:
    """The real course (drone photo from ../shared/data, our extracted centrelines) in closed loop."""
    from lane_following.sim.world import make_course

    course = make_course("lot_h_real")
    assert abs(course.lanes["outer"].length_m - 99.4) < 3.0 and abs(course.lanes["inner"].length_m - 79.6) < 3.0
    setup = TrialSetup(algorithm="kmeans", lane="outer", laps=1, attempts=1, latency_ms=5.0, course="lot_h_real",
                       record_signals=False)
    d = run_trial(setup, preset=load_preset("kmeans"), course=course).to_dict()
    assert d["completed"] and d["laps_completed"] == 1 and d["departures"] == 0


def test_study_runs_the_grid_with_several_presets_side_by_side(kmeans_lap) -> None:
    import dataclasses

    from lane_following.evaluation.study import variant_plan_rows

    rows = variant_plan_rows(["kmeans", "dbscan"], ["course", "beyond"])
    assert rows == [("kmeans [course]", "kmeans", "course"), ("kmeans [beyond]", "kmeans", "beyond"),
                    ("dbscan [course]", "dbscan", "course"), ("dbscan [beyond]", "dbscan", "beyond")]
    assert variant_plan_rows(["kmeans"], [None]) == [("kmeans", "kmeans", None)]  # one preset: rows as before
    with pytest.raises(ValueError, match="named twice"):
        variant_plan_rows(["kmeans"], ["beyond", "beyond"])
    course, beyond = load_preset("kmeans", "course"), load_preset("kmeans", "beyond")
    plan = StudyPlan(algorithms=("kmeans [course]", "kmeans [beyond]"), lanes=("outer",), laps=1, conditions=(),
                     top_speeds={}, presets={"kmeans [course]": course, "kmeans [beyond]": beyond},
                     row_algorithms={"kmeans [course]": "kmeans", "kmeans [beyond]": "kmeans"})
    jobs = plan_jobs(plan)
    # Each row's trials run the row's algorithm with the row's preset, and stay apart although their setups
    # differ only by the row.
    assert [(s.algorithm, s.row()) for _, s, _ in jobs] == [("kmeans", "kmeans [course]"),
                                                            ("kmeans", "kmeans [beyond]")]
    assert [p for _, _, p in jobs] == [course, beyond] and course != beyond
    assert len({s for _, s, _ in jobs}) == 2
    outcomes = [kmeans_lap, dataclasses.replace(kmeans_lap, attempts=3)]
    summary = summarize([(k, s, r) for (k, s, _), r in zip(jobs, outcomes)], plan)
    assert summary["table"]["kmeans [course]"]["outer"]["attempts"] == 1
    assert summary["table"]["kmeans [beyond]"]["outer"]["attempts"] == 3
    md = markdown_report(summary)
    assert "| lane | kmeans [course] | kmeans [beyond] |" in md
    assert "| outer | 1 / 1 | 3 / 1 |" in md  # the paper's K-Means attempts beside each row


def test_detector_is_warmed_up_on_the_roi_before_its_first_frame() -> None:
    """As the lane detector node does: DeepLSD's first-call costs (model load, timing its network layouts) are
    not charged to the first frame of an attempt (with measured latency they left the car blind at the start)."""
    calls = []

    class _WarmBlind(_Blind):
        def warmup(self, shape: Tuple[int, int]) -> None:
            calls.append(("warmup", tuple(shape)))

        def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
            calls.append(("detect", image.shape))
            return super()._detect(image, debug)

    setup = TrialSetup(algorithm="blind", lane="inner", laps=1, attempts=2, latency_ms=5.0, record_signals=False)
    run_trial(setup, detector_factory=_WarmBlind)
    warm = [i for i, c in enumerate(calls) if c[0] == "warmup"]
    assert len(warm) == 2, calls[:3]  # one per attempt (each attempt has its own detector)
    assert warm[0] == 0 and calls[1][0] == "detect"
    assert calls[0][1] == calls[1][1] == (264, 640)  # the ROI's size (cfg default crop), the frames' own
