"""Lock-step trials on any course: the procedural families, open routes and the attempt judge's end of the road.

The family trials are kept short (25 m each at 1.5 m/s, a fifth of a lap, through the figure-eight's crossing);
the full laps are in the README ("Any course").  Fixed latency: deterministic.
"""
from __future__ import annotations

import numpy as np
import pytest

from lane_following.evaluation.attempt import AttemptJudge, TrialError, TruthSample
from lane_following.evaluation.trial import TrialSetup, run_trial
from lane_following.presets import load_preset
from lane_following.sim import road
from lane_following.sim.world import make_course


def _sample(t: float, s: float, laps: int = 0, distance: float = 0.0, speed: float = 1.5) -> TruthSample:
    return TruthSample(t=t, speed=speed, cte=0.0, max_abs_cte=0.0, out_of_lane=False, departures=0, laps=laps,
                       lap_times=(), lap_fraction=0.0, distance=distance, s=s)


def test_the_judge_ends_an_open_route_at_the_end_of_the_road() -> None:
    judge = AttemptJudge(laps=5, time_limit=100.0, route_end_m=50.0)
    assert judge.update(_sample(0.0, 0.0)) is None
    assert judge.update(_sample(10.0, 30.0)) is None
    assert judge.progress() == pytest.approx(0.6)
    assert judge.update(_sample(20.0, 49.9)) is None
    assert judge.update(_sample(21.0, 50.1)) == "completed"
    with pytest.raises(TrialError):
        AttemptJudge(laps=1, time_limit=10.0, route_end_m=-1.0)


def test_the_judge_ends_a_short_trial_after_its_distance() -> None:
    judge = AttemptJudge(laps=5, time_limit=100.0, distance_m=20.0)
    assert judge.update(_sample(0.0, 5.0, distance=0.0)) is None
    assert judge.update(_sample(9.0, 18.0, distance=19.0)) is None
    assert judge.update(_sample(10.0, 19.0, distance=20.5)) == "completed"
    # A departure still ends it first.
    j2 = AttemptJudge(laps=1, time_limit=100.0, distance_m=20.0)
    bad = TruthSample(t=1.0, speed=1.5, cte=1.4, max_abs_cte=1.4, out_of_lane=True, departures=1, laps=0,
                      lap_times=(), lap_fraction=0.0, distance=25.0, s=25.0)
    assert j2.update(bad) == "departure"


def _families_one_lane():
    out = []
    for name in road.FAMILIES:
        lanes = {"figure_eight": "forward", "open_road": "reverse", "hairpin": "inner"}
        out.append((name, lanes.get(name, "outer")))
    return out


@pytest.mark.parametrize("course,lane", _families_one_lane())
def test_dbscan_drives_every_family_at_1_5_mps(course, lane) -> None:
    c = make_course(course)
    setup = TrialSetup(algorithm="dbscan", lane=lane, laps=1, speed=1.5, course=course, attempts=1,
                       latency_ms=50.0, distance_m=25.0, record_signals=False)
    d = run_trial(setup, preset=load_preset("dbscan"), course=c).to_dict()
    assert d["completed"] and d["end_reason"] == "completed", d["attempt_log"]
    assert d["distance_m"] >= 25.0 and d["departures"] == 0
    half = 0.5 * c.lane(lane).width_m
    assert d["max_abs_cte_m"] < half - 0.775  # the wheels stayed in the lane (track 1.55 m)


@pytest.mark.parametrize("course,lane", [("wide", "outer"), ("wide", "inner"), ("s_bends", "inner")])
def test_kmeans_starts_on_the_lanes_where_its_search_row_sees_no_lane(course, lane) -> None:
    """On a 4 m lane both lines lie outside the view at K-Means' search row, and the s_bends inner lane starts in a
    bend that takes them out of it: with the search row alone K-Means found no lines from standstill and the
    controller stopped after 0.3 m; its alternate bands find the lane higher up (README "Any course")."""
    c = make_course(course)
    setup = TrialSetup(algorithm="kmeans", lane=lane, laps=1, speed=1.5, course=course, attempts=1,
                       latency_ms=50.0, distance_m=15.0, record_signals=False)
    d = run_trial(setup, preset=load_preset("kmeans"), course=c).to_dict()
    assert d["completed"] and d["end_reason"] == "completed", d["attempt_log"]
    assert d["departures"] == 0
    paper = load_preset("kmeans")
    paper["lane_detector"] = dict(paper.get("lane_detector") or {}, alt_bands=0)
    if course == "wide":  # the failure the test guards against (s_bends inner depends on where it starts)
        assert not run_trial(setup, preset=paper, course=c).completed


def test_an_open_route_is_driven_to_its_end() -> None:
    x = np.linspace(0.0, 30.0, 16)
    spec = road.waypoint_spec(np.column_stack([x, 2.0 * np.sin(x / 10.0)]), "short_road", lanes=2, runout_m=20.0)
    course = road.road_course(spec, ppm=30.0)
    setup = TrialSetup(algorithm="dbscan", lane="forward", laps=3, speed=1.5, course="short_road", attempts=1,
                       latency_ms=50.0, record_signals=False)
    d = run_trial(setup, preset=load_preset("dbscan"), course=course).to_dict()
    assert d["completed"] and d["route"] == "open" and d["completion"] == 1.0
    assert d["laps_completed"] == 0  # no laps on an open route
    assert d["distance_m"] == pytest.approx(course.lane("forward").length_m, abs=1.5)


def test_the_study_has_a_course_axis(monkeypatch, tmp_path) -> None:
    from lane_following.evaluation.study import StudyPlan, markdown_report, plan_jobs, summarize, write_course_figure
    from lane_following.evaluation.trial import Attempt, TrialResult

    monkeypatch.setenv("LANE_FOLLOWING_DATA", str(tmp_path))  # no photo here: lot_h_real is skipped, and said so
    monkeypatch.delenv("LANE_FOLLOWING_LOT_H_MAP", raising=False)
    plan = StudyPlan(algorithms=("dbscan",), lanes=("outer",), laps=1, conditions=(), top_speeds={},
                     courses=("oval", "lot_h_real"))
    jobs = [s for k, s, _ in plan_jobs(plan) if k == "course"]
    assert sorted((s.course, s.lane) for s in jobs) == [("oval", "inner"), ("oval", "outer")]
    assert all(s.attempts == 1 and s.laps == plan.condition_laps for s in jobs)

    def result(lane: str, ok: bool) -> TrialResult:
        a = Attempt(seed=0, start_s=0.0, completed=ok, end_reason="completed" if ok else "departure",
                    laps_completed=int(ok), lap_times_s=(80.0,) if ok else (), duration_s=81.0, mean_abs_cte_m=0.1,
                    max_abs_cte_m=0.3, departures=int(not ok), top_speed_mps=1.5, frame_ms=(5.0,),
                    distance_m=120.0 if ok else 40.0, completion=1.0 if ok else 0.4)
        return TrialResult("dbscan", lane, 1.5, 1, "oval", (), 1, ok, (a,))

    results = [("course", s, result(s.lane, s.lane == "outer")) for s in jobs]
    summary = summarize(results, plan)
    assert summary["courses"]["dbscan"]["oval:outer"]["completed"]
    assert "lot_h_real" in summary["courses_skipped"] and "LANE_FOLLOWING_DATA" in summary["courses_skipped"][
        "lot_h_real"]
    md = markdown_report(summary)
    assert "Adaptability across courses" in md
    assert "| dbscan | departure 40% | yes | 50% |" in md  # oval:inner, oval:outer, share
    assert "Course `lot_h_real` skipped" in md
    paths = write_course_figure(summary, str(tmp_path))
    assert len(paths) == 1 and (tmp_path / "courses.png").stat().st_size > 1000
