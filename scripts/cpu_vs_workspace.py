#!/usr/bin/env python3
"""CPU per node at a 30 Hz camera, two built checkouts launched alternately (and, optionally, py-spy profiles).

Each run is ``roslaunch lane_following latency.launch phase:=step`` (the probe's 30 Hz camera ->
preprocessor -> lane_detector -> vehicle_controller, no simulator) on a private master, under the
workspace of one checkout; the probe reports each node's CPU share from ``/proc``. Rounds alternate the
order (before, after / after, before) so that drifting machine load hits both alike.

    git archive main | tar -x -C /tmp/before && ln -s $PWD/.venv /tmp/before/.venv && \\
        (cd /tmp/before && bash scripts/setup.sh)
    .venv/bin/python scripts/cpu_vs_workspace.py --before /tmp/before --after . --rounds 4 --out out/cpu
    .venv/bin/python scripts/cpu_vs_workspace.py --before /tmp/before --after . --rounds 1 --py-spy 15 --out out/prof

With ``--py-spy S`` the first round records each node for S s with ``py-spy record -r 200 -f raw``
(``OUT/<tag>_<algorithm>_<node>.txt``, collapsed stacks; py-spy is pinned in requirements.txt).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from typing import Any, Dict

NODES = ("preprocessor", "lane_detector", "vehicle_controller")


def _free_port() -> int:
    s = socket.socket()
    s.bind(("", 0))
    port = s.getsockname()[1]
    s.close()
    return int(port)


def _env(repo: str) -> Dict[str, str]:
    out = subprocess.run(["bash", "-c", "source %s/.ws/devel/setup.bash && export PATH=%s/.venv/bin:$PATH && env -0"
                          % (repo, repo)], capture_output=True, check=True).stdout
    return dict(kv.split("=", 1) for kv in out.decode().split("\0") if "=" in kv)


def _node_pids(launch_pid: int) -> Dict[str, int]:
    out = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(launch_pid)], capture_output=True, text=True).stdout
    pids = {}
    for line in out.splitlines():
        pid, cmd = line.strip().split(None, 1)
        for n in NODES:
            if "__name:=%s" % n in cmd:
                pids[n] = int(pid)
    return pids


def run_once(repo: str, algo: str, tag: str, out: str, steps: int, py_spy_s: int) -> Dict[str, Any]:
    env = _env(repo)
    port = _free_port()
    env["ROS_MASTER_URI"] = "http://localhost:%d" % port
    result = os.path.join(out, "%s_%s.json" % (tag, algo))
    if os.path.exists(result):
        os.remove(result)
    with open(os.path.join(out, "%s_%s.log" % (tag, algo)), "w") as log:
        launch = subprocess.Popen(["roslaunch", "-p", str(port), "lane_following", "latency.launch", "phase:=step",
                                   "lane_detector:=" + algo, "steps:=%d" % steps, "output:=" + result],
                                  env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        spies = []
        try:
            if py_spy_s > 0:
                t0, pids = time.time(), {}  # type: float, Dict[str, int]
                while len(pids) < len(NODES) and time.time() - t0 < 60:
                    time.sleep(1.0)
                    pids = _node_pids(launch.pid)
                time.sleep(8.0)  # start-up and the probe's first settling
                for node, pid in pids.items():
                    spies.append(subprocess.Popen(
                        [os.path.join(os.path.dirname(sys.executable), "py-spy"), "record", "-p", str(pid), "-d",
                         str(py_spy_s), "-r", "200", "--nonblocking", "-f", "raw", "-o",
                         os.path.join(out, "%s_%s_%s.txt" % (tag, algo, node))],
                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            launch.wait(timeout=600)
        finally:
            for spy in spies:
                spy.wait(timeout=120)
            if launch.poll() is None:
                os.killpg(launch.pid, signal.SIGINT)
                launch.wait(timeout=60)
    if not os.path.isfile(result):
        return {"error": "no result (see the log)"}
    with open(result) as fh:
        return json.load(fh)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="checkout with a built .ws and a .venv")
    ap.add_argument("--after", required=True, help="checkout with a built .ws and a .venv")
    ap.add_argument("--algorithms", nargs="+", default=["dbscan", "kmeans"])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--py-spy", type=int, default=0, metavar="S", help="profile each node for S s in round 0")
    ap.add_argument("--out", default="out/cpu")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    repos = {"before": os.path.abspath(args.before), "after": os.path.abspath(args.after)}
    print("%-6s %-8s %-16s %-22s %6s %-20s %6s %8s %8s %s" % (
        "round", "tag", "algorithm", "cpu % pre/det/ctrl", "sum %", "cpu ms/frame", "cam Hz", "step p50",
        "step max", "load"))
    for r in range(args.rounds):
        for algo in args.algorithms:
            for tag in (("before", "after") if r % 2 == 0 else ("after", "before")):
                res = run_once(repos[tag], algo, tag, args.out, args.steps, args.py_spy if r == 0 else 0)
                if "error" in res:
                    print("%-6d %-8s %-16s %s" % (r, tag, algo, res["error"]), flush=True)
                    continue
                cpu, st = res.get("cpu_percent") or {}, res.get("step_ms") or {}
                per_frame = res.get("cpu_ms_per_frame") or {}  # absent in a checkout before the probe gave it
                if not per_frame and res.get("rate_hz"):
                    per_frame = {n: v * 10.0 / res["rate_hz"] for n, v in cpu.items()}  # assumes the full rate
                print("%-6d %-8s %-16s %-22s %6.1f %-20s %6s %8s %8s %s" % (
                    r, tag, algo, " / ".join("%.1f" % cpu.get(n, float("nan")) for n in NODES),
                    sum(cpu.get(n, float("nan")) for n in NODES),
                    " / ".join("%.2f" % per_frame.get(n, float("nan")) for n in NODES),
                    "%.1f" % res["camera_hz"] if "camera_hz" in res else "-",
                    "%.1f" % st["p50"] if st.get("p50") is not None else "-",
                    "%.1f" % st["max"] if st.get("max") is not None else "-",
                    "/".join("%.2f" % v for v in res.get("loadavg_start", []))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
