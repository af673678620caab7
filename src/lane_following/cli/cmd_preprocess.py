"""``lanefollow preprocess | bench-preprocess | make-test-data | synth-frames``.

* ``preprocess INPUT... --out DIR [--config YAML]``: run the Preprocessor (paper
  section V) over images, folders, videos or bags; writes one PNG per frame and
  ``summary.json``.
* ``bench-preprocess``: per-frame latency (p50/p99 ms) on synthetic 640x480 frames,
  for the default config (adaptive marking extraction), the fixed threshold, and with the
  perspective warp and Canny on.
* ``make-test-data --out test/data``: the recorded test frames (a ROS 1 bag of
  synthetic frames plus a JSON ground-truth sidecar), deterministically.
* ``synth-frames --out DIR``: synthetic frames as PNGs plus their ground truth.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from typing import Any, Dict, List, Optional

import cv2
import numpy as np

from lane_following.cli.argtypes import nonneg_int, positive_int, seed_int
from lane_following.cli.inputs import add_allow_truncated, report_truncated
from lane_following.evaluation.labels import culane_lines_text, tusimple_record
from lane_following.frames import iter_frames, write_image_bag
from lane_following.preprocess import OPENCV_THREADS, PreprocessConfig, Preprocessor
from lane_following.synth import RoadScene, make_scene_set, render_road

TEST_BAG = "synthetic_frames.bag"
TEST_SIDECAR = "synthetic_frames.json"
TEST_TOPIC = "/camera/image_raw"
TEST_RATE_HZ = 30.0
TEST_START_S = 1700000000.0  # a fixed epoch: the bag's bytes must not depend on when it was made
GT_ROWS = (270, 330, 390, 450)  # rows (px) whose ground truth the sidecar lists
SYNTH_TUSIMPLE = "tusimple.json"  # synth-frames' TuSimple label file
SYNTH_CULANE_LIST = "list.txt"  # synth-frames' CULane list file
SYNTH_LABEL_STEP_PX = 10  # label rows step (px), as TuSimple's h_samples and CULane's points


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "preprocess", help="run the Preprocessor over images, folders, videos or bags",
        description="Run the Preprocessor (paper section V) over each frame of the inputs and write "
                    "DIR/NNNNNN.png (mono8, the processed ROI) plus DIR/summary.json.")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="image file, folder of images, video or ROS 1 bag")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--config", help="YAML file: a preset (its preprocessor: section is used) or Preprocessor "
                                     "parameters (cfg names, e.g. threshold_lower: 200)")
    p.add_argument("--topic", help="bag image topic (default: the bag's only image topic)")
    p.add_argument("--max-frames", type=nonneg_int, default=0, help="stop after this many frames (0 = all)")
    add_allow_truncated(p)
    p.add_argument("--debug", action="store_true", help="also write DIR/NNNNNN_debug.png overlays")
    p.set_defaults(func=run_preprocess)

    b = subparsers.add_parser(
        "bench-preprocess", help="Preprocessor latency on synthetic 640x480 frames",
        description="Time Preprocessor.process on synthetic 640x480 road frames (varied scenes) for the "
                    "default config (adaptive marking extraction), the fixed threshold and with warp+canny on; "
                    "prints p50/p99/mean/max in ms per frame.")
    b.add_argument("--frames", type=positive_int, default=300, help="frames timed per config (default 300)")
    b.add_argument("--scenes", type=positive_int, default=14,
                   help="distinct synthetic frames cycled through (default 14)")
    b.add_argument("--threads", type=positive_int, default=OPENCV_THREADS,
                   help="OpenCV threads (default %d, what the preprocessor node uses: its bands are too small "
                        "for a thread pool to pay, and the other nodes need the other cores)" % OPENCV_THREADS)
    b.add_argument("--json", action="store_true", help="print JSON instead of a table")
    b.set_defaults(func=run_bench)

    m = subparsers.add_parser(
        "make-test-data", help="regenerate test/data (synthetic frames bag + ground truth)",
        description="Write OUT/%s (%s, sensor_msgs/Image bgr8, %g Hz header stamps, bz2 chunks) and "
                    "OUT/%s (ground-truth lane centre per frame), deterministically from lane_following.synth."
                    % (TEST_BAG, TEST_TOPIC, TEST_RATE_HZ, TEST_SIDECAR))
    m.add_argument("--out", default=os.path.join("test", "data"), help="output folder (default test/data)")
    m.add_argument("--frames", type=positive_int, default=10, help="number of frames (default 10)")
    m.set_defaults(func=run_make_test_data)

    s = subparsers.add_parser(
        "synth-frames", help="write synthetic road frames with ground truth",
        description="Render make_scene_set(N, SEED) to OUT/NNNNNN.png plus OUT/ground_truth.json "
                    "(per scene: its parameters and the true lane centre/left/right x per row), and label the "
                    "set in both standard formats for `lanefollow evaluate-images`: OUT/%s (TuSimple: JSON "
                    "lines, raw_file, lanes, h_samples every %d rows up from the bottom row) and "
                    "OUT/NNNNNN.lines.txt beside each image plus the list OUT/%s (CULane). The labels hold the "
                    "ego lane's painted lines (dashed lines through their gaps, as both datasets label them; a "
                    "'none' line is not labelled; the opposing lane's far line is not labelled)."
                    % (SYNTH_TUSIMPLE, SYNTH_LABEL_STEP_PX, SYNTH_CULANE_LIST))
    s.add_argument("--out", required=True, help="output folder (created)")
    s.add_argument("-n", type=positive_int, default=14, help="number of scenes (default 14)")
    s.add_argument("--seed", type=seed_int, default=0, help="seed of the scene set (default 0)")
    s.set_defaults(func=run_synth_frames)


# --------------------------------------------------------------------------
# preprocess
# --------------------------------------------------------------------------

def load_config(path: Optional[str]) -> PreprocessConfig:
    """A PreprocessConfig from a YAML file: a preset (its ``preprocessor`` section) or a flat mapping of
    Preprocessor parameters; read by the one preset loader (:mod:`lane_following.presets`), so an unknown key
    is an error naming the file and the key."""
    if not path:
        return PreprocessConfig()
    from lane_following.presets import SECTIONS, read_yaml, validate_section

    values = read_yaml(path)
    if values and all(k in SECTIONS for k in values):
        values = values.get("preprocessor") or {}
    return PreprocessConfig.from_mapping(validate_section("preprocessor", values, source=path), strict=True)


def run_preprocess(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    truncated: List[Any] = []
    frames = iter_frames(args.inputs, topic=args.topic, allow_truncated=True,  # judged below, after the frames
                         on_truncated=truncated.append)  # checks every input before anything is written
    os.makedirs(args.out, exist_ok=True)
    pre = Preprocessor(config)
    records: List[Dict[str, Any]] = []
    times: List[float] = []
    for n, frame in enumerate(frames):
        if args.max_frames and n >= args.max_frames:
            break
        t0 = time.perf_counter()
        result = pre.process(frame.image, debug=args.debug)
        times.append((time.perf_counter() - t0) * 1000.0)
        name = "%06d.png" % n
        _write_png(os.path.join(args.out, name), result.image)
        if result.debug is not None:
            _write_png(os.path.join(args.out, "%06d_debug.png" % n), result.debug)
        records.append({"output": name, "source": frame.source, "index": frame.index, "stamp": frame.stamp,
                        "input_size": [int(frame.image.shape[1]), int(frame.image.shape[0])],
                        "roi": list(result.roi),
                        "white_frac": round(float(np.count_nonzero(result.image)) / result.image.size, 6),
                        "process_ms": round(times[-1], 4)})
    summary = {"config": config.as_dict(), "inputs": list(args.inputs), "frames": len(records),
               "truncated": [{"source": c.source, "frames_read": c.frames_read, "frames_expected": c.frames_expected}
                             for c in truncated],
               "process_ms": _stats(times), "records": records}
    with open(os.path.join(args.out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=1)
    print("preprocessed %d frames -> %s (p50 %.3f ms/frame)"
          % (len(records), args.out, summary["process_ms"]["p50"] if times else float("nan")))
    return report_truncated("preprocess", truncated, args.allow_truncated)


def _write_png(path: str, image: np.ndarray) -> None:
    if not cv2.imwrite(path, image):
        raise OSError("cannot write %s" % path)


def _stats(times_ms: List[float]) -> Dict[str, float]:
    if not times_ms:
        return {"p50": float("nan"), "p99": float("nan"), "mean": float("nan"), "max": float("nan")}
    arr = np.asarray(times_ms)
    return {"p50": round(float(np.percentile(arr, 50)), 4), "p99": round(float(np.percentile(arr, 99)), 4),
            "mean": round(float(arr.mean()), 4), "max": round(float(arr.max()), 4)}


# --------------------------------------------------------------------------
# bench-preprocess
# --------------------------------------------------------------------------

BENCH_CONFIGS = (
    ("default", {}),  # adaptive marking extraction (the cfg default)
    ("fixed", {"threshold_mode": "fixed"}),  # the paper's white threshold
    ("warp+canny", {"warp_enable": True, "canny_enable": True}),
    ("mask+warp+canny", {"mask_enable": True, "warp_enable": True, "canny_enable": True}),
)


def run_bench(args: argparse.Namespace) -> int:
    if args.frames < 1 or args.scenes < 1:
        raise ValueError("--frames and --scenes must be >= 1")
    images = [render_road(s).image for s in make_scene_set(args.scenes, seed=0)]
    cv2.setNumThreads(args.threads)
    rows = []
    for name, changes in BENCH_CONFIGS:
        pre = Preprocessor(PreprocessConfig(**changes))
        for image in images:  # warm-up: fills the per-size caches, pages in OpenCV's code
            pre.process(image)
        times = []
        for i in range(args.frames):
            image = images[i % len(images)]
            t0 = time.perf_counter()
            pre.process(image)
            times.append((time.perf_counter() - t0) * 1000.0)
        row = {"config": name, "frames": args.frames}
        row.update(_stats(times))
        rows.append(row)
    if args.json:
        print(json.dumps({"size": [640, 480], "opencv_threads": cv2.getNumThreads(),
                          "load_average": list(os.getloadavg()), "results": rows}, indent=1))
        return 0
    print("Preprocessor.process on 640x480 synthetic frames (%d scenes, OpenCV threads %d, load average %.2f)"
          % (len(images), cv2.getNumThreads(), os.getloadavg()[0]))
    print("%-16s %7s %9s %9s %9s %9s" % ("config", "frames", "p50 ms", "p99 ms", "mean ms", "max ms"))
    for r in rows:
        print("%-16s %7d %9.3f %9.3f %9.3f %9.3f" % (r["config"], r["frames"], r["p50"], r["p99"], r["mean"], r["max"]))
    return 0


# --------------------------------------------------------------------------
# make-test-data, synth-frames
# --------------------------------------------------------------------------

def drive_scenes(n: int) -> List[RoadScene]:
    """A short drive on a Lot H-like lane (dashed centre line left, solid edge right) at 3 m/s, 30 Hz.

    Low noise and texture keep the bz2-compressed bag small.
    """
    scenes = []
    for i in range(n):
        t = i / TEST_RATE_HZ
        scenes.append(RoadScene(
            left_line="dashed", right_line="solid", dash_phase_m=0.0 - 3.0 * t,
            lateral_offset_m=0.25 * math.sin(2.0 * t), heading_rad=0.03 * math.cos(2.0 * t),
            curvature_1pm=0.04 * min(1.0, t), asphalt_texture=2.0, noise_sigma=0.0, seed=1000 + i))
    return scenes


def _gt_rows(frame: Any, rows: Any) -> Dict[str, Any]:
    def pick(arr: np.ndarray) -> List[Optional[float]]:
        return [None if not np.isfinite(arr[r]) else round(float(arr[r]), 3) for r in rows]

    return {"rows": list(rows), "center_x": pick(frame.center_x), "left_x": pick(frame.left_x),
            "right_x": pick(frame.right_x)}


def run_make_test_data(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise ValueError("--frames must be >= 1")
    os.makedirs(args.out, exist_ok=True)
    scenes = drive_scenes(args.frames)
    rendered = [render_road(s) for s in scenes]
    stamps = [TEST_START_S + i / TEST_RATE_HZ for i in range(len(scenes))]
    bag = os.path.join(args.out, TEST_BAG)
    tmp = bag + ".tmp"
    if os.path.exists(tmp):
        os.remove(tmp)
    write_image_bag(tmp, [(s, f.image) for s, f in zip(stamps, rendered)], topic=TEST_TOPIC, encoding="bgr8",
                    frame_id="camera", compression="bz2")
    os.replace(tmp, bag)
    sidecar = {
        "bag": TEST_BAG, "topic": TEST_TOPIC, "encoding": "bgr8", "rate_hz": TEST_RATE_HZ,
        "generator": "lanefollow make-test-data (lane_following.synth)",
        "convention": "x in px, pixel centres at integers; rows are image rows (0 = top)",
        "frames": [dict(index=i, stamp=round(st, 9), scene=_scene_dict(f.scene), **_gt_rows(f, GT_ROWS))
                   for i, (st, f) in enumerate(zip(stamps, rendered))],
    }
    with open(os.path.join(args.out, TEST_SIDECAR), "w") as fh:
        json.dump(sidecar, fh, indent=1)
        fh.write("\n")
    print("wrote %s (%d frames, %.2f MB) and %s" % (bag, len(rendered), os.path.getsize(bag) / 1e6,
                                                   os.path.join(args.out, TEST_SIDECAR)))
    return 0


def _scene_dict(scene: RoadScene) -> Dict[str, Any]:
    return dataclasses.asdict(scene)


def run_synth_frames(args: argparse.Namespace) -> int:
    if args.n < 1:
        raise ValueError("-n must be >= 1")
    os.makedirs(args.out, exist_ok=True)
    records = []
    tusimple = []
    for i, scene in enumerate(make_scene_set(args.n, seed=args.seed)):
        frame = render_road(scene)
        name = "%06d.png" % i
        _write_png(os.path.join(args.out, name), frame.image)
        rows = list(range(0, scene.height, 10))
        records.append(dict(image=name, scene=_scene_dict(scene), **_gt_rows(frame, rows)))
        h_samples, lanes_x = _label_lanes(frame)
        tusimple.append(tusimple_record(name, lanes_x, h_samples))
        ys = np.asarray(h_samples, np.float64)
        lanes = [np.stack([x, ys], axis=1)[np.isfinite(x)] for x in lanes_x]
        with open(os.path.join(args.out, "%06d.lines.txt" % i), "w") as fh:
            fh.write(culane_lines_text([lane for lane in lanes if len(lane)]))
    with open(os.path.join(args.out, "ground_truth.json"), "w") as fh:
        json.dump({"frames": records}, fh, indent=1)
    with open(os.path.join(args.out, SYNTH_TUSIMPLE), "w") as fh:
        fh.writelines(json.dumps(r) + "\n" for r in tusimple)
    with open(os.path.join(args.out, SYNTH_CULANE_LIST), "w") as fh:
        fh.writelines(r["image"] + "\n" for r in records)
    print("wrote %d frames + ground_truth.json, %s (TuSimple) and *.lines.txt + %s (CULane) to %s"
          % (len(records), SYNTH_TUSIMPLE, SYNTH_CULANE_LIST, args.out))
    return 0


def _label_lanes(frame: Any) -> Any:
    """(h_samples, [x per row for each labelled line]) of a SynthFrame: rows every SYNTH_LABEL_STEP_PX up from
    the bottom row, x NaN where the line is off the image or the row sees no ground."""
    scene = frame.scene
    h_samples = list(range(scene.height - 1, -1, -SYNTH_LABEL_STEP_PX))[::-1]
    lanes_x = []
    for kind, xs in ((scene.left_line, frame.left_x), (scene.right_line, frame.right_x)):
        if kind == "none":
            continue
        x = np.asarray(xs, np.float64)[h_samples]
        with np.errstate(invalid="ignore"):
            x = np.where((x >= 0) & (x <= scene.width - 1), x, np.nan)
        if np.isfinite(x).any():
            lanes_x.append(x)
    return h_samples, lanes_x
