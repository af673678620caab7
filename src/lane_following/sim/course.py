"""Simulator courses: a top-down ground map plus the lanes driven on it.

The paper validated its algorithms in Gazelle-Sim on a drone photo of the Lot H course before driving the
real one (section III-A); its laps are 97.54 m (outer lane, counter-clockwise) and 78.67 m (inner lane,
clockwise), with a sharp turn of about 4 m radius on the inner lane (section VIII).  This module provides

- :class:`GroundMap`: a top-down image in Gazelle-Sim's map format (``pixels_per_meter``, ``x_center_img``,
  ``y_center_img``, ``north_angle``), with the world <-> pixel transforms of the simulator interface:
  pixel ``(u, v)`` -> ``x = (u - x_center_img) / ppm``, ``y = (y_center_img - v) / ppm`` (x right, y up, m);
- :class:`Course`: a ground map, its lanes (:class:`lane_following.sim.geometry.Lane`, keys ``'outer'`` and
  ``'inner'``) and start positions;
- :func:`lot_h_replica`: the embedded default, a procedural replica of Lot H drawn by our own code (no
  files; nothing of the real photo is used, only measured facts: lane width, paint width, dash pattern,
  lap lengths, corner radii, the kinds of wear);
- :func:`load_course`: any Gazelle-Sim map yaml + image with lanes from our centreline YAML;
- :func:`course_info`: lap length, minimum radius and driving direction per lane.

Our centreline YAML (written by the course extractor)::

    name: lot_h
    frame: "map image frame of lotH.yaml"      # the map yaml (relative to this file), or a 'map:' key
    pixels_per_meter: 93.0
    x_center_img: 150
    y_center_img: 3200
    north_angle_deg: 45.0
    lanes:
      outer: {direction: ccw, width_m: 3.0, points: [[x, y], ...]}   # metres, driving order
      inner: {direction: cw, width_m: 3.0, points: [[x, y], ...]}
    start: {outer: 0.0, inner: 0.0}           # optional, arc length (m)

A course YAML names both files (paths relative to it): ``{name: ..., map: lotH.yaml, centerline:
lanes.yaml, start: {...}}``.
"""
from __future__ import annotations

import functools
import math
import os
import re
from typing import Any, Dict, Optional, Sequence, Tuple

import cv2
import numpy as np

from lane_following.sim import mapfile, paint
from lane_following.sim.geometry import Lane, LaneError, polygon_area
from lane_following.sim.mapfile import CourseError, map_frame_from_yaml, parse_angle, read_yaml_mapping


# --------------------------------------------------------------------------
# Facts of the Lot H course (paper sections III-A and VIII; measured on the drone photo)
# --------------------------------------------------------------------------

LANE_WIDTH_M = 3.0  # m, between the centres of the boundary lines
PAINT_WIDTH_M = 0.12  # m
DASH_M = 1.5  # m, centre-line dash length
GAP_RANGE_M = (1.1, 1.5)  # m, centre-line gaps
# The dashed centre line of the replica: a rounded quadrilateral, tangent-polygon vertices (m, world frame of
# the replica, counter-clockwise from the lower-left) and corner radii (m).  The lanes are its offsets by
# +-1.5 m, so the inner lane's lower-left corner has radius 5.5 - 1.5 = 4.0 m (the paper's sharp turn), and
# the laps are about 98.7 m (outer) and 79.8 m (inner); the other corners of the real course are wider.
LOT_H_CENTRE_VERTICES = ((3.76, 2.6), (30.3, 2.4), (30.4, 28.8), (3.7, 28.6))
LOT_H_CENTRE_RADII = (5.5, 11.0, 11.5, 10.0)
LOT_H_EXTENT_M = (-9.5, 43.5, -9.0, 41.0)  # xmin, xmax, ymin, ymax of the replica's map (m)
PAINT_BGR = (226.0, 230.0, 232.0)
YELLOW_FADED_BGR = (70.0, 150.0, 170.0)
YELLOW_BGR = (40.0, 200.0, 225.0)
MAX_MAP_SIDE_PX = 16000  # cv2 warps address source pixels with 16-bit integers


# --------------------------------------------------------------------------
# Ground map
# --------------------------------------------------------------------------

class GroundMap:
    """A top-down ground image with its metric frame (Gazelle-Sim map format).

    Args:
        image: ``(H, W, 3) uint8`` BGR top-down image; kept by reference and marked read-only (do not
            modify it afterwards; use :meth:`with_image` for a changed copy).
        pixels_per_meter: map scale (px/m).
        x_center_img: image column ``u`` of the world origin (px).
        y_center_img: image row ``v`` of the world origin (px).
        north_angle_rad: angle of geographic north in the world frame (rad; informational, GPS only).
        name: a label.

    Raises:
        CourseError: malformed image or non-finite / non-positive scale.
    """

    def __init__(self, image: np.ndarray, pixels_per_meter: float, x_center_img: float, y_center_img: float,
                 north_angle_rad: float = 0.0, name: str = "") -> None:
        if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
            raise CourseError("ground image must be an (H, W, 3) uint8 BGR array, got %s"
                              % (getattr(image, "shape", type(image)),))
        if image.dtype != np.uint8:
            raise CourseError("ground image must be uint8, got %s" % image.dtype)
        if min(image.shape[:2]) < 2 or max(image.shape[:2]) > MAX_MAP_SIDE_PX:
            raise CourseError("ground image size %s outside 2..%d px" % (image.shape[:2], MAX_MAP_SIDE_PX))
        vals = {"pixels_per_meter": pixels_per_meter, "x_center_img": x_center_img,
                "y_center_img": y_center_img, "north_angle_rad": north_angle_rad}
        for key, val in vals.items():
            if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(float(val)):
                raise CourseError("%s must be a finite number, got %r" % (key, val))
        if float(pixels_per_meter) <= 0.0:
            raise CourseError("pixels_per_meter must be > 0, got %r" % pixels_per_meter)
        view = image.view()
        view.flags.writeable = False
        self._image = view
        self.pixels_per_meter = float(pixels_per_meter)
        self.x_center_img = float(x_center_img)
        self.y_center_img = float(y_center_img)
        self.north_angle_rad = float(north_angle_rad)
        self.name = str(name)
        self._background = None  # type: Optional[Tuple[int, int, int]]

    @property
    def image(self) -> np.ndarray:
        """``(H, W, 3) uint8`` BGR, read-only."""
        return self._image

    @property
    def width(self) -> int:
        return int(self._image.shape[1])

    @property
    def height(self) -> int:
        return int(self._image.shape[0])

    @property
    def extent_m(self) -> Tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the image area in the world frame (m)."""
        p = self.pixels_per_meter
        return ((-0.5 - self.x_center_img) / p, (self.width - 0.5 - self.x_center_img) / p,
                (self.y_center_img - self.height + 0.5) / p, (self.y_center_img + 0.5) / p)

    @property
    def world_from_pixel_matrix(self) -> np.ndarray:
        """``(3, 3)`` float64 affine: homogeneous pixel ``(u, v, 1)`` -> world ``(x, y, 1)`` (m)."""
        p = self.pixels_per_meter
        return np.array([[1.0 / p, 0.0, -self.x_center_img / p],
                         [0.0, -1.0 / p, self.y_center_img / p],
                         [0.0, 0.0, 1.0]])

    def world_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(N, 2)`` (m) -> map pixels ``(N, 2)`` float64 ``(u, v)``."""
        q = _as_xy(xy, "xy")
        return np.column_stack([q[:, 0] * self.pixels_per_meter + self.x_center_img,
                                self.y_center_img - q[:, 1] * self.pixels_per_meter])

    def pixel_to_world(self, uv: np.ndarray) -> np.ndarray:
        """Map pixels ``(N, 2)`` ``(u, v)`` -> world points ``(N, 2)`` float64 (m)."""
        q = _as_xy(uv, "uv")
        return np.column_stack([(q[:, 0] - self.x_center_img) / self.pixels_per_meter,
                                (self.y_center_img - q[:, 1]) / self.pixels_per_meter])

    def with_image(self, image: np.ndarray, name: Optional[str] = None) -> "GroundMap":
        """The same frame with another image of the same size (e.g. with baked conditions)."""
        if getattr(image, "shape", None) != self._image.shape:
            raise CourseError("with_image: shape %s differs from the map's %s"
                              % (getattr(image, "shape", None), self._image.shape))
        return GroundMap(image, self.pixels_per_meter, self.x_center_img, self.y_center_img,
                         self.north_angle_rad, self.name if name is None else name)

    @property
    def background_bgr(self) -> Tuple[int, int, int]:
        """Median colour of the image's border: what the camera sees beyond the map's edge."""
        if self._background is None:
            im = self._image
            border = np.concatenate([im[0], im[-1], im[:, 0], im[:, -1]], axis=0)
            med = np.median(border.reshape(-1, 3), axis=0)
            self._background = (int(med[0]), int(med[1]), int(med[2]))
        return self._background

    def __repr__(self) -> str:
        return "GroundMap(%r, %dx%d px, %.1f px/m)" % (self.name, self.width, self.height, self.pixels_per_meter)


def _as_xy(xy: Any, what: str) -> np.ndarray:
    try:
        q = np.asarray(xy, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CourseError("%s must be an (N, 2) array of numbers: %s" % (what, exc)) from None
    if q.ndim == 1 and q.shape[0] == 2:
        q = q.reshape(1, 2)
    if q.ndim != 2 or q.shape[1] != 2:
        raise CourseError("%s must have shape (N, 2), got %s" % (what, q.shape))
    return q


# --------------------------------------------------------------------------
# Course
# --------------------------------------------------------------------------

class Course:
    """A ground map and the lanes driven on it.

    Args:
        name: a label.
        lanes: lanes by name (``'outer'``, ``'inner'``), in the ground map's world frame.
        ground: the top-down map.
        start: start arc length per lane (m); missing lanes start at 0.

    Raises:
        CourseError: no lanes, or a start for an unknown lane / a non-finite start.
    """

    def __init__(self, name: str, lanes: Dict[str, Lane], ground: GroundMap,
                 start: Optional[Dict[str, float]] = None) -> None:
        if not lanes:
            raise CourseError("course %r has no lanes" % name)
        for key, lane in lanes.items():
            if not isinstance(lane, Lane):
                raise CourseError("course %r: lane %r is not a Lane" % (name, key))
        start = dict(start or {})
        for key, s in start.items():
            if key not in lanes:
                raise CourseError("course %r: start given for unknown lane %r" % (name, key))
            if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(float(s)):
                raise CourseError("course %r: start of %r must be a finite number (m), got %r" % (name, key, s))
        self.name = str(name)
        self.lanes = dict(lanes)
        self.ground = ground
        self.start = {key: float(lanes[key].wrap_s(float(start.get(key, 0.0)))) for key in lanes}

    def lane(self, name: str) -> Lane:
        """The lane called ``name``; :class:`CourseError` listing the lanes otherwise."""
        try:
            return self.lanes[name]
        except KeyError:
            raise CourseError("course %r has no lane %r (lanes: %s)"
                              % (self.name, name, ", ".join(sorted(self.lanes)))) from None

    def start_pose(self, lane: str) -> Tuple[float, float, float]:
        """``(x, y, yaw)`` (m, m, rad) of the lane centre at the lane's start arc length."""
        return self.lane(lane).pose_at(self.start[lane])

    def __repr__(self) -> str:
        return "Course(%r, lanes=%s, %r)" % (self.name, sorted(self.lanes), self.ground)


def course_info(course: Course) -> Dict[str, Any]:
    """Summary of a course: per lane ``length_m``, ``min_radius_m``, ``direction`` (plus width, start).

    Returns:
        A JSON-serialisable dict ``{name, pixels_per_meter, image_size_px, extent_m, lanes: {name: {...}}}``.
    """
    lanes = {}
    for key, lane in course.lanes.items():
        lanes[key] = {"length_m": round(lane.length_m, 3),
                      "min_radius_m": None if not math.isfinite(lane.min_radius_m) else round(lane.min_radius_m, 3),
                      "direction": lane.direction,
                      "width_m": lane.width_m,
                      "closed": lane.closed,
                      "start_s_m": round(course.start[key], 3)}
    g = course.ground
    return {"name": course.name,
            "pixels_per_meter": g.pixels_per_meter,
            "image_size_px": [g.width, g.height],
            "extent_m": [round(v, 3) for v in g.extent_m],
            "lanes": lanes}


# --------------------------------------------------------------------------
# The procedural Lot H replica
# --------------------------------------------------------------------------

def rounded_polygon(vertices: Sequence[Tuple[float, float]], radii: Sequence[float],
                    step_m: float = 0.02) -> Tuple[np.ndarray, np.ndarray]:
    """A convex polygon with circular-arc corners, sampled densely.

    Args:
        vertices: ``K`` tangent-polygon vertices (m), counter-clockwise.
        radii: corner radius per vertex (m), small enough that neighbouring arcs do not overlap.
        step_m: sampling step (m).

    Returns:
        ``(points (N, 2), normals (N, 2))`` float64: counter-clockwise points and their exact unit LEFT
        normals (pointing into the polygon), so offset curves are ``points + d * normals``.

    Raises:
        CourseError: a non-convex / clockwise polygon or radii too large for the sides.
    """
    v = np.asarray(vertices, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    k = len(v)
    if k < 3 or r.shape != (k,) or np.any(r <= 0):
        raise CourseError("rounded_polygon needs >= 3 vertices and one positive radius each")
    if polygon_area(v) <= 0:
        raise CourseError("rounded_polygon vertices must be counter-clockwise")
    corners = []
    for i in range(k):
        a = v[i - 1] - v[i]
        b = v[(i + 1) % k] - v[i]
        a /= np.linalg.norm(a)
        b /= np.linalg.norm(b)
        if a[0] * b[1] - a[1] * b[0] > 0:  # the turn at a convex ccw vertex has b to the right of a
            raise CourseError("rounded_polygon: vertex %d is not convex" % i)
        half = 0.5 * math.acos(float(np.clip(np.dot(a, b), -1.0, 1.0)))
        t = r[i] / math.tan(half)
        bis = (a + b) / np.linalg.norm(a + b)
        corners.append((v[i] + a * t, v[i] + b * t, v[i] + bis * r[i] / math.sin(half), r[i], t))
    for i in range(k):
        side = np.linalg.norm(v[(i + 1) % k] - v[i])
        if corners[i][4] + corners[(i + 1) % k][4] > side + 1e-9:
            raise CourseError("rounded_polygon: radii %g and %g do not fit on side %d (%.2f m)"
                              % (r[i], r[(i + 1) % k], i, side))
    pts, nrm = [], []
    for i in range(k):
        t_in, t_out, c, rad, _ = corners[i]
        a0 = math.atan2(t_in[1] - c[1], t_in[0] - c[0])
        a1 = math.atan2(t_out[1] - c[1], t_out[0] - c[0])
        sweep = (a1 - a0) % (2.0 * math.pi)
        m = max(2, int(math.ceil(sweep * rad / step_m)))
        ang = a0 + sweep * np.arange(m) / m
        radial = np.column_stack([np.cos(ang), np.sin(ang)])
        pts.append(c + rad * radial)
        nrm.append(-radial)
        nxt = corners[(i + 1) % k][0]
        d = nxt - t_out
        length = float(np.linalg.norm(d))
        m = max(1, int(math.ceil(length / step_m)))
        pts.append(t_out + d * (np.arange(m) / m)[:, None])
        u = d / max(length, 1e-12)
        nrm.append(np.tile([-u[1], u[0]], (m, 1)))
    return np.vstack(pts), np.vstack(nrm)


def _closed_cumlen(points: np.ndarray) -> np.ndarray:
    ring = np.vstack([points, points[:1]])
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ring, axis=0).T))])


def _resample_closed(points: np.ndarray, step_m: float) -> np.ndarray:
    cum = _closed_cumlen(points)
    n = max(3, int(round(cum[-1] / step_m)))
    s = np.arange(n) * (cum[-1] / n)
    ring = np.vstack([points, points[:1]])
    return np.column_stack([np.interp(s, cum, ring[:, 0]), np.interp(s, cum, ring[:, 1])])


def lot_h_geometry() -> Dict[str, np.ndarray]:
    """The replica's line geometry in the world frame (m), no drawing.

    Returns:
        Dict of ``(N, 2)`` float64 closed polylines: ``'centre'`` (dashed line, ccw), ``'outer_edge'``,
        ``'inner_edge'`` (solid lines, ccw), ``'outer'`` (outer lane centreline, ccw = driving order) and
        ``'inner'`` (inner lane centreline, cw = driving order).
    """
    c, n = rounded_polygon(LOT_H_CENTRE_VERTICES, LOT_H_CENTRE_RADII)
    h = 0.5 * LANE_WIDTH_M
    return {"centre": c,
            "outer_edge": c - LANE_WIDTH_M * n,
            "inner_edge": c + LANE_WIDTH_M * n,
            "outer": c - h * n,
            "inner": (c + h * n)[::-1].copy()}


def _lot_h_lanes() -> Dict[str, Lane]:
    geo = lot_h_geometry()
    return {"outer": Lane("outer", _resample_closed(geo["outer"], 0.05), "ccw", LANE_WIDTH_M, closed=True),
            "inner": Lane("inner", _resample_closed(geo["inner"], 0.05), "cw", LANE_WIDTH_M, closed=True)}


def _fill_region(shape: Tuple[int, int], polygon_px: np.ndarray) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [paint.to_cv_points(polygon_px)], 255, cv2.LINE_AA, paint.SHIFT)
    return m


def _parking_lines(layer: np.ndarray, ppm: float, rng: np.random.Generator, groups: int) -> None:
    """Old stall lines: families of parallel (often doubled) segments at +-45 deg, like Lot H's."""
    h, w = layer.shape
    for _ in range(groups):
        ang = float(rng.choice([np.pi / 4, -np.pi / 4])) + rng.normal(0, 0.01)
        d = np.array([math.cos(ang), math.sin(ang)])
        across = np.array([math.cos(ang + math.pi / 2 + rng.normal(0, 0.02)),
                           math.sin(ang + math.pi / 2 + rng.normal(0, 0.02))])
        origin = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        count = int(rng.integers(2, 7))
        length = rng.uniform(4.5, 6.0) * ppm
        spacing = rng.uniform(2.6, 2.9) * ppm
        double = rng.uniform() < 0.6
        for j in range(count):
            base = origin + across * j * spacing
            for off in ((0.0, 0.3) if double else (0.0,)):
                p0 = base + across * off * ppm
                draw = np.vstack([p0, p0 + d * length])
                paint.draw_polyline(layer, draw, 0.1 * ppm, int(rng.integers(110, 220)))
        if rng.uniform() < 0.5:  # the line joining the stall ends
            p0 = origin + d * length
            paint.draw_polyline(layer, np.vstack([p0, p0 + across * (count - 1) * spacing]), 0.1 * ppm,
                                int(rng.integers(110, 200)))


def draw_lot_h(ground_ppm: float, seed: int, stop_bars: bool = False) -> GroundMap:
    """Draw the replica's top-down texture.

    Args:
        ground_ppm: map scale (px/m), 10-200.
        seed: texture seed (wear, cracks, patches, dash gaps).
        stop_bars: also paint the two yellow stop bars across the left side that the paper's simulator map
            had (digitally added to its photo; the real course has none).

    Returns:
        The :class:`GroundMap` (world origin at the replica's origin, north at 45 deg like Lot H's map).

    Raises:
        CourseError: ``ground_ppm`` outside 10-200 or not finite.
    """
    if isinstance(ground_ppm, bool) or not isinstance(ground_ppm, (int, float)) or not math.isfinite(ground_ppm) \
            or not 10.0 <= float(ground_ppm) <= 200.0:
        raise CourseError("Lot H replica: pixels per metre must be within 10-200, got %r" % (ground_ppm,))
    ppm = float(ground_ppm)
    rng = np.random.default_rng(int(seed))
    xmin, xmax, ymin, ymax = LOT_H_EXTENT_M
    w = int(round((xmax - xmin) * ppm))
    h = int(round((ymax - ymin) * ppm))
    if max(w, h) > MAX_MAP_SIDE_PX:
        raise CourseError("pixels_per_meter %.1f makes a %dx%d map, above %d px" % (ppm, w, h, MAX_MAP_SIDE_PX))
    frame = GroundMap(np.zeros((2, 2, 3), np.uint8), ppm, -xmin * ppm, ymax * ppm, math.radians(45.0))
    geo = lot_h_geometry()
    px = {key: frame.world_to_pixel(val) for key, val in geo.items()}
    shape = (h, w)
    area_m2 = (xmax - xmin) * (ymax - ymin)

    # Asphalt, repaired patches with sealed seams, black crack sealant, cracks, tyre marks.
    lum = paint.asphalt_luminance(shape, ppm, rng)
    tone = np.zeros(shape, np.float32)
    seams = np.zeros(shape, np.uint8)
    paint.draw_patches(tone, seams, ppm, int(area_m2 / 80), rng)
    lum += tone
    paint.darken(lum, seams, 0.45)
    dark = np.zeros(shape, np.uint8)
    paint.draw_sealant_lines(dark, ppm, int(area_m2 / 120), rng)
    paint.darken(lum, dark, 0.6)
    _, nrm = rounded_polygon(LOT_H_CENTRE_VERTICES, LOT_H_CENTRE_RADII)
    trails = [frame.world_to_pixel(geo["centre"] + rng.uniform(-2.8, 2.8) * nrm) for _ in range(10)]
    dark[...] = 0
    paint.draw_tyre_marks(dark, trails, ppm, rng)
    paint.darken(lum, cv2.GaussianBlur(dark, (0, 0), 0.04 * ppm + 0.5), 0.35)
    cracks = np.zeros(shape, np.uint8)
    paint.draw_cracks(cracks, ppm, int(area_m2 / 10), rng)
    paint.draw_alligator(cracks, ppm, int(area_m2 / 90), rng)
    paint.darken(lum, cracks, 0.45)
    img = paint.colourize(lum, ppm, rng)
    del lum, tone, seams, dark, cracks

    # Grass beyond the lot: a strip along the bottom and the top-right corner (as on the real lot).
    gmask = np.zeros(shape, np.uint8)
    bottom = frame.world_to_pixel(np.array([[xmin - 1, ymin - 1], [xmax + 1, ymin - 1],
                                            [xmax + 1, -2.4], [xmin - 1, -2.4]]))
    corner = frame.world_to_pixel(np.array([[23.0, ymax + 1], [xmax + 1, ymax + 1], [xmax + 1, 23.5]]))
    for poly in (bottom, corner):
        pts = paint.to_cv_points(poly)
        cv2.fillPoly(gmask, [pts], 255, cv2.LINE_AA, paint.SHIFT)
        x, y, bw, bh = cv2.boundingRect(pts >> paint.SHIFT)
        x0, y0, x1, y1 = max(x - 2, 0), max(y - 2, 0), min(x + bw + 2, w), min(y + bh + 2, h)
        if x1 > x0 and y1 > y0:
            sub = img[y0:y1, x0:x1].copy()
            paint.blend_image(sub, np.ascontiguousarray(gmask[y0:y1, x0:x1]), paint.grass((y1 - y0, x1 - x0), ppm, rng))
            img[y0:y1, x0:x1] = sub

    # Old parking-stall lines (faded yellow, a few faded white), kept off the driving lanes.
    off_road = 255 - _fill_region(shape, frame.world_to_pixel(geo["centre"] - (LANE_WIDTH_M + 0.6) * nrm))
    off_road = np.maximum(off_road, _fill_region(shape, frame.world_to_pixel(
        geo["centre"] + (LANE_WIDTH_M + 0.6) * nrm)))
    off_road = np.minimum(off_road, 255 - gmask)
    stalls = np.zeros(shape, np.uint8)
    _parking_lines(stalls, ppm, rng, int(area_m2 / 110))
    stalls = np.minimum(stalls, off_road)
    alpha = paint.paint_wear(stalls, ppm, rng, strength=0.6)
    paint.blend_colour(img, alpha, YELLOW_FADED_BGR)
    whites = np.zeros(shape, np.uint8)
    _parking_lines(whites, ppm, rng, 3)
    whites = np.minimum(whites, off_road)
    paint.blend_colour(img, paint.paint_wear(whites, ppm, rng, strength=0.8) * np.float32(0.6), PAINT_BGR)

    # Lane paint: solid outer and inner edges, dashed centre line; worn.
    lanes_layer = np.zeros(shape, np.uint8)
    wpx = PAINT_WIDTH_M * ppm
    paint.draw_polyline(lanes_layer, px["outer_edge"], wpx, closed=True)
    paint.draw_polyline(lanes_layer, px["inner_edge"], wpx, closed=True)
    cum = _closed_cumlen(geo["centre"])
    for s0, s1 in paint.dash_intervals(cum[-1], DASH_M, GAP_RANGE_M[0], GAP_RANGE_M[1], rng,
                                       phase_m=float(rng.uniform(0, 2.5))):
        dash = paint.sub_curve(geo["centre"], cum, cum[-1], s0, s1, 0.1)
        paint.draw_polyline(lanes_layer, frame.world_to_pixel(dash), wpx)
    alpha = paint.paint_wear(lanes_layer, ppm, rng, strength=0.3)
    paint.blend_colour(img, alpha, PAINT_BGR)

    if stop_bars:
        bars = np.zeros(shape, np.uint8)
        for y_bar in (11.7, 16.8):  # m, across both lanes of the left side
            x_in = float(np.interp(y_bar, *_side_profile(geo["inner_edge"], y_bar)))
            x_out = float(np.interp(y_bar, *_side_profile(geo["outer_edge"], y_bar)))
            seg = frame.world_to_pixel(np.array([[x_out, y_bar], [x_in, y_bar]]))
            paint.draw_polyline(bars, seg, 0.3 * ppm)
        paint.blend_colour(img, paint.paint_wear(bars, ppm, rng, strength=0.15), YELLOW_BGR)
    return GroundMap(img, ppm, -xmin * ppm, ymax * ppm, math.radians(45.0), name="lot_h_replica")


def _side_profile(line: np.ndarray, y: float) -> Tuple[np.ndarray, np.ndarray]:
    """(y, x) samples of the left side (x < centre) of a closed line around height ``y``, sorted by y."""
    left = line[line[:, 0] < np.mean(line[:, 0])]
    near = left[np.abs(left[:, 1] - y) < 2.0]
    order = np.argsort(near[:, 1])
    return near[order, 1], near[order, 0]


@functools.lru_cache(maxsize=4)
def lot_h_replica(seed: int = 0, ppm: float = 50.0, stop_bars: bool = False) -> Course:
    """The embedded default course: a procedural replica of Lot H (sections III-A, VIII).

    Two 3.0 m lanes around a rounded quadrilateral: the outer lane driven counter-clockwise (lap about
    98.7 m), the inner lane clockwise (about 79.8 m), four corners per lap, the inner lane's lower-left corner
    of 4.0 m radius; solid edge lines, a dashed centre line (1.5 m dashes, 1.1-1.5 m gaps), paint 0.12 m;
    worn asphalt with cracks, patches, crack sealant, tyre marks and old parking lines.  Results are cached
    (the image is read-only), so calling it again is free.

    Args:
        seed: texture seed (the geometry is fixed).
        ppm: texture scale (px/m), 10-200.
        stop_bars: paint the two yellow stop bars of the paper's simulator map.

    Returns:
        :class:`Course` named ``'lot_h_replica'``; the outer lane starts mid-way along the bottom side
        heading east, the inner lane mid-way up the left side heading north (just after the sharp corner).

    Raises:
        CourseError: ``ppm`` outside 10-200 or not finite.
    """
    ground = draw_lot_h(ppm, int(seed), bool(stop_bars))
    lanes = _lot_h_lanes()
    start = {"outer": float(lanes["outer"].project(17.0, 0.9).s_m),
             "inner": float(lanes["inner"].project(5.2, 15.6).s_m)}
    return Course("lot_h_replica", lanes, ground, start)


# --------------------------------------------------------------------------
# Loading Gazelle-Sim maps and our centreline / course YAML
# --------------------------------------------------------------------------

def _find_file(directory: str, name: str) -> str:
    """``name`` relative to ``directory`` (case-insensitive fallback, see :func:`mapfile.find_file`)."""
    path = mapfile.find_file(directory, name)
    if os.path.isdir(path):
        raise CourseError("%s is a directory, not a file" % path)
    if not os.path.isfile(path):
        raise CourseError("file %s not found" % path)
    return path


def load_map_yaml(path: str) -> GroundMap:
    """Load a Gazelle-Sim map (read by :func:`lane_following.sim.mapfile.read_map_yaml`) and its image.

    Raises:
        CourseError: missing keys, bad values, a missing or unreadable image.
    """
    info = mapfile.read_map_yaml(path)
    if not os.path.isfile(info.image_path):
        raise CourseError("%s: image file %s not found" % (path, info.image_path))
    img = cv2.imread(info.image_path, cv2.IMREAD_COLOR)
    if img is None:
        raise CourseError("%s: cannot decode image %s" % (path, info.image_path))
    name = os.path.splitext(os.path.basename(path))[0]
    return GroundMap(img, info.pixels_per_meter, info.x_center_img, info.y_center_img, info.north_angle_rad,
                     name=name)


_FRAME_RE = re.compile(r"map image frame of\s+(.+?)\s*$")


def load_centerlines(path: str) -> Tuple[Dict[str, Any], Dict[str, Lane]]:
    """Read our centreline YAML (format in the module docstring).

    Returns:
        ``(meta, lanes)``: ``meta`` has ``name``, ``map`` (the map yaml path it names, or None), ``frame``
        (``(ppm, xc, yc, north_rad)`` or None when absent) and ``start``; ``lanes`` maps names to
        :class:`Lane`.

    Raises:
        CourseError: malformed file or lanes.
    """
    data = read_yaml_mapping(path)
    lanes_data = data.get("lanes")
    if not isinstance(lanes_data, dict) or not lanes_data:
        raise CourseError("%s: 'lanes' must be a non-empty mapping of lane name -> {direction, points}" % path)
    lanes = {}
    for key, spec in lanes_data.items():
        where = "%s: lane %r" % (path, key)
        if not isinstance(spec, dict):
            raise CourseError("%s must be a mapping" % where)
        if "points" not in spec or "direction" not in spec:
            raise CourseError("%s needs 'direction' and 'points'" % where)
        try:
            pts = np.asarray(spec["points"], dtype=np.float64)
        except (TypeError, ValueError):
            raise CourseError("%s: points must be a list of [x, y] numbers" % where) from None
        width = spec.get("width_m", LANE_WIDTH_M)
        closed = spec.get("closed", True)
        if not isinstance(closed, bool):
            raise CourseError("%s: closed must be true/false" % where)
        try:
            lanes[str(key)] = Lane(str(key), pts, str(spec["direction"]), width_m=width, closed=closed)
        except LaneError as exc:
            raise CourseError("%s: %s" % (where, exc)) from None
    map_name = data.get("map")
    if map_name is None and isinstance(data.get("frame"), str):
        m = _FRAME_RE.search(data["frame"])
        if m:
            map_name = m.group(1).strip().strip("'\"")
    frame = map_frame_from_yaml(data, path) if "pixels_per_meter" in data else None
    start = data.get("start") or {}
    if not isinstance(start, dict):
        raise CourseError("%s: start must be a mapping lane -> arc length (m)" % path)
    meta = {"name": data.get("name") or os.path.splitext(os.path.basename(path))[0],
            "map": None if map_name is None else str(map_name), "frame": frame, "start": start}
    return meta, lanes


def _check_frames(ground: GroundMap, frame: Optional[Tuple[float, float, float, float]], where: str) -> None:
    if frame is None:
        return
    mine = (ground.pixels_per_meter, ground.x_center_img, ground.y_center_img)
    for name, a, b in zip(("pixels_per_meter", "x_center_img", "y_center_img"), mine, frame[:3]):
        if abs(a - b) > 1e-6 * max(1.0, abs(a)):
            raise CourseError("%s: %s=%g differs from the map's %g (centrelines are in another frame)"
                              % (where, name, b, a))


def load_course(path: str, centerline: Optional[str] = None) -> Course:
    """Load a course from files.

    ``path`` is one of

    - our course YAML naming both files: ``{name, map: <Gazelle-Sim map yaml>, centerline: <our centreline
      yaml>, start: {lane: s_m}}`` (paths relative to it);
    - our centreline YAML, whose ``map:`` key or ``frame: "map image frame of <map yaml>"`` names the map;
    - a Gazelle-Sim map yaml, with ``centerline`` giving our centreline YAML.

    Raises:
        CourseError: unreadable/malformed files, a map and centrelines in different frames, no lanes.
    """
    path = os.fspath(path)
    data = read_yaml_mapping(path)
    base = os.path.dirname(os.path.abspath(path))
    if "field_image_file" in data:
        if centerline is None:
            raise CourseError("%s is a Gazelle-Sim map without lanes: also give a centreline YAML" % path)
        map_path, cl_path, course_data = path, os.fspath(centerline), {}
    elif "lanes" in data:
        if centerline is not None:
            raise CourseError("%s already holds lanes; do not also give a centreline file" % path)
        cl_path, course_data = path, {}
        meta_map = data.get("map")
        if meta_map is None and isinstance(data.get("frame"), str):
            m = _FRAME_RE.search(data["frame"])
            meta_map = m.group(1).strip().strip("'\"") if m else None
        if not meta_map:
            raise CourseError("%s names no map yaml (add 'map: <file>' or frame: 'map image frame of <file>')"
                              % path)
        map_path = _find_file(base, str(meta_map))
    elif "map" in data and "centerline" in data:
        course_data = data
        map_path = _find_file(base, str(data["map"]))
        cl_path = _find_file(base, str(data["centerline"]))
    else:
        raise CourseError("%s is neither a course YAML (map + centerline), our centreline YAML (lanes) nor a "
                          "Gazelle-Sim map yaml (field_image_file)" % path)
    ground = load_map_yaml(map_path)
    meta, lanes = load_centerlines(cl_path)
    _check_frames(ground, meta["frame"], cl_path)
    start = dict(meta["start"])
    start.update(course_data.get("start") or {})
    name = course_data.get("name") or meta["name"]
    return Course(str(name), lanes, ground, start)


def centerline_yaml(course: Course, map_yaml_name: str = "") -> Dict[str, Any]:
    """A course's lanes as our centreline YAML mapping (for writing with ``yaml.safe_dump``).

    Args:
        course: the course.
        map_yaml_name: the map yaml the frame refers to (written into ``frame`` and ``map``).
    """
    g = course.ground
    out = {"name": course.name,
           "frame": "map image frame of %s" % (map_yaml_name or g.name),
           "pixels_per_meter": g.pixels_per_meter, "x_center_img": g.x_center_img, "y_center_img": g.y_center_img,
           "north_angle_deg": round(math.degrees(g.north_angle_rad), 6),
           "lanes": {}, "start": dict(course.start)}  # type: Dict[str, Any]
    if map_yaml_name:
        out["map"] = map_yaml_name
    for key, lane in course.lanes.items():
        out["lanes"][key] = {"direction": lane.direction, "width_m": lane.width_m, "closed": lane.closed,
                             "points": [[round(float(x), 4), round(float(y), 4)] for x, y in lane.points]}
    return out


__all__ = ["CourseError", "GroundMap", "Course", "course_info", "lot_h_replica", "lot_h_geometry", "draw_lot_h",
           "load_course", "load_map_yaml", "load_centerlines", "parse_angle", "rounded_polygon", "centerline_yaml",
           "LANE_WIDTH_M", "PAINT_WIDTH_M", "DASH_M", "GAP_RANGE_M"]
