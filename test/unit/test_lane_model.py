"""lane_model: the metric lane model from lines against the simulator's ground truth, the tracker (blind gap
on a curve, a wild measurement, declared loss), the held lane centre, the look-ahead point."""
from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np
import pytest

from lane_following.geometry import CameraGeometry
from lane_following.lane import LaneEstimate, LaneStatus
from lane_following.lane_model import (
    LaneModel,
    LaneModelConfig,
    LaneModelEstimator,
    LaneModelStatus,
    LaneTracker,
    centerline_points,
    guide_detector,
    lateral_residuals,
    line_guides,
    lookahead_point,
    measure,
)
from lane_following.sim.camera import CameraModel
from lane_following.sim.course import lot_h_replica

CAM = CameraModel()
GEO = CameraGeometry.from_sim_camera(CAM)
ROI_Y0 = 216  # the course preprocessor's crop_top_frac 0.45 of 480 rows
ROI = (0.0, float(ROI_Y0))
ROI_W, ROI_H = 640, 480 - ROI_Y0


@pytest.fixture(scope="module")
def course():
    return lot_h_replica()


def _pose(lane, s: float, d: float = 0.0, psi: float = 0.0) -> Tuple[float, float, float]:
    x, y, yaw = lane.pose_at(s)
    return x - d * math.sin(yaw), y + d * math.cos(yaw), yaw + psi


def _vehicle_frame(pose, pts: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rel = pts - np.array(pose[:2])
    return np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])


def _truth_estimate(lane, pose, shift_m: float = 0.0) -> LaneEstimate:
    """The ground-truth boundary lines seen from ``pose``, as short segments in ROI pixels (what a
    multi-segment detector reports); ``shift_m`` moves them sideways (a wild measurement)."""
    segs: List[Tuple[float, float, float, float]] = []
    _truth_estimate.sides_seen = 0
    for off in (lane.half_width_m + shift_m, -lane.half_width_m + shift_m):
        pts = lane.offset_points(off)
        pv = _vehicle_frame(pose, pts)
        uv = CAM.project_world(pose, pts)
        ok = (pv[:, 0] > 0.5) & (pv[:, 0] < 20.0) & np.isfinite(uv).all(axis=1)
        ok &= (uv[:, 0] >= 0) & (uv[:, 0] < ROI_W) & (uv[:, 1] >= ROI_Y0) & (uv[:, 1] < 480)
        idx = np.flatnonzero(ok)
        _truth_estimate.sides_seen += int(len(idx) > 5)
        for a in range(0, len(idx) - 5, 5):
            if idx[a + 5] - idx[a] != 5:
                continue
            p, q = uv[idx[a]], uv[idx[a + 5]]
            segs.append((float(p[0]), float(p[1] - ROI_Y0), float(q[0]), float(q[1] - ROI_Y0)))
    if not segs:
        return LaneEstimate.none(ROI_W, ROI_H)
    return LaneEstimate(LaneStatus.TWO_LINES, 320.0, 100.0, ROI_W, ROI_H, tuple(segs), 1.0)


def _truth_centre_at(lane, pose, x_ahead: float) -> Tuple[float, float]:
    """True centre line lateral position (m) and direction (rad) at ``x_ahead`` m in the vehicle frame."""
    pv = _vehicle_frame(pose, lane.points)
    near = np.flatnonzero((pv[:, 0] > 0.0) & (pv[:, 0] < 15.0) & (np.abs(pv[:, 1]) < 5.0))
    i = near[np.argmin(np.abs(pv[near, 0] - x_ahead))]
    j = (i + 1) % len(pv)
    f = (x_ahead - pv[i, 0]) / (pv[j, 0] - pv[i, 0])
    y = pv[i, 1] + f * (pv[j, 1] - pv[i, 1])
    return float(y), float(math.atan2(pv[j, 1] - pv[i, 1], pv[j, 0] - pv[i, 0]))


def _model_centre_at(model: LaneModel, x_ahead: float) -> Tuple[float, float]:
    pts = centerline_points(model, np.linspace(0.0, 15.0, 3001))
    k = int(np.argmin(np.abs(pts[:, 0] - x_ahead)))
    return float(pts[k, 1]), float(math.atan2(pts[k + 1, 1] - pts[k - 1, 1], pts[k + 1, 0] - pts[k - 1, 0]))


# ------------------------------------------------------------------ one frame

@pytest.mark.parametrize("lane_name", ["outer", "inner"])
@pytest.mark.parametrize("d,psi", [(0.0, 0.0), (0.4, 0.05), (-0.3, -0.08)])
def test_single_frame_model_matches_truth_where_the_camera_sees(course, lane_name, d, psi) -> None:
    """The course ROI sees the ground 2.5-4.6 m ahead of the rear axle: there the centre line's position and
    direction are measured within 8 cm / 0.1 rad (the worst case: the 4 m and 7 m corners, where 2 m of
    visible line hardly shows the curvature; on straights see below), the lane width within 10 cm."""
    lane = course.lanes[lane_name]
    tested = 0
    for s in np.linspace(0.0, lane.length_m, 24, endpoint=False):
        pose = _pose(lane, s, d, psi)
        est = _truth_estimate(lane, pose)
        if _truth_estimate.sides_seen < 2:
            continue  # one line in a corner: which side it is shows only over time (the tracker)
        tested += 1
        m = measure(est, GEO, ROI)
        assert m.status == LaneModelStatus.MEASURED and m.valid
        y_true, dir_true = _truth_centre_at(lane, pose, 3.5)
        y_m, dir_m = _model_centre_at(m, 3.5)
        assert abs(y_m - y_true) < 0.08, (s, y_m, y_true)
        assert abs(dir_m - dir_true) < 0.10, (s, dir_m, dir_true)
        assert abs(m.lane_width_m - 2 * lane.half_width_m) < 0.1, (s, m.lane_width_m)
        assert m.lateral_offset_var > 0 and m.heading_error_var > 0 and m.curvature_var > 0
    assert tested >= 5


def test_single_frame_on_a_straight_gives_offset_heading_curvature(course) -> None:
    lane = course.lanes["outer"]
    s = next(s for s in np.arange(0.0, lane.length_m, 0.5)
             if all(abs(lane.curvature_at(s + k)) < 1e-6 for k in np.arange(-1.0, 8.0, 0.5)))
    for d, psi in ((0.0, 0.0), (0.4, 0.05), (-0.3, -0.08)):
        m = measure(_truth_estimate(lane, _pose(lane, s, d, psi)), GEO, ROI)
        assert abs(m.lateral_offset_m - d) < 0.05 and abs(m.heading_error_rad - psi) < 0.025
        assert abs(m.curvature) < 0.01


def test_no_lines_is_none_and_one_line_uses_the_width_prior(course) -> None:
    assert measure(LaneEstimate.none(ROI_W, ROI_H), GEO, ROI).status == LaneModelStatus.NONE
    lane = course.lanes["outer"]
    s = 14.0  # a straight
    est = _truth_estimate(lane, _pose(lane, s, 0.3))
    right = tuple(seg for seg in est.lines if seg[0] > 320.0)
    m = measure(LaneEstimate(LaneStatus.ONE_LINE, 320.0, 100.0, ROI_W, ROI_H, right, 0.5), GEO, ROI)
    assert abs(m.lateral_offset_m - 0.3) < 0.1 and m.confidence == 0.5


# ------------------------------------------------------------------ the tracker

def _drive(course, lane_name: str, s0: float, seconds: float, speed: float, d: float,
           blind: Optional[Tuple[float, float]] = None, config: Optional[LaneModelConfig] = None,
           wild_at: Optional[float] = None):
    """Drive along the lane at a constant offset ``d``, 30 frames/s of truth lines into a tracker.

    Returns: list of (t, model, truth (d, psi, kappa)) per frame.
    """
    lane = course.lanes[lane_name]
    trk = LaneTracker(config or LaneModelConfig(tracker=True))
    dt = 1.0 / 30.0
    out = []
    prev = None
    for k in range(int(round(seconds / dt))):
        t = k * dt
        s = s0 + speed * t
        pose = _pose(lane, s, d)
        if prev is not None:
            trk.predict(math.hypot(pose[0] - prev[0], pose[1] - prev[1]),
                        (pose[2] - prev[2] + math.pi) % (2 * math.pi) - math.pi)
        prev = pose
        seen = blind is None or not blind[0] <= t < blind[1]
        wild = wild_at is not None and abs(t - wild_at) < dt / 2
        est = _truth_estimate(lane, pose, shift_m=1.6 if wild else 0.0) if seen else None
        m = trk.update(est, GEO, ROI)
        out.append((t, m, (d, 0.0, float(lane.curvature_at(s)))))
    return out


def test_tracker_holds_through_a_half_second_blind_gap_on_a_curve(course) -> None:
    lane = course.lanes["inner"]
    # a stretch of the inner lane of constant curvature (R = 10 m)
    s0 = next(s for s in np.arange(0.0, lane.length_m, 0.5)
              if all(abs(lane.curvature_at(s + k) + 0.1) < 0.01 for k in np.arange(0.0, 6.0, 0.5)))
    frames = _drive(course, "inner", s0, 2.5, 1.5, d=0.25, blind=(2.0, 2.5))
    t, m, truth = frames[-1]
    assert m.status == LaneModelStatus.PREDICTED and m.blind_distance_m > 0.7
    assert abs(m.lateral_offset_m - truth[0]) < 0.1, m
    seen = [fm for ft, fm, _ in frames if ft < 2.0]
    assert abs(seen[-1].curvature - truth[2]) < 0.04, seen[-1]
    assert 0.0 < m.confidence < seen[-1].confidence


def test_tracker_rejects_a_single_wild_measurement(course) -> None:
    frames = _drive(course, "outer", 14.0, 2.0, 2.0, d=0.1, wild_at=1.5)
    i = next(i for i, (t, _, _) in enumerate(frames) if abs(t - 1.5) < 1e-6)
    before, wild, after = frames[i - 1][1], frames[i][1], frames[i + 1][1]
    assert wild.status == LaneModelStatus.PREDICTED and wild.lines_rejected >= 2 and wild.lines_used == 0
    assert abs(wild.lateral_offset_m - before.lateral_offset_m) < 0.05
    assert after.status == LaneModelStatus.TRACKED and abs(after.lateral_offset_m - 0.1) < 0.05
    # it is the gate that rejects it: without one the same frame is fused
    ungated = _drive(course, "outer", 14.0, 2.0, 2.0, d=0.1, wild_at=1.5,
                     config=LaneModelConfig(tracker=True, gate_sigma=100.0))
    assert ungated[i][1].status == LaneModelStatus.TRACKED and ungated[i][1].lines_used >= 2


def test_tracker_declares_loss_after_the_configured_distance(course) -> None:
    cfg = LaneModelConfig(tracker=True, loss_distance_m=2.5)
    frames = _drive(course, "outer", 14.0, 3.0, 2.0, d=0.0, blind=(1.0, 99.0), config=cfg)
    blind = [(t, m) for t, m, _ in frames if t >= 1.0]
    lost_at = next(t for t, m in blind if m.status == LaneModelStatus.LOST)
    # 2.0 m/s: 2.5 m is 1.25 s after the last frame with lines (t = 1.0 - 1/30 s)
    assert abs((lost_at - (1.0 - 1 / 30.0)) * 2.0 - 2.5) <= 2.0 / 30.0 + 1e-6
    held = [m for t, m in blind if t < lost_at]
    assert all(m.status == LaneModelStatus.PREDICTED for m in held)
    assert all(a.confidence > b.confidence for a, b in zip(held, held[1:]))
    assert all(m.status == LaneModelStatus.LOST and m.confidence == 0.0 for t, m in blind if t >= lost_at)


def test_tracker_restarts_when_the_lane_really_moved(course) -> None:
    """A shift that persists for max_rejected_frames frames is the lane, not an outlier."""
    lane = course.lanes["outer"]
    trk = LaneTracker(LaneModelConfig(tracker=True, max_rejected_frames=3))
    pose = _pose(lane, 14.0)
    for _ in range(10):
        trk.update(_truth_estimate(lane, pose), GEO, ROI)
    moved = [trk.update(_truth_estimate(lane, pose, shift_m=-1.0), GEO, ROI) for _ in range(4)]
    assert [m.status for m in moved[:3]] == [LaneModelStatus.PREDICTED] * 3
    assert moved[3].status == LaneModelStatus.TRACKED and abs(moved[3].lateral_offset_m - 1.0) < 0.1


def test_estimator_holds_the_centre_then_reports_no_lines(course) -> None:
    lane = course.lanes["outer"]
    est = LaneModelEstimator(LaneModelConfig(tracker=True, loss_distance_m=1.0))
    pose = _pose(lane, 14.0, 0.2)
    seen = _truth_estimate(lane, pose)
    m, out = est.process(seen, GEO, ROI)
    assert m.status == LaneModelStatus.TRACKED and out is seen
    m, out = est.process(LaneEstimate.none(ROI_W, ROI_H), GEO, ROI, distance_m=0.1)
    assert m.status == LaneModelStatus.PREDICTED and out.status == LaneStatus.HELD
    assert out.cy == seen.cy and out.confidence == m.confidence
    # the held centre is the tracked centre line's column on that row: left of the image centre (car is left)
    assert out.cx > 320.0
    m, out = est.process(LaneEstimate.none(ROI_W, ROI_H), GEO, ROI, distance_m=1.0)
    assert m.status == LaneModelStatus.LOST and out.status == LaneStatus.NO_LINES
    off = LaneModelEstimator(LaneModelConfig(tracker=False))
    m, out = off.process(seen, GEO, ROI)
    assert m.status == LaneModelStatus.MEASURED and out is seen


# ------------------------------------------------------------------ look-ahead point

@pytest.mark.parametrize("radius", [4.0, 7.0, 25.0, -10.0])
def test_lookahead_point_lies_on_the_circle(radius) -> None:
    m = LaneModel(LaneModelStatus.TRACKED, 0.0, 0.0, 1.0 / radius, 3.0)
    for L in (2.0, 4.0, 6.0):
        x, y = lookahead_point(m, L)
        assert math.isclose(math.hypot(x, y), L, rel_tol=1e-6)
        assert math.isclose(math.hypot(x, y - radius), abs(radius), rel_tol=1e-6)


def test_a_detectors_held_estimate_is_not_fused(course) -> None:
    lane = course.lanes["outer"]
    est = LaneModelEstimator(LaneModelConfig(tracker=True))
    seen = _truth_estimate(lane, _pose(lane, 14.0, 0.2))
    est.process(seen, GEO, ROI)
    held = LaneEstimate(LaneStatus.HELD, seen.cx, seen.cy, seen.width, seen.height, seen.lines, 0.25)
    m, out = est.process(held, GEO, ROI, distance_m=0.1)
    assert m.status == LaneModelStatus.PREDICTED and m.lines_used == 0 and out.status == LaneStatus.HELD


# ------------------------------------------------------------------ the tracker's prediction as a search guide

@pytest.mark.parametrize("kappa", [0.0, 0.1, -0.25])
def test_line_guides_lie_on_the_lines_the_tracker_measures(kappa) -> None:
    """The guide's points are the lines of the state as the tracker's own measurement model has them."""
    model = LaneModel(LaneModelStatus.TRACKED, 0.2, 0.05, kappa, 3.2)
    left, right = line_guides(model, reach_m=8.0, step_m=0.25)
    assert left.shape == right.shape == (33, 2)
    assert np.abs(lateral_residuals(model.state(), left, np.ones(len(left)))).max() < 1e-9
    assert np.abs(lateral_residuals(model.state(), right, -np.ones(len(right)))).max() < 1e-9
    # at the foot point: the lines are w/2 either side of the centre, the vehicle 0.2 m left of it
    assert left[0, 1] == pytest.approx(1.6 - 0.2 * math.cos(0.05), abs=0.02)
    assert right[0, 1] == pytest.approx(-1.6 - 0.2 * math.cos(0.05), abs=0.02)
    assert line_guides(None) is None and line_guides(LaneModel(LaneModelStatus.LOST)) is None


def test_predict_before_the_detector_is_the_same_as_moving_in_process(course) -> None:
    lane = course.lanes["outer"]
    seen = _truth_estimate(lane, _pose(lane, 14.0, 0.2, 0.05))
    later = _truth_estimate(lane, _pose(lane, 15.0, 0.2 + math.sin(0.05), 0.05))
    a, b = LaneModelEstimator(LaneModelConfig(tracker=True)), LaneModelEstimator(LaneModelConfig(tracker=True))
    assert a.predict(1.0, 0.0) is None  # nothing tracked yet
    a.process(seen, GEO, ROI)
    b.process(seen, GEO, ROI)
    first = a.tracker.prediction()
    predicted = a.predict(1.0, 0.0)
    assert predicted.status == LaneModelStatus.PREDICTED
    assert predicted.lateral_offset_m == pytest.approx(first.lateral_offset_m + math.sin(first.heading_error_rad),
                                                       abs=0.01)
    ma, _ = a.process(later, GEO, ROI)  # the motion was applied by predict
    mb, _ = b.process(later, GEO, ROI, distance_m=1.0)
    assert ma.status == mb.status == LaneModelStatus.TRACKED
    assert np.allclose(ma.state(), mb.state(), atol=1e-12)
    assert LaneModelEstimator(LaneModelConfig(tracker=False)).predict(1.0, 0.0) is None


def test_guide_detector_hands_over_the_lines_or_none() -> None:
    class Guided:
        got = "never"

        def set_guide(self, lines):
            self.got = lines

    det = Guided()
    assert guide_detector(det, LaneModel(LaneModelStatus.PREDICTED, 0.0, 0.0, 0.0, 3.0))
    assert len(det.got) == 2 and det.got[0][0, 1] == pytest.approx(1.5)
    assert not guide_detector(det, None) and det.got is None  # no prediction: the detector's own guides
    assert not guide_detector(object(), LaneModel(LaneModelStatus.PREDICTED, 0.0, 0.0, 0.0, 3.0))


def test_prepare_guides_and_consumes_the_motion_only_with_the_tracker(course) -> None:
    class Guided:
        got = "never"

        def set_guide(self, lines):
            self.got = lines

    lane = course.lanes["outer"]
    on = LaneModelEstimator(LaneModelConfig(tracker=True))
    on.process(_truth_estimate(lane, _pose(lane, 14.0, 0.2)), GEO, ROI)
    det = Guided()
    assert on.prepare(det, 1.0, 0.01) == (0.0, 0.0) and det.got is not None  # applied, the prediction handed over
    off, det2 = LaneModelEstimator(LaneModelConfig(tracker=False)), Guided()
    assert off.prepare(det2, 1.0, 0.01) == (1.0, 0.01) and det2.got == "never"  # passed on untouched
