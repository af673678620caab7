"""``lanefollow course info|extract|from-waypoints|draw`` and ``lanefollow bench-render``: courses and rendering.

- ``course info``: lap length, minimum radius and driving direction of each lane of a course (default: the
  embedded Lot H replica; paper sections III-A and VIII quote 97.54 m / 78.67 m and a 4 m sharp turn).
- ``course extract``: lane centrelines from a Gazelle-Sim map image: Lot H's three nested loops
  (``lane_following.sim.extract``), or any painted network (``lane_following.sim.network``).
- ``course from-waypoints``: a course along x/y waypoints (CSV or YAML), written as a Gazelle-Sim map + lanes.
- ``course draw``: a procedural family (``lane_following.sim.road``) written the same way.
- ``bench-render``: p50/p99 milliseconds per camera frame, plain and under each condition.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from typing import Any, Dict, List, Optional

import numpy as np

from lane_following.cli.argtypes import existing_dir, existing_file, finite_float, positive_int, seed_int


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "course", help="simulator courses: lane summary, centreline extraction",
        description="Simulator courses: 'info' summarises a course's lanes; 'extract' derives lane centrelines "
                    "from a Gazelle-Sim map image.")
    sub = p.add_subparsers(dest="course_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: _usage(p))

    info = sub.add_parser(
        "info", help="each lane's length, minimum radius and driving direction",
        description="Prints each lane's lap length (m), minimum turn radius of the smoothed curvature (m), "
                    "driving direction (ccw/cw), width and start arc length. Default course: the embedded "
                    "procedural Lot H replica (no files needed).")
    info.add_argument("--course", metavar="COURSE", default=None, type=_course_arg,
                      help="a built-in course (lot_h_replica, lot_h_real, a family: %s), a course YAML, our "
                           "centreline YAML, or a Gazelle-Sim map yaml (with --centerline)" % ", ".join(_families()))
    info.add_argument("--centerline", metavar="FILE", default=None, type=existing_file,
                      help="centreline YAML for a Gazelle-Sim map yaml given as --course")
    info.add_argument("--json", action="store_true", help="print JSON instead of a table")
    info.set_defaults(func=run_info)

    _register_extract(sub)
    _register_waypoints(sub)

    b = subparsers.add_parser(
        "bench-render", help="camera rendering time per frame, plain and per condition",
        description="Renders N camera frames (default 640x480, the ACTor camera) along a lane at 2 m/s and 30 Hz "
                    "and prints p50/p99 milliseconds per frame: plain, and for each condition (ground "
                    "conditions baked once, image conditions applied per frame, potholes with the jolted camera "
                    "near a pothole). Timings depend on the machine and its load; run it on an idle machine.")
    b.add_argument("--frames", type=positive_int, default=300, metavar="N", help="frames per row (default 300)")
    b.add_argument("--json", action="store_true", help="print JSON instead of a table")
    b.add_argument("--course", metavar="FILE", default=None, type=existing_file,
                   help="course file (default: the Lot H replica)")
    b.add_argument("--centerline", metavar="FILE", default=None, type=existing_file,
                   help="centreline YAML for a map yaml --course")
    b.add_argument("--lane", default="outer", help="lane to drive (default outer)")
    b.add_argument("--conditions", default=None, metavar="A,B",
                   help="comma-separated conditions to time (default: all)")
    b.add_argument("--max-supersample", type=int, default=2, choices=(1, 2, 4, 8),
                   help="renderer samples per pixel along a column (default 2)")
    b.add_argument("--seed", type=seed_int, default=0, help="course texture and conditions seed")
    b.set_defaults(func=run_bench)


def _course_arg(text: str) -> str:
    """A built-in course name, else an existing file (argparse type)."""
    from lane_following.sim.world import BUILTIN_COURSES

    return text if text in BUILTIN_COURSES else existing_file(text)


def _families() -> List[str]:
    from lane_following.sim.world import BUILTIN_COURSES

    return list(BUILTIN_COURSES[2:])


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


EXTRACT_HELP = "derive lane centrelines from a top-down photo of the course"
EXTRACT_DESCRIPTION = (
    "Extract the white paint of a Gazelle-Sim map photo, trace it, pair the outer edge / dashed centre / "
    "inner edge lines into the two lanes and write each lane's centreline (closed, in driving order: outer "
    "counter-clockwise, inner clockwise; metres in the map frame) in our course YAML format. Optionally "
    "compare with the reference waypoints and write a debug overlay (lane_following.sim.extract).")


def _register_extract(sub) -> None:
    from lane_following.sim.extract import ExtractConfig

    parser = sub.add_parser("extract", help=EXTRACT_HELP, description=EXTRACT_DESCRIPTION)
    parser.add_argument("map_yaml", metavar="MAP_YAML", type=existing_file,
                        help="Gazelle-Sim map YAML naming the top-down photo")
    parser.add_argument("--out", metavar="FILE.yaml", help="write the centrelines in our course format")
    parser.add_argument("--csv", metavar="FILE.csv", help="write lane,direction,s_m,x_m,y_m rows")
    parser.add_argument("--compare-waypoints", metavar="DIR", type=existing_dir,
                        help="folder with waypoints_sim/ and/or waypoints_gps/ (eastbound = outer, "
                             "northbound = inner) to compare against")
    parser.add_argument("--debug-png", metavar="FILE", help="write an overlay of the extraction on the photo")
    parser.add_argument("--name", default=None, help="course name in the written YAML (default: the map stem)")
    parser.add_argument("--work-ppm", type=finite_float(*ExtractConfig.RANGES["work_ppm"]),
                        default=ExtractConfig.work_ppm,
                        help="working resolution, px/m (default %(default)s)")
    parser.add_argument("--spacing", type=finite_float(*ExtractConfig.RANGES["spacing_m"]),
                        default=ExtractConfig.spacing_m,
                        help="output point spacing, m (default %(default)s)")
    parser.add_argument("--method", choices=("auto", "loops", "network"), default="auto",
                        help="loops: Lot H's three nested paint loops (outer/inner lanes); network: any painted "
                             "network (loops, crossings, open roads; one route per lane and direction); auto "
                             "(default): loops, else network")
    parser.add_argument("--lane-width", type=finite_float(*ExtractConfig.RANGES["lane_width_m"]),
                        default=ExtractConfig.lane_width_m,
                        help="nominal lane width, m (default %(default)s; +- 35 %% is accepted)")
    parser.set_defaults(func=_run_extract)


def _run_extract(args: argparse.Namespace) -> int:
    """Extract, print a summary (and the comparison), write the requested files."""
    import cv2

    from lane_following.sim import extract as ex_mod

    config = ex_mod.ExtractConfig(work_ppm=float(args.work_ppm), spacing_m=float(args.spacing),
                                  lane_width_m=float(args.lane_width))
    t0 = time.perf_counter()
    info = ex_mod.read_map_yaml(args.map_yaml)
    image = ex_mod.read_image(info.image_path)
    if args.method == "network":
        return _run_network(args, image, info, config, t0)
    try:
        ex = ex_mod.extract_from_image(image, info, config)
    except ex_mod.ExtractionError as exc:
        if args.method == "loops":
            raise
        print("no Lot H-style nested loops (%s); extracting the lane network" % exc)
        return _run_network(args, image, info, config, t0)
    elapsed = time.perf_counter() - t0
    print("%s: %dx%d px at %.1f px/m, worked at %.1f px/m; %d strokes, %d loops; %.1f s" % (
        os.path.basename(info.image_path), ex.image_size[0], ex.image_size[1], info.pixels_per_meter,
        info.pixels_per_meter * ex.work_scale, len(ex.strokes), len(ex.loops), elapsed))
    for lane in ex.lanes.values():
        print("  %-5s lane (%-3s): %6.2f m, %d points, width %.2f m, starts at (%.2f, %.2f) m" % (
            lane.name, lane.direction, lane.length_m, len(lane.points), lane.width_m,
            lane.points[0, 0], lane.points[0, 1]))
    cmp = None
    if args.compare_waypoints:
        cmp = ex_mod.compare_waypoints(ex, args.compare_waypoints)
        print()
        print(ex_mod.format_comparison(cmp))
    name = args.name or os.path.splitext(os.path.basename(args.map_yaml))[0]
    if args.out:
        ex_mod.write_course_yaml(args.out, ex, name)
        print("wrote %s" % args.out)
    if args.csv:
        ex_mod.write_csv(args.csv, ex)
        print("wrote %s" % args.csv)
    if args.debug_png:
        if not cv2.imwrite(args.debug_png, ex_mod.draw_debug(image, ex, cmp)):
            raise ex_mod.MapFileError("cannot write %s" % args.debug_png)
        print("wrote %s" % args.debug_png)
    return 0


def _run_network(args: argparse.Namespace, image: Any, info: Any, config: Any, t0: float) -> int:
    """``--method network``: every lane route of the map (``lane_following.sim.network``)."""
    import yaml

    from lane_following.sim import network

    net = network.extract_network(image, info, config)
    elapsed = time.perf_counter() - t0
    print("%s: %dx%d px at %.1f px/m, worked at %.1f px/m; %d paint lines (%s); %.1f s" % (
        os.path.basename(info.image_path), net.image_size[0], net.image_size[1], info.pixels_per_meter,
        info.pixels_per_meter * net.work_scale, len(net.lines),
        ", ".join("%.1f m %s%s" % (ln.length_m, "dashed" if ln.dashed else "solid", " loop" if ln.closed else "")
                  for ln in net.lines), elapsed))
    for r in net.routes.values():
        print("  route %-8s %-6s %-4s: %7.2f m, %d points, width %.2f m, self-crossings %d, starts at (%.2f, %.2f) m"
              % (r.name, "loop" if r.closed else "open", r.direction, r.length_m, len(r.points), r.width_m,
                 network.self_intersections(r.points, r.closed), r.points[0, 0], r.points[0, 1]))
    name = args.name or os.path.splitext(os.path.basename(args.map_yaml))[0]
    if args.out:
        data = network.network_yaml_dict(net, name, os.path.relpath(
            os.path.abspath(args.map_yaml), os.path.dirname(os.path.abspath(args.out))))
        with open(args.out, "w") as fh:
            fh.write("# Lane routes of %s (lanefollow course extract --method network); regenerate, do not edit.\n"
                     % os.path.basename(args.map_yaml))
            yaml.safe_dump(data, fh, sort_keys=False, default_flow_style=None)
        print("wrote %s (use it as --course)" % args.out)
    for flag in ("csv", "debug_png", "compare_waypoints"):
        if getattr(args, flag, None):
            print("note: --%s applies to the Lot H loops method only" % flag.replace("_", "-"))
    return 0


def _register_waypoints(sub) -> None:
    from lane_following.sim.road import DEFAULT_PPM, LINE_STYLES

    w = sub.add_parser(
        "from-waypoints", help="a course along x/y waypoints (CSV or YAML), as a Gazelle-Sim map + lanes",
        description="Builds a road along the waypoints (metres, in driving order: x y per line in a CSV, or a YAML "
                    "list of [x, y] / a 'waypoints:' list): one lane (the waypoints are its centre) or two (the "
                    "waypoints are the dashed centre line; right-hand traffic). Draws it as a top-down map and "
                    "writes OUT/NAME.png + OUT/NAME.yaml (Gazelle-Sim map) and OUT/NAME_lanes.yaml, which "
                    "'lanefollow trial --course OUT/NAME_lanes.yaml' drives. An open road gets --runout metres of "
                    "straight paint beyond both ends; its routes are driven once, start to end.")
    w.add_argument("waypoints", metavar="FILE", type=existing_file, help="CSV or YAML waypoints (m)")
    w.add_argument("--out", metavar="DIR", required=True, help="output folder")
    w.add_argument("--name", default=None, help="course name (default: the file's stem)")
    shape = w.add_mutually_exclusive_group()
    shape.add_argument("--closed", dest="closed", action="store_true", default=None, help="a loop")
    shape.add_argument("--open", dest="closed", action="store_false",
                       help="an open road (default: closed when the last point is within a lane width of the first)")
    w.add_argument("--lanes", type=int, choices=(1, 2), default=1, help="lanes (default 1)")
    w.add_argument("--lane-width", type=finite_float(1.0, 10.0), default=3.0, help="m (default 3.0)")
    for side, default in (("left", "solid"), ("right", "solid"), ("centre", "dashed")):
        w.add_argument("--%s" % side, choices=LINE_STYLES, default=default,
                       help="%s line style (default %s)%s" % (side, default,
                                                              "; two lanes only" if side == "centre" else ""))
    w.add_argument("--runout", type=finite_float(0.0, 200.0), default=20.0,
                   help="open road: paint beyond each end, m (default 20)")
    w.add_argument("--ppm", type=finite_float(5.0, 200.0), default=DEFAULT_PPM,
                   help="map scale, px/m (default %(default)s)")
    w.add_argument("--seed", type=seed_int, default=0, help="texture seed")
    w.set_defaults(func=_run_waypoints)

    d = sub.add_parser(
        "draw", help="write a procedural course family as a Gazelle-Sim map + lanes (known geometry)",
        description="Draws a family (%s) and writes OUT/NAME.png, OUT/NAME.yaml (Gazelle-Sim map) and "
                    "OUT/NAME_lanes.yaml (the true lanes), e.g. to test 'course extract' on a map of known "
                    "geometry." % ", ".join(_families()))
    d.add_argument("family", choices=_families())
    d.add_argument("--out", metavar="DIR", required=True, help="output folder")
    d.add_argument("--ppm", type=finite_float(5.0, 200.0), default=DEFAULT_PPM,
                   help="map scale, px/m (default %(default)s)")
    d.add_argument("--seed", type=seed_int, default=0, help="texture seed")
    d.set_defaults(func=_run_draw)


def _print_course(course: Any, paths: Dict[str, str]) -> None:
    from lane_following.sim.course import course_info

    info = course_info(course)
    for name, lane in info["lanes"].items():
        radius = "inf" if lane["min_radius_m"] is None else "%.2f" % lane["min_radius_m"]
        print("  lane %-8s %-4s %s: %.2f m, min radius %s m, width %.2f m" % (
            name, lane["direction"], "loop" if lane["closed"] else "open", lane["length_m"], radius, lane["width_m"]))
    print("wrote %s, %s (%dx%d px at %.1f px/m) and %s" % (paths["map"], paths["image"], info["image_size_px"][0],
                                                          info["image_size_px"][1], info["pixels_per_meter"],
                                                          paths["lanes"]))


def _run_waypoints(args: argparse.Namespace) -> int:
    from lane_following.sim import road

    pts = road.read_waypoints(args.waypoints)
    name = args.name or os.path.splitext(os.path.basename(args.waypoints))[0]
    spec = road.waypoint_spec(pts, name, closed=args.closed, lanes=args.lanes, lane_width_m=float(args.lane_width),
                              left=args.left, right=args.right, centre=args.centre, runout_m=float(args.runout),
                              seed=args.seed)
    course = road.road_course(spec, float(args.ppm))
    print("%s: %d waypoints, %s, %d lane(s) of %.2f m" % (name, len(pts), "closed" if spec.closed else "open",
                                                         spec.lanes, spec.lane_width_m))
    _print_course(course, road.write_map(course, args.out, name))
    return 0


def _run_draw(args: argparse.Namespace) -> int:
    from lane_following.sim import road

    course = road.road_course(road.family_spec(args.family, args.seed), float(args.ppm))
    _print_course(course, road.write_map(course, args.out, args.family))
    return 0


def _load(course_path: Optional[str], centerline: Optional[str], seed: int = 0) -> Any:
    from lane_following.sim.course import load_course, lot_h_replica
    from lane_following.sim.world import BUILTIN_COURSES, make_course

    if course_path is None:
        if centerline is not None:
            raise ValueError("--centerline needs --course (a Gazelle-Sim map yaml)")
        return lot_h_replica(seed=seed)
    if centerline is None and course_path in BUILTIN_COURSES:
        return make_course(course_path, seed=seed)
    if not os.path.isfile(course_path):
        raise ValueError("--course %s: neither a built-in course (%s) nor a file"
                         % (course_path, ", ".join(BUILTIN_COURSES)))
    return load_course(course_path, centerline)


def run_info(args: argparse.Namespace) -> int:
    from lane_following.sim.course import course_info

    info = course_info(_load(args.course, args.centerline))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print("course %s: %dx%d px at %.1f px/m, x %.1f..%.1f m, y %.1f..%.1f m"
          % (info["name"], info["image_size_px"][0], info["image_size_px"][1], info["pixels_per_meter"],
             *info["extent_m"]))
    print("%-8s %-9s %10s %14s %9s %11s" % ("lane", "direction", "length_m", "min_radius_m", "width_m", "start_s_m"))
    for name, lane in info["lanes"].items():
        radius = "inf" if lane["min_radius_m"] is None else "%.2f" % lane["min_radius_m"]
        print("%-8s %-9s %10.2f %14s %9.2f %11.2f" % (name, lane["direction"], lane["length_m"], radius,
                                                      lane["width_m"], lane["start_s_m"]))
    return 0


def _pct(ms: List[float], q: float) -> float:
    return float(np.percentile(np.asarray(ms), q)) if ms else math.nan


def run_bench(args: argparse.Namespace) -> int:
    from lane_following.sim.camera import GroundRenderer
    from lane_following.sim.conditions import CONDITIONS, ConditionModel, parse_condition_names

    if args.frames < 1:
        raise ValueError("--frames must be >= 1")
    t0 = time.perf_counter()
    course = _load(args.course, args.centerline, args.seed)
    t_course = time.perf_counter() - t0
    lane = course.lane(args.lane)
    names = [n for n in CONDITIONS if n != "clear"] if args.conditions is None else \
        list(parse_condition_names(args.conditions))
    rows: List[Dict[str, Any]] = []
    dt, speed = 1.0 / 30.0, 2.0

    def run_row(label: str, model: Optional[ConditionModel]) -> None:
        t_bake = time.perf_counter()
        ground = course.ground if model is None else model.ground_map(course.ground, course.lanes)
        renderer = GroundRenderer(ground, max_supersample=args.max_supersample)
        t_bake = time.perf_counter() - t_bake
        s0 = course.start[args.lane]
        if model is not None and model.has("potholes"):
            holes = model.potholes(lane.length_m)
            if holes:
                s0 = holes[0][0] - 3.0  # drive over the first pothole: the jolted camera is timed too
        total, apply_ms = [], []
        renderer.render(lane.pose_at(s0))  # warm-up (caches, scratch buffers)
        for i in range(args.frames):
            s, t = s0 + i * speed * dt, i * dt
            pose = lane.pose_at(s)
            a = time.perf_counter()
            pitch, roll = (0.0, 0.0) if model is None else model.jolt(lane.wrap_s(s), t)
            frame = renderer.render(pose, pitch, roll)
            b = time.perf_counter()
            if model is not None:
                frame = model.apply(frame, t, lane.wrap_s(s))
            c = time.perf_counter()
            total.append((c - a) * 1e3)
            apply_ms.append((c - b) * 1e3)
        stages = "render" if model is None else "+".join(CONDITIONS[label].stages) or "-"
        rows.append({"condition": label, "stages": stages, "p50_ms": _pct(total, 50), "p99_ms": _pct(total, 99),
                     "mean_ms": float(np.mean(total)), "apply_p50_ms": None if model is None else _pct(apply_ms, 50),
                     "setup_s": t_bake})

    run_row("plain", None)
    for name in names:
        run_row(name, ConditionModel([name], seed=args.seed, lane=lane))
    cam = GroundRenderer(course.ground).camera
    result = {"course": course.name, "course_build_s": t_course, "lane": args.lane, "frames": args.frames,
              "image": [cam.width, cam.height], "max_supersample": args.max_supersample, "rows": rows}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print("bench-render: %s, lane %s, %d frames of %dx%d per row, max_supersample %d (course built in %.2f s)"
          % (course.name, args.lane, args.frames, cam.width, cam.height, args.max_supersample, t_course))
    print("%-14s %-12s %8s %8s %8s %10s %8s" % ("condition", "stages", "p50_ms", "p99_ms", "mean_ms", "apply_p50",
                                               "setup_s"))
    for r in rows:
        ap = "-" if r["apply_p50_ms"] is None else "%.3f" % r["apply_p50_ms"]
        print("%-14s %-12s %8.3f %8.3f %8.3f %10s %8.2f" % (r["condition"], r["stages"], r["p50_ms"], r["p99_ms"],
                                                          r["mean_ms"], ap, r["setup_s"]))
    return 0
