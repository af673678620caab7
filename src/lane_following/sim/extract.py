"""Lane centrelines of a painted course from a top-down photo (``lanefollow course extract``).

The paper's simulator drives the Lot H course on a drone orthophoto (paper section VIII, "Simulation"),
and our simulator needs each lane's centreline as numbers in that photo's map frame.  This module
derives them from the paint itself, so the shipped ``config/courses/lot_h_real.yaml`` is reproducible:

1. **White paint** (:func:`white_paint_mask`): CIE L*a*b* (a perceptual space); a pixel is paint when
   it is light (L), grey (low chroma, which rejects the yellow stop bars and the grass) and clearly
   lighter than its surroundings (a morphological white top-hat on L, which rejects large light areas
   such as concrete).  An opening removes speckle, a closing fills the paint; small blobs are dropped.
2. **Tracing** (:func:`skeletonize`, :func:`trace_strokes`): Zhang-Suen thinning, a clean-up to a
   one-pixel-wide 8-connected skeleton, then a walk of the skeleton graph into polylines (branches
   between end points and junctions; short spurs are pruned).
3. **Linking** (:func:`link_strokes`): stroke ends are joined greedily by gap length and direction
   continuity, which bridges the dashes of the centre line (and paint broken by crossing yellow bars)
   with cubic Hermite curves; closed chains longer than ``min_loop_m`` are the candidate paint loops.
4. **Pairing** (:func:`pair_lines`): three nested loops spaced about one lane width apart are the outer
   edge, the dashed centre line and the inner edge.  The outer lane lies between the outer edge and the
   centre line, the inner lane between the centre line and the inner edge.
5. **Centrelines** (:func:`midpoint_centreline`): the midpoint of each centre-line sample and its
   nearest point on the edge line, smoothed (circular Gaussian), resampled uniformly, closed, in driving
   order (outer counter-clockwise, inner clockwise: right-hand traffic), starting where the lane crosses
   the horizontal line through the course centre on its -x side.

Coordinates: the map frame of Gazelle-Sim maps (``x = (u - x_center_img) / ppm``,
``y = (y_center_img - v) / ppm``, metres, y up), read by :func:`lane_following.sim.mapfile.read_map_yaml`, the
same reader the simulator's courses use.  ROS-free; the only I/O is in the file helpers (the CLI,
``lanefollow course extract``, is in ``lane_following.cli.cmd_course``).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import cv2
import numpy as np

from lane_following.params import ConfigError
from lane_following.sim.mapfile import MapFileError, MapInfo, read_map_yaml, read_yaml

# Lap lengths quoted in the paper (section VIII), metres, for the comparison table.
PAPER_LAP_LENGTH_M = {"outer": 97.54, "inner": 78.67}
# Waypoint files of the original Gazelle-Sim setup: eastbound is the outer lane, northbound the inner one.
WAYPOINT_FILES = {"outer": "eastbound.yaml", "inner": "northbound.yaml"}
DRIVING_DIRECTION = {"outer": "ccw", "inner": "cw"}


class ExtractionError(ValueError):
    """The photo does not show the expected paint (no three nested loops, blank image, ...)."""


# --------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ExtractConfig:
    """Tunables of the extractor (an offline tool: no node, no dynamic_reconfigure).

    Attributes:
        work_ppm: working resolution, px/m; the photo is downscaled to it (never upscaled).
        tophat_m: diameter of the top-hat structuring element, m (wider than the paint, narrower
            than the lane).
        min_contrast: minimum L* above the local background, 0-255 (OpenCV's 8-bit L*).
        min_lightness: minimum L*, 0-255.
        max_chroma: maximum a*b* chroma, 8-bit Lab units (yellow paint is about 70).
        close_m: closing element size, m (fills holes and cracks in the paint).
        min_blob_m2: smallest paint blob kept, m^2 (a 1.5 m dash of 0.12 m paint is 0.18 m^2).
        spur_m: skeleton branches shorter than this ending in a free end are pruned, m.
        min_stroke_m: shorter traced strokes are ignored, m.
        tangent_m: arc length used for the direction at a stroke end, m.
        max_gap_m: longest gap bridged between stroke ends, m (the centre dashes' gaps are 1.1-1.5 m).
        max_link_angle_deg: largest angle between a stroke's end direction and the gap, deg.
        min_loop_m: shortest closed chain considered a paint loop, m.
        lane_width_m: nominal lane width (paint centre to paint centre), m.
        width_tol_frac: accepted relative deviation of the loop spacing from ``lane_width_m``.
        smooth_sigma_m: Gaussian smoothing of the centrelines along their length, m (0 = none).
        spacing_m: spacing of the output points, m.
    """

    work_ppm: float = 46.5
    tophat_m: float = 0.45
    min_contrast: int = 45
    min_lightness: int = 160
    max_chroma: float = 25.0
    close_m: float = 0.06
    min_blob_m2: float = 0.03
    spur_m: float = 0.3
    min_stroke_m: float = 0.25
    tangent_m: float = 0.5
    max_gap_m: float = 2.5
    max_link_angle_deg: float = 30.0
    min_loop_m: float = 15.0
    lane_width_m: float = 3.0
    width_tol_frac: float = 0.35
    smooth_sigma_m: float = 0.3
    spacing_m: float = 0.5

    RANGES = {  # name: (lo, hi), inclusive
        "work_ppm": (5.0, 200.0), "tophat_m": (0.1, 2.0), "min_contrast": (1, 255),
        "min_lightness": (0, 255), "max_chroma": (1.0, 200.0), "close_m": (0.0, 0.5),
        "min_blob_m2": (0.0, 10.0), "spur_m": (0.0, 5.0), "min_stroke_m": (0.0, 10.0),
        "tangent_m": (0.05, 5.0), "max_gap_m": (0.0, 20.0), "max_link_angle_deg": (1.0, 89.0),
        "min_loop_m": (1.0, 10000.0), "lane_width_m": (0.5, 20.0), "width_tol_frac": (0.01, 0.9),
        "smooth_sigma_m": (0.0, 5.0), "spacing_m": (0.05, 10.0),
    }  # type: Dict[str, Tuple[float, float]]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError("ExtractConfig.%s must be a number, got %r" % (f.name, value))
            if f.type in ("int", int) and not isinstance(value, int):
                raise ConfigError("ExtractConfig.%s must be an int, got %r" % (f.name, value))
            if not math.isfinite(value):
                raise ConfigError("ExtractConfig.%s must be finite, got %r" % (f.name, value))
            lo, hi = self.RANGES[f.name]
            if not lo <= value <= hi:
                raise ConfigError("ExtractConfig.%s=%r is outside [%r, %r]" % (f.name, value, lo, hi))

    def as_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------
# Closed-polyline geometry (metres or pixels alike)
# --------------------------------------------------------------------------

def _check_points(points: np.ndarray, what: str, min_points: int = 3) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < min_points:
        raise ValueError("%s must be (N>=%d, 2), got shape %s" % (what, min_points, p.shape))
    if not np.all(np.isfinite(p)):
        raise ValueError("%s contains NaN or infinite values" % what)
    return p


def polyline_length(points: np.ndarray, closed: bool = True) -> float:
    """Length of a polyline (N, 2), including the closing segment when ``closed``."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    seg = np.diff(np.vstack([p, p[:1]]) if closed else p, axis=0)
    return float(np.hypot(seg[:, 0], seg[:, 1]).sum())


def signed_area(points: np.ndarray) -> float:
    """Shoelace area of a closed polygon (N, 2); > 0 when counter-clockwise in a y-up frame."""
    p = np.asarray(points, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _cumlen(p: np.ndarray, closed: bool) -> np.ndarray:
    q = np.vstack([p, p[:1]]) if closed else p
    seg = np.hypot(*np.diff(q, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample_closed(points: np.ndarray, n: int, start_s: float = 0.0) -> np.ndarray:
    """Resample a closed polyline to ``n`` points uniformly spaced in arc length.

    Args:
        points: (N, 2) float, the loop (first point not repeated).
        n: number of output points (>= 3).
        start_s: arc length of the first output point along the input, same unit as the points.

    Returns:
        (n, 2) float64; the last point connects back to the first.
    """
    p = _check_points(points, "points")
    s = _cumlen(p, closed=True)
    total = s[-1]
    if total <= 0:
        raise ValueError("closed polyline has zero length")
    q = np.vstack([p, p[:1]])
    si = (start_s + np.arange(n) * (total / n)) % total
    return np.stack([np.interp(si, s, q[:, 0]), np.interp(si, s, q[:, 1])], axis=1)


def smooth_closed(points: np.ndarray, sigma_pts: float) -> np.ndarray:
    """Circular Gaussian smoothing of a uniformly sampled closed polyline; sigma in samples."""
    p = np.asarray(points, dtype=np.float64)
    if sigma_pts <= 0:
        return p.copy()
    half = int(min(math.ceil(3.0 * sigma_pts), (len(p) - 1) // 2))
    if half < 1:
        return p.copy()
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_pts) ** 2)
    k /= k.sum()
    ext = np.vstack([p[-half:], p, p[:half]])
    return np.stack([np.convolve(ext[:, 0], k, mode="valid"), np.convolve(ext[:, 1], k, mode="valid")], axis=1)


def nearest_on_polyline(query: np.ndarray, points: np.ndarray, closed: bool = True,
                        chunk: int = 512) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact nearest point on a polyline for each query point.

    Args:
        query: (M, 2) float.
        points: (N, 2) float polyline; the closing segment is included when ``closed``.

    Returns:
        ``(dist (M,), foot (M, 2), seg (M,) int)``: distance, nearest point and segment index.
    """
    q = np.asarray(query, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(points, dtype=np.float64)
    a = p
    b = np.roll(p, -1, axis=0) if closed else p[1:]
    if not closed:
        a = p[:-1]
    ab = b - a
    ab2 = np.maximum((ab * ab).sum(axis=1), 1e-18)
    a_ab = (a * ab).sum(axis=1)
    a2 = (a * a).sum(axis=1)
    seg = np.empty(len(q), dtype=np.int64)
    for i0 in range(0, len(q), chunk):
        qq = q[i0:i0 + chunk]
        # (M, N) matrices by matrix products instead of (M, N, 2) broadcasts: several times faster.
        q_ab = qq @ ab.T - a_ab[None]  # (q - a) . ab
        t = np.clip(q_ab / ab2[None], 0.0, 1.0)
        d2 = (qq * qq).sum(axis=1)[:, None] - 2.0 * (qq @ a.T) + a2[None] - 2.0 * t * q_ab + t * t * ab2[None]
        seg[i0:i0 + chunk] = np.argmin(d2, axis=1)
    # Exact foot and distance on the chosen segments (the expanded form above loses digits far from 0).
    t = np.clip(((q - a[seg]) * ab[seg]).sum(axis=1) / ab2[seg], 0.0, 1.0)
    foot = a[seg] + t[:, None] * ab[seg]
    dist = np.hypot(q[:, 0] - foot[:, 0], q[:, 1] - foot[:, 1])
    return dist, foot, seg


def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(M,) bool: which of ``points`` (M, 2) lie inside the closed ``polygon`` (N, 2) (even-odd rule)."""
    q = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(polygon, dtype=np.float64)
    x0, y0 = p[:, 0], p[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    qy = q[:, 1:2]
    crosses = (y0[None] > qy) != (y1[None] > qy)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0[None] + (qy - y0[None]) * (x1 - x0)[None] / (y1 - y0)[None]
    return (np.sum(crosses & (q[:, 0:1] < xint), axis=1) % 2) == 1


# --------------------------------------------------------------------------
# 1. White paint
# --------------------------------------------------------------------------

def _odd(n: float) -> int:
    k = max(1, int(round(n)))
    return k if k % 2 == 1 else k + 1


def white_paint_mask(image: np.ndarray, ppm: float, config: ExtractConfig = ExtractConfig()) -> np.ndarray:
    """Binary mask of white paint in a top-down photo.

    Args:
        image: (H, W, 3) uint8 BGR, top-down at ``ppm`` px/m.
        ppm: pixels per metre of ``image``.
        config: thresholds (:class:`ExtractConfig`).

    Returns:
        (H, W) uint8, 255 = paint.

    Raises:
        ValueError: not an (H, W, 3) uint8 image or a non-positive scale.
    """
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError("image must be (H, W, 3) uint8 BGR, got %s" % (
            (image.shape, image.dtype) if isinstance(image, np.ndarray) else type(image).__name__,))
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise ValueError("image is too small (%dx%d)" % (image.shape[1], image.shape[0]))
    if not (ppm > 0 and math.isfinite(ppm)):
        raise ValueError("ppm must be positive and finite, got %r" % (ppm,))
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB)
    lightness = lab[..., 0]
    chroma = np.hypot(lab[..., 1].astype(np.float32) - 128.0, lab[..., 2].astype(np.float32) - 128.0)
    k = _odd(config.tophat_m * ppm)
    tophat = cv2.morphologyEx(lightness, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    mask = ((tophat >= config.min_contrast) & (lightness >= config.min_lightness)
            & (chroma <= config.max_chroma)).astype(np.uint8) * 255
    # Speckle (JPEG noise, gravel) is thinner than any paint: a 3x3 opening removes it.
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    kc = _odd(config.close_m * ppm)
    if kc > 1:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kc, kc)))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    min_area = config.min_blob_m2 * ppm * ppm
    keep = np.zeros(n, dtype=bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area
    return (keep[labels].astype(np.uint8)) * 255


# --------------------------------------------------------------------------
# 2. Tracing
# --------------------------------------------------------------------------

def _neighbours(img: np.ndarray) -> Tuple[np.ndarray, ...]:
    """The 8 neighbours of the interior of a padded 0/1 image, in order N NE E SE S SW W NW."""
    return (img[:-2, 1:-1], img[:-2, 2:], img[1:-1, 2:], img[2:, 2:],
            img[2:, 1:-1], img[2:, :-2], img[1:-1, :-2], img[:-2, :-2])


def _simple_point_lut() -> np.ndarray:
    """(256,) bool: whether a skeleton pixel with this 8-neighbour code (bit i = neighbour i in
    N NE E SE S SW W NW order) may be deleted without changing topology nor shortening a line:
    it has >= 2 neighbours forming one 8-connected group and a background 4-neighbour."""
    pos = [(0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1)]
    lut = np.zeros(256, dtype=bool)
    for code in range(256):
        on = [i for i in range(8) if code >> i & 1]
        if len(on) < 2 or all(code >> i & 1 for i in (0, 2, 4, 6)):
            continue
        seen = {on[0]}
        stack = [on[0]]
        while stack:
            i = stack.pop()
            for j in on:
                if j not in seen and max(abs(pos[i][0] - pos[j][0]), abs(pos[i][1] - pos[j][1])) == 1:
                    seen.add(j)
                    stack.append(j)
        lut[code] = len(seen) == len(on)
    return lut


_LUT = _simple_point_lut()


def _codes(img: np.ndarray) -> np.ndarray:
    code = np.zeros((img.shape[0] - 2, img.shape[1] - 2), dtype=np.uint8)
    for i, nb in enumerate(_neighbours(img)):
        code |= (nb << i).astype(np.uint8)
    return code


def skeletonize(mask: np.ndarray) -> np.ndarray:
    """One-pixel-wide 8-connected skeleton of a binary mask.

    Zhang & Suen's parallel thinning (CACM 27(3), 1984), then deletion of the remaining staircase
    pixels (8-simple points with two or more neighbours) so that every line pixel has exactly two
    neighbours and junctions are real.

    Args:
        mask: (H, W) uint8 or bool, non-zero = foreground.

    Returns:
        (H, W) uint8, 1 = skeleton.
    """
    if mask.ndim != 2:
        raise ValueError("mask must be (H, W), got shape %s" % (mask.shape,))
    out = np.zeros(mask.shape, dtype=np.uint8)
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return out
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    img = np.pad((mask[y0:y1, x0:x1] > 0).astype(np.uint8), 1)
    centre = img[1:-1, 1:-1]
    while True:
        changed = False
        for step in (0, 1):
            p2, p3, p4, p5, p6, p7, p8, p9 = _neighbours(img)
            count = p2 + p3 + p4 + p5 + p6 + p7 + p8 + p9
            seq = (p2, p3, p4, p5, p6, p7, p8, p9, p2)
            trans = np.zeros_like(count)
            for a, b in zip(seq[:-1], seq[1:]):
                trans += (a == 0) & (b == 1)
            if step == 0:
                c = ((p2 & p4 & p6) == 0) & ((p4 & p6 & p8) == 0)
            else:
                c = ((p2 & p4 & p8) == 0) & ((p2 & p6 & p8) == 0)
            remove = (centre == 1) & (count >= 2) & (count <= 6) & (trans == 1) & c
            if remove.any():
                centre[remove] = 0
                changed = True
        if not changed:
            break
    # Staircase clean-up: sequential, because deleting two adjacent simple points at once can cut a line.
    for _ in range(4):
        cand = np.argwhere((centre == 1) & _LUT[_codes(img)])
        removed = 0
        for r, c in cand:
            win = img[r:r + 3, c:c + 3]
            code = (int(win[0, 1]) | int(win[0, 2]) << 1 | int(win[1, 2]) << 2 | int(win[2, 2]) << 3
                    | int(win[2, 1]) << 4 | int(win[2, 0]) << 5 | int(win[1, 0]) << 6 | int(win[0, 0]) << 7)
            if _LUT[code]:
                img[r + 1, c + 1] = 0
                removed += 1
        if not removed:
            break
    out[y0:y1, x0:x1] = img[1:-1, 1:-1]
    return out


def trace_strokes(skeleton: np.ndarray, spur_px: float = 0.0) -> List[Tuple[np.ndarray, bool]]:
    """Walk a one-pixel skeleton into polylines.

    Branches run between nodes (end points: one neighbour; junctions: three or more); rings without
    nodes become closed strokes.  Branches from a junction to a free end shorter than ``spur_px``
    (thinning artefacts at blob corners) are dropped.

    Args:
        skeleton: (H, W) uint8, 1 = skeleton (as from :func:`skeletonize`).
        spur_px: spur length limit, px.

    Returns:
        List of ``(points (N, 2) float64 pixel (x, y), closed)``.
    """
    h, w = skeleton.shape
    pad = np.pad((skeleton > 0).astype(np.uint8), 1)
    wp = w + 2
    count = np.zeros_like(pad, dtype=np.int32)
    count[1:-1, 1:-1] = sum(nb.astype(np.int32) for nb in _neighbours(pad))
    flat = pad.ravel()
    cnt = count.ravel()
    offsets = (-wp, -wp + 1, 1, wp + 1, wp, wp - 1, -1, -wp - 1)
    on = np.flatnonzero(flat)
    node = set(int(i) for i in on[cnt[on] != 2])
    used = set()  # type: set
    branches = []  # type: List[Tuple[List[int], bool, int, int]]

    def walk(start: int, nxt: int) -> List[int]:
        path = [start, nxt]
        prev, cur = start, nxt
        while cur not in node:
            used.add(cur)
            step = [cur + o for o in offsets if flat[cur + o] and cur + o != prev]
            if not step:
                break
            prev, cur = cur, step[0]
            if cur == path[0] and cur not in node:
                break
            path.append(cur)
        return path

    for n in sorted(node):
        for o in offsets:
            q = n + o
            if not flat[q]:
                continue
            if q in node:
                if n < q:  # adjacent nodes (inside a junction cluster): a one-segment branch
                    branches.append(([n, q], False, cnt[n], cnt[q]))
                continue
            if q in used:
                continue
            path = walk(n, q)
            branches.append((path, False, cnt[path[0]], cnt[path[-1]]))
    for i in on:
        i = int(i)
        if i in used or i in node:
            continue
        # A ring without nodes: walk until back at the start.
        used.add(i)
        path = [i]
        prev, cur = -1, i
        while True:
            step = [cur + o for o in offsets if flat[cur + o] and cur + o != prev and (cur + o) not in used]
            if not step:
                break
            prev, cur = cur, step[0]
            used.add(cur)
            path.append(cur)
        branches.append((path, len(path) > 2, 2, 2))

    out = []  # type: List[Tuple[np.ndarray, bool]]
    for path, closed, c0, c1 in branches:
        ys, xs = np.divmod(np.asarray(path, dtype=np.int64), wp)
        pts = np.stack([xs - 1, ys - 1], axis=1).astype(np.float64)
        if not closed and ((c0 == 1) != (c1 == 1)) and polyline_length(pts, closed=False) < spur_px:
            continue
        out.append((pts, closed))
    return out


# --------------------------------------------------------------------------
# 3. Linking strokes into chains
# --------------------------------------------------------------------------

def _end_tangent(p: np.ndarray, at_end: bool, dist: float) -> np.ndarray:
    """Unit direction pointing out of an open polyline at one end, from the last ``dist`` of it."""
    q = p[::-1] if not at_end else p
    s = _cumlen(q[::-1], closed=False)  # from the end backwards
    j = int(np.searchsorted(s, dist))
    j = min(max(j, 1), len(q) - 1)
    v = q[-1] - q[-1 - j]
    nv = math.hypot(v[0], v[1])
    if nv < 1e-9:
        v = q[-1] - q[0]
        nv = math.hypot(v[0], v[1])
    return v / nv if nv > 1e-9 else np.zeros(2)


def _hermite(p0: np.ndarray, t0: np.ndarray, p1: np.ndarray, t1: np.ndarray, step: float) -> np.ndarray:
    """Interior points of a cubic Hermite bridge from p0 (leaving along t0) to p1 (arriving along t1)."""
    d = float(np.hypot(*(p1 - p0)))
    n = int(d / step)
    if n < 2:
        return np.zeros((0, 2))
    u = np.linspace(0.0, 1.0, n + 1)[1:-1, None]
    h00, h10, h01, h11 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u, -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
    return h00 * p0 + h10 * (t0 * d) + h01 * p1 + h11 * (t1 * d)


@dataclasses.dataclass(frozen=True)
class Chain:
    """Linked strokes: ``points`` (N, 2) float64 in the strokes' unit, ``closed``, member ``strokes``,
    ``bridged`` (total gap length bridged, same unit)."""

    points: np.ndarray
    closed: bool
    strokes: Tuple[int, ...]
    bridged: float


def link_strokes(strokes: Sequence[Tuple[np.ndarray, bool]], ppm: float,
                 config: ExtractConfig = ExtractConfig()) -> List[Chain]:
    """Join stroke ends into chains across gaps (dashes, paint broken by crossings).

    Every pair of free ends closer than ``max_gap_m`` whose end directions and gap direction agree
    within ``max_link_angle_deg`` is a candidate; candidates are accepted greedily by the cost
    ``gap + (angle_a + angle_b) * tangent_m`` (each end takes one link).  Gaps are bridged with cubic
    Hermite curves along the end directions.

    Args:
        strokes: ``(points (N, 2) float px, closed)`` as from :func:`trace_strokes`.
        ppm: px/m of the stroke coordinates.
        config: :class:`ExtractConfig` (``min_stroke_m``, ``tangent_m``, ``max_gap_m``,
            ``max_link_angle_deg``).

    Returns:
        Chains (closed rings first stay closed; open chains keep their order).
    """
    min_len = config.min_stroke_m * ppm
    tan_px = config.tangent_m * ppm
    max_gap = config.max_gap_m * ppm
    max_ang = math.radians(config.max_link_angle_deg)
    touch = max(2.0, 0.1 * ppm)  # ends this close are one junction: only their directions must agree
    chains = []  # type: List[Chain]
    opens = []  # type: List[np.ndarray]
    for i, (p, closed) in enumerate(strokes):
        if closed:
            if polyline_length(p, closed=True) >= min_len:
                chains.append(Chain(p, True, (i,), 0.0))
        elif len(p) >= 2 and polyline_length(p, closed=False) >= min_len:
            opens.append(p)
    if not opens:
        return chains
    ends = []  # (stroke, end) ; end 0 = start, 1 = last point
    pos = []
    tan = []
    for i, p in enumerate(opens):
        for e in (0, 1):
            ends.append((i, e))
            pos.append(p[-1] if e else p[0])
            tan.append(_end_tangent(p, bool(e), tan_px))
    pos_a = np.asarray(pos)
    tan_a = np.asarray(tan)
    diff = pos_a[None, :, :] - pos_a[:, None, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    cands = []
    ia, ib = np.nonzero((dist <= max_gap) & np.triu(np.ones_like(dist, dtype=bool), 1))
    for a, b in zip(ia.tolist(), ib.tolist()):
        sa, sb = ends[a][0], ends[b][0]
        if sa == sb and polyline_length(opens[sa], closed=False) < config.min_loop_m * ppm:
            continue  # a short stroke closing on itself is a blob outline, not a loop
        d = dist[a, b]
        turn = math.acos(max(-1.0, min(1.0, -float(np.dot(tan_a[a], tan_a[b])))))
        if d <= touch:
            if turn > max_ang:
                continue
            ang_a = ang_b = 0.5 * turn
        else:
            v = diff[a, b] / d
            ang_a = math.acos(max(-1.0, min(1.0, float(np.dot(tan_a[a], v)))))
            ang_b = math.acos(max(-1.0, min(1.0, -float(np.dot(tan_a[b], v)))))
            if ang_a > max_ang or ang_b > max_ang:
                continue
        cands.append((d + (ang_a + ang_b) * tan_px, a, b))
    cands.sort()
    partner = {}  # type: Dict[int, int]
    for _, a, b in cands:
        if a in partner or b in partner:
            continue
        partner[a] = b
        partner[b] = a

    def end_index(stroke: int, e: int) -> int:
        return 2 * stroke + e

    visited = set()  # type: set
    step = max(1.0, 0.02 * ppm)

    def follow(start_stroke: int, enter_end: int) -> Chain:
        pts = []  # type: List[np.ndarray]
        members = []  # type: List[int]
        bridged = 0.0
        s, e = start_stroke, enter_end
        closed = False
        while True:
            visited.add(s)
            members.append(s)
            p = opens[s] if e == 0 else opens[s][::-1]
            pts.append(p)
            out_end = end_index(s, 1 - e)
            if out_end not in partner:
                break
            nxt = partner[out_end]
            ns, ne = ends[nxt]
            bridge = _hermite(pos_a[out_end], tan_a[out_end], pos_a[nxt], -tan_a[nxt], step)
            bridged += float(dist[out_end, nxt])
            if ns == start_stroke and ne == enter_end:
                if len(bridge):
                    pts.append(bridge)
                closed = True
                break
            if ns in visited:
                break
            if len(bridge):
                pts.append(bridge)
            s, e = ns, ne
        return Chain(np.vstack(pts), closed, tuple(members), bridged)

    # Open chains start at a free end; what remains afterwards are rings.
    for i in range(len(opens)):
        if i in visited:
            continue
        for e in (0, 1):
            if end_index(i, e) not in partner:
                chains.append(follow(i, e))
                break
    for i in range(len(opens)):
        if i not in visited:
            chains.append(follow(i, 0))
    return chains


# --------------------------------------------------------------------------
# 4. Pairing the loops, 5. centrelines
# --------------------------------------------------------------------------

def _dense(p: np.ndarray, spacing: float) -> np.ndarray:
    length = polyline_length(p, closed=True)
    return resample_closed(p, max(8, int(math.ceil(length / spacing))))


def pair_lines(loops: Sequence[np.ndarray], config: ExtractConfig = ExtractConfig()
               ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pick the outer edge, the centre line and the inner edge among closed paint loops.

    They are three nested loops whose neighbours are about ``lane_width_m`` apart (median distance
    within ``width_tol_frac``); when several triples qualify, the one with the spacing closest to
    nominal wins.

    Args:
        loops: closed loops (N_i, 2) float64, metres.

    Returns:
        ``(outer_edge, centre, inner_edge)``, each (N, 2) float64 metres.

    Raises:
        ExtractionError: fewer than three loops, or no nested triple with lane-width spacing.
    """
    if len(loops) < 3:
        raise ExtractionError("found %d closed paint loop(s) longer than min_loop_m=%.1f m; need 3 "
                              "(outer edge, dashed centre, inner edge)" % (len(loops), config.min_loop_m))
    order = sorted(range(len(loops)), key=lambda i: -abs(signed_area(loops[i])))
    dense = {i: _dense(loops[i], 0.1) for i in order}
    w = config.lane_width_m
    best = None  # type: Optional[Tuple[float, int, int, int]]
    spacings = []
    for ia, a in enumerate(order):
        for ib in range(ia + 1, len(order)):
            b = order[ib]
            if not point_in_polygon(dense[b][:1], loops[a])[0]:
                continue
            dab = float(np.median(nearest_on_polyline(dense[b][::5], dense[a])[0]))
            spacings.append(dab)
            if abs(dab - w) > config.width_tol_frac * w:
                continue
            for ic in range(ib + 1, len(order)):
                c = order[ic]
                if not point_in_polygon(dense[c][:1], loops[b])[0]:
                    continue
                dbc = float(np.median(nearest_on_polyline(dense[c][::5], dense[b])[0]))
                if abs(dbc - w) > config.width_tol_frac * w:
                    continue
                score = abs(dab - w) + abs(dbc - w)
                if best is None or score < best[0]:
                    best = (score, a, b, c)
    if best is None:
        raise ExtractionError("no three nested paint loops spaced %.2f m +- %.0f %% apart among %d loop(s) "
                              "(lengths %s m; neighbour spacings %s m)" % (
                                  w, 100 * config.width_tol_frac, len(loops),
                                  ", ".join("%.1f" % polyline_length(lp) for lp in loops),
                                  ", ".join("%.2f" % s for s in spacings) or "none"))
    _, a, b, c = best
    return loops[a], loops[b], loops[c]


def _start_arclength(p: np.ndarray, centre: np.ndarray) -> float:
    """Arc length where the closed polyline crosses y = centre[1] at its smallest x < centre[0]."""
    q = np.vstack([p, p[:1]])
    s = _cumlen(p, closed=True)
    y0, y1 = q[:-1, 1] - centre[1], q[1:, 1] - centre[1]
    idx = np.flatnonzero((y0 <= 0) != (y1 <= 0))
    best_x, best_s = None, 0.0
    for i in idx:
        t = y0[i] / (y0[i] - y1[i])
        x = q[i, 0] + t * (q[i + 1, 0] - q[i, 0])
        if x < centre[0] and (best_x is None or x < best_x):
            best_x, best_s = x, s[i] + t * (s[i + 1] - s[i])
    return best_s


def midpoint_centreline(shared: np.ndarray, edge: np.ndarray, spacing_m: float = 0.5,
                        smooth_sigma_m: float = 0.3, sample_m: float = 0.05
                        ) -> Tuple[np.ndarray, float]:
    """Centreline of the lane between two closed paint lines.

    Each sample of ``shared`` (every ``sample_m``) is paired with its nearest point on ``edge``; the
    midpoints are smoothed with a circular Gaussian of ``smooth_sigma_m`` and resampled uniformly.
    For parallel curves the nearest point lies on the common normal, so the midpoint is exact.

    Args:
        shared: (N, 2) float64 metres, closed (the dashed centre line).
        edge: (M, 2) float64 metres, closed (an edge line).
        spacing_m: output spacing, m.
        smooth_sigma_m: smoothing along the curve, m.
        sample_m: sampling step of the computation, m.

    Returns:
        ``(points (K, 2) float64 metres, closed, in the order of shared; median width m)``.
    """
    s = _dense(_check_points(shared, "shared line"), sample_m)
    e = _dense(_check_points(edge, "edge line"), sample_m)
    dist, foot, _ = nearest_on_polyline(s, e)
    mid = 0.5 * (s + foot)
    length = polyline_length(mid)
    mid = resample_closed(mid, max(8, int(round(length / sample_m))))
    step = polyline_length(mid) / len(mid)
    mid = smooth_closed(mid, smooth_sigma_m / step)
    n = max(3, int(round(polyline_length(mid) / spacing_m)))
    return resample_closed(mid, n), float(np.median(dist))


@dataclasses.dataclass(frozen=True)
class LaneCentreline:
    """One lane's centreline: ``points`` (N, 2) float64 metres in the map frame, closed (first point
    not repeated), in driving order; ``direction`` 'ccw'|'cw'; ``width_m`` (median paint-centre to
    paint-centre distance); ``length_m`` (closed polyline length of ``points``)."""

    name: str
    direction: str
    width_m: float
    points: np.ndarray
    length_m: float


@dataclasses.dataclass(frozen=True)
class Extraction:
    """Result of :func:`extract_from_image`.

    Attributes:
        lanes: ``{'outer': LaneCentreline, 'inner': LaneCentreline}``.
        lines: ``{'outer_edge', 'centre', 'inner_edge'}`` -> (N, 2) float64 metres, closed paint loops.
        strokes: every traced stroke, ``(points (N, 2) metres, closed)`` (debug drawing).
        loops: every closed chain considered (metres).
        map: the frame (:class:`MapInfo`).
        image_size: (width, height) of the photo, px.
        work_scale: downscale factor used (work px / photo px).
        config: the :class:`ExtractConfig` used.
        paint_frac: fraction of working pixels classified as paint.
    """

    lanes: Dict[str, LaneCentreline]
    lines: Dict[str, np.ndarray]
    strokes: List[Tuple[np.ndarray, bool]]
    loops: List[np.ndarray]
    map: MapInfo
    image_size: Tuple[int, int]
    work_scale: float
    config: ExtractConfig
    paint_frac: float


def working_paint_mask(image: np.ndarray, map_info: Any, config: ExtractConfig
                       ) -> Tuple[np.ndarray, float, float, float]:
    """The white-paint mask of a top-down map at the working resolution (``config.work_ppm`` at most).

    Returns:
        ``(mask, sx, sy, wppm)``: the ``(h, w) uint8`` mask, the photo pixels per working pixel in x and y,
        and the working resolution (px/m).

    Raises:
        ValueError: not an ``(H, W, 3) uint8`` image.
        ExtractionError: no white paint.
    """
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError("image must be (H, W, 3) uint8 BGR")
    h, w = image.shape[:2]
    ppm = map_info.pixels_per_meter
    scale = min(1.0, config.work_ppm / ppm)
    if scale < 1.0:
        ww, wh = max(8, int(round(w * scale))), max(8, int(round(h * scale)))
        work = cv2.resize(image, (ww, wh), interpolation=cv2.INTER_AREA)
        sx, sy = w / float(ww), h / float(wh)
    else:
        work, sx, sy = image, 1.0, 1.0
    wppm = ppm / (0.5 * (sx + sy))
    mask = white_paint_mask(work, wppm, config)
    if not np.any(mask):
        raise ExtractionError("no white paint found (min_lightness=%d, min_contrast=%d, max_chroma=%.0f)" % (
            config.min_lightness, config.min_contrast, config.max_chroma))
    return mask, sx, sy, wppm


def extract_from_image(image: np.ndarray, map_info: MapInfo,
                       config: ExtractConfig = ExtractConfig()) -> Extraction:
    """Extract both lanes' centrelines from a top-down photo of the course.

    Args:
        image: (H, W, 3) uint8 BGR top-down photo in the frame of ``map_info``.
        map_info: scale and origin of the photo (:class:`MapInfo`; ``image_path`` is not read).
        config: :class:`ExtractConfig`.

    Returns:
        :class:`Extraction`.

    Raises:
        ValueError: malformed image.
        ExtractionError: the paint does not form the expected three nested loops.
    """
    mask, sx, sy, wppm = working_paint_mask(image, map_info, config)
    h, w = image.shape[:2]
    paint_frac = float(np.count_nonzero(mask)) / mask.size
    strokes_px = trace_strokes(skeletonize(mask), spur_px=config.spur_m * wppm)
    chains = link_strokes(strokes_px, wppm, config)

    def to_m(p: np.ndarray) -> np.ndarray:
        # Working pixel centres -> photo pixel coordinates (area resampling keeps pixel centres aligned).
        uv = np.stack([(p[:, 0] + 0.5) * sx - 0.5, (p[:, 1] + 0.5) * sy - 0.5], axis=1)
        return map_info.pixel_to_world(uv)

    loops = [to_m(c.points) for c in chains if c.closed and len(c.points) >= 8
             and polyline_length(c.points) >= config.min_loop_m * wppm]
    outer_edge, centre, inner_edge = pair_lines(loops, config)
    lanes = {}
    middle = centre.mean(axis=0)
    for name, edge in (("outer", outer_edge), ("inner", inner_edge)):
        pts, width = midpoint_centreline(centre, edge, config.spacing_m, config.smooth_sigma_m)
        ccw = DRIVING_DIRECTION[name] == "ccw"
        if (signed_area(pts) > 0) != ccw:
            pts = pts[::-1].copy()
        pts = resample_closed(pts, len(pts), start_s=_start_arclength(pts, middle))
        lanes[name] = LaneCentreline(name, DRIVING_DIRECTION[name], width, pts, polyline_length(pts))
    return Extraction(lanes=lanes, lines={"outer_edge": outer_edge, "centre": centre, "inner_edge": inner_edge},
                      strokes=[(to_m(p), c) for p, c in strokes_px], loops=loops, map=map_info,
                      image_size=(w, h), work_scale=1.0 / (0.5 * (sx + sy)), config=config,
                      paint_frac=paint_frac)


def read_image(path: str) -> np.ndarray:
    """Read a photo as (H, W, 3) uint8 BGR; raises :class:`MapFileError` when missing or unreadable."""
    if os.path.isdir(path):
        raise MapFileError("image %s is a directory" % path)
    if not os.path.isfile(path):
        raise MapFileError("image %s does not exist" % path)
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None or image.size == 0:
        raise MapFileError("cannot decode image %s" % path)
    return image


def extract_course(map_yaml: str, config: ExtractConfig = ExtractConfig()) -> Extraction:
    """:func:`extract_from_image` on the photo a Gazelle-Sim map YAML names."""
    info = read_map_yaml(map_yaml)
    return extract_from_image(read_image(info.image_path), info, config)


# --------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------

def _r2(v: float) -> float:
    out = round(float(v), 2)
    return 0.0 if out == 0 else out  # no "-0.0" in the file


def course_yaml_dict(ex: Extraction, name: str) -> Dict[str, Any]:
    """The course in our centreline format (points rounded to cm), as plain Python data.

    Keys: name, source, frame, pixels_per_meter, x_center_img, y_center_img, north_angle_deg, and lanes
    {outer, inner}: {direction, width_m, length_m, points [[x, y], ...]}.
    """
    src = ex.map.yaml_name or "map YAML"
    image = os.path.basename(ex.map.image_path)
    lanes = {}
    for lane_name in ("outer", "inner"):
        lane = ex.lanes[lane_name]
        lanes[lane_name] = {"direction": lane.direction, "width_m": _r2(lane.width_m),
                            "length_m": _r2(lane.length_m),
                            "points": [[_r2(x), _r2(y)] for x, y in lane.points]}
    return {
        "name": name,
        "source": "lane centrelines extracted from the paint of %s (%dx%d px) named by %s, by "
                  "lane_following.sim.extract (lanefollow course extract)" % (image, ex.image_size[0],
                                                                              ex.image_size[1], src),
        "frame": "map image frame of %s: x = (u - x_center_img) / pixels_per_meter, "
                 "y = (y_center_img - v) / pixels_per_meter, metres" % src,
        "pixels_per_meter": float(ex.map.pixels_per_meter),
        "x_center_img": float(ex.map.x_center_img),
        "y_center_img": float(ex.map.y_center_img),
        "north_angle_deg": _r2(ex.map.north_angle_deg),
        "lanes": lanes,
    }


def dump_course_yaml(data: Mapping[str, Any]) -> str:
    """YAML text of :func:`course_yaml_dict` output, one ``[x, y]`` point per line."""
    lines = ["# Lane centrelines in our course format (see lane_following.sim.extract).",
             "# Generated by `lanefollow course extract`; regenerate instead of editing."]
    for key in ("name", "source", "frame"):
        lines.append("%s: %s" % (key, json.dumps(str(data[key]))))
    for key in ("pixels_per_meter", "x_center_img", "y_center_img", "north_angle_deg"):
        lines.append("%s: %r" % (key, float(data[key])))
    lines.append("lanes:")
    for lane_name, lane in data["lanes"].items():
        lines.append("  %s:" % lane_name)
        lines.append("    direction: %s" % lane["direction"])
        lines.append("    width_m: %.2f" % lane["width_m"])
        lines.append("    length_m: %.2f" % lane["length_m"])
        lines.append("    points:")
        lines.extend("    - [%.2f, %.2f]" % (x, y) for x, y in lane["points"])
    return "\n".join(lines) + "\n"


def write_course_yaml(path: str, ex: Extraction, name: str) -> None:
    with open(path, "w") as fh:
        fh.write(dump_course_yaml(course_yaml_dict(ex, name)))


def write_csv(path: str, ex: Extraction) -> None:
    """CSV ``lane,direction,s_m,x_m,y_m`` of both centrelines (arc length from the lane's first point)."""
    rows = ["lane,direction,s_m,x_m,y_m"]
    for lane in ex.lanes.values():
        s = _cumlen(lane.points, closed=True)[:-1]
        rows.extend("%s,%s,%.3f,%.3f,%.3f" % (lane.name, lane.direction, si, x, y)
                    for si, (x, y) in zip(s, lane.points))
    with open(path, "w") as fh:
        fh.write("\n".join(rows) + "\n")


def read_course_lanes(path: str) -> Dict[str, np.ndarray]:
    """``{lane: (N, 2) float64 metres}`` from a course YAML in our format (validated)."""
    data = read_yaml(path)
    if not isinstance(data, dict) or not isinstance(data.get("lanes"), dict):
        raise MapFileError("%s: expected a mapping with 'lanes'" % path)
    out = {}
    for name, lane in data["lanes"].items():
        if not isinstance(lane, dict) or "points" not in lane:
            raise MapFileError("%s: lane %r has no points" % (path, name))
        try:
            out[name] = _check_points(np.asarray(lane["points"], dtype=np.float64), "%s lane %s" % (path, name))
        except (TypeError, ValueError) as exc:
            raise MapFileError(str(exc)) from None
    return out


# --------------------------------------------------------------------------
# Comparison with the reference waypoints
# --------------------------------------------------------------------------

def load_waypoints(path: str) -> np.ndarray:
    """The ``waypoints:`` list of a Gazelle-Sim waypoint YAML as (N, 2) float64 (x/y m or lat/lon deg)."""
    if os.path.isdir(path):
        raise MapFileError("waypoint file %s is a directory" % path)
    if not os.path.isfile(path):
        raise MapFileError("waypoint file %s does not exist" % path)
    data = read_yaml(path)
    if not isinstance(data, dict) or "waypoints" not in data:
        raise MapFileError("%s: no 'waypoints' list" % path)
    try:
        return _check_points(np.asarray(data["waypoints"], dtype=np.float64)[:, :2], "%s waypoints" % path)
    except (TypeError, ValueError, IndexError) as exc:
        raise MapFileError("%s: malformed waypoints (%s)" % (path, exc)) from None


def latlon_to_local(latlon: np.ndarray, origin: Optional[Tuple[float, float]] = None) -> np.ndarray:
    """WGS84 lat/lon degrees (N, 2) -> local east/north metres (N, 2) about ``origin`` (default: mean).

    Uses the ellipsoid's meridian and parallel arc lengths at the origin latitude (error well below
    1 mm over a 100 m course).
    """
    ll = _check_points(latlon, "lat/lon", min_points=1)
    if np.any(np.abs(ll[:, 0]) > 90) or np.any(np.abs(ll[:, 1]) > 180):
        raise ValueError("lat/lon out of range (expected degrees, lat first)")
    lat0, lon0 = (float(ll[:, 0].mean()), float(ll[:, 1].mean())) if origin is None else origin
    phi = math.radians(lat0)
    m_lat = 111132.92 - 559.82 * math.cos(2 * phi) + 1.175 * math.cos(4 * phi) - 0.0023 * math.cos(6 * phi)
    m_lon = 111412.84 * math.cos(phi) - 93.5 * math.cos(3 * phi) + 0.118 * math.cos(5 * phi)
    return np.stack([(ll[:, 1] - lon0) * m_lon, (ll[:, 0] - lat0) * m_lat], axis=1)


def fit_similarity(src: np.ndarray, dst: np.ndarray) -> Tuple[float, float, np.ndarray]:
    """Least-squares similarity dst ~ s R(theta) src + t (Umeyama, PAMI 1991), no reflection.

    Args:
        src, dst: (N >= 2, 2) float corresponding points.

    Returns:
        ``(scale, theta_rad, t (2,))``.
    """
    x = _check_points(src, "src", 2)
    y = _check_points(dst, "dst", 2)
    if x.shape != y.shape:
        raise ValueError("src and dst must have the same shape, got %s and %s" % (x.shape, y.shape))
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var = float((xc * xc).sum()) / len(x)
    if var <= 0:
        raise ValueError("src points are all identical")
    u, sv, vt = np.linalg.svd(yc.T @ xc / len(x))
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    r = u @ d @ vt
    scale = float(np.trace(np.diag(sv) @ d)) / var
    return scale, math.atan2(r[1, 0], r[0, 0]), my - scale * r @ mx


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclasses.dataclass(frozen=True)
class CurveDistance:
    """Distances between two closed curves A and B, metres: from A's points to B and back."""

    mean_ab: float
    max_ab: float
    mean_ba: float
    max_ba: float

    @property
    def mean(self) -> float:
        return 0.5 * (self.mean_ab + self.mean_ba)

    @property
    def hausdorff(self) -> float:
        return max(self.max_ab, self.max_ba)


def curve_distance(a: np.ndarray, b: np.ndarray, spacing: float = 0.1) -> CurveDistance:
    """Mean and max distance between two closed polylines (each densified to ``spacing``)."""
    da, db = _dense(_check_points(a, "curve a"), spacing), _dense(_check_points(b, "curve b"), spacing)
    ab = nearest_on_polyline(da, db)[0]
    ba = nearest_on_polyline(db, da)[0]
    return CurveDistance(float(ab.mean()), float(ab.max()), float(ba.mean()), float(ba.max()))


@dataclasses.dataclass(frozen=True)
class GpsFit:
    """Best-fit similarity of GPS waypoints onto the extracted centrelines.

    Attributes:
        scale: fitted scale (map m per local m).
        north_angle_deg: map-frame angle of geographic north, deg counter-clockwise from +x.
        translation: (2,) metres.
        points_map: ``{lane: (N, 2)}`` GPS waypoints in the map frame.
        residual: ``{lane: CurveDistance}`` from the mapped waypoints to our centreline and back.
        right_offset_m: ``{lane: mean signed offset}``, + = right of our centreline in driving order.
        common_offset_m: the one right offset of the fitted model, m.
        scatter_m: ``{lane: mean |signed offset - common_offset_m|}``, m (GPS noise and driving).
        lap_length_m: ``{lane: closed length of the GPS waypoints in local metres}``.
    """

    scale: float
    north_angle_deg: float
    translation: np.ndarray
    points_map: Dict[str, np.ndarray]
    residual: Dict[str, CurveDistance]
    right_offset_m: Dict[str, float]
    common_offset_m: float
    scatter_m: Dict[str, float]
    lap_length_m: Dict[str, float]


def _foot_right(points: np.ndarray, curve: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest points on a closed curve (N, 2) for points (M, 2): ``(foot (M, 2), right unit normal
    (M, 2) in the curve's order, signed offset (M,) with + = right of the curve)``."""
    _, foot, seg = nearest_on_polyline(points, curve)
    tang = np.roll(curve, -1, axis=0)[seg] - curve[seg]
    tang /= np.maximum(np.hypot(tang[:, 0], tang[:, 1]), 1e-12)[:, None]
    right = np.stack([tang[:, 1], -tang[:, 0]], axis=1)
    return foot, right, ((points - foot) * right).sum(axis=1)


def fit_gps(gps_latlon: Mapping[str, np.ndarray], lanes: Mapping[str, np.ndarray],
            north_angle_rad: float = 0.0, iterations: int = 40) -> GpsFit:
    """Fit one similarity mapping GPS waypoints of all lanes onto the extracted centrelines (ICP).

    The waypoints were logged as driven, a roughly constant distance right of the lane centre (README
    of the data: 0.5-0.8 m), which on a loop driven one way round the outer lane and the other way round
    the inner lane would bias the fitted scale.  So the model is: waypoint = similarity^-1(centreline
    point + d * right normal), with one offset d shared by all lanes.  Each iteration takes the nearest
    centreline points of the mapped waypoints (same lane) and their right normals; ten point-to-point
    steps (d = mean signed offset, :func:`fit_similarity` to the offset targets) are followed by
    point-to-line steps (one linear least-squares solve for scale, rotation, translation and d).  ICP
    starts from the map's north angle and from seven more rotations 45 deg apart; the first is kept
    unless another start's residual is less than half of it (a rounded-square course is nearly
    quarter-turn symmetric, so a declared north angle that is about right should win over a symmetric
    look-alike).

    Args:
        gps_latlon: ``{lane: (N, 2) lat/lon deg}``.
        lanes: ``{lane: (M, 2) metres}`` centrelines in driving order (same keys).
        north_angle_rad: the map's north angle (initial guess).

    Returns:
        :class:`GpsFit` (residuals and offsets measured against the centrelines themselves).
    """
    names = [k for k in gps_latlon if k in lanes]
    if not names:
        raise ValueError("no lane has both GPS waypoints and a centreline")
    origin_all = np.vstack([np.asarray(gps_latlon[k], dtype=np.float64) for k in names])
    origin = (float(origin_all[:, 0].mean()), float(origin_all[:, 1].mean()))
    local = {k: latlon_to_local(gps_latlon[k], origin) for k in names}
    dense = {k: _dense(np.asarray(lanes[k], dtype=np.float64), 0.1) for k in names}
    src_all = np.vstack([local[k] for k in names])
    dst_centroid = np.vstack([dense[k] for k in names]).mean(axis=0)
    fits = []  # type: List[Tuple[float, float, float, np.ndarray, float]]
    for eighth in range(8):
        theta = north_angle_rad - math.pi / 2 + eighth * math.pi / 4  # east (+x local) -> map angle
        scale = 1.0
        t = dst_centroid - _rot(theta) @ src_all.mean(axis=0)
        err = float("inf")
        for it in range(iterations):
            parts = [_foot_right(scale * local[k] @ _rot(theta).T + t, dense[k]) for k in names]
            offsets = np.concatenate([p[2] for p in parts])
            d = float(offsets.mean())
            err = float(np.mean(np.abs(offsets - d)))
            if it < 10:
                # Point-to-point steps first: robust from a rough start.
                scale, theta, t = fit_similarity(src_all, np.vstack([p[0] + d * p[1] for p in parts]))
                continue
            # Then point-to-line steps, which converge in a few iterations where point-to-point ICP
            # creeps along the curve: n . (sR x + t - foot) = d is linear in (s cos, s sin, t, d).
            foot = np.vstack([p[0] for p in parts])
            nrm = np.vstack([p[1] for p in parts])
            x, y = src_all[:, 0], src_all[:, 1]
            a_mat = np.stack([nrm[:, 0] * x + nrm[:, 1] * y, nrm[:, 1] * x - nrm[:, 0] * y,
                              nrm[:, 0], nrm[:, 1], -np.ones(len(x))], axis=1)
            sol = np.linalg.lstsq(a_mat, (nrm * foot).sum(axis=1), rcond=None)[0]
            new_scale, new_theta = math.hypot(sol[0], sol[1]), math.atan2(sol[1], sol[0])
            change = abs(new_scale - scale) + abs(new_theta - theta) + float(np.abs(sol[2:4] - t).sum()) * 1e-2
            scale, theta, t = new_scale, new_theta, sol[2:4].copy()
            if change < 1e-10:
                break
        fits.append((err, scale, theta, t, d))
    best = min(fits, key=lambda f: f[0])
    if fits[0][0] <= 2.0 * best[0]:
        best = fits[0]
    _, scale, theta, t, d = best
    mapped = {k: scale * local[k] @ _rot(theta).T + t for k in names}
    signed = {k: _foot_right(mapped[k], dense[k])[2] for k in names}
    return GpsFit(scale=scale, north_angle_deg=math.degrees(theta + math.pi / 2) % 360.0, translation=t,
                  points_map=mapped,
                  residual={k: curve_distance(mapped[k], lanes[k]) for k in names},
                  right_offset_m={k: float(np.mean(signed[k])) for k in names}, common_offset_m=d,
                  scatter_m={k: float(np.mean(np.abs(signed[k] - d))) for k in names},
                  lap_length_m={k: polyline_length(local[k]) for k in names})


@dataclasses.dataclass(frozen=True)
class WaypointComparison:
    """Extracted centrelines against the reference waypoints (either part may be missing)."""

    lengths: Dict[str, Dict[str, float]]  # source -> lane -> lap length m
    sim: Dict[str, CurveDistance]
    sim_points: Dict[str, np.ndarray]
    gps: Optional[GpsFit]


def _find_waypoint_dir(directory: str, kind: str) -> Optional[str]:
    for cand in (os.path.join(directory, "waypoints_" + kind), directory):
        if all(os.path.isfile(os.path.join(cand, f)) for f in WAYPOINT_FILES.values()):
            pts = load_waypoints(os.path.join(cand, WAYPOINT_FILES["outer"]))
            is_gps = bool(np.all(np.abs(pts[:, 0]) <= 90) and np.ptp(pts[:, 0]) < 0.1 and np.ptp(pts[:, 1]) < 0.1)
            if is_gps == (kind == "gps"):
                return cand
    return None


def compare_waypoints(ex: Extraction, directory: str) -> WaypointComparison:
    """Compare with ``waypoints_sim/`` (x/y m) and ``waypoints_gps/`` (lat/lon) under ``directory``
    (or with the eastbound/northbound files in ``directory`` itself).

    Raises:
        MapFileError: neither kind of waypoints is found.
    """
    ours = {k: v.points for k, v in ex.lanes.items()}
    lengths = {"extracted": {k: v.length_m for k, v in ex.lanes.items()}, "paper": dict(PAPER_LAP_LENGTH_M)}
    sim_dir, gps_dir = _find_waypoint_dir(directory, "sim"), _find_waypoint_dir(directory, "gps")
    if sim_dir is None and gps_dir is None:
        raise MapFileError("%s holds neither waypoints_sim/ nor waypoints_gps/ (%s)" % (
            directory, " + ".join(WAYPOINT_FILES.values())))
    sim = {}  # type: Dict[str, CurveDistance]
    sim_points = {}  # type: Dict[str, np.ndarray]
    if sim_dir is not None:
        for lane, fname in WAYPOINT_FILES.items():
            sim_points[lane] = load_waypoints(os.path.join(sim_dir, fname))
            sim[lane] = curve_distance(ours[lane], sim_points[lane])
        lengths["waypoints_sim"] = {k: polyline_length(v) for k, v in sim_points.items()}
    gps = None
    if gps_dir is not None:
        latlon = {lane: load_waypoints(os.path.join(gps_dir, f)) for lane, f in WAYPOINT_FILES.items()}
        gps = fit_gps(latlon, ours, ex.map.north_angle_rad)
        lengths["waypoints_gps"] = dict(gps.lap_length_m)
        # The fitted scale measures the photo's px/m against GPS: our laps in GPS (ground) metres.
        lengths["extracted_gps_scale"] = {k: v.length_m / gps.scale for k, v in ex.lanes.items()}
    return WaypointComparison(lengths, sim, sim_points, gps)


def format_comparison(cmp: WaypointComparison) -> str:
    """The comparison as a plain-text table (for the CLI and the README)."""
    out = ["lap length (m)                      outer (ccw)   inner (cw)"]
    labels = {"extracted": "extracted centreline", "waypoints_sim": "waypoints_sim (Gazelle-Sim)",
              "waypoints_gps": "waypoints_gps (as driven)", "paper": "paper (section VIII)",
              "extracted_gps_scale": "extracted / GPS-fit scale"}
    for key in ("extracted", "waypoints_sim", "waypoints_gps", "extracted_gps_scale", "paper"):
        if key in cmp.lengths:
            row = cmp.lengths[key]
            out.append("%-34s %11.2f %12.2f" % (labels[key], row["outer"], row["inner"]))
    ext = cmp.lengths["extracted"]
    for key in ("waypoints_sim", "waypoints_gps", "paper"):
        if key in cmp.lengths:
            row = cmp.lengths[key]
            out.append("%-34s %+10.1f%% %+11.1f%%" % ("  extracted vs " + key.replace("waypoints_", ""),
                                                     100 * (ext["outer"] / row["outer"] - 1),
                                                     100 * (ext["inner"] / row["inner"] - 1)))
    if cmp.sim:
        out.append("")
        out.append("distance to waypoints_sim (m)       outer (ccw)   inner (cw)")
        for label, attr in (("extracted -> sim: mean", "mean_ab"), ("extracted -> sim: max", "max_ab"),
                            ("sim -> extracted: mean", "mean_ba"), ("sim -> extracted: max", "max_ba")):
            out.append("%-34s %11.2f %12.2f" % (label, getattr(cmp.sim["outer"], attr),
                                                getattr(cmp.sim["inner"], attr)))
    if cmp.gps is not None:
        g = cmp.gps
        out.append("")
        out.append("waypoints_gps fitted by one similarity + common right offset (both lanes):")
        out.append("  scale %.4f map m per GPS m, north at %.1f deg from +x" % (g.scale, g.north_angle_deg))
        out.append("GPS -> extracted (m)                outer (ccw)   inner (cw)")
        out.append("%-34s %11.2f %12.2f" % ("mean distance", g.residual["outer"].mean_ab,
                                            g.residual["inner"].mean_ab))
        out.append("%-34s %11.2f %12.2f" % ("max distance", g.residual["outer"].max_ab,
                                            g.residual["inner"].max_ab))
        out.append("%-34s %+11.2f %+12.2f" % ("mean offset (+ = right of lane)", g.right_offset_m["outer"],
                                              g.right_offset_m["inner"]))
        out.append("%-34s %11.2f %12.2f" % ("mean |offset - %.2f|" % g.common_offset_m, g.scatter_m["outer"],
                                            g.scatter_m["inner"]))
    return "\n".join(out)


# --------------------------------------------------------------------------
# Debug drawing
# --------------------------------------------------------------------------

def draw_debug(image: np.ndarray, ex: Extraction, comparison: Optional[WaypointComparison] = None,
               max_side: int = 1600) -> np.ndarray:
    """A downscaled copy of the photo with the traced paint, the three paint loops, both centrelines
    (arrow at the start, in driving order) and, if given, the reference waypoints.

    Args:
        image: (H, W, 3) uint8 BGR, the photo of ``ex``.

    Returns:
        (h, w, 3) uint8 BGR, longest side ``max_side`` or less.
    """
    h, w = image.shape[:2]
    f = min(1.0, float(max_side) / max(h, w))
    out = cv2.resize(image, (int(round(w * f)), int(round(h * f))), interpolation=cv2.INTER_AREA)
    out = (0.6 * out).astype(np.uint8)  # dimmed, so that the overlay stands out

    def px(p: np.ndarray) -> np.ndarray:
        return np.round(ex.map.world_to_pixel(p) * f).astype(np.int32).reshape(-1, 1, 2)

    for p, closed in ex.strokes:
        cv2.polylines(out, [px(p)], closed, (160, 160, 160), 1, cv2.LINE_AA)
    colours = {"outer_edge": (0, 0, 255), "centre": (0, 215, 255), "inner_edge": (255, 64, 0)}
    for name, p in ex.lines.items():
        cv2.polylines(out, [px(p)], True, colours[name], 2, cv2.LINE_AA)
    lane_colours = {"outer": (0, 255, 0), "inner": (255, 255, 0)}
    for name, lane in ex.lanes.items():
        q = px(lane.points)
        cv2.polylines(out, [q], True, lane_colours[name], 2, cv2.LINE_AA)
        for i in range(0, len(q), max(1, len(q) // 12)):
            cv2.arrowedLine(out, tuple(int(v) for v in q[i, 0]), tuple(int(v) for v in q[(i + 3) % len(q), 0]),
                            lane_colours[name], 2, cv2.LINE_AA, tipLength=0.5)
        cv2.circle(out, tuple(int(v) for v in q[0, 0]), 7, lane_colours[name], 2, cv2.LINE_AA)
    if comparison is not None:
        for p in comparison.sim_points.values():
            for x, y in px(p)[:, 0]:
                cv2.circle(out, (int(x), int(y)), 3, (255, 255, 255), -1, cv2.LINE_AA)
        if comparison.gps is not None:
            for p in comparison.gps.points_map.values():
                for x, y in px(p)[:, 0]:
                    cv2.circle(out, (int(x), int(y)), 3, (255, 0, 255), -1, cv2.LINE_AA)
    legend = [("outer edge", colours["outer_edge"]), ("dashed centre", colours["centre"]),
              ("inner edge", colours["inner_edge"]), ("outer lane (ccw)", lane_colours["outer"]),
              ("inner lane (cw)", lane_colours["inner"]), ("traced strokes", (160, 160, 160))]
    if comparison is not None:
        legend += [("waypoints_sim", (255, 255, 255)), ("waypoints_gps (fitted)", (255, 0, 255))]
    for i, (text, colour) in enumerate(legend):
        cv2.putText(out, text, (12, 28 + 24 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.65, colour, 2, cv2.LINE_AA)
    return out
