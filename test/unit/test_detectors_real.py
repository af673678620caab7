"""The classical detectors on real dash-camera frames (../shared/data/road_images) with the highway preset.

Skipped when the data folder is absent. The frames carry no labels, so the checks are the ones a look
at the images supports: the camera sits near the lane centre of a straight road on the straight frames,
so both lines must be found and the lane centre must lie near the image middle. The measured lane
centre in the ROI of those frames is at 0.50-0.51 of the width; the tolerance of 0.05 of the width
(64 px at 1280) covers that bias, the dashed line's sparse paint, and the frames' slight headings.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from lane_following.detectors import LaneStatus, create
from lane_following.presets import load_preset, section_config

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
ROAD = DATA / "road_images"
CLASSICAL = ("largest_contour", "lsrl", "kmeans", "dbscan")
STRAIGHT = ("udacity_advanced/straight_lines1.jpg", "udacity_advanced/straight_lines2.jpg",
            "udacity_p1/solidWhiteRight.jpg", "udacity_p1/solidYellowLeft.jpg")
CENTRE_TOL_FRAC = 0.05
CLIP_CENTRE_TOL_FRAC = 0.06  # a moving car drifts a little within its lane over the clip

pytestmark = pytest.mark.skipif(not ROAD.is_dir(),
                                reason="../shared/data/road_images is absent (real data is optional)")


@pytest.fixture(scope="module")
def highway():
    preprocess = pytest.importorskip("lane_following.preprocess")

    def pipeline(name: str):
        """The Preprocessor and a fresh detector from config/presets/highway/<name>.yaml."""
        preset = load_preset(name, "highway")
        pre = preprocess.Preprocessor(section_config(preset, "preprocessor"))
        return pre, create(name, section_config(preset, "lane_detector", name))

    return pipeline


def _image(rel: str) -> np.ndarray:
    image = cv2.imread(str(ROAD / rel))
    if image is None:
        pytest.skip("cannot read %s" % rel)
    return image


@pytest.mark.parametrize("name", CLASSICAL)
def test_every_road_image_runs(name: str, highway) -> None:
    pre, det = highway(name)
    paths = sorted(ROAD.glob("udacity_*/*.jpg"))
    assert len(paths) >= 20
    for path in paths:
        mask = pre.process(cv2.imread(str(path))).image
        out = det.detect(mask, debug=True)
        est = out.estimate
        assert (est.width, est.height) == (mask.shape[1], mask.shape[0])
        assert out.debug is not None and out.debug.shape[0] == mask.shape[0]
        if est.status != LaneStatus.NO_LINES:
            assert math.isfinite(est.cx) and math.isfinite(est.cy), path


@pytest.mark.parametrize("name", CLASSICAL)
@pytest.mark.parametrize("rel", STRAIGHT)
def test_straight_frames_centre_near_the_middle(name: str, rel: str, highway) -> None:
    pre, det = highway(name)
    mask = pre.process(_image(rel)).image
    est = det.detect(mask).estimate
    expected = LaneStatus.ONE_LINE if name == "largest_contour" else LaneStatus.TWO_LINES
    assert est.status == expected, "%s on %s: %s" % (name, rel, est.status.name)
    assert abs(est.cx / est.width - 0.5) <= CENTRE_TOL_FRAC, "%s on %s: cx = %.3f W" % (name, rel, est.cx / est.width)


@pytest.mark.parametrize("name", CLASSICAL)
def test_video_clip_tracks_the_lane(name: str, highway) -> None:
    frames_mod = pytest.importorskip("lane_following.frames")
    clip = ROAD / "clips" / "solidWhiteRight.mp4"
    if not clip.is_file():
        pytest.skip("clip %s is absent" % clip.name)
    pre, det = highway(name)  # one detector: state carries across frames
    statuses = []
    for frame in itertools.islice(frames_mod.iter_frames([str(clip)]), 0, 221, 8):
        est = det.detect(pre.process(frame.image).image).estimate
        statuses.append(est.status)
        assert est.has_center, "frame %d: no lane" % frame.index
        assert abs(est.cx / est.width - 0.5) <= CLIP_CENTRE_TOL_FRAC, "frame %d: cx = %.3f W" % (
            frame.index, est.cx / est.width)
    assert len(statuses) >= 25
    if name in ("lsrl", "dbscan"):
        # Solid right line, dashed left line: both are found on (nearly) every frame.
        assert statuses.count(LaneStatus.TWO_LINES) >= 0.9 * len(statuses)


ROAD_TWO_LINES_MIN = 0.9  # issue 11's target on the stills and the clips' frames with the highway preset


@pytest.mark.parametrize("name", ("kmeans", "dbscan"))
def test_both_lines_on_nine_in_ten_road_frames(name: str, highway) -> None:
    """TWO_LINES on >= 90 % of the 23 stills plus every frame of the clips (each clip through one detector),
    with the centre consistent from frame to frame on >= 95 % of the clips' frames that have one."""
    frames_mod = pytest.importorskip("lane_following.frames")
    consistency = pytest.importorskip("lane_following.evaluation.consistency")
    pre, det = highway(name)
    two = total = outliers = with_centre = 0
    for path in sorted(ROAD.glob("udacity_*/*.jpg")):
        det.reset()
        two += det.detect(pre.process(_image(str(path.relative_to(ROAD)))).image).estimate.status \
            == LaneStatus.TWO_LINES
        total += 1
    clips = sorted((ROAD / "clips").glob("*.mp4"))
    for clip in clips:
        det.reset()
        centres = []
        for frame in frames_mod.iter_frames([str(clip)], allow_truncated=True):
            est = det.detect(pre.process(frame.image).image).estimate
            two += est.status == LaneStatus.TWO_LINES
            total += 1
            centres.append(est.cx / est.width if est.has_center else float("nan"))
        c = consistency.clip_consistency(centres)
        outliers += c.outliers
        with_centre += c.with_centre
    assert total >= 23 + 100 * len(clips) // 2
    assert two >= ROAD_TWO_LINES_MIN * total, "%s: TWO_LINES on %d of %d frames" % (name, two, total)
    assert outliers <= 0.05 * with_centre, "%s: %d of %d centres jump" % (name, outliers, with_centre)
