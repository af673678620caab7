#!/usr/bin/env python3
"""Detector outputs of this checkout against a git revision, frame by frame: a refactoring's proof.

Both versions (the old one read with ``git show`` as in ``bench_vs_git.py``) get the same masks in the same order,
each keeping its own state between frames; every frame's estimate (status, centre, lines, confidence) and debug
image must be equal, bit for bit (the new code's estimates also when it makes no debug image). Sets: the
udacity_p1 frames at 640x480 and the 56 synthetic scenes with each preset given, and the road-check inputs
(``road_images`` clips and stills, native size) with the highway preset; each set is run forwards, then in a
shuffled order, then forwards again (the state carried across).

    .venv/bin/python scripts/same_as_git.py --ref main --algorithms kmeans

Prints one row per set and exits 1 when any frame differs.
"""
from __future__ import annotations

import argparse
import glob
import math
import os
import sys
from typing import Any, List, Tuple

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_vs_git  # noqa: E402
import cv2  # noqa: E402

from lane_following.frames import iter_frames  # noqa: E402


def same_estimate(a: Any, b: Any) -> bool:
    def num(u: float, v: float) -> bool:
        return (math.isnan(u) and math.isnan(v)) or u == v

    return (a.status == b.status and num(a.cx, b.cx) and num(a.cy, b.cy) and a.lines == b.lines
            and a.confidence == b.confidence and (a.width, a.height) == (b.width, b.height))


def compare(ref: str, name: str, setting: str, frames: List[np.ndarray]) -> Tuple[int, int, int]:
    """(frames run, estimates differing, debug images differing)."""
    old, new = bench_vs_git.old_detector(ref, name, setting), bench_vs_git.new_detector(name, setting)
    plain = bench_vs_git.new_detector(name, setting)  # without debug images (a detector may skip work then)
    masks = bench_vs_git.masks_for(name, setting, frames)
    order = list(range(len(masks)))
    shuffled = list(np.random.default_rng(0).permutation(len(masks)))
    n = bad = bad_dbg = 0
    for i in order + shuffled + order:
        a, b = old.detect(masks[i], debug=True), new.detect(masks[i], debug=True)
        n += 1
        c = plain.detect(masks[i])
        bad += not (same_estimate(a.estimate, b.estimate) and same_estimate(a.estimate, c.estimate))
        bad_dbg += not np.array_equal(a.debug, b.debug)
    return n, bad, bad_dbg


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ref", default="main", help="git revision of the old code (default main)")
    ap.add_argument("--algorithms", nargs="+", default=["kmeans"])
    ap.add_argument("--presets", nargs="+", default=["defaults", "course", "reu", "highway", "beyond"],
                    help="settings for the udacity_p1 and synthetic sets (defaults = the cfg defaults)")
    ap.add_argument("--quick", action="store_true", help="the udacity_p1 and synthetic sets only")
    ap.add_argument("--data", default=os.environ.get("LANE_FOLLOWING_DATA",
                                                     os.path.join(bench_vs_git.ROOT, "..", "shared", "data")))
    args = ap.parse_args()
    cv2.setNumThreads(1)
    from lane_following.synth import make_scene_set, render_road

    roads = os.path.join(args.data, "road_images")
    sets = []  # type: List[Tuple[str, List[str], List[np.ndarray]]]
    p1 = sorted(glob.glob(os.path.join(roads, "udacity_p1", "*.jpg")))
    if p1:
        sets.append(("udacity_p1 640x480", args.presets,
                     [cv2.resize(cv2.imread(p), (640, 480), interpolation=cv2.INTER_AREA) for p in p1]))
    sets.append(("synthetic 640x480", args.presets, [render_road(s).image for s in make_scene_set(56, seed=0)]))
    for clip in [] if args.quick else sorted(glob.glob(os.path.join(roads, "clips", "*.mp4"))):
        sets.append((os.path.basename(clip), ["highway"], [f.image for f in iter_frames([clip])]))
    stills = [os.path.join(roads, d) for d in ("udacity_p1", "udacity_advanced", "udacity_hard")]
    stills = [d for d in stills if os.path.isdir(d) and not args.quick]
    if stills:
        sets.append(("road stills (native size)", ["highway"], [f.image for f in iter_frames(stills)]))
    print("old = %s, new = this checkout; each set forwards, shuffled, forwards" % args.ref)
    print("%-44s %-9s %-8s %7s %10s %10s" % ("set", "preset", "detector", "frames", "estimate!=", "debug!="))
    failed = False
    for label, presets, frames in sets:
        for setting in presets:
            for name in args.algorithms:
                n, bad, bad_dbg = compare(args.ref, name, setting, frames)
                failed |= bool(bad or bad_dbg)
                print("%-44s %-9s %-8s %7d %10d %10d" % (label, setting, name, n, bad, bad_dbg), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
