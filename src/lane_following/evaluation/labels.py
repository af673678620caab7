"""Lane labels in the two standard image formats, and the ego-lane metrics ``lanefollow evaluate-images`` reports.

Formats read:

* **TuSimple** (``label_data_*.json``): one JSON object per line, ``{"raw_file": "clips/.../20.jpg",
  "lanes": [[x, ...], ...], "h_samples": [y, ...]}``; ``lanes[i][j]`` is lane ``i``'s x (px) at row
  ``h_samples[j]``, negative (TuSimple writes -2) where the lane is absent.  Images are found relative to the
  label file's folder.
* **CULane**: ``<image>.lines.txt`` beside each image (``00000.jpg`` -> ``00000.lines.txt``), one lane per line
  as ``x1 y1 x2 y2 ...`` (px).  The images are named by a list file (one image path per line, first token;
  CULane's own lists start with ``/`` and are relative to the dataset root, the list folder's parent) or found
  by walking a folder.

Everything is in full-image pixels (origin top-left, y down, pixel centres at integers).  A lane is an
``(N, 2) float64`` array of ``(x, y)`` points sorted by y.  Between label points a lane is linearly
interpolated; outside its first and last labelled rows it is absent (nothing is extrapolated, except to choose
the ego lane at the bottom row, see :func:`ego_lane`).

Metrics (TuSimple's benchmark is the model for the line accuracy):

* lane-centre error: ``|cx - (left + right) / 2| / W`` at the detector's look-ahead row, with ``left`` and
  ``right`` the ego lane's two labelled lines at that row (:func:`centre_error_frac`);
* line accuracy: the share of the ego lines' label points (inside the detector's rows) that a reported line
  passes within ``20 px * W / 1280 / cos(angle)`` of, ``angle`` the label line's angle to the vertical
  (TuSimple's ``LaneEval.pixel_thresh`` and angle correction, scaled with the image width); each label line
  takes its best reported line, and a frame's accuracy is the mean over its ego lines
  (:func:`ego_line_accuracy`).

ROS-free; never logs or prints.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "CULANE",
    "FORMATS",
    "IMAGE_EXTENSIONS",
    "TUSIMPLE",
    "EgoLane",
    "LabelError",
    "LabeledImage",
    "centre_error_frac",
    "culane_lines_text",
    "ego_lane",
    "ego_line_accuracy",
    "guess_format",
    "lane_x_at",
    "line_accuracy",
    "read_culane",
    "read_labels",
    "read_tusimple",
    "to_image_coords",
    "tusimple_record",
    "tusimple_threshold_px",
]

TUSIMPLE = "tusimple"
CULANE = "culane"
FORMATS = (TUSIMPLE, CULANE)
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp")
CULANE_SUFFIX = ".lines.txt"
TUSIMPLE_ABSENT = -2  # the x TuSimple writes where a lane has no point
TUSIMPLE_PIXEL_THRESH = 20.0  # px at TUSIMPLE_WIDTH (LaneEval.pixel_thresh)
TUSIMPLE_WIDTH = 1280  # px, the width of TuSimple's images
EGO_FIT_POINTS = 5  # lowest label points of a lane fitted to extrapolate it to the bottom row


class LabelError(ValueError):
    """A label file that cannot be read; the message names the file and line (``path:line: reason``)."""


@dataclass(frozen=True, eq=False)  # holds arrays
class LabeledImage:
    """One labelled image.

    Attributes:
        image_path: the image file.
        lanes: every labelled lane, each ``(N, 2) float64`` ``(x, y)`` px of the full image, sorted by y, N >= 1.
        where: the label's location for messages (``file:line``).
    """

    image_path: str
    lanes: Tuple[np.ndarray, ...]
    where: str


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------

def guess_format(path: str) -> str:
    """``tusimple`` for ``.json``/``.jsonl`` files, ``culane`` for a folder or any other file (a list)."""
    if os.path.isdir(path):
        return CULANE
    return TUSIMPLE if path.lower().endswith((".json", ".jsonl")) else CULANE


def read_labels(path: str, fmt: Optional[str] = None) -> List[LabeledImage]:
    """Every labelled image of a TuSimple label file or a CULane list file / folder.

    Raises:
        LabelError: a missing or malformed file (named with its line), an image that does not exist,
            or a set without any labelled image.
    """
    fmt = fmt or guess_format(path)
    if fmt not in FORMATS:
        raise LabelError("unknown label format %r (known: %s)" % (fmt, ", ".join(FORMATS)))
    if not os.path.exists(path):
        raise LabelError("%s: no such file or folder" % path)
    return read_tusimple(path) if fmt == TUSIMPLE else read_culane(path)


def _number(value: Any, where: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LabelError("%s: %s must be a finite number, got %r" % (where, what, value))
    return float(value)


def read_tusimple(path: str) -> List[LabeledImage]:
    """Parse a TuSimple label file (JSON lines); see the module docstring."""
    if os.path.isdir(path):
        raise LabelError("%s is a folder; a TuSimple label file (JSON lines) was expected" % path)
    base = os.path.dirname(os.path.abspath(path))
    out = []  # type: List[LabeledImage]
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            where = "%s:%d" % (path, n)
            try:
                rec = json.loads(line)
            except ValueError as exc:
                raise LabelError("%s: not valid JSON (%s)" % (where, exc)) from None
            if not isinstance(rec, dict):
                raise LabelError("%s: expected a JSON object, got %s" % (where, type(rec).__name__))
            missing = [k for k in ("raw_file", "lanes", "h_samples") if k not in rec]
            if missing:
                raise LabelError("%s: missing key(s) %s" % (where, ", ".join(missing)))
            raw, lanes, rows = rec["raw_file"], rec["lanes"], rec["h_samples"]
            if not isinstance(raw, str) or not raw.strip():
                raise LabelError("%s: raw_file must be a non-empty string, got %r" % (where, raw))
            if not isinstance(rows, list) or not rows:
                raise LabelError("%s: h_samples must be a non-empty list of rows" % where)
            ys = np.array([_number(y, where, "h_samples[%d]" % j) for j, y in enumerate(rows)])
            if not isinstance(lanes, list):
                raise LabelError("%s: lanes must be a list of x lists" % where)
            parsed = []
            for i, xs in enumerate(lanes):
                if not isinstance(xs, list) or len(xs) != len(ys):
                    raise LabelError("%s: lanes[%d] must be a list of %d x values (one per h_sample), got %s"
                                     % (where, i, len(ys), "%d" % len(xs) if isinstance(xs, list)
                                        else type(xs).__name__))
                x = np.array([_number(v, where, "lanes[%d][%d]" % (i, j)) for j, v in enumerate(xs)])
                keep = x >= 0  # TuSimple: -2 (any negative) = no point at this row
                if keep.any():
                    parsed.append(_lane(x[keep], ys[keep]))
            image = raw if os.path.isabs(raw) else os.path.join(base, raw)
            if not os.path.isfile(image):
                raise LabelError("%s: image %s not found (raw_file is relative to the label file's folder)"
                                 % (where, image))
            out.append(LabeledImage(image, tuple(parsed), where))
    if not out:
        raise LabelError("%s holds no labels" % path)
    return out


def _lane(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    pts = np.stack([np.asarray(x, np.float64), np.asarray(y, np.float64)], axis=1)
    return pts[np.argsort(pts[:, 1], kind="stable")]


def read_culane_lines(path: str) -> Tuple[np.ndarray, ...]:
    """The lanes of one CULane ``.lines.txt`` file (blank lines skipped)."""
    lanes = []
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, start=1):
            tokens = line.split()
            if not tokens:
                continue
            where = "%s:%d" % (path, n)
            if len(tokens) % 2:
                raise LabelError("%s: expected x y pairs, got %d numbers" % (where, len(tokens)))
            values = []
            for t in tokens:
                try:
                    v = float(t)
                except ValueError:
                    raise LabelError("%s: %r is not a number" % (where, t)) from None
                if not math.isfinite(v):
                    raise LabelError("%s: %r is not finite" % (where, t))
                values.append(v)
            arr = np.asarray(values, np.float64).reshape(-1, 2)
            lanes.append(_lane(arr[:, 0], arr[:, 1]))
    return tuple(lanes)


def _culane_annotation(image: str) -> str:
    return os.path.splitext(image)[0] + CULANE_SUFFIX


def read_culane(path: str) -> List[LabeledImage]:
    """CULane annotations named by a list file, or every annotated image under a folder."""
    pairs = []  # type: List[Tuple[str, str]]  # (image, where)
    if os.path.isdir(path):
        for root, dirs, files in os.walk(path):
            dirs.sort()
            for name in sorted(files):
                if name.lower().endswith(IMAGE_EXTENSIONS):
                    image = os.path.join(root, name)
                    if os.path.isfile(_culane_annotation(image)):
                        pairs.append((image, _culane_annotation(image)))
        if not pairs:
            raise LabelError("%s: no image with a %s annotation beside it" % (path, CULANE_SUFFIX))
    else:
        list_dir = os.path.dirname(os.path.abspath(path))
        with open(path, encoding="utf-8") as fh:
            for n, line in enumerate(fh, start=1):
                tokens = line.split()
                if not tokens:
                    continue
                where = "%s:%d" % (path, n)
                name = tokens[0]
                if not name.lower().endswith(IMAGE_EXTENSIONS):
                    raise LabelError("%s: %r is not an image path (%s)" % (where, name, ", ".join(IMAGE_EXTENSIONS)))
                tried = [name] if os.path.isabs(name) else []
                tried += [os.path.join(list_dir, name.lstrip("/")),
                          os.path.join(os.path.dirname(list_dir), name.lstrip("/"))]
                image = next((p for p in tried if os.path.isfile(p)), None)
                if image is None:
                    raise LabelError("%s: image %s not found (looked at %s)" % (where, name, ", ".join(tried)))
                if not os.path.isfile(_culane_annotation(image)):
                    raise LabelError("%s: no annotation %s beside the image" % (where, _culane_annotation(image)))
                pairs.append((image, where))
        if not pairs:
            raise LabelError("%s names no images" % path)
    return [LabeledImage(image, read_culane_lines(_culane_annotation(image)), where) for image, where in pairs]


# --------------------------------------------------------------------------
# Writing (for labelled synthetic sets)
# --------------------------------------------------------------------------

def tusimple_record(raw_file: str, lanes_x: Sequence[Sequence[float]], h_samples: Sequence[int]) -> Dict[str, Any]:
    """One TuSimple label line: each lane's x at ``h_samples`` (NaN or off-image -> -2, rounded to 0.01 px)."""
    lanes = []
    for xs in lanes_x:
        lanes.append([round(float(x), 2) if math.isfinite(x) and x >= 0 else TUSIMPLE_ABSENT for x in xs])
    return {"raw_file": raw_file, "lanes": lanes, "h_samples": [int(y) for y in h_samples]}


def culane_lines_text(lanes: Sequence[np.ndarray]) -> str:
    """A CULane ``.lines.txt`` body: one lane (``(N, 2)`` x, y px) per line, bottom point first as CULane does."""
    rows = []
    for lane in lanes:
        pts = np.asarray(lane, np.float64)[::-1]
        rows.append(" ".join("%.2f %d" % (x, int(round(y))) for x, y in pts) + " ")
    return "\n".join(rows) + ("\n" if rows else "")


# --------------------------------------------------------------------------
# The ego lane
# --------------------------------------------------------------------------

def lane_x_at(lane: np.ndarray, y: Any) -> np.ndarray:
    """Lane x (px) at rows ``y`` by linear interpolation; NaN outside the lane's labelled rows."""
    y = np.asarray(y, np.float64)
    pts = np.asarray(lane, np.float64)
    if len(pts) == 0:
        return np.full(y.shape, np.nan)
    x = np.interp(y, pts[:, 1], pts[:, 0])
    return np.where((y >= pts[0, 1]) & (y <= pts[-1, 1]), x, np.nan)


def _bottom_x(lane: np.ndarray, height: int) -> float:
    """The lane's x extended to the bottom row by a line through its lowest label points."""
    pts = np.asarray(lane, np.float64)[-EGO_FIT_POINTS:]
    if len(pts) < 2 or np.ptp(pts[:, 1]) == 0:
        return float(pts[-1, 0])
    k, b = np.polyfit(pts[:, 1], pts[:, 0], 1)
    return float(k * (height - 1) + b)


def _x_extended(lane: np.ndarray, y: float, height: int) -> float:
    """Lane x at row ``y``; below its lowest label point (down to the bottom row) the line of :func:`_bottom_x`."""
    pts = np.asarray(lane, np.float64)
    if y > pts[-1, 1] and y <= height - 1:
        tail = pts[-EGO_FIT_POINTS:]
        if len(tail) < 2 or np.ptp(tail[:, 1]) == 0:
            return float("nan")
        k, b = np.polyfit(tail[:, 1], tail[:, 0], 1)
        return float(k * y + b)
    return float(lane_x_at(pts, y))


@dataclass(frozen=True, eq=False)
class EgoLane:
    """The two lines bounding the lane the camera is in (either None when not labelled).

    Attributes:
        left, right: label lines, ``(N, 2)`` x, y px.
        height: image height (px): below a line's lowest label point, down to the bottom row, its centre
            uses the line through its lowest points (labels stop where a line leaves the image at the side,
            which near the bottom row is where a lane's lines usually are).
    """

    left: Optional[np.ndarray]
    right: Optional[np.ndarray]
    height: int = 0

    @property
    def lines(self) -> Tuple[np.ndarray, ...]:
        return tuple(line for line in (self.left, self.right) if line is not None)

    def centre_x(self, y: float) -> float:
        """Lane-centre x (px) at row ``y``: the mean of both lines; NaN unless both are labelled there."""
        if self.left is None or self.right is None:
            return float("nan")
        return 0.5 * (_x_extended(self.left, y, self.height) + _x_extended(self.right, y, self.height))


def ego_lane(lanes: Sequence[np.ndarray], width: int, height: int) -> EgoLane:
    """The labelled lines nearest the image centre on each side at the bottom row.

    Each lane is extended to the bottom row (``height - 1``) by a line through its lowest
    :data:`EGO_FIT_POINTS` points (lanes rarely reach the last row; the ones that converge to the vanishing
    point from neighbouring lanes are far out there); the left line is the nearest with ``x < (W - 1) / 2``,
    the right the nearest with ``x >= (W - 1) / 2``.
    """
    mid = (width - 1) / 2.0
    left = right = None  # type: Optional[np.ndarray]
    lx, rx = -math.inf, math.inf
    for lane in lanes:
        if len(lane) == 0:
            continue
        x = _bottom_x(lane, height)
        if x < mid and x > lx:
            left, lx = lane, x
        elif x >= mid and x < rx:
            right, rx = lane, x
    return EgoLane(left, right, int(height))


# --------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------

def to_image_coords(points: Any, roi: Sequence[int], warp_matrix: Optional[np.ndarray] = None) -> np.ndarray:
    """Detector-input pixels -> full-image pixels.

    Args:
        points: ``(N, 2)`` x, y in the detector's input (the Preprocessor's ROI; bird's-eye when it warps).
        roi: ``(x0, y0, x1, y1)`` of the ROI in the image (``PreprocessResult.roi``).
        warp_matrix: ``PreprocessResult.warp_matrix`` (ROI px -> bird's-eye px), None without a warp.

    Returns:
        ``(N, 2) float64``.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    if warp_matrix is not None and len(pts):
        h = np.hstack([pts, np.ones((len(pts), 1))]) @ np.linalg.inv(np.asarray(warp_matrix, np.float64)).T
        pts = h[:, :2] / h[:, 2:3]
    return pts + np.array([roi[0], roi[1]], np.float64)


def centre_error_frac(cx: float, cy: float, ego: EgoLane, width: int) -> float:
    """``|cx - labelled centre at row cy| / width`` (full-image px); NaN without a centre or a labelled centre."""
    if not (math.isfinite(cx) and math.isfinite(cy)):
        return float("nan")
    truth = ego.centre_x(cy)
    return abs(cx - truth) / float(width) if math.isfinite(truth) else float("nan")


def tusimple_threshold_px(width: int) -> float:
    """TuSimple's 20 px match threshold scaled from its 1280 px width to ``width``."""
    return TUSIMPLE_PIXEL_THRESH * float(width) / TUSIMPLE_WIDTH


def _segment_x_at(seg: Sequence[float], y: np.ndarray) -> np.ndarray:
    """x of a segment at rows ``y`` within its vertical extent, NaN elsewhere (and for a horizontal one)."""
    x1, y1, x2, y2 = (float(v) for v in seg)
    if y1 == y2:
        return np.full(y.shape, np.nan)
    t = (y - y1) / (y2 - y1)
    return np.where((t >= 0.0) & (t <= 1.0), x1 + t * (x2 - x1), np.nan)


def line_accuracy(segments: Sequence[Sequence[float]], label: np.ndarray, width: int,
                  rows: Tuple[float, float] = (-math.inf, math.inf)) -> Tuple[int, int]:
    """(hits, points) of one label line against the best of the reported line segments.

    Args:
        segments: reported lines ``(x1, y1, x2, y2)`` in full-image px; each is one line and covers only its
            own rows (a label point on a row no segment covers is a miss, as TuSimple counts a missing point).
        label: ``(N, 2)`` label points.
        width: image width (px), for the threshold.
        rows: ``[lo, hi)`` rows the detector saw; label points outside are not counted.

    Returns:
        The best segment's number of label points within the threshold, and the number of label points counted.
    """
    pts = np.asarray(label, np.float64)
    pts = pts[(pts[:, 1] >= rows[0]) & (pts[:, 1] < rows[1])]
    if len(pts) == 0:
        return 0, 0
    all_pts = np.asarray(label, np.float64)
    angle = 0.0
    if len(all_pts) > 1 and np.ptp(all_pts[:, 1]) > 0:
        angle = math.atan(np.polyfit(all_pts[:, 1], all_pts[:, 0], 1)[0])  # LaneEval.get_angle
    thresh = tusimple_threshold_px(width) / math.cos(angle)
    best = 0
    for seg in segments:
        x = _segment_x_at(seg, pts[:, 1])
        with np.errstate(invalid="ignore"):
            best = max(best, int(np.count_nonzero(np.abs(x - pts[:, 0]) < thresh)))
    return best, len(pts)


def ego_line_accuracy(segments: Sequence[Sequence[float]], ego: EgoLane, width: int,
                      rows: Tuple[float, float] = (-math.inf, math.inf)) -> float:
    """Mean over the ego lines with label points in ``rows`` of :func:`line_accuracy`'s share; NaN if none."""
    shares = []
    for line in ego.lines:
        hits, points = line_accuracy(segments, line, width, rows)
        if points:
            shares.append(hits / float(points))
    return float(np.mean(shares)) if shares else float("nan")
