"""``lanefollow synth-frames`` labelled sets and ``lanefollow evaluate-images`` on them (known geometry)."""
from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest

from lane_following.cli.cmd_evaluate import score_frame, summarise
from lane_following.cli.main import main
from lane_following.evaluation.labels import ego_lane, lane_x_at, read_labels
from lane_following.lane import LaneEstimate, LaneStatus
from lane_following.preprocess import PreprocessConfig, Preprocessor
from lane_following.synth import make_scene_set, render_road

N = 4  # make_scene_set kinds: straight, curve_left, curve_right, left_missing


@pytest.fixture(scope="module")
def synth_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    assert main(["synth-frames", "--out", str(out), "-n", str(N), "--seed", "3"]) == 0
    return str(out)


def _frames():
    return [render_road(s) for s in make_scene_set(N, seed=3)]


def test_synth_labels_in_both_formats_hold_the_generators_geometry(synth_set) -> None:
    tus = read_labels(os.path.join(synth_set, "tusimple.json"))
    cul = read_labels(os.path.join(synth_set, "list.txt"))
    assert [os.path.basename(t.image_path) for t in tus] == ["%06d.png" % i for i in range(N)]
    assert [t.image_path for t in tus] == [c.image_path for c in cul]
    for t, c, frame in zip(tus, cul, _frames()):
        assert len(t.lanes) == len(c.lanes)
        for a, b in zip(t.lanes, c.lanes):
            np.testing.assert_allclose(a, b, atol=0.006)  # both written to 0.01 px
        painted = [k for k in (frame.scene.left_line, frame.scene.right_line) if k != "none"]
        assert len(t.lanes) == len(painted)
        ego = ego_lane(t.lanes, 640, 480)
        if len(painted) < 2:
            assert np.isnan(ego.centre_x(400.0))
            continue
        for row in (299, 359, 409, 469):  # label rows (every 10 up from the bottom row)
            # On a curve the midpoint of the two lines' crossings of a row is not quite the centre line's crossing
            # (concentric circles), and below a line's last label point (it left the image) the straight
            # extension of a curved line adds a little: measured under 1 px on this set (0.004 px when straight).
            assert ego.centre_x(row) == pytest.approx(frame.center_x[row], abs=1.0)
            if 0.0 <= frame.left_x[row] <= 639.0:  # labels stop where a line leaves the image
                assert float(lane_x_at(ego.left, row)) == pytest.approx(frame.left_x[row], abs=0.5)


def _label(synth_set, i=0):
    return read_labels(os.path.join(synth_set, "tusimple.json"))[i]


def _injected(label, roi, shift_px=0.0, warp=None, row=400.0):
    """A TWO_LINES estimate in detector-input px whose centre and lines are the labels' (plus a shift)."""
    ego = ego_lane(label.lanes, 640, 480)
    cx = ego.centre_x(row) + shift_px
    pts = [[cx, row]]
    for line in ego.lines:
        top, bottom = line[line[:, 1] >= roi[1]][0], line[-1]
        pts += [[top[0] + shift_px, top[1]], [bottom[0] + shift_px, bottom[1]]]
    pts = np.asarray(pts, np.float64) - [roi[0], roi[1]]
    if warp is not None:
        pts = cv2.perspectiveTransform(pts.reshape(-1, 1, 2), warp).reshape(-1, 2)
    w, h = roi[2] - roi[0], roi[3] - roi[1]
    lines = ((pts[1, 0], pts[1, 1], pts[2, 0], pts[2, 1]), (pts[3, 0], pts[3, 1], pts[4, 0], pts[4, 1]))
    return LaneEstimate(LaneStatus.TWO_LINES, float(pts[0, 0]), float(pts[0, 1]), w, h, lines, 1.0)


def test_perfect_detection_scores_zero_error_and_full_accuracy(synth_set) -> None:
    label = _label(synth_set)
    roi = (0, 216, 640, 480)
    rec = score_frame(_injected(label, roi), roi, None, label, 640, 480)
    assert rec["centre_error_frac"] == 0.0 and rec["line_accuracy"] == 1.0
    assert rec["image_cy"] == 400.0


def test_shifted_detection_scores_the_shift(synth_set) -> None:
    roi = (20, 216, 600, 480)
    curve = _label(synth_set, 1)  # the left curve
    rec = score_frame(_injected(curve, roi, shift_px=12.8), roi, None, curve, 640, 480)
    assert rec["centre_error_frac"] == pytest.approx(0.02, abs=1e-6)
    straight = _label(synth_set, 0)  # straight lines: the injected segments lie on the labels
    rec = score_frame(_injected(straight, roi, shift_px=-3.2), roi, None, straight, 640, 480)
    assert rec["centre_error_frac"] == pytest.approx(0.005, abs=1e-6) and rec["line_accuracy"] == 1.0
    rec = score_frame(_injected(straight, roi, shift_px=25.6), roi, None, straight, 640, 480)
    # 25.6 px is past the threshold (10 px at 640 px, / cos of the line's slant, at most 45 deg here)
    assert rec["centre_error_frac"] == pytest.approx(0.04, abs=1e-6) and rec["line_accuracy"] == 0.0


def test_bird_eye_estimates_map_back_through_the_warp(synth_set) -> None:
    label = _label(synth_set)
    image = cv2.imread(label.image_path)
    result = Preprocessor(PreprocessConfig(warp_enable=True)).process(image)
    assert result.warp_matrix is not None
    est = _injected(label, result.roi, shift_px=6.4, warp=result.warp_matrix)
    rec = score_frame(est, result.roi, result.warp_matrix, label, 640, 480)
    assert rec["image_cy"] == pytest.approx(400.0, abs=1e-3)
    assert rec["centre_error_frac"] == pytest.approx(0.01, abs=1e-5)


def test_no_centre_and_no_label_are_counted_apart(synth_set) -> None:
    label = _label(synth_set, 3)  # left line "none": the labels give no centre
    roi = (0, 216, 640, 480)
    none = score_frame(LaneEstimate.none(640, 264), roi, None, _label(synth_set), 640, 480)
    one_sided = score_frame(LaneEstimate(LaneStatus.ONE_LINE, 300.0, 150.0, 640, 264), roi, None, label, 640, 480)
    perfect = score_frame(_injected(_label(synth_set), roi), roi, None, _label(synth_set), 640, 480)
    s = summarise("x", [none, one_sided, perfect])
    assert s["frames"] == 3 and s["centre_found"] == 2 and s["no_centre"] == 1
    assert s["centre_without_label"] == 1 and s["centre_error_frames"] == 1
    assert s["centre_error_mean_frac"] == 0.0 and s["status"]["ONE_LINE"] == 1
    # The frame without a centre scores 0 (TuSimple counts missing lines as misses); the one-sided frame has
    # one ego line, which the ONE_LINE estimate (no lines reported) misses.
    assert s["line_accuracy"] == pytest.approx(1.0 / 3.0)


def test_evaluate_images_end_to_end_in_both_formats(synth_set, capsys) -> None:
    outs = []
    for labels in ("tusimple.json", "list.txt"):
        rc = main(["evaluate-images", "--labels", os.path.join(synth_set, labels), "--algorithm", "dbscan",
                   "--algorithm", "kmeans", "--json"])
        assert rc == 0
        outs.append(json.loads(capsys.readouterr().out))
    tus, cul = outs
    assert tus["frames"] == N and [r["algorithm"] for r in tus["results"]] == ["dbscan", "kmeans"]
    for a, b in zip(tus["results"], cul["results"]):
        a.pop("per_frame"), b.pop("per_frame")
        assert a == b
    for r in tus["results"]:
        assert sum(r["status"].values()) == N and r["centre_found"] + r["no_centre"] == N
        assert r["centre_error_frames"] + r["centre_without_label"] == r["centre_found"]
    rc = main(["evaluate-images", "--labels", os.path.join(synth_set, "tusimple.json"), "--algorithm", "dbscan",
               "--max-frames", "1"])
    table = capsys.readouterr().out
    assert rc == 0 and "1 labelled images" in table and "\ndbscan " in table


def test_malformed_labels_through_the_cli_name_the_line(synth_set, tmp_path, capsys) -> None:
    good = open(os.path.join(synth_set, "tusimple.json")).readline()
    bad = tmp_path / "labels.json"
    bad.write_text(good.replace("000000.png", os.path.join(synth_set, "000000.png")) + '{"raw_file": 3}\n')
    rc = main(["evaluate-images", "--labels", str(bad), "--algorithm", "dbscan"])
    err = capsys.readouterr().err
    assert rc == 1 and "labels.json:2: missing key(s) lanes, h_samples" in err
    with pytest.raises(SystemExit) as info:
        main(["evaluate-images", "--labels", str(bad), "--algorithm", "dbscan", "--max-frames", "-1"])
    assert info.value.code == 2 and "--max-frames" in capsys.readouterr().err
