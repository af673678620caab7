"""``lanefollow bench --images DIR|GLOB [--size WxH]``: the latency table on real (here: written) frames."""
from __future__ import annotations

import io
import json
from contextlib import redirect_stderr, redirect_stdout

import cv2
import pytest

from lane_following.cli.main import main
from lane_following.synth import RoadScene, render_road


def _main(argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frames")
    image = render_road(RoadScene()).image  # a straight two-line road, 640x480
    for i in range(3):
        # Half size on disk: --size must bring them back to what the presets expect.
        assert cv2.imwrite(str(folder / ("%d.png" % i)), cv2.resize(image, (320, 240), interpolation=cv2.INTER_AREA))
    (folder / "notes.txt").write_text("not an image")
    return folder


@pytest.mark.parametrize("spec", ("dir", "glob"))
def test_bench_images_reports_latency_and_centre_share(frames_dir, spec) -> None:
    arg = str(frames_dir) if spec == "dir" else str(frames_dir / "*.png")
    rc, out, _ = _main(["bench", "--json", "--frames", "4", "--scenes", "2", "--families",
                        "--algorithms", "largest_contour", "dbscan", "--images", arg, "--size", "640x480"])
    assert rc == 0
    images = json.loads(out)["images"]
    assert images["frames"] == 3 and images["size"] == [640, 480]
    rows = {r["algorithm"]: r for r in images["results"]}
    assert list(rows) == ["largest_contour", "dbscan"]
    for r in rows.values():
        assert r["frames_timed"] == 4 and r["detect_p50_ms"] > 0 and r["centre_frac"] == 1.0
        assert r["found_frac"] == 0.0  # no ground truth: nothing is scored as found
    assert rows["dbscan"]["two_lines_frac"] == 1.0 and rows["largest_contour"]["two_lines_frac"] == 0.0


def test_bench_images_table_names_the_frames(frames_dir) -> None:
    rc, out, _ = _main(["bench", "--frames", "2", "--scenes", "2", "--families", "--algorithms", "kmeans",
                        "--images", str(frames_dir)])
    assert rc == 0
    assert "3 real frames" in out and "320x240" in out and "no ground truth" in out
    assert out.splitlines()[-1].split()[0] == "kmeans"


def test_bench_images_refuses_what_names_no_images(frames_dir, tmp_path) -> None:
    for spec in (str(tmp_path / "absent"), str(frames_dir / "*.jpg"), str(tmp_path)):
        rc, _, err = _main(["bench", "--frames", "2", "--scenes", "2", "--families", "--images", spec])
        assert rc != 0 and spec in err


@pytest.mark.parametrize("size", ("640", "640x", "axb", "8x480", "640x9000"))
def test_bench_size_is_checked(size) -> None:
    with pytest.raises(SystemExit) as exc:
        _main(["bench", "--size", size])
    assert exc.value.code == 2
