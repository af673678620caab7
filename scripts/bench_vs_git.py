#!/usr/bin/env python3
"""Detector time per frame, this checkout against a git revision, in one process, interleaved.

The old detector modules (``src/lane_following/detectors/<name>.py`` and ``common.py``; for DeepLSD
also ``deeplsd_net.py``, the network, and the bundled model ``models/deeplsd_lane_small.pt``, so the old side
runs the old network code on the old weights) are read with
``git show REF:...`` into temporary modules; both versions get the same masks (this checkout's
Preprocessor with the preset's ``preprocessor`` section) and alternate frame by frame, so machine load
hits both alike. The preset comes from each side's own tree (``config/presets/SETTING/NAME.yaml``).

    .venv/bin/python scripts/bench_vs_git.py --ref main --frames 600
    .venv/bin/python scripts/bench_vs_git.py --ref main --algorithms deeplsd --frames 40

Sets: ``udacity_p1`` (the real highway frames in ``../shared/data/road_images/udacity_p1`` resized to
640x480, course preset; skipped when the data is absent) and ``synthetic`` (56 scenes of
``lane_following.synth``, cfg defaults). DeepLSD runs on the full 640x480 gray frame and on the
preprocessor's 640x264 ROI, one torch thread.
"""
from __future__ import annotations

import argparse
import atexit
import glob
import os
import subprocess
import sys
import tempfile
import time
import types
from typing import Any, Dict, List, Tuple

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "src"))

import cv2  # noqa: E402
import yaml  # noqa: E402

from lane_following.detectors import create, detector_class  # noqa: E402
from lane_following.preprocess import Preprocessor  # noqa: E402
from lane_following.presets import LANE_MODEL_KEY, load_preset, section_config  # noqa: E402


def git_show(ref: str, path: str) -> str:
    return subprocess.run(["git", "-C", ROOT, "show", "%s:%s" % (ref, path)], check=True,
                          capture_output=True, text=True).stdout


def load_module(ref: str, path: str, name: str) -> types.ModuleType:
    mod = types.ModuleType(name)
    mod.__file__ = "%s:%s" % (ref, path)
    sys.modules[name] = mod  # dataclasses look their module up
    # Not registered: the registry keeps this checkout's classes.
    exec(compile(git_show(ref, path).replace("@register\n", ""), mod.__file__, "exec"), mod.__dict__)
    return mod


_REF_WEIGHTS: Dict[str, str] = {}


def ref_weights(ref: str) -> str:
    """REF's ``models/deeplsd_lane_small.pt``, written once to a temporary file (removed at exit)."""
    if ref not in _REF_WEIGHTS:
        data = subprocess.run(["git", "-C", ROOT, "show", "%s:models/deeplsd_lane_small.pt" % ref], check=True,
                              capture_output=True).stdout
        fd, path = tempfile.mkstemp(suffix=".pt", prefix="bench_vs_git_")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        atexit.register(os.unlink, path)
        _REF_WEIGHTS[ref] = path
    return _REF_WEIGHTS[ref]


def old_detector(ref: str, name: str, setting: str) -> Any:
    import lane_following.detectors as package
    import lane_following.detectors.common  # noqa: F401  (the package attribute swapped below)

    common = load_module(ref, "src/lane_following/detectors/common.py", "_ref_common")
    # The old module's `from lane_following.detectors import common` (and what it reads from it at import
    # time) must get the old common.
    mine = package.common
    package.common = common  # type: ignore[attr-defined]
    # DeepLSD's network module too: the old deeplsd.py must run the old network code (imported at the top
    # of the module in older revisions, on first use through _net_module() in newer ones).
    net_name = "lane_following.detectors.deeplsd_net"
    swapped = None
    if name == "deeplsd":
        import lane_following.detectors.deeplsd_net  # noqa: F401

        old_net = load_module(ref, "src/lane_following/detectors/deeplsd_net.py", "_ref_deeplsd_net")
        swapped = (sys.modules[net_name], package.deeplsd_net)  # type: ignore[attr-defined]
        sys.modules[net_name] = old_net
        package.deeplsd_net = old_net  # type: ignore[attr-defined]
    try:
        mod = load_module(ref, "src/lane_following/detectors/%s.py" % name, "_ref_" + name)
    finally:
        package.common = mine  # type: ignore[attr-defined]
        if swapped is not None:
            sys.modules[net_name], package.deeplsd_net = swapped  # type: ignore[attr-defined]
    if name == "deeplsd":
        if hasattr(mod, "_net_module"):
            mod._net_module = lambda: old_net  # type: ignore[attr-defined]
        # The module's own path is "REF:path": its bundled model is REF's file, written to a temporary file.
        mod.PACKAGE_ROOT = type(mod.PACKAGE_ROOT)(ROOT)  # type: ignore[attr-defined]
        mod.BUNDLED_WEIGHTS = type(mod.PACKAGE_ROOT)(ref_weights(ref))  # type: ignore[attr-defined]
    cls = next(v for v in vars(mod).values()
               if isinstance(v, type) and getattr(v, "name", None) == name and v.__module__ == mod.__name__)
    mapping = {}
    if setting != "defaults":
        text = git_show(ref, "config/presets/%s/%s.yaml" % (setting, name))
        mapping = dict((yaml.safe_load(text) or {}).get("lane_detector") or {})
        mapping.pop(LANE_MODEL_KEY, None)  # the lane model's section, not the detector's config (section_config)
    return cls(cls.Config.from_mapping(mapping, strict=True))


def new_detector(name: str, setting: str, deeplsd_weights: str = "") -> Any:
    preset = load_preset(name, setting) if setting != "defaults" else {}
    cfg = section_config(preset, "lane_detector", name)
    if name == "deeplsd" and deeplsd_weights:
        cfg = cfg.replace(weights=deeplsd_weights)
    return create(name, cfg)


def masks_for(name: str, setting: str, frames: List[np.ndarray], full_gray: bool = False) -> List[np.ndarray]:
    preset = load_preset(name, setting) if setting != "defaults" else {}
    pre = Preprocessor(section_config(preset, "preprocessor"))
    out = []
    for f in frames:
        if full_gray:
            out.append(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
        elif detector_class(name).INPUT == "gray":
            out.append(pre.crop_gray(f))
        else:
            out.append(pre.process(f).image)
    return out


def _timed(det: Any, x: np.ndarray) -> Tuple[Any, float]:
    c0 = time.thread_time()
    est = det.detect(x).estimate
    return est, (time.thread_time() - c0) * 1000.0


def interleaved(old: Any, new: Any, inputs: List[np.ndarray], n: int) -> Tuple[List[List[float]], float]:
    """Wall and CPU ms of each version (``[old wall, new wall, old cpu, new cpu]``) and the status agreement.

    CPU time (this thread's) is what the detector costs; wall time also holds the time it waited for a
    core, which on a loaded machine is most of it.
    """
    for x in inputs[: min(len(inputs), 5)]:
        old.detect(x)
        new.detect(x)
    out = [[], [], [], []]  # type: List[List[float]]
    agree = 0
    for i in range(n):
        x = inputs[i % len(inputs)]
        order = ((0, old), (1, new)) if i % 2 else ((1, new), (0, old))
        ests = []
        for k, det in order:
            est, cpu = _timed(det, x)
            out[k].append(est.processing_ms)
            out[2 + k].append(cpu)
            ests.append(est.status)
        agree += int(ests[0] == ests[1])
    return out, agree / float(max(n, 1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ref", default="main", help="git revision of the old code (default main)")
    ap.add_argument("--frames", type=int, default=600, help="frames per version and row (default 600)")
    ap.add_argument("--algorithms", nargs="+", default=["dbscan", "largest_contour", "kmeans", "lsrl"])
    ap.add_argument("--deeplsd-weights", default="",
                    help="weights file of the new side's DeepLSD (default: its cfg's, the bundled model)")
    ap.add_argument("--data", default=os.environ.get("LANE_FOLLOWING_DATA", os.path.join(ROOT, "..", "shared", "data")))
    args = ap.parse_args()
    if "deeplsd" in args.algorithms:
        import torch

        torch.set_num_threads(1)
    cv2.setNumThreads(1)
    from lane_following.synth import make_scene_set, render_road

    sets = []  # type: List[Tuple[str, str, List[np.ndarray]]]
    paths = sorted(glob.glob(os.path.join(args.data, "road_images", "udacity_p1", "*.jpg")))
    if paths:
        real = [cv2.resize(cv2.imread(p), (640, 480), interpolation=cv2.INTER_AREA) for p in paths]
        sets.append(("udacity_p1 640x480", "course", real))
    else:
        print("(no %s: the udacity_p1 rows are skipped)" % os.path.join(args.data, "road_images", "udacity_p1"))
    sets.append(("synthetic 640x480", "defaults", [render_road(s).image for s in make_scene_set(56, seed=0)]))
    rev = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", args.ref], capture_output=True, text=True,
                         check=True).stdout.strip()
    if args.deeplsd_weights:
        print("new DeepLSD weights: %s" % args.deeplsd_weights)
    print("old = %s (%s), new = this checkout; %d frames each, interleaved; load average at start %s, %d CPUs"
          % (args.ref, rev, args.frames, "/".join("%.2f" % v for v in os.getloadavg()), os.cpu_count() or 0))
    print("%-20s %-9s %-16s %9s %9s %9s %9s %7s %9s %9s %7s %8s %6s"
          % ("set", "preset", "algorithm", "old p50", "new p50", "old p99", "new p99", "new/old", "old cpu",
             "new cpu", "new/old", "status=", "load"))
    print("%-20s %-9s %-16s %9s %9s %9s %9s %7s %9s %9s %7s %8s %6s"
          % ("", "", "", "ms", "ms", "ms", "ms", "wall", "p50 ms", "p50 ms", "cpu", "", ""))
    for label, setting, frames in sets:
        for name in args.algorithms:
            variants = [("", False)]
            if name == "deeplsd":
                variants = [(" ROI", False), (" full", True)]
            for suffix, full in variants:
                old, new = old_detector(args.ref, name, setting), new_detector(name, setting, args.deeplsd_weights)
                inputs = masks_for(name, setting, frames, full_gray=full)
                (wo, wn, co, cn), agree = interleaved(old, new, inputs, args.frames)
                p = [float(np.percentile(v, q)) for v in (wo, wn) for q in (50, 99)]
                cpo, cpn = float(np.percentile(co, 50)), float(np.percentile(cn, 50))
                print("%-20s %-9s %-16s %9.3f %9.3f %9.3f %9.3f %7.2f %9.3f %9.3f %7.2f %7.0f%% %6.2f"
                      % (label, setting, name + suffix, p[0], p[2], p[1], p[3], p[2] / p[0], cpo, cpn, cpn / cpo,
                         100.0 * agree, os.getloadavg()[0]), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
