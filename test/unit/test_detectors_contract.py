"""The detector contract (STYLE "Tests"), for every registered detector, plus the CLI.

Parametrized over ``DETECTORS`` so a detector added later is covered without editing this file:
a blank frame gives NO_LINES, the input is never modified, a mirrored frame gives the mirrored offset,
``reset()`` clears state, bad input raises ``ValueError``.
"""
from __future__ import annotations

import dataclasses
import io
import json
import math
from contextlib import redirect_stdout

import cv2
import numpy as np
import pytest

import detector_frames as F
from conftest import REPO
from lane_following.detectors import DETECTORS, LaneEstimate, LaneStatus, create
from lane_following.params import ConfigBase, ConfigError

NAMES = sorted(DETECTORS)
CLASSICAL = ("largest_contour", "lsrl", "kmeans", "dbscan", "birdseye_track")

# An asymmetric lane (vehicle 0.3 m left of centre, gentle right bend), both lines solid: its mirror
# image is a different frame, so a detector that ignores the image could not pass the mirror test.
ASYM = dataclasses.replace(F.BASE, left="solid", lateral_m=-0.3, curvature=1.0 / 25.0)

# |offset(mirrored) + offset(original)| tolerance (normalised units, 1 = half the image width = 320 px).
# Hough/OpenCV rasterisation is not exactly mirror-symmetric (probabilistic Hough visits pixels in a
# fixed pseudo-random order); 0.02 = 6.4 px, against offsets of ~0.2 that a wrong sign would flip.
MIRROR_TOL = 0.02


def _unavailable(exc: Exception) -> bool:
    """A detector that needs a resource this machine lacks (DeepLSD without weights)."""
    return type(exc).__name__ in ("CheckpointError",) or isinstance(exc, (FileNotFoundError, ImportError))


_AVAILABLE = {}  # type: dict  # name -> None (runs) or the reason it cannot run here


def make(name: str, config=None):
    """A detector that can run here, or skip (with the reason) when its resources are missing."""
    try:
        det = create(name, config)
    except Exception as exc:  # noqa: BLE001 - re-raised unless it is a missing resource (DeepLSD without torch)
        if not _unavailable(exc):
            raise
        pytest.skip("%s cannot run here: %s" % (name, exc))
    if name not in _AVAILABLE:
        try:
            det.detect(np.zeros((F.ROI_HEIGHT, F.WIDTH), np.uint8))
            _AVAILABLE[name] = None
        except Exception as exc:  # noqa: BLE001 - re-raised unless it is a missing resource
            if not _unavailable(exc):
                raise
            _AVAILABLE[name] = "%s cannot run here: %s" % (name, exc)
        det.reset()
    if _AVAILABLE[name]:
        pytest.skip(_AVAILABLE[name])
    return det


def mirrored_config(det):
    """The detector's config for the mirrored world (a followed side swaps)."""
    cfg = det.config
    if "follow_side" in cfg.field_names():
        return cfg.replace(follow_side="left" if cfg.follow_side == "right" else "right")
    return cfg


@pytest.mark.parametrize("name", NAMES)
def test_blank_frame_gives_no_lines(name: str) -> None:
    det = make(name)
    est = det.detect(np.zeros((F.ROI_HEIGHT, F.WIDTH), np.uint8)).estimate
    assert est.status == LaneStatus.NO_LINES
    assert not est.has_center and math.isnan(est.offset)
    assert (est.width, est.height) == (F.WIDTH, F.ROI_HEIGHT)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("debug", [False, True])
def test_input_is_never_modified(name: str, debug: bool) -> None:
    det = make(name)
    for scene in (ASYM, dataclasses.replace(F.BASE, noise_density=0.01, stop_bar_y_m=2.0)):
        mask = F.lane_mask(scene)
        before = mask.copy()
        out = det.detect(mask, debug=debug)
        np.testing.assert_array_equal(mask, before)
        if debug:
            assert out.debug is not None and out.debug.dtype == np.uint8 and out.debug.ndim == 3
            assert out.debug.shape[2] == 3 and out.debug.shape[0] == mask.shape[0]
            # Drawing on the debug image must not reach back into the input.
            out.debug[...] = 7
            np.testing.assert_array_equal(mask, before)
        else:
            assert out.debug is None


@pytest.mark.parametrize("name", NAMES)
def test_estimate_is_well_formed(name: str) -> None:
    det = make(name)
    mask = F.lane_mask(ASYM)
    est = det.detect(mask).estimate
    assert isinstance(est, LaneEstimate)
    assert est.status in (LaneStatus.ONE_LINE, LaneStatus.TWO_LINES)
    assert math.isfinite(est.cx) and math.isfinite(est.cy)
    assert 0.0 <= est.cy <= mask.shape[0] - 1
    assert 0.0 <= est.confidence <= 1.0 and est.processing_ms > 0.0
    assert -1.0 <= est.offset <= 1.0
    for seg in est.lines:
        assert len(seg) == 4 and all(math.isfinite(v) for v in seg)


@pytest.mark.parametrize("name", NAMES)
def test_mirrored_frame_gives_mirrored_offset(name: str) -> None:
    det = make(name)
    mask = F.lane_mask(ASYM)
    est = det.detect(mask).estimate
    mirror_det = make(name, mirrored_config(det))
    mest = mirror_det.detect(np.ascontiguousarray(mask[:, ::-1])).estimate
    assert est.has_center and mest.has_center
    assert mest.status == est.status
    # Both must be clearly off-centre, so a sign error cannot hide inside the tolerance.
    assert abs(est.offset) > 0.1, est.offset
    assert abs(mest.offset + est.offset) <= MIRROR_TOL, (est.offset, mest.offset)
    # The look-ahead row does not depend on the side; 5% of the height allows for a learnt detector.
    assert abs(mest.cy - est.cy) <= 0.05 * mask.shape[0]


@pytest.mark.parametrize("name", NAMES)
def test_reset_clears_state(name: str) -> None:
    det = make(name)
    blank = np.zeros((F.ROI_HEIGHT, F.WIDTH), np.uint8)
    for scene in (dataclasses.replace(F.BASE, left="solid"), ASYM):
        det.detect(F.lane_mask(scene))
    before = det.detect(blank).estimate
    det.reset()
    after = det.detect(blank).estimate
    assert after.status == LaneStatus.NO_LINES
    # Detectors with state may hold the last centre; none may hold it after a reset.
    assert before.status in (LaneStatus.NO_LINES, LaneStatus.HELD)


def test_kmeans_holds_then_reset_forgets() -> None:
    """The state test above must be able to fail: K-Means does hold before a reset."""
    det = make("kmeans")
    det.detect(F.lane_mask(dataclasses.replace(F.BASE, left="solid")))
    blank = np.zeros((F.ROI_HEIGHT, F.WIDTH), np.uint8)
    assert det.detect(blank).estimate.status == LaneStatus.HELD
    det.reset()
    assert det.detect(blank).estimate.status == LaneStatus.NO_LINES


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("bad", [
    np.zeros((10, 10), np.float32),  # wrong dtype
    np.zeros((10,), np.uint8),  # not an image
    np.zeros((1, 10), np.uint8),  # degenerate
    np.zeros((10, 10, 4), np.uint8),  # four channels
], ids=["float32", "1d", "one_row", "bgra"])
def test_bad_input_raises_value_error(name: str, bad: np.ndarray) -> None:
    det = make(name)
    with pytest.raises(ValueError):
        det.detect(bad)


@pytest.mark.parametrize("name", NAMES)
def test_bgr_input_equals_mono_input(name: str) -> None:
    det = make(name)
    mask = F.lane_mask(F.BASE)
    a = det.detect(mask).estimate
    det.reset()
    b = det.detect(cv2.cvtColor(mask, cv2.COLOR_GRAY2BGR)).estimate
    assert a.status == b.status and a.cx == pytest.approx(b.cx) and a.cy == pytest.approx(b.cy)


@pytest.mark.parametrize("name", NAMES)
def test_configure_rejects_another_detectors_config(name: str) -> None:
    det = make(name)
    other = next(DETECTORS[n].Config() for n in NAMES if DETECTORS[n].Config is not type(det.config))
    with pytest.raises(TypeError):
        det.configure(other)
    assert isinstance(det.config, ConfigBase) and det.config.CFG


def test_config_combination_errors_are_config_errors() -> None:
    with pytest.raises(ConfigError):
        DETECTORS["lsrl"].Config(src_top_y_frac=0.9, src_bottom_y_frac=0.5)
    with pytest.raises(ConfigError):
        DETECTORS["largest_contour"].Config(follow_side="middle")
    with pytest.raises(ConfigError):
        DETECTORS["dbscan"].Config(centre_mode="median")
    with pytest.raises(ConfigError):
        DETECTORS["kmeans"].Config(min_lane_gap_frac=float("nan"))


# Presets (config/presets, one loader for every path): test_config_files.py.


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------

def _main(argv):
    from lane_following.cli.main import main

    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(argv)
    return rc, buf.getvalue()


@pytest.fixture
def course_frame_png(tmp_path):
    """A 640x480 BGR camera frame whose ROI (rows 216..479) is an exact lane mask, as a PNG."""
    pytest.importorskip("lane_following.preprocess")
    frame = np.full((F.HEIGHT, F.WIDTH, 3), 90, np.uint8)
    mask = F.lane_mask(dataclasses.replace(F.BASE, left="solid"))
    frame[F.ROI_TOP:][mask > 0] = 230
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), frame)
    return path


@pytest.mark.parametrize("name", CLASSICAL)
def test_detect_cli_prints_one_json_object_per_frame(name: str, course_frame_png, tmp_path) -> None:
    debug_dir = tmp_path / "dbg"
    rc, out = _main(["detect", "--algorithm", name, "--debug-out", str(debug_dir), str(course_frame_png),
                     str(course_frame_png)])
    assert rc == 0
    lines = out.strip().splitlines()
    assert len(lines) == 2
    rec = json.loads(lines[0])
    for key in ("input", "frame", "algorithm", "status", "cx", "cy", "width", "height", "offset", "ms"):
        assert key in rec
    assert rec["algorithm"] == name and rec["width"] == F.WIDTH and rec["height"] == F.ROI_HEIGHT
    assert rec["status"] in ("ONE_LINE", "TWO_LINES")
    # The lane is centred: the centre lies within 10 px of the image centre.
    assert abs(rec["cx"] - (F.WIDTH - 1) / 2.0) < 10.0
    assert len(list(debug_dir.glob("*.png"))) == 2


def test_detect_cli_rejects_a_bad_preset(course_frame_png, tmp_path) -> None:
    bad = tmp_path / "p.yaml"
    bad.write_text("lane_detector:\n  eps: 3\n")  # misspelt eps_px: an error, not the default
    rc, out = _main(["detect", "--algorithm", "dbscan", "--config", str(bad), str(course_frame_png)])
    assert rc == 1 and out == ""


def test_bench_cli_json() -> None:
    pytest.importorskip("lane_following.synth")
    rc, out = _main(["bench", "--json", "--frames", "3", "--scenes", "2", "--algorithms", "kmeans", "lsrl"])
    assert rc == 0
    data = json.loads(out)
    assert [r["algorithm"] for r in data["results"]] == ["kmeans", "lsrl"]
    for r in data["results"]:
        assert r["detect_p50_ms"] > 0 and r["with_preprocess_p50_ms"] >= r["detect_p50_ms"] * 0.5
        assert r["scenes"] == 2 and 0.0 <= r["found_frac"] <= 1.0


# --------------------------------------------------------------------------
# Every value a cfg allows runs
# --------------------------------------------------------------------------

def _extreme_configs():
    """(detector, field, value) for every numeric field at its min and max, every enum value, both bools."""
    from lane_following.params import load_cfg_spec

    out = []
    for name in CLASSICAL:
        cls = DETECTORS[name].Config
        spec = load_cfg_spec(str(REPO / "cfg" / (cls.CFG + ".cfg")))
        for f in dataclasses.fields(cls):
            lo, hi = f.metadata.get("min"), f.metadata.get("max")
            if lo is not None:
                out.extend([(name, f.name, lo), (name, f.name, hi)])
            elif isinstance(f.default, bool):
                out.extend([(name, f.name, True), (name, f.name, False)])
            else:
                out.extend((name, f.name, v) for v in spec.enum_values(f.name))
    return out


EXTREMES = _extreme_configs()


@pytest.mark.parametrize("name,field,value", EXTREMES, ids=["%s-%s=%s" % e for e in EXTREMES])
def test_every_value_the_cfg_allows_runs(name: str, field: str, value) -> None:
    det = create(name, DETECTORS[name].Config(**{field: value}))
    frames = [F.lane_mask(ASYM), F.lane_mask(dataclasses.replace(F.BASE, noise_density=0.01)),
              np.zeros((F.ROI_HEIGHT, F.WIDTH), np.uint8), np.full((F.ROI_HEIGHT, F.WIDTH), 255, np.uint8),
              np.zeros((2, 2), np.uint8)]
    for frame in frames:
        est = det.detect(frame, debug=True).estimate
        assert est.status in tuple(LaneStatus)
        assert (est.width, est.height) == (frame.shape[1], frame.shape[0])
        if est.status != LaneStatus.NO_LINES:
            assert math.isfinite(est.cx) and math.isfinite(est.cy)


def test_extremes_cover_every_cfg_parameter() -> None:
    covered = {(n, f) for n, f, _ in EXTREMES}
    for name in CLASSICAL:
        for f in DETECTORS[name].Config.field_names():
            assert (name, f) in covered


TEST_BAG = REPO / "test" / "data" / "synthetic_frames.bag"
TEST_TRUTH = REPO / "test" / "data" / "synthetic_frames.json"


@pytest.mark.parametrize("name", CLASSICAL)
def test_detect_cli_on_the_recorded_test_bag(name: str) -> None:
    """The committed bag of synthetic frames (lanefollow make-test-data) against its ground truth."""
    if not (TEST_BAG.is_file() and TEST_TRUTH.is_file()):
        pytest.skip("test/data/synthetic_frames.{bag,json} absent (lanefollow make-test-data)")
    truth = json.loads(TEST_TRUTH.read_text())
    rc, out = _main(["detect", "--algorithm", name, str(TEST_BAG)])
    assert rc == 0
    records = [json.loads(line) for line in out.strip().splitlines()]
    assert len(records) == len(truth["frames"])
    checked = 0
    for rec, gt in zip(records, truth["frames"]):
        assert rec["frame"] == gt["index"]
        if rec["cx"] is None:
            continue
        row = rec["cy"] + rec["roi"][1]
        if not gt["rows"][0] <= row <= gt["rows"][-1]:
            continue
        centre = float(np.interp(row, gt["rows"], gt["center_x"]))
        # Rows of the truth are 60 px apart (linear interpolation on a gentle curve: < 1 px) and the frames
        # pass through the real preprocessor: the accuracy tolerances plus 3 px.
        assert abs(rec["cx"] + rec["roi"][0] - centre) <= {"kmeans": 2.0}.get(name, 5.0) + 3.0, rec
        checked += 1
    assert checked >= len(records) // 2
