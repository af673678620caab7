"""The one Gazelle-Sim map reader (lane_following.sim.mapfile), used by sim.course and sim.extract alike."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from lane_following.sim import course, extract, mapfile
from lane_following.sim.mapfile import CourseError, MapFileError, map_frame_from_yaml, parse_angle, read_map_yaml


@pytest.mark.parametrize("value, rad", [
    ("deg(45)", math.pi / 4), ("rad(pi/4)", math.pi / 4), ("rad(0.785)", 0.785), ("deg(-30.5)", math.radians(-30.5)),
    (" rad( 2*pi/8 ) ", math.pi / 4), ("deg(90/2)", math.pi / 4), (0.5, 0.5), (1, 1.0), (-0.25, -0.25),
    ("0.75", 0.75), ("pi/2", math.pi / 2),
])
def test_parse_angle_forms(value, rad) -> None:
    assert parse_angle(value) == pytest.approx(rad, abs=1e-12)


@pytest.mark.parametrize("value", ["north", "deg(x)", "rad()", "deg(1/0)", "deg(1e999)", "nan", "rad(inf)",
                                   "__import__('os')", True, None, [45]])
def test_parse_angle_rejects(value) -> None:
    with pytest.raises(MapFileError):
        parse_angle(value)


def _frame(**north):
    return dict({"pixels_per_meter": 93.0, "x_center_img": 150, "y_center_img": 3200}, **north)


@pytest.mark.parametrize("north, rad", [
    ({}, 0.0), ({"north_angle": "deg(45)"}, math.pi / 4), ({"north_angle": "rad(pi/4)"}, math.pi / 4),
    ({"north_angle": 0.785}, 0.785), ({"north_angle_deg": 45.0}, math.pi / 4),
    ({"north_angle_deg": "90/2"}, math.pi / 4),
    ({"north_angle": "deg(45)", "north_angle_deg": 45.0}, math.pi / 4),
    ({"north_angle": "deg(-45)", "north_angle_deg": 315.0}, -math.pi / 4),  # the same direction
])
def test_north_angle_in_either_spelling(north, rad) -> None:
    ppm, xc, yc, got = map_frame_from_yaml(_frame(**north), "m.yaml")
    assert (ppm, xc, yc) == (93.0, 150.0, 3200.0)
    assert got == pytest.approx(rad, abs=1e-12)


@pytest.mark.parametrize("bad, match", [
    ({"north_angle": "deg(45)", "north_angle_deg": 30.0}, "disagree"),
    ({"north_angle": "deg(x)"}, "north_angle"), ({"north_angle_deg": "deg(45)"}, "north_angle_deg"),
    ({"north_angle_deg": float("nan")}, "north_angle_deg"), ({"pixels_per_meter": 0}, "pixels_per_meter"),
    ({"x_center_img": None}, "x_center_img"), ({"y_center_img": True}, "y_center_img"),
])
def test_frame_errors_name_the_key(bad, match) -> None:
    with pytest.raises(MapFileError, match=match):
        map_frame_from_yaml(dict(_frame(), **bad), "m.yaml")


def _write_map(tmp_path: Path, north_text: str, image_name: str = "field.png", yaml_image: str = "field.png") -> Path:
    cv2.imwrite(str(tmp_path / image_name), np.full((40, 60, 3), 110, np.uint8))
    path = tmp_path / "map.yaml"
    path.write_text("field_image_file: '%s'\npixels_per_meter: 20.0\nx_center_img: 10\ny_center_img: 35\n%s\n"
                    % (yaml_image, north_text))
    return path


@pytest.mark.parametrize("north_text", ["north_angle: deg(45)", "north_angle: rad(pi/4)", "north_angle: rad(0.785)",
                                        "north_angle: 0.785", "north_angle_deg: 45.0"])
def test_course_and_extract_read_a_map_identically(tmp_path, north_text) -> None:
    path = str(_write_map(tmp_path, north_text))
    info = extract.read_map_yaml(path)
    ground = course.load_map_yaml(path)
    assert info == read_map_yaml(path)
    assert (ground.pixels_per_meter, ground.x_center_img, ground.y_center_img, ground.north_angle_rad) == \
        (info.pixels_per_meter, info.x_center_img, info.y_center_img, info.north_angle_rad)
    assert info.north_angle_rad == pytest.approx(0.785 if "0.785" in north_text else math.pi / 4)
    np.testing.assert_allclose(info.pixel_to_world(np.array([[30.0, 15.0]])), ground.pixel_to_world(
        np.array([[30.0, 15.0]])))


def test_image_is_found_case_insensitively_by_both(tmp_path) -> None:
    path = str(_write_map(tmp_path, "north_angle: deg(45)", image_name="reu24.jpg", yaml_image="reu24.JPG"))
    assert read_map_yaml(path).image_path == str(tmp_path / "reu24.jpg")
    assert course.load_map_yaml(path).width == 60


def test_errors_are_course_errors_too(tmp_path) -> None:
    assert issubclass(MapFileError, CourseError) and extract.MapFileError is MapFileError
    assert course.CourseError is CourseError
    with pytest.raises(MapFileError, match="does not exist"):
        read_map_yaml(str(tmp_path / "absent.yaml"))
    (tmp_path / "d.yaml").mkdir()
    with pytest.raises(MapFileError, match="is a directory"):
        read_map_yaml(str(tmp_path / "d.yaml"))
    (tmp_path / "list.yaml").write_text("[1, 2]\n")
    with pytest.raises(MapFileError, match="mapping"):
        read_map_yaml(str(tmp_path / "list.yaml"))
    (tmp_path / "noimg.yaml").write_text("pixels_per_meter: 10\nx_center_img: 0\ny_center_img: 0\n")
    with pytest.raises(MapFileError, match="field_image_file"):
        read_map_yaml(str(tmp_path / "noimg.yaml"))
    assert mapfile.eval_arith("2*(pi-1)") == pytest.approx(2 * (math.pi - 1))
