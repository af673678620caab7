"""Lane-centre accuracy of the classical detectors (paper section VI) on masks with known lanes.

The masks come from ``detector_frames`` (exact perspective drawings of the course camera's ROI with
the true lane centre at every row) and, when available, from ``lane_following.synth`` through the real
Preprocessor. Each detector must put the lane centre within a per-algorithm pixel tolerance of the
truth at the row it reports; the tolerances are justified next to them.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import detector_frames as F
from lane_following.detectors import LaneStatus, common, create

CLASSICAL = ("largest_contour", "lsrl", "kmeans", "dbscan")

# Tolerances (px, in the 640x264 ROI; 1 px = 0.3% of the half-width the controller normalises by).
TOLERANCE_PX = {
    # The contour's area centroid lies on the line's centre line for a straight band (the band is
    # trapezoidal, so ~1 px off); the row-linear offset is exact on flat ground. On an 8 m radius curve
    # the centroid of the arc moves inside the curve by a fraction of its sagitta: measured 3.8 px.
    "largest_contour": 5.0,
    # Hough segments on Canny edges follow both borders of a line, so the least-squares fit is unbiased
    # on straight lanes (< 1.5 px); a straight fit through a curved line in the bird's-eye view misses
    # the arc at the look-ahead row by up to ~3.5 px at 8 m radius.
    "lsrl": 5.0,
    # Centroids of the white runs on one row are the line centres to rasterisation (< 0.5 px); the band
    # of 5 rows around a slanted line is symmetric about the search row. Measured < 1 px everywhere.
    "kmeans": 2.0,
    # Edge pixels of both borders are clustered; each cluster's fit x(y) is evaluated at a common row
    # (centre_mode common_row). A short dash piece in an image corner extrapolates worst: 4.2 px.
    "dbscan": 5.0,
}

# Cases a detector is known to get wrong, each for a reason the paper states. strict xfail: a change
# that silently "fixes" (or breaks differently) one of them must be looked at.
KNOWN_LIMITS = {
    ("largest_contour", "stop_bar"): "paper VI-1: misled by markings joined to the followed line",
    ("lsrl", "crack"): "paper VI-2: outliers may still impact the fitted lines",
}
# The largest contour follows the right line only: with no right line there is nothing to follow
# (tested separately below).
NOT_APPLICABLE = {("largest_contour", "left_only")}

TWO_LINE_CASES = ("straight_solid", "curve_left", "curve_right", "curve_left_r8", "curve_right_r8", "heading",
                  "stop_bar", "blob", "noise")


def _params():
    out = []
    for name in CLASSICAL:
        for c in F.CASES:
            if (name, c.name) in NOT_APPLICABLE:
                continue
            marks = ()
            if (name, c.name) in KNOWN_LIMITS:
                marks = (pytest.mark.xfail(strict=True, reason=KNOWN_LIMITS[(name, c.name)]),)
            out.append(pytest.param(name, c, marks=marks, id="%s-%s" % (name, c.name)))
    return out


def run_case(name: str, case: F.Case, config=None):
    det = create(name, config)
    for scene in case.warmup:
        det.detect(F.lane_mask(scene))
    return det.detect(case.mask).estimate


def error_px(est, scene: F.LaneScene) -> float:
    assert est.has_center, est
    return est.cx - F.truth_at(F.true_centre_px(scene), est.cy)


@pytest.mark.parametrize("name,case", _params())
def test_centre_within_tolerance(name: str, case: F.Case) -> None:
    est = run_case(name, case)
    err = error_px(est, case.scene)
    assert abs(err) <= TOLERANCE_PX[name], "%s on %s: error %.1f px (status %s)" % (name, case.name, err,
                                                                                  est.status.name)


@pytest.mark.parametrize("name", ("lsrl", "kmeans", "dbscan"))
@pytest.mark.parametrize("case_name", TWO_LINE_CASES)
def test_both_lines_seen_as_two_lines(name: str, case_name: str) -> None:
    if (name, case_name) in KNOWN_LIMITS:
        pytest.skip(KNOWN_LIMITS[(name, case_name)])
    assert run_case(name, F.case(case_name)).status == LaneStatus.TWO_LINES


@pytest.mark.parametrize("name", CLASSICAL)
@pytest.mark.parametrize("case_name", ("right_only", "left_only"))
def test_one_line_seen_as_one_line(name: str, case_name: str) -> None:
    if (name, case_name) in NOT_APPLICABLE:
        pytest.skip("largest_contour follows the right line")
    assert run_case(name, F.case(case_name)).status == LaneStatus.ONE_LINE


# --------------------------------------------------------------------------
# Largest contour
# --------------------------------------------------------------------------

def test_largest_contour_follows_the_configured_side() -> None:
    case = F.case("left_only")
    # The paper's detector (no fallback) sees nothing in the right half.
    assert run_case("largest_contour", case, {"other_side_fallback": False}).status == LaneStatus.NO_LINES
    est = run_case("largest_contour", case, {"follow_side": "left"})
    assert est.status == LaneStatus.ONE_LINE
    assert abs(error_px(est, case.scene)) <= TOLERANCE_PX["largest_contour"]


@pytest.mark.parametrize("follow_side,case_name", [("right", "left_only"), ("left", "right_only")])
def test_largest_contour_falls_back_to_the_other_line_with_the_offset_mirrored(follow_side: str,
                                                                                 case_name: str) -> None:
    """The followed line is missing (glare, worn paint): the other half's line gives the centre, offset toward
    the lane from that side."""
    case = F.case(case_name)
    est = run_case("largest_contour", case, {"follow_side": follow_side})
    assert est.status == LaneStatus.ONE_LINE
    assert abs(error_px(est, case.scene)) <= TOLERANCE_PX["largest_contour"]
    # With both lines present the followed side still wins (the fallback changes nothing there).
    both = F.case("straight_solid")
    a = run_case("largest_contour", both, {"follow_side": follow_side})
    b = run_case("largest_contour", both, {"follow_side": follow_side, "other_side_fallback": False})
    assert a == dataclasses.replace(b, processing_ms=a.processing_ms)


def test_largest_contour_static_offset_is_applied_toward_the_lane() -> None:
    mask = np.zeros((100, 200), np.uint8)
    mask[20:80, 150:160] = 255  # a bar centred at x = 154.5, y = 49.5
    cfg = {"offset_top_frac": 0.25, "offset_bottom_frac": 0.25, "dilate_iterations": 0, "min_area_frac": 0.0}
    est = create("largest_contour", cfg).detect(mask).estimate
    assert est.cx == pytest.approx(154.5 - 50.0, abs=0.6) and est.cy == pytest.approx(49.5, abs=0.6)
    left = create("largest_contour", dict(cfg, follow_side="left")).detect(mask[:, ::-1].copy()).estimate
    assert left.cx == pytest.approx(199 - 154.5 + 50.0, abs=0.6)


def test_largest_contour_ignores_contours_below_min_area() -> None:
    blob = np.zeros((100, 200), np.uint8)
    blob[50:53, 150:153] = 255  # contour area 4 px^2 < 0.002 * 100 * 200 = 40 px^2
    assert create("largest_contour", {"dilate_iterations": 0}).detect(blob).estimate.status == LaneStatus.NO_LINES
    # Dilated 3 times by a 5x5 kernel it grows to 15x15 px: accepted.
    assert create("largest_contour").detect(blob).estimate.status == LaneStatus.ONE_LINE
    mask = np.zeros((100, 200), np.uint8)
    mask[50, 150] = 255  # one pixel: area 0
    # min_area_frac = 0 accepts it: a zero-area contour has m00 = 0 (the original code divided by it).
    est = create("largest_contour", {"min_area_frac": 0.0, "dilate_iterations": 0}).detect(mask).estimate
    assert est.status == LaneStatus.ONE_LINE and est.cy == pytest.approx(50.0)


# --------------------------------------------------------------------------
# K-Means
# --------------------------------------------------------------------------

def _bars(xs, width=20, shape=(100, 400)):
    mask = np.zeros(shape, np.uint8)
    for x in xs:
        mask[:, x - width // 2: x + width // 2] = 255
    return mask


def test_kmeans_two_lines_centre_is_the_mean_of_the_centroids() -> None:
    est = create("kmeans").detect(_bars([60, 340])).estimate
    assert est.status == LaneStatus.TWO_LINES
    assert est.cx == pytest.approx((59.5 + 339.5) / 2.0, abs=0.01)


def test_kmeans_one_line_keeps_the_other_from_state() -> None:
    det = create("kmeans")
    det.detect(_bars([60, 340]))
    est = det.detect(_bars([320])).estimate  # the right line moved left; the left line vanished
    assert est.status == LaneStatus.ONE_LINE
    assert est.cx == pytest.approx((59.5 + 319.5) / 2.0, abs=0.01)
    est = det.detect(_bars([80])).estimate  # now only the left line, which replaces the left centroid
    assert est.status == LaneStatus.ONE_LINE
    assert est.cx == pytest.approx((79.5 + 319.5) / 2.0, abs=0.01)


def test_kmeans_one_line_without_state_assumes_the_lane_width() -> None:
    est = create("kmeans").detect(_bars([300])).estimate
    assert est.status == LaneStatus.ONE_LINE
    assert est.cx == pytest.approx(299.5 - 0.81 * 400 / 2.0, abs=0.01)


def test_kmeans_an_assumed_line_is_reassumed_not_held() -> None:
    """A line never seen is re-derived from the lane width each frame, so it follows the seen line."""
    det = create("kmeans")
    det.detect(_bars([300]))
    est = det.detect(_bars([320])).estimate
    assert est.cx == pytest.approx(319.5 - 0.81 * 400 / 2.0, abs=0.01)


def test_kmeans_centroids_closer_than_the_gap_are_one_line() -> None:
    mask = _bars([280, 320], width=16)
    est = create("kmeans", {"min_lane_gap_frac": 0.15}).detect(mask).estimate  # gap 60 px > 40 px apart
    assert est.status == LaneStatus.ONE_LINE
    # (40 px apart is also far narrower than the lane: width_min_ratio 0 lets the gap alone decide)
    assert create("kmeans", {"min_lane_gap_frac": 0.05, "width_min_ratio": 0.0}).detect(mask).estimate.status \
        == LaneStatus.TWO_LINES
    assert create("kmeans", {"min_lane_gap_frac": 0.05}).detect(mask).estimate.status == LaneStatus.ONE_LINE


def test_kmeans_two_centroids_far_narrower_than_the_lane_are_not_the_lane() -> None:
    """A piece of the next lane's line (or a shadow edge) beside the right line passes the minimum gap, but two
    lines 100 px apart on a row where the lane is ~520 px wide are not the lane: one line, the width kept."""
    det = create("kmeans")
    det.detect(_bars([60, 340]))  # the lane: 280 px at 400 px width (lane_width_frac 0.81: 324 px expected)
    est = det.detect(_bars([300, 390])).estimate  # 90 px apart: >= min gap 60 px, < 0.6 * 324 px
    assert est.status == LaneStatus.ONE_LINE
    paper = create("kmeans", {"width_min_ratio": 0.0})
    paper.detect(_bars([60, 340]))
    assert paper.detect(_bars([300, 390])).estimate.status == LaneStatus.TWO_LINES


def test_kmeans_holds_the_previous_centre_for_max_held_frames() -> None:
    det = create("kmeans", {"max_held_frames": 3})
    cx = det.detect(_bars([60, 340])).estimate.cx
    blank = np.zeros((100, 400), np.uint8)
    for _ in range(3):
        est = det.detect(blank).estimate
        assert est.status == LaneStatus.HELD and est.cx == pytest.approx(cx)
    assert det.detect(blank).estimate.status == LaneStatus.NO_LINES
    assert det.detect(_bars([60, 340])).estimate.status == LaneStatus.TWO_LINES  # and recovers
    never = create("kmeans", {"max_held_frames": 0})
    never.detect(_bars([60, 340]))
    assert never.detect(blank).estimate.status == LaneStatus.NO_LINES


def test_kmeans_ignores_a_saturated_row_and_wide_blobs() -> None:
    det = create("kmeans")
    cx = det.detect(_bars([60, 340])).estimate.cx
    glare = np.full((100, 400), 255, np.uint8)
    assert det.detect(glare).estimate.status == LaneStatus.HELD
    blob = _bars([60, 340])
    blob[40:60, 150:250] = 255  # 100 px wide run on the search row: not paint
    est = det.detect(blob).estimate
    assert est.status == LaneStatus.TWO_LINES and est.cx == pytest.approx(cx, abs=0.01)


def test_kmeans_is_deterministic() -> None:
    mask = F.lane_mask(dataclasses.replace(F.BASE, left="solid", noise_density=0.01))
    a = create("kmeans", {"warm_start": False}).detect(mask).estimate
    b = create("kmeans", {"warm_start": False}).detect(mask).estimate
    assert a.cx == b.cx


# --------------------------------------------------------------------------
# LSRL
# --------------------------------------------------------------------------

@pytest.mark.parametrize("warp_width_frac", (0.25, 1.0))
def test_lsrl_reports_input_coordinates_whatever_the_birds_eye_size(warp_width_frac: float) -> None:
    case = F.case("offset_right")
    est = run_case("lsrl", case, {"warp_width_frac": warp_width_frac, "warp_height_frac": 0.5})
    assert 0.0 <= est.cy < F.ROI_HEIGHT
    assert abs(error_px(est, case.scene)) <= TOLERANCE_PX["lsrl"]
    # The lines are reported in input pixels too: the right line's lower end near the true line.
    right = max(est.lines, key=lambda s: s[0] + s[2])
    y = right[3]
    truth = float(np.interp(y, np.arange(F.ROI_HEIGHT), F.true_line_px(case.scene, "right")))
    assert abs(right[2] - truth) <= 6.0


def test_lsrl_edge_fallback_is_the_papers_and_biased() -> None:
    case = F.case("right_only")
    edge = run_case("lsrl", case, {"fallback": "edge"})
    width = run_case("lsrl", case, {"fallback": "lane_width"})
    assert edge.status == width.status == LaneStatus.ONE_LINE
    # A left line assumed at the bird's-eye edge (0.75 m outside the true one) pulls the centre left.
    assert error_px(edge, case.scene) < -20.0
    assert abs(error_px(width, case.scene)) <= TOLERANCE_PX["lsrl"]


def test_lsrl_dynamic_midpoint_follows_the_lane() -> None:
    """After seeing the lane shifted left, a lone right line left of the image centre is still the right line."""
    # The vehicle drifts right of the lane centre (0 -> 0.7 m): the lane, and the midpoint, move left.
    seq = [dataclasses.replace(F.BASE, left="solid", lateral_m=lat) for lat in (0.0, 0.35, 0.7)]
    # Vehicle 1.8 m right of the centre: the right line is 0.3 m left of the camera, the left one off-image.
    last = dataclasses.replace(F.BASE, left="none", lateral_m=1.8)
    dynamic = create("lsrl")
    static = create("lsrl", {"dynamic_midpoint": False})
    for det in (dynamic, static):
        for scene in seq:
            det.detect(F.lane_mask(scene))
    # Left of the centre column, the static split calls it a left line and puts the lane to its right.
    assert error_px(static.detect(F.lane_mask(last)).estimate, last) > 100.0
    assert abs(error_px(dynamic.detect(F.lane_mask(last)).estimate, last)) <= 2 * TOLERANCE_PX["lsrl"]
    dynamic.reset()
    assert error_px(dynamic.detect(F.lane_mask(last)).estimate, last) > 100.0  # reset forgot the midpoint


# --------------------------------------------------------------------------
# DBSCAN
# --------------------------------------------------------------------------

def test_dbscan_paper_centroid_mode_is_biased_on_dashed_lines() -> None:
    """The paper's mean of centroids vs. the default common-row mean, on the dashed centre line."""
    case = F.case("straight")
    paper = run_case("dbscan", case, {"centre_mode": "centroid"})
    common_row = run_case("dbscan", case)
    assert paper.status == common_row.status == LaneStatus.TWO_LINES
    # The dash piece's centroid is low in the image, the edge line's high: their mean is ~20 px off.
    assert 10.0 < abs(error_px(paper, case.scene)) < 35.0
    assert abs(error_px(common_row, case.scene)) <= TOLERANCE_PX["dbscan"]


def test_dbscan_single_line_steers_away_from_it() -> None:
    for case_name in ("right_only", "left_only"):
        case = F.case(case_name)
        est = run_case("dbscan", case)
        line = est.lines[0]
        line_x = 0.5 * (line[0] + line[2])
        assert (est.cx < line_x) == (case_name == "right_only")


def test_dbscan_zero_downsampling_percent_runs() -> None:
    """percent_downsample = 0 divided by zero in the REU node; here it keeps one point (no cluster)."""
    est = create("dbscan", {"point_source": "raster", "percent_downsample": 0.0}).detect(
        F.case("straight_solid").mask).estimate
    assert est.status == LaneStatus.NO_LINES


@pytest.mark.parametrize("case_name", ("straight", "curve_left", "dashed_phase", "stop_bar"))
def test_dbscan_every_hough_input_and_point_source_finds_the_centre(case_name: str) -> None:
    """The fast path (run centres, sampled segments) against the REU node's (Canny edges, drawn pixels)."""
    case = F.case(case_name)
    for thin in (True, False):
        for source in ("segments", "raster"):
            est = run_case("dbscan", case, {"hough_thin": thin, "point_source": source})
            assert est.status == LaneStatus.TWO_LINES, (thin, source)
            assert abs(error_px(est, case.scene)) <= TOLERANCE_PX["dbscan"], (thin, source)


def test_dbscan_sampled_points_lie_on_the_segments_inside_the_image_without_duplicates() -> None:
    det = create("dbscan", {"sample_step_px": 5.0, "max_points": 2000})
    segs = np.array([[10, -50, 10, 100], [10, 0, 10, 100], [300, 0, 200, 99]], np.float32)  # first two overlap
    pts = det.points(segs, (100, 320))
    assert pts[:, 1].min() >= 0 and pts[:, 1].max() <= 99 and pts[:, 0].max() <= 319
    cells = {(int(x // 5), int(y // 5)) for x, y in pts}
    assert len(cells) == len(pts)  # one point per 5 px cell: the overlap added none
    on_first = np.abs(pts[:, 0] - 10) < 1e-3
    assert 19 <= on_first.sum() <= 21  # 100 px at 5 px, once
    t = (pts[~on_first, 1]) / 99.0  # the slanted segment: x = 300 - 100 t
    np.testing.assert_allclose(pts[~on_first, 0], 300 - 100 * t, atol=1e-3)
    assert len(create("dbscan", {"sample_step_px": 1.0, "max_points": 50}).points(segs, (100, 320))) == 50


def test_dbscan_min_cluster_points_rejects_small_clusters() -> None:
    mask = F.case("straight_solid").mask
    assert create("dbscan", {"min_cluster_points": 2000}).detect(mask).estimate.status == LaneStatus.NO_LINES


# --------------------------------------------------------------------------
# Shared steps (common.py)
# --------------------------------------------------------------------------

def test_fit_x_of_y_recovers_lines_including_vertical() -> None:
    y = np.arange(0, 50, dtype=np.float64)
    m, b = common.fit_x_of_y(np.stack([0.5 * y + 3.0, y], 1))
    assert m == pytest.approx(0.5) and b == pytest.approx(3.0)
    m, b = common.fit_x_of_y(np.stack([np.full_like(y, 7.0), y], 1))  # vertical: y = mx + b has no slope
    assert m == pytest.approx(0.0, abs=1e-12) and b == pytest.approx(7.0)
    assert common.fit_x_of_y(np.array([[1.0, 5.0], [9.0, 5.0]])) is None  # horizontal
    assert common.fit_x_of_y(np.array([[1.0, 5.0]])) is None


def test_filter_and_extend_segments() -> None:
    segs = np.array([[0, 0, 100, 0], [0, 0, 0, 50], [0, 0, 10, 30], [5, 5, 5, 5]], np.float32)
    kept = common.filter_segments(segs, min_length_px=20.0, min_abs_slope=0.5)
    np.testing.assert_array_equal(kept, segs[[1, 2]])
    ext = common.extend_segments(kept, 2.0, 40.0)
    np.testing.assert_allclose(ext[0], kept[0])  # 50 px long: not a candidate
    np.testing.assert_allclose(common.segment_lengths(ext[1:]), 2.0 * common.segment_lengths(kept[1:]), rtol=1e-5)
    np.testing.assert_allclose(0.5 * (ext[1, :2] + ext[1, 2:]), 0.5 * (kept[1, :2] + kept[1, 2:]))
    np.testing.assert_array_equal(kept, segs[[1, 2]])  # not modified in place


def test_sample_segments_and_downsampling() -> None:
    pts, idx = common.sample_segments(np.array([[0, 0, 0, 10], [5, 0, 5, 4]], np.float32), 2.0)
    assert len(pts) == 6 + 3 and set(idx.tolist()) == {0, 1}
    assert pts[:, 1].max() == pytest.approx(10.0)
    many = np.arange(1000, dtype=np.float32).reshape(-1, 2)
    assert len(common.downsample_points(many, 10.0, 1000)) == 50
    assert len(common.downsample_points(many, 100.0, 40)) == 40
    assert len(common.downsample_points(many, 0.0, 1000)) == 1


def test_run_centres_marks_the_middle_of_each_run_once() -> None:
    mask = np.zeros((4, 12), np.uint8)
    mask[0, 2:7] = 255   # odd run 2..6 -> 4
    mask[1, 2:6] = 255   # even run 2..5 -> 3 (the left middle)
    mask[1, 9:12] = 255  # a second run in the row, touching the right border -> 10
    mask[2, 0] = 255     # a one-pixel run at the left border, right after the border run above
    before = mask.copy()
    out = common.run_centres(mask)
    np.testing.assert_array_equal(mask, before)
    assert [tuple(p) for p in np.argwhere(out)] == [(0, 4), (1, 3), (1, 10), (2, 0)]
    assert set(np.unique(out).tolist()) == {0, 255}
    again = common.run_centres(np.zeros_like(mask), out)  # the buffer is reused and cleared
    assert again is out and not again.any()


def test_dedupe_points_keeps_the_first_per_cell_in_order() -> None:
    pts = np.array([[0.5, 0.5], [9.0, 9.0], [1.5, 1.0], [12.0, 1.0], [9.5, 9.9], [-3.0, 0.0]], np.float32)
    np.testing.assert_array_equal(common.dedupe_points(pts, 4.0), pts[[0, 1, 3, 5]])
    assert len(common.dedupe_points(pts[:1], 4.0)) == 1


def test_clusters_nearest_bottom() -> None:
    pts = np.array([[0, 10], [1, 11], [50, 90], [51, 95], [99, 40], [98, 41], [7, 99]], np.float32)
    labels = np.array([0, 0, 1, 1, 2, 2, -1])
    chosen = common.clusters_nearest_bottom(pts, labels, 2, min_points=2)
    assert [c[:, 1].max() for c in chosen] == [95.0, 41.0]  # noise at y = 99 ignored
    assert common.clusters_nearest_bottom(pts, labels, 2, min_points=3) == []


def test_geometry_helpers() -> None:
    assert common.lane_offset_px(0, 101, 200, 0.1, 0.3) == pytest.approx(20.0)
    assert common.lane_offset_px(100, 101, 200, 0.1, 0.3) == pytest.approx(60.0)
    assert common.lane_offset_px(50, 101, 200, 0.1, 0.3) == pytest.approx(40.0)
    src = np.array([[10, 0], [90, 0], [120, 50], [-20, 50]], np.float64)
    dst = np.array([[0, 0], [63, 0], [63, 99], [0, 99]], np.float64)
    m, inv = common.perspective_matrices(src, dst)
    np.testing.assert_allclose(common.transform_points(m, src), dst, atol=1e-6)
    np.testing.assert_allclose(common.transform_points(inv, dst), src, atol=1e-6)
    with pytest.raises(ValueError):
        common.perspective_matrices(np.array([[0, 0], [1, 1], [2, 2], [3, 3]]), dst)
    with pytest.raises(ValueError):
        common.make_estimate(LaneStatus.ONE_LINE, float("nan"), 1.0, np.zeros((4, 4), np.uint8))


# --------------------------------------------------------------------------
# Through lane_following.synth and the real Preprocessor
# --------------------------------------------------------------------------

SYNTH_SCENES = {
    "straight": {},
    "curve_left": {"curvature_1pm": 0.06},
    "curve_right": {"curvature_1pm": -0.06},
    "dashed": {"left_line": "dashed", "dash_phase_m": 1.0},
    "offset_heading": {"lateral_offset_m": 0.3, "heading_rad": 0.04},
    "left_missing": {"left_line": "none"},
    "shadows": {"shadows": 4, "shadow_strength": 0.5},
    "clutter": {"clutter": 5},
}
# Preprocessing adds blur and thresholding of anti-aliased paint (~1 px per border): +2 px over the masks.
SYNTH_EXTRA_PX = 2.0


@pytest.fixture(scope="module")
def synth_masks():
    synth = pytest.importorskip("lane_following.synth")
    preprocess = pytest.importorskip("lane_following.preprocess")
    pre = preprocess.Preprocessor()
    out = {}
    for kind, changes in SYNTH_SCENES.items():
        frame = synth.render_road(synth.RoadScene(seed=3, **changes))
        result = pre.process(frame.image)
        out[kind] = (result.image, result.roi, frame.center_x)
    return out


@pytest.mark.parametrize("name", CLASSICAL)
@pytest.mark.parametrize("kind", sorted(SYNTH_SCENES))
def test_synth_frames_through_the_preprocessor(name: str, kind: str, synth_masks) -> None:
    mask, roi, center_x = synth_masks[kind]
    est = create(name).detect(mask).estimate
    assert est.has_center, "%s found no lane on %s" % (name, kind)
    truth = float(np.interp(est.cy + roi[1], np.arange(len(center_x)), center_x))
    err = est.cx + roi[0] - truth
    assert math.isfinite(truth)
    assert abs(err) <= TOLERANCE_PX[name] + SYNTH_EXTRA_PX, "%s on %s: %.1f px" % (name, kind, err)


def test_two_line_centre_modes() -> None:
    ys = np.arange(0.0, 101.0)
    solid = np.stack([400.0 - ys, ys], 1)  # x = 400 - y over rows 0..100
    dash = np.stack([100.0 + ys[80:], ys[80:]], 1)  # x = 100 + y over rows 80..100
    fits = [common.fit_x_of_y(solid), common.fit_x_of_y(dash)]
    # The paper: mean of the centroids (350, 50) and (190, 90).
    assert common.two_line_centre([solid, dash], fits, "centroid") == pytest.approx((270.0, 70.0))
    # Common row: the mean centroid row 70 moved into rows 80..100 that both reach; lines at 320 and 180.
    assert common.two_line_centre([solid, dash], fits, "common_row") == pytest.approx((250.0, 80.0))
    # Disjoint rows: evaluated inside the shorter cluster's rows (only the long fit extrapolates).
    upper = solid[:50]
    fits2 = [common.fit_x_of_y(upper), fits[1]]
    cx, cy = common.two_line_centre([upper, dash], fits2, "common_row")
    assert cy == pytest.approx(80.0) and cx == pytest.approx(0.5 * (320.0 + 180.0))


# K-Means alternate bands: the search row alone misses lanes wider than the view there, and rows washed out by
# glare; the nearest other band that shows the lane gives it (alt_bands; 0 = the paper's single band).

def _blank_band(mask: np.ndarray, det) -> np.ndarray:
    """``mask`` with the search band and 20 rows around it erased (glare or a gap in the paint there)."""
    row = det._search_rows(mask.shape[0])[0]
    out = mask.copy()
    out[max(0, row - 20): row + 21] = 0
    return out


def test_kmeans_width_scale_follows_the_perspective_of_the_course_camera() -> None:
    """Lane width in px at a row over the width at the search row, against the exact drawing of a 3 m lane."""
    det = create("kmeans")
    left, right = F.true_line_px(F.BASE, "left"), F.true_line_px(F.BASE, "right")
    width = right - left
    h = len(width)
    row = det._search_rows(h)[0]
    for y in (10, 60, 200, 250):
        assert det.width_scale(y, h) == pytest.approx(width[y] / width[row], rel=0.02)
    assert det.width_scale(row, h) == 1.0


def test_kmeans_wide_lane_is_found_on_a_higher_band() -> None:
    """A 4.2 m lane: both lines lie outside the 640 px ROI at the search row, inside it higher up."""
    scene = dataclasses.replace(F.BASE, lane_width_m=4.2, left="solid")
    mask = F.lane_mask(scene)
    paper = create("kmeans", {"alt_bands": 0}).detect(mask).estimate
    assert paper.status == LaneStatus.NO_LINES
    det = create("kmeans")
    est = det.detect(mask).estimate
    assert est.status == LaneStatus.TWO_LINES and est.cy < det._search_rows(mask.shape[0])[0]
    assert abs(error_px(est, scene)) <= TOLERANCE_PX["kmeans"]
    # The lane width is learnt, projected to the search row: a right line alone there (the car moved right
    # and the left line left the view) then gives the centre with the wide lane's width, not the assumed 3 m.
    moved = dataclasses.replace(scene, lateral_m=0.6)
    right_only = F.lane_mask(dataclasses.replace(moved, left="none"))
    est = det.detect(right_only).estimate
    assert est.status in (LaneStatus.ONE_LINE, LaneStatus.TWO_LINES)
    assert abs(error_px(est, moved)) <= 3.0 * TOLERANCE_PX["kmeans"]
    fresh = create("kmeans", {"alt_bands": 0}).detect(right_only).estimate  # the assumed 3 m lane width
    assert abs(error_px(fresh, moved)) > 20.0


def test_kmeans_one_line_on_another_band_uses_the_lane_width_at_that_row() -> None:
    """No paint in the search band (glare), one line elsewhere: the other line is assumed at the width of the
    lane at that band's row (it narrows toward the horizon), not at the search row's."""
    case = F.case("left_only")
    det = create("kmeans")
    mask = _blank_band(case.mask, det)
    assert create("kmeans", {"alt_bands": 0}).detect(mask).estimate.status == LaneStatus.NO_LINES
    est = det.detect(mask).estimate
    assert est.status == LaneStatus.ONE_LINE
    assert abs(error_px(est, case.scene)) <= 4.0
    # Without the perspective scaling (horizon far above: every row the search row's width) it is well off.
    flat = create("kmeans", {"horizon_row_frac": -20.0}).detect(mask).estimate
    assert abs(error_px(flat, case.scene)) > 15.0


def test_kmeans_two_lines_on_another_band_win_over_one_line_in_the_search_band() -> None:
    """A dash gap at the search row leaves the edge line alone there: the nearest band showing both lines
    gives a measured centre (alt_on_one_line), not one built from an assumed line."""
    scene = dataclasses.replace(F.BASE, lateral_m=0.2, left="solid")
    mask = F.lane_mask(scene)
    det = create("kmeans")
    row = det._search_rows(mask.shape[0])[0]
    mask[row - 20: row + 21, : mask.shape[1] // 2] = 0  # the left line gone around the search row
    est = det.detect(mask).estimate
    assert est.status == LaneStatus.TWO_LINES and est.cy != row
    assert abs(error_px(est, scene)) <= TOLERANCE_PX["kmeans"]
    only = create("kmeans", {"alt_on_one_line": False}).detect(mask).estimate
    assert only.status == LaneStatus.ONE_LINE and only.cy == row


def test_kmeans_alternate_bands_change_nothing_when_the_search_band_shows_two_lines() -> None:
    for name in TWO_LINE_CASES:
        case = F.case(name)
        a = run_case("kmeans", case)
        b = run_case("kmeans", case, {"alt_bands": 0})
        assert a == dataclasses.replace(b, processing_ms=a.processing_ms), name


def test_kmeans_drops_flat_blobs_such_as_sunlit_strips_between_tree_shadows() -> None:
    """A bright strip across the lane at a shallow angle (between two tree shadows) crosses the search band as a
    run as narrow as paint; the slope limit drops it, so it is not taken for the left line."""
    scene = dataclasses.replace(F.BASE, left="none")
    mask = F.lane_mask(scene)
    det = create("kmeans")
    row = det._search_rows(mask.shape[0])[0]
    strip = np.zeros_like(mask)
    # 10 px thick, dy/dx = 0.25 (14 deg), from x = 40 to 260 around the search row
    for x in range(40, 260):
        y = int(round(row - 25 + 0.25 * (x - 40)))
        strip[max(0, y - 5): y + 5, x] = 255
    mask = np.maximum(mask, strip)
    flat = create("kmeans", {"min_abs_slope": 0.0}).detect(mask).estimate
    assert flat.status == LaneStatus.TWO_LINES  # the strip taken for the left line
    assert abs(error_px(flat, scene)) > 40.0
    est = det.detect(mask).estimate
    assert est.status == LaneStatus.ONE_LINE
    assert abs(error_px(est, scene)) <= 4.0
