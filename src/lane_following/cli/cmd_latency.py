"""``lanefollow bench-latency``: end-to-end latency and CPU use of the ROS stack, per algorithm.

For each algorithm, two runs of ``launch/latency.launch`` on a private ROS master (node ``latency_probe``
documents the methods):

* ``loop``: the closed loop with the simulator's 30 Hz camera: camera header stamp -> SteeringCmd, p50 / p99
  (LaneCenter paired with the first SteeringCmd after it), and each node's CPU use;
* ``step``: a black-box step response without stamps: the probe publishes frames with the lane centre left,
  then right, of the image centre and times until the SteeringCmd changes sign (p50 / max over ``--steps``).

``--layout fused`` (or ``both``, side by side) runs the preprocessor and the detector in one process (node
``lane_pipeline``, ``lane_following.launch fused:=true``); its rows are labelled ``ALGORITHM [fused]`` and the
preprocessor's CPU is inside the detector's.

The target for the classical detectors is step p50 <= 8 ms and max <= 20 ms.  The machine's load average is
printed with the tables: numbers from a loaded machine are worse than the code.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Dict, List

from lane_following.cli.argtypes import positive_float, positive_int

CLASSICAL = ("largest_contour", "lsrl", "kmeans", "dbscan")
ALGORITHMS = CLASSICAL + ("deeplsd", "birdseye_track")
TARGET_P50_MS = 8.0  # step response of the classical detectors
TARGET_MAX_MS = 20.0
FUSED = " [fused]"  # row label suffix of a fused-layout run
LAYOUTS = {"nodes": (False,), "fused": (True,), "both": (False, True)}


def register(sub: Any) -> None:
    p = sub.add_parser("bench-latency", help="end-to-end latency (camera -> SteeringCmd) and CPU per node, ROS mode",
                       description="Runs launch/latency.launch per algorithm on a private ROS master: the closed loop "
                                   "with the simulator (stamp-based latency camera -> SteeringCmd, CPU per node at a "
                                   "30 Hz camera) and a black-box step response (frames published by the probe, "
                                   "time until the SteeringCmd changes sign). Prints a table per algorithm.")
    p.add_argument("--algorithms", nargs="+", default=list(CLASSICAL), choices=ALGORITHMS)
    p.add_argument("--steps", type=positive_int, default=10, help="steps of the step response (default 10)")
    p.add_argument("--duration", type=positive_float, default=10.0, help="s of closed loop measured (default 10)")
    p.add_argument("--phases", nargs="+", default=["loop", "step"], choices=["loop", "step"])
    p.add_argument("--out", default="out/latency", help="folder for the JSON results and the roslaunch logs")
    p.add_argument("--timeout", type=positive_float, default=180.0, help="s per roslaunch run before giving up")
    p.add_argument("--layout", choices=sorted(LAYOUTS), default="nodes",
                   help="nodes: preprocessor and detector as two nodes (default); fused: in one process "
                        "(lane_pipeline, fused:=true); both: each algorithm both ways, side by side")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=run_bench_latency)


def _run_phase(algorithm: str, phase: str, args: argparse.Namespace, out_dir: str, fused: bool = False
               ) -> Dict[str, Any]:
    from lane_following.evaluation.processes import ManagedProcess, free_port, master_uri, ros_environment

    port = free_port()
    env = ros_environment()
    env["ROS_MASTER_URI"] = master_uri(port)
    name = algorithm + ("_fused" if fused else "")
    result_path = os.path.join(out_dir, "%s_%s.json" % (name, phase))
    if os.path.exists(result_path):
        os.remove(result_path)
    argv = ["roslaunch", "-p", str(port), "lane_following", "latency.launch", "phase:=" + phase,
            "lane_detector:=" + algorithm, "steps:=%d" % args.steps, "duration:=%r" % float(args.duration),
            "output:=" + result_path, "fused:=%s" % ("true" if fused else "false")]
    proc = ManagedProcess("roslaunch", argv, env, log_path=os.path.join(out_dir, "%s_%s.log" % (name, phase)))
    try:
        code = proc.wait(args.timeout)
    finally:
        proc.stop()  # a finished launch is only reaped; an unfinished one (timeout, Ctrl-C) is shut down
    if not os.path.isfile(result_path):
        return {"mode": phase, "error": "no result (roslaunch %s); log %s ends:\n%s"
                % ("timed out" if code is None else "exit %d" % code, proc.log_path, proc.log_tail(1500))}
    with open(result_path) as fh:
        return json.load(fh)


def _f(v: Any, fmt: str = "%.1f") -> str:
    return "-" if v is None else fmt % v


def _table(rows: List[List[str]], header: List[str]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def _verdict(algorithm: str, step: Dict[str, Any]) -> str:
    s = step.get("step_ms") or {}
    if s.get("p50") is None:
        return "-"
    if algorithm.replace(FUSED, "") not in CLASSICAL:
        return "n/a"
    if step.get("missed"):
        return "no response"
    return "ok" if s["p50"] <= TARGET_P50_MS and s["max"] <= TARGET_MAX_MS else "over"


def format_tables(results: Dict[str, Dict[str, Dict[str, Any]]]) -> str:
    """The latency table and the CPU table (one row per algorithm)."""
    lat_rows, cpu_rows, errors, stage_rows = [], [], [], []
    nodes = ["simulator", "preprocessor", "lane_detector", "vehicle_controller"]
    for algo, phases in results.items():
        loop, step = phases.get("loop", {}), phases.get("step", {})
        for ph, r in phases.items():
            if "error" in r:
                errors.append("%s %s: %s" % (algo, ph, r["error"]))
        e2e, lc, ctrl = loop.get("e2e_ms") or {}, loop.get("lane_center_ms") or {}, loop.get("controller_ms") or {}
        st, fl = step.get("step_ms") or {}, step.get("frame_to_lane_center_ms") or {}
        lat_rows.append([algo, _f(e2e.get("p50")), _f(e2e.get("p99")), _f(lc.get("p50")), _f(lc.get("p99")),
                         _f(ctrl.get("p50"), "%.2f"), _f(loop.get("lane_center_hz")),
                         _f(st.get("p50")), _f(st.get("max")), _f(fl.get("p50")),
                         "%s/%s" % (step.get("responded", "-"), step.get("steps", "-")), _verdict(algo, step)])
        cpu = loop.get("cpu_percent") or {}
        cpu_s = step.get("cpu_percent") or {}
        per_frame = step.get("cpu_ms_per_frame") or {}
        # Fused: the preprocessor runs inside the lane_detector process (its column stays empty).
        measured = nodes[2:] if algo.endswith(FUSED) else nodes[1:]
        total = sum(cpu_s[n] for n in measured) if all(n in cpu_s for n in measured) else None
        cpu_rows.append([algo] + [_f(cpu.get(n), "%.0f") for n in nodes]
                        + [_f(cpu_s.get(n), "%.1f") for n in nodes[1:]] + [_f(total, "%.1f")]
                        + ["/".join(_f(per_frame.get(n), "%.2f") for n in nodes[1:]) if per_frame else "-",
                           _f(step.get("camera_hz"))])
        for ph in ("loop", "step"):
            st_split = (phases.get(ph) or {}).get("fused_stages")
            node_cpu = ((phases.get(ph) or {}).get("cpu_percent") or {}).get("lane_detector")
            if st_split:
                pre, det = st_split.get("preprocess_percent"), st_split.get("detect_percent")
                rest = node_cpu - pre - det if None not in (node_cpu, pre, det) else None
                stage_rows.append([algo, ph, _f(pre, "%.1f"), _f(det, "%.1f"), _f(rest, "%.1f"),
                                   "%s/%s" % (_f(st_split.get("preprocess_ms_per_frame"), "%.2f"),
                                              _f(st_split.get("detect_ms_per_frame"), "%.2f"))])
    out = ["End-to-end latency (ms). loop: simulator camera 30 Hz, stamp-based; step: black-box, no stamps",
           _table(lat_rows, ["algorithm", "e2e_p50", "e2e_p99", "cam->lc_p50", "cam->lc_p99", "lc->cmd_p50",
                             "lc_hz", "step_p50", "step_max", "step->lc_p50", "steps",
                             "target(p50<=%g,max<=%g)" % (TARGET_P50_MS, TARGET_MAX_MS)]),
           "",
           "CPU per node (% of one core; loop = with the simulator at 30 Hz, step = probe camera at 30 Hz; "
           "step:ms/frame = CPU ms per camera frame, pre/det/ctrl; cam_hz = frames the probe got out)",
           _table(cpu_rows, ["algorithm", "sim", "pre", "det", "ctrl", "step:pre", "step:det", "step:ctrl",
                             "step:sum", "step:ms/frame", "cam_hz"])]
    if stage_rows:
        out += ["", "Fused node split (% of one core; pre = from the image callback's start to the mask, det = the "
                "detector and its publishing, rest = the node's other CPU: rospy's receive of the camera frame, "
                "other threads)",
                _table(stage_rows, ["algorithm", "phase", "pre", "det", "rest", "ms/frame pre/det"])]
    if errors:
        out += ["", "errors:"] + ["  " + e for e in errors]
    return "\n".join(out)


def run_bench_latency(args: argparse.Namespace) -> int:
    if args.steps < 1 or not args.duration > 0 or not args.timeout > 0:
        raise ValueError("--steps must be >= 1 and --duration, --timeout > 0")
    out_dir = os.path.abspath(args.out)
    os.makedirs(out_dir, exist_ok=True)
    load0 = os.getloadavg()
    t0 = time.time()
    results: Dict[str, Dict[str, Dict[str, Any]]] = {}
    for algo in args.algorithms:
        for fused in LAYOUTS[args.layout]:
            label = algo + (FUSED if fused else "")
            results[label] = {}
            for phase in args.phases:
                if not args.json:
                    print("bench-latency: %s %s ..." % (label, phase), file=sys.stderr)
                results[label][phase] = _run_phase(algo, phase, args, out_dir, fused)
    load1 = os.getloadavg()
    summary: Dict[str, Any] = {"results": results, "loadavg_start": [round(v, 2) for v in load0],
                               "loadavg_end": [round(v, 2) for v in load1], "cpu_count": os.cpu_count(),
                               "wall_s": round(time.time() - t0, 1), "command": " ".join(sys.argv)}
    with open(os.path.join(out_dir, "latency.json"), "w") as fh:
        json.dump(summary, fh, indent=1)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(format_tables(results))
        print("\nload average (1/5/15 min) %s -> %s on %s CPUs; %.0f s; results in %s"
              % ("/".join("%.2f" % v for v in load0), "/".join("%.2f" % v for v in load1), os.cpu_count(),
                 time.time() - t0, out_dir))
    failed = any("error" in r for phases in results.values() for r in phases.values())
    return 1 if failed else 0

