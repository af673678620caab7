"""``lanefollow road-check`` and its consistency measure, on footage this test renders (lane_following.synth)."""
from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np
import pytest

from lane_following.cli.cmd_preprocess import drive_scenes
from lane_following.cli.main import main
from lane_following.evaluation.consistency import centre_outliers, clip_consistency
from lane_following.synth import RoadScene, render_road


def test_a_smooth_centre_has_no_outliers() -> None:
    t = np.linspace(0.0, 3.0, 90)
    assert not centre_outliers(0.5 + 0.05 * np.sin(t)).any()


def test_a_jump_is_an_outlier_and_nan_frames_are_not() -> None:
    c = np.full(40, 0.5)
    c[10] = 0.3  # one wrong frame
    c[20:23] = np.nan  # no centre
    bad = centre_outliers(c, half_window=5, tolerance=0.03)
    assert np.flatnonzero(bad).tolist() == [10]
    summary = clip_consistency(c, half_window=5, tolerance=0.03)
    assert (summary.frames, summary.with_centre, summary.outliers) == (40, 37, 1)
    assert summary.outlier_frac == pytest.approx(1 / 37)


def test_a_lone_centre_is_consistent_with_itself() -> None:
    c = np.full(11, np.nan)
    c[5] = 0.9
    assert not centre_outliers(c).any()
    assert math.isnan(clip_consistency([np.nan]).outlier_frac)


@pytest.mark.parametrize("kwargs", [dict(half_window=0), dict(tolerance=0.0), dict(tolerance=float("nan"))])
def test_bad_consistency_parameters_are_refused(kwargs) -> None:
    with pytest.raises(ValueError):
        centre_outliers([0.5, 0.5], **kwargs)


@pytest.fixture(scope="module")
def footage(tmp_path_factory):
    """A 30-frame mp4 of the Lot H-like drive and a folder of two stills."""
    root = tmp_path_factory.mktemp("road")
    video = str(root / "drive.mp4")
    writer = cv2.VideoWriter(video, cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (640, 480))
    if not writer.isOpened():
        pytest.skip("OpenCV cannot write mp4 here")
    for scene in drive_scenes(30):
        writer.write(render_road(scene).image)
    writer.release()
    stills = root / "stills"
    stills.mkdir()
    cv2.imwrite(str(stills / "a.png"), render_road(RoadScene()).image)
    cv2.imwrite(str(stills / "b.png"), render_road(RoadScene(curvature_1pm=0.05)).image)
    return video, str(stills), root


def test_road_check_reports_each_video_and_the_stills(footage, capsys) -> None:
    video, stills, root = footage
    grid = str(root / "new_folder" / "grid.png")  # the folder is created
    rc = main(["road-check", video, stills, "--algorithm", "dbscan", "--algorithm", "kmeans", "--json",
               "--grid", grid, "--grid-every", "10", "--grid-columns", "3"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    recs = out["results"]
    assert [(r["algorithm"], r["video"], r["frames"]) for r in recs] == [
        ("dbscan", True, 30), ("dbscan", False, 2), ("kmeans", True, 30), ("kmeans", False, 2)]
    for r in recs:
        assert sum(r["status_frac"].values()) == pytest.approx(1.0)
    video_recs = [r for r in recs if r["video"]]
    for r in video_recs:
        assert r["with_centre"] == 30  # a centre on every frame (K-Means: one line where its row meets a gap)
    dbscan = video_recs[0]
    # Both lines are painted in every rendered frame and the vehicle moves smoothly.
    assert dbscan["status_frac"]["TWO_LINES"] >= 0.9 and dbscan["outliers"] == 0
    image = cv2.imread(grid)
    assert image is not None
    # 2 algorithms x (3 video tiles + 2 stills) = 10 tiles in rows of 3: 4 rows, 3 tiles wide.
    assert image.shape[1] == 3 * 320


def test_road_check_table_and_a_missing_input(footage, capsys) -> None:
    video, _, _ = footage
    assert main(["road-check", video, "--algorithm", "lsrl"]) == 0
    table = capsys.readouterr().out
    assert "drive.mp4" in table and "ALL" in table
    assert main(["road-check", os.path.join(os.path.dirname(video), "nope.mp4"), "--algorithm", "lsrl"]) == 1
    assert "nope.mp4" in capsys.readouterr().err
