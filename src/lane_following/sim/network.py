"""Lane routes of any painted road network from a top-down map (``lanefollow course extract --method network``).

:mod:`lane_following.sim.extract` finds Lot H's three nested paint loops; this module reads any map whose lanes
are painted with white lines (loops, figure-eights, open roads, one or two lanes), reusing its first steps:

1. **Paint and tracing** (:func:`~lane_following.sim.extract.white_paint_mask`, ``skeletonize``,
   ``trace_strokes``): white paint -> one-pixel skeleton -> strokes between end points and junctions (where lines
   cross, meet or end).
2. **Linking** (:func:`~lane_following.sim.extract.link_strokes`): stroke ends are joined across the gaps of
   dashed lines and straight on through junctions (ends whose directions agree), so a line crossing another
   continues on its own side of the crossing; a short cross mark (a stop line) meets the lines at right angles,
   is never linked and, shorter than ``min_line_m``, is ignored.  A chain is a *line*: solid, or dashed when more
   than ``dashed_frac`` of its length was bridged.
3. **Strips** (:func:`lane_strips`): every line is sampled every ``sample_m``; on each side the nearest sample of
   another line whose direction is parallel (within ``parallel_deg``), straight across (the along-track offset
   under ``across_m``) and a lane width away (``lane_width_m`` +- ``width_tol_frac``) is its neighbour there.  A
   side with neighbours along at least ``min_cover_frac`` of the line is a lane strip; the lane's centreline is the
   midpoint, with the width interpolated along the line where the neighbour is missing (a crossing, an edge line
   missing for a stretch).  The same strip seen from both of its lines is kept once, from the dashed line when
   there is one.
4. **Routes**: right-hand traffic.  A lane beside a dashed centre line is driven along the centre line on its
   right side and against it on its left side: one route per lane.  A lane between two solid lines (a one-lane
   road) gets a route in each direction.  A closed line gives a loop (``ccw``/``cw``, or ``none`` when it crosses
   itself: a figure-eight), an open one a route from one end of the painted lane to the other.

A map without lines, or with lines but no lane strip, raises :class:`ExtractionError` naming what was found.
ROS-free, no I/O (the CLI is in ``lane_following.cli.cmd_course``).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Optional, Tuple

import cv2
import numpy as np

from lane_following.params import ConfigError
from lane_following.sim.extract import (
    ExtractConfig,
    ExtractionError,
    link_strokes,
    signed_area,
    skeletonize,
    trace_strokes,
    working_paint_mask,
)
from lane_following.sim.mapfile import MapInfo


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Tunables of the network extractor (the paint, tracing and linking ones are :class:`ExtractConfig`'s).

    Attributes:
        min_line_m: shorter chains are not lines (stop lines, arrows, clutter), m.
        line_width_m: width of the lane lines' paint, m.
        cross_mark_width_m: width of cross marks (stop lines), m; paint wider than halfway between the two is
            removed before tracing.
        straight_gap_factor: the second linking pass bridges up to this many ``max_gap_m``, straight on only.
        straight_angle_deg: largest angle of a second-pass link (end directions against the gap), deg.
        dashed_frac: a line is dashed when more of its length than this was bridged, 0-1.
        sample_m: sampling step along the lines, m.
        parallel_deg: largest angle between a line and its neighbour, deg.
        across_m: largest along-track offset of the neighbour sample, m.
        min_cover_frac: least fraction of a line with a neighbour for a lane strip, 0-1.
        smooth_sigma_m: Gaussian smoothing of the centrelines along their length, m.
        spacing_m: spacing of the output points, m.
    """

    min_line_m: float = 6.0
    line_width_m: float = 0.12
    cross_mark_width_m: float = 0.3
    straight_gap_factor: float = 3.0
    straight_angle_deg: float = 10.0
    dashed_frac: float = 0.2
    sample_m: float = 0.1
    parallel_deg: float = 20.0
    across_m: float = 0.3
    min_cover_frac: float = 0.3
    smooth_sigma_m: float = 0.5
    spacing_m: float = 0.5

    RANGES = {"min_line_m": (0.5, 1000.0), "line_width_m": (0.02, 1.0), "cross_mark_width_m": (0.05, 2.0),
              "straight_gap_factor": (1.0, 10.0), "straight_angle_deg": (1.0, 45.0), "dashed_frac": (0.01, 0.9),
              "sample_m": (0.02, 1.0), "parallel_deg": (1.0, 60.0), "across_m": (0.02, 5.0),
              "min_cover_frac": (0.01, 1.0), "smooth_sigma_m": (0.0, 5.0), "spacing_m": (0.05, 10.0)}  # type: Dict[str, Tuple[float, float]]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError("NetworkConfig.%s must be a finite number, got %r" % (f.name, value))
            lo, hi = self.RANGES[f.name]
            if not lo <= value <= hi:
                raise ConfigError("NetworkConfig.%s=%r is outside [%r, %r]" % (f.name, value, lo, hi))


@dataclasses.dataclass(frozen=True)
class PaintLine:
    """A traced line: ``points`` (N, 2) float64 metres sampled every ``sample_m``, ``closed``, ``dashed``,
    ``length_m``, ``bridged_frac`` (share of the length that was a gap)."""

    index: int
    points: np.ndarray
    closed: bool
    dashed: bool
    length_m: float
    bridged_frac: float


@dataclasses.dataclass(frozen=True)
class Route:
    """One lane driven in one direction: ``points`` (N, 2) float64 metres in driving order (a loop's first point
    not repeated), ``closed``, ``direction`` (``ccw``/``cw``/``none``; informational ``ccw`` when open),
    ``width_m`` (median), ``length_m``, ``lines`` (indices of the :class:`PaintLine` s bounding it)."""

    name: str
    points: np.ndarray
    closed: bool
    direction: str
    width_m: float
    length_m: float
    lines: Tuple[int, ...]


@dataclasses.dataclass(frozen=True)
class Network:
    """Result of :func:`extract_network`: the ``routes`` by name, the ``lines`` found, the map frame."""

    routes: Dict[str, Route]
    lines: List[PaintLine]
    map: MapInfo
    image_size: Tuple[int, int]
    work_scale: float


def _resample(p: np.ndarray, closed: bool, step: float) -> np.ndarray:
    q = np.vstack([p, p[:1]]) if closed else p
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
    n = max(2, int(round(s[-1] / step)))
    si = np.arange(n) * (s[-1] / n) if closed else np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(si, s, q[:, 0]), np.interp(si, s, q[:, 1])])


def _length(p: np.ndarray, closed: bool) -> float:
    q = np.vstack([p, p[:1]]) if closed else p
    return float(np.hypot(*np.diff(q, axis=0).T).sum())


def _tangents(p: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        d = np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0)
    else:
        d = np.gradient(p, axis=0)
    n = np.hypot(d[:, 0], d[:, 1])
    return d / np.maximum(n, 1e-12)[:, None]


def _smooth(p: np.ndarray, closed: bool, sigma_pts: float) -> np.ndarray:
    if sigma_pts <= 0 or len(p) < 5:
        return p.copy()
    half = int(min(math.ceil(3 * sigma_pts), (len(p) - 1) // 2))
    if half < 1:
        return p.copy()
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_pts) ** 2)
    k /= k.sum()
    ext = np.vstack([p[-half:], p, p[:half]]) if closed else np.vstack([np.repeat(p[:1], half, 0), p,
                                                                        np.repeat(p[-1:], half, 0)])
    out = np.column_stack([np.convolve(ext[:, 0], k, "valid"), np.convolve(ext[:, 1], k, "valid")])
    if not closed:
        out[0], out[-1] = p[0], p[-1]
    return out


def self_intersections(points: np.ndarray, closed: bool, max_segments: int = 800) -> int:
    """How many times a polyline ``(N, 2)`` crosses itself (pairs of non-adjacent segments that intersect),
    counted on a subsample of at most ``max_segments`` segments."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) > max_segments:
        p = p[np.linspace(0, len(p) - 1, max_segments).astype(int)]
    if closed:
        p = np.vstack([p, p[:1]])
    a, d = p[:-1], np.diff(p, axis=0)
    n = len(a)
    if n < 4:
        return 0

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    ab = a[None, :, :] - a[:, None, :]
    denom = cross(d[:, None, :], d[None, :, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(ab, d[None, :, :]) / denom
        u = cross(ab, d[:, None, :]) / denom
    hit = (t >= 0) & (t < 1) & (u >= 0) & (u < 1) & (np.abs(denom) > 1e-12)
    i, j = np.nonzero(np.triu(hit, 2))
    if closed:
        keep = ~((i == 0) & (j == n - 1))
        i = i[keep]
    return int(len(i))


def trace_lines(image: np.ndarray, map_info: MapInfo, config: ExtractConfig = ExtractConfig(),
                net: NetworkConfig = NetworkConfig()) -> Tuple[List[PaintLine], float]:
    """Steps 1-2: the paint lines of a top-down map, in metres, and the working scale (work px / photo px).

    Raises:
        ValueError: a malformed image.
        ExtractionError: no white paint.
    """
    mask, sx, sy, wppm = working_paint_mask(image, map_info, config)
    # Cross marks (stop lines, 0.3 m bars) are wider than lane lines (0.12 m): paint farther than half of
    # cross_mark_width_m from the background (distance transform) seeds them; the seeds grown back over the paint,
    # with a margin, are removed before tracing, so a stop line touching a line leaves a short gap in it (bridged
    # below) instead of a junction that could be linked into the line.
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    # Half widths in the mask (anti-aliasing and the closing add about 1.5 px): seeds between a line's and a bar's.
    seed_px = 1.5 + 0.25 * (net.line_width_m + net.cross_mark_width_m) * wppm
    seeds = (dist >= seed_px).astype(np.uint8) * 255
    if np.any(seeds):
        grow = int(math.ceil(seed_px)) + 1
        bars = cv2.dilate(seeds, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))) & mask
        bars = cv2.dilate(bars, np.ones((3, 3), np.uint8), iterations=2)
        if np.count_nonzero(bars & mask) < 0.5 * np.count_nonzero(mask):  # else it is all thick paint: keep it
            mask = mask & ~bars
    chains = link_strokes(trace_strokes(skeletonize(mask), spur_px=config.spur_m * wppm), wppm, config)
    # Straight on through crossings: where a line crossing another lost a dash (its stubs pruned as spurs) or
    # its paint (a worn crossing), the gap exceeds max_gap_m; a second pass joins ends up to
    # straight_gap_factor x max_gap_m apart that point at each other within straight_angle_deg.
    closed_chains = [c for c in chains if c.closed]
    open_chains = [c for c in chains if not c.closed]
    relink = link_strokes([(c.points, False) for c in open_chains], wppm, dataclasses.replace(
        config, max_gap_m=min(20.0, net.straight_gap_factor * config.max_gap_m),
        max_link_angle_deg=net.straight_angle_deg, min_stroke_m=0.0))
    merged = [(c.points, True, c.bridged) for c in closed_chains]
    merged += [(c.points, c.closed, c.bridged + sum(open_chains[i].bridged for i in c.strokes)) for c in relink]
    lines = []  # type: List[PaintLine]
    for points, closed, bridged in merged:
        uv = np.stack([(points[:, 0] + 0.5) * sx - 0.5, (points[:, 1] + 0.5) * sy - 0.5], axis=1)
        pts = map_info.pixel_to_world(uv)
        length = _length(pts, closed)
        if length < net.min_line_m or len(pts) < 3:
            continue
        frac = min(1.0, bridged / wppm / length)
        lines.append(PaintLine(len(lines), _resample(pts, closed, net.sample_m), closed,
                               frac > net.dashed_frac, length, frac))
    return lines, 1.0 / (0.5 * (sx + sy))


@dataclasses.dataclass(frozen=True)
class _Strip:
    anchor: int
    side: int  # +1: left of the anchor's direction, -1: right
    lateral: np.ndarray  # (N,) m to the neighbour per anchor sample, NaN where none
    partner: np.ndarray  # (N,) int line index, -1 where none
    cover: float


def _pairs_within(pts: np.ndarray, probes: np.ndarray, radius: float) -> Tuple[np.ndarray, np.ndarray]:
    """All ``(probe, point)`` index pairs closer than ``radius``, by a uniform grid (no k-d tree import)."""
    cell = np.floor(pts / radius).astype(np.int64)
    key = cell[:, 0] * 1000003 + cell[:, 1]
    order = np.argsort(key, kind="stable")
    skey = key[order]
    uk, start, count = np.unique(skey, return_index=True, return_counts=True)
    pc = np.floor(probes / radius).astype(np.int64)
    qi, pj = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            k = (pc[:, 0] + dx) * 1000003 + (pc[:, 1] + dy)
            pos = np.minimum(np.searchsorted(uk, k), len(uk) - 1)
            hit = uk[pos] == k
            q = np.flatnonzero(hit)
            n = count[pos[q]]
            if not len(q):
                continue
            rep = np.repeat(q, n)
            first = np.repeat(start[pos[q]], n)
            offs = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
            qi.append(rep)
            pj.append(order[first + offs])
    if not qi:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    qa, pa = np.concatenate(qi), np.concatenate(pj)
    d = probes[qa] - pts[pa]
    near = (d[:, 0] ** 2 + d[:, 1] ** 2) <= radius * radius
    return qa[near], pa[near]


def lane_strips(lines: List[PaintLine], config: ExtractConfig = ExtractConfig(),
                net: NetworkConfig = NetworkConfig()) -> List[_Strip]:
    """Step 3: per line and side, the neighbouring parallel line a lane width away (see the module docstring)."""
    if len(lines) < 2:
        return []
    pts = np.vstack([ln.points for ln in lines])
    tans = np.vstack([_tangents(ln.points, ln.closed) for ln in lines])
    ids = np.concatenate([np.full(len(ln.points), ln.index) for ln in lines])
    w_lo = config.lane_width_m * (1.0 - config.width_tol_frac)
    w_hi = config.lane_width_m * (1.0 + config.width_tol_frac)
    cos_par = math.cos(math.radians(net.parallel_deg))
    radius = math.hypot(0.5 * (w_hi - w_lo), net.across_m) + net.sample_m
    strips = []  # type: List[_Strip]
    for ln in lines:
        p = ln.points
        t = _tangents(p, ln.closed)
        nrm = np.column_stack([-t[:, 1], t[:, 0]])
        for side in (1, -1):
            qi, pj = _pairs_within(pts, p + side * nrm * (0.5 * (w_lo + w_hi)), radius)
            v = pts[pj] - p[qi]
            across = side * np.einsum("ij,ij->i", v, nrm[qi])
            along = np.abs(np.einsum("ij,ij->i", v, t[qi]))
            par = np.abs(np.einsum("ij,ij->i", tans[pj], t[qi]))
            ok = (ids[pj] != ln.index) & (par >= cos_par) & (along <= net.across_m) & (across >= w_lo) \
                & (across <= w_hi)
            qi, pj, across = qi[ok], pj[ok], across[ok]
            lat = np.full(len(p), np.nan)
            partner = np.full(len(p), -1, dtype=np.int64)
            if len(qi):
                # The nearest neighbour per sample: sort by (sample, distance), keep each sample's first.
                o = np.lexsort((across, qi))
                qi, pj, across = qi[o], pj[o], across[o]
                first = np.concatenate([[True], qi[1:] != qi[:-1]])
                lat[qi[first]] = across[first]
                partner[qi[first]] = ids[pj[first]]
            cover = float(np.mean(partner >= 0))
            if cover >= net.min_cover_frac:
                strips.append(_Strip(ln.index, side, lat, partner, cover))
    return strips


def _fill(lat: np.ndarray, closed: bool) -> np.ndarray:
    """NaN gaps of a lateral profile interpolated along the line (periodically on a loop)."""
    ok = np.isfinite(lat)
    idx = np.arange(len(lat))
    if closed:
        k = np.flatnonzero(ok)
        xp = np.concatenate([k - len(lat), k, k + len(lat)])
        fp = np.tile(lat[k], 3)
        return np.interp(idx, xp, fp)
    return np.interp(idx, idx[ok], lat[ok])


def extract_network(image: np.ndarray, map_info: MapInfo, config: ExtractConfig = ExtractConfig(),
                    net: NetworkConfig = NetworkConfig()) -> Network:
    """Every lane route of a painted road network (module docstring).

    Args:
        image: (H, W, 3) uint8 BGR top-down map in the frame of ``map_info``.
        map_info: the map frame (:class:`MapInfo`; ``image_path`` is not read).
        config: paint, tracing and linking settings and the lane width (:class:`ExtractConfig`).
        net: :class:`NetworkConfig`.

    Raises:
        ValueError: a malformed image.
        ExtractionError: no paint, no lines, or no lane between them (the message names what was found).
    """
    lines, work_scale = trace_lines(image, map_info, config, net)
    if not lines:
        raise ExtractionError("white paint found but no line of %.1f m or longer" % net.min_line_m)
    strips = lane_strips(lines, config, net)
    if not strips:
        raise ExtractionError(
            "found %d paint line(s) (%s) but no two of them parallel and %.2f m +- %.0f %% apart along %.0f %% of a "
            "line: no lane" % (len(lines), ", ".join("%.1f m %s%s" % (ln.length_m, "dashed" if ln.dashed else "solid",
                                                                      " loop" if ln.closed else "")
                                                        for ln in lines),
                               config.lane_width_m, 100 * config.width_tol_frac, 100 * net.min_cover_frac))
    by_index = {ln.index: ln for ln in lines}
    order = sorted(strips, key=lambda s: (not by_index[s.anchor].dashed, not by_index[s.anchor].closed,
                                          -by_index[s.anchor].length_m, s.anchor, -s.side))
    kept = []  # type: List[_Strip]
    for s in order:
        mine = set(int(v) for v in s.partner[s.partner >= 0])
        if any(k.anchor in mine and s.anchor in set(int(v) for v in k.partner[k.partner >= 0]) for k in kept):
            continue  # the same lane, already seen from its other line
        kept.append(s)
    routes = []  # type: List[Tuple[np.ndarray, bool, float, Tuple[int, ...]]]
    for s in kept:
        ln = by_index[s.anchor]
        p = ln.points
        t = _tangents(p, ln.closed)
        nrm = np.column_stack([-t[:, 1], t[:, 0]])
        lat = _fill(s.lateral, ln.closed)
        mid = p + s.side * nrm * (0.5 * lat)[:, None]
        closed = ln.closed
        if not closed:
            hit = np.flatnonzero(s.partner >= 0)
            mid = mid[hit[0]:hit[-1] + 1]
        mid = _smooth(mid, closed, net.smooth_sigma_m / net.sample_m)
        mid = _resample(mid, closed, net.spacing_m)
        width = float(np.nanmedian(s.lateral))
        partners = tuple(sorted(set(int(v) for v in s.partner[s.partner >= 0])))
        if ln.dashed:
            forward = mid if s.side < 0 else mid[::-1].copy()
            routes.append((forward, closed, width, (s.anchor,) + partners))
        else:
            routes.append((mid, closed, width, (s.anchor,) + partners))
            routes.append((mid[::-1].copy(), closed, width, (s.anchor,) + partners))
    return Network(_name_routes(routes), lines, map_info, (image.shape[1], image.shape[0]), work_scale)


def _name_routes(routes: List[Tuple[np.ndarray, bool, float, Tuple[int, ...]]]) -> Dict[str, Route]:
    """Names: ``outer``/``inner`` for two nested simple loops driven opposite ways (as on Lot H),
    ``forward``/``reverse`` for the two directions of one road otherwise, ``route1``... beyond."""
    made = []  # type: List[Route]
    for pts, closed, width, lines in routes:
        if closed:
            crossing = self_intersections(pts, True) > 0
            direction = "none" if crossing else ("ccw" if signed_area(pts) > 0 else "cw")
        else:
            direction = "ccw"
        made.append(Route("", pts, closed, direction, width, _length(pts, closed), lines))
    names = ["route%d" % (i + 1) for i in range(len(made))]
    if len(made) == 2:
        a, b = made
        area_a, area_b = abs(signed_area(a.points)), abs(signed_area(b.points))
        if a.closed and b.closed and {a.direction, b.direction} == {"ccw", "cw"} \
                and abs(area_a - area_b) > 0.05 * max(area_a, area_b):  # not one lane driven both ways
            outer = 0 if area_a > area_b else 1
            names = ["outer", "inner"] if outer == 0 else ["inner", "outer"]
        else:
            names = ["forward", "reverse"]
    return {n: dataclasses.replace(r, name=n) for n, r in zip(names, made)}


def network_course(network: Network, ground: Any, name: str) -> Any:
    """A :class:`~lane_following.sim.course.Course` of the routes on ``ground`` (a GroundMap of the same map)."""
    from lane_following.sim.course import Course
    from lane_following.sim.geometry import Lane

    lanes = {r.name: Lane(r.name, r.points, r.direction, width_m=round(r.width_m, 2), closed=r.closed)
             for r in network.routes.values()}
    return Course(name, lanes, ground)


def network_yaml_dict(network: Network, name: str, map_yaml_name: Optional[str] = None) -> Dict[str, Any]:
    """The routes in our centreline YAML format (``lanes:`` with ``closed``; loadable by ``sim.course``)."""
    m = network.map
    out = {"name": name,
           "source": "lane routes extracted from the paint of %s by lane_following.sim.network" % (
               map_yaml_name or m.yaml_name or "a map"),
           "frame": "map image frame of %s" % (map_yaml_name or m.yaml_name),
           "pixels_per_meter": float(m.pixels_per_meter), "x_center_img": float(m.x_center_img),
           "y_center_img": float(m.y_center_img), "north_angle_deg": round(m.north_angle_deg, 6),
           "lanes": {}}  # type: Dict[str, Any]
    if map_yaml_name or m.yaml_name:
        out["map"] = map_yaml_name or m.yaml_name
    for r in network.routes.values():
        out["lanes"][r.name] = {"direction": r.direction, "width_m": round(r.width_m, 2), "closed": r.closed,
                                "length_m": round(r.length_m, 2),
                                "points": [[round(float(x), 3), round(float(y), 3)] for x, y in r.points]}
    return out


__all__ = ["Network", "NetworkConfig", "PaintLine", "Route", "extract_network", "lane_strips", "network_course",
           "network_yaml_dict", "self_intersections", "trace_lines"]
