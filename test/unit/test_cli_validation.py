"""``lanefollow`` input validation: every numeric option finite and in range (argparse's exit code 2 with the
reason), files and directories named as such, truncated videos reported (exit 1 unless --allow-truncated).

Everything goes through :func:`lane_following.cli.main.main` as a user's command line does.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import List

import cv2
import numpy as np
import pytest

from lane_following.cli import argtypes
from lane_following.cli.main import main


def _refused(argv: List[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2  # argparse's usage error: nothing ran
    return capsys.readouterr().err


# option, value, the words the reason must contain
BAD_NUMBERS = [
    (["trial", "-a", "dbscan", "--latency-ms"], "nan", "not finite"),
    (["trial", "-a", "dbscan", "--latency-ms"], "-50", "out of range"),
    (["trial", "-a", "dbscan", "--latency-ms"], "inf", "not finite"),
    (["trial", "-a", "dbscan", "--latency-ms"], "fast", "not a number"),
    (["trial", "-a", "dbscan", "--laps"], "0", "out of range"),
    (["trial", "-a", "dbscan", "--laps"], "1.5", "not an integer"),
    (["trial", "-a", "dbscan", "--attempts"], "-1", "out of range"),
    (["trial", "-a", "dbscan", "--attempts"], "1000", "out of range"),
    (["trial", "-a", "dbscan", "--speed"], "0", "out of range"),
    (["trial", "-a", "dbscan", "--speed"], "12", "<= 11"),
    (["trial", "-a", "dbscan", "--speed"], "nan", "not finite"),
    (["trial", "-a", "dbscan", "--seed"], "-3", "out of range"),
    (["study", "--processes"], "0", "out of range"),
    (["study", "--laps"], "0", "out of range"),
    (["study", "--top-speed-laps"], "-2", "out of range"),
    (["study", "--condition-laps"], "0", "out of range"),
    (["study", "--latency-ms"], "-1", "out of range"),
    (["study", "--outer-speeds"], "nan", "not finite"),
    (["demo", "--laps"], "0", "out of range"),
    (["detect", "x.png", "--algorithm", "dbscan", "--max-frames"], "-1", "out of range"),
    (["bench", "--frames"], "0", "out of range"),
    (["bench", "--scenes"], "-4", "out of range"),
    (["preprocess", "x.png", "--out", "o", "--max-frames"], "-5", "out of range"),
    (["bench-preprocess", "--frames"], "0", "out of range"),
    (["make-test-data", "--frames"], "0", "out of range"),
    (["synth-frames", "--out", "o", "-n"], "0", "out of range"),
    (["bench-sim", "--seconds"], "0", "out of range"),
    (["bench-sim", "--seconds"], "nan", "not finite"),
    (["bench-sim", "--speed"], "-2", "out of range"),
    (["bench-sim", "--rate"], "5", ">= 10"),
    (["bench-render", "--frames"], "0", "out of range"),
    (["bench-latency", "--steps"], "0", "out of range"),
    (["bench-latency", "--duration"], "-10", "out of range"),
    (["bench-latency", "--timeout"], "nan", "not finite"),
    (["ros-demo", "--timeout"], "0", "out of range"),
    (["comfort", "x.bag", "--target-speed"], "-1", "out of range"),
    (["train-deeplsd", "--lr"], "0", "out of range"),
    (["train-deeplsd", "--steps"], "0", "out of range"),
    (["train-deeplsd", "--width"], "8", "from 16 to 4096"),
    (["train-deeplsd", "--crop-width"], "-1", "out of range"),
    (["bench-deeplsd", "--input-scale"], "2", "<= 1"),
    (["bench-deeplsd", "--crop-top"], "1", "< 1"),
    (["bench-deeplsd", "--threads"], "0", "out of range"),
    (["course", "extract", __file__, "--work-ppm"], "1", ">= 5"),
    (["course", "extract", __file__, "--spacing"], "nan", "not finite"),
]


@pytest.mark.parametrize("argv, value, reason", BAD_NUMBERS, ids=[" ".join(a[:1] + a[-1:]) + "=" + v
                                                                   for a, v, _ in BAD_NUMBERS])
def test_bad_numbers_are_refused_with_their_reason(argv, value, reason, capsys) -> None:
    err = _refused(argv + [value], capsys)
    assert "argument %s" % argv[-1] in err
    assert reason in err and value in err


def test_every_numeric_option_has_a_checked_type() -> None:
    """No subcommand takes a bare int/float: each numeric option goes through an argtypes helper."""
    from lane_following.cli.main import build_parser

    unchecked = []
    stack = [build_parser()]
    while stack:
        parser = stack.pop()
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.type in (int, float) and not action.choices:
                unchecked.append("%s %s" % (parser.prog, "/".join(action.option_strings) or action.dest))
    assert not unchecked, "numeric options without a range check: %s" % unchecked


def test_a_directory_where_a_file_is_expected_is_named_a_directory(tmp_path, capsys) -> None:
    err = _refused(["course", "extract", str(tmp_path)], capsys)
    assert "is a directory" in err and "no such file" not in err
    err = _refused(["course", "info", "--course", str(tmp_path / "absent.yaml")], capsys)
    assert "no such file" in err
    err = _refused(["course", "extract", __file__, "--compare-waypoints", __file__], capsys)
    assert "not a directory" in err


def test_a_directory_given_as_a_bag_is_named_a_directory(tmp_path, capsys) -> None:
    main(["comfort", str(tmp_path)])
    err = capsys.readouterr()
    assert "is a directory" in err.out + err.err and "no such file" not in err.out + err.err


def test_helpers_accept_the_bounds_they_state() -> None:
    assert argtypes.positive_float("1e-9") == 1e-9
    assert argtypes.nonneg_int(" 0 ") == 0
    assert argtypes.finite_float(0.0, 1.0)("1") == 1.0
    assert argtypes.finite_float(0.0, 1.0, hi_open=True).describe() == "a finite number >= 0 and < 1"
    assert argtypes.int_range(1, 3)("3") == 3
    assert argtypes.cfg_float("lane_following.preprocess:PreprocessConfig", "crop_top_frac")("0.45") == 0.45
    for bad in ("nan", "-inf", "0", "-1"):
        with pytest.raises(argparse.ArgumentTypeError):
            argtypes.positive_float(bad)
    with pytest.raises(argparse.ArgumentTypeError):
        argtypes.int_range(0, 10)("1e3")
    with pytest.raises(KeyError):
        argtypes.cfg_float("lane_following.preprocess:PreprocessConfig", "no_such_field")("1")
    assert not math.isnan(argtypes.nonneg_float("0"))


# ------------------------------------------------------------------- truncated videos

def _truncated_avi(path: Path, n: int = 30) -> int:
    """An MJPG AVI of ``n`` road-like frames cut in half; returns the frames its header still declares."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (160, 120))
    assert writer.isOpened()
    for i in range(n):
        img = np.full((120, 160, 3), 90, np.uint8)
        cv2.line(img, (30 + i, 119), (70, 60), (255, 255, 255), 3)
        cv2.line(img, (130 - i, 119), (90, 60), (255, 255, 255), 3)
        writer.write(img)
    writer.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return n


def test_preprocess_reports_a_truncated_video_and_exits_non_zero(tmp_path, capsys) -> None:
    clip = tmp_path / "clip.avi"
    expected = _truncated_avi(clip)
    out = tmp_path / "out"
    assert main(["preprocess", str(clip), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "clip.avi" in err and "of %d frames" % expected in err and "--allow-truncated" in err
    summary = json.loads((out / "summary.json").read_text())  # what was read is kept
    assert 0 < summary["frames"] < expected
    assert summary["truncated"] == [{"source": str(clip), "frames_read": summary["frames"],
                                     "frames_expected": expected}]
    assert main(["preprocess", str(clip), "--out", str(tmp_path / "out2"), "--allow-truncated"]) == 0
    assert "warning" in capsys.readouterr().err


def test_detect_reports_a_truncated_video_and_exits_non_zero(tmp_path, capsys) -> None:
    clip = tmp_path / "clip.avi"
    expected = _truncated_avi(clip)
    assert main(["detect", str(clip), "--algorithm", "largest_contour"]) == 1
    captured = capsys.readouterr()
    records = [json.loads(line) for line in captured.out.splitlines()]
    assert 0 < len(records) < expected  # every frame read was processed and printed
    assert "read %d of %d frames" % (len(records), expected) in captured.err
    assert main(["detect", str(clip), "--algorithm", "largest_contour", "--allow-truncated"]) == 0


def test_max_frames_zero_means_all_and_a_limit_stops_early(tmp_path, capsys) -> None:
    img = np.full((120, 160, 3), 90, np.uint8)
    for i in range(3):
        cv2.imwrite(str(tmp_path / ("%d.png" % i)), img)
    assert main(["detect", str(tmp_path), "--algorithm", "largest_contour", "--max-frames", "2"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 2
    assert main(["detect", str(tmp_path), "--algorithm", "largest_contour", "--max-frames", "0"]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 3


def test_trial_lane_model_options_are_lock_step_only(capsys) -> None:
    assert main(["trial", "-a", "dbscan", "--ros", "--tracker"]) == 2
    assert "--preset beyond" in capsys.readouterr().err
    assert main(["trial", "-a", "dbscan", "--ros", "--steering-law", "pure_pursuit"]) == 2
    with pytest.raises(SystemExit):
        main(["trial", "-a", "dbscan", "--steering-law", "lqr"])
