"""TuSimple / CULane label reading and the ego-lane metrics of ``lanefollow evaluate-images``."""
from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from lane_following.evaluation.labels import (CULANE, TUSIMPLE, LabelError, centre_error_frac, culane_lines_text,
                                              ego_lane, ego_line_accuracy, guess_format, lane_x_at, line_accuracy,
                                              read_labels, to_image_coords, tusimple_record,
                                              tusimple_threshold_px)

W, H = 640, 480
ROWS = list(range(199, 480, 10))


def _straight(x_bottom: float, x_top: float, rows=ROWS) -> np.ndarray:
    ys = np.asarray(rows, np.float64)
    xs = x_top + (x_bottom - x_top) * (ys - ys[0]) / (ys[-1] - ys[0])
    return np.stack([xs, ys], axis=1)


LEFT = _straight(160.0, 300.0)
RIGHT = _straight(480.0, 340.0)
OUTER_LEFT = _straight(-40.0, 260.0)
OUTER_RIGHT = _straight(700.0, 380.0)


def _image(path) -> None:
    cv2.imwrite(str(path), np.zeros((H, W, 3), np.uint8))


def _tusimple_file(tmp_path, lines) -> str:
    _image(tmp_path / "a.png")
    path = tmp_path / "labels.json"
    path.write_text("".join(line + "\n" for line in lines))
    return str(path)


def _good_record() -> str:
    xs = [list(LEFT[:, 0]), list(RIGHT[:, 0]), [-2] * len(ROWS)]
    return json.dumps(tusimple_record("a.png", xs, ROWS))


# --------------------------------------------------------------------------
# TuSimple
# --------------------------------------------------------------------------

def test_tusimple_round_trip_drops_absent_points_and_finds_images(tmp_path) -> None:
    rec = json.loads(_good_record())
    rec["lanes"][0][:3] = [-2, -2, -2]  # the lane starts lower
    path = _tusimple_file(tmp_path, ["", json.dumps(rec)])
    (label,) = read_labels(path)
    assert guess_format(path) == TUSIMPLE
    assert label.image_path == str(tmp_path / "a.png") and label.where.endswith("labels.json:2")
    assert len(label.lanes) == 2  # the all -2 lane is no lane
    assert label.lanes[0][0, 1] == ROWS[3] and len(label.lanes[0]) == len(ROWS) - 3
    np.testing.assert_allclose(label.lanes[1], RIGHT, atol=0.006)


@pytest.mark.parametrize("line, reason", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "expected a JSON object"),
    ('{"raw_file": "a.png", "lanes": []}', "missing key(s) h_samples"),
    ('{"raw_file": "a.png", "lanes": [[1, 2]], "h_samples": [10, 20, 30]}', "lanes[0] must be a list of 3"),
    ('{"raw_file": "a.png", "lanes": [[1, "x"]], "h_samples": [10, 20]}', "lanes[0][1] must be a finite number"),
    ('{"raw_file": "a.png", "lanes": [], "h_samples": []}', "h_samples must be a non-empty list"),
    ('{"raw_file": "", "lanes": [], "h_samples": [1]}', "raw_file must be a non-empty string"),
    ('{"raw_file": "missing.png", "lanes": [], "h_samples": [1]}', "missing.png not found"),
])
def test_malformed_tusimple_names_the_file_and_line(tmp_path, line, reason) -> None:
    path = _tusimple_file(tmp_path, [_good_record(), _good_record(), line])
    with pytest.raises(LabelError) as info:
        read_labels(path)
    assert "labels.json:3:" in str(info.value) and reason in str(info.value)


def test_empty_or_missing_label_file(tmp_path) -> None:
    path = _tusimple_file(tmp_path, [])
    with pytest.raises(LabelError, match="holds no labels"):
        read_labels(path)
    with pytest.raises(LabelError, match="no such file"):
        read_labels(str(tmp_path / "nope.json"))
    with pytest.raises(LabelError, match="unknown label format"):
        read_labels(path, "kitti")


# --------------------------------------------------------------------------
# CULane
# --------------------------------------------------------------------------

def _culane_set(tmp_path):
    root = tmp_path / "culane"
    clip = root / "driver_1" / "clip.MP4"
    clip.mkdir(parents=True)
    (root / "list").mkdir()
    for name in ("00000", "00030"):
        _image(clip / (name + ".jpg"))
        (clip / (name + ".lines.txt")).write_text(culane_lines_text([LEFT, RIGHT]))
    return root


def test_culane_list_file_relative_to_the_dataset_root_and_a_folder(tmp_path) -> None:
    root = _culane_set(tmp_path)
    listing = root / "list" / "test.txt"
    # CULane's own lists: "/driver_.../00000.jpg", relative to the dataset root; a train list adds more columns.
    listing.write_text("/driver_1/clip.MP4/00000.jpg\n\n/driver_1/clip.MP4/00030.jpg 1 1 0 0\n")
    labels = read_labels(str(listing), CULANE)
    assert [lab.image_path.endswith(n) for lab, n in zip(labels, ("00000.jpg", "00030.jpg"))] == [True, True]
    assert labels[1].where.endswith("test.txt:3")
    np.testing.assert_allclose(labels[0].lanes[0], LEFT, atol=0.006)
    np.testing.assert_allclose(labels[0].lanes[1], RIGHT, atol=0.006)
    walked = read_labels(str(root))
    assert guess_format(str(root)) == CULANE and len(walked) == 2


@pytest.mark.parametrize("body, reason", [
    ("1 2 3 4\n1 2 3\n", "expected x y pairs, got 3 numbers"),
    ("1 2 3 4\n1 two 3 4\n", "'two' is not a number"),
    ("1 2 3 4\n1 2 nan 4\n", "is not finite"),
])
def test_malformed_culane_annotation_names_its_line(tmp_path, body, reason) -> None:
    root = _culane_set(tmp_path)
    bad = root / "driver_1" / "clip.MP4" / "00030.lines.txt"
    bad.write_text(body)
    with pytest.raises(LabelError) as info:
        read_labels(str(root))
    assert "00030.lines.txt:2:" in str(info.value) and reason in str(info.value)


def test_culane_list_naming_a_missing_image_or_annotation(tmp_path) -> None:
    root = _culane_set(tmp_path)
    listing = root / "list" / "test.txt"
    listing.write_text("/driver_1/clip.MP4/00000.jpg\n/driver_1/clip.MP4/99999.jpg\n")
    with pytest.raises(LabelError, match=r"test.txt:2: image /driver_1/clip.MP4/99999.jpg not found"):
        read_labels(str(listing))
    (root / "driver_1" / "clip.MP4" / "00000.lines.txt").unlink()
    listing.write_text("/driver_1/clip.MP4/00000.jpg\n")
    with pytest.raises(LabelError, match=r"test.txt:1: no annotation .*00000.lines.txt"):
        read_labels(str(listing))
    listing.write_text("notes about the set\n")
    with pytest.raises(LabelError, match=r"test.txt:1: 'notes' is not an image path"):
        read_labels(str(listing))


# --------------------------------------------------------------------------
# Ego lane and metrics
# --------------------------------------------------------------------------

def test_ego_lane_is_the_nearest_line_each_side_at_the_bottom() -> None:
    ego = ego_lane([OUTER_RIGHT, RIGHT, OUTER_LEFT, LEFT], W, H)
    assert ego.left is LEFT and ego.right is RIGHT
    short_right = RIGHT[:10]  # ends far above the bottom: extended by its lowest points, still right of centre
    ego = ego_lane([OUTER_LEFT, short_right, LEFT], W, H)
    assert ego.left is LEFT and ego.right is short_right
    one = ego_lane([LEFT], W, H)
    assert one.right is None and math.isnan(one.centre_x(400.0))


def test_lane_x_interpolates_and_is_absent_outside_its_rows() -> None:
    x = lane_x_at(LEFT, [ROWS[0] - 1, 204.0, ROWS[-1] + 1])
    assert math.isnan(x[0]) and math.isnan(x[2])
    assert x[1] == pytest.approx(300.0 - 140.0 * 5.0 / (ROWS[-1] - ROWS[0]))


def test_centre_error_is_zero_for_the_labelled_centre_and_the_shift_otherwise() -> None:
    ego = ego_lane([LEFT, RIGHT], W, H)
    for y in (250.0, 333.3, 470.0):
        truth = 0.5 * (float(lane_x_at(LEFT, y)) + float(lane_x_at(RIGHT, y)))
        assert centre_error_frac(truth, y, ego, W) == 0.0
        assert centre_error_frac(truth + 16.0, y, ego, W) == pytest.approx(16.0 / W)
        assert centre_error_frac(truth - 6.4, y, ego, W) == pytest.approx(0.01)
    assert math.isnan(centre_error_frac(float("nan"), float("nan"), ego, W))
    assert math.isnan(centre_error_frac(320.0, 100.0, ego, W))  # above the labelled rows: no truth


def test_centre_below_the_lowest_label_point_follows_the_lines() -> None:
    # The labels stop at row 399 (as where a line leaves the image at the side); the centre at 459 follows them.
    ego = ego_lane([LEFT[LEFT[:, 1] <= 399], RIGHT[RIGHT[:, 1] <= 399]], W, H)
    truth = 0.5 * (float(lane_x_at(LEFT, 459.0)) + float(lane_x_at(RIGHT, 459.0)))
    assert centre_error_frac(truth, 459.0, ego, W) == pytest.approx(0.0, abs=1e-9)


def _seg(lane: np.ndarray, dx: float = 0.0):
    return (lane[0, 0] + dx, lane[0, 1], lane[-1, 0] + dx, lane[-1, 1])


def test_line_accuracy_threshold_scales_with_width_and_angle() -> None:
    assert tusimple_threshold_px(1280) == 20.0 and tusimple_threshold_px(640) == 10.0
    n = len(ROWS)
    assert line_accuracy([_seg(LEFT)], LEFT, W) == (n, n)
    # LEFT runs at atan(140/280) = 26.6 deg to the vertical: the threshold at 640 px is 10 / cos = 11.18 px.
    assert line_accuracy([_seg(LEFT, 11.0)], LEFT, W) == (n, n)
    assert line_accuracy([_seg(LEFT, 11.4)], LEFT, W) == (0, n)
    assert line_accuracy([_seg(LEFT, 11.4)], LEFT, 2 * W) == (n, n)
    # The best of several reported lines; rows outside the detector's view are not counted.
    assert line_accuracy([_seg(RIGHT), _seg(LEFT, 3.0)], LEFT, W) == (n, n)
    inside = int(np.count_nonzero(LEFT[:, 1] >= 300))
    assert line_accuracy([_seg(LEFT)], LEFT, W, (300.0, 480.0)) == (inside, inside)
    # A reported line covering only the lower half of the rows misses the upper half.
    half = (float(lane_x_at(LEFT, 340.0)), 340.0, LEFT[-1, 0], LEFT[-1, 1])
    hits, points = line_accuracy([half], LEFT, W)
    assert points == n and hits == int(np.count_nonzero(LEFT[:, 1] >= 340.0))


def test_ego_line_accuracy_is_the_mean_over_the_ego_lines() -> None:
    ego = ego_lane([LEFT, RIGHT, OUTER_LEFT], W, H)
    assert ego_line_accuracy([_seg(LEFT), _seg(RIGHT)], ego, W) == 1.0
    assert ego_line_accuracy([_seg(LEFT)], ego, W) == 0.5
    assert ego_line_accuracy([], ego, W) == 0.0
    assert math.isnan(ego_line_accuracy([_seg(LEFT)], ego_lane([], W, H), W))


def test_to_image_coords_undoes_the_crop_and_the_warp() -> None:
    roi = (10, 200, 630, 480)
    np.testing.assert_allclose(to_image_coords([[5.0, 7.0]], roi), [[15.0, 207.0]])
    src = np.float32([[200, 0], [420, 0], [620, 279], [0, 279]])
    dst = np.float32([[155, 0], [465, 0], [465, 279], [155, 279]])
    m = cv2.getPerspectiveTransform(src, dst)
    p = np.array([[300.0, 100.0], [50.0, 250.0]])
    warped = cv2.perspectiveTransform(p.reshape(-1, 1, 2), m).reshape(-1, 2)
    np.testing.assert_allclose(to_image_coords(warped, roi, m), p + [10.0, 200.0], atol=1e-6)
