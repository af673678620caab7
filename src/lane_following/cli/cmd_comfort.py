"""``lanefollow comfort``: comfort metrics from ROS 1 bags (paper section VIII, eq. 2; Fig. 11/12)."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any, Dict, List  # noqa: F401 - Dict is used in type comments

from lane_following.cli.argtypes import positive_float
from lane_following.evaluation.bagread import BagReadError
from lane_following.evaluation.comfort import (ComfortConfig, ComfortReport, analyze_bag, comfort_table_markdown,
                                               plot_comparison, plot_report)
from lane_following.params import ConfigError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "comfort", help="comfort metrics (speed, acceleration, yaw rate, laps) from ROS 1 bags",
        description="Comfort metrics of lane-following runs from ROS 1 bags (paper section VIII): GPS speed by "
                    "Haversine distance (eq. 2) or the recorded velocity topic, forward-difference acceleration, "
                    "IMU yaw rate, laps and driving direction from the integrated yaw, counter-steer and turn "
                    "peaks, lateral acceleration and jerk, per run and per lap. Real-data defects (GPS glitches "
                    "and holds, IMU bias, interleaved IMU publishers, missing topics) are repaired or reported. "
                    "Prints a markdown table, or JSON with --json. Exit code 1 if any file could not be read.")
    p.add_argument("bags", nargs="+", metavar="BAG", help="ROS 1 bag files")
    p.add_argument("--json", action="store_true", help="print one JSON document (a list, one entry per bag)")
    p.add_argument("--plots", metavar="DIR", help="write per-bag speed/acceleration and yaw-rate PNGs of one lap "
                                                   "and comparison.png into DIR")
    p.add_argument("--target-speed", type=positive_float, metavar="V",
                   help="target speed in m/s for the on-target share (default: each run's median cruising speed)")
    p.add_argument("--per-lap", action="store_true", help="also print a per-lap table for each bag (table mode)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a Comfort.cfg parameter (repeatable), e.g. --set turn_threshold=0.15")
    p.set_defaults(func=run)


def _config(overrides: List[str]) -> ComfortConfig:
    base = ComfortConfig()
    values = {}  # type: Dict[str, Any]
    types = {name: type(getattr(base, name)) for name in base.field_names()}
    for item in overrides:
        if "=" not in item:
            raise ConfigError("--set expects NAME=VALUE, got %r" % item)
        name, raw = item.split("=", 1)
        name = name.strip()
        if name not in types:
            raise ConfigError("unknown Comfort parameter %r (known: %s)" % (name, ", ".join(sorted(types))))
        kind = types[name]
        try:
            if kind is bool:
                if raw.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(raw)
                values[name] = raw.lower() in ("true", "1")
            else:
                values[name] = kind(raw)
        except ValueError:
            raise ConfigError("--set %s: %r is not a valid %s" % (name, raw, kind.__name__)) from None
    return ComfortConfig.from_mapping(values, base)


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def _lap_table(report: ComfortReport) -> str:
    cols = ("lap", "start s", "time s", "dist m", "v mean", "v CV", "on target", "a RMS", "yaw std",
            "d(yaw) RMS", "counter-steer", "turns", "turn width s", "a_lat RMS")
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---:" for _ in cols) + "|"]

    def f(v: Any, fmt: str) -> str:
        return "-" if v is None else fmt % v

    for lap in report.per_lap:
        m = lap.metrics
        lines.append("| " + " | ".join([
            str(lap.index), f(lap.start_s, "%.1f"), f(m.duration_s, "%.1f"), f(m.distance_m, "%.1f"),
            f(m.speed_mean, "%.2f"), f(m.speed_cv, "%.3f"), f(m.within_target_frac, "%.2f"), f(m.accel_rms, "%.3f"),
            f(m.yaw_rate_std, "%.3f"), f(m.yaw_rate_deriv_rms, "%.3f"), f(m.counter_steer_peaks, "%d"),
            f(m.turn_peaks, "%d"), f(m.turn_width_mean_s, "%.1f"), f(m.lat_accel_rms, "%.3f")]) + " |")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    cfg = _config(args.set)
    if args.target_speed is not None and not (math.isfinite(args.target_speed) and args.target_speed > 0):
        raise ValueError("--target-speed must be a positive number of m/s, got %r" % args.target_speed)
    reports = []  # type: List[ComfortReport]
    entries = []  # type: List[Dict[str, Any]]
    failed = 0
    for path in args.bags:
        try:
            rep = analyze_bag(path, target_speed=args.target_speed, config=cfg)
        except (BagReadError, ValueError, OSError) as exc:
            # One bad file must not stop the others: report it and go on.
            failed += 1
            print("lanefollow comfort: error: %s" % exc, file=sys.stderr)
            entries.append({"name": os.path.splitext(os.path.basename(path))[0], "source": path, "error": str(exc)})
            continue
        reports.append(rep)
        entries.append(rep.to_dict())
    if args.plots:
        written = []  # type: List[str]
        for rep in reports:
            written.extend(plot_report(rep, args.plots, cfg))
        if reports:
            written.append(plot_comparison(reports, os.path.join(args.plots, "comparison.png"), cfg))
        print("wrote %d plots to %s" % (len(written), args.plots), file=sys.stderr)
    if args.json:
        print(json.dumps(_json_safe(entries), indent=2))
    else:
        if reports:
            print(comfort_table_markdown(reports))
        for rep in reports:
            notes = rep.quality.notes
            if notes:
                print("%s: %s" % (rep.name, "; ".join(notes)))
            if args.per_lap and rep.per_lap:
                print("\n%s, per lap (%s):\n" % (rep.name, rep.direction))
                print(_lap_table(rep))
        for e in entries:
            if "error" in e:
                print("%s: FAILED: %s" % (e["name"], e["error"]))
    return 1 if failed else 0
