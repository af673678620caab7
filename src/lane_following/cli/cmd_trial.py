"""``lanefollow trial``, ``lanefollow study`` and ``lanefollow demo``: the paper's experiments (section VIII)."""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from typing import Any, Dict, List, Optional

from lane_following.cli.argtypes import cfg_float, finite_float, int_range, positive_int, seed_int
from lane_following.control.geometric import STEERING_LAWS
from lane_following.evaluation.trial import DEFAULT_SPEED, TrialSetup, run_trial, trial_summary_row
from lane_following.sim.world import BUILTIN_COURSES

ALGORITHMS = ("largest_contour", "lsrl", "kmeans", "dbscan", "deeplsd", "birdseye_track")
# m/s: the controller's cfg range of speed, 0 excluded (a trial must move)
SPEED = cfg_float("lane_following.control.controller:VehicleControllerConfig", "speed", lo_open=True)
LATENCY_MS = finite_float(0.0, 10000.0)  # ms per frame; beyond 10 s no attempt can stay in its lane
ATTEMPTS = int_range(1, 100)  # the paper allowed 5
REDUCE_STEP = finite_float(0.0, 5.0)  # m/s per failed attempt


def register(sub: Any) -> None:
    p = sub.add_parser("trial", help="run the paper's 5-lap trial in the simulator (lock-step or ROS)",
                       description="A 5-lap trial on one lane (outer 2.0 m/s, inner 1.5 m/s by default). A lane "
                                   "departure or a stop ends an attempt; up to --attempts attempts (paper Table I).")
    _trial_args(p)
    p.add_argument("--ros", action="store_true",
                   help="ROS mode: roslaunch the four nodes + simulator, record a bag, score it")
    p.add_argument("--record-camera", action="store_true", help="ROS mode: also record image_raw in the bag")
    p.add_argument("--bag", default=None, help="ROS mode: bag path (default OUT/trial.bag)")
    p.add_argument("--out", default="out/trial", help="ROS mode: output folder")
    p.set_defaults(func=run_trial_cmd)

    s = sub.add_parser("study", help="regenerate the paper's results for all algorithms (tables, plots, report)",
                       description="Table I (attempts), lap times, top speeds, adaptability across conditions, time "
                                   "per frame and comfort, Fig. 11/12 plots and a Markdown report in --out.")
    s.add_argument("--out", default="out/study")
    s.add_argument("--algorithms", nargs="+", default=list(ALGORITHMS), choices=ALGORITHMS)
    s.add_argument("--lanes", nargs="+", default=["outer", "inner"], choices=["outer", "inner"])
    s.add_argument("--laps", type=positive_int, default=5)
    s.add_argument("--attempts", type=ATTEMPTS, default=5)
    _reduce_args(s)
    s.add_argument("--course", default="lot_h_replica")
    s.add_argument("--preset", nargs="+", default=None, metavar="PRESET",
                   help="preset setting for every algorithm (course, the default; highway; reu = the original REU "
                        "code's values; beyond = the lane tracker and pure pursuit), or a file; several run the "
                        "whole grid with each, side by side (rows 'dbscan [course]', 'dbscan [beyond]')")
    s.add_argument("--seed", type=seed_int, default=0)
    s.add_argument("--top-speed-laps", type=positive_int, default=5)
    s.add_argument("--no-top-speed", action="store_true", help="skip the top-speed sweep")
    s.add_argument("--outer-speeds", nargs="+", type=SPEED, default=None,
                   help="top-speed grid on the outer lane, m/s (default 2.0 2.5 ... 5.0)")
    s.add_argument("--inner-speeds", nargs="+", type=SPEED, default=None,
                   help="top-speed grid on the inner lane, m/s (default 1.5 2.0 ... 4.0)")
    s.add_argument("--conditions", nargs="*", default=None, help="conditions for adaptability (default: all)")
    s.add_argument("--condition-laps", type=positive_int, default=1)
    s.add_argument("--courses", nargs="*", default=None, metavar="COURSE",
                   help="the course axis of the adaptability table: courses whose every lane is driven "
                        "--condition-laps laps (default: lot_h_replica lot_h_real, the latter skipped without its "
                        "photo; 'families' = the procedural families %s; none: no course axis)"
                        % " ".join(BUILTIN_COURSES[2:]))
    s.add_argument("--latency-ms", type=LATENCY_MS, default=None,
                   help="fixed per-frame latency (deterministic); default: each frame's measured time")
    s.add_argument("--processes", type=int_range(1, 64), default=2, help="worker processes (default 2: both cores)")
    s.add_argument("--seeds", type=int_range(1, 1000), default=1,
                   help="run each Table I cell (paper's speeds) with seeds --seed .. --seed + N - 1; the report gives "
                        "the attempts distribution and mean +- std (default 1)")
    s.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run the trials on this Dask distributed scheduler's workers instead of the local pool "
                        "(the workers need this package installed; pip install 'dask[distributed]')")
    s.set_defaults(func=run_study_cmd)

    st = sub.add_parser("starts", help="standing starts: one lap from rest at N random places of a lane",
                        description="N lock-step trials, each from rest at a random place of the lane (a share of them "
                                    "inside its tightest corner: the inner lane's 4 m corner on Lot H), one attempt, "
                                    "one lap's distance each; prints a row per start and how many completed.")
    st.add_argument("--algorithm", "-a", required=True, choices=ALGORITHMS)
    st.add_argument("--lane", default="inner", help="a closed lane of the course (default inner)")
    st.add_argument("-n", "--starts", type=int_range(1, 1000), default=20, help="how many starts (default 20)")
    st.add_argument("--corner-share", type=finite_float(0.0, 1.0), default=0.25,
                    help="share of the starts inside the lane's tightest corner (default 0.25)")
    st.add_argument("--speed", type=SPEED, default=None,
                    help="m/s (default: outer 2.0, inner 1.5, the lanes of other courses 1.5)")
    st.add_argument("--course", default="lot_h_replica")
    st.add_argument("--condition", default="", help="comma-separated condition names")
    st.add_argument("--seed", type=seed_int, default=0, help="the draw of the places and the simulator seed")
    st.add_argument("--preset", default=None, help="preset setting or YAML file (default: course)")
    st.add_argument("--latency-ms", type=LATENCY_MS, default=None,
                    help="fixed per-frame latency (deterministic); default: each frame's measured time")
    st.add_argument("--tracker", dest="tracker", action="store_true", default=None, help="track the lane")
    st.add_argument("--no-tracker", dest="tracker", action="store_false", help="each frame on its own")
    st.add_argument("--steering-law", default=None, choices=STEERING_LAWS, help="vehicle_controller steering_law")
    st.add_argument("--processes", type=int_range(1, 64), default=1, help="worker processes (default 1)")
    st.add_argument("--json", action="store_true", help="print the rows as JSON")
    st.set_defaults(func=run_starts_cmd)

    d = sub.add_parser("demo", help="the quick-start: a default trial (DBSCAN, both lanes, embedded course)",
                       description="Headless closed-loop demo: DBSCAN drives 5 laps of each lane of the embedded Lot H "
                                   "replica; prints the summary table and writes a report to --out.")
    d.add_argument("--algorithm", default="dbscan", choices=ALGORITHMS)
    d.add_argument("--lanes", nargs="+", default=["outer", "inner"], choices=["outer", "inner"])
    d.add_argument("--laps", type=positive_int, default=5)
    d.add_argument("--course", default="lot_h_replica")
    d.add_argument("--condition", default="")
    d.add_argument("--out", default="out/demo")
    d.set_defaults(func=run_demo_cmd)


def _reduce_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--reduce-speed", type=REDUCE_STEP, default=0.0, metavar="STEP",
                   help="re-run a failed attempt STEP m/s slower, down to --min-speed (paper Table I: \"re-run at "
                        "reduced speed, as necessary\"; default 0 = every attempt at the same speed)")
    p.add_argument("--min-speed", type=SPEED, default=0.5, help="m/s, the floor of --reduce-speed (default 0.5)")


def _trial_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algorithm", "-a", required=True, choices=ALGORITHMS)
    p.add_argument("--lane", default=None,
                   help="a lane of the course (default: outer where there is one, else the course's first lane; "
                        "Lot H and the loops: outer, inner; figure_eight, open_road: forward, reverse)")
    p.add_argument("--laps", type=positive_int, default=5, help="laps (an open route is driven once to its end)")
    p.add_argument("--distance", type=finite_float(1.0, 100000.0), default=None, metavar="M",
                   help="a short trial: completed after M metres (before the laps)")
    p.add_argument("--speed", type=SPEED, default=None,
                   help="m/s (default: outer 2.0, inner 1.5, the lanes of other courses 1.5)")
    p.add_argument("--course", default="lot_h_replica",
                   help="lot_h_replica, lot_h_real (the photo from ../shared/data), a family (%s), or a course "
                        "YAML (e.g. from 'lanefollow course from-waypoints')" % ", ".join(BUILTIN_COURSES[2:]))
    p.add_argument("--condition", default="", help="comma-separated condition names (e.g. tree_shadows,sun_glare)")
    p.add_argument("--attempts", type=ATTEMPTS, default=5)
    _reduce_args(p)
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--preset", default=None,
                   help="preset: a YAML file, or a setting name (course, highway) = "
                        "config/presets/SETTING/ALGORITHM.yaml (default: course); sections named after the nodes, "
                        "an unknown key is an error")
    p.add_argument("--latency-ms", type=LATENCY_MS, default=None,
                   help="fixed per-frame latency (deterministic); default: each frame's measured time")
    p.add_argument("--tracker", dest="tracker", action="store_true", default=None,
                   help="track the lane (cfg/LaneModel.cfg tracker: true; default: as the preset says; lock-step only, "
                        "under --ros use --preset beyond)")
    p.add_argument("--no-tracker", dest="tracker", action="store_false", help="each frame on its own")
    p.add_argument("--steering-law", default=None, choices=STEERING_LAWS,
                   help="vehicle_controller steering_law (default: as the preset says: paper in the course and "
                        "highway presets, pure_pursuit in the beyond presets; lock-step only)")
    p.add_argument("--start-s", type=finite_float(0.0, 100000.0), default=None, metavar="M",
                   help="the first attempt starts from rest M metres past the lane's start line (default: the "
                        "preset's simulator start_s, 0); retries start at random places")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


class _Bar:
    """A progress bar on stderr (tqdm when available)."""

    def __init__(self, total: float, desc: str) -> None:
        try:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit="%", file=sys.stderr, leave=False,
                             bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}")
        except ImportError:  # pragma: no cover
            self._bar = None
        self._n = 0.0

    def update_to(self, value: float) -> None:
        if self._bar is not None:
            self._bar.update(value - self._n)
        self._n = value

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _conditions(text: str) -> tuple:
    return tuple(c.strip() for c in text.split(",") if c.strip() and c.strip() != "clear")


def _preset(algorithm: str, name_or_path: Optional[str]) -> Dict[str, Any]:
    from lane_following.presets import load_preset

    return load_preset(algorithm, name_or_path)


def _table(rows: List[Dict[str, Any]]) -> str:
    if not rows:
        return ""
    cols = list(rows[0].keys())

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "%.3g" % v if abs(v) < 1000 else "%.0f" % v
        return "-" if v is None else str(v)

    cells = [[fmt(r.get(c)) for c in cols] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths)) for row in cells]
    return "\n".join(lines)


def _run_one(args: Any, lane: Optional[str], laps: int, quiet: bool = False) -> Any:
    course = None
    if lane is None:
        from lane_following.evaluation.trial import default_lane
        from lane_following.sim.world import make_course

        course = make_course(args.course, seed=getattr(args, "seed", 0))
        lane = default_lane(course)
    setup = TrialSetup(algorithm=args.algorithm, lane=lane, laps=laps, speed=getattr(args, "speed", None),
                       course=args.course, conditions=_conditions(getattr(args, "condition", "") or ""),
                       attempts=getattr(args, "attempts", 5), seed=getattr(args, "seed", 0),
                       latency_ms=getattr(args, "latency_ms", None), distance_m=getattr(args, "distance", None),
                       reduce_speed_step=getattr(args, "reduce_speed", 0.0) or 0.0,
                       min_speed=getattr(args, "min_speed", 0.5),
                       tracker=getattr(args, "tracker", None), steering_law=getattr(args, "steering_law", None),
                       start_s=getattr(args, "start_s", None))
    bar = None if quiet else _Bar(100.0, "%s %s lane" % (args.algorithm, lane))
    try:
        return run_trial(setup, preset=_preset(args.algorithm, getattr(args, "preset", None)), course=course,
                         progress=None if bar is None else (lambda f: bar.update_to(100.0 * f)))
    finally:
        if bar is not None:
            bar.close()


def _run_ros(args: Any) -> Any:
    """ROS mode: the arguments are checked before rospy is imported (a bad value fails fast, without ROS)."""
    from lane_following.evaluation.processes import RosModeError
    from lane_following.evaluation.ros_trial import plan_from_args

    plan = plan_from_args(args)
    try:
        from lane_following.ros import trial_runner
    except ImportError as exc:
        raise RosModeError("ROS mode needs rospy and the built catkin workspace (%s): run scripts/lanefollow, or "
                           "source .ws/devel/setup.bash first" % exc) from None
    return trial_runner.run_ros_trial(plan, quiet=bool(args.json))


def run_trial_cmd(args: Any) -> int:
    if args.ros and (args.tracker is not None or args.steering_law is not None):
        sys.stderr.write("lanefollow trial: --tracker/--no-tracker/--steering-law are lock-step options; under "
                         "--ros choose them with a preset (--preset beyond)\n")
        return 2
    if args.ros:
        if getattr(args, "distance", None) is not None:
            from lane_following.evaluation.attempt import TrialError

            raise TrialError("--distance is for lock-step trials; a ROS-mode trial drives its laps")
        if args.lane is None:
            args.lane = "outer"
        result = _run_ros(args)
    else:
        result = _run_one(args, args.lane, args.laps, quiet=args.json)
    d = result.to_dict() if hasattr(result, "to_dict") else result
    if args.json:
        print(json.dumps(d, indent=1))
    else:
        print(_table([trial_summary_row(result)]) if hasattr(result, "to_dict") else json.dumps(d, indent=1))
    return 0 if d.get("completed") else 3


def run_starts_cmd(args: Any) -> int:
    from lane_following.evaluation.starts import run_standing_starts

    setup = TrialSetup(algorithm=args.algorithm, lane=args.lane, speed=args.speed, course=args.course,
                       conditions=_conditions(args.condition or ""), seed=args.seed, latency_ms=args.latency_ms,
                       tracker=args.tracker, steering_law=args.steering_law)
    t0 = time.time()
    results = run_standing_starts(setup, _preset(args.algorithm, args.preset), n=args.starts, seed=args.seed,
                                  corner_share=args.corner_share, processes=args.processes)
    rows = [r.row() for r in results]
    done = sum(1 for r in results if r.completed)
    in_corner = [r for r in results if r.place.in_corner]
    summary = {"algorithm": args.algorithm, "lane": args.lane, "starts": len(results), "completed": done,
               "corner_starts": len(in_corner), "corner_completed": sum(1 for r in in_corner if r.completed),
               "wall_s": round(time.time() - t0, 1)}
    if args.json:
        print(json.dumps({"summary": summary, "starts": rows}, indent=1))
    else:
        print(_table(rows))
        print("standing starts: %d/%d completed a lap (%d/%d of those inside the tightest corner), %.0f s"
              % (done, len(results), summary["corner_completed"], len(in_corner), summary["wall_s"]))
    return 0 if done == len(results) else 3


def run_study_cmd(args: Any) -> int:
    from lane_following.evaluation.study import (DEFAULT_CONDITIONS, StudyPlan, run_study, variant_plan_rows,
                                                 write_report)

    try:
        rows = variant_plan_rows(args.algorithms, args.preset or [None])
    except ValueError as exc:
        print("lanefollow study: %s" % exc, file=sys.stderr)
        return 2
    presets = {row: _preset(alg, name) for row, alg, name in rows}  # a missing preset fails here, before any trial
    plan = StudyPlan(algorithms=tuple(r for r, _, _ in rows), row_algorithms={r: a for r, a, _ in rows},
                     lanes=tuple(args.lanes), laps=args.laps,
                     attempts=args.attempts, course=args.course, seed=args.seed,
                     top_speed_laps=args.top_speed_laps, presets=presets, latency_ms=args.latency_ms,
                     conditions=tuple(DEFAULT_CONDITIONS if args.conditions is None else args.conditions),
                     condition_laps=args.condition_laps, courses=_courses(args.courses),
                     reduce_speed_step=args.reduce_speed, min_speed=args.min_speed,
                     seeds=args.seeds)
    if args.no_top_speed:
        plan = replace(plan, top_speeds={})
    elif args.outer_speeds or args.inner_speeds:
        grid = dict(plan.top_speeds)
        if args.outer_speeds:
            grid["outer"] = tuple(args.outer_speeds)
        if args.inner_speeds:
            grid["inner"] = tuple(args.inner_speeds)
        plan = replace(plan, top_speeds=grid)
    from lane_following.evaluation.study import plan_jobs

    n_jobs = len(plan_jobs(plan))
    t0 = time.time()
    try:
        from tqdm import tqdm

        bar = tqdm(total=n_jobs, desc="study trials", file=sys.stderr)
        results = run_study(plan, processes=args.processes, progress=lambda n, total: bar.update(1),
                            scheduler=args.scheduler)
        bar.close()
    except ImportError:  # pragma: no cover
        results = run_study(plan, processes=args.processes, scheduler=args.scheduler)
    path = write_report(results, plan, args.out)
    with open(path) as fh:
        print(fh.read())
    print("study: %d trials in %.0f s -> %s" % (n_jobs, time.time() - t0, path))
    return 0


def _courses(names: Optional[List[str]]) -> tuple:
    from lane_following.evaluation.study import DEFAULT_COURSES

    if names is None:
        return tuple(DEFAULT_COURSES)
    out: List[str] = []
    for n in names:
        for c in (BUILTIN_COURSES[2:] if n == "families" else () if n == "none" else (n,)):
            if c not in out:
                out.append(c)
    return tuple(out)


def run_demo_cmd(args: Any) -> int:
    from lane_following.evaluation.study import StudyPlan, write_report

    rows, results = [], []
    args.attempts, args.seed, args.latency_ms, args.speed, args.preset = 1, 0, None, None, None
    for lane in args.lanes:
        res = _run_one(args, lane, args.laps)
        results.append(("table", TrialSetup(algorithm=args.algorithm, lane=lane, laps=args.laps), res))
        rows.append(trial_summary_row(res))
    print(_table(rows))
    plan = StudyPlan(algorithms=(args.algorithm,), lanes=tuple(args.lanes), laps=args.laps, attempts=1,
                     course=args.course, top_speeds={}, conditions=())
    os.makedirs(args.out, exist_ok=True)
    path = write_report(results, plan, args.out)
    print("report: %s" % path)
    return 0 if all(r["completed"] for r in rows) else 3


__all__ = ["register", "DEFAULT_SPEED"]
