"""``lanefollow train-deeplsd`` and ``lanefollow bench-deeplsd`` (paper section VI-5)."""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Dict, List

import numpy as np

from lane_following.cli.argtypes import cfg_float, finite_float, int_range, nonneg_int, positive_int, seed_int


# Same path as lane_following.detectors.deeplsd.BUNDLED_WEIGHTS, without importing torch to build the parser.
BUNDLED_WEIGHTS = Path(__file__).resolve().parents[3] / "models" / "deeplsd_lane_small.pt"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train-deeplsd", help="train the small DeepLSD lane model on rendered frames",
        description="Train a DeepLSD network (VGG-UNet + distance/angle heads) from scratch on procedurally "
                    "rendered road frames with exact ground-truth line fields, and write the weights "
                    "({'model': state_dict, 'arch', 'meta'}). CPU only; deterministic for a seed and thread count.")
    p.add_argument("--out", default=str(BUNDLED_WEIGHTS), help="weights file to write (default: %(default)s)")
    p.add_argument("--steps", type=positive_int, default=3000, help="optimiser steps (default: %(default)s)")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the data and the initial weights (default: 0)")
    p.add_argument("--batch", type=positive_int, default=8, help="frames per step (default: %(default)s)")
    p.add_argument("--lr", type=finite_float(0.0, 1.0, lo_open=True), default=3e-3,
                   help="peak Adam learning rate (default: %(default)s)")
    p.add_argument("--threads", type=positive_int, default=1,
                   help="torch CPU threads (default 1: the cores may be shared)")
    p.add_argument("--width", type=int_range(16, 4096), default=160,
                   help="training frame width (px, default: %(default)s)")
    p.add_argument("--height", type=int_range(16, 4096), default=120,
                   help="training frame height (px, default: %(default)s)")
    p.add_argument("--crop-width", type=nonneg_int, default=128,
                   help="random crop of each batch (px, 0 = whole frame; default: %(default)s)")
    p.add_argument("--crop-height", type=nonneg_int, default=96, help="random crop height (px, default: %(default)s)")
    p.add_argument("--sizes", type=positive_int, nargs=4, default=[4, 8, 16, 32], metavar="C",
                   help="encoder channel widths of block1..block4 (default: %(default)s, the bundled model's)")
    p.add_argument("--head-channels", type=positive_int, default=4,
                   help="hidden width of the two heads (default: %(default)s, the bundled model's)")
    p.add_argument("--every", type=positive_int, default=100,
                   help="print the losses every N steps (default: %(default)s)")
    p.set_defaults(func=run_train)

    b = subparsers.add_parser(
        "bench-deeplsd", help="time the DeepLSD detector and score its segments on rendered frames",
        description="Run the deeplsd detector on 640x480 frames from lane_following.synth (a renderer the "
                    "bundled model was not trained on) and print per-frame time (p50/p99, ms), segment "
                    "precision/recall against the true line centres, and the lane-centre error.")
    b.add_argument("--frames", type=positive_int, default=40, help="frames per input variant (default: %(default)s)")
    b.add_argument("--seed", type=seed_int, default=0, help="scene-set seed (default: 0)")
    b.add_argument("--weights", default="", help="weights file (default: the bundled model)")
    b.add_argument("--input-scale", type=cfg_float("lane_following.detectors.deeplsd:DeepLsdConfig", "input_scale"),
                   default=None, help="override the cfg's input_scale")
    b.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default: 1)")
    b.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a cfg/DeepLsd.cfg parameter, e.g. --set flip_average=false (repeatable)")
    b.add_argument("--crop-top", type=cfg_float("lane_following.preprocess:PreprocessConfig", "crop_top_frac",
                                                hi_open=True), default=0.45,
                   help="ROI top (fraction of height) of the second variant, as the preprocessor crops "
                        "(default: %(default)s)")
    b.set_defaults(func=run_bench)


def run_train(args: argparse.Namespace) -> int:
    import torch

    from lane_following.detectors.deeplsd_net import save_checkpoint
    from lane_following.detectors.deeplsd_train import TrainConfig, train

    cfg = TrainConfig(steps=args.steps, batch=args.batch, width=args.width, height=args.height,
                      crop_width=args.crop_width, crop_height=args.crop_height, lr=args.lr, seed=args.seed,
                      threads=args.threads, sizes=tuple(args.sizes), head_channels=args.head_channels)
    out = Path(args.out)
    if not out.parent.is_dir():
        raise OSError("output folder %s does not exist" % out.parent)
    print("train-deeplsd: %s (torch %s, %d thread(s))" % (cfg, torch.__version__, cfg.threads), flush=True)

    def progress(step: int, losses: Dict[str, float]) -> None:
        print("step %5d/%d  loss %.4f  df_near %.4f  df_far %.4f  angle %.4f  %.0f s"
              % (step, cfg.steps, losses["loss"], losses["df_near"], losses["df_far"], losses["angle"],
                 losses["seconds"]), flush=True)

    net, meta = train(cfg, progress, max(1, args.every))
    keys = ("steps", "seed", "batch", "lr", "threads", "width", "height", "crop_width", "crop_height", "sizes",
            "head_channels")
    meta["command"] = "lanefollow train-deeplsd " + " ".join(
        "--%s %s" % (k.replace("_", "-"), " ".join(map(str, v)) if isinstance(v, (list, tuple)) else v)
        for k, v in ((k, getattr(args, k)) for k in keys))
    save_checkpoint(str(out), net, meta)
    print("wrote %s (%.0f kB) in %.0f s" % (out, out.stat().st_size / 1024.0, meta["train_seconds"]))
    return 0


def _percentile(values: List[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _tolerance_rows(scene, row0: int, rows: int) -> np.ndarray:
    """Per-row match tolerance (px): half the painted line's image width plus 2 px."""
    from lane_following import synth

    forward = synth.row_ground_distance(scene)[row0:row0 + rows]
    pitch = math.radians(scene.camera_pitch_deg)
    depth = forward * math.cos(pitch) + scene.camera_height_m * math.sin(pitch)
    paint_px = scene.line_width_m * scene.focal_px / np.where(np.isfinite(depth) & (depth > 0), depth, np.inf)
    return 0.5 * paint_px + 2.0


def _overrides(items: List[str]) -> Dict[str, object]:
    """``["name=value", ...]`` -> typed values of ``DeepLsdConfig`` fields (ValueError on unknown names)."""
    import dataclasses

    from lane_following.detectors.deeplsd import DeepLsdConfig

    types = {f.name: str(f.type) for f in dataclasses.fields(DeepLsdConfig)}
    out = {}  # type: Dict[str, object]
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in types:
            raise ValueError("--set %r: expected NAME=VALUE with NAME one of %s" % (item, ", ".join(sorted(types))))
        kind = types[name]
        if kind == "bool":
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError("--set %s: expected true or false, got %r" % (name, text))
            out[name] = text.lower() in ("true", "1")
        elif kind == "int":
            out[name] = int(text)
        elif kind == "float":
            out[name] = float(text)
        else:
            out[name] = text
    return out


def run_bench(args: argparse.Namespace) -> int:
    import torch

    from lane_following import synth
    from lane_following.detectors.base import LaneStatus, as_gray
    from lane_following.detectors.deeplsd import DeepLsdConfig, DeepLsdDetector
    from lane_following.detectors.deeplsd_train import segment_precision_recall, synth_line_polylines

    if args.frames < 1:
        raise ValueError("--frames must be >= 1")
    if args.threads < 1:
        raise ValueError("--threads must be >= 1")
    if not 0.0 <= args.crop_top < 1.0:
        raise ValueError("--crop-top must be in [0, 1)")
    torch.set_num_threads(args.threads)
    changes = _overrides(args.set)
    changes["weights"] = args.weights
    if args.input_scale is not None:
        changes["input_scale"] = args.input_scale
    det = DeepLsdDetector(DeepLsdConfig().replace(**changes))
    scenes = synth.make_scene_set(args.frames, seed=args.seed)
    frames = [synth.render_road(s) for s in scenes]
    h, w = frames[0].image.shape[:2]
    variants = [("%dx%d full frame" % (w, h), 0)]
    r0 = int(round(args.crop_top * h))
    if r0 > 0:
        variants.append(("%dx%d ROI rows %d-%d" % (w, h - r0, r0, h), r0))
    det.warmup((h, w))
    print("bench-deeplsd: %d synth frames (make_scene_set seed %d), weights=%s, input_scale=%.3g, "
          "flip_average=%s, torch threads=%d%s" % (
              len(frames), args.seed, args.weights or "bundled", det.config.input_scale, det.config.flip_average,
              torch.get_num_threads(), (", overrides: " + " ".join(args.set)) if args.set else ""))
    print("%-28s %7s %7s %8s %8s %9s %7s %7s %10s %6s %6s %6s" % (
        "input", "p50_ms", "p99_ms", "net_p50", "lane_p50", "cpu_p50", "prec", "recall", "ctr_err_px",
        "two", "one", "none"))
    for label, row0 in variants:
        wall, cpu, net_ms, lane_ms, precs, recs, errs = [], [], [], [], [], [], []
        counts = {s: 0 for s in LaneStatus}
        for fr in frames:
            gray = np.ascontiguousarray(as_gray(fr.image)[row0:])
            c0, t0 = time.process_time(), time.perf_counter()
            fields = det.predict_fields(gray)
            t1 = time.perf_counter()
            est, _ = det.lane_from_fields(fields, gray)
            t2, c2 = time.perf_counter(), time.process_time()
            wall.append((t2 - t0) * 1e3)
            cpu.append((c2 - c0) * 1e3)
            net_ms.append((t1 - t0) * 1e3)
            lane_ms.append((t2 - t1) * 1e3)
            counts[est.status] += 1
            gt = (synth_line_polylines(fr.left_x, fr.left_painted, row0)
                  + synth_line_polylines(fr.right_x, fr.right_painted, row0))
            tol = _tolerance_rows(fr.scene, row0, gray.shape[0])
            p, r, _, _ = segment_precision_recall(det.segments(fields), gt, tol)
            if math.isfinite(p):
                precs.append(p)
            if math.isfinite(r):
                recs.append(r)
            if est.has_center:
                row = int(round(est.cy)) + row0
                truth = fr.center_x[min(max(row, 0), h - 1)]
                if math.isfinite(truth):
                    errs.append(abs(est.cx - truth))
        print("%-28s %7.1f %7.1f %8.1f %8.1f %9.1f %7.3f %7.3f %10.1f %6d %6d %6d" % (
            label, _percentile(wall, 50), _percentile(wall, 99), _percentile(net_ms, 50), _percentile(lane_ms, 50),
            _percentile(cpu, 50), float(np.mean(precs)) if precs else float("nan"),
            float(np.mean(recs)) if recs else float("nan"), _percentile(errs, 50),
            counts[LaneStatus.TWO_LINES], counts[LaneStatus.ONE_LINE], counts[LaneStatus.NO_LINES]))
    print("prec/recall: length-weighted, tolerance = half the paint width + 2 px; ctr_err_px: median |cx - true "
          "centre| at the reported row over frames with a centre.")
    return 0

