"""``lanefollow bench-dashboard``: what the dashboard costs, and how fast a slider change is confirmed.

Starts ``lane_following.launch dashboard:=true`` (the simulator loop) on a private ROS master and a free
dashboard port, then measures the dashboard process's CPU (utime + stime from /proc, % of one core):

1. with no browser connected;
2. with one headless Chromium (Debian's, through selenium) watching ``/image_raw`` at the dashboard's 10 fps
   plus the plots and status strip;

and the slider-to-accepted latency as the page measures it (request sent -> accepted value shown), moving
a slider by one step with the keyboard and waiting for each confirmation, for a controller parameter and a
preprocessor one. Prints a table with the load average beside each figure (a benchmark: nothing is
asserted).
"""
from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional
from xmlrpc.client import ServerProxy

from lane_following.cli.argtypes import positive_float, positive_int


def register(sub: Any) -> None:
    p = sub.add_parser("bench-dashboard", help="dashboard CPU (no browser, one browser at 10 fps) and slider latency",
                       description=__doc__.split("\n\n", 1)[1] if __doc__ else None)
    p.add_argument("--duration", type=positive_float, default=20.0, help="s of CPU measured per phase (default 20)")
    p.add_argument("--moves", type=positive_int, default=10, help="slider moves per parameter (default 10)")
    p.add_argument("--timeout", type=positive_float, default=120.0, help="s to wait for the stack to come up")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=run)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ticks(pid: int) -> int:
    with open("/proc/%d/stat" % pid) as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def _cpu(pid: int, seconds: float) -> Dict[str, Any]:
    hz = os.sysconf("SC_CLK_TCK")
    t0, c0, load0 = time.monotonic(), _ticks(pid), os.getloadavg()[0]
    time.sleep(seconds)
    t1, c1 = time.monotonic(), _ticks(pid)
    return {"cpu_pct": 100.0 * (c1 - c0) / hz / (t1 - t0), "load_start": load0, "load_end": os.getloadavg()[0]}


def _wait(cond: Any, timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            v = cond()
        except Exception:  # noqa: BLE001 - not up yet
            v = None
        if v:
            return v
        time.sleep(0.2)
    raise RuntimeError("timed out waiting for %s" % what)


def _browser() -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1500,1000"):
        opts.add_argument(arg)
    opts.binary_location = "/usr/bin/chromium"
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)


def _slider_latencies(driver: Any, node: str, name: str, moves: int) -> List[float]:
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    Select(driver.find_element("id", "node-select")).select_by_value(node)
    _wait(lambda: driver.execute_script("return document.querySelector('#params .param').dataset.node") == node,
          30, node)
    slider = driver.find_element("css selector", "#params .param[data-name='%s'] input[type=range]" % name)
    driver.execute_script("arguments[0].focus()", slider)
    out = []
    for i in range(moves):
        n0 = driver.execute_script("return window.dashboardState.latencies.length")
        slider.send_keys(Keys.ARROW_RIGHT if i % 2 == 0 else Keys.ARROW_LEFT)
        _wait(lambda n0=n0: driver.execute_script("return window.dashboardState.latencies.length") > n0
              and driver.execute_script("return window.dashboardState.pending") == 0, 60, "the accepted value")
        last = driver.execute_script("return window.dashboardState.latencies.slice(-1)[0]")
        if last["ok"]:
            out.append(float(last["ms"]))
        time.sleep(0.3)
    return out


def _stats(values: List[float]) -> Optional[Dict[str, float]]:
    if not values:
        return None
    s = sorted(values)
    return {"n": len(s), "p50_ms": statistics.median(s), "max_ms": s[-1]}


def run(args: Any) -> int:
    master, web = _free_port(), _free_port()
    env = dict(os.environ, ROS_MASTER_URI="http://localhost:%d" % master)
    os.makedirs("out/bench_dashboard", exist_ok=True)
    log = open("out/bench_dashboard/roslaunch.log", "w")
    launch = subprocess.Popen(["roslaunch", "-p", str(master), "lane_following", "lane_following.launch",
                               "dashboard:=true", "dashboard_port:=%d" % web], env=env, stdout=log,
                              stderr=subprocess.STDOUT, start_new_session=True)
    results: Dict[str, Any] = {}
    driver = None
    try:
        master_api = ServerProxy(env["ROS_MASTER_URI"])  # the master's XML-RPC API (the CLI imports no ROS)
        pid = _wait(lambda: ServerProxy(master_api.lookupNode("/bench_dashboard", "/dashboard")[2]).getPid(
            "/bench_dashboard")[2], args.timeout, "the dashboard node")
        url = "http://127.0.0.1:%d/" % web
        _wait(lambda: len(json.loads(subprocess.run(["curl", "-s", url + "api/servers"], capture_output=True,
                                                      text=True).stdout)["servers"]) >= 4, args.timeout, "4 servers")
        time.sleep(3.0)
        results["no_browser"] = _cpu(pid, args.duration)
        driver = _browser()
        driver.get(url)
        _wait(lambda: "/image_raw" in driver.execute_script("return window.dashboardState.images"), 60, "images")
        driver.execute_script("window.dashboardWatch(0, '/image_raw')")
        _wait(lambda: driver.execute_script("return window.dashboardState.frames[0]") > 5, 60, "frames")
        f0 = driver.execute_script("return window.dashboardState.frames[0]")
        results["one_browser"] = _cpu(pid, args.duration)
        f1 = driver.execute_script("return window.dashboardState.frames[0]")
        results["one_browser"]["frames_per_s"] = (f1 - f0) / args.duration
        load0 = os.getloadavg()[0]
        results["slider_vehicle_controller"] = _stats(
            _slider_latencies(driver, "/vehicle_controller", "sensitivity", args.moves))
        results["slider_preprocessor"] = _stats(_slider_latencies(driver, "/preprocessor", "threshold_lower",
                                                                  args.moves))
        results["slider_load"] = [load0, os.getloadavg()[0]]
    finally:
        if driver is not None:
            driver.quit()
        try:
            os.killpg(launch.pid, 2)
            launch.wait(timeout=30)
        except Exception:  # noqa: BLE001 - already gone
            pass
        log.close()
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print("| dashboard | CPU (% of one core) | load average (start -> end) |")
    print("|---|---:|---|")
    for key, label in (("no_browser", "no browser"), ("one_browser", "one browser, /image_raw at 10 fps + plots")):
        r = results[key]
        extra = " (%.1f frames/s shown)" % r["frames_per_s"] if "frames_per_s" in r else ""
        print("| %s%s | %.1f | %.1f -> %.1f |" % (label, extra, r["cpu_pct"], r["load_start"], r["load_end"]))
    print()
    print("| slider -> accepted value shown | moves | p50 ms | max ms | load average |")
    print("|---|---:|---:|---:|---|")
    for key, label in (("slider_vehicle_controller", "/vehicle_controller sensitivity"),
                       ("slider_preprocessor", "/preprocessor threshold_lower")):
        r = results[key]
        if r is None:
            print("| %s | 0 | - | - | |" % label)
            continue
        print("| %s | %d | %.0f | %.0f | %.1f -> %.1f |" % (label, r["n"], r["p50_ms"], r["max_ms"],
                                                            results["slider_load"][0], results["slider_load"][1]))
    sys.stdout.flush()
    return 0
