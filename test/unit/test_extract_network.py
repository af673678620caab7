"""General extraction (lane_following.sim.network) on drawn maps of known geometry (lane_following.sim.road).

Every procedural family is drawn as a Gazelle-Sim map (photo + frame) and extracted back: each true lane is
recovered within 0.2 m mean and 0.5 m max, driven the same way, with the same topology (loop or open road,
the figure-eight's lanes crossing themselves once).  Lot H's own method (three nested loops) is covered, unchanged,
by test_course_extract.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from lane_following.sim import network, road
from lane_following.sim.extract import ExtractionError, nearest_on_polyline
from lane_following.sim.mapfile import MapInfo

PPM = 30.0  # px/m of the drawn maps (the stop lines and 0.12 m paint stay resolved)


def _map(name: str, ppm: float = PPM):
    spec = road.family_spec(name)
    ground, geo = road.draw_road(spec, ppm)
    info = MapInfo("%s.png" % name, ground.pixels_per_meter, ground.x_center_img, ground.y_center_img, 0.0,
                   "%s.yaml" % name)
    return spec, geo, np.ascontiguousarray(ground.image), info


def _heading(points: np.ndarray, closed: bool) -> np.ndarray:
    d = (np.roll(points, -1, axis=0) - points) if closed else np.gradient(points, axis=0)
    return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]


@pytest.mark.parametrize("name", road.FAMILIES)
def test_each_lane_of_a_drawn_map_is_recovered(name) -> None:
    spec, geo, image, info = _map(name)
    net = network.extract_network(image, info)
    assert len(net.routes) == len(geo.lanes), sorted(net.routes)
    used = set()
    for lane_name, truth in geo.lanes.items():
        # The extracted route nearest to the true lane, all along it.
        best = min(net.routes.values(), key=lambda r: float(nearest_on_polyline(truth[::10], r.points,
                                                                                closed=r.closed)[0].mean()))
        assert best.name not in used
        used.add(best.name)
        dist, _, seg = nearest_on_polyline(truth, best.points, closed=best.closed)
        assert dist.mean() <= 0.2 and dist.max() <= 0.5, (lane_name, best.name, dist.mean(), dist.max())
        # Direction: the route runs the way the lane is driven.
        t_true = _heading(truth, spec.closed)
        t_route = _heading(best.points, best.closed)[seg]
        assert np.mean(np.sum(t_true * t_route, axis=1) > 0.5) > 0.99, (lane_name, best.name)
        # Topology: a loop stays a loop of the same length, an open road an open route covering the lane.
        assert best.closed == spec.closed
        if spec.closed:
            assert best.length_m == pytest.approx(float(np.hypot(*np.diff(np.vstack([truth, truth[:1]]),
                                                                        axis=0).T).sum()), rel=0.01)
            back = nearest_on_polyline(best.points, truth, closed=True)[0]
            assert back.max() <= 0.5
        assert network.self_intersections(best.points, best.closed) == (1 if name == "figure_eight" else 0)
        assert best.width_m == pytest.approx(spec.lane_width_m, abs=0.1)
    if name in ("oval", "hairpin", "narrow", "wide", "edge_gaps", "s_bends"):
        assert sorted(net.routes) == ["inner", "outer"]  # two nested loops driven opposite ways, named as on Lot H
        assert net.routes["outer"].direction == "ccw" and net.routes["inner"].direction == "cw"


def test_stop_lines_are_not_lines() -> None:
    _, _, image, info = _map("figure_eight")
    lines, _ = network.trace_lines(image, info)
    assert len(lines) == 3  # two solid edges and the dashed centre: the four stop lines are ignored
    assert sorted(ln.dashed for ln in lines) == [False, False, True]
    assert all(ln.closed for ln in lines)


def test_maps_without_a_lane_give_a_clear_error() -> None:
    spec = road.RoadSpec("one_line", road.family_spec("oval").reference, lanes=1, lane_width_m=3.0,
                         left="none", right="solid")
    ground, _ = road.draw_road(spec, 20.0)
    info = MapInfo("x.png", 20.0, ground.x_center_img, ground.y_center_img)
    with pytest.raises(ExtractionError, match=r"found 1 paint line\(s\) \(1\d\d\.\d m solid loop\).*no lane"):
        network.extract_network(np.ascontiguousarray(ground.image), info)
    blank = np.full((200, 200, 3), 90, np.uint8)
    with pytest.raises(ExtractionError, match="no white paint"):
        network.extract_network(blank, info)


def test_a_one_lane_road_gives_a_route_in_each_direction() -> None:
    t = np.linspace(0, 2 * math.pi, 60, endpoint=False)
    spec = road.RoadSpec("ring", np.column_stack([12 * np.cos(t), 8 * np.sin(t)]), lanes=1)
    ground, geo = road.draw_road(spec, 25.0)
    info = MapInfo("x.png", 25.0, ground.x_center_img, ground.y_center_img)
    net = network.extract_network(np.ascontiguousarray(ground.image), info)
    assert len(net.routes) == 2
    a, b = net.routes.values()
    assert {a.direction, b.direction} == {"ccw", "cw"}
    truth = geo.lanes["lane"]
    for r in (a, b):
        d = nearest_on_polyline(truth, r.points, closed=True)[0]
        assert d.mean() <= 0.2 and d.max() <= 0.5


def test_the_routes_written_as_yaml_load_as_a_course(tmp_path) -> None:
    import cv2
    import yaml

    from lane_following.sim.course import load_course

    spec, geo, image, info = _map("hairpin", 20.0)
    net = network.extract_network(image, info)
    assert cv2.imwrite(str(tmp_path / "hairpin.png"), image)
    (tmp_path / "hairpin.yaml").write_text(yaml.safe_dump({
        "field_image_file": "hairpin.png", "pixels_per_meter": info.pixels_per_meter,
        "x_center_img": info.x_center_img, "y_center_img": info.y_center_img}))
    (tmp_path / "routes.yaml").write_text(yaml.safe_dump(network.network_yaml_dict(net, "found", "hairpin.yaml")))
    course = load_course(str(tmp_path / "routes.yaml"))
    assert sorted(course.lanes) == ["inner", "outer"] and course.ground.width == image.shape[1]
    assert course.lane("inner").length_m == pytest.approx(net.routes["inner"].length_m, rel=0.01)
    # The 4.0 m hairpin; the traced points (cm noise every 0.5 m) read a tighter radius at the ends of the arcs.
    assert 2.5 < course.lane("inner").min_radius_m < 4.6
