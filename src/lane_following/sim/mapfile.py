"""The one reader of Gazelle-Sim map YAMLs (and of the map frame our centreline YAMLs repeat).

A Gazelle-Sim map YAML names a photo of the ground and its pixel <-> metre frame::

    field_image_file: 'lotH.jpg'   # relative to the YAML; matched case-insensitively ('reu24.JPG')
    pixels_per_meter: 93.0
    x_center_img: 150              # pixel (u, v) of the map origin
    y_center_img: 3200
    north_angle: deg(45)           # a number (rad, as rosparam reads it), 'deg(X)' or 'rad(X)'

Our centreline YAML (written by :mod:`lane_following.sim.extract`) repeats the frame with ``north_angle_deg``
(a plain number of degrees) instead of ``north_angle``.  :func:`map_frame_from_yaml` reads either spelling, so
:mod:`lane_following.sim.course` (the simulator's ground) and :mod:`lane_following.sim.extract` (centrelines
from the photo) agree on every value, ``rad(pi/4)`` included.
"""
from __future__ import annotations

import ast
import dataclasses
import math
import operator
import os
import re
from typing import Any, Dict, Mapping, Tuple

import numpy as np
import yaml


class CourseError(ValueError):
    """A course, a map or a centreline file is missing, malformed or inconsistent."""


class MapFileError(CourseError):
    """A map YAML, waypoint file or course YAML is missing, malformed or inconsistent."""


_ANGLE_RE = re.compile(r"^\s*(deg|rad)\s*\((.*)\)\s*$")
_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}


def eval_arith(text: str) -> float:
    """Evaluate a numeric expression of numbers, ``pi``, ``+ - * / **`` and parentheses (nothing else).

    Raises:
        MapFileError: anything else, or an expression that does not evaluate (division by zero, overflow).
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        raise MapFileError("not a numeric expression: %r" % text) from None

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            try:
                return float(_BINOPS[type(node.op)](ev(node.left), ev(node.right)))
            except (ZeroDivisionError, OverflowError):
                raise MapFileError("numeric expression %r does not evaluate" % text) from None
        raise MapFileError("unsupported element in numeric expression %r" % text)

    return ev(tree)


def parse_angle(value: Any) -> float:
    """An angle as ROS parameter files write it -> radians.

    Accepts a number (radians, as rosparam does), ``'deg(45)'``, ``'rad(0.785)'``, ``'rad(pi/4)'`` or a
    numeric string (radians); inside the parentheses: numbers, ``pi`` and ``+ - * / **``.

    Raises:
        MapFileError: anything else, or a non-finite result.
    """
    if isinstance(value, bool):
        raise MapFileError("angle must be a number or 'deg(...)'/'rad(...)', got %r" % (value,))
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        m = _ANGLE_RE.match(value)
        if m:
            v = eval_arith(m.group(2))
            out = math.radians(v) if m.group(1) == "deg" else v
        else:
            out = eval_arith(value)
    else:
        raise MapFileError("angle must be a number or 'deg(...)'/'rad(...)', got %r" % (value,))
    if not math.isfinite(out):
        raise MapFileError("angle %r is not finite" % (value,))
    return out


def read_yaml(path: str) -> Any:
    """The parsed content of a YAML file.

    Raises:
        MapFileError: a directory, a missing or unreadable file, or invalid YAML.
    """
    if os.path.isdir(path):
        raise MapFileError("cannot read %s: is a directory" % path)
    try:
        with open(path, "r", encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except OSError as exc:
        raise MapFileError("cannot read %s: %s" % (path, exc.strerror or exc)) from None
    except yaml.YAMLError as exc:
        raise MapFileError("%s is not valid YAML: %s" % (path, str(exc).splitlines()[0])) from None


def read_yaml_mapping(path: str) -> Dict[str, Any]:
    """:func:`read_yaml` of a file that must hold a mapping."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise MapFileError("%s must hold a YAML mapping, got %s" % (path, type(data).__name__))
    return data


def map_number(data: Mapping[str, Any], key: str, where: str, positive: bool = False) -> float:
    """``data[key]`` as a finite float (a number, or a string :func:`eval_arith` accepts); > 0 if ``positive``.

    Raises:
        MapFileError: the key is missing or its value is not such a number.
    """
    if key not in data:
        raise MapFileError("%s: missing key %r" % (where, key))
    val = data[key]
    if isinstance(val, str):
        try:
            val = eval_arith(val)
        except MapFileError:
            raise MapFileError("%s: %s must be a number, got %r" % (where, key, data[key])) from None
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(float(val)):
        raise MapFileError("%s: %s must be a finite number, got %r" % (where, key, data[key]))
    if positive and float(val) <= 0:
        raise MapFileError("%s: %s must be > 0, got %r" % (where, key, val))
    return float(val)


def north_angle_from_yaml(data: Mapping[str, Any], where: str) -> float:
    """The map's north angle (rad) from ``north_angle`` (Gazelle-Sim: rad or ``deg(...)``/``rad(...)``) or
    ``north_angle_deg`` (ours: degrees); 0 when neither is given.

    Raises:
        MapFileError: a bad value, or both keys given with different angles.
    """
    north = None
    if "north_angle" in data:
        try:
            north = parse_angle(data["north_angle"])
        except MapFileError as exc:
            raise MapFileError("%s: north_angle: %s" % (where, exc)) from None
    if "north_angle_deg" in data:
        north_deg = math.radians(map_number(data, "north_angle_deg", where))
        if north is not None and abs(math.remainder(north - north_deg, 2.0 * math.pi)) > 1e-6:
            raise MapFileError("%s: north_angle (%r) and north_angle_deg (%r) disagree"
                               % (where, data["north_angle"], data["north_angle_deg"]))
        north = north_deg if north is None else north
    return 0.0 if north is None else north


def map_frame_from_yaml(data: Mapping[str, Any], where: str) -> Tuple[float, float, float, float]:
    """``(pixels_per_meter, x_center_img, y_center_img, north_angle_rad)`` of a map or centreline mapping.

    Raises:
        MapFileError: a missing key or a bad value (``pixels_per_meter`` must be > 0).
    """
    ppm = map_number(data, "pixels_per_meter", where, positive=True)
    xc = map_number(data, "x_center_img", where)
    yc = map_number(data, "y_center_img", where)
    return ppm, xc, yc, north_angle_from_yaml(data, where)


def find_file(directory: str, name: str) -> str:
    """``name`` relative to ``directory``, falling back to a case-insensitive match of the base name (maps
    written on case-insensitive file systems name 'reu24.JPG' for 'reu24.jpg'); the plain joined path when
    nothing matches (the caller reports it missing)."""
    path = name if os.path.isabs(name) else os.path.join(directory, name)
    if os.path.isfile(path):
        return path
    folder, base = os.path.split(path)
    try:
        for entry in sorted(os.listdir(folder or ".")):
            if entry.lower() == base.lower() and os.path.isfile(os.path.join(folder, entry)):
                return os.path.join(folder, entry)
    except OSError:
        pass
    return path


@dataclasses.dataclass(frozen=True)
class MapInfo:
    """A Gazelle-Sim map YAML: the photo and its pixel <-> metre frame.

    Attributes:
        image_path: the photo (``field_image_file`` resolved against the YAML's folder; it may not exist).
        pixels_per_meter: px/m.
        x_center_img, y_center_img: pixel (u, v) of the map origin.
        north_angle_rad: angle of geographic north in the map frame, rad (GPS only).
        yaml_name: base name of the map YAML (for provenance).
    """

    image_path: str
    pixels_per_meter: float
    x_center_img: float
    y_center_img: float
    north_angle_rad: float = 0.0
    yaml_name: str = ""

    @property
    def north_angle_deg(self) -> float:
        return math.degrees(self.north_angle_rad)

    def pixel_to_world(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) float pixel (u right, v down) -> (N, 2) float64 metres (x right, y up)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return np.stack([(uv[:, 0] - self.x_center_img) / self.pixels_per_meter,
                         (self.y_center_img - uv[:, 1]) / self.pixels_per_meter], axis=1)

    def world_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) metres -> (N, 2) float64 pixels (inverse of :meth:`pixel_to_world`)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.stack([xy[:, 0] * self.pixels_per_meter + self.x_center_img,
                         self.y_center_img - xy[:, 1] * self.pixels_per_meter], axis=1)


def read_map_yaml(path: str) -> MapInfo:
    """Read a Gazelle-Sim map YAML (``field_image_file``, ``pixels_per_meter``, ``x_center_img``,
    ``y_center_img``, optional ``north_angle`` or ``north_angle_deg``).  The image itself is not opened.

    Raises:
        MapFileError: a missing file or key, a bad value.
    """
    if not os.path.exists(path):
        raise MapFileError("map YAML %s does not exist" % path)
    data = read_yaml_mapping(path)
    image = data.get("field_image_file")
    if not isinstance(image, str) or not image:
        raise MapFileError("%s: missing or empty field_image_file (not a Gazelle-Sim map YAML)" % path)
    ppm, xc, yc, north = map_frame_from_yaml(data, path)
    return MapInfo(image_path=find_file(os.path.dirname(os.path.abspath(path)), image), pixels_per_meter=ppm,
                   x_center_img=xc, y_center_img=yc, north_angle_rad=north, yaml_name=os.path.basename(path))


__all__ = ["CourseError", "MapFileError", "MapInfo", "eval_arith", "find_file", "map_frame_from_yaml",
           "map_number", "north_angle_from_yaml", "parse_angle", "read_map_yaml", "read_yaml", "read_yaml_mapping"]
