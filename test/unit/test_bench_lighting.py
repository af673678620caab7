"""``lanefollow bench``: the lighting families, with the fixed and the adaptive marking extraction."""
from __future__ import annotations

import io
import json
from contextlib import redirect_stdout

import pytest

from lane_following.cli.main import main


def _main(argv):
    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(argv)
    return rc, buf.getvalue()


def test_bench_scores_each_lighting_family_per_mode_and_detector() -> None:
    rc, out = _main(["bench", "--json", "--frames", "2", "--scenes", "2", "--algorithms", "lsrl", "dbscan",
                     "--families", "overcast", "night", "--family-scenes", "3", "--threshold-mode", "both"])
    assert rc == 0
    rows = json.loads(out)["lighting"]
    assert [(r["threshold_mode"], r["algorithm"]) for r in rows] == [
        ("fixed", "lsrl"), ("fixed", "dbscan"), ("adaptive", "lsrl"), ("adaptive", "dbscan")]
    for r in rows:
        assert list(r["families"]) == ["overcast", "night"]
        for cell in r["families"].values():
            assert cell["scenes"] == 3 and 0.0 <= cell["found_frac"] <= 1.0
    # Overcast paint (15-40 grey levels over the road) is below the paper's threshold of 180 and above
    # the adaptive margin.
    assert all(r["families"]["overcast"]["found_frac"] == 0.0 for r in rows if r["threshold_mode"] == "fixed")
    adaptive = [r for r in rows if r["threshold_mode"] == "adaptive"]
    assert all(r["families"]["overcast"]["found_frac"] >= 2.0 / 3.0 for r in adaptive)
    assert all(r["families"]["overcast"]["error_p95_pct"] < 2.0 for r in adaptive)


def test_bench_prints_the_lighting_table_and_can_skip_it(capsys) -> None:
    rc, out = _main(["bench", "--frames", "2", "--scenes", "2", "--algorithms", "kmeans", "--families",
                     "dark_asphalt", "--family-scenes", "2", "--threshold-mode", "adaptive"])
    assert rc == 0 and "lighting families (2 scenes each)" in out and "dark_asphalt     adaptive" in out
    rc, out = _main(["bench", "--json", "--frames", "2", "--scenes", "2", "--algorithms", "kmeans", "--families"])
    assert rc == 0 and json.loads(out)["lighting"] == []


@pytest.mark.parametrize("argv", [["--families", "fog"], ["--family-scenes", "0"], ["--threshold-mode", "otsu"]])
def test_bench_rejects_bad_lighting_options(argv, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--frames", "2", "--scenes", "2", "--algorithms", "kmeans"] + argv)
    assert exc.value.code == 2 and argv[0] in capsys.readouterr().err
