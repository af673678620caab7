"""Table I's re-runs at reduced speed (``--reduce-speed``) and a report that prints only what was measured."""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
import pytest

from lane_following.detectors import create
from lane_following.detectors.base import LaneDetector, LaneEstimate
from lane_following.evaluation.study import StudyPlan, markdown_report, plan_jobs, summarize
from lane_following.evaluation.trial import TrialError, TrialSetup, run_trial
from lane_following.params import ConfigBase
from lane_following.presets import load_preset


class _Blind(LaneDetector):
    name = "blind"
    Config = ConfigBase

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        return LaneEstimate.none(image.shape[1], image.shape[0]), None


def test_each_failed_attempt_is_slower_down_to_the_floor() -> None:
    setup = TrialSetup(algorithm="blind", lane="outer", laps=1, attempts=4, latency_ms=5.0, record_signals=False,
                       reduce_speed_step=0.5, min_speed=1.0)
    res = run_trial(setup, detector_factory=_Blind)
    d = res.to_dict()
    assert not d["completed"] and d["attempts"] == 4
    assert [a["speed"] for a in d["attempt_log"]] == [2.0, 1.5, 1.0, 1.0]
    assert d["speed"] == 2.0 and d["final_speed"] == 1.0


def test_without_a_step_every_attempt_keeps_the_speed() -> None:
    setup = TrialSetup(algorithm="blind", lane="inner", laps=1, attempts=2, latency_ms=5.0, record_signals=False)
    d = run_trial(setup, detector_factory=_Blind).to_dict()
    assert [a["speed"] for a in d["attempt_log"]] == [1.5, 1.5]


@pytest.fixture(scope="module")
def rerun():
    """Attempt 1 blind (fails at 2.0 m/s), attempt 2 K-Means at 2.0 - 0.5 m/s: completes the lap."""
    made = []
    preset = load_preset("kmeans")

    def factory() -> LaneDetector:
        made.append(1)
        return _Blind() if len(made) == 1 else create("kmeans", preset.get("lane_detector", {}))

    setup = TrialSetup(algorithm="kmeans", lane="outer", laps=1, attempts=3, latency_ms=5.0, record_signals=False,
                       reduce_speed_step=0.5)
    return setup, run_trial(setup, preset=preset, detector_factory=factory)


def test_a_rerun_at_reduced_speed_completes_and_reports_its_speed(rerun) -> None:
    setup, res = rerun
    d = res.to_dict()
    assert d["completed"] and d["attempts"] == 2
    assert d["final_speed"] == 1.5 and d["speed"] == 2.0
    assert [a["speed"] for a in d["attempt_log"]] == [2.0, 1.5]
    # the lap took longer at 1.5 m/s than ~99 m / 2 m/s
    assert d["lap_times_s"][0] > 99.0 / 2.0 + 5.0


def test_table_i_names_the_speed_that_succeeded_and_no_top_speed_is_claimed(rerun) -> None:
    setup, res = rerun
    plan = StudyPlan(algorithms=("kmeans",), lanes=("outer",), laps=1, conditions=(), top_speeds={},
                     reduce_speed_step=0.5)
    summary = summarize([("table", setup, res)], plan)
    md = markdown_report(summary)
    assert "| outer | 2 at 1.5 m/s / 1 |" in md
    assert "re-run 0.5 m/s slower" in md
    # the demo's case: no speed grid was run, so there is no top-speed table restating the paper's speeds
    assert "Top speed" not in md and summary["top_speed_grid"] == {"outer": []}
    # and a success only at reduced speed is no success at the paper's speed
    assert summary["top_speed"]["kmeans"]["outer"] is None


def test_a_grid_of_only_the_papers_speed_is_not_a_sweep() -> None:
    plan = StudyPlan(algorithms=("kmeans",), lanes=("outer", "inner"), top_speeds={"outer": (2.0,), "inner": ()})
    assert [k for k, _, _ in plan_jobs(plan)].count("top_speed") == 0
    assert "Top speed" not in markdown_report(summarize([], plan))


def test_table_jobs_carry_the_reduce_step() -> None:
    plan = StudyPlan(algorithms=("kmeans",), lanes=("outer",), conditions=(), reduce_speed_step=0.25, min_speed=1.0)
    (kind, setup, _), = [j for j in plan_jobs(plan) if j[0] == "table"]
    assert (setup.reduce_speed_step, setup.min_speed) == (0.25, 1.0)


@pytest.mark.parametrize("step,floor", [(-0.5, 0.5), (float("nan"), 0.5), (0.5, 0.0)])
def test_bad_reduce_values_are_refused(step: float, floor: float) -> None:
    with pytest.raises(TrialError):
        run_trial(TrialSetup(algorithm="kmeans", reduce_speed_step=step, min_speed=floor))
