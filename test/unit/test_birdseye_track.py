"""The bird's-eye tracking detector (issue 12 item 5): grid, guided search, full search, robust fit, width prior.

Masks come from ``detector_frames`` (exact perspective drawings of the course camera's ROI, the true lane known at
every row) seen through the detector with that camera's exact geometry (``CAMERA``: principal point at the pixel
centre ``(W - 1) / 2``, the vehicle origin under the camera), and from ``lane_following.synth`` through the real
Preprocessor (adaptive extraction) with the preset's geometry, as the bench and the trial run it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import detector_frames as F
from lane_following.detectors import LaneStatus, create
from lane_following.detectors.birdseye_track import (BirdseyeTrackConfig, BirdseyeTrackDetector, _shifted,
                                                     robust_fit, scaled_geometry)
from lane_following.geometry import CameraGeometry
from lane_following.params import ConfigError

CAMERA = CameraGeometry(fx=F.FOCAL_PX, fy=F.FOCAL_PX, cx=F.CU, cy=F.CV, width=F.WIDTH, height=F.HEIGHT,
                        height_m=F.CAMERA_HEIGHT_M, pitch_rad=F.PITCH_RAD, x_m=0.0, y_m=0.0)
# On the exact masks the centre is the two fitted lines' midpoint: a few mm on the ground, under 1.5 px.
TOL_PX = 1.5
# A line near the image's side border loses its cut rows (whole runs are dropped there): up to 2 px.
BORDER_TOL_PX = 2.0


def detector(**changes) -> BirdseyeTrackDetector:
    det = create("birdseye_track", BirdseyeTrackConfig().replace(**changes) if changes else None)
    det.set_camera(CAMERA)
    return det  # type: ignore[return-value]


def centre_error(est, scene: F.LaneScene) -> float:
    return abs(est.cx - F.truth_at(F.true_centre_px(scene), est.cy))


@pytest.mark.parametrize("scene", [
    F.LaneScene(),
    F.LaneScene(left="solid", lateral_m=0.3, heading_rad=0.04),
    F.LaneScene(lateral_m=-0.25, heading_rad=-0.03, curvature=1.0 / 12.0),
    F.LaneScene(lateral_m=0.1, curvature=-1.0 / 8.0, left="solid"),
], ids=["straight", "offset_heading", "curve_12m", "curve_8m"])
def test_both_lines_found_on_exact_masks(scene: F.LaneScene) -> None:
    est = detector().detect(F.lane_mask(scene)).estimate
    assert est.status == LaneStatus.TWO_LINES
    assert centre_error(est, scene) < TOL_PX
    # Each line's segments lie on the true line (px, at the segments' end rows).
    half = len(est.lines) // 2  # segments_per_line segments for each line, the left line's first
    assert half == BirdseyeTrackConfig().segments_per_line
    for side, segs in (("left", est.lines[:half]), ("right", est.lines[half:])):
        truth = F.true_line_px(scene, side)
        for x1, y1, x2, y2 in segs:
            for x, y in ((x1, y1), (x2, y2)):
                assert abs(x - F.truth_at(truth, y)) < 3.0, (side, x, y)


def test_synthetic_frames_through_the_preprocessor() -> None:
    """A rendered road through the adaptive preprocessor and the preset's camera (as bench and trial)."""
    from lane_following.cli.cmd_detect import centre_error_px, detect_frame, setup_pipeline
    from lane_following.synth import RoadScene, render_road

    pre, det = setup_pipeline("birdseye_track", "course")
    for scene in (RoadScene(), RoadScene(lateral_offset_m=0.3, heading_rad=0.04, curvature_1pm=0.05,
                                         left_line="dashed"), RoadScene(lateral_offset_m=-0.2, curvature_1pm=-0.1)):
        frame = render_road(scene)
        det.reset()
        result, out, _ = detect_frame(pre, det, frame.image)
        assert out.estimate.status == LaneStatus.TWO_LINES, scene
        assert centre_error_px(out.estimate, result.roi, frame.center_x) < 2.0, scene


def test_guided_search_follows_a_moving_lane() -> None:
    """The vehicle drifts 1 m across the lane in 5 cm steps: each frame is found in the windows of the last."""
    det = detector()
    for k, lateral in enumerate(np.arange(-0.5, 0.5001, 0.05)):
        scene = F.LaneScene(lateral_m=float(lateral), heading_rad=0.02, dash_phase_m=0.07 * k)
        est = det.detect(F.lane_mask(scene)).estimate
        assert est.has_center and centre_error(est, scene) < BORDER_TOL_PX, (k, lateral)
        assert det.last_search == ("full" if k == 0 else "guided"), k


def test_windows_keep_clutter_out() -> None:
    """A bright blob beside the lane: invisible to the guided search, which only looks near the lines."""
    det = detector()
    clean = F.LaneScene(left="solid")
    det.detect(F.lane_mask(clean))
    est = det.detect(F.lane_mask(dataclasses.replace(clean, blob=True, noise_density=0.005))).estimate
    assert det.last_search == "guided" and est.status == LaneStatus.TWO_LINES
    assert centre_error(est, clean) < TOL_PX


def test_lost_lane_is_found_again_by_the_full_search() -> None:
    det = detector(hold_frames=2)
    det.detect(F.lane_mask(F.LaneScene(lateral_m=-0.4)))
    blank = np.zeros((F.ROI_HEIGHT, F.WIDTH), np.uint8)
    for _ in range(3):  # beyond hold_frames: the guides are dropped
        assert det.detect(blank).estimate.status == LaneStatus.NO_LINES
    moved = F.LaneScene(lateral_m=0.4)
    est = det.detect(F.lane_mask(moved)).estimate
    assert det.last_search == "full" and est.status == LaneStatus.TWO_LINES
    assert centre_error(est, moved) < TOL_PX


def test_a_jump_beyond_the_windows_falls_back_to_the_full_search_in_the_same_frame() -> None:
    det = detector()
    det.detect(F.lane_mask(F.LaneScene(lateral_m=-0.5)))
    jumped = F.LaneScene(lateral_m=0.45)  # 0.95 m: far outside the 0.35 m windows
    est = det.detect(F.lane_mask(jumped)).estimate
    assert det.last_search == "full" and est.status == LaneStatus.TWO_LINES
    assert centre_error(est, jumped) < TOL_PX


@pytest.mark.parametrize("missing", ["left", "right"])
def test_one_line_gives_the_other_at_the_prior_width(missing: str) -> None:
    scene = dataclasses.replace(F.LaneScene(left="solid", lateral_m=0.2, heading_rad=0.03), **{missing: "none"})
    est = detector().detect(F.lane_mask(scene)).estimate
    assert est.status == LaneStatus.ONE_LINE and len(est.lines) == 1
    assert centre_error(est, scene) < 2.0 * TOL_PX
    # A wrong prior moves the centre by half the error (0.4 m -> 0.2 m on the ground: ~30 px at the centre row).
    off = detector(lane_width_m=3.4).detect(F.lane_mask(scene)).estimate
    assert centre_error(off, scene) > 15.0


def test_inferred_line_guides_the_next_frame() -> None:
    """After a one-line frame the missing line is searched where the width prior put it, and found there."""
    det = detector()
    det.detect(F.lane_mask(F.LaneScene(left="none")))
    est = det.detect(F.lane_mask(F.LaneScene())).estimate
    assert det.last_search == "guided" and est.status == LaneStatus.TWO_LINES


def test_two_lines_inconsistent_with_the_width_prior_keep_the_stronger() -> None:
    """Lines 2.0 m apart against a 3.0 +- 0.6 m prior: the dashed (weaker) line is dropped, the solid one kept,
    and the centre is put 1.5 m from it."""
    scene = F.LaneScene(lane_width_m=2.0, left="dashed", right="solid")
    est = detector().detect(F.lane_mask(scene)).estimate
    assert est.status == LaneStatus.ONE_LINE
    right = F.true_line_px(scene, "right")
    (x1, y1, x2, y2), = est.lines
    assert abs(x1 - F.truth_at(right, y1)) < 3.0 and abs(x2 - F.truth_at(right, y2)) < 3.0
    # Where the prior puts the centre: 1.5 m left of the right line (a 3 m lane 0.5 m left of the true centre).
    wide = dataclasses.replace(scene, lane_width_m=3.0, lateral_m=0.5)
    assert centre_error(est, wide) < 2.0 * TOL_PX
    # With a prior that fits, both are kept.
    assert detector(lane_width_m=2.0, window_half_m=0.3, search_half_m=0.3,
                    width_tolerance_m=0.3).detect(F.lane_mask(scene)).estimate.status == LaneStatus.TWO_LINES


def test_running_width_follows_consistent_frames() -> None:
    det = detector(width_adapt=0.5)
    for _ in range(10):
        det.detect(F.lane_mask(F.LaneScene(lane_width_m=3.3, left="solid")))
    assert abs(det._width - 3.3) < 0.03


def test_huber_fit_ignores_outliers() -> None:
    rng = np.random.default_rng(1)
    t = rng.uniform(-1.0, 1.0, 400)
    y = 0.3 + 0.05 * t + 0.1 * t * t + rng.normal(0.0, 0.01, t.size)
    y[:60] += rng.uniform(0.3, 0.8, 60)  # 15 % of the points on clutter, all on one side
    c = robust_fit(t, y, 2, 0.03, 6, 0.0)
    ols = np.polyfit(t, y, 2)[::-1]
    assert abs(c[0] - 0.3) < 0.02 and abs(c[1] - 0.05) < 0.02 and abs(c[2] - 0.1) < 0.03
    assert abs(ols[0] - 0.3) > 0.05  # the plain least squares is pulled away


def test_parallel_of_a_circle_is_the_concentric_circle() -> None:
    """_shifted gives the line a lane width inside / outside a 10 m circle within a few mm over +-1.5 m."""
    R = 10.0
    t = np.linspace(-1.5, 1.5, 31)
    c = np.array([0.0, 0.0, 1.0 / (2.0 * R)])  # y = t^2 / (2R): the circle through the origin, centre (0, R)
    for d in (1.5, -1.5):
        s = _shifted(c, d)
        exact = R - np.sqrt((R - d) ** 2 - t ** 2)  # circle of radius R - d about (0, R)
        approx = s[0] + s[1] * t + s[2] * t * t
        assert np.max(np.abs(approx - exact)) < 0.01, d


def test_grid_is_computed_once_and_again_on_a_change() -> None:
    det = detector()
    mask = F.lane_mask(F.LaneScene())
    det.detect(mask)
    grid = det._grid
    det.detect(mask)
    assert det._grid is grid
    det.set_camera(CAMERA)  # the same camera: nothing to redo
    det.detect(mask)
    assert det._grid is grid
    det.set_camera(dataclasses.replace(CAMERA, pitch_rad=math.radians(30.0)))
    det.detect(mask)
    assert det._grid is not grid
    grid = det._grid
    det.configure(det.config.replace(bev_width_px=120))
    det.detect(mask)
    assert det._grid is not grid and det._grid.map1.shape[:2] == (96, 120)


def test_scaled_geometry_is_the_same_camera_at_another_size() -> None:
    g = scaled_geometry(CAMERA, 1280, 960)
    assert (g.width, g.height, g.fx, g.cx) == (1280, 960, 2.0 * CAMERA.fx, 2.0 * CAMERA.cx)
    ground = [[3.0, 0.5]]
    np.testing.assert_allclose(g.ground_to_image(ground), 2.0 * CAMERA.ground_to_image(ground))
    assert scaled_geometry(CAMERA, F.WIDTH, F.HEIGHT) is CAMERA


def test_bad_input_gives_a_clear_error() -> None:
    det = detector()
    with pytest.raises(ValueError, match="uint8"):
        det.detect(np.zeros((F.ROI_HEIGHT, F.WIDTH), np.float32))
    with pytest.raises(ValueError, match="larger than the camera frame"):
        det.detect(np.zeros((600, 800), np.uint8))
    up = detector()
    up.set_camera(dataclasses.replace(CAMERA, pitch_rad=math.radians(-40.0)))  # looking up: no ground below
    with pytest.raises(ValueError, match="sees no ground"):
        up.detect(np.zeros((F.ROI_HEIGHT, F.WIDTH), np.uint8))
    with pytest.raises(TypeError, match="CameraGeometry"):
        det.set_camera("ACTor")  # type: ignore[arg-type]


@pytest.mark.parametrize("changes, match", [
    ({"bev_width_px": 4}, "bev_width_px"),
    ({"poly_order": 3}, "poly_order"),
    ({"window_half_m": 3.5}, "window_half_m"),
    ({"huber_m": float("nan")}, "huber_m"),
])
def test_config_out_of_range_is_rejected(changes, match) -> None:
    with pytest.raises(ConfigError, match=match):
        BirdseyeTrackConfig.from_mapping(changes, strict=True)


def test_windows_and_tolerance_are_kept_below_half_a_lane() -> None:
    """Every value the cfg allows runs: a combination that would let one window take both lines is clamped."""
    det = detector(lane_width_m=1.0, window_half_m=2.0, search_half_m=2.0, width_tolerance_m=2.0)
    assert max(det.limits()) < 0.5
    assert detector().limits() == (0.35, 0.4, 0.6)


def test_unknown_config_key_is_rejected() -> None:
    with pytest.raises(ConfigError, match="window_half"):
        create("birdseye_track", {"window_half": 0.3})


def test_debug_image_shows_the_input_and_the_grid() -> None:
    det = detector()
    mask = F.lane_mask(F.LaneScene())
    out = det.detect(mask, debug=True)
    assert out.debug is not None and out.debug.shape[0] == mask.shape[0] and out.debug.shape[1] > mask.shape[1]
    bev = det.birdseye(mask)
    assert bev.shape == (96, 160) and bev.dtype == np.uint8
    # The grid's columns are the ground's lateral axis: both lines appear, about a lane width (3 m) apart.
    cols = np.flatnonzero(bev[-10:].max(axis=0) > 0)
    assert cols.size and (cols.max() - cols.min()) * (2 * 2.6 / 160) == pytest.approx(3.0, abs=0.25)


def _guide_for(scene: F.LaneScene) -> tuple:
    """The scene's left and right lines as vehicle-frame ground points (x forward, y left; the camera's ground
    point is the origin): what the lane tracker predicts when it tracks this scene."""
    x = np.arange(0.0, 30.0, 0.5)
    centre = -F.centre_x_m(scene, x)  # F: X right, Y forward
    half = 0.5 * scene.lane_width_m
    return np.column_stack([x, centre + half]), np.column_stack([x, centre - half])


def test_the_trackers_prediction_guides_the_search() -> None:
    """A lane that moved 0.95 m (beyond the windows around the last fits: a full search without a guide) is found
    in the windows around the tracker's prediction; the prediction serves one frame, then the fits guide again."""
    det = detector()
    det.detect(F.lane_mask(F.LaneScene(lateral_m=-0.5)))
    jumped = F.LaneScene(lateral_m=0.45, heading_rad=0.02)
    det.set_guide(_guide_for(jumped))
    est = det.detect(F.lane_mask(jumped)).estimate
    assert (det.last_guide, det.last_search) == ("tracker", "guided")
    assert est.status == LaneStatus.TWO_LINES and centre_error(est, jumped) < TOL_PX
    est = det.detect(F.lane_mask(jumped)).estimate
    assert (det.last_guide, det.last_search) == ("own", "guided") and centre_error(est, jumped) < TOL_PX


def test_a_wrong_prediction_falls_back_to_the_full_search() -> None:
    det = detector()
    scene = F.LaneScene(lateral_m=0.2)
    det.set_guide(_guide_for(F.LaneScene(lateral_m=-1.3)))  # 1.5 m off: half a lane, no line in its windows
    est = det.detect(F.lane_mask(scene)).estimate
    assert (det.last_guide, det.last_search) == ("tracker", "full")
    assert est.status == LaneStatus.TWO_LINES and centre_error(est, scene) < TOL_PX


def test_guide_from_tracker_off_ignores_the_prediction() -> None:
    det = detector(guide_from_tracker=False)
    det.detect(F.lane_mask(F.LaneScene(lateral_m=-0.5)))
    jumped = F.LaneScene(lateral_m=0.45)
    det.set_guide(_guide_for(jumped))
    est = det.detect(F.lane_mask(jumped)).estimate
    assert (det.last_guide, det.last_search) == ("own", "full") and centre_error(est, jumped) < TOL_PX


def test_a_prediction_that_misses_the_grid_is_no_guide() -> None:
    det = detector()
    far = np.column_stack([np.arange(60.0, 70.0, 0.5), np.zeros(20)])  # all beyond the grid's range
    det.set_guide((far, far - [0.0, 3.0]))
    assert det.detect(F.lane_mask(F.LaneScene())).estimate.status == LaneStatus.TWO_LINES
    assert det.last_guide == "none" and det.last_search == "full"


@pytest.mark.parametrize("bad", [(np.zeros((5, 3)), np.zeros((5, 2))), (np.full((5, 2), np.nan), np.zeros((5, 2))),
                                 ("left", "right"), (np.zeros((5, 2)),)])
def test_set_guide_rejects_malformed_lines(bad) -> None:
    det = detector()
    with pytest.raises(ValueError, match="set_guide"):
        det.set_guide(bad)
    det.set_guide(None)  # and None clears it
    assert det.detect(F.lane_mask(F.LaneScene())).estimate.status == LaneStatus.TWO_LINES


def test_a_guide_along_a_tight_curve_uses_its_first_pass_through_the_grid() -> None:
    """The tracker's lines are arcs 30 m long: on an 8 m curve they come back into the grid's range on the far
    side of the circle, which must not bend the guide (it did: a guide 9 m off, a centre 800 px off)."""
    from lane_following.lane_model import LaneModel, LaneModelStatus, line_guides

    scene = F.LaneScene(curvature=-1.0 / 8.0)  # F: > 0 bends right; the lane model: > 0 turns left
    det = detector()
    det.set_guide(line_guides(LaneModel(LaneModelStatus.PREDICTED, 0.0, 0.0, 1.0 / 8.0, 3.0), reach_m=60.0))
    est = det.detect(F.lane_mask(scene)).estimate
    assert (det.last_guide, det.last_search) == ("tracker", "guided")
    assert est.status == LaneStatus.TWO_LINES and centre_error(est, scene) < TOL_PX


def test_a_line_cut_by_the_image_border_is_used_when_nothing_else_is_seen() -> None:
    """The only line runs out of the image's side (a tight curve does this): its border-cut runs are dropped
    from the normal search (they pull a fit inward), so without ``border_fallback`` the frame is NO_LINES; with
    it (the default) the line is found, slightly inward, and the centre is within a few pixels."""
    scene = F.LaneScene(lateral_m=1.4, heading_rad=0.15, right="none", left="solid")
    mask = F.lane_mask(scene)
    assert detector(border_fallback=False).detect(mask).estimate.status == LaneStatus.NO_LINES
    det = detector()
    est = det.detect(mask).estimate
    assert est.status == LaneStatus.ONE_LINE and det.last_search == "border"
    assert centre_error(est, scene) < 3.0 * BORDER_TOL_PX
    # a frame with a line inside the image never takes the fallback
    det.reset()
    det.detect(F.lane_mask(F.LaneScene(left="solid")))
    assert det.last_search == "full"
