"""sim.course: the procedural Lot H replica (lap lengths, sharp corner, directions, paint where the geometry
is), GroundMap transforms, Gazelle-Sim map yaml parsing ('deg(45)'), course / centreline files, bad input,
and the ``lanefollow course info|extract`` commands."""
from __future__ import annotations

import argparse
import json
import math

import cv2
import numpy as np
import pytest
import yaml

from lane_following.cli import cmd_course
from lane_following.sim.course import (DASH_M, LANE_WIDTH_M, Course, CourseError, GroundMap, centerline_yaml,
                                       course_info, draw_lot_h, load_course, load_map_yaml, lot_h_geometry,
                                       lot_h_replica, parse_angle, rounded_polygon)
from lane_following.sim.geometry import polygon_area


@pytest.fixture(scope="module")
def replica() -> Course:
    return lot_h_replica()


def _gray_at(ground: GroundMap, pts: np.ndarray) -> np.ndarray:
    gray = cv2.cvtColor(np.ascontiguousarray(ground.image), cv2.COLOR_BGR2GRAY)
    uv = ground.world_to_pixel(pts).astype(np.float32)
    return cv2.remap(gray, uv[:, 0].reshape(1, -1), uv[:, 1].reshape(1, -1), cv2.INTER_LINEAR).ravel()


# ---------------------------------------------------------------- the replica


def test_replica_lap_lengths_are_as_specified(replica) -> None:
    assert abs(replica.lane("outer").length_m - 99.0) <= 3.0
    assert abs(replica.lane("inner").length_m - 80.0) <= 3.0
    # Lanes 3 m apart: the outer lap is 2 pi * 3 m longer (the paper: 97.54 - 78.67 = 18.87 m).
    diff = replica.lane("outer").length_m - replica.lane("inner").length_m
    assert abs(diff - 2 * math.pi * LANE_WIDTH_M) < 0.1


def test_replica_directions_by_signed_area(replica) -> None:
    outer, inner = replica.lane("outer"), replica.lane("inner")
    assert outer.direction == "ccw" and polygon_area(outer.points) > 0
    assert inner.direction == "cw" and polygon_area(inner.points) < 0


def test_replica_sharp_corner_is_the_inner_lanes_lower_left(replica) -> None:
    inner = replica.lane("inner")
    assert abs(inner.min_radius_m - 4.0) <= 1.0
    assert replica.lane("outer").min_radius_m > inner.min_radius_m + 2.0
    # Where the inner lane turns tightest: the lower-left corner of the course.
    s = np.linspace(0, inner.length_m, 2000, endpoint=False)
    k = np.abs(inner.curvature_at(s))
    tight = s[k > 0.9 * k.max()]
    x, y, _ = inner.pose_at(tight)
    pts = inner.points
    xmid, ymid = 0.5 * (pts[:, 0].min() + pts[:, 0].max()), 0.5 * (pts[:, 1].min() + pts[:, 1].max())
    assert np.all(x < xmid) and np.all(y < ymid)


def test_replica_has_four_corners_per_lap(replica) -> None:
    for lane in replica.lanes.values():
        s = np.linspace(0, lane.length_m, 4000, endpoint=False)
        curving = np.abs(lane.curvature_at(s)) > 0.05
        rises = np.count_nonzero(curving & ~np.roll(curving, 1))
        assert rises == 4, lane.name


def test_replica_lanes_are_3m_apart(replica) -> None:
    outer, inner = replica.lane("outer"), replica.lane("inner")
    pts = outer.points[::20]
    d = np.abs(inner.project(pts[:, 0], pts[:, 1]).cte_m)
    np.testing.assert_allclose(d, LANE_WIDTH_M, atol=0.02)


def test_replica_paint_is_where_the_geometry_is(replica) -> None:
    geo = lot_h_geometry()
    g = replica.ground
    for edge in ("outer_edge", "inner_edge"):
        assert np.mean(_gray_at(g, geo[edge]) > 170) > 0.95, edge  # solid lines, bright nearly everywhere
    for lane in ("outer", "inner"):
        vals = _gray_at(g, geo[lane])
        assert np.mean(vals > 170) < 0.01, lane  # lane centres: asphalt
    # Dashed centre line: runs of paint about 1.5 m (+ round caps), gaps of about 1.1-1.5 m.
    c = geo["centre"]
    on = _gray_at(g, c) > 165
    step = np.hypot(*np.diff(np.vstack([c, c[:1]]), axis=0).T).mean()
    on = np.roll(on, -int(np.argmin(on)))  # start inside a gap
    edges = np.flatnonzero(np.diff(on.astype(int))) + 1
    runs = np.diff(np.concatenate([[0], edges, [len(on)]])) * step
    vals = [bool(on[0])]
    for _ in runs[1:]:
        vals.append(not vals[-1])
    merged = []  # join paint runs split by worn chips shorter than 0.3 m
    for is_on, length in zip(vals, runs):
        if merged and (not is_on and length < 0.3 or merged[-1][0] == is_on):
            merged[-1] = (merged[-1][0], merged[-1][1] + length)
        else:
            merged.append((is_on, length))
    dashes = np.array([length for is_on, length in merged if is_on])
    gaps = np.array([length for is_on, length in merged[1:-1] if not is_on])
    assert len(dashes) > 25
    assert np.mean((dashes > DASH_M - 0.1) & (dashes < DASH_M + 0.3)) > 0.9
    assert np.mean((gaps > 0.9) & (gaps < 1.55)) > 0.9


def test_replica_start_poses_are_on_their_lanes(replica) -> None:
    x, y, yaw = replica.start_pose("outer")
    assert abs(yaw) < 0.3 and y < 5.0  # bottom side, heading east
    x, y, yaw = replica.start_pose("inner")
    assert abs(yaw - math.pi / 2) < 0.3 and x < 10.0  # left side, heading north


def test_replica_texture_depends_on_the_seed_only() -> None:
    a = draw_lot_h(12.0, seed=3).image
    b = draw_lot_h(12.0, seed=3).image
    c = draw_lot_h(12.0, seed=4).image
    np.testing.assert_array_equal(a, b)
    assert np.mean(np.abs(a.astype(int) - c.astype(int))) > 2.0


def test_stop_bars_are_painted_across_the_left_side_on_request() -> None:
    plain, bars = draw_lot_h(12.0, seed=1).image, draw_lot_h(12.0, seed=1, stop_bars=True).image
    g = draw_lot_h(12.0, seed=1)
    pts = np.column_stack([np.linspace(1.2, 6.3, 30), np.full(30, 11.7)])  # across both lanes at y = 11.7 m
    uv = np.round(g.world_to_pixel(pts)).astype(int)
    before, after = plain[uv[:, 1], uv[:, 0]].astype(int), bars[uv[:, 1], uv[:, 0]].astype(int)
    yellow = (after[:, 2] - after[:, 0] > 60) & (after[:, 1] - after[:, 0] > 50)
    assert yellow.mean() > 0.8 and not ((before[:, 2] - before[:, 0] > 60).mean() > 0.5)


def test_replica_is_cached_and_read_only(replica) -> None:
    assert lot_h_replica() is replica
    with pytest.raises(ValueError):
        replica.ground.image[0, 0, 0] = 1


@pytest.mark.parametrize("ppm", [5.0, 500.0, float("nan"), True])
def test_replica_rejects_bad_scales(ppm) -> None:
    with pytest.raises(CourseError):
        lot_h_replica(ppm=ppm)


def test_replica_matches_the_real_waypoints(replica, shared_data) -> None:
    """The digitised lanes of the paper's simulator map (about 99.4 m and 79.6 m) agree within 3 m."""
    lengths = {}
    for fname, lane in (("eastbound", "outer"), ("northbound", "inner")):
        data = yaml.safe_load((shared_data / "lot_h" / "waypoints_sim" / (fname + ".yaml")).read_text())
        pts = np.array(data["waypoints"], float)
        lengths[lane] = float(np.hypot(*np.diff(np.vstack([pts, pts[:1]]), axis=0).T).sum())
        assert abs(lengths[lane] - replica.lane(lane).length_m) < 3.0
        assert (polygon_area(pts) > 0) == (replica.lane(lane).direction == "ccw")


# ---------------------------------------------------------------- rounded polygon


def test_rounded_polygon_of_a_square_has_the_analytic_length() -> None:
    pts, nrm = rounded_polygon([(0, 0), (10, 0), (10, 10), (0, 10)], [2.0, 2.0, 2.0, 2.0], step_m=0.01)
    length = np.hypot(*np.diff(np.vstack([pts, pts[:1]]), axis=0).T).sum()
    assert abs(length - (40 - 4 * (2 - math.pi / 2) * 2.0)) < 1e-3
    np.testing.assert_allclose(np.hypot(nrm[:, 0], nrm[:, 1]), 1.0)
    assert np.all((pts + 2.0 * nrm)[:, 0] >= 2.0 - 1e-9)  # normals point inward


@pytest.mark.parametrize("verts,radii", [([(0, 0), (0, 10), (10, 10), (10, 0)], [1, 1, 1, 1]),
                                         ([(0, 0), (10, 0), (10, 10), (0, 10)], [6, 6, 1, 1]),
                                         ([(0, 0), (10, 0), (5, 2), (10, 10), (0, 10)], [1, 1, 1, 1, 1])])
def test_rounded_polygon_rejects_bad_input(verts, radii) -> None:
    with pytest.raises(CourseError):
        rounded_polygon(verts, radii)


# ---------------------------------------------------------------- GroundMap


def test_groundmap_world_pixel_transform_is_the_gazelle_formula() -> None:
    g = GroundMap(np.zeros((300, 400, 3), np.uint8), 93.0, 150.0, 3200.0)
    uv = np.array([[150.0, 3200.0], [243.0, 3107.0], [57.0, 3386.0]])
    xy = g.pixel_to_world(uv)
    np.testing.assert_allclose(xy, [[0, 0], [1, 1], [-1, -2]])
    np.testing.assert_allclose(g.world_to_pixel(xy), uv)
    assert np.allclose(g.world_from_pixel_matrix @ [243.0, 3107.0, 1.0], [1, 1, 1])


@pytest.mark.parametrize("bad", [np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3), np.float32),
                                 np.zeros((1, 10, 3), np.uint8), "image"])
def test_groundmap_rejects_bad_images(bad) -> None:
    with pytest.raises(CourseError):
        GroundMap(bad, 50.0, 0.0, 0.0)


@pytest.mark.parametrize("ppm", [0.0, -1.0, float("inf"), float("nan")])
def test_groundmap_rejects_bad_scales(ppm) -> None:
    with pytest.raises(CourseError):
        GroundMap(np.zeros((10, 10, 3), np.uint8), ppm, 0.0, 0.0)


# ---------------------------------------------------------------- map yaml / course files


@pytest.mark.parametrize("text,rad", [("deg(45)", math.pi / 4), ("deg( -30.5 )", math.radians(-30.5)),
                                      ("rad(pi/4)", math.pi / 4), ("rad(0.5)", 0.5), (0.25, 0.25), (1, 1.0),
                                      ("0.75", 0.75), ("deg(90)", math.pi / 2)])
def test_parse_angle(text, rad) -> None:
    assert parse_angle(text) == pytest.approx(rad)


@pytest.mark.parametrize("text", ["deg(abc)", "__import__('os')", "deg(1/0)", True, None, [45], "deg()",
                                  "deg(1e999)"])
def test_parse_angle_rejects_garbage(text) -> None:
    with pytest.raises(CourseError):
        parse_angle(text)


def _write_map(tmp_path, image_name="field.png", yaml_image_name=None, **over):
    img = np.full((400, 600, 3), 110, np.uint8)
    cv2.line(img, (0, 200), (599, 200), (230, 230, 230), 5)
    cv2.imwrite(str(tmp_path / image_name), img)
    data = {"field_image_file": yaml_image_name or image_name, "pixels_per_meter": 20.0, "x_center_img": 100,
            "y_center_img": 350, "img_view_scale": 0.2}
    data.update(over)
    text = yaml.safe_dump(data)
    if "north_angle" not in over:
        text += "north_angle: deg(45)\n"
    (tmp_path / "map.yaml").write_text(text)
    return tmp_path / "map.yaml"


def _lanes_doc(frame_of="map.yaml", ppm=20.0):
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    outer = np.column_stack([12 + 8 * np.cos(t), 8 + 6 * np.sin(t)])
    inner = np.column_stack([12 + 5 * np.cos(t), 8 + 3 * np.sin(t)])[::-1]
    return {"name": "oval", "frame": "map image frame of %s" % frame_of, "pixels_per_meter": ppm,
            "x_center_img": 100, "y_center_img": 350, "north_angle_deg": 45.0,
            "lanes": {"outer": {"direction": "ccw", "width_m": 3.0, "points": outer.tolist()},
                      "inner": {"direction": "cw", "width_m": 3.0, "points": inner.tolist()}},
            "start": {"outer": 5.0}}


def test_load_map_yaml_parses_the_gazelle_format(tmp_path) -> None:
    g = load_map_yaml(str(_write_map(tmp_path)))
    assert (g.width, g.height) == (600, 400)
    assert g.pixels_per_meter == 20.0 and (g.x_center_img, g.y_center_img) == (100.0, 350.0)
    assert g.north_angle_rad == pytest.approx(math.pi / 4)
    np.testing.assert_allclose(g.pixel_to_world(np.array([[100.0, 200.0]])), [[0.0, 7.5]])


def test_load_map_yaml_finds_the_image_case_insensitively(tmp_path) -> None:
    g = load_map_yaml(str(_write_map(tmp_path, image_name="field.png", yaml_image_name="FIELD.PNG")))
    assert g.width == 600


def test_load_map_yaml_numeric_north_angle_is_radians(tmp_path) -> None:
    g = load_map_yaml(str(_write_map(tmp_path, north_angle=0.5)))
    assert g.north_angle_rad == 0.5


@pytest.mark.parametrize("over", [dict(pixels_per_meter=0), dict(pixels_per_meter="fast"),
                                  dict(north_angle="deg(x)"), dict(field_image_file="missing.png")])
def test_load_map_yaml_rejects_bad_maps(tmp_path, over) -> None:
    with pytest.raises(CourseError):
        load_map_yaml(str(_write_map(tmp_path, **over)))


def test_load_map_yaml_rejects_a_corrupt_image(tmp_path) -> None:
    path = _write_map(tmp_path)
    (tmp_path / "field.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    with pytest.raises(CourseError, match="decode"):
        load_map_yaml(str(path))


def test_load_course_three_ways(tmp_path) -> None:
    map_path = _write_map(tmp_path)
    (tmp_path / "lanes.yaml").write_text(yaml.safe_dump(_lanes_doc()))
    (tmp_path / "course.yaml").write_text(yaml.safe_dump({"name": "test", "map": "map.yaml",
                                                           "centerline": "lanes.yaml", "start": {"inner": 2.0}}))
    a = load_course(str(tmp_path / "course.yaml"))
    b = load_course(str(tmp_path / "lanes.yaml"))
    c = load_course(str(map_path), centerline=str(tmp_path / "lanes.yaml"))
    assert a.name == "test" and b.name == "oval"
    for course in (a, b, c):
        assert set(course.lanes) == {"outer", "inner"}
        assert course.lane("outer").direction == "ccw" and course.lane("inner").direction == "cw"
        assert course.ground.width == 600
        assert course.start["outer"] == pytest.approx(5.0)
    assert a.start["inner"] == pytest.approx(2.0) and b.start["inner"] == 0.0
    info = course_info(a)
    assert info["lanes"]["inner"]["direction"] == "cw"
    assert info["lanes"]["outer"]["length_m"] == pytest.approx(a.lane("outer").length_m, abs=1e-3)
    assert info["lanes"]["inner"]["min_radius_m"] < info["lanes"]["outer"]["min_radius_m"]


def test_centerline_yaml_round_trips(tmp_path, replica) -> None:
    _write_map(tmp_path)
    doc = centerline_yaml(replica, "map.yaml")
    doc.update(pixels_per_meter=20.0, x_center_img=100, y_center_img=350)  # pretend it was drawn in that map
    (tmp_path / "replica_lanes.yaml").write_text(yaml.safe_dump(doc))
    back = load_course(str(tmp_path / "replica_lanes.yaml"))
    for name, lane in replica.lanes.items():
        assert back.lane(name).length_m == pytest.approx(lane.length_m, abs=0.01)
        assert back.lane(name).direction == lane.direction
        assert back.start[name] == pytest.approx(replica.start[name], abs=0.01)


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.update(pixels_per_meter=93.0), "differs"),
    (lambda d: d["lanes"]["outer"].update(direction="cw"), "counter-clockwise"),
    (lambda d: d["lanes"]["outer"].update(points=[[0, 0], [1, float("nan")], [2, 2]]), "NaN"),
    (lambda d: d["lanes"]["outer"].update(points="many"), "points"),
    (lambda d: d["lanes"]["outer"].pop("direction"), "direction"),
    (lambda d: d.update(lanes={}), "lanes"),
    (lambda d: d.update(frame="somewhere"), "names no map"),
    (lambda d: d.update(start={"middle": 1.0}), "unknown lane"),
])
def test_load_course_rejects_malformed_centrelines(tmp_path, mutate, match) -> None:
    _write_map(tmp_path)
    doc = _lanes_doc()
    mutate(doc)
    (tmp_path / "lanes.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(CourseError, match=match):
        load_course(str(tmp_path / "lanes.yaml"))


def test_load_course_rejects_unknown_and_broken_files(tmp_path) -> None:
    (tmp_path / "x.yaml").write_text("just: a mapping\n")
    with pytest.raises(CourseError, match="neither"):
        load_course(str(tmp_path / "x.yaml"))
    (tmp_path / "y.yaml").write_text("a: [unclosed\n")
    with pytest.raises(CourseError, match="YAML"):
        load_course(str(tmp_path / "y.yaml"))
    with pytest.raises(CourseError, match="cannot read"):
        load_course(str(tmp_path / "absent.yaml"))
    map_path = _write_map(tmp_path)
    with pytest.raises(CourseError, match="centreline"):
        load_course(str(map_path))


def test_load_the_real_lot_h_map(shared_data) -> None:
    g = load_map_yaml(str(shared_data / "lot_h" / "lotH.yaml"))
    assert (g.width, g.height) == (3501, 3503)
    assert g.pixels_per_meter == 93.0 and g.north_angle_rad == pytest.approx(math.pi / 4)
    np.testing.assert_allclose(g.pixel_to_world(np.array([[150.0, 3200.0]])), [[0.0, 0.0]])


# ---------------------------------------------------------------- CLI


def _cli(argv):
    """Run a ``lanefollow`` command of cmd_course alone (the full CLI imports every detector)."""
    parser = argparse.ArgumentParser(prog="lanefollow")
    cmd_course.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_course_info_json(capsys, replica) -> None:
    assert _cli(["course", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["lanes"]["outer"]["direction"] == "ccw"
    assert abs(info["lanes"]["inner"]["min_radius_m"] - 4.0) < 1.0
    assert abs(info["lanes"]["outer"]["length_m"] - replica.lane("outer").length_m) < 1e-3


def test_cli_course_info_table_for_a_file(tmp_path, capsys) -> None:
    _write_map(tmp_path)
    (tmp_path / "lanes.yaml").write_text(yaml.safe_dump(_lanes_doc()))
    assert _cli(["course", "info", "--course", str(tmp_path / "lanes.yaml")]) == 0
    out = capsys.readouterr().out
    lines = {ln.split()[0]: ln.split() for ln in out.splitlines()[2:]}
    assert lines["outer"][1] == "ccw" and lines["inner"][1] == "cw"
    assert float(lines["outer"][2]) > float(lines["inner"][2]) > 20.0


def test_cli_course_info_rejects_bad_files(tmp_path) -> None:
    (tmp_path / "x.yaml").write_text("just: a mapping\n")
    with pytest.raises(CourseError, match="neither"):
        _cli(["course", "info", "--course", str(tmp_path / "x.yaml")])


def test_cli_course_extract_is_registered() -> None:
    parser = argparse.ArgumentParser(prog="lanefollow")
    cmd_course.register(parser.add_subparsers(dest="command"))
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["course", "extract", "--help"])
    assert exc.value.code == 0
