"""Which clusters are the ego lane's lines (DBSCAN ``line_pair``) and K-Means' ``row_fit`` in a tall band.

Known geometry drawn here: a perspective lane (left line leaning left toward the bottom, right line leaning
right), an outer edge further left that reaches lower in the image than the ego lane's dashed right line,
and dashes that move through a tall search band.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lane_following.detectors import LaneStatus, common, create
from lane_following.params import ConfigError

W, H = 640, 200


def _line_x(x_top: float, x_bottom: float, y: np.ndarray) -> np.ndarray:
    return x_top + (x_bottom - x_top) * y / (H - 1)


def _points(x_top: float, x_bottom: float, y0: int, y1: int) -> np.ndarray:
    y = np.arange(y0, y1, 2, dtype=np.float64)
    return np.stack([_line_x(x_top, x_bottom, y), y], 1)


def test_innermost_pair_skips_an_outer_edge_that_reaches_lower() -> None:
    ego_left = _points(280, 150, 0, 200)  # reaches the bottom
    outer = _points(150, 0, 60, 200)  # further out on the left, reaches the bottom too
    ego_right = _points(360, 500, 20, 90)  # a dash ending well above the bottom
    points = np.vstack([ego_left, outer, ego_right])
    labels = np.repeat([0, 1, 2], [len(ego_left), len(outer), len(ego_right)])
    paper = common.clusters_nearest_bottom(points, labels, 2)
    assert {len(c) for c in paper} == {len(ego_left), len(outer)}  # the paper's pair: both on the left
    left, right = common.clusters_innermost_pair(points, labels, W, H)
    np.testing.assert_array_equal(left, ego_left)
    np.testing.assert_array_equal(right, ego_right)


def test_innermost_pair_with_one_side_returns_only_the_inner_line() -> None:
    ego_left = _points(280, 150, 0, 200)
    outer = _points(200, 20, 60, 200)
    points = np.vstack([ego_left, outer])
    labels = np.repeat([0, 1], [len(ego_left), len(outer)])
    chosen = common.clusters_innermost_pair(points, labels, W, H)
    assert len(chosen) == 1
    np.testing.assert_array_equal(chosen[0], ego_left)
    assert common.clusters_innermost_pair(points, np.full(len(points), -1), W, H) == []


def test_innermost_pair_respects_min_points() -> None:
    ego_left = _points(280, 150, 0, 200)
    tiny_right = _points(360, 500, 20, 26)  # 3 points
    points = np.vstack([ego_left, tiny_right])
    labels = np.repeat([0, 1], [len(ego_left), len(tiny_right)])
    assert len(common.clusters_innermost_pair(points, labels, W, H, min_points=5)) == 1
    assert len(common.clusters_innermost_pair(points, labels, W, H, min_points=3)) == 2


def _mask_with_outer_edge() -> np.ndarray:
    mask = np.zeros((H, W), np.uint8)
    cv2.line(mask, (280, 0), (150, H - 1), 255, 6)  # ego left line
    cv2.line(mask, (150, 60), (0, H - 1), 255, 6)  # an outer edge (kerb, patch) reaching the bottom
    cv2.line(mask, (360, 0), (430, 100), 255, 6)  # the ego right line: one dash, ends mid-image
    return mask


def test_dbscan_innermost_finds_the_ego_lane_where_the_paper_pair_does_not() -> None:
    mask = _mask_with_outer_edge()
    true_cx = lambda y: 0.5 * (_line_x(280, 150, y) + _line_x(360, 500, y))  # noqa: E731
    paper = create("dbscan").detect(mask).estimate
    inner = create("dbscan", create("dbscan").config.replace(line_pair="innermost")).detect(mask).estimate
    assert inner.status == LaneStatus.TWO_LINES
    assert abs(inner.cx - true_cx(inner.cy)) < 8.0
    assert abs(paper.cx - true_cx(paper.cy)) > 40.0  # the paper's pair: the two left lines


def test_dbscan_line_pair_is_checked() -> None:
    with pytest.raises(ConfigError):
        create("dbscan").config.replace(line_pair="nearest")


def _dashed_lane(phase: int) -> np.ndarray:
    """A leaning dashed left line (dash 30 px, gap 90 px along y, shifted by ``phase`` px) and a solid right line."""
    mask = np.zeros((H, W), np.uint8)
    for y0 in range(-120 + phase, H, 120):
        ya, yb = max(0, y0), min(H - 1, y0 + 30)
        if yb <= ya:
            continue
        cv2.line(mask, (int(_line_x(280, 100, np.float64(ya))), ya), (int(_line_x(280, 100, np.float64(yb))), yb),
                 255, 8)
    cv2.line(mask, (360, 0), (540, H - 1), 255, 8)
    return mask


def test_kmeans_row_fit_keeps_the_centre_at_the_search_row_in_a_tall_band() -> None:
    # lane_width_frac: this drawing's lane (~260 px of 640 at the search row; two centroids must be 0.6-1.7 times it)
    base = create("kmeans").config.replace(band_half_frac=0.3, column_min_frac=0.0, search_row_frac=0.5,
                                           min_run_px=2, lane_width_frac=0.4)
    errors = {False: [], True: []}
    for row_fit in (False, True):
        for phase in range(0, 120, 10):
            det = create("kmeans", base.replace(row_fit=row_fit))
            est = det.detect(_dashed_lane(phase)).estimate
            assert est.status == LaneStatus.TWO_LINES
            left = _line_x(280, 100, np.float64(est.cy))
            right = _line_x(360, 540, np.float64(est.cy))
            errors[row_fit].append(abs(est.cx - 0.5 * (left + right)))
            if row_fit:
                # Each line's own x at the row, not only their mean.
                xs = sorted(seg[0] for seg in est.lines)
                assert abs(xs[0] - left) < 3.0 and abs(xs[1] - right) < 3.0
    assert max(errors[True]) < 2.0
    # The dashed line's mean x is its x at the mean row of the dashes inside the band, which moves with them.
    assert max(errors[False]) > 8.0


def test_kmeans_row_fit_off_is_the_papers_mean() -> None:
    mask = np.zeros((H, W), np.uint8)
    mask[:, 100:110] = 255
    mask[:, 500:510] = 255
    est = create("kmeans").detect(mask).estimate
    assert est.cx == pytest.approx(0.5 * (104.5 + 504.5), abs=0.01)
