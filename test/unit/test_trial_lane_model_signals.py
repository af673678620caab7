"""The lock-step trial records, per frame with a lane model, the simulator's truth beside the model (the data of
the README's tracked-vs-true plots through the inner lane's 4 m corner)."""
from __future__ import annotations

import numpy as np

from lane_following.evaluation.trial import MODEL_SIGNAL_COLUMNS, TrialSetup, run_trial
from lane_following.lane_model import LaneModelStatus
from lane_following.presets import load_preset


def test_lane_model_signals_sit_beside_the_truth() -> None:
    setup = TrialSetup(algorithm="dbscan", lane="inner", laps=1, attempts=1, latency_ms=10.0, distance_m=8.0)
    res = run_trial(setup, preset=load_preset("dbscan", "beyond"))
    m = res.final.signals["lane_model"]
    col = {c: i for i, c in enumerate(MODEL_SIGNAL_COLUMNS)}
    n_frames = sum(v for k, v in res.final.status_counts.items() if k != "DROPPED")
    assert m.shape == (n_frames, len(MODEL_SIGNAL_COLUMNS)) and n_frames > 100
    assert np.all(np.diff(m[:, col["t"]]) > 0)
    tracked = m[:, col["status"]] == int(LaneModelStatus.TRACKED)
    assert tracked.mean() > 0.9
    err = np.abs(m[tracked, col["offset_m"]] - m[tracked, col["true_offset_m"]])
    assert np.median(err) < 0.1
    assert np.all(np.abs(m[tracked, col["width_m"]] - 3.0) < 0.5)
    # no lane model without the tracker and with the paper's law: no rows
    paper = run_trial(TrialSetup(algorithm="dbscan", lane="inner", laps=1, attempts=1, latency_ms=10.0,
                                 distance_m=2.0), preset=load_preset("dbscan", "course"))
    assert paper.final.signals["lane_model"].shape == (0, len(MODEL_SIGNAL_COLUMNS))
