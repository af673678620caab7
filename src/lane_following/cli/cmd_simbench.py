"""``lanefollow bench-sim``: lock-step simulation speed (x real time), without detectors.

The simulator (``lane_following.sim.world``) must run much faster than real time for trials and studies to
be cheap.  This benchmark drives a lap with a pure-pursuit driver that reads the ground truth (it stands in
for detector + controller and costs almost nothing), once with physics and sensors only and once also
rendering camera frames at ``camera_rate`` of simulation time, and prints per-step and per-frame times.
"""
from __future__ import annotations

import json
import math
import time
import types
from typing import Any, Dict, List, Optional

import numpy as np

from lane_following.cli.argtypes import cfg_float, positive_float
from lane_following.sim.geometry import Lane, stadium_centerline
from lane_following.sim.world import LANES, Simulator, SimulatorConfig, make_course


# m/s: the controller's cfg range of speed, 0 excluded (the vehicle must move)
SPEED = cfg_float("lane_following.control.controller:VehicleControllerConfig", "speed", lo_open=True)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bench-sim", help="lock-step simulator speed (x real time), with and without rendering",
        description="Runs the lock-step simulator (vehicle, DBW emulation, IMU/GPS, ground truth) on a course "
                    "with a pure-pursuit driver on the ground truth (no detector), once without and once with "
                    "camera rendering at camera_rate, and prints simulated seconds per wall second plus p50/p99 "
                    "step and render times. Timings depend on the machine and its load.")
    p.add_argument("--seconds", type=positive_float, default=30.0, metavar="S",
                   help="simulated seconds per mode (default 30)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--course", default=None, metavar="SPEC",
                   help="course: 'lot_h_replica', a course YAML, or 'stadium' (built-in, no ground image; "
                        "rendering skipped); default: the cfg's course")
    p.add_argument("--lane", choices=LANES, default="outer", help="lane to drive (default outer)")
    p.add_argument("--speed", type=SPEED, default=None, metavar="V",
                   help="set speed in m/s (default: the paper's 2.0 outer / 1.5 inner)")
    p.add_argument("--rate", type=cfg_float(SimulatorConfig, "sim_rate"), default=None, metavar="HZ",
                   help="physics steps per simulated second (default: the cfg's sim_rate, 100)")
    p.add_argument("--conditions", default="", metavar="NAMES",
                   help="comma-separated conditions applied when rendering (e.g. puddles,sun_glare)")
    p.add_argument("--no-render", action="store_true", help="skip the rendering mode")
    p.set_defaults(func=run)


def _stadium() -> Any:
    lanes = {"outer": Lane("outer", stadium_centerline(30.0, 10.0, "ccw"), "ccw"),
             "inner": Lane("inner", stadium_centerline(30.0, 7.0, "cw"), "cw")}
    return types.SimpleNamespace(name="stadium", lanes=lanes, start={"outer": 0.0, "inner": 0.0}, ground=None)


def _drive(sim: Simulator, lookahead: float, speed: float) -> None:
    """Benchmark driver: pure pursuit to the lane centre ``lookahead`` ahead (reads the truth)."""
    st, cfg = sim.state, sim.config
    gx, gy, _ = sim.lane.pose_at(sim.truth.s + lookahead)
    alpha = math.atan2(gy - st.y, gx - st.x) - st.yaw
    delta = math.atan2(2.0 * cfg.wheelbase * math.sin(alpha), math.hypot(gx - st.x, gy - st.y))
    sim.apply_steering_cmd(delta * cfg.steering_ratio, 0.0, True)
    sim.apply_ulc_cmd(speed)


def _pct(values: List[float], q: float) -> Optional[float]:
    return float(np.percentile(values, q)) if values else None


def bench(sim: Simulator, seconds: float, dt: float, speed: float, render: bool) -> Dict[str, Any]:
    """Run one mode; returns timings (wall s, x real time, step/render percentiles) and the outcome."""
    sim.reset()
    sim.enable()
    steps: List[float] = []
    frames: List[float] = []
    n = int(math.ceil(seconds / dt - 1e-9))
    clock = time.perf_counter
    t_start = clock()
    for _ in range(n):
        _drive(sim, 3.0, speed)
        t0 = clock()
        sim.step(dt)
        t1 = clock()
        steps.append(t1 - t0)
        if render and sim.frame_due:
            sim.render()
            frames.append(clock() - t1)
        sim.imu()
        sim.gps()
    wall = clock() - t_start
    tr = sim.truth
    return {"mode": "physics + render" if render else "physics only",
            "sim_s": round(sim.t, 3), "wall_s": round(wall, 3), "x_real_time": round(sim.t / wall, 1),
            "steps": n, "step_p50_us": round(_pct(steps, 50) * 1e6, 1), "step_p99_us": round(_pct(steps, 99) * 1e6, 1),
            "frames": len(frames),
            "render_p50_ms": None if not frames else round(_pct(frames, 50) * 1e3, 2),
            "render_p99_ms": None if not frames else round(_pct(frames, 99) * 1e3, 2),
            "laps": tr.laps, "departures": tr.departures, "distance_m": round(tr.distance, 2)}


def _table(rows: List[Dict[str, Any]]) -> str:
    cols = ("mode", "sim_s", "wall_s", "x_real_time", "steps", "step_p50_us", "step_p99_us", "frames",
            "render_p50_ms", "render_p99_ms", "laps", "departures")
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" if c == "mode" else "---:" for c in cols) + "|"]
    for r in rows:
        lines.append("| " + " | ".join("-" if r.get(c) is None else str(r.get(c)) for c in cols) + " |")
    return "\n".join(lines)


def run(args) -> int:
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
        raise ValueError("--seconds must be within (0, 3600], got %r" % args.seconds)
    cfg = SimulatorConfig(lane=args.lane, conditions=args.conditions)
    rate = cfg.sim_rate if args.rate is None else float(args.rate)
    if not (math.isfinite(rate) and 1.0 <= rate <= 10000.0):
        raise ValueError("--rate must be within [1, 10000] Hz, got %r" % args.rate)
    speed = (2.0 if args.lane == "outer" else 1.5) if args.speed is None else float(args.speed)
    if not (math.isfinite(speed) and 0 <= speed <= cfg.max_speed):
        raise ValueError("--speed must be within [0, %g] m/s, got %r" % (cfg.max_speed, args.speed))
    spec = cfg.course if args.course is None else args.course
    t0 = time.perf_counter()
    course = _stadium() if spec == "stadium" else make_course(spec, seed=cfg.seed)
    build_s = time.perf_counter() - t0
    sim = Simulator(course, lane=args.lane, config=cfg)
    rows = [bench(sim, args.seconds, 1.0 / rate, speed, render=False)]
    can_render = getattr(course, "ground", None) is not None
    if can_render and not args.no_render:
        rows.append(bench(sim, args.seconds, 1.0 / rate, speed, render=True))
    out = {"course": getattr(course, "name", spec), "lane": args.lane, "lap_m": round(sim.lane.length_m, 2),
           "conditions": list(sim.condition_names),
           "speed_mps": speed, "sim_rate_hz": rate, "camera_rate_hz": cfg.camera_rate,
           "course_build_s": round(build_s, 3), "modes": rows}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print("bench-sim: course %s, lane %s (%.2f m), %.2f m/s, %g Hz physics, %g Hz camera, conditions %s, "
              "course built in %.2f s" % (out["course"], args.lane, out["lap_m"], speed, rate, cfg.camera_rate,
                                         ",".join(sim.condition_names) or "clear", build_s))
        print(_table(rows))
        if not can_render:
            print("(no ground image: rendering skipped)")
    return 0
