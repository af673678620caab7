"""Steps shared by the classical lane detectors (paper section VI), written once.

* Hough line detection on an edge image, and filtering of segments by length
  and slope (sections VI-2, VI-4);
* extension of short segments and sampling of points from segments
  (section VI-4, "extension of lines");
* choosing the clusters nearest the bottom of the image (section VI-4);
* geometry: the least-squares line of paper eq. 1 (fitted as x(y)), the
  perspective-aware static offset from a line to the lane centre
  (sections VI-1, VI-4), homographies;
* debug drawing: every function draws on a BGR canvas and returns it; nothing
  here shows a window.

Presets (``config/presets``) are read by :mod:`lane_following.presets`.

Conventions: images are ``(H, W) uint8`` masks, white = non-zero; segments are
``(N, 4) float32`` arrays of ``x1, y1, x2, y2`` (px, origin top-left, y down);
points are ``(M, 2) float32`` arrays of ``x, y`` (px).
"""
from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from lane_following.detectors.base import LaneEstimate, LaneStatus, Segment

#: Confidence reported with each status (the detectors have no better calibrated measure).
STATUS_CONFIDENCE = {
    LaneStatus.NO_LINES: 0.0,
    LaneStatus.ONE_LINE: 0.5,
    LaneStatus.TWO_LINES: 1.0,
    LaneStatus.HELD: 0.25,
}

EMPTY_SEGMENTS = np.zeros((0, 4), np.float32)
EMPTY_POINTS = np.zeros((0, 2), np.float32)

# Debug colours (BGR).
RED = (0, 0, 255)
GREEN = (0, 255, 0)
BLUE = (255, 0, 0)
YELLOW = (0, 255, 255)
MAGENTA = (255, 0, 255)
CYAN = (255, 255, 0)
WHITE = (255, 255, 255)
GREY = (128, 128, 128)
ORANGE = (0, 165, 255)
#: Cluster colours: the first two are the chosen lane lines, the rest other clusters.
CLUSTER_COLOURS = (GREEN, RED, CYAN, MAGENTA, ORANGE, BLUE)


# --------------------------------------------------------------------------
# Estimates
# --------------------------------------------------------------------------

SIDE_SLOPE = 0.2  # |dx/dy| above which a line's lean (not its position) tells which side it is

def make_estimate(status: LaneStatus, cx: float, cy: float, image: np.ndarray,
                  lines: Sequence[Segment] = ()) -> LaneEstimate:
    """A :class:`LaneEstimate` for ``image`` (``(H, W)``) with the status's confidence.

    Raises:
        ValueError: a non-finite centre for a status that has one (a bug, never a silent NaN).
    """
    h, w = image.shape[:2]
    if status == LaneStatus.NO_LINES:
        return LaneEstimate.none(w, h)
    if not (math.isfinite(cx) and math.isfinite(cy)):
        raise ValueError("lane centre (%r, %r) is not finite for status %s" % (cx, cy, status.name))
    return LaneEstimate(status, float(cx), float(cy), int(w), int(h), tuple(lines), STATUS_CONFIDENCE[status])


# --------------------------------------------------------------------------
# Edges and Hough segments (sections VI-2, VI-4)
# --------------------------------------------------------------------------

def canny(image: np.ndarray, low: int, high: int) -> np.ndarray:
    """Canny edges ``(H, W) uint8`` of ``image`` (hysteresis thresholds in intensity units)."""
    return cv2.Canny(image, float(min(low, high)), float(max(low, high)))


def hough_segments(edges: np.ndarray, rho_px: float, theta_deg: float, threshold: int,
                   min_length_px: float, max_gap_px: float) -> np.ndarray:
    """Probabilistic Hough transform (``cv2.HoughLinesP``).

    Args:
        edges: ``(H, W) uint8`` edge or line mask (non-zero = candidate pixel).
        rho_px: distance resolution (px, > 0).
        theta_deg: angle resolution (deg, > 0).
        threshold: accumulator votes needed for a line.
        min_length_px: shortest segment returned (px).
        max_gap_px: largest gap bridged inside one segment (px).

    Returns:
        ``(N, 4) float32`` segments ``x1, y1, x2, y2`` (px); ``(0, 4)`` when none.
    """
    lines = cv2.HoughLinesP(edges, float(rho_px), math.radians(theta_deg), int(threshold),
                            minLineLength=float(min_length_px), maxLineGap=float(max_gap_px))
    if lines is None:
        return EMPTY_SEGMENTS
    # OpenCV 4 returns (N, 1, 4), OpenCV 5 (N, 4).
    return np.asarray(lines, np.float32).reshape(-1, 4)


def segment_lengths(segs: np.ndarray) -> np.ndarray:
    """``(N,) float32`` lengths (px) of ``(N, 4)`` segments."""
    d = segs[:, 2:4] - segs[:, 0:2]
    return np.hypot(d[:, 0], d[:, 1])


def segment_abs_slopes(segs: np.ndarray) -> np.ndarray:
    """``(N,) float64`` ``|dy/dx|`` of each segment; ``inf`` for vertical ones."""
    dx = np.abs(segs[:, 2].astype(np.float64) - segs[:, 0])
    dy = np.abs(segs[:, 3].astype(np.float64) - segs[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        slopes = np.where(dx > 0, dy / np.where(dx > 0, dx, 1.0), np.inf)
    # A zero-length segment (dx = dy = 0) has no direction: slope 0 so any slope filter drops it.
    slopes[(dx == 0) & (dy == 0)] = 0.0
    return slopes


def filter_segments(segs: np.ndarray, min_length_px: float = 0.0, min_abs_slope: float = 0.0) -> np.ndarray:
    """Keep segments at least ``min_length_px`` long whose ``|dy/dx| >= min_abs_slope``.

    The slope filter drops near-horizontal segments (stop bars, crosswalks, shadow edges), which cannot
    be the lane lines seen by a forward camera (paper section VI-2).

    Returns:
        the kept rows of ``segs`` (``(K, 4) float32``).
    """
    if len(segs) == 0:
        return EMPTY_SEGMENTS
    keep = segment_lengths(segs) >= min_length_px
    if min_abs_slope > 0.0:
        keep &= segment_abs_slopes(segs) >= min_abs_slope
    return segs[keep]


def extend_segments(segs: np.ndarray, factor: float, max_length_px: float) -> np.ndarray:
    """Lengthen segments shorter than ``max_length_px`` to ``factor`` times their length, about their midpoint.

    Short Hough segments of a dashed or worn line are extended so that DBSCAN joins them into one
    cluster (paper section VI-4); too large a factor merges distinct lines.

    Args:
        segs: ``(N, 4) float32``.
        factor: length multiplier (>= 1; 1 leaves segments unchanged).
        max_length_px: only segments strictly shorter than this are extended.

    Returns:
        a new ``(N, 4) float32`` array (``segs`` is not modified).
    """
    out = np.array(segs, np.float32, copy=True).reshape(-1, 4)
    if len(out) == 0 or factor <= 1.0:
        return out
    short = segment_lengths(out) < max_length_px
    if not np.any(short):
        return out
    p1, p2 = out[short, 0:2], out[short, 2:4]
    mid = 0.5 * (p1 + p2)
    half = 0.5 * factor * (p2 - p1)
    out[short, 0:2] = mid - half
    out[short, 2:4] = mid + half
    return out


def run_centres(mask: np.ndarray, out: Optional[np.ndarray] = None) -> np.ndarray:
    """The middle pixel of every horizontal run of non-zero pixels of ``mask``.

    A painted line seen by a forward camera crosses each row as one run, a few to ~30 px wide; its middle
    pixel lies on the line's centre line.  Hough on these pixels sees each marking once, one pixel a row,
    where Canny gives two edges a marking (and the ends of every dash): about a quarter of the pixels, so
    about a third of the Hough time (``HoughLinesP`` votes once per pixel and angle), and segments on the
    paint's centre instead of its borders.

    Args:
        mask: ``(H, W) uint8`` (non-zero = paint); not modified.
        out: optional ``(H, W) uint8`` buffer to write into (reused between frames: no allocation).

    Returns:
        ``(H, W) uint8``: 255 at each run's middle pixel (the left one of an even-width run), 0 elsewhere.
    """
    h, w = mask.shape[:2]
    if out is None or out.shape != (h, w) or out.dtype != np.uint8:
        out = np.zeros((h, w), np.uint8)
    else:
        out.fill(0)
    pts = cv2.findNonZero(mask)
    if pts is None:
        return out
    pts = pts.reshape(-1, 2)
    # Row-major index with one virtual column of padding, so that the last pixel of a row and the first
    # of the next are never consecutive (never one run).
    flat = pts[:, 1].astype(np.int64) * (w + 1) + pts[:, 0]
    breaks = np.flatnonzero(np.diff(flat) != 1)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [len(flat) - 1]))
    mid = (flat[starts] + flat[ends]) // 2
    out[mid // (w + 1), mid % (w + 1)] = 255
    return out


def dedupe_points(points: np.ndarray, cell_px: float) -> np.ndarray:
    """Keep the first point of ``points`` in each ``cell_px`` square cell (order kept).

    Overlapping extended segments (Hough returns a line several times, and extension makes
    neighbouring dashes overlap) put points on top of each other: they add DBSCAN cost, not
    information, and weigh a line by how many segments Hough found on it.

    Args:
        points: ``(M, 2) float32`` ``x, y`` (px).
        cell_px: cell side (px, > 0).

    Returns:
        ``(K, 2) float32``, K <= M.
    """
    if len(points) < 2:
        return points
    cells = np.floor(points / max(float(cell_px), 1e-3)).astype(np.int64)
    cells -= cells.min(axis=0)
    keys = cells[:, 1] * (int(cells[:, 0].max()) + 1) + cells[:, 0]
    _, first = np.unique(keys, return_index=True)
    first.sort()
    return points[first]


def rasterize_segments(segs: np.ndarray, shape: Tuple[int, int], thickness: int = 2) -> np.ndarray:
    """Draw segments into a new ``(H, W) uint8`` mask (255 on the lines); drawing clips to the image."""
    mask = np.zeros(shape[:2], np.uint8)
    t = max(1, int(thickness))
    for x1, y1, x2, y2 in np.rint(segs).astype(np.int64):
        cv2.line(mask, (int(x1), int(y1)), (int(x2), int(y2)), 255, t)
    return mask


def mask_points(mask: np.ndarray) -> np.ndarray:
    """``(M, 2) float32`` ``x, y`` of the non-zero pixels of ``mask`` (row-major order)."""
    pts = cv2.findNonZero(mask)
    if pts is None:
        return EMPTY_POINTS
    return pts.reshape(-1, 2).astype(np.float32)


def downsample_points(points: np.ndarray, percent: float, max_points: int) -> np.ndarray:
    """Keep every k-th point, ``k = ceil(100 / percent)``, then at most ``max_points`` evenly spaced.

    ``percent`` is clamped to ``(0, 100]``: at 0 or below only the first point is kept (the original
    REU code divided by zero there). ``max_points`` bounds the clustering cost per frame.
    """
    n = len(points)
    if n == 0:
        return points
    if percent <= 0.0:
        step = n
    else:
        step = max(1, int(math.ceil(100.0 / min(percent, 100.0) - 1e-9)))
    pts = points[::step]
    if max_points > 0 and len(pts) > max_points:
        idx = np.linspace(0, len(pts) - 1, int(max_points)).round().astype(np.int64)
        pts = pts[idx]
    return pts


def sample_segments(segs: np.ndarray, step_px: float) -> Tuple[np.ndarray, np.ndarray]:
    """Points every ``step_px`` along each segment, both end points included.

    Returns:
        ``(M, 2) float32`` points and ``(M,) int64`` index of the segment each came from.
    """
    if len(segs) == 0:
        return EMPTY_POINTS, np.zeros(0, np.int64)
    step = max(float(step_px), 1e-3)
    counts = np.maximum(2, np.ceil(segment_lengths(segs) / step).astype(np.int64) + 1)
    # Cap per segment so a huge step count from a tiny step cannot exhaust memory.
    counts = np.minimum(counts, 4096)
    seg_idx = np.repeat(np.arange(len(segs)), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    t = (np.arange(len(seg_idx)) - np.repeat(starts, counts)) / np.repeat(counts - 1, counts)
    p1 = segs[seg_idx, 0:2]
    p2 = segs[seg_idx, 2:4]
    pts = p1 + (p2 - p1) * t[:, None].astype(np.float32)
    return pts.astype(np.float32), seg_idx


# --------------------------------------------------------------------------
# Clusters (section VI-4)
# --------------------------------------------------------------------------

_THREADPOOLS = None  # type: Any


def sklearn_single_thread() -> Any:
    """Context manager: scikit-learn's OpenMP pool limited to one thread, with its validation skipped.

    K-Means on ~100 points per frame is dominated by pool overhead: with two OpenMP threads on a busy
    two-core machine one call took 8 ms instead of 0.3 ms. The ``threadpoolctl`` controller is built
    once (library discovery costs ~2 ms); entering its limit is cheap. The inputs passed under this
    context are finite arrays built by the detectors, so sklearn's finiteness and parameter checks
    (~0.3 ms per call) are skipped too.
    """
    import contextlib

    import sklearn
    from threadpoolctl import ThreadpoolController

    global _THREADPOOLS
    if _THREADPOOLS is None:
        _THREADPOOLS = ThreadpoolController()
    stack = contextlib.ExitStack()
    stack.enter_context(_THREADPOOLS.limit(limits=1, user_api="openmp"))
    stack.enter_context(sklearn.config_context(assume_finite=True, skip_parameter_validation=True))
    return stack


def clusters_nearest_bottom(points: np.ndarray, labels: np.ndarray, count: int = 2,
                            min_points: int = 1) -> List[np.ndarray]:
    """The ``count`` clusters whose lowest point is nearest the bottom of the image.

    The lines directly in front of the vehicle reach furthest down the image (paper section VI-4).
    Noise (label -1) and clusters with fewer than ``min_points`` points are ignored.

    Args:
        points: ``(M, 2)`` ``x, y`` (px).
        labels: ``(M,)`` int cluster labels (-1 = noise), as returned by DBSCAN.
        count: how many clusters to return at most.
        min_points: smallest cluster kept.

    Returns:
        up to ``count`` arrays ``(K_i, 2)`` of cluster points, lowest-reaching first.
    """
    candidates = []  # type: List[Tuple[float, int, np.ndarray]]
    for label in np.unique(labels):
        if label < 0:
            continue
        pts = points[labels == label]
        if len(pts) >= max(1, min_points):
            candidates.append((float(pts[:, 1].max()), int(label), pts))
    # Ties broken by label so the order is deterministic.
    candidates.sort(key=lambda c: (-c[0], c[1]))
    return [c[2] for c in candidates[:count]]


def clusters_innermost_pair(points: np.ndarray, labels: np.ndarray, width: int, height: int,
                            min_points: int = 1) -> List[np.ndarray]:
    """The ego lane's lines: the innermost cluster on each side of the image centre (one when a side has none).

    A cluster is a left or a right line by its lean (in perspective a right line leans right toward the
    bottom, ``dx/dy > 0``) when its least-squares fit is steeper than ``SIDE_SLOPE`` in ``|dx/dy|``, else
    by where its lowest point lies against the centre column.  On each side the line nearest the centre
    at the bottom row (its fit extended there) is the ego lane's: a kerb, a concrete patch or the next
    lane's line beyond it is further out.  This is what ``clusters_nearest_bottom`` gets wrong when an
    outer edge (a patch, a verge) reaches lower in the image than the ego lane's dashed line.

    Args:
        points: ``(M, 2)`` ``x, y`` (px).
        labels: ``(M,)`` int cluster labels (-1 = noise).
        width, height: of the image (px).
        min_points: smallest cluster kept.

    Returns:
        ``[left, right]`` point arrays; ``[innermost]`` when only one side has clusters (two lines on one
        side are not a lane: the inner one is the ego lane's line); ``[]`` without clusters.
    """
    mid = (width - 1) / 2.0
    bottom = float(height - 1)
    left = []  # type: List[Tuple[float, int, np.ndarray]]
    right = []  # type: List[Tuple[float, int, np.ndarray]]
    for label in np.unique(labels):
        if label < 0:
            continue
        pts = points[labels == label]
        if len(pts) < max(1, min_points):
            continue
        fit = fit_x_of_y(pts)
        low = pts[int(np.argmax(pts[:, 1]))]
        x_bottom = fit[0] * bottom + fit[1] if fit is not None else float(low[0])
        if fit is not None and abs(fit[0]) > SIDE_SLOPE:
            is_right = fit[0] > 0
        else:
            is_right = float(low[0]) > mid
        (right if is_right else left).append((abs(x_bottom - mid), int(label), pts))
    left.sort(key=lambda c: (c[0], c[1]))
    right.sort(key=lambda c: (c[0], c[1]))
    return [side[0][2] for side in (left, right) if side]


def two_line_centre(clusters: Sequence[np.ndarray], fits: Sequence[Optional[Tuple[float, float]]],
                    mode: str = "common_row") -> Tuple[float, float]:
    """Lane centre ``(cx, cy)`` (px) from two lane-line clusters (paper section VI-4).

    Args:
        clusters: two ``(K_i, 2)`` arrays of ``x, y`` points.
        fits: each cluster's ``x = m y + b`` (:func:`fit_x_of_y`), or None.
        mode: ``"centroid"``: the mean of the two centroids, literally the paper's method;
            ``"common_row"``: the mean of the two fitted lines at one row, the mean centroid row moved
            into the rows both clusters reach, or into the shorter cluster's rows when they share none
            (so only the longer, better conditioned fit is extrapolated). Falls back to ``centroid``
            when a fit is missing.

    Centroids of a dashed and a solid line, or of lines clipped unequally by the image border, lie at
    different rows; their plain mean is then biased (~15 px on the synthetic course frames).
    """
    cents = np.array([np.asarray(c, np.float64).mean(axis=0) for c in clusters])
    cx, cy = float(cents[:, 0].mean()), float(cents[:, 1].mean())
    if mode != "common_row" or any(f is None for f in fits):
        return cx, cy
    ranges = [(float(c[:, 1].min()), float(c[:, 1].max())) for c in clusters]
    top, bottom = max(r[0] for r in ranges), min(r[1] for r in ranges)
    if top > bottom:
        top, bottom = min(ranges, key=lambda r: r[1] - r[0])
    cy = float(np.clip(cy, top, bottom))
    return float(np.mean([f[0] * cy + f[1] for f in fits if f is not None])), cy


# --------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------

def fit_x_of_y(points: np.ndarray) -> Optional[Tuple[float, float]]:
    """Least-squares line ``x = m * y + b`` through ``points`` (paper eq. 1 with x and y swapped).

    Fitting x as a function of y keeps near-vertical lane lines (the normal case in a forward or
    bird's-eye view) well conditioned, where ``y = m x + b`` has an infinite slope.

    Args:
        points: ``(M, 2)`` ``x, y`` (px).

    Returns:
        ``(m, b)`` (px/px, px), or ``None`` with fewer than two points or when all share one row
        (the line is then horizontal and not a function of y).
    """
    n = len(points)
    if n < 2:
        return None
    x = points[:, 0].astype(np.float64)
    y = points[:, 1].astype(np.float64)
    # Centred sums: the same estimator as eq. 1, numerically safer for large coordinates.
    ym = y.mean()
    xm = x.mean()
    syy = float(np.sum((y - ym) ** 2))
    if syy <= 1e-9 * n:
        return None
    m = float(np.sum((y - ym) * (x - xm)) / syy)
    b = float(xm - m * ym)
    return m, b


def lane_offset_px(y: float, height: int, width: int, top_frac: float, bottom_frac: float) -> float:
    """Horizontal distance (px) from a lane line to the lane centre at row ``y``.

    On flat ground seen by a pinhole camera, a fixed lateral distance spans a number of pixels that is
    linear in the image row; the static offset of paper section VI-1 is therefore given at the top
    and bottom rows of the detector input (as fractions of its width) and interpolated linearly.
    ``top_frac == bottom_frac`` is the paper's constant offset.
    """
    frac = top_frac + (bottom_frac - top_frac) * (float(y) / max(height - 1, 1))
    return frac * width


def perspective_matrices(src: np.ndarray, dst: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Homography ``src -> dst`` and its inverse (``(3, 3) float64`` each) from four point pairs.

    Raises:
        ValueError: the points are degenerate (collinear).
    """
    src = np.asarray(src, np.float32).reshape(4, 2)
    dst = np.asarray(dst, np.float32).reshape(4, 2)
    m = cv2.getPerspectiveTransform(src, dst)
    if not np.all(np.isfinite(m)) or abs(np.linalg.det(m)) < 1e-12:
        raise ValueError("degenerate perspective quad %s" % src.tolist())
    return m, np.linalg.inv(m)


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a ``(3, 3)`` homography to ``(M, 2)`` points; returns ``(M, 2) float64``."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return pts
    hom = pts @ matrix[:, :2].T + matrix[:, 2]
    w = hom[:, 2:3]
    w = np.where(np.abs(w) < 1e-12, 1e-12, w)
    return hom[:, :2] / w


# --------------------------------------------------------------------------
# Debug drawing (returns images; never shows them)
# --------------------------------------------------------------------------

def debug_canvas(image: np.ndarray) -> np.ndarray:
    """A new ``(H, W, 3) uint8`` BGR canvas: the input mask, dimmed so overlays stand out."""
    gray = (np.asarray(image) // 2).astype(np.uint8)
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


def _pt(x: float, y: float) -> Tuple[int, int]:
    return int(round(float(np.clip(x, -1e5, 1e5)))), int(round(float(np.clip(y, -1e5, 1e5))))


def draw_segments(canvas: np.ndarray, segs: np.ndarray, colour=YELLOW, thickness: int = 2) -> np.ndarray:
    """Draw ``(N, 4)`` segments on ``canvas`` (in place) and return it."""
    for x1, y1, x2, y2 in np.asarray(segs, np.float64).reshape(-1, 4):
        cv2.line(canvas, _pt(x1, y1), _pt(x2, y2), colour, thickness)
    return canvas


def draw_points(canvas: np.ndarray, points: np.ndarray, colour=RED, radius: int = 2) -> np.ndarray:
    """Draw ``(M, 2)`` points as filled dots; returns ``canvas``."""
    for x, y in np.asarray(points, np.float64).reshape(-1, 2):
        cv2.circle(canvas, _pt(x, y), radius, colour, -1)
    return canvas


def draw_clusters(canvas: np.ndarray, points: np.ndarray, labels: np.ndarray,
                  chosen: Sequence[np.ndarray] = (), radius: int = 2) -> np.ndarray:
    """Points in cluster colours: noise grey, other clusters in the palette, the chosen ones green/red on top."""
    labels = np.asarray(labels)
    for i, label in enumerate(np.unique(labels)):
        colour = GREY if label < 0 else CLUSTER_COLOURS[2 + i % (len(CLUSTER_COLOURS) - 2)]
        draw_points(canvas, points[labels == label], colour, radius)
    for i, pts in enumerate(chosen):
        draw_points(canvas, pts, CLUSTER_COLOURS[i % 2], radius + 1)
    return canvas


def draw_line_x_of_y(canvas: np.ndarray, m: float, b: float, colour=GREEN, thickness: int = 2,
                     y0: Optional[float] = None, y1: Optional[float] = None) -> np.ndarray:
    """Draw the fitted line ``x = m y + b`` between rows ``y0`` and ``y1`` (default: the whole height)."""
    h = canvas.shape[0]
    ya = 0.0 if y0 is None else y0
    yb = float(h - 1) if y1 is None else y1
    cv2.line(canvas, _pt(m * ya + b, ya), _pt(m * yb + b, yb), colour, thickness)
    return canvas


def draw_row(canvas: np.ndarray, y: float, colour=BLUE, thickness: int = 1) -> np.ndarray:
    """A horizontal line at row ``y`` (search row, look-ahead row)."""
    cv2.line(canvas, _pt(0, y), _pt(canvas.shape[1] - 1, y), colour, thickness)
    return canvas


def draw_target(canvas: np.ndarray, estimate: LaneEstimate, label: str = "") -> np.ndarray:
    """Lane centre (white dot, arrow from the bottom centre), image centre (grey) and a status caption."""
    h, w = canvas.shape[:2]
    cv2.line(canvas, _pt(estimate.midx, 0), _pt(estimate.midx, h - 1), GREY, 1)
    if estimate.has_center:
        colour = WHITE if estimate.status != LaneStatus.HELD else ORANGE
        cv2.arrowedLine(canvas, _pt(estimate.midx, h - 1), _pt(estimate.cx, estimate.cy), colour, 2,
                        tipLength=0.05)
        cv2.circle(canvas, _pt(estimate.cx, estimate.cy), 6, colour, -1)
    text = "%s %s" % (label, estimate.status.name) if label else estimate.status.name
    if estimate.has_center:
        text += " off=%+.2f" % estimate.offset
    cv2.putText(canvas, text, (5, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, CYAN, 1, cv2.LINE_AA)
    return canvas


def side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Two BGR images next to each other, ``right`` scaled to ``left``'s height."""
    h = left.shape[0]
    scale = h / float(max(right.shape[0], 1))
    rw = max(1, int(round(right.shape[1] * scale)))
    right = cv2.resize(right, (rw, h), interpolation=cv2.INTER_NEAREST)
    sep = np.full((h, 4, 3), 64, np.uint8)
    return np.hstack([left, sep, right])
