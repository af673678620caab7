"""``lanefollow detect | bench``: the lane detectors (paper section VI) without a ROS master.

* ``detect --algorithm NAME [--config PRESET] [--debug-out DIR] INPUT...``: preprocessing + detection on
  image files, folders, videos or bags; one JSON object per frame on stdout.
* ``bench [--json] [--frames N] [--algorithms ...] [--threshold-mode fixed|adaptive|both] [--families ...]``:
  per detector, latency (p50/p99 ms per frame, with and without preprocessing) on synthetic 640x480 frames,
  the lane-centre error against the synthetic ground truth on a generated scene set, and per lighting
  family (``lane_following.synth.LIGHTING_FAMILIES``) the share of frames with a lane centre and its error
  as a percentage of the image width, with the fixed and/or the adaptive marking extraction.
  ``--images DIR|GLOB... [--size WxH]`` adds the same latency table on real frames (no ground truth: the share
  of frames with a lane centre and with two lines instead of the error).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from lane_following.cli.argtypes import image_size, nonneg_int, positive_int, seed_int
from lane_following.cli.inputs import add_allow_truncated, report_truncated
from lane_following.detectors import DETECTORS, DetectorOutput, LaneDetector, LaneEstimate, LaneStatus, create

CLASSICAL = ("largest_contour", "lsrl", "kmeans", "dbscan", "birdseye_track")


def register(subparsers: Any) -> None:
    d = subparsers.add_parser(
        "detect", help="run preprocessing + a lane detector over images, folders, videos or bags",
        description="Run the Preprocessor and one lane detector (paper sections V-VI) on every frame of the "
                    "inputs and print one JSON object per frame: input, frame, algorithm, status, cx, cy "
                    "(px in the detector's input, the preprocessed ROI), width, height (of that image), "
                    "offset ((cx - width/2) / (width/2)), ms (detector time), preprocess_ms, roi "
                    "([x0, y0, x1, y1] of the ROI in the frame). NaN values are printed as null.")
    d.add_argument("inputs", nargs="+", metavar="INPUT", help="image file, folder of images, video or ROS 1 bag")
    d.add_argument("--algorithm", required=True, choices=sorted(_known()), help="detector to run")
    d.add_argument("--config", help="preset: a YAML file (sections named after the nodes: preprocessor:, "
                                    "lane_detector:, ...) or a setting name, course or highway = "
                                    "config/presets/SETTING/ALGORITHM.yaml; default: the cfg defaults")
    d.add_argument("--debug-out", metavar="DIR",
                   help="write each frame's debug image to DIR/<n>_<stem>_<frame>_<algo>.png (n counts all frames)")
    d.add_argument("--topic", help="bag image topic (default: the bag's only image topic)")
    d.add_argument("--max-frames", type=nonneg_int, default=0, help="stop after this many frames (0 = all)")
    add_allow_truncated(d)
    d.set_defaults(func=run_detect)

    b = subparsers.add_parser(
        "bench", help="detector latency and accuracy on synthetic 640x480 frames",
        description="For each detector: p50/p99 ms per frame without and with preprocessing on synthetic "
                    "640x480 frames (lane_following.synth.make_scene_set, every kind: straight, curves, dashed, "
                    "missing lines, clutter, shadows, glare, noise, sharp curve, opposing lane, faded, hard), "
                    "then the lane-centre error |cx - true centre| (px, full frame) at the reported row on "
                    "each scene from a fresh detector: found %, mean and p95. Then per lighting family "
                    "(overcast, bright concrete, dark asphalt, wet glare, hard shadows, worn paint, night): found % "
                    "and the centre error (mean, p95) in % of the image width, per detector, with the "
                    "Preprocessor's threshold_mode as configured or as --threshold-mode says. Prints tables.")
    b.add_argument("--frames", type=positive_int, default=300, help="frames timed per detector (default 300)")
    b.add_argument("--scenes", type=positive_int, default=56,
                   help="synthetic scenes rendered (default 56 = 4 per kind)")
    b.add_argument("--seed", type=seed_int, default=0, help="seed of the scene set (default 0)")
    b.add_argument("--algorithms", nargs="+", metavar="NAME", help="detectors (default: %s)" % " ".join(CLASSICAL))
    b.add_argument("--config", help="preset YAML or setting name (course, highway), as for detect "
                                    "(default: the cfg defaults)")
    b.add_argument("--threshold-mode", choices=("fixed", "adaptive", "both"), default=None,
                   help="marking extraction for every table (fixed: the paper's white threshold; adaptive: local "
                        "contrast); both: the lighting table once per mode (default: as the preset or cfg says)")
    b.add_argument("--families", nargs="*", metavar="FAMILY", default=None, choices=_lighting_families(),
                   help="lighting families to score (default: all of %s; none given: skip the table)"
                        % ", ".join(_lighting_families()))
    b.add_argument("--family-scenes", type=positive_int, default=20,
                   help="synthetic scenes per lighting family (default 20)")
    b.add_argument("--images", nargs="+", metavar="DIR|GLOB",
                   help="also bench on real frames: folders of images, image files or glob patterns (quote them); "
                        "no ground truth, so the table gives latency and the share of frames with a centre / with "
                        "two lines")
    b.add_argument("--size", type=image_size, metavar="WxH",
                   help="resize every --images frame to WxH (INTER_AREA) before preprocessing, e.g. 640x480 "
                        "(default: as read)")
    b.add_argument("--json", action="store_true", help="print JSON instead of a table")
    b.set_defaults(func=run_bench)


def _known() -> List[str]:
    return list(DETECTORS)


def _lighting_families() -> Tuple[str, ...]:
    from lane_following.synth import LIGHTING_FAMILIES

    return LIGHTING_FAMILIES


# --------------------------------------------------------------------------
# shared
# --------------------------------------------------------------------------

def setup_pipeline(algorithm: str, config: Optional[str]) -> Tuple[Any, LaneDetector]:
    """The Preprocessor and the detector configured from a preset (cfg defaults without one).

    Raises:
        PresetError: the preset is missing, or not valid against the cfgs (file, section and key named).
    """
    from lane_following.preprocess import Preprocessor
    from lane_following.presets import load_preset, section_config

    preset = load_preset(algorithm, config) if config else {}  # type: Dict[str, Dict[str, Any]]
    pre = Preprocessor(section_config(preset, "preprocessor"))
    detector = create(algorithm, section_config(preset, "lane_detector", algorithm))
    if hasattr(detector, "set_camera"):  # a metric detector: the preset's camera geometry (cfg/LaneModel.cfg)
        from lane_following.lane_model import lane_model_configs
        from lane_following.presets import lane_model_values

        geo_cfg, _ = lane_model_configs(lane_model_values(preset))
        detector.set_camera(geo_cfg.geometry(geo_cfg.robot_file_values()))
    return pre, detector


def prepare_detector(detector: LaneDetector, frame_bgr: np.ndarray, result: Any) -> None:
    """Tell a metric detector (one with ``set_camera``) where its input lies: the frame's size (its camera
    geometry is scaled to it) and the ROI's origin in it.  Nothing for the others; cheap when unchanged."""
    if hasattr(detector, "set_camera"):
        detector.set_camera(detector.geometry, origin=(float(result.roi[0]), float(result.roi[1])),
                            frame_size=(int(frame_bgr.shape[1]), int(frame_bgr.shape[0])))


def detector_input(detector: LaneDetector, frame_bgr: np.ndarray, result: Any) -> np.ndarray:
    """What ``detector`` takes: the preprocessed mask, or (``INPUT = "gray"``) the grayscale ROI."""
    if detector.INPUT == "gray":
        x0, y0, x1, y1 = result.roi
        return cv2.cvtColor(np.ascontiguousarray(frame_bgr[y0:y1, x0:x1]), cv2.COLOR_BGR2GRAY)
    return result.image


def detect_frame(pre: Any, detector: LaneDetector, frame_bgr: np.ndarray,
                 debug: bool = False) -> Tuple[Any, DetectorOutput, float]:
    """Preprocessing + detection of one frame: (PreprocessResult, DetectorOutput, preprocessing ms).

    The estimate is in the detector's input pixels (the ROI, bird's-eye if the Preprocessor warps);
    ``result.roi`` and ``result.warp_matrix`` map it back to the frame.
    """
    t0 = time.perf_counter()
    result = pre.process(frame_bgr)
    pre_ms = (time.perf_counter() - t0) * 1000.0
    prepare_detector(detector, frame_bgr, result)
    return result, detector.detect(detector_input(detector, frame_bgr, result), debug=debug), pre_ms


def _num(x: float, nd: int = 3) -> Optional[float]:
    """JSON-safe number: NaN/inf -> None."""
    return round(float(x), nd) if math.isfinite(x) else None


def estimate_record(estimate: LaneEstimate) -> Dict[str, Any]:
    return {"status": estimate.status.name, "cx": _num(estimate.cx), "cy": _num(estimate.cy),
            "width": int(estimate.width), "height": int(estimate.height), "offset": _num(estimate.offset, 5),
            "ms": _num(estimate.processing_ms, 4)}


# --------------------------------------------------------------------------
# detect
# --------------------------------------------------------------------------

def run_detect(args: argparse.Namespace) -> int:
    from lane_following.frames import iter_frames

    pre, detector = setup_pipeline(args.algorithm, args.config)
    truncated: List[Any] = []
    frames = iter_frames(args.inputs, topic=args.topic, allow_truncated=True,  # judged below, after the frames
                         on_truncated=truncated.append)  # checks every input before anything runs
    if args.debug_out:
        os.makedirs(args.debug_out, exist_ok=True)
    for n, frame in enumerate(frames):
        if args.max_frames and n >= args.max_frames:
            break
        result, out, pre_ms = detect_frame(pre, detector, frame.image, debug=bool(args.debug_out))
        record = {"input": frame.source, "frame": int(frame.index), "algorithm": args.algorithm}
        record.update(estimate_record(out.estimate))
        record["preprocess_ms"] = _num(pre_ms, 4)
        record["roi"] = [int(v) for v in result.roi]
        print(json.dumps(record), flush=True)
        if args.debug_out and out.debug is not None:
            stem = os.path.splitext(os.path.basename(frame.source))[0]
            path = os.path.join(args.debug_out, "%06d_%s_%06d_%s.png" % (n, stem, frame.index, args.algorithm))
            if not cv2.imwrite(path, out.debug):
                raise OSError("cannot write %s" % path)
    return report_truncated("detect", truncated, args.allow_truncated)


# --------------------------------------------------------------------------
# bench
# --------------------------------------------------------------------------

def _percentiles(values: Sequence[float]) -> Tuple[float, float]:
    if len(values) == 0:
        return float("nan"), float("nan")
    arr = np.asarray(values, np.float64)
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


def centre_error_px(estimate: LaneEstimate, roi: Sequence[int], center_x: np.ndarray) -> float:
    """|cx - true centre| (px) at the estimate's row, in full-frame pixels; NaN without a centre or truth."""
    if not estimate.has_center:
        return float("nan")
    x0, y0 = roi[0], roi[1]
    row = estimate.cy + y0
    rows = np.arange(len(center_x), dtype=np.float64)
    valid = np.isfinite(center_x)
    if not valid.any() or row < rows[valid][0] or row > rows[valid][-1]:
        return float("nan")
    truth = float(np.interp(row, rows[valid], center_x[valid]))
    return abs(estimate.cx + x0 - truth)


def _with_mode(pre: Any, threshold_mode: Optional[str]) -> Any:
    """``pre`` with its marking extraction switched to ``threshold_mode`` (None: unchanged)."""
    from lane_following.preprocess import Preprocessor

    return pre if threshold_mode is None else Preprocessor(pre.config.replace(threshold_mode=threshold_mode))


def bench_detector(name: str, config: Optional[str], frames: List[Any], n_timed: int,
                   threshold_mode: Optional[str] = None) -> Dict[str, Any]:
    """Latency and accuracy of one detector (see the ``bench`` description)."""
    pre, det = setup_pipeline(name, config)
    pre = _with_mode(pre, threshold_mode)
    results = [pre.process(f.image) for f in frames]  # with this detector's preset's preprocessing
    inputs = [detector_input(det, f.image, r) for f, r in zip(frames, results)]
    if frames:
        prepare_detector(det, frames[0].image, results[0])  # the frames share one size and ROI
    for x in inputs[: min(len(inputs), 10)]:  # warm-up: caches, first-call costs (sklearn imports, warp matrix)
        det.detect(x)
    det.reset()
    only = []  # type: List[float]
    cpu = []  # type: List[float]
    for i in range(n_timed):
        c0 = time.process_time()
        only.append(det.detect(inputs[i % len(inputs)]).estimate.processing_ms)
        # CPU time of the whole process (all threads): what the detector costs, without the time it
        # spent waiting for a core on a shared machine.
        cpu.append((time.process_time() - c0) * 1000.0)
    det.reset()
    with_pre = []  # type: List[float]
    for i in range(n_timed):
        image = frames[i % len(frames)].image
        t0 = time.perf_counter()
        r = pre.process(image)
        det.detect(detector_input(det, image, r))
        with_pre.append((time.perf_counter() - t0) * 1000.0)
    errors = []  # type: List[float]
    by_kind = {}  # type: Dict[str, List[float]]
    with_centre = two_lines = 0
    for f, x, r in zip(frames, inputs, results):
        det.reset()  # each scene alone: no state carried from an unrelated scene
        prepare_detector(det, f.image, r)
        est = det.detect(x).estimate
        with_centre += int(est.has_center)
        two_lines += int(est.status == LaneStatus.TWO_LINES)
        err = centre_error_px(est, r.roi, f.center_x) if f.center_x is not None else float("nan")
        errors.append(err)
        by_kind.setdefault(getattr(f, "kind", "?"), []).append(err)
    errs = np.asarray(errors)
    found = errs[np.isfinite(errs)]
    p50, p99 = _percentiles(only)
    cp50, cp99 = _percentiles(cpu)
    wp50, wp99 = _percentiles(with_pre)
    return {"algorithm": name, "frames_timed": n_timed, "detect_p50_ms": p50, "detect_p99_ms": p99,
            "detect_cpu_p50_ms": cp50, "detect_cpu_p99_ms": cp99,
            "with_preprocess_p50_ms": wp50, "with_preprocess_p99_ms": wp99, "scenes": len(errors),
            "found_frac": float(len(found)) / max(len(errors), 1),
            "centre_frac": float(with_centre) / max(len(errors), 1),
            "two_lines_frac": float(two_lines) / max(len(errors), 1),
            "error_mean_px": float(found.mean()) if len(found) else float("nan"),
            "error_p95_px": float(np.percentile(found, 95)) if len(found) else float("nan"),
            "error_by_kind_mean_px": {k: (float(np.nanmean(v)) if np.isfinite(v).any() else None)
                                      for k, v in ((k, np.asarray(v)) for k, v in by_kind.items())}}


def bench_lighting(name: str, config: Optional[str], families: Dict[str, List[Any]],
                   threshold_mode: Optional[str] = None) -> Dict[str, Any]:
    """Found share and lane-centre error (% of the width) of one detector per lighting family.

    Args:
        families: family name -> rendered ``SynthFrame`` list.
        threshold_mode: the Preprocessor's marking extraction (None: the preset's).
    """
    pre, det = setup_pipeline(name, config)
    pre = _with_mode(pre, threshold_mode)
    out = {}  # type: Dict[str, Dict[str, Any]]
    for family, frames in families.items():
        errors = []  # type: List[float]
        for f in frames:
            det.reset()  # each scene alone
            r = pre.process(f.image)
            prepare_detector(det, f.image, r)
            err = centre_error_px(det.detect(detector_input(det, f.image, r)).estimate, r.roi, f.center_x)
            errors.append(100.0 * err / f.image.shape[1])
        errs = np.asarray(errors)
        found = errs[np.isfinite(errs)]
        out[family] = {"scenes": len(errs), "found_frac": float(len(found)) / max(len(errs), 1),
                       "error_mean_pct": float(found.mean()) if len(found) else float("nan"),
                       "error_p95_pct": float(np.percentile(found, 95)) if len(found) else float("nan")}
    return {"algorithm": name, "threshold_mode": threshold_mode or pre.config.threshold_mode, "families": out}


def _print_lighting(rows: List[Dict[str, Any]]) -> None:
    if not rows:
        return
    families = list(rows[0]["families"])
    n = rows[0]["families"][families[0]]["scenes"] if families else 0
    print("\nlighting families (%d scenes each): found %% / centre error mean / p95 (%% of the image width)" % n)
    print("%-16s %-9s " % ("family", "mode") + " ".join("%20s" % r["algorithm"] for r in rows
                                                        if r["threshold_mode"] == rows[0]["threshold_mode"]))
    for mode in sorted({r["threshold_mode"] for r in rows}, key=lambda m: m != "fixed"):
        for family in families:
            cells = []
            for r in rows:
                if r["threshold_mode"] != mode:
                    continue
                c = r["families"][family]
                cells.append("%20s" % ("%3.0f%% %6.2f %6.2f" % (100.0 * c["found_frac"], c["error_mean_pct"],
                                                                 c["error_p95_pct"])).replace("nan", "  -"))
            print("%-16s %-9s " % (family, mode) + " ".join(cells))


class _KindFrame:
    """A SynthFrame plus the name of its scene kind (for the per-kind breakdown)."""

    def __init__(self, frame: Any, kind: str) -> None:
        self.image = frame.image
        self.center_x = frame.center_x
        self.kind = kind


def run_bench(args: argparse.Namespace) -> int:
    from lane_following.synth import make_scene_set, render_road

    if args.frames < 1 or args.scenes < 1:
        raise ValueError("--frames and --scenes must be >= 1")
    names = list(args.algorithms) if args.algorithms else list(CLASSICAL)
    unknown = [n for n in names if n not in DETECTORS]
    if unknown:
        raise KeyError("unknown detectors %s; known: %s" % (unknown, ", ".join(sorted(DETECTORS))))
    kinds = _scene_kinds()
    scenes = make_scene_set(args.scenes, seed=args.seed)
    frames = [_KindFrame(render_road(s), kinds[i % len(kinds)] if kinds else "?") for i, s in enumerate(scenes)]
    main_mode = args.threshold_mode if args.threshold_mode != "both" else None
    real = load_bench_images(args.images, args.size) if args.images else []  # checked before anything runs
    rows = [bench_detector(n, args.config, frames, args.frames, main_mode) for n in names]
    real_rows = [bench_detector(n, args.config, real, args.frames, main_mode) for n in names] if real else []
    lighting = _run_lighting(args, names)
    if args.json:
        out = {"size": [640, 480], "scenes": len(frames), "seed": args.seed,
               "load_average": os.getloadavg()[0], "threshold_mode": args.threshold_mode,
               "config": args.config or "cfg defaults", "results": rows, "lighting": lighting}
        if real:
            out["images"] = {"inputs": list(args.images), "frames": len(real),
                             "size": list(args.size) if args.size else None, "results": real_rows}
        print(json.dumps(out, indent=1))
        return 0
    print("Lane detectors on synthetic 640x480 frames (%d scenes, seed %d, %s); latency over %d frames"
          % (len(frames), args.seed, args.config or "cfg defaults", args.frames))
    print("load average %.2f (%d CPUs): wall-clock times include waiting for a core; cpu = process CPU time"
          % (os.getloadavg()[0], os.cpu_count() or 0))
    _print_latency(rows, truth=True)
    kinds_seen = sorted({k for r in rows for k in r["error_by_kind_mean_px"]})
    print("\nmean error by scene kind (px; - = never found)")
    print("%-16s " % "kind" + " ".join("%15s" % r["algorithm"] for r in rows))
    for k in kinds_seen:
        cells = []
        for r in rows:
            v = r["error_by_kind_mean_px"].get(k)
            cells.append("%15s" % ("-" if v is None else "%.2f" % v))
        print("%-16s " % k + " ".join(cells))
    _print_lighting(lighting)
    if real:
        sizes = sorted({"%dx%d" % (f.image.shape[1], f.image.shape[0]) for f in real})
        print("\nLane detectors on %d real frames (%s; %s, %s); latency over %d frames; no ground truth"
              % (len(real), " ".join(args.images), ", ".join(sizes), args.config or "cfg defaults", args.frames))
        print("load average %.2f (%d CPUs)" % (os.getloadavg()[0], os.cpu_count() or 0))
        _print_latency(real_rows, truth=False)
    return 0


def _print_latency(rows: List[Dict[str, Any]], truth: bool) -> None:
    """The latency table; with ``truth`` the error columns, else the share of frames with a centre / two lines."""
    tail = ("found", "err mean", "err p95") if truth else ("centre", "2 lines", "")
    units = ("%", "px", "px") if truth else ("%", "%", "")
    head = ("algorithm", "det p50", "det p99", "cpu p50", "cpu p99", "+pre p50", "+pre p99") + tail
    print("%-16s %9s %9s %9s %9s %9s %9s %6s %9s %9s" % head)
    print("%-16s %9s %9s %9s %9s %9s %9s %6s %9s %9s" % (("", "ms", "ms", "ms", "ms", "ms", "ms") + units))
    for r in rows:
        lat = "%-16s %9.3f %9.3f %9.3f %9.3f %9.3f %9.3f" % (
            r["algorithm"], r["detect_p50_ms"], r["detect_p99_ms"], r["detect_cpu_p50_ms"], r["detect_cpu_p99_ms"],
            r["with_preprocess_p50_ms"], r["with_preprocess_p99_ms"])
        if truth:
            print(lat + " %6.1f %9.2f %9.2f" % (100.0 * r["found_frac"], r["error_mean_px"], r["error_p95_px"]))
        else:
            print(lat + " %6.1f %9.1f" % (100.0 * r["centre_frac"], 100.0 * r["two_lines_frac"]))


class _ImageFrame:
    """A real frame for the bench: no ground truth (``center_x`` None); ``kind`` is its file name."""

    def __init__(self, image: np.ndarray, path: str) -> None:
        self.image = image
        self.center_x = None
        self.kind = os.path.basename(path)


def load_bench_images(specs: Sequence[str], size: Optional[Tuple[int, int]] = None) -> List[Any]:
    """Read the frames named by ``specs`` (folders, image files or glob patterns), resized to ``size`` (W, H).

    Raises:
        FrameSourceError: a spec that names nothing, a folder or pattern without images, an unreadable image.
    """
    import glob

    from lane_following.frames import IMAGE_EXTENSIONS, FrameSourceError, list_images, read_image

    paths = []  # type: List[str]
    for spec in specs:
        if os.path.isdir(spec):
            found = list_images(spec)
        elif any(c in spec for c in "*?["):
            found = sorted(p for p in glob.glob(spec) if p.lower().endswith(IMAGE_EXTENSIONS) and os.path.isfile(p))
        elif os.path.isfile(spec):
            found = [spec]
        else:
            raise FrameSourceError("%s: no such file or folder" % spec)
        if not found:
            raise FrameSourceError("%s: names no images (%s)" % (spec, "/".join(IMAGE_EXTENSIONS)))
        paths.extend(found)
    frames = []
    for path in paths:
        image = read_image(path)
        if size is not None and (image.shape[1], image.shape[0]) != tuple(size):
            image = cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA)
        frames.append(_ImageFrame(image, path))
    return frames


def _run_lighting(args: argparse.Namespace, names: List[str]) -> List[Dict[str, Any]]:
    """The lighting-family rows: one per (mode, detector), fixed first."""
    from lane_following.synth import LIGHTING_FAMILIES, lighting_scenes, render_road

    families = list(LIGHTING_FAMILIES) if args.families is None else list(args.families)
    unknown = [f for f in families if f not in LIGHTING_FAMILIES]
    if unknown:
        raise ValueError("unknown lighting families %s; known: %s" % (unknown, ", ".join(LIGHTING_FAMILIES)))
    if not families:
        return []
    frames = {f: [render_road(s) for s in lighting_scenes(f, args.family_scenes, seed=args.seed)] for f in families}
    modes = ["fixed", "adaptive"] if args.threshold_mode == "both" else [args.threshold_mode]
    return [bench_lighting(n, args.config, frames, m) for m in modes for n in names]


def _scene_kinds() -> Tuple[str, ...]:
    """The kinds make_scene_set cycles through, in order (for labelling; empty if not exposed)."""
    from lane_following import synth

    return tuple(getattr(synth, "_KINDS", ()))
