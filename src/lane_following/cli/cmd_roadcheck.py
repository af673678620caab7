"""``lanefollow road-check``: the lane detectors on unlabelled real footage, with the checks that need no labels.

Per input (a video, or a folder / list of stills) and algorithm: frames; the status shares (TWO_LINES,
ONE_LINE, HELD, NO_LINES); for videos, the frame-to-frame consistency of the lane centre
(:mod:`lane_following.evaluation.consistency`: a frame whose centre lies more than ``--tolerance`` of the
width from the median of its neighbours is an outlier).  With ``--grid PNG``, a mosaic of debug images
(the Preprocessor's overlay above the detector's debug image, with the status) of sampled frames, to look
at.  A video runs through one detector as a node would run it (state kept from frame to frame); each still
is a fresh scene (the detector is reset).
"""
from __future__ import annotations

import argparse
import json
import os
from typing import Any, Dict, List, Optional, Tuple

import cv2
import numpy as np

from lane_following.cli.argtypes import positive_float, positive_int
from lane_following.cli.cmd_detect import detect_frame, setup_pipeline
from lane_following.cli.inputs import add_allow_truncated, report_truncated
from lane_following.detectors import DETECTORS
from lane_following.evaluation.consistency import DEFAULT_HALF_WINDOW, DEFAULT_TOLERANCE, clip_consistency
from lane_following.evaluation.labels import to_image_coords
from lane_following.frames import VIDEO_EXTENSIONS, iter_frames
from lane_following.lane import LaneStatus

TILE_WIDTH_PX = 320  # width of one grid tile


def register(subparsers: Any) -> None:
    r = subparsers.add_parser(
        "road-check", help="detectors on unlabelled real footage: status shares, centre consistency, debug grid",
        description="Run the Preprocessor and each --algorithm over videos and stills without labels. Per input "
                    "(each video; all stills together) and algorithm: frames, share of TWO_LINES / ONE_LINE / "
                    "HELD / NO_LINES, and for videos the frames whose lane centre lies more than --tolerance of "
                    "the width from the median of the +-%d frames around it (outliers: a jump no vehicle makes "
                    "within its lane). --grid writes a mosaic of debug images of sampled frames." %
                    DEFAULT_HALF_WINDOW)
    r.add_argument("inputs", nargs="+", metavar="INPUT", help="video file, image file or folder of images")
    r.add_argument("--algorithm", required=True, action="append", choices=sorted(DETECTORS),
                   help="detector (repeat for several)")
    r.add_argument("--config", help="preset YAML or setting name (course, highway); default: the cfg defaults")
    r.add_argument("--tolerance", type=positive_float, default=DEFAULT_TOLERANCE,
                   help="outlier distance from the neighbours' median centre (fraction of the width, default %g)"
                        % DEFAULT_TOLERANCE)
    r.add_argument("--grid", metavar="PNG", help="write a mosaic of debug images to this PNG")
    r.add_argument("--grid-every", type=positive_int, default=40,
                   help="video frames between two grid tiles (default 40; every still is a tile)")
    r.add_argument("--grid-columns", type=positive_int, default=4, help="tiles per grid row (default 4)")
    r.add_argument("--json", action="store_true", help="print JSON instead of a table")
    add_allow_truncated(r)
    r.set_defaults(func=run_road_check)


def _is_video(path: str) -> bool:
    return os.path.splitext(path)[1].lower() in VIDEO_EXTENSIONS


def _tile(image: np.ndarray, pre_debug: np.ndarray, det_debug: Optional[np.ndarray], caption: str,
          centre: Optional[Tuple[float, float]] = None) -> np.ndarray:
    """One grid tile: the Preprocessor's overlay (with the reported lane centre as a cyan ring and a line down to
    the bottom row) above the detector's debug image, scaled to the tile width."""
    pre_debug = pre_debug.copy()
    if centre is not None:
        x, y = int(round(centre[0])), int(round(centre[1]))
        r = max(4, image.shape[1] // 80)
        cv2.circle(pre_debug, (x, y), r, (255, 255, 0), max(2, r // 3))
        cv2.line(pre_debug, (x, y + r), (x, image.shape[0] - 1), (255, 255, 0), max(1, r // 4))
    parts = [pre_debug]
    if det_debug is not None:
        w = image.shape[1]
        parts.append(cv2.resize(det_debug, (w, max(1, int(round(det_debug.shape[0] * w / det_debug.shape[1]))))))
    tile = np.vstack(parts)
    scale = TILE_WIDTH_PX / float(tile.shape[1])
    tile = cv2.resize(tile, (TILE_WIDTH_PX, max(1, int(round(tile.shape[0] * scale)))), interpolation=cv2.INTER_AREA)
    cv2.rectangle(tile, (0, 0), (TILE_WIDTH_PX - 1, 15), (0, 0, 0), -1)
    cv2.putText(tile, caption[:52], (3, 11), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def mosaic(tiles: List[np.ndarray], columns: int) -> np.ndarray:
    """Tiles (equal widths) in rows of ``columns``, each row as tall as its tallest tile; black padding."""
    rows = []
    for i in range(0, len(tiles), columns):
        row = tiles[i:i + columns]
        h = max(t.shape[0] for t in row)
        padded = [np.vstack([t, np.zeros((h - t.shape[0], t.shape[1], 3), np.uint8)]) for t in row]
        padded += [np.zeros((h, TILE_WIDTH_PX, 3), np.uint8)] * (columns - len(row))
        rows.append(np.hstack(padded))
    return np.vstack(rows) if rows else np.zeros((16, TILE_WIDTH_PX, 3), np.uint8)


def check_algorithm(name: str, config: Optional[str], inputs: List[str], args: argparse.Namespace,
                    tiles: List[np.ndarray], truncated: List[Any]) -> List[Dict[str, Any]]:
    """One algorithm over every input: one record per video, one for all stills together."""
    pre, det = setup_pipeline(name, config)
    groups = []  # type: List[Tuple[str, List[str]]]
    stills = [p for p in inputs if not _is_video(p)]
    groups += [(p, [p]) for p in inputs if _is_video(p)]
    if stills:
        groups.append(("stills: " + ", ".join(os.path.basename(p.rstrip("/")) for p in stills), stills))
    out = []
    for label, paths in groups:
        video = len(paths) == 1 and _is_video(paths[0])
        counts = {s.name: 0 for s in LaneStatus}
        centres = []  # type: List[float]
        det.reset()
        n = 0
        for frame in iter_frames(paths, allow_truncated=args.allow_truncated, on_truncated=truncated.append):
            if not video:
                det.reset()
            want_tile = args.grid is not None and (not video or n % args.grid_every == 0)
            result, output, _ = detect_frame(pre, det, frame.image, debug=want_tile)
            est = output.estimate
            counts[est.status.name] += 1
            cx = cy = float("nan")
            if est.has_center:
                cx, cy = (float(v) for v in to_image_coords([[est.cx, est.cy]], result.roi, result.warp_matrix)[0])
            centres.append(cx / frame.image.shape[1])
            if want_tile:
                pre_debug = pre.process(frame.image, debug=True).debug
                caption = "%s %s #%d %s" % (name, os.path.basename(frame.source), frame.index, est.status.name)
                tiles.append(_tile(frame.image, pre_debug, output.debug, caption,
                                   (cx, cy) if est.has_center else None))
            n += 1
        rec = {"algorithm": name, "input": label, "video": video, "frames": n,
               "status_frac": {k: (v / n if n else 0.0) for k, v in counts.items()}}  # type: Dict[str, Any]
        if video:
            c = clip_consistency(centres, tolerance=args.tolerance)
            rec.update({"with_centre": c.with_centre, "outliers": c.outliers})
        out.append(rec)
    return out


def run_road_check(args: argparse.Namespace) -> int:
    tiles = []  # type: List[np.ndarray]
    truncated = []  # type: List[Any]
    records = []  # type: List[Dict[str, Any]]
    for name in args.algorithm:
        records += check_algorithm(name, args.config, list(args.inputs), args, tiles, truncated)
    code = report_truncated("road-check", truncated, args.allow_truncated)
    if code:
        return code
    if args.grid:
        folder = os.path.dirname(os.path.abspath(args.grid))
        os.makedirs(folder, exist_ok=True)
        if not cv2.imwrite(args.grid, mosaic(tiles, args.grid_columns)):
            raise ValueError("could not write the grid image %s" % args.grid)
    if args.json:
        print(json.dumps({"config": args.config, "tolerance": args.tolerance, "results": records}, indent=1))
        return 0
    print("road-check (config %s; outliers: centre more than %g of the width from the median of +-%d frames)"
          % (args.config or "cfg defaults", args.tolerance, DEFAULT_HALF_WINDOW))
    print("%-16s %-44s %6s %6s %6s %6s %6s %9s" % ("algorithm", "input", "frames", "TWO%", "ONE%", "HELD%", "NONE%",
                                                  "outliers"))
    totals = {}  # type: Dict[str, List[int]]
    for r in records:
        f = r["status_frac"]
        outl = "%d/%d" % (r["outliers"], r["with_centre"]) if r["video"] else "-"
        print("%-16s %-44s %6d %6.1f %6.1f %6.1f %6.1f %9s" % (
            r["algorithm"], os.path.basename(r["input"])[:44], r["frames"], 100 * f["TWO_LINES"],
            100 * f["ONE_LINE"], 100 * f["HELD"], 100 * f["NO_LINES"], outl))
        t = totals.setdefault(r["algorithm"], [0, 0, 0, 0])
        t[0] += r["frames"]
        t[1] += int(round(f["TWO_LINES"] * r["frames"]))
        t[2] += r.get("outliers", 0)
        t[3] += r.get("with_centre", 0)
    for name, (frames, two, outliers, with_centre) in totals.items():
        print("%-16s %-44s %6d %6.1f %27s %9s" % (name, "ALL", frames, 100.0 * two / max(frames, 1), "",
                                                  "%d/%d" % (outliers, with_centre)))
    if args.grid:
        print("grid: %s (%d tiles)" % (args.grid, len(tiles)))
    return 0
