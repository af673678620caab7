"""The paper's experiments for every algorithm (section VIII), as one study: tables, plots, a report.

- Table I: attempts needed to complete 5 consecutive laps, per algorithm x lane (outer 2.0 m/s, inner 1.5 m/s).
- Lap times, cross-track error, time per frame, comfort (IMU yaw rate, GPS-derived speed/acceleration).
- Top speed: the highest speed of a grid at which each algorithm still completes the laps (paper: 3.5 m/s
  outer, 2.5 m/s inner for K-Means and DBSCAN).
- Adaptability: success across the simulator's conditions (lighting, shadows, glare, puddles, faded paint...),
  and across courses (the course axis: every lane of each course in ``courses``, e.g. the real Lot H photo beside
  the replica and the procedural families of ``sim.road``; open routes are driven to their end).
- Fig. 11 (speed and acceleration over one lap) and Fig. 12 (yaw rate over one lap) as PNG.

Trials are independent, so they run in a process pool (both cores of the target laptop-class machine), or on
the workers of a Dask distributed cluster (``run_study(scheduler=...)``, ``lanefollow study --scheduler``).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from lane_following.evaluation.trial import DEFAULT_SPEED, TrialResult, TrialSetup, run_trial
from lane_following.heap import keep_large_allocations_on_the_heap

PAPER_TABLE_I = {  # attempts needed (paper Table I)
    "deeplsd": {"inner": 5, "outer": 1}, "dbscan": {"inner": 1, "outer": 1}, "kmeans": {"inner": 2, "outer": 1},
    "lsrl": {"inner": 2, "outer": 5}, "largest_contour": {"inner": 2, "outer": 3}}
PAPER_TOP_SPEED = {"outer": 3.5, "inner": 2.5}  # m/s, K-Means and DBSCAN (paper section IX)
DEFAULT_COURSES = ("lot_h_replica", "lot_h_real")  # the course axis; lot_h_real is skipped without its photo
DEFAULT_CONDITIONS = ("sunny", "cloudy", "tree_shadows", "sun_glare", "puddles", "faded_paint", "potholes",
                      "sensor_noise", "blur", "varying_light")


@dataclass(frozen=True)
class StudyPlan:
    algorithms: Tuple[str, ...]
    lanes: Tuple[str, ...] = ("outer", "inner")
    laps: int = 5
    attempts: int = 5
    course: str = "lot_h_replica"
    seed: int = 0
    top_speeds: Dict[str, Tuple[float, ...]] = field(default_factory=lambda: {
        "outer": (2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0), "inner": (1.5, 2.0, 2.5, 3.0, 3.5, 4.0)})
    top_speed_laps: int = 5
    conditions: Tuple[str, ...] = DEFAULT_CONDITIONS
    condition_lane: str = "outer"
    condition_laps: int = 1
    courses: Tuple[str, ...] = ()  # the course axis of the adaptability table (condition_laps laps per lane)
    latency_ms: Optional[float] = None
    presets: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    reduce_speed_step: float = 0.0  # m/s: Table I re-runs a failed attempt this much slower (0 = same speed)
    min_speed: float = 0.5  # m/s: the floor of those re-runs
    seeds: int = 1  # the Table I trials (paper's speeds) run with seeds seed .. seed + seeds - 1
    # Row label -> algorithm, where a row is not the algorithm itself (the grid run with several presets side by
    # side: "dbscan [beyond]" -> "dbscan"; ``presets`` is then keyed by the row label too).
    row_algorithms: Dict[str, str] = field(default_factory=dict)

    def algorithm_of(self, row: str) -> str:
        return self.row_algorithms.get(row, row)


def variant_plan_rows(algorithms: Sequence[str],
                      preset_names: Sequence[Optional[str]]) -> List[Tuple[str, str, Optional[str]]]:
    """``(row label, algorithm, preset name)`` for the grid run with each preset side by side: one preset keeps
    the algorithm's name as the row; several name each row ``"<algorithm> [<preset>]"``, grouped by algorithm."""
    names = list(preset_names) or [None]  # None: the default preset setting
    if len(set(names)) != len(names):
        raise ValueError("a preset is named twice: %s" % " ".join(str(n) for n in names))
    if len(names) == 1:
        return [(a, a, names[0]) for a in algorithms]
    return [("%s [%s]" % (a, os.path.basename(str(n)).rsplit(".", 1)[0] or n), a, n)
            for a in algorithms for n in names]


def _job(args: Tuple[str, TrialSetup, Dict[str, Any]]) -> Tuple[str, TrialSetup, TrialResult]:
    kind, setup, preset = args
    return kind, setup, run_trial(setup, preset=preset)


def course_lanes(name: str, seed: int = 0) -> Tuple[Tuple[str, ...], str]:
    """The lanes of a course of the course axis, or ``((), reason)`` when it cannot be built here (the real Lot H
    photo is not shipped)."""
    from lane_following.sim.world import make_course

    try:
        return tuple(make_course(name, seed=seed).lanes), ""
    except ValueError as exc:
        return (), str(exc)


def plan_jobs(plan: StudyPlan) -> List[Tuple[str, TrialSetup, Dict[str, Any]]]:
    jobs = []  # type: List[Tuple[str, TrialSetup, Dict[str, Any]]]
    lanes_of = {c: course_lanes(c, plan.seed)[0] for c in plan.courses}
    for row in plan.algorithms:
        preset = plan.presets.get(row, {})
        alg = plan.algorithm_of(row)
        base = TrialSetup(algorithm=alg, laps=plan.laps, attempts=plan.attempts, course=plan.course,
                          seed=plan.seed, latency_ms=plan.latency_ms, label="" if row == alg else row)
        for lane in plan.lanes:
            jobs.append(("table", replace(base, lane=lane, reduce_speed_step=plan.reduce_speed_step,
                                          min_speed=plan.min_speed), preset))
            for k in range(1, max(1, int(plan.seeds))):
                jobs.append(("table_seed", replace(base, lane=lane, seed=plan.seed + k,
                                                   reduce_speed_step=plan.reduce_speed_step,
                                                   min_speed=plan.min_speed), preset))
            for v in plan.top_speeds.get(lane, ()):
                if v > DEFAULT_SPEED[lane] + 1e-9:  # the paper's speed itself is the Table I run
                    jobs.append(("top_speed", replace(base, lane=lane, speed=v, attempts=1, laps=plan.top_speed_laps,
                                                      record_signals=False), preset))
        for cond in plan.conditions:
            jobs.append(("condition", replace(base, lane=plan.condition_lane, conditions=(cond,), attempts=1,
                                              laps=plan.condition_laps, record_signals=False), preset))
        for course in plan.courses:
            for lane in lanes_of[course]:
                jobs.append(("course", replace(base, course=course, lane=lane, attempts=1, laps=plan.condition_laps,
                                               record_signals=False), preset))
    return jobs


def run_study(plan: StudyPlan, processes: int = 2,
              progress: Optional[Callable[[int, int], None]] = None,
              scheduler: Optional[Any] = None) -> List[Tuple[str, TrialSetup, TrialResult]]:
    """Run every trial of the plan.

    Args:
        processes: worker processes of the local pool (1 = in this process); unused with ``scheduler``.
        scheduler: a Dask distributed scheduler address (``tcp://HOST:PORT``) or a ``distributed.Client``:
            the trials run on its workers, which need only this package installed (each trial is a pure
            function of its setup and preset; ``dask[distributed]`` is imported only here).

    Returns:
        ``(kind, setup, result)`` per trial, in plan order whatever ran where or finished first.
    """
    jobs = plan_jobs(plan)
    # Longest jobs first keeps every worker busy until the end.
    order = sorted(range(len(jobs)), key=lambda i: -_cost(jobs[i][1]))
    if scheduler is not None:
        return _run_distributed(jobs, order, scheduler, progress)
    results = []  # type: List[Tuple[str, TrialSetup, TrialResult]]
    if processes <= 1:
        for n, i in enumerate(order):
            results.append(_job(jobs[i]))
            if progress:
                progress(n + 1, len(jobs))
    else:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        with ctx.Pool(processes, initializer=_worker_init) as pool:
            for n, res in enumerate(pool.imap_unordered(_job, [jobs[i] for i in order])):
                results.append(res)
                if progress:
                    progress(n + 1, len(jobs))
    return _in_plan_order(jobs, results)


def _in_plan_order(jobs: Sequence[Tuple[str, TrialSetup, Dict[str, Any]]],
                   results: Sequence[Tuple[str, TrialSetup, TrialResult]]) -> List[Tuple[str, TrialSetup, TrialResult]]:
    rank = {(kind, setup): i for i, (kind, setup, _) in enumerate(jobs)}
    return sorted(results, key=lambda r: rank[(r[0], r[1])])


def _run_distributed(jobs: Sequence[Tuple[str, TrialSetup, Dict[str, Any]]], order: Sequence[int], scheduler: Any,
                     progress: Optional[Callable[[int, int], None]]) -> List[Tuple[str, TrialSetup, TrialResult]]:
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(str(scheduler))
    try:
        client.run(_worker_init)  # one BLAS/OpenMP/torch thread per worker, as in the local pool
        # pure=False: two equal setups (none in a plan) would still be two trials.
        futures = [client.submit(_job, jobs[i], pure=False, priority=len(order) - n) for n, i in enumerate(order)]
        results = []  # type: List[Tuple[str, TrialSetup, TrialResult]]
        for n, fut in enumerate(as_completed(futures)):
            results.append(fut.result())
            if progress:
                progress(n + 1, len(jobs))
    finally:
        if client is not scheduler:
            client.close()
    return _in_plan_order(jobs, results)


def _worker_init() -> None:
    # Large arrays from the heap: Dask's workers start with MALLOC_TRIM_THRESHOLD_ set, which made every
    # image a fresh mmap and a trial 2.5x as slow there as in the pool (lane_following.heap).
    keep_large_allocations_on_the_heap()
    # One BLAS/OpenMP/torch thread per worker: the pool itself uses the cores. OpenCV keeps its pool: one
    # OpenCV thread a worker made the paper grid slower (504 against 418 s with 2 workers on the 2 cores).
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover
        pass


def _cost(setup: TrialSetup) -> float:
    w = 20.0 if setup.algorithm == "deeplsd" else 1.0
    return w * setup.laps * setup.attempts / setup.lane_speed()


# ------------------------------------------------------------------------------------------ tables

def summarize(results: Sequence[Tuple[str, TrialSetup, TrialResult]], plan: StudyPlan) -> Dict[str, Any]:
    table = {}  # type: Dict[str, Dict[str, Any]]
    top = {}  # type: Dict[str, Dict[str, Any]]
    cond = {}  # type: Dict[str, Dict[str, bool]]
    courses = {}  # type: Dict[str, Dict[str, Dict[str, Any]]]
    per_seed = {}  # type: Dict[str, Dict[str, List[Dict[str, Any]]]]
    for kind, setup, res in results:
        alg = setup.row()
        if kind in ("table", "table_seed"):
            d = res.to_dict()
            per_seed.setdefault(alg, {}).setdefault(setup.lane, []).append(dict(d, seed=setup.seed))
            if kind == "table":
                table.setdefault(alg, {})[setup.lane] = d
        elif kind == "top_speed":
            top.setdefault(alg, {}).setdefault(setup.lane, {})[setup.lane_speed()] = res.completed
        elif kind == "course":
            d = res.to_dict()
            courses.setdefault(alg, {})["%s:%s" % (setup.course, setup.lane)] = {
                k: d[k] for k in ("completed", "end_reason", "route", "completion", "distance_m", "speed",
                                  "mean_abs_cte_m", "max_abs_cte_m")}
        else:
            cond.setdefault(alg, {})[setup.conditions[0]] = res.completed
    top_speed = {}  # type: Dict[str, Dict[str, Optional[float]]]
    for alg in plan.algorithms:
        top_speed[alg] = {}
        for lane in plan.lanes:
            ok = dict(top.get(alg, {}).get(lane, {}))
            base = table.get(alg, {}).get(lane)
            if base is not None:  # completed at the paper's speed itself, not at a reduced one
                ok[DEFAULT_SPEED[lane]] = bool(base["completed"]) and abs(
                    base.get("final_speed", base["speed"]) - base["speed"]) <= 1e-9
            best = None
            for v in sorted(ok):  # the highest speed of an unbroken run of successes from the paper's speed
                if ok[v]:
                    best = v
                else:
                    break
            top_speed[alg][lane] = best
    skipped = {c: why for c, why in ((c, course_lanes(c, plan.seed)[1]) for c in plan.courses) if why}
    return {"table": table, "seeds": _seed_stats(per_seed), "top_speed": top_speed, "conditions": cond,
            "courses": courses,
            "courses_skipped": skipped,
            "top_speed_grid": {lane: [v for v in plan.top_speeds.get(lane, ())
                                      if v > DEFAULT_SPEED.get(lane, 0.0) + 1e-9] for lane in plan.lanes},
            "plan": {"algorithms": list(plan.algorithms), "lanes": list(plan.lanes), "laps": plan.laps,
                     "reduce_speed_step": plan.reduce_speed_step, "min_speed": plan.min_speed,
                     "attempts": plan.attempts, "course": plan.course, "seed": plan.seed,
                     "top_speed_laps": plan.top_speed_laps, "condition_laps": plan.condition_laps,
                     "conditions": list(plan.conditions), "courses": list(plan.courses),
                     "seeds": int(plan.seeds),
                     "row_algorithms": {r: plan.algorithm_of(r) for r in plan.algorithms}}}


def _mean_std(values: Sequence[Optional[float]]) -> Optional[Tuple[float, float]]:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return None
    return float(np.mean(vals)), float(np.std(vals))


def _seed_stats(per_seed: Mapping[str, Mapping[str, Sequence[Dict[str, Any]]]]) -> Dict[str, Dict[str, Any]]:
    """Per algorithm and lane, over the seeds of the Table I trials: the attempts distribution (``"failed"``
    for trials that never completed), the completed share, mean and std of lap time and |CTE|."""
    out = {}  # type: Dict[str, Dict[str, Any]]
    for alg, lanes in per_seed.items():
        for lane, rows in lanes.items():
            rows = sorted(rows, key=lambda r: r["seed"])
            dist = {}  # type: Dict[str, int]
            for r in rows:
                key = str(r["attempts"]) if r["completed"] else "failed"
                dist[key] = dist.get(key, 0) + 1
            out.setdefault(alg, {})[lane] = {
                "seeds": [r["seed"] for r in rows], "attempts": dist,
                "completed_share": float(np.mean([bool(r["completed"]) for r in rows])),
                "mean_lap_time_s": _mean_std([r["mean_lap_time_s"] for r in rows]),
                "mean_abs_cte_m": _mean_std([r["mean_abs_cte_m"] for r in rows])}
    return out


def _fmt(v: Any, nd: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return ("%." + str(nd) + "f") % v
    return str(v)


def markdown_report(summary: Dict[str, Any], figures: Sequence[str] = ()) -> str:
    plan = summary["plan"]
    algs, lanes = plan["algorithms"], plan["lanes"]
    out = ["# lane_following study", "",
           "Lock-step simulation of the paper's experiments on `%s` (seed %d): %d laps per trial, up to %d attempts."
           % (plan["course"], plan["seed"], plan["laps"], plan["attempts"]), ""]
    reduce = plan.get("reduce_speed_step") or 0.0
    out += ["## Table I: attempts needed (ours / paper)", ""]
    if reduce > 0:
        out += ["A failed attempt was re-run %.2g m/s slower (not below %.2g m/s), as in the paper; a cell names "
                "the speed that succeeded where it is not the paper's." % (reduce, plan.get("min_speed", 0.5)), ""]
    out += [
            "| lane | " + " | ".join(algs) + " |", "|---|" + "---|" * len(algs)]
    for lane in lanes:
        cells = []
        for a in algs:
            d = summary["table"].get(a, {}).get(lane)
            ours = "-" if d is None else (str(d["attempts"]) if d["completed"] else "failed (%d)" % d["attempts"])
            if d is not None and d["completed"] and d.get("final_speed") is not None \
                    and abs(d["final_speed"] - d["speed"]) > 1e-9:
                ours += " at %g m/s" % d["final_speed"]  # the reduced speed that succeeded
            paper = PAPER_TABLE_I.get(plan.get("row_algorithms", {}).get(a, a), {}).get(lane, "-")
            cells.append("%s / %s" % (ours, paper))
        out.append("| %s | %s |" % (lane, " | ".join(cells)))
    if int(plan.get("seeds", 1)) > 1:
        out += ["", "## Table I over %d seeds (seed %d on): attempts distribution, mean +- std"
                % (plan["seeds"], plan["seed"]), "",
                "| algorithm | lane | attempts needed (count) | completed | mean lap s | mean abs CTE m |",
                "|---|---|---|---|---|---|"]
        for a in algs:
            for lane in lanes:
                st = summary.get("seeds", {}).get(a, {}).get(lane)
                if st is None:
                    continue
                dist = ", ".join("%s: %d" % (k, v) for k, v in sorted(st["attempts"].items()))
                ms = ["-" if v is None else "%.3f +- %.3f" % v for v in (st["mean_lap_time_s"], st["mean_abs_cte_m"])]
                out.append("| %s | %s | %s | %.0f%% | %s | %s |" % (a, lane, dist, 100 * st["completed_share"],
                                                                   ms[0], ms[1]))
    out += ["", "## Trials at the paper's speeds", "",
            "| algorithm | lane | speed m/s | completed | mean lap s | mean abs CTE m | max abs CTE m | "
            "frame ms p50 | frame ms p99 | speed std | yaw-rate std | yaw-rate deriv RMS | counter-steer peaks |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for a in algs:
        for lane in lanes:
            d = summary["table"].get(a, {}).get(lane)
            if d is None:
                continue
            c = d.get("comfort") or {}
            out.append("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
                a, lane, _fmt(d.get("final_speed", d["speed"]), 2), _fmt(d["completed"]), _fmt(d["mean_lap_time_s"], 1),
                _fmt(d["mean_abs_cte_m"], 3), _fmt(d["max_abs_cte_m"], 3), _fmt(d["frame_ms_p50"]),
                _fmt(d["frame_ms_p99"]), _fmt(c.get("speed_std"), 3), _fmt(c.get("yaw_rate_std"), 3),
                _fmt(c.get("yaw_rate_deriv_rms"), 3), _fmt(c.get("counter_steer_peaks"))))
    if any(summary["top_speed_grid"].get(lane) for lane in lanes):
        # Only what was measured: without speeds above the paper's, there is no top-speed sweep to report.
        out += ["", "## Top speed completing %d laps (m/s; grid %s)"
                % (plan["top_speed_laps"], summary["top_speed_grid"]),
                "", "| algorithm | " + " | ".join(lanes) + " |", "|---|" + "---|" * len(lanes)]
        for a in algs:
            out.append("| %s | %s |" % (a, " | ".join(
                _fmt(summary["top_speed"].get(a, {}).get(lane), 1) if summary["top_speed_grid"].get(lane) else "-"
                for lane in lanes)))
        out.append("")
        out.append("Paper (K-Means and DBSCAN): %.1f m/s outer, %.1f m/s inner." % (PAPER_TOP_SPEED["outer"],
                                                                                   PAPER_TOP_SPEED["inner"]))
    if summary["conditions"]:
        conds = plan["conditions"]
        out += ["", "## Adaptability: %d lap(s) completed under each condition" % plan["condition_laps"], "",
                "| algorithm | " + " | ".join(conds) + " | share |", "|---|" + "---|" * (len(conds) + 1)]
        for a in algs:
            row = summary["conditions"].get(a, {})
            share = np.mean([bool(row.get(c)) for c in conds]) if conds else float("nan")
            out.append("| %s | %s | %.0f%% |" % (a, " | ".join(_fmt(row.get(c)) for c in conds), 100 * share))
    if summary.get("courses") or summary.get("courses_skipped"):
        cols = sorted({k for row in summary.get("courses", {}).values() for k in row},
                      key=lambda k: (plan.get("courses", []).index(k.split(":")[0])
                                     if k.split(":")[0] in plan.get("courses", []) else 99, k))
        out += ["", "## Adaptability across courses: %d lap(s) per lane (an open route: to its end), clear conditions"
                % plan["condition_laps"], "",
                "Cells: completed, else the end reason and the share of the laps / route done.", "",
                "| algorithm | " + " | ".join(cols) + " | share |", "|---|" + "---|" * (len(cols) + 1)]
        for a in algs:
            row = summary.get("courses", {}).get(a, {})
            cells = []
            for c in cols:
                d = row.get(c)
                cells.append("-" if d is None else ("yes" if d["completed"] else "%s %.0f%%" % (
                    d["end_reason"], 100 * d["completion"])))
            share = np.mean([bool(row.get(c, {}).get("completed")) for c in cols]) if cols else float("nan")
            out.append("| %s | %s | %.0f%% |" % (a, " | ".join(cells), 100 * share))
        for c, why in sorted(summary.get("courses_skipped", {}).items()):
            out.append("")
            out.append("Course `%s` skipped: %s" % (c, why))
    if figures:
        out += ["", "## Figures", ""] + ["![%s](%s)" % (os.path.basename(f), os.path.basename(f)) for f in figures]
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------------------------ plots

def _one_lap(sig: Mapping[str, np.ndarray], lap_times: Sequence[float]) -> Tuple[float, float]:
    """Window of the second lap (the first includes the start), else the run."""
    t = sig["t"]
    if len(lap_times) >= 2:
        t0 = float(t[0]) + float(lap_times[0])
        return t0, t0 + float(lap_times[1])
    return float(t[0]), float(t[-1])


def write_figures(results: Sequence[Tuple[str, TrialSetup, TrialResult]], out_dir: str) -> List[str]:
    """Fig. 11 (speed + acceleration over one lap) and Fig. 12 (yaw rate over one lap), per lane."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []  # type: List[str]
    by_lane = {}  # type: Dict[str, List[Tuple[str, TrialResult]]]
    for kind, setup, res in results:
        if kind == "table" and res.final.signals:
            by_lane.setdefault(res.lane, []).append((setup.row(), res))
    for lane, runs in sorted(by_lane.items()):
        runs.sort(key=lambda lr: lr[0])
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        fig2, ax2 = plt.subplots(1, 1, figsize=(9, 3.8))
        for row, r in runs:
            sig = r.final.signals
            t0, t1 = _one_lap(sig, r.final.lap_times_s)
            gps_speed = _gps_speed(sig["gps"])
            if gps_speed is not None:
                tv, v = gps_speed
                m = (tv >= t0) & (tv <= t1)
                axes[0].plot(tv[m] - t0, v[m], label=row, lw=1.2)
                if m.sum() > 2:
                    a = np.diff(v[m]) / np.maximum(np.diff(tv[m]), 1e-6)
                    axes[1].plot(tv[m][:-1] - t0, a, lw=0.9, label=row)
            ti, wz = sig["imu_t"], sig["imu_wz"]
            m = (ti >= t0) & (ti <= t1)
            ax2.plot(ti[m] - t0, wz[m], lw=0.8, label=row)
        axes[0].axhline(DEFAULT_SPEED[lane], color="k", ls=":", lw=0.8)
        axes[0].set_ylabel("speed (m/s, GPS)")
        axes[1].set_ylabel("acceleration (m/s$^2$)")
        axes[1].set_xlabel("time in lap (s)")
        axes[0].legend(ncol=5, fontsize=8)
        axes[0].set_title("Speed and acceleration over one lap, %s lane (cf. paper Fig. 11)" % lane)
        fig.tight_layout()
        p = os.path.join(out_dir, "fig11_speed_accel_%s.png" % lane)
        fig.savefig(p, dpi=110)
        paths.append(p)
        ax2.set_ylabel("yaw rate (rad/s, IMU)")
        ax2.set_xlabel("time in lap (s)")
        ax2.legend(ncol=5, fontsize=8)
        ax2.set_title("Yaw rate over one lap, %s lane (cf. paper Fig. 12)" % lane)
        fig2.tight_layout()
        p = os.path.join(out_dir, "fig12_yaw_rate_%s.png" % lane)
        fig2.savefig(p, dpi=110)
        paths.append(p)
        plt.close(fig)
        plt.close(fig2)
    return paths


def _gps_speed(gps: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Paper eq. 2: v_i = d_i / (t_i - t_{i-1}) with haversine distances."""
    if gps.shape[0] < 3:
        return None
    from lane_following.evaluation.signals import speed_from_fixes

    return speed_from_fixes(gps[:, 0], gps[:, 1], gps[:, 2])


def write_course_figure(summary: Mapping[str, Any], out_dir: str) -> List[str]:
    """The course axis as a picture: share of the laps / route done, algorithm x course lane."""
    rows = summary.get("courses") or {}
    if not rows:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algs = [a for a in summary["plan"]["algorithms"] if a in rows]
    cols = sorted({k for r in rows.values() for k in r})
    grid = np.array([[rows[a].get(c, {}).get("completion", np.nan) for c in cols] for a in algs], float)
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(cols), 1.2 + 0.5 * len(algs)))
    im = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(cols)))
    ax.set_xticklabels(cols, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(algs)))
    ax.set_yticklabels(algs)
    for i in range(len(algs)):
        for j in range(len(cols)):
            if math.isfinite(grid[i, j]):
                ax.text(j, i, "%.0f" % (100 * grid[i, j]), ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, label="share done")
    ax.set_title("Adaptability across courses (share of the laps / route done)")
    fig.tight_layout()
    path = os.path.join(out_dir, "courses.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def write_report(results: Sequence[Tuple[str, TrialSetup, TrialResult]], plan: StudyPlan, out_dir: str) -> str:
    os.makedirs(out_dir, exist_ok=True)
    summary = summarize(results, plan)
    figures = write_figures(results, out_dir) + write_course_figure(summary, out_dir)
    with open(os.path.join(out_dir, "study.json"), "w") as fh:
        json.dump(summary, fh, indent=1, default=float)
    path = os.path.join(out_dir, "report.md")
    with open(path, "w") as fh:
        fh.write(markdown_report(summary, figures))
    return path
