"""DeepLSD detector (paper section VI-5): field -> segment extraction, checkpoints, bundled model, training."""
from __future__ import annotations

import dataclasses
import math
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest

# DeepLSD is the one detector that needs torch (no CPU wheel for Python 3.8 on PyPI): without it, skip all.
torch = pytest.importorskip("torch", reason="DeepLSD needs torch")

from lane_following import synth  # noqa: E402
from lane_following.detectors import DETECTORS, LaneStatus  # noqa: E402
from lane_following.detectors.deeplsd import (BUNDLED_WEIGHTS, DeepLsdConfig, DeepLsdDetector,  # noqa: E402
                                              LineFields, join_line_clusters, load_model, paint_filter, paint_image,
                                              paint_mask, same_line, segments_from_fields)
from lane_following.detectors.deeplsd_net import (OFFICIAL_ARCH, CheckpointError, DeepLSDNet, NetArch,  # noqa: E402
                                                  expected_keys, infer_arch, load_checkpoint, save_checkpoint)
from lane_following.detectors.deeplsd_train import (TrainConfig, line_fields, points_to_segments_distance,  # noqa: E402
                                                    segment_precision_recall, synth_line_polylines, train,
                                                    training_sample)
from lane_following.params import ConfigError  # noqa: E402

TINY = NetArch((4, 4, 8, 8), 4)
ROI_TOP = 216  # the preprocessor's default crop (rows 45%..100% of 480)


def _seg_dist_to_line(seg, a, b) -> np.ndarray:
    """Distances of a segment's two end points to the infinite line through a, b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    u = (b - a) / np.linalg.norm(b - a)
    pts = np.asarray(seg, float).reshape(2, 2) - a
    return np.abs(pts[:, 0] * u[1] - pts[:, 1] * u[0])


def _endpoints_match(seg, a, b, tol) -> bool:
    p, q = np.asarray(seg[:2], float), np.asarray(seg[2:], float)
    a, b = np.asarray(a, float), np.asarray(b, float)
    direct = max(np.linalg.norm(p - a), np.linalg.norm(q - b))
    swapped = max(np.linalg.norm(p - b), np.linalg.norm(q - a))
    return min(direct, swapped) <= tol


# --------------------------------------------------------------------------
# Fields -> segments
# --------------------------------------------------------------------------

LINE_A = ((20.0, 110.0), (70.0, 10.0))
LINE_B = ((140.0, 115.0), (100.0, 20.0))


@pytest.fixture(scope="module")
def two_line_fields():
    pls = [np.array(LINE_A), np.array(LINE_B)]
    return line_fields(pls, (120, 160), 5.0)


def test_line_fields_are_exact_distances() -> None:
    df, ang = line_fields([np.array([[10.0, 20.0], [50.0, 20.0]])], (40, 60), 5.0)
    assert df[20, 30] == pytest.approx(0.0)
    assert df[23, 30] == pytest.approx(3.0)
    assert df[20, 53] == pytest.approx(3.0)  # beyond the end: distance to the end point
    assert df[30, 30] == pytest.approx(5.0)  # saturated
    assert ang[22, 30] == pytest.approx(0.0)
    _, ang_v = line_fields([np.array([[30.0, 5.0], [30.0, 35.0]])], (40, 60), 5.0)
    assert ang_v[20, 31] == pytest.approx(math.pi / 2)


def test_two_known_lines_recovered_with_endpoints(two_line_fields) -> None:
    df, ang = two_line_fields
    segs = segments_from_fields(df, ang, df_threshold_px=3.0)
    assert segs.shape == (2, 4)
    for a, b in (LINE_A, LINE_B):
        assert sum(_endpoints_match(s, a, b, 3.0) for s in segs) == 1, (a, b, segs)
        best = min(segs, key=lambda s: _seg_dist_to_line(s, a, b).max())
        assert _seg_dist_to_line(best, a, b).max() < 0.75  # moved onto the crest, sub-pixel


def test_cut_rows_split_a_curve_into_short_straight_pieces() -> None:
    t = np.linspace(0.0, 1.0, 200)
    curve = np.stack([30.0 + 100.0 * t ** 2, 115.0 - 100.0 * t], axis=1)
    df, ang = line_fields([curve], (120, 160), 5.0)
    cuts = list(range(20, 120, 20))
    segs = segments_from_fields(df, ang, cut_rows=cuts)
    assert len(segs) >= 4
    curve_segs = np.concatenate([curve[:-1], curve[1:]], axis=1)
    for s in segs:
        # every piece lies on the curve ...
        pts = np.linspace(s[:2], s[2:], 10)
        assert points_to_segments_distance(pts, curve_segs).max() < 1.5, s
    # ... and together they cover most of it
    covered = points_to_segments_distance(curve[::5], segs) < 2.0
    assert covered.mean() > 0.85


def test_blank_or_far_fields_give_no_segments() -> None:
    df = np.full((60, 80), 5.0, np.float32)
    assert segments_from_fields(df, np.zeros_like(df)).shape == (0, 4)


def test_angle_field_that_disagrees_rejects_the_segments(two_line_fields) -> None:
    df, ang = two_line_fields
    wrong = np.mod(ang + math.pi / 2, math.pi)  # perpendicular to every line
    assert segments_from_fields(df, wrong).shape == (0, 4)
    assert len(segments_from_fields(df, ang)) == 2


@pytest.mark.parametrize("bad", ["nan", "shape", "ndim"])
def test_invalid_fields_raise(bad, two_line_fields) -> None:
    df, ang = two_line_fields
    df = df.copy()
    if bad == "nan":
        df[3, 3] = np.nan
    elif bad == "shape":
        ang = ang[:, :-1]
    else:
        df = df[None]
    with pytest.raises(ValueError):
        segments_from_fields(df, ang)


# --------------------------------------------------------------------------
# Lane logic: the paint filter and the pieces of one line
# --------------------------------------------------------------------------

def _road_with_marks() -> np.ndarray:
    """``(120, 200) uint8`` road at 120: paint (220) at x 37..43, a tar seam (50) at x 97..103, and two seams
    at x 150..155 and 162..167 with a strip of bare road between them."""
    img = np.full((120, 200), 120, np.uint8)
    img[:, 37:44] = 220
    img[:, 97:104] = 50
    img[:, 150:156] = 50
    img[:, 162:168] = 50
    return img


def test_paint_image_is_the_contrast_above_the_road() -> None:
    img = _road_with_marks()
    paint = paint_image(img, 31)
    assert paint[60, 40] == 100  # 220 - 120
    assert paint[60, 100] == 0 and paint[60, 10] == 0
    # A plain white top-hat (opening only) reports 70 on the bare road between the two seams.
    assert paint[60, 159] == 0
    opened = cv2.morphologyEx(img, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_RECT, (31, 31)))
    assert int(img[60, 159]) - int(opened[60, 159]) == 70
    reach = paint_image(img, 31, reach_px=4)
    assert reach[60, 47] == 100 and reach[60, 48] == 0  # 4 px beyond the stripe's edge, not 5
    assert paint_image(img, 5)[60, 40] == 0  # a window narrower than the stripe takes it for road


def test_paint_filter_keeps_segments_on_paint_only() -> None:
    img = _road_with_marks()
    segs = np.array([[40, 10, 40, 110],     # on the paint
                     [100, 10, 100, 110],   # on a seam
                     [159, 10, 159, 110],   # between two seams
                     [40, 60, 100, 60]],    # from the paint across the road: only its ends are on paint
                    np.float32)
    np.testing.assert_array_equal(paint_filter(segs, paint_image(img, 31), 30.0), segs[:1])
    assert paint_filter(segs, paint_image(img, 31), 101.0).shape == (0, 4)


def test_lane_filter_needs_the_image_for_the_paint_filter() -> None:
    segs = np.array([[40, 10, 40, 110]], np.float32)
    det = DeepLsdDetector(DeepLsdConfig(paint_contrast=30.0))
    with pytest.raises(ValueError, match="image"):
        det.lane_filter(segs, (120, 200))
    with pytest.raises(ValueError, match="shape"):
        det.lane_filter(segs, (120, 200), np.zeros((100, 200), np.uint8))
    assert len(det.lane_filter(segs, (120, 200), _road_with_marks())) == 1
    assert len(DeepLsdDetector(DeepLsdConfig(paint_contrast=0.0)).lane_filter(segs, (120, 200))) == 1


def test_paint_mask_is_the_dilated_threshold_of_the_input() -> None:
    img = _road_with_marks()
    img[:, 70:73] = 170  # exactly the threshold: not brighter, not paint (cv2.THRESH_BINARY, as the original)
    img[:, 80:83] = 171
    plain = paint_mask(img, 170, 1, blur_px=1)
    assert set(np.unique(plain)) == {0, 255}
    assert np.flatnonzero(plain[60]).tolist() == list(range(37, 44)) + [80, 81, 82]
    dilated = paint_mask(img, 170, 5, blur_px=1)  # a 5x5 square: 2 px more on each side
    assert np.flatnonzero(dilated[60]).tolist() == list(range(35, 46)) + list(range(78, 85))
    # Dilating the frame before the threshold (the original's order) gives the same mask.
    grey_dilated = cv2.dilate(img, np.ones((5, 5), np.uint8))
    np.testing.assert_array_equal(dilated, cv2.threshold(grey_dilated, 170, 255, cv2.THRESH_BINARY)[1])
    smooth = paint_mask(img, 170, 5)  # the 5x5 Gaussian softens only the edges
    assert smooth[60, 40] == 255 and smooth[60, 20] == 0 and 0 < smooth[60, 35] < 255
    assert paint_mask(img, 230, 5).max() == 0  # nothing brighter than 230: the network would see black


def _curve(y0: float, y1: float, shift: float = 0.0) -> np.ndarray:
    """Points every 4 rows of a curved lane line ``x = 300 - y + 0.003 y^2`` (+ ``shift``), rows y0..y1."""
    y = np.arange(y0, y1 + 1e-9, 4.0)
    return np.stack([300.0 - y + 0.003 * y ** 2 + shift, y], axis=1).astype(np.float32)


def test_same_line_follows_a_curve_across_a_gap() -> None:
    low, high = _curve(200, 260), _curve(60, 110)  # two dashes 90 rows apart
    assert same_line(low, high, 5.0) and same_line(high, low, 5.0)
    # Continuing the lower dash straight (its own least-squares line) would miss the upper one by ~40 px.
    m, b = np.polyfit(low[:, 1], low[:, 0], 1)
    assert abs(m * 110 + b - high[-1, 0]) > 30.0
    assert not same_line(low, _curve(60, 110, shift=300.0), 80.0)  # the other lane line
    # Pieces that share rows: one line broken by a cut, or two distinct lines.
    assert same_line(_curve(100, 180), _curve(170, 260), 5.0)
    assert not same_line(_curve(100, 260), _curve(100, 260, shift=-250.0), 80.0)
    one_row = np.array([[10.0, 50.0], [20.0, 50.0]], np.float32)
    assert not same_line(one_row, one_row + 1.0, 80.0)  # no lean to follow


def test_join_line_clusters_takes_the_other_line_not_another_dash() -> None:
    low, high = _curve(200, 260), _curve(60, 110)
    right = _curve(20, 100, shift=300.0)  # leaves the image by its side at row 100
    clusters = [low, high, right]  # lowest-reaching first
    plain = join_line_clusters(clusters, 0.0)
    assert len(plain) == 2 and plain[1] is high  # the paper's choice: two dashes of one line
    lines = join_line_clusters(clusters, 80.0)
    assert len(lines) == 2
    assert len(lines[0]) == len(low) + len(high) and np.array_equal(lines[1], right)
    assert len(join_line_clusters([low, high], 80.0)) == 1
    assert join_line_clusters([], 80.0) == []


# --------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------

def test_official_module_names_are_reproduced() -> None:
    keys = expected_keys(OFFICIAL_ARCH)
    for k in ("backbone.block1.0.weight", "backbone.block1.2.running_var", "backbone.block4.5.num_batches_tracked",
              "backbone.deblock4.3.weight", "backbone.deblock1.5.bias", "df_head.0.weight", "df_head.6.weight",
              "angle_head.2.running_mean", "angle_head.6.bias"):
        assert k in keys, k
    state = DeepLSDNet(OFFICIAL_ARCH).state_dict()
    assert tuple(state["backbone.block1.0.weight"].shape) == (64, 1, 3, 3)
    assert tuple(state["backbone.deblock3.0.weight"].shape) == (256, 512, 3, 3)  # upsampled + skip concat
    assert tuple(state["df_head.6.weight"].shape) == (1, 64, 1, 1)
    assert infer_arch(state) == OFFICIAL_ARCH


def test_round_trip_official_format(tmp_path) -> None:
    torch.manual_seed(3)
    net = DeepLSDNet(TINY).eval()
    with torch.no_grad():
        for m in net.modules():  # non-trivial batch-norm statistics, so a lost buffer would show
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    path = tmp_path / "deeplsd_like.tar"
    # The authors' layout: a dict whose "model" is the state_dict, next to entries we ignore.
    torch.save({"model": net.state_dict(), "epoch": 7, "conf": {"line_neighborhood": 5}}, str(path))
    loaded, meta = load_checkpoint(str(path))
    assert meta == {}
    assert loaded.arch == TINY
    x = torch.rand(1, 1, 24, 32)
    with torch.no_grad():
        for a, b in zip(net(x), loaded(x)):
            assert torch.equal(a, b)


def test_save_checkpoint_round_trip_keeps_meta(tmp_path) -> None:
    net = DeepLSDNet(TINY).eval()
    path = tmp_path / "ours.pt"
    save_checkpoint(str(path), net, {"seed": 5, "recipe": "x"})
    loaded, meta = load_checkpoint(str(path))
    assert meta == {"seed": 5, "recipe": "x"}
    for k, v in net.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k]), k


def test_malformed_state_dict_names_missing_and_unexpected_keys(tmp_path) -> None:
    state = DeepLSDNet(TINY).state_dict()
    del state["angle_head.6.weight"]
    state["extra_head.0.weight"] = torch.zeros(1)
    path = tmp_path / "bad.tar"
    torch.save({"model": state}, str(path))
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(str(path))
    assert "missing keys: angle_head.6.weight" in str(err.value)
    assert "unexpected keys: extra_head.0.weight" in str(err.value)


def test_wrong_shapes_and_non_finite_weights_rejected(tmp_path) -> None:
    state = DeepLSDNet(TINY).state_dict()
    state["df_head.6.weight"] = torch.zeros(1, 4, 3, 3)
    torch.save({"model": state}, str(tmp_path / "shape.tar"))
    with pytest.raises(CheckpointError, match="df_head.6.weight has shape"):
        load_checkpoint(str(tmp_path / "shape.tar"))
    state = DeepLSDNet(TINY).state_dict()
    state["df_head.6.bias"] = torch.tensor([float("nan")])
    torch.save({"model": state}, str(tmp_path / "nan.tar"))
    with pytest.raises(CheckpointError, match="NaN"):
        load_checkpoint(str(tmp_path / "nan.tar"))


class _Exploit:
    """A pickle that would create a file when unpickled (stands in for arbitrary code)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_pickle_with_code_is_refused(tmp_path) -> None:
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.tar"
    with open(path, "wb") as f:
        torch.save({"model": DeepLSDNet(TINY).state_dict(), "payload": _Exploit(marker)}, f,
                   pickle_module=pickle)
    with pytest.raises(CheckpointError, match="refused or unreadable"):
        load_checkpoint(str(path))
    assert not marker.exists()


def test_missing_corrupt_and_non_dict_files(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(str(tmp_path / "nope.pt"))
    (tmp_path / "junk.pt").write_bytes(b"\x00not a torch file" * 10)
    with pytest.raises(CheckpointError):
        load_checkpoint(str(tmp_path / "junk.pt"))
    torch.save([1, 2, 3], str(tmp_path / "list.pt"))
    with pytest.raises(CheckpointError, match="expected a dict"):
        load_checkpoint(str(tmp_path / "list.pt"))
    torch.save({"optimizer": {}}, str(tmp_path / "nomodel.pt"))
    with pytest.raises(CheckpointError, match="no 'model' entry"):
        load_checkpoint(str(tmp_path / "nomodel.pt"))


def test_detector_reports_bad_weights_path() -> None:
    det = DeepLsdDetector(DeepLsdConfig(weights="/nonexistent/deeplsd_md.tar"))
    with pytest.raises(CheckpointError, match="not found"):
        det.detect(np.zeros((40, 60), np.uint8))


def test_reconfigure_to_bad_weights_keeps_the_old_config(tmp_path) -> None:
    good = tmp_path / "tiny.pt"
    save_checkpoint(str(good), DeepLSDNet(TINY).eval())
    det = DeepLsdDetector(DeepLsdConfig(weights=str(good)))
    assert det.net.arch == TINY
    with pytest.raises(CheckpointError):
        det.configure(DeepLsdConfig(weights=str(tmp_path / "missing.tar")))
    assert det.config.weights == str(good) and det.net.arch == TINY
    det.configure(DeepLsdConfig(weights=str(good), eps_px=30.0))
    assert det.config.eps_px == 30.0


# --------------------------------------------------------------------------
# The bundled model and the detector
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def detector() -> DeepLsdDetector:
    assert BUNDLED_WEIGHTS.is_file(), "the bundled model %s is missing" % BUNDLED_WEIGHTS
    torch.set_num_threads(1)
    return DeepLsdDetector()


@pytest.fixture(scope="module")
def straight_frame():
    fr = synth.render_road(synth.RoadScene(seed=1))
    gray = cv2.cvtColor(fr.image[ROI_TOP:], cv2.COLOR_BGR2GRAY)
    return fr, gray


def test_bundled_model_is_small_and_records_its_recipe() -> None:
    assert BUNDLED_WEIGHTS.stat().st_size < 3 * 1024 * 1024
    net, meta = load_model("")
    assert meta.get("data_recipe") and "train_config" in meta and "command" in meta
    assert meta["train_config"]["seed"] == 0
    assert load_model("")[0] is net  # cached: loaded once


def test_registered_with_gray_input() -> None:
    assert DETECTORS["deeplsd"] is DeepLsdDetector
    assert DeepLsdDetector.INPUT == "gray"


def test_deterministic_and_centred_on_a_straight_lane(detector, straight_frame) -> None:
    fr, gray = straight_frame
    before = gray.copy()
    a = detector.detect(gray).estimate
    b = detector.detect(gray).estimate
    assert np.array_equal(gray, before)  # input not modified
    assert dataclasses.replace(a, processing_ms=0.0) == dataclasses.replace(b, processing_ms=0.0)
    assert a.status == LaneStatus.TWO_LINES
    truth = fr.center_x[int(round(a.cy)) + ROI_TOP]
    assert abs(a.cx - truth) < 8.0, (a.cx, truth)
    assert len(a.lines) == 2


def test_segments_match_ground_truth_on_a_rendered_frame(detector, straight_frame) -> None:
    fr, gray = straight_frame
    segs = detector.segments(detector.predict_fields(gray))
    gt = synth_line_polylines(fr.left_x, fr.left_painted, ROI_TOP) + \
        synth_line_polylines(fr.right_x, fr.right_painted, ROI_TOP)
    prec, rec, _, _ = segment_precision_recall(segs, gt, tol_px=16.0)
    assert prec > 0.8 and rec > 0.8, (prec, rec)


def test_curve_left_and_right_are_mirror_images(detector) -> None:
    fr = synth.render_road(synth.RoadScene(curvature_1pm=0.06, seed=2))
    gray = cv2.cvtColor(fr.image[ROI_TOP:], cv2.COLOR_BGR2GRAY)
    a = detector.detect(gray).estimate
    m = detector.detect(np.ascontiguousarray(gray[:, ::-1])).estimate
    assert a.status == m.status == LaneStatus.TWO_LINES
    assert abs((gray.shape[1] - 1 - m.cx) - a.cx) < 3.0
    # cy is the mean row of the cluster points: it moves with how far up each line is detected.
    assert abs(m.cy - a.cy) < 12.0
    truth = fr.center_x[int(round(a.cy)) + ROI_TOP]
    assert abs(a.cx - truth) < 15.0, (a.cx, truth)


def test_flip_average_makes_the_fields_mirror_symmetric(straight_frame) -> None:
    _, gray = straight_frame
    det = DeepLsdDetector(DeepLsdConfig(flip_average=True))
    a = det.predict_fields(gray)
    m = det.predict_fields(np.ascontiguousarray(gray[:, ::-1]))
    np.testing.assert_allclose(m.df, a.df[:, ::-1], atol=1e-5)
    diff = np.abs(np.mod(m.line_level - (math.pi - a.line_level[:, ::-1]) + math.pi / 2, math.pi) - math.pi / 2)
    assert float(np.max(diff[a.df < 3.0])) < 1e-3


def _true_centre_x(camera, pose, lane, s: float, row: float) -> float:
    """x (px) where the lane's centre line ahead of ``s`` first crosses image ``row`` (full-frame px)."""
    ahead = np.column_stack(lane.pose_at(s + np.arange(0.0, 20.0, 0.05))[:2])
    uv = camera.project_world(pose, ahead)
    uv = uv[np.isfinite(uv[:, 1])]
    cross = np.nonzero(np.diff(np.sign(uv[:, 1] - row)))[0]
    assert len(cross), "the centre line never reaches row %.0f" % row
    (u0, v0), (u1, v1) = uv[cross[0]], uv[cross[0] + 1]
    return float(u0 + (row - v0) / (v1 - v0) * (u1 - u0))


#: Simulated Lot H frames (lane, s in m, vehicle on the centre line) where the paper's plain lane logic took
#: a tar seam or crack, or a second dash of one line, for a lane line (closed-loop departure of the outer
#: lane at s ~ 28 m before the paint filter and the joining of line pieces).
COURSE_FRAMES = (("outer", 2.0), ("outer", 20.0), ("outer", 30.0), ("inner", 2.0), ("inner", 30.0),
                 ("inner", 50.0))


def test_course_frames_seams_and_dashes_are_not_lane_lines(detector) -> None:
    from lane_following.preprocess import Preprocessor
    from lane_following.sim.camera import CameraModel
    from lane_following.sim.world import Simulator, make_course

    course = make_course("lot_h_replica", seed=0)
    camera, pre = CameraModel(), Preprocessor()
    plain = DeepLsdDetector(DeepLsdConfig(paint_contrast=0.0, same_line_px=0.0))
    # The original REU node's remedy: the network sees only the pixels brighter than 170 (dilated).
    masked = DeepLsdDetector(DeepLsdConfig(paint_contrast=0.0, same_line_px=0.0, paint_mask_threshold=170))
    errors, plain_errors, masked_errors = [], [], []
    for lane, s in COURSE_FRAMES:
        sim = Simulator(course, lane)
        sim.reset(s)
        frame = sim.render()
        gray = pre.crop_gray(frame)
        top = frame.shape[0] - gray.shape[0]
        for det, out in ((detector, errors), (plain, plain_errors), (masked, masked_errors)):
            est = det.detect(gray).estimate
            assert est.has_center, (lane, s)
            out.append(est.cx - _true_centre_x(camera, sim.state.pose, sim.lane, s, est.cy + top))
    assert np.max(np.abs(errors)) < 35.0, np.round(errors)
    # The same frames with the paper's plain logic: these frames do exercise the failure.
    assert np.median(np.abs(plain_errors)) > 100.0, np.round(plain_errors)
    # The mask keeps the seams out (the inner lane at 30 m still takes a second dash: measured 15 px median).
    assert np.median(np.abs(masked_errors)) < 30.0, np.round(masked_errors)


@pytest.mark.parametrize("value", [0, 128, 255])
def test_blank_frame_has_no_lines(detector, value) -> None:
    est = detector.detect(np.full((264, 640), value, np.uint8)).estimate
    assert est.status == LaneStatus.NO_LINES
    assert not est.has_center


def test_bgr_input_and_debug_image(detector, straight_frame) -> None:
    fr, _ = straight_frame
    out = detector.detect(np.ascontiguousarray(fr.image[ROI_TOP:]), debug=True)
    assert out.estimate.status == LaneStatus.TWO_LINES
    assert out.debug is not None and out.debug.ndim == 3 and out.debug.dtype == np.uint8
    assert out.debug.shape[0] == 264


def test_bad_input_raises(detector) -> None:
    with pytest.raises(ValueError):
        detector.detect(np.zeros((40, 60), np.float32))
    with pytest.raises(ValueError):
        detector.detect(np.zeros((40,), np.uint8))


def test_mask_keeps_only_segments_inside_the_polygon(straight_frame) -> None:
    fr, gray = straight_frame
    left_half = DeepLsdDetector(DeepLsdConfig(mask_enable=True, mask_polygon="0,0;0.5,0;0.5,1;0,1"))
    est = left_half.detect(gray).estimate
    assert est.status == LaneStatus.ONE_LINE  # only the left line survives
    truth = fr.center_x[int(round(est.cy)) + ROI_TOP]
    assert abs(est.cx - truth) < 60.0  # the static offset, not exact
    with pytest.raises(ConfigError):
        DeepLsdConfig(mask_enable=True, mask_polygon="0,0;1,1")
    with pytest.raises(ConfigError):
        DeepLsdConfig(centre_mode="median")


def test_paint_mask_threshold_feeds_the_network_the_mask(straight_frame) -> None:
    _, gray = straight_frame
    masked = DeepLsdDetector(DeepLsdConfig(paint_mask_threshold=170, paint_mask_dilate_px=5))
    a = masked.predict_fields(gray)
    b = DeepLsdDetector().predict_fields(paint_mask(gray, 170, 5))
    np.testing.assert_array_equal(a.df, b.df)
    np.testing.assert_array_equal(a.line_level, b.line_level)
    assert not np.array_equal(a.df, DeepLsdDetector().predict_fields(gray).df)  # the option changed the input


def test_paint_mask_drops_lines_darker_than_the_threshold(straight_frame) -> None:
    fr, gray = straight_frame
    dim = gray.copy()
    dim[:, 320:] = (dim[:, 320:] * 0.65).astype(np.uint8)  # the right line's paint at grey <= 149
    assert dim[:, 320:].max() < 170 < dim[:, :320].max()
    for contrast in (30.0, 0.0):
        grey_in = DeepLsdDetector(DeepLsdConfig(paint_contrast=contrast)).detect(dim).estimate
        assert grey_in.status == LaneStatus.TWO_LINES  # on the grey texture both lines are still lines
        est = DeepLsdDetector(DeepLsdConfig(paint_contrast=contrast, paint_mask_threshold=170)).detect(dim).estimate
        assert est.status == LaneStatus.ONE_LINE, contrast
        assert est.lines[0][0] < 320 and est.lines[0][2] < 320  # the left line is the one kept
        # Undimmed, the mask keeps both lines and the centre.
        full = DeepLsdDetector(DeepLsdConfig(paint_contrast=contrast, paint_mask_threshold=170)).detect(gray).estimate
        assert full.status == LaneStatus.TWO_LINES
        assert abs(full.cx - fr.center_x[int(round(full.cy)) + ROI_TOP]) < 8.0


def _dash_fields(spans, shape=(120, 200)) -> LineFields:
    """Exact fields (``line_fields``) of dashes of one line ``x = 60 + 0.5 y`` over the row spans given."""
    dashes = [np.array([[60.0 + 0.5 * a, a], [60.0 + 0.5 * b, b]]) for a, b in spans]
    df, ll = line_fields(dashes, shape, 5.0)
    return LineFields(df, ll, shape)


def test_extension_joins_the_dashes_of_one_line() -> None:
    # Three 20-row dashes 25 rows apart (28 px): farther apart than eps 25, so DBSCAN makes three clusters and
    # the paper's plain choice takes two dashes of one line for the two lane lines.
    fields = _dash_fields(((115.0, 95.0), (70.0, 50.0), (25.0, 5.0)))
    plain = DeepLsdConfig(paint_contrast=0.0, same_line_px=0.0, cut_spacing_px=0)
    assert DeepLsdConfig().extension_factor == 1.0  # off by default
    est, _ = DeepLsdDetector(plain).lane_from_fields(fields)
    assert est.status == LaneStatus.TWO_LINES
    # Extended 2x about their midpoints (10 rows more at each end) the gaps close to 5 rows: one line.
    est, _ = DeepLsdDetector(plain.replace(extension_factor=2.0)).lane_from_fields(fields)
    assert est.status == LaneStatus.ONE_LINE
    y0, y1 = sorted((est.lines[0][1], est.lines[0][3]))
    assert y0 < 5.0 and y1 > 115.0  # the line now spans all three dashes (and a little beyond their ends)


def test_extension_past_the_border_is_dropped() -> None:
    fields = _dash_fields(((119.0, 99.0), (60.0, 40.0)))
    cfg = DeepLsdConfig(paint_contrast=0.0, same_line_px=0.0, cut_spacing_px=0, extension_factor=3.0)
    est, _ = DeepLsdDetector(cfg).lane_from_fields(fields)
    assert est.status == LaneStatus.ONE_LINE
    ys = (est.lines[0][1], est.lines[0][3])
    assert max(ys) <= 119.0 and min(ys) < 30.0  # extended up 20 rows, but not below the image's last row


def test_per_end_extension_lengthens_each_end_by_the_factor() -> None:
    # One 20-row segment (rows 50..70): total 2 = 10 rows more at each end; per_end 2 (the original REU node) =
    # 40 rows more at each end (100 rows in all, clipped by neither border), 2.5 times the total-2 span.
    fields = _dash_fields(((70.0, 50.0),), shape=(160, 200))
    plain = DeepLsdConfig(paint_contrast=0.0, same_line_px=0.0, cut_spacing_px=0, extension_factor=2.0)
    assert (plain.extension_mode, plain.extension_total()) == ("total", 2.0)
    per_end = plain.replace(extension_mode="per_end")
    assert per_end.extension_total() == 5.0
    spans = []
    for cfg in (plain, per_end):
        est, _ = DeepLsdDetector(cfg).lane_from_fields(fields)
        assert est.status == LaneStatus.ONE_LINE
        spans.append(sorted((est.lines[0][1], est.lines[0][3])))
    (t0, t1), (p0, p1) = spans
    assert abs(t0 - 40.0) < 4.0 and abs(t1 - 80.0) < 4.0, spans  # about 2 x 20 rows
    assert abs((p1 - p0) / (t1 - t0) - 2.5) < 0.05, spans  # 5 x the length where total 2 gives 2 x
    assert abs((p0 + p1) - (t0 + t1)) < 1.0, spans  # both about the segment's midpoint
    with pytest.raises(ConfigError, match="extension_mode"):
        DeepLsdConfig(extension_mode="both")


def _one_line_fields(x_top: float, x_bottom: float, shape=(216, 640)) -> LineFields:
    """Exact fields of one line from ``(x_top, 20)`` to ``(x_bottom, 200)`` of a 640-px-wide input."""
    df, ll = line_fields([np.array([[x_top, 20.0], [x_bottom, 200.0]])], shape, 5.0)
    return LineFields(df, ll, shape)


@pytest.mark.parametrize("x_top, x_bottom, side", [(400.0, 560.0, -1.0), (600.0, 620.0, -1.0),
                                                   (240.0, 80.0, 1.0), (100.0, 60.0, 1.0)])
def test_one_line_target_image_centre_is_the_original_rule(x_top, x_bottom, side) -> None:
    # 640 px wide, offset 100 px (the reu preset's fractions): ours puts the target 100 px from the line's
    # centroid toward the lane; the original REU node at the image centre 320 +- 100 px, away from the line's
    # side, at the middle row, wherever the line is.
    fields = _one_line_fields(x_top, x_bottom)
    cfg = DeepLsdConfig(paint_contrast=0.0, same_line_px=0.0, cut_spacing_px=0,
                        offset_top_frac=100.0 / 640, offset_bottom_frac=100.0 / 640)
    assert cfg.one_line_target == "line_offset"  # ours by default
    ours, _ = DeepLsdDetector(cfg).lane_from_fields(fields)
    orig, _ = DeepLsdDetector(cfg.replace(one_line_target="image_centre")).lane_from_fields(fields)
    assert ours.status == orig.status == LaneStatus.ONE_LINE
    line_x = 0.5 * (x_top + x_bottom)  # the centroid of points spread evenly along the line
    assert abs(ours.cx - (line_x + side * 100.0)) < 3.0, ours
    assert abs(ours.cy - 110.0) < 3.0, ours
    assert (orig.cx, orig.cy) == (320.0 + side * 100.0, 108.0), orig
    with pytest.raises(ConfigError, match="one_line_target"):
        DeepLsdConfig(one_line_target="centre")


def test_every_cfg_bound_runs() -> None:
    fr = synth.render_road(synth.RoadScene(width=160, height=120, focal_px=110.0, seed=4))
    gray = cv2.cvtColor(fr.image[54:], cv2.COLOR_BGR2GRAY)
    base = DeepLsdConfig()
    checked = 0
    for f in dataclasses.fields(DeepLsdConfig):
        lo, hi = f.metadata.get("min"), f.metadata.get("max")
        if lo is None:
            continue
        for v in (lo, hi):
            if f.name == "num_threads" and v > 1:
                v = 1  # a process-wide setting: more threads would slow every later test on a shared machine
            out = DeepLsdDetector(base.replace(**{f.name: v})).detect(gray).estimate
            assert out.status in LaneStatus
            checked += 1
    for mode in ("centroid", "common_row"):
        assert DeepLsdDetector(base.replace(centre_mode=mode, flip_average=False)).detect(gray).estimate
    assert checked >= 30


# --------------------------------------------------------------------------
# Training and evaluation helpers
# --------------------------------------------------------------------------

def test_training_sample_fields_agree_with_the_frame() -> None:
    rng = np.random.default_rng(11)
    frame, df, ang = training_sample(rng, 80, 60)
    assert frame.shape == df.shape == ang.shape == (60, 80) and frame.dtype == np.uint8
    assert df.min() >= 0.0 and df.max() <= 5.0
    assert np.all((ang >= 0) & (ang < math.pi))


def test_training_is_deterministic_and_learns_something() -> None:
    cfg = TrainConfig(steps=3, batch=2, width=48, height=32, crop_width=32, crop_height=32, seed=7,
                      sizes=(4, 4, 8, 8), head_channels=4)
    net_a, meta_a = train(cfg)
    net_b, _ = train(cfg)
    for k, v in net_a.state_dict().items():
        assert torch.equal(v, net_b.state_dict()[k]), k
    assert meta_a["train_config"]["seed"] == 7 and math.isfinite(meta_a["final_losses"]["loss"])
    with pytest.raises(ValueError):
        TrainConfig(crop_width=500)


def test_precision_recall_of_perfect_and_shifted_detections() -> None:
    gt = [np.array([[10.0, 0.0], [10.0, 50.0]])]
    perfect = np.array([[10.0, 0.0, 10.0, 50.0]])
    assert segment_precision_recall(perfect, gt, 1.0)[:2] == (1.0, 1.0)
    shifted = perfect + np.array([5.0, 0.0, 5.0, 0.0])
    assert segment_precision_recall(shifted, gt, 1.0)[:2] == (0.0, 0.0)
    half = np.array([[10.0, 0.0, 10.0, 25.0]])
    p, r, _, _ = segment_precision_recall(half, gt, 1.0)
    assert p == 1.0 and 0.4 < r < 0.6
    assert math.isnan(segment_precision_recall(np.zeros((0, 4)), gt, 1.0)[0])


def test_cli_train_and_bench(tmp_path, capsys) -> None:
    from lane_following.cli.main import main

    out = tmp_path / "m.pt"
    assert main(["train-deeplsd", "--steps", "2", "--batch", "1", "--width", "32", "--height", "24",
                 "--crop-width", "0", "--crop-height", "0", "--out", str(out), "--sizes", "4", "4", "8", "8",
                 "--head-channels", "4"]) == 0
    net, meta = load_checkpoint(str(out))
    assert net.arch.sizes == (4, 4, 8, 8) and net.arch.head_channels == 4
    assert meta["command"].startswith("lanefollow train-deeplsd --steps 2")
    assert meta["command"].endswith("--sizes 4 4 8 8 --head-channels 4")
    assert main(["bench-deeplsd", "--frames", "1"]) == 0
    text = capsys.readouterr().out
    assert "p50_ms" in text and "640x480 full frame" in text and "ROI rows 216-480" in text


def _merge_parallel_pairwise(segs, tol_px, angle_deg=6.0):
    """The pairwise reference of deeplsd._merge_parallel (its first, loop-per-pair version)."""
    if len(segs) < 2:
        return segs
    order = np.argsort(-np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]), kind="stable")
    kept = []
    cos_tol = math.cos(math.radians(angle_deg))
    for i in order:
        s = segs[i].copy()
        for k, base in enumerate(kept):
            a, b = base[0:2], base[2:4]
            u = b - a
            lu = float(np.hypot(u[0], u[1]))
            if lu < 1e-9:
                continue
            u = u / lu
            v = s[2:4] - s[0:2]
            lv = float(np.hypot(v[0], v[1]))
            if lv < 1e-9 or abs(float(np.dot(u, v)) / lv) < cos_tol:
                continue
            rel = np.stack([s[0:2] - a, s[2:4] - a])
            along = rel @ u
            across = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
            if across.max() <= tol_px and min(along.max(), lu) - max(along.min(), 0.0) > -tol_px:
                kept[k] = np.concatenate([a + min(0.0, along.min()) * u, a + max(lu, along.max()) * u])
                break
        else:
            kept.append(s)
    return np.asarray(kept, np.float64).reshape(-1, 4)


def test_merge_parallel_equals_the_pairwise_merge() -> None:
    from lane_following.detectors.deeplsd import _merge_parallel

    rng = np.random.default_rng(7)
    for trial in range(200):
        n = int(rng.integers(0, 50))
        base = rng.uniform(0, 200, (max(n // 3, 1), 4))
        segs = np.concatenate([base + rng.normal(0, rng.choice([0.2, 1.0, 3.0]), base.shape) for _ in range(3)])[:n]
        if trial % 5 == 0 and n:
            segs[0, 2:4] = segs[0, 0:2]  # a zero-length segment
        got, want = _merge_parallel(segs, 1.5), _merge_parallel_pairwise(segs, 1.5)
        assert got.shape == want.shape, trial
        np.testing.assert_allclose(got, want, atol=1e-9)
    flanks = np.array([[0, 0, 0, 100], [1, 10, 1, 120], [50, 0, 50, 100]], np.float64)
    merged = _merge_parallel(flanks, 1.5)
    assert len(merged) == 2  # the two flanks of the line at x = 0..1 became one, reaching 0..120
    assert merged[:, [1, 3]].max() == pytest.approx(120.0, abs=0.1)


def test_dbscan_equals_scikit_learn() -> None:
    from sklearn.cluster import DBSCAN

    from lane_following.detectors import deeplsd

    rng = np.random.default_rng(3)
    for trial in range(150):
        n = int(rng.integers(1, 300))
        if trial % 3 == 0:  # integer points: distances exactly at eps
            pts = rng.integers(0, 100, (n, 2)).astype(np.float64)
        elif trial % 3 == 1:  # points along lines, as the detector samples them
            ys = rng.uniform(0, 264, n)
            pts = np.stack([rng.choice([100.0, 300.0, 500.0], n) + rng.uniform(-0.5, 0.5, n) * ys, ys], 1)
        else:
            pts = rng.uniform(0, 640, (n, 2)).astype(np.float32)
        eps, min_samples = float(rng.choice([5.0, 10.0, 25.0])), int(rng.integers(1, 6))
        want = DBSCAN(eps=eps, min_samples=min_samples, algorithm="ball_tree").fit_predict(pts)
        got = deeplsd._dbscan(pts, eps, min_samples)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, want, err_msg="trial %d" % trial)
    assert len(deeplsd._dbscan(np.zeros((0, 2)), 25.0, 3)) == 0
    big = rng.uniform(0, 640, (2000, 2))  # max_points' default
    np.testing.assert_array_equal(deeplsd._dbscan(big, 25.0, 3), DBSCAN(eps=25.0, min_samples=3).fit_predict(big))
    assert (deeplsd._dbscan(np.array([[0.0, 0.0], [100.0, 0.0]]), 25.0, 2) == -1).all()  # all noise


@pytest.mark.parametrize("shape", [(120, 160), (66, 160), (33, 41)])
def test_fused_net_equals_the_net(shape) -> None:
    from lane_following.detectors.deeplsd import inference_net
    from lane_following.detectors.deeplsd_net import build_net, freeze_for_inference, fuse_for_inference

    net = load_model("")[0]
    other = build_net(NetArch((8, 16, 32, 64), 8), seed=1).eval()
    with torch.no_grad():  # batch norms that are not the identity (a fresh network's are)
        for m in other.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-1, 1)
                m.running_var.uniform_(0.5, 2)
                m.weight.uniform_(0.5, 2)
                m.bias.uniform_(-1, 1)
    x = torch.from_numpy(np.random.default_rng(0).random((2, 1) + shape, dtype=np.float32))
    for source in (net, other):
        fused = fuse_for_inference(source)
        frozen = freeze_for_inference(fused)  # traced on a 24x40 probe, run here on other sizes
        assert frozen is not fused  # this torch can trace it (else the eager network runs, also tested)
        with torch.inference_mode():
            want = source(x)
            got, got_frozen = fused(x), frozen(x)
        for w, g, f in zip(want, got, got_frozen):
            assert g.shape == w.shape == f.shape and g.dtype == f.dtype == torch.float32
            # float rounding only (another summation order); a wrong fold or a swapped head is off by ~0.1-1
            torch.testing.assert_close(g, w, rtol=1e-5, atol=5e-5)
            torch.testing.assert_close(f, w, rtol=1e-5, atol=5e-5)
        assert not any(p.requires_grad for p in fused.parameters())
    assert inference_net(net) is inference_net(net) is not net  # made once per network
    assert inference_net(fused) is fused  # anything but a DeepLSDNet runs as given
    # The source network is left as it was (training and checkpoints use it).
    assert isinstance(net.df_head[5], torch.nn.BatchNorm2d) and net.backbone.block1[0].weight.is_contiguous()


def test_freeze_for_inference_falls_back_to_the_eager_network() -> None:
    from lane_following.detectors.deeplsd_net import freeze_for_inference

    class Untraceable(torch.nn.Module):
        def forward(self, x):
            return {"not": "a tensor"}  # trace refuses a dict of strings

    class Disagrees(torch.nn.Module):
        calls = 0

        def forward(self, x):
            Disagrees.calls += 1
            return (x * Disagrees.calls,)  # a trace that does not reproduce the module

    for module in (Untraceable(), Disagrees()):
        assert freeze_for_inference(module) is module


def test_detector_fields_equal_the_unfused_network() -> None:
    det = DeepLsdDetector(DeepLsdConfig())
    gray = as_gray_frame()
    fields = det.predict_fields(gray)
    small = cv2.resize(gray, (fields.df.shape[1], fields.df.shape[0]), interpolation=cv2.INTER_AREA)
    with torch.no_grad():
        _, df, ll = det.net(torch.from_numpy(small.astype(np.float32) / np.float32(255.0))[None, None])
    np.testing.assert_allclose(fields.df, df[0].numpy(), rtol=0, atol=5e-5)  # px
    np.testing.assert_allclose(fields.line_level, ll[0].numpy(), rtol=0, atol=5e-5)  # rad


def as_gray_frame() -> np.ndarray:
    frame = synth.render_road(synth.make_scene_set(1, seed=0)[0]).image
    return np.ascontiguousarray(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)[ROI_TOP:])


def test_fastest_per_shape_times_each_candidate_then_runs_the_fastest() -> None:
    import time

    from lane_following.detectors.deeplsd_net import FastestPerShape

    calls = []

    def busy(seconds, tag, factor):
        def run(x):
            calls.append(tag)
            end = time.thread_time() + seconds
            while time.thread_time() < end:
                pass
            return x * factor
        return run

    tuned = FastestPerShape([busy(0.004, "slow", 2.0), busy(0.0005, "fast", 3.0)], trials=3, warm=1)
    x = torch.ones(1, 1, 4, 6)
    assert torch.equal(tuned(x), x * 3.0)  # the first call already returns the chosen one's result
    assert calls == ["slow", "fast"] * 4 + ["fast"]  # 1 warm + 3 timed calls each, in turn
    assert tuned.choice == {(1, 1, 4, 6): 1}
    calls.clear()
    assert torch.equal(tuned(x), x * 3.0) and calls == ["fast"]  # then only the fastest runs
    tuned(torch.ones(1, 1, 5, 6))  # a new shape is timed afresh
    assert len(calls) == 1 + 8 + 1 and (1, 1, 5, 6) in tuned.choice
    single = FastestPerShape([busy(0.0, "only", 1.0)])
    calls.clear()
    single(x)
    assert calls == ["only"]  # nothing to choose: no timing runs
    with pytest.raises(ValueError):
        FastestPerShape([])


def test_the_inference_network_gives_the_networks_fields_whichever_layout_runs() -> None:
    from lane_following.detectors.deeplsd import inference_net

    net = load_model("")[0]
    tuned = inference_net(net)
    x = torch.from_numpy(np.random.default_rng(1).random((1, 1, 66, 160), dtype=np.float32))
    with torch.inference_mode():
        want = net(x)
        for cand in tuned.candidates:  # the fused NHWC one and the network itself, frozen
            for w, g in zip(want, cand(x)):
                torch.testing.assert_close(g, w, rtol=1e-5, atol=5e-5)
        first = tuned(x)
        assert (1, 1, 66, 160) in tuned.choice
        for a, b in zip(first, tuned(x)):
            assert torch.equal(a, b)  # the same input, the same fields


def test_train_deeplsd_defaults_are_the_train_config_s() -> None:
    """The CLI restates TrainConfig's defaults (its parser must not import torch): they must stay the same, so the
    command without options trains the bundled model's recipe and widths (SMALL_ARCH)."""
    import dataclasses

    from lane_following.cli.main import build_parser
    from lane_following.detectors.deeplsd_net import SMALL_ARCH
    from lane_following.detectors.deeplsd_train import TrainConfig

    args = vars(build_parser().parse_args(["train-deeplsd"]))
    for f in dataclasses.fields(TrainConfig):
        value = args[f.name]
        assert (tuple(value) if f.name == "sizes" else value) == getattr(TrainConfig(), f.name), f.name
    assert (TrainConfig().sizes, TrainConfig().head_channels) == (SMALL_ARCH.sizes, SMALL_ARCH.head_channels)
