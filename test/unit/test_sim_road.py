"""Courses of any shape (lane_following.sim.road): waypoints, the procedural families, the drawn maps."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lane_following.sim import road
from lane_following.sim.course import load_course
from lane_following.sim.mapfile import CourseError
from lane_following.sim.network import self_intersections
from lane_following.sim.world import Simulator, make_course

REPO = Path(__file__).resolve().parents[2]


def _circle_csv(path: Path, radius: float, n: int) -> None:
    rows = ["x_m,y_m  # a header line"]
    for i in range(n):
        a = 2 * math.pi * i / n
        rows.append("%.5f, %.5f" % (radius * math.cos(a), radius * math.sin(a)))
    path.write_text("\n".join(rows) + "\n")


@pytest.mark.parametrize("radius", [6.0, 15.0])
def test_a_circle_of_waypoints_gives_a_lap_of_two_pi_r(tmp_path, radius) -> None:
    f = tmp_path / "circle.csv"
    _circle_csv(f, radius, 40)
    pts = road.read_waypoints(str(f))
    spec = road.waypoint_spec(pts, "circle")
    assert spec.closed  # the last point is within a lane width of the first
    course = road.road_course(spec, ppm=20.0)
    lane = course.lane("lane")
    assert lane.length_m == pytest.approx(2 * math.pi * radius, rel=0.01)
    assert lane.direction == "ccw" and lane.closed
    assert lane.min_radius_m == pytest.approx(radius, rel=0.05)


def test_from_waypoints_cli_writes_a_map_that_loads_renders_and_drives(tmp_path) -> None:
    f = tmp_path / "loop.yaml"
    f.write_text("waypoints:\n" + "".join("  - [%.4f, %.4f]\n" % (10 * math.cos(a), 10 * math.sin(a))
                                          for a in np.linspace(0, 2 * math.pi, 30, endpoint=False)))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "lanefollow"), "course", "from-waypoints", str(f),
                           "--out", str(out), "--lanes", "2", "--left", "dashed", "--right", "none", "--ppm", "20"],
                          capture_output=True, text=True, timeout=600,
                          env={"PYTHONPATH": str(REPO / "src"), "LANEFOLLOW_ENV": "1", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    assert (out / "loop.png").is_file() and (out / "loop.yaml").is_file()
    course = load_course(str(out / "loop_lanes.yaml"))
    assert sorted(course.lanes) == ["inner", "outer"]
    assert course.lane("outer").length_m == pytest.approx(2 * math.pi * 11.5, rel=0.01)  # centre 10 m + 1.5 m
    assert course.lane("inner").length_m == pytest.approx(2 * math.pi * 8.5, rel=0.01)
    sim = Simulator(course, lane="outer")
    sim.reset(0.0)
    frame = sim.render()
    grey = frame.mean(axis=2)
    # Paint is in view: the bright dashed centre line on the left, the asphalt darker around it.
    assert np.percentile(grey, 99.9) > np.median(grey) + 60


def test_waypoint_files_are_checked(tmp_path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("1, 2\n3, 4\nfive, 6\n")
    with pytest.raises(CourseError, match="line 3"):
        road.read_waypoints(str(bad))
    one = tmp_path / "one.yaml"
    one.write_text("- [0, 0]\n")
    with pytest.raises(CourseError, match="at least 2"):
        road.read_waypoints(str(one))
    with pytest.raises(CourseError, match="line style"):
        road.RoadSpec("x", np.zeros((3, 2)), left="dotted")


def test_open_waypoints_give_an_open_route_with_runouts_of_paint() -> None:
    pts = np.column_stack([np.linspace(0, 40, 9), 3 * np.sin(np.linspace(0, 3, 9))])
    spec = road.waypoint_spec(pts, "road", lanes=2, runout_m=15.0)
    assert not spec.closed
    course = road.road_course(spec, ppm=20.0)
    assert sorted(course.lanes) == ["forward", "reverse"]
    fwd = course.lane("forward")
    assert not fwd.closed and 38.0 < fwd.length_m < 46.0  # the route (about 40 m), not the run-outs
    x0, _, _ = fwd.pose_at(0.0)
    assert x0 == pytest.approx(0.0, abs=0.5)  # the route starts at the first waypoint (1.5 m to its right)


def test_families_have_the_geometry_they_are_named_for() -> None:
    got = {}
    for name in road.FAMILIES:
        c = make_course(name)
        got[name] = c
        assert c.name == name
    assert sorted(got["oval"].lanes) == ["inner", "outer"]
    assert got["hairpin"].lane("inner").min_radius_m == pytest.approx(4.0, abs=0.1)
    assert got["narrow"].lane("outer").width_m == 2.5 and got["wide"].lane("outer").width_m == 4.0
    fe = got["figure_eight"]
    assert sorted(fe.lanes) == ["forward", "reverse"]
    for lane in fe.lanes.values():
        assert lane.closed and lane.direction == "none"
        assert self_intersections(lane.points, True) == 1  # each lane crosses itself once
    assert self_intersections(got["oval"].lane("outer").points, True) == 0
    op = got["open_road"]
    for lane in op.lanes.values():
        assert not lane.closed and abs(lane.length_m - 160.0) < 3.0
        assert lane.min_radius_m > 8.0
    k = np.abs(op.lane("forward").curvature_at(np.linspace(0, 160, 200)))
    assert k.max() > 0.08 and k.min() < 0.01  # the curvature varies along the road: down to 12 m radii, straights
    spec = road.family_spec("edge_gaps")
    assert len(spec.edge_gaps) >= 4


def test_edge_lines_are_missing_in_the_gaps_and_present_elsewhere() -> None:
    spec = road.family_spec("edge_gaps")
    ground, geo = road.draw_road(spec, ppm=20.0)
    ref = geo.reference
    grey = ground.image.mean(axis=2)

    def brightness(s: float) -> float:
        x, y, yaw = ref.pose_at(s)
        e = np.array([x, y]) - spec.lane_width_m * np.array([-math.sin(yaw), math.cos(yaw)])  # right edge
        u, v = ground.world_to_pixel(e)[0]
        return float(grey[int(round(v)) - 1:int(round(v)) + 2, int(round(u)) - 1:int(round(u)) + 2].max())

    s0, s1 = spec.edge_gaps[0]
    in_gap = [brightness(s) for s in np.linspace(s0 + 0.5, s1 - 0.5, 5)]
    painted = [brightness(s) for s in np.linspace(s1 + 1.0, s1 + 5.0, 5)]
    assert max(in_gap) + 40 < min(painted)


def test_unknown_family_names_the_families() -> None:
    with pytest.raises(CourseError, match="figure_eight"):
        road.family_spec("spiral")
