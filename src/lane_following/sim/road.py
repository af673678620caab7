"""Courses of any shape: a road drawn along a reference line, from waypoints or from a procedural family.

The paper claims robustness across lane geometries (section IX); the Lot H replica is one geometry.  A
:class:`RoadSpec` is a road of one or two lanes along a reference line (closed or open, metres), with a line
style per painted line (``solid``, ``dashed``, ``none``), stretches where the edge lines are missing, and for an
open road a run-out of paint beyond both ends of the routes (the camera sees 17 m ahead: the road must not
end in its view while a route is still being driven).  :func:`road_course` turns it into a
:class:`~lane_following.sim.course.Course` the simulator renders and trials drive; :func:`write_map` writes the
ground as a Gazelle-Sim map (photo + YAML) with our centreline YAML beside it, so the extractor
(:mod:`lane_following.sim.extract`) can be tested on maps of known geometry.

Lanes (right-hand traffic).  With two lanes the reference line is the dashed centre line: the lane on its right
is driven along it, the lane on its left against it; the edge lines lie one lane width to each side.  With one
lane the reference line is the lane's centreline, driven in the order given, between lines half a width away.
Lane names: ``outer``/``inner`` for a simple loop (as on Lot H: outer counter-clockwise), ``forward``/``reverse``
for a figure-eight or an open road, ``lane`` for a one-lane road.

Families (:data:`FAMILIES`, names for ``--course``): ``oval``, ``s_bends``, ``figure_eight`` (the road crosses
itself at right angles; each lane crosses itself once; stop lines before the crossing), ``hairpin`` (4.0 m radius
on the inner lane), ``narrow`` (2.5 m lanes), ``wide`` (4.0 m lanes), ``edge_gaps`` (edge lines missing for stretches),
``open_road`` (160 m of two-lane road with varying curvature).

ROS-free; the only I/O is in :func:`read_waypoints` and :func:`write_map`.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import os
from typing import Any, Callable, Dict, List, Optional, Tuple

import cv2
import numpy as np
import yaml

from lane_following.sim import paint
from lane_following.sim.geometry import Lane, LaneError, polygon_area
from lane_following.sim.mapfile import CourseError, read_yaml
from lane_following.sim.network import self_intersections

LINE_STYLES = ("solid", "dashed", "none")
PAINT_WIDTH_M = 0.12  # m, as on Lot H
DASH_M = 1.5  # m
GAP_M = (1.1, 1.5)  # m
PAINT_BGR = (226.0, 230.0, 232.0)
DEFAULT_PPM = 40.0  # px/m of a drawn road map
MARGIN_M = 8.0  # m of ground beyond the outermost line (the camera sees about 2.8 m to each side near it)
STEP_M = 0.05  # m, sampling of the drawn lines


@dataclasses.dataclass(frozen=True)
class RoadSpec:
    """A road along a reference line.

    Attributes:
        name: course name.
        reference: ``(N, 2)`` float metres, the reference line in driving order (see the module docstring).
        closed: a loop (the routes are laps) or an open road (the routes run from one end to the other).
        lanes: 1 or 2.
        lane_width_m: between the centres of the lines bounding a lane.
        left, right: style of the left / right edge line (``solid``, ``dashed``, ``none``).
        centre: style of the centre line of a two-lane road.
        edge_gaps: ``(s0, s1)`` intervals of reference arc length (m) where both edge lines are missing.
        runout_m: open road: paint beyond both ends of the routes (m); the routes skip it.
        lane_names: names of the lane right of the reference and (two lanes) the one left of it; None = by shape.
        seed: texture seed.
        stop_lines: ``(s, side)``: a white stop line 0.3 m wide across the lane right (``side`` -1) or left (+1) of
            the reference at its arc length ``s`` (m); the extractor must ignore them.
        start_m: where every lane's attempts start, arc length from the route's start (m; wrapped on a loop).
    """

    name: str
    reference: np.ndarray
    closed: bool = True
    lanes: int = 2
    lane_width_m: float = 3.0
    left: str = "solid"
    right: str = "solid"
    centre: str = "dashed"
    edge_gaps: Tuple[Tuple[float, float], ...] = ()
    runout_m: float = 0.0
    lane_names: Optional[Tuple[str, ...]] = None
    seed: int = 0
    stop_lines: Tuple[Tuple[float, int], ...] = ()
    start_m: float = 0.0

    def __post_init__(self) -> None:
        if self.lanes not in (1, 2):
            raise CourseError("road %r: lanes must be 1 or 2, got %r" % (self.name, self.lanes))
        for key in ("left", "right", "centre"):
            if getattr(self, key) not in LINE_STYLES:
                raise CourseError("road %r: %s line style must be one of %s, got %r"
                                  % (self.name, key, "/".join(LINE_STYLES), getattr(self, key)))
        w = self.lane_width_m
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (math.isfinite(w) and 1.0 <= w <= 10.0):
            raise CourseError("road %r: lane width must be within 1-10 m, got %r" % (self.name, w))
        if not (math.isfinite(self.runout_m) and self.runout_m >= 0) or (self.closed and self.runout_m):
            raise CourseError("road %r: runout_m must be >= 0 and only on an open road" % self.name)
        if self.lane_names is not None and len(self.lane_names) != self.lanes:
            raise CourseError("road %r: %d lane names for %d lane(s)" % (self.name, len(self.lane_names), self.lanes))


@dataclasses.dataclass(frozen=True)
class RoadGeometry:
    """What a :class:`RoadSpec` draws and drives, in metres.

    Attributes:
        reference: the resampled reference line (:class:`Lane`, painted length including run-outs).
        lanes: lane name -> centreline points in driving order (the route; closed loops not repeated).
        directions: lane name -> ``'ccw'``/``'cw'``/``'none'``.
        lines: painted line name (``left``, ``right``, ``centre``) -> ``(offset_m, style)`` from the reference.
        crossing: whether the road crosses itself.
    """

    reference: Lane
    lanes: Dict[str, np.ndarray]
    directions: Dict[str, str]
    lines: Dict[str, Tuple[float, str]]
    crossing: bool


def road_geometry(spec: RoadSpec) -> RoadGeometry:
    """The lanes and lines of a road (see the module docstring).

    Raises:
        CourseError: a reference line that cannot be a lane (too short, degenerate), or an open road shorter
            than its run-outs.
    """
    try:
        pts = np.asarray(spec.reference, dtype=np.float64)
    except (TypeError, ValueError):
        raise CourseError("road %r: reference must be (N, 2) numbers" % spec.name) from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < (3 if spec.closed else 2) or not np.isfinite(pts).all():
        raise CourseError("road %r: reference must be (N >= 3, 2) finite metres, got shape %s"
                          % (spec.name, pts.shape))
    crossing = self_intersections(pts, spec.closed) > 0
    if spec.closed and not crossing:
        direction = "ccw" if polygon_area(pts) > 0 else "cw"
    else:
        direction = "none" if spec.closed else "ccw"
    try:
        ref = Lane("reference", pts, direction, width_m=spec.lane_width_m * spec.lanes, closed=spec.closed,
                   spacing_m=STEP_M)
    except LaneError as exc:
        raise CourseError("road %r: %s" % (spec.name, exc)) from None
    w = spec.lane_width_m
    lanes = {}  # type: Dict[str, np.ndarray]
    directions = {}  # type: Dict[str, str]
    n = len(ref.points)
    if spec.closed:
        sel = slice(0, n)
    else:
        if ref.length_m <= 2 * spec.runout_m + 2.0:
            raise CourseError("road %r: %.1f m long, not more than its run-outs (2 x %.1f m)"
                              % (spec.name, ref.length_m, spec.runout_m))
        s = np.arange(n) * ref.spacing_m
        idx = np.flatnonzero((s >= spec.runout_m - 1e-9) & (s <= ref.length_m - spec.runout_m + 1e-9))
        sel = slice(int(idx[0]), int(idx[-1]) + 1)
    if spec.lanes == 1:
        names = spec.lane_names or ("lane",)
        lanes[names[0]] = ref.points[sel]
        directions[names[0]] = direction
        lines = {"left": (0.5 * w, spec.left), "right": (-0.5 * w, spec.right)}
    else:
        if spec.lane_names is not None:
            names = spec.lane_names
        elif spec.closed and not crossing:
            names = ("outer", "inner") if direction == "ccw" else ("inner", "outer")
        else:
            names = ("forward", "reverse")
        right_lane = ref.offset_points(-0.5 * w)[sel]
        left_lane = ref.offset_points(0.5 * w)[sel][::-1].copy()
        lanes[names[0]], lanes[names[1]] = right_lane, left_lane
        flip = {"ccw": "cw", "cw": "ccw", "none": "none"}
        directions[names[0]] = direction
        directions[names[1]] = flip[direction] if spec.closed else direction
        lines = {"left": (w, spec.left), "centre": (0.0, spec.centre), "right": (-w, spec.right)}
    return RoadGeometry(ref, lanes, directions, lines, crossing)


def _cumlen(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def _pieces(points: np.ndarray, s: np.ndarray, closed: bool, keep: np.ndarray) -> List[np.ndarray]:
    """Runs of consecutive kept samples ``points[keep]`` (a closed line's run may wrap round)."""
    if keep.all():
        return [np.vstack([points, points[:1]]) if closed else points]
    out = []  # type: List[np.ndarray]
    idx = np.flatnonzero(keep)
    if not len(idx):
        return out
    breaks = np.flatnonzero(np.diff(idx) > 1)
    runs = np.split(idx, breaks + 1)
    if closed and len(runs) > 1 and runs[0][0] == 0 and runs[-1][-1] == len(points) - 1:
        runs = [np.concatenate([runs[-1], runs[0]])] + runs[1:-1]
    for r in runs:
        if len(r) >= 2:
            out.append(points[r])
    return out


def draw_road(spec: RoadSpec, ppm: float = DEFAULT_PPM) -> Tuple[Any, RoadGeometry]:
    """Draw the road as a top-down ground map: worn asphalt, white paint (0.12 m, 1.5 m dashes).

    Returns:
        ``(GroundMap, RoadGeometry)``.

    Raises:
        CourseError: a bad spec, or a map above the renderer's size limit at ``ppm``.
    """
    from lane_following.sim.course import MAX_MAP_SIDE_PX, GroundMap

    if isinstance(ppm, bool) or not isinstance(ppm, (int, float)) or not (math.isfinite(ppm) and 5 <= ppm <= 200):
        raise CourseError("road %r: pixels per metre must be within 5-200, got %r" % (spec.name, ppm))
    geo = road_geometry(spec)
    ref = geo.reference
    reach = max(abs(off) for off, _ in geo.lines.values()) + MARGIN_M
    allp = np.vstack([ref.offset_points(reach), ref.offset_points(-reach)])
    xmin, ymin = np.floor(allp.min(axis=0))
    xmax, ymax = np.ceil(allp.max(axis=0))
    w, h = int(round((xmax - xmin) * ppm)), int(round((ymax - ymin) * ppm))
    if max(w, h) > MAX_MAP_SIDE_PX:
        raise CourseError("road %r: a %dx%d px map at %.1f px/m is above %d px; lower the scale"
                          % (spec.name, w, h, ppm, MAX_MAP_SIDE_PX))
    frame = GroundMap(np.zeros((2, 2, 3), np.uint8), ppm, -xmin * ppm, ymax * ppm)
    rng = np.random.default_rng(int(spec.seed))
    shape = (h, w)
    lum = paint.asphalt_luminance(shape, ppm, rng)
    dark = np.zeros(shape, np.uint8)
    paint.draw_cracks(dark, ppm, int((xmax - xmin) * (ymax - ymin) / 40), rng)
    paint.darken(lum, dark, 0.4)
    img = paint.colourize(lum, ppm, rng)
    del lum, dark
    layer = np.zeros(shape, np.uint8)
    s = np.arange(len(ref.points)) * ref.spacing_m
    in_gap = np.zeros(len(s), dtype=bool)
    for s0, s1 in spec.edge_gaps:
        in_gap |= (s >= s0) & (s <= s1)
    wpx = PAINT_WIDTH_M * ppm
    for name, (offset, style) in geo.lines.items():
        if style == "none":
            continue
        line = ref.offset_points(offset)
        keep = ~in_gap if name != "centre" else np.ones(len(s), dtype=bool)
        for piece in _pieces(line, s, spec.closed, keep):
            if style == "solid":
                paint.draw_polyline(layer, frame.world_to_pixel(piece), wpx)
                continue
            cum = _cumlen(piece)
            if spec.closed and len(piece) > len(line):
                # A whole ring: even gaps that close the pattern (no merged dash, no long gap at the start).
                k = max(1, int(round(cum[-1] / (DASH_M + 0.5 * sum(GAP_M)))))
                phase = 0.0
                if geo.crossing:
                    # A figure-eight starts at its crossing, half a lap from the other branch's pass: an even
                    # number of dashes, shifted so that both branches have a gap there (no dash drawn on a dash).
                    k += k % 2
                    phase = 0.5 * (cum[-1] / k - DASH_M)
                period = cum[-1] / k
                intervals = np.column_stack([np.arange(k) * period, np.arange(k) * period + DASH_M]) + phase
            else:
                intervals = paint.dash_intervals(cum[-1] + GAP_M[0], DASH_M, GAP_M[0], GAP_M[1], rng)
            for d0, d1 in intervals:
                m = np.linspace(d0, min(d1, cum[-1]), max(2, int((d1 - d0) / 0.1) + 1))
                dash = np.column_stack([np.interp(m, cum, piece[:, 0]), np.interp(m, cum, piece[:, 1])])
                paint.draw_polyline(layer, frame.world_to_pixel(dash), wpx)
    for s_stop, side in spec.stop_lines:
        x, y, yaw = ref.pose_at(float(s_stop))
        nrm = np.array([-math.sin(yaw), math.cos(yaw)])
        half = 0.5 * spec.lane_width_m if spec.lanes == 2 else 0.0
        mid = np.array([x, y]) + side * half * nrm
        bar = np.vstack([mid - 0.45 * spec.lane_width_m * nrm, mid + 0.45 * spec.lane_width_m * nrm])
        paint.draw_polyline(layer, frame.world_to_pixel(bar), 0.3 * ppm)
    alpha = paint.paint_wear(layer, ppm, rng, strength=0.2)
    paint.blend_colour(img, alpha, PAINT_BGR)
    return GroundMap(img, ppm, -xmin * ppm, ymax * ppm, 0.0, name=spec.name), geo


def road_course(spec: RoadSpec, ppm: float = DEFAULT_PPM) -> Any:
    """A :class:`~lane_following.sim.course.Course` of the road (every lane starts at its route's start)."""
    from lane_following.sim.course import Course

    ground, geo = draw_road(spec, ppm)
    lanes = {}
    for name, pts in geo.lanes.items():
        try:
            lanes[name] = Lane(name, pts, geo.directions[name], width_m=spec.lane_width_m, closed=spec.closed)
        except LaneError as exc:
            raise CourseError("road %r: %s" % (spec.name, exc)) from None
    start = {name: float(spec.start_m) if spec.closed else 0.0 for name in lanes}
    return Course(spec.name, lanes, ground, start)


# --------------------------------------------------------------------------
# Procedural families
# --------------------------------------------------------------------------

def _stadium(straight_m: float, radius_m: float) -> np.ndarray:
    from lane_following.sim.geometry import stadium_centerline

    return stadium_centerline(straight_m, radius_m, "ccw", spacing_m=0.25)


def _polar(radius_m: float, ripple: float, lobes: int, n: int = 1600) -> np.ndarray:
    t = np.arange(n) * (2 * math.pi / n)
    r = radius_m * (1.0 + ripple * np.cos(lobes * t))
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def _figure_eight(radius_m: float) -> np.ndarray:
    """A figure-eight crossing itself at right angles at the origin: two 270 deg arcs of ``radius_m`` joined by
    straight diagonals through the origin (lap ``(4 + 3 pi) radius``)."""
    r = radius_m
    arc = 1.5 * math.pi * r
    bounds = np.cumsum([r, arc, 2 * r, arc, r])

    def k(s: np.ndarray) -> np.ndarray:
        return np.select([s < bounds[0], s < bounds[1], s < bounds[2], s < bounds[3]], [0.0, -1.0 / r, 0.0, 1.0 / r],
                         0.0)

    pts = _clothoid_road(float(bounds[-1]), k, step_m=0.02, yaw0=math.pi / 4)
    # The integration misses closing by millimetres: spread the miss along the lap (no kink at the start).
    pts = pts - (pts[-1] - pts[0])[None, :] * np.linspace(0.0, 1.0, len(pts))[:, None]
    return pts[:-1]


def _clothoid_road(length_m: float, curvature: Callable[[np.ndarray], np.ndarray], step_m: float = 0.1,
                   yaw0: float = 0.0) -> np.ndarray:
    """Points of a curve from its curvature (1/m) as a function of arc length, starting at the origin."""
    s = np.arange(int(round(length_m / step_m)) + 1) * step_m
    k = curvature(s)
    yaw = yaw0 + np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * step_m)])
    x = np.concatenate([[0.0], np.cumsum(np.cos(0.5 * (yaw[1:] + yaw[:-1])) * step_m)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(0.5 * (yaw[1:] + yaw[:-1])) * step_m)])
    return np.column_stack([x, y])


OPEN_ROAD_ROUTE_M = 160.0  # m of route per lane
OPEN_ROAD_RUNOUT_M = 20.0  # m of painted road beyond each end


def _open_road_curvature(s: np.ndarray) -> np.ndarray:
    u = s - OPEN_ROAD_RUNOUT_M
    k = 0.055 * np.cos(2 * math.pi * u / 70.0) + 0.03 * np.cos(2 * math.pi * u / 27.0 + 1.0)
    return np.where((u < 0) | (u > OPEN_ROAD_ROUTE_M), 0.0, k)  # straight run-outs


def _edge_gap_list(length_m: float) -> Tuple[Tuple[float, float], ...]:
    out = []
    s = 6.0
    k = 0
    while s + 6.0 < length_m:
        g = (4.0, 6.0, 5.0)[k % 3]
        out.append((s, s + g))
        s += g + (14.0, 19.0, 11.0)[k % 3]
        k += 1
    return tuple(out)


def family_spec(name: str, seed: int = 0) -> RoadSpec:
    """The :class:`RoadSpec` of a procedural family (:data:`FAMILIES`).

    Raises:
        CourseError: an unknown name (listing the families).
    """
    if name == "oval":
        return RoadSpec("oval", _stadium(24.0, 10.0), seed=seed)
    if name == "s_bends":
        return RoadSpec("s_bends", _polar(19.0, 0.12, 4), seed=seed)
    if name == "figure_eight":
        ref = _figure_eight(9.0)
        half = 0.5 * float(_cumlen(np.vstack([ref, ref[:1]]))[-1])
        # Stop lines 4 m before the crossing on both approaches of both lanes (each lane passes it twice).
        stops = ((half - 4.0, -1), (2 * half - 4.0, -1), (4.0, 1), (half + 4.0, 1))
        # Both lanes' routes begin at the crossing: start 20 m before it, so a short trial drives through it.
        return RoadSpec("figure_eight", ref, seed=seed, stop_lines=stops, start_m=-20.0)
    if name == "hairpin":
        return RoadSpec("hairpin", _stadium(30.0, 5.5), seed=seed)  # inner lane: 5.5 - 1.5 = 4.0 m radius
    if name == "narrow":
        return RoadSpec("narrow", _stadium(24.0, 10.0), lane_width_m=2.5, seed=seed)
    if name == "wide":
        return RoadSpec("wide", _stadium(24.0, 10.0), lane_width_m=4.0, seed=seed)
    if name == "edge_gaps":
        ref = _stadium(24.0, 10.0)
        length = float(_cumlen(np.vstack([ref, ref[:1]]))[-1])
        return RoadSpec("edge_gaps", ref, edge_gaps=_edge_gap_list(length), seed=seed)
    if name == "open_road":
        ref = _clothoid_road(OPEN_ROAD_ROUTE_M + 2 * OPEN_ROAD_RUNOUT_M, _open_road_curvature)
        return RoadSpec("open_road", ref, closed=False, runout_m=OPEN_ROAD_RUNOUT_M, seed=seed)
    raise CourseError("unknown course family %r (families: %s)" % (name, ", ".join(FAMILIES)))


FAMILIES = ("oval", "s_bends", "figure_eight", "hairpin", "narrow", "wide", "edge_gaps", "open_road")


@functools.lru_cache(maxsize=4)
def family_course(name: str, seed: int = 0, ppm: float = DEFAULT_PPM) -> Any:
    """The course of a procedural family (cached: the ground image is read-only)."""
    return road_course(family_spec(name, seed), ppm)


# --------------------------------------------------------------------------
# Waypoints and map files
# --------------------------------------------------------------------------

def read_waypoints(path: str) -> np.ndarray:
    """``(N, 2)`` float64 metres from a CSV (``x,y`` or ``x y`` per line; a header, ``#`` comments and extra
    columns are allowed) or a YAML file (a list of ``[x, y]``, or a mapping whose ``waypoints`` or ``points`` key
    holds one; items may also be ``{x: .., y: ..}``).

    Raises:
        CourseError: unreadable, fewer than 2 points, or non-numbers.
    """
    if not os.path.isfile(path):
        raise CourseError("waypoint file %s does not exist" % path)
    ext = os.path.splitext(path)[1].lower()
    rows = []  # type: List[Tuple[float, float]]
    if ext in (".yaml", ".yml"):
        data = read_yaml(path)
        if isinstance(data, dict):
            data = data.get("waypoints", data.get("points"))
        if not isinstance(data, list):
            raise CourseError("%s: expected a list of [x, y] (or a 'waypoints:' / 'points:' list)" % path)
        for i, item in enumerate(data):
            if isinstance(item, dict):
                item = [item.get("x"), item.get("y")]
            try:
                x, y = float(item[0]), float(item[1])
            except (TypeError, ValueError, IndexError, KeyError):
                raise CourseError("%s: waypoint %d is not [x, y] numbers: %r" % (path, i, item)) from None
            rows.append((x, y))
    else:
        with open(path, "r", encoding="utf-8") as fh:
            for no, line in enumerate(fh, 1):
                text = line.split("#", 1)[0].strip()
                if not text:
                    continue
                cells = [c for c in text.replace(",", " ").replace(";", " ").split() if c]
                try:
                    rows.append((float(cells[0]), float(cells[1])))
                except (ValueError, IndexError):
                    if not rows and no <= 2:
                        continue  # a header line
                    raise CourseError("%s line %d: expected 'x, y' in metres, got %r" % (path, no, line.strip())) \
                        from None
    pts = np.asarray(rows, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2 or not np.isfinite(pts).all():
        raise CourseError("%s: need at least 2 finite waypoints, got %d" % (path, len(pts)))
    return pts


def waypoint_spec(points: np.ndarray, name: str, closed: Optional[bool] = None, lanes: int = 1,
                  lane_width_m: float = 3.0, left: str = "solid", right: str = "solid", centre: str = "dashed",
                  runout_m: float = 20.0, seed: int = 0) -> RoadSpec:
    """A :class:`RoadSpec` along waypoints (``closed`` None: closed when the last point is within a lane width of
    the first).  An open road gets ``runout_m`` of straight paint beyond both ends."""
    pts = np.asarray(points, dtype=np.float64)
    if closed is None:
        closed = len(pts) >= 3 and float(np.hypot(*(pts[-1] - pts[0]))) <= lane_width_m
    if closed:
        if np.hypot(*(pts[-1] - pts[0])) < 1e-9:
            pts = pts[:-1]
        return RoadSpec(name, pts, True, lanes, lane_width_m, left, right, centre, seed=seed)
    d0 = pts[0] - pts[1]
    d1 = pts[-1] - pts[-2]
    n0, n1 = np.hypot(*d0), np.hypot(*d1)
    if n0 < 1e-9 or n1 < 1e-9:
        raise CourseError("waypoints: repeated end points")
    if runout_m > 0:
        k = np.linspace(1.0, 0.0, 9)[:-1, None] * runout_m
        head = pts[0] + k * (d0 / n0)
        tail = pts[-1] + k[::-1] * (d1 / n1)
        pts = np.vstack([head, pts, tail])
    return RoadSpec(name, pts, False, lanes, lane_width_m, left, right, centre, runout_m=float(runout_m), seed=seed)


def write_map(course: Any, directory: str, name: Optional[str] = None) -> Dict[str, str]:
    """Write a course's ground as a Gazelle-Sim map (``NAME.png`` + ``NAME.yaml``) and its lanes as our centreline
    YAML naming the map (``NAME_lanes.yaml``, loadable as ``--course``).

    Returns:
        ``{'map': path, 'image': path, 'lanes': path}``.

    Raises:
        CourseError: the folder cannot be written.
    """
    from lane_following.sim.course import centerline_yaml

    name = name or course.name
    os.makedirs(directory, exist_ok=True)
    g = course.ground
    paths = {"image": os.path.join(directory, name + ".png"), "map": os.path.join(directory, name + ".yaml"),
             "lanes": os.path.join(directory, name + "_lanes.yaml")}
    if not cv2.imwrite(paths["image"], np.ascontiguousarray(g.image)):
        raise CourseError("cannot write %s" % paths["image"])
    gazelle = {"field_image_file": name + ".png", "pixels_per_meter": g.pixels_per_meter,
               "x_center_img": g.x_center_img, "y_center_img": g.y_center_img,
               "north_angle": "deg(%g)" % math.degrees(g.north_angle_rad)}
    try:
        with open(paths["map"], "w") as fh:
            fh.write("# Gazelle-Sim map drawn by lane_following.sim.road (%s)\n" % course.name)
            yaml.safe_dump(gazelle, fh, sort_keys=False)
        with open(paths["lanes"], "w") as fh:
            fh.write("# Lanes of %s (lane_following.sim.road); map: %s\n" % (course.name, name + ".yaml"))
            yaml.safe_dump(centerline_yaml(course, name + ".yaml"), fh, sort_keys=False, default_flow_style=None)
    except OSError as exc:
        raise CourseError("cannot write in %s: %s" % (directory, exc)) from None
    return paths


__all__ = ["FAMILIES", "LINE_STYLES", "RoadGeometry", "RoadSpec", "draw_road", "family_course", "family_spec",
           "read_waypoints", "road_course", "road_geometry", "waypoint_spec", "write_map"]
