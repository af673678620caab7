"""Standing starts (issue 12): the trial starts from rest where it is told, and the N-start run draws its places
over the lane and inside its tightest corner.

The drives here use a detector that sees nothing (the car drives off and the lane-lost stop halts it within a
few metres), so they are short; whether a real detector completes its laps is the benchmark's business
(``lanefollow starts``, README).
"""
from __future__ import annotations

import re
from typing import Optional, Tuple

import numpy as np
import pytest

from lane_following.cli.main import main as cli_main
from lane_following.detectors.base import LaneDetector, LaneEstimate
from lane_following.evaluation.starts import (
    CORNER_FRACTION,
    corner_mask,
    run_standing_starts,
    start_positions,
)
from lane_following.evaluation.trial import TrialError, TrialSetup, run_trial
from lane_following.params import ConfigBase
from lane_following.sim.world import make_course


class _Blind(LaneDetector):
    name = "blind"
    Config = ConfigBase

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        return LaneEstimate.none(image.shape[1], image.shape[0]), None


def _end_s(attempt) -> float:
    return float(re.search(r"s (-?[0-9.]+) m", attempt.end_detail).group(1))


def _blind(**kw) -> TrialSetup:
    return TrialSetup(algorithm="blind", lane="inner", laps=1, attempts=1, latency_ms=5.0, record_signals=False,
                      **kw)


COURSE = make_course("lot_h_replica")
INNER = COURSE.lanes["inner"]
LINE = COURSE.start["inner"]


def test_the_first_attempt_starts_at_start_s_from_rest() -> None:
    res = run_trial(_blind(start_s=30.0), detector_factory=_Blind)
    a = res.final
    assert a.start_s == pytest.approx(30.0)
    assert res.to_dict()["attempt_log"][0]["start_s"] == pytest.approx(30.0)
    # it drove off from rest there and the lane-lost stop held it within a few metres
    assert 0.0 <= (_end_s(a) - (LINE + 30.0)) % INNER.length_m < 4.0
    assert a.distance_m < 4.0


def test_without_start_s_the_presets_simulator_start_s_is_honoured_and_0_is_the_line() -> None:
    a = run_trial(_blind(), preset={"simulator": {"start_s": 12.5}}, detector_factory=_Blind).final
    assert a.start_s == pytest.approx(12.5)
    assert 0.0 <= (_end_s(a) - (LINE + 12.5)) % INNER.length_m < 4.0
    b = run_trial(_blind(), detector_factory=_Blind).final
    assert b.start_s == 0.0 and 0.0 <= (_end_s(b) - LINE) % INNER.length_m < 4.0


def test_start_s_wraps_on_a_closed_lane_and_bad_values_are_refused() -> None:
    a = run_trial(_blind(start_s=INNER.length_m + 5.0), detector_factory=_Blind).final
    assert a.start_s == pytest.approx(5.0)
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(TrialError):
            run_trial(_blind(start_s=bad), detector_factory=_Blind)


def test_corner_mask_marks_the_tightest_corner_only() -> None:
    k = np.array([0.0, 0.1, -0.25, -0.24, -0.1, 0.0, 0.22])
    assert corner_mask(k).tolist() == [False, False, True, True, False, False, False]
    assert not corner_mask(np.zeros(4)).any()
    with pytest.raises(TrialError):
        corner_mask(np.array([np.nan]))


def test_start_positions_cover_the_lap_and_the_4_m_corner() -> None:
    places = start_positions(INNER, LINE, 20, seed=3, corner_share=0.25)
    assert len(places) == 20 and [p.s for p in places] == sorted(p.s for p in places)
    assert all(0.0 <= p.s < INNER.length_m for p in places)
    corner = [p for p in places if p.in_corner]
    assert len(corner) >= 5  # 5 drawn inside; a uniform one may fall there too
    k_max = float(np.max(np.abs(INNER.curvature_at(np.arange(0.0, INNER.length_m, 0.05)))))
    assert k_max == pytest.approx(0.25, abs=0.02)  # the inner lane's 4 m corner
    for p in corner:
        assert abs(float(INNER.curvature_at((LINE + p.s) % INNER.length_m))) >= CORNER_FRACTION * k_max - 1e-3
    assert start_positions(INNER, LINE, 20, seed=3) == places  # deterministic
    assert start_positions(INNER, LINE, 20, seed=4) != places
    with pytest.raises(TrialError):
        start_positions(INNER, LINE, 0)
    with pytest.raises(TrialError):
        start_positions(INNER, LINE, 5, corner_share=1.5)


def test_run_standing_starts_drives_one_lap_distance_from_each_place() -> None:
    calls = []

    def factory() -> LaneDetector:
        calls.append(1)
        return _Blind()

    import lane_following.evaluation.starts as starts_mod

    orig = starts_mod.run_trial

    def fake_run_trial(setup, preset=None):
        assert setup.attempts == 1 and setup.laps == 1
        assert setup.distance_m == pytest.approx(INNER.length_m)
        return orig(setup, preset, detector_factory=factory)

    starts_mod.run_trial = fake_run_trial
    try:
        results = run_standing_starts(_blind(), n=3, seed=1, corner_share=1.0 / 3.0)
    finally:
        starts_mod.run_trial = orig
    assert len(results) == 3 and len(calls) == 3
    assert sum(r.place.in_corner for r in results) >= 1
    for r in results:
        assert not r.completed and r.result.final.start_s == pytest.approx(r.place.s)
        row = r.row()
        assert row["completed"] is False and row["end"] == "stopped" and row["detail"]


@pytest.mark.parametrize("argv", [["starts", "-a", "dbscan", "-n", "0"],
                                  ["starts", "-a", "dbscan", "--corner-share", "2"],
                                  ["trial", "-a", "dbscan", "--start-s", "-3"],
                                  ["trial", "-a", "dbscan", "--start-s", "nan"]])
def test_cli_refuses_bad_start_options(argv, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        cli_main(argv)
    assert exc.value.code == 2
