"""``lanefollow evaluate-images``: the lane detectors against labelled images in the TuSimple or CULane format.

Per algorithm: frames, detection rate (a centre reported, by status), lane-centre error at the detector's
look-ahead row as a fraction of the image width (mean, p95, over the frames that have a centre and a labelled
centre at that row; frames without a centre and frames whose labels give no centre at that row are counted
apart), and the TuSimple-style accuracy of the ego lane's two lines (see
:mod:`lane_following.evaluation.labels`).  The frames run through the ``detect`` command's pipeline
(:func:`lane_following.cli.cmd_detect.detect_frame`); each frame is a fresh scene (the detector is reset), as
the frames of TuSimple's and CULane's sets are independent stills.
"""
from __future__ import annotations

import argparse
import json
import math
from typing import Any, Dict, List, Optional, Sequence

import cv2
import numpy as np

from lane_following.cli.argtypes import nonneg_int
from lane_following.cli.cmd_detect import detect_frame, estimate_record, setup_pipeline
from lane_following.detectors import DETECTORS
from lane_following.evaluation.labels import (FORMATS, LabeledImage, LabelError, centre_error_frac, ego_lane,
                                              ego_line_accuracy, read_labels, to_image_coords)
from lane_following.lane import LaneEstimate, LaneStatus


def register(subparsers: Any) -> None:
    e = subparsers.add_parser(
        "evaluate-images", help="lane detectors against TuSimple / CULane labelled images",
        description="Run the Preprocessor and each --algorithm on every labelled image and compare with the "
                    "ego lane of the labels (the labelled lines nearest the image centre on each side at the "
                    "bottom row). Reports per algorithm: frames; centre found (ONE_LINE, TWO_LINES or HELD) with "
                    "the status counts; lane-centre error |cx - labelled centre| at the detector's look-ahead "
                    "row as a fraction of the image width (mean, p95) over the frames with a centre and a "
                    "labelled centre at that row, the frames without either counted apart; and the "
                    "TuSimple-style accuracy of the ego lines (share of their label points inside the "
                    "detector's rows that a reported line passes within 20 px * W/1280 / cos(angle) of; a frame "
                    "without reported lines scores 0; '-' when the detector never reports lines).")
    e.add_argument("--labels", required=True, metavar="FILE",
                   help="TuSimple label file (JSON lines; images relative to it), or a CULane list file / folder "
                        "(annotations <image>.lines.txt beside the images)")
    e.add_argument("--format", choices=FORMATS, help="label format (default: tusimple for .json/.jsonl, else culane)")
    e.add_argument("--algorithm", required=True, action="append", choices=sorted(DETECTORS),
                   help="detector to evaluate (repeat for several)")
    e.add_argument("--config", help="preset YAML or setting name (course, highway = "
                                    "config/presets/SETTING/ALGORITHM.yaml); default: the cfg defaults")
    e.add_argument("--max-frames", type=nonneg_int, default=0, help="first N labelled images only (0 = all)")
    e.add_argument("--json", action="store_true", help="print JSON (with per-frame records) instead of a table")
    e.set_defaults(func=run_evaluate)


def score_frame(estimate: LaneEstimate, roi: Sequence[int], warp_matrix: Optional[np.ndarray],
                label: LabeledImage, width: int, height: int) -> Dict[str, Any]:
    """One frame's record: the estimate, its centre in image px, the centre error and the ego-line accuracy.

    ``estimate`` is in the detector's input pixels; ``roi`` and ``warp_matrix`` (``PreprocessResult``'s) map
    it to the image, where the labels are.
    """
    ego = ego_lane(label.lanes, width, height)
    rec = {"label": label.where, "image": label.image_path, "size": [int(width), int(height)]}  # type: Dict[str, Any]
    rec.update(estimate_record(estimate))
    cx = cy = float("nan")
    if estimate.has_center:
        cx, cy = (float(v) for v in to_image_coords([[estimate.cx, estimate.cy]], roi, warp_matrix)[0])
    err = centre_error_frac(cx, cy, ego, width)
    segments = []
    for seg in estimate.lines:
        p = to_image_coords([[seg[0], seg[1]], [seg[2], seg[3]]], roi, warp_matrix)
        segments.append((p[0, 0], p[0, 1], p[1, 0], p[1, 1]))
    acc = ego_line_accuracy(segments, ego, width, (float(roi[1]), float(roi[3])))
    rec.update({"image_cx": _num(cx), "image_cy": _num(cy), "has_center": bool(estimate.has_center),
                "ego_lines": len(ego.lines), "centre_error_frac": _num(err, 6),
                "lines_reported": len(segments), "line_accuracy": _num(acc, 4)})
    return rec


def _num(x: float, nd: int = 3) -> Optional[float]:
    return round(float(x), nd) if math.isfinite(x) else None


def summarise(algorithm: str, records: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Per-algorithm totals of :func:`score_frame` records (see the command's description)."""
    n = len(records)
    found = [r for r in records if r["has_center"]]
    errs = np.array([r["centre_error_frac"] for r in found if r["centre_error_frac"] is not None], np.float64)
    accs = [r["line_accuracy"] for r in records if r["line_accuracy"] is not None]
    reports_lines = any(r["lines_reported"] for r in records)
    return {
        "algorithm": algorithm, "frames": n,
        "status": {s.name: sum(1 for r in records if r["status"] == s.name) for s in LaneStatus},
        "centre_found": len(found), "centre_found_frac": len(found) / float(n) if n else float("nan"),
        "no_centre": n - len(found),
        "centre_without_label": len(found) - len(errs),  # a centre, but the labels give none at its row
        "centre_error_frames": int(len(errs)),
        "centre_error_mean_frac": float(errs.mean()) if len(errs) else float("nan"),
        "centre_error_p95_frac": float(np.percentile(errs, 95)) if len(errs) else float("nan"),
        "line_accuracy": float(np.mean(accs)) if accs and reports_lines else float("nan"),
        "line_accuracy_frames": len(accs) if reports_lines else 0,
    }


def evaluate(algorithm: str, config: Optional[str], labels: Sequence[LabeledImage]) -> List[Dict[str, Any]]:
    """Per-frame records of one detector over the labelled images (see :func:`score_frame`)."""
    pre, detector = setup_pipeline(algorithm, config)
    records = []
    for label in labels:
        image = cv2.imread(label.image_path, cv2.IMREAD_COLOR)
        if image is None:
            raise LabelError("%s: cannot read image %s" % (label.where, label.image_path))
        detector.reset()
        result, out, _ = detect_frame(pre, detector, image)
        # A grey-input detector (DeepLSD) sees the ROI unwarped (cmd_detect.detector_input).
        warp = None if detector.INPUT == "gray" else result.warp_matrix
        records.append(score_frame(out.estimate, result.roi, warp, label, image.shape[1], image.shape[0]))
    return records


def _pct(x: float) -> str:
    return "%.2f" % (100.0 * x) if math.isfinite(x) else "-"


def run_evaluate(args: argparse.Namespace) -> int:
    labels = read_labels(args.labels, args.format)  # the whole set is checked before anything runs
    if args.max_frames:
        labels = labels[: args.max_frames]
    algorithms = list(dict.fromkeys(args.algorithm))
    per_algorithm = [(a, evaluate(a, args.config, labels)) for a in algorithms]
    summaries = [summarise(a, recs) for a, recs in per_algorithm]
    if args.json:
        def clean(d: Dict[str, Any]) -> Dict[str, Any]:
            return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}

        print(json.dumps({"labels": args.labels, "format": args.format or "auto", "frames": len(labels),
                          "config": args.config or "cfg defaults",
                          "results": [dict(clean(s), per_frame=recs)
                                      for s, (_, recs) in zip(summaries, per_algorithm)]}, indent=1))
        return 0
    print("Lane detectors on %d labelled images of %s (%s)" % (len(labels), args.labels,
                                                              args.config or "cfg defaults"))
    head = ("algorithm", "frames", "centre", "TWO", "ONE", "HELD", "none", "no label", "err mean", "err p95",
            "line acc")
    print("%-16s %6s %7s %5s %5s %5s %5s %8s %9s %9s %9s" % head)
    print("%-16s %6s %7s %5s %5s %5s %5s %8s %9s %9s %9s" % ("", "", "%", "", "", "", "", "", "% of W", "% of W",
                                                             "%"))
    for s in summaries:
        st = s["status"]
        print("%-16s %6d %7s %5d %5d %5d %5d %8d %9s %9s %9s"
              % (s["algorithm"], s["frames"], _pct(s["centre_found_frac"]), st["TWO_LINES"], st["ONE_LINE"],
                 st["HELD"], s["no_centre"], s["centre_without_label"], _pct(s["centre_error_mean_frac"]),
                 _pct(s["centre_error_p95_frac"]), _pct(s["line_accuracy"])))
    print("centre = a centre reported; none = no centre (not in the error); no label = a centre, but the labels "
          "give no ego-lane centre at its row (not in the error)")
    return 0
