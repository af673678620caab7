"""Linear Lane Search with K-Means lane detector (paper section VI-3).

Only one horizontal band of the preprocessed mask is searched. The x coordinates of its white pixels
are split into two clusters by scikit-learn's ``KMeans(n_clusters=2)`` (its algorithm and arithmetic run by
:mod:`lane_following.detectors.kmeans1d` without its fixed cost per call: the same centroids, bit for bit); the
mean of the two centroids is the lane centre. Extraneous white is filtered first: runs of white columns that
are too narrow (speckle) or too wide (blobs, stop bars, glare) are dropped, and a row that is mostly white is
ignored. When the centroids are closer than a minimum lane gap only one line is seen: it replaces the
line on its side (relative to the previous centre) and the other line is kept from the previous frame,
as in the REU node. With no white pixels at all, the previous centroids are reused (status HELD).

Beyond the paper (``alt_bands`` > 0; the ``reu`` preset sets 0): when the search band shows no two lines
(a lane wider than the view at that row, a dash gap, a glare blob over the row), the nearest of a few other
bands above and below that does gives the lane at its own row; lane widths and the minimum gap there scale
with the row's distance to the horizon (``horizon_row_frac``, flat ground), and the lane width learnt there
is carried to the search row. With no paint in the search band at all, the nearest band with one line does.

State (cleared by :meth:`KMeansDetector.reset`): the previous left and right centroids (px), which of
them (if any) was assumed from the lane width rather than seen, the last measured lane width (px), and
the count of consecutive HELD frames; and whether the last frame needed the alternate bands (which only decides
whether they are filtered together with the search band, not what comes out).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import cv2
import numpy as np
from sklearn.cluster import KMeans

from lane_following.detectors import common, kmeans1d
from lane_following.detectors.base import LaneDetector, LaneEstimate, LaneStatus, register
from lane_following.params import ConfigBase, cfg_field

RANDOM_STATE = 0  # fixed seed: the same frame always gives the same centroids
_NO_X = np.zeros(0, np.float64)  # no points (read-only)
_NO_X.setflags(write=False)


@dataclass(frozen=True)
class KMeansConfig(ConfigBase):
    """Mirrors ``cfg/KMeans.cfg`` (units there)."""

    CFG = "KMeans"

    search_row_frac: float = cfg_field(0.5, 0.0, 1.0)
    band_half_frac: float = cfg_field(0.008, 0.0, 0.5)
    column_min_frac: float = cfg_field(0.5, 0.0, 1.0)
    min_run_px: int = cfg_field(8, 1, 100)
    max_run_frac: float = cfg_field(0.1, 0.0, 1.0)
    max_white_frac: float = cfg_field(0.5, 0.0, 1.0)
    max_points: int = cfg_field(256, 2, 5000)
    min_lane_gap_frac: float = cfg_field(0.15, 0.0, 1.0)
    lane_width_frac: float = cfg_field(0.81, 0.0, 2.0)
    warm_start: bool = cfg_field(True)
    max_held_frames: int = cfg_field(30, 0, 10000)
    row_fit: bool = cfg_field(False)
    alt_bands: int = cfg_field(3, 0, 20)
    alt_band_step_frac: float = cfg_field(0.12, 0.01, 1.0)
    alt_on_one_line: bool = cfg_field(True)
    horizon_row_frac: float = cfg_field(-1.12, -20.0, 0.99)
    min_abs_slope: float = cfg_field(0.5, 0.0, 100.0)
    slope_window_frac: float = cfg_field(0.06, 0.0, 0.5)
    width_min_ratio: float = cfg_field(0.6, 0.0, 10.0)
    width_max_ratio: float = cfg_field(1.7, 0.0, 10.0)


def keep_runs(band: np.ndarray, min_len: int, max_len: float, row_counts: Optional[np.ndarray] = None
              ) -> np.ndarray:
    """Per row of a ``(R, W) bool`` band, keep only the runs of True ``min_len <= length <= max_len`` px long.

    A pixel lies in a run at least ``L`` long exactly when some ``L`` consecutive pixels of its row around it are
    all True: the row's opening by a ``1 x L`` line (an erosion anchored at the line's first pixel, then a
    dilation anchored at its last, zeros beyond the image).

    Args:
        row_counts: ``(R,)`` True pixels of each row, if the caller has them.

    Returns:
        a new ``(R, W) bool`` array.
    """
    u8 = band.astype(np.uint8)
    kept = _runs_at_least(u8, max(1, int(min_len)))
    longest = int(math.floor(max_len)) + 1  # integer lengths: length > max_len <=> length >= floor(max_len) + 1
    # A run that long needs that many white pixels in its row.
    if row_counts is None:
        row_counts = np.count_nonzero(band, axis=1)
    if longest <= band.shape[1] and len(band) and int(row_counts.max()) >= longest:
        kept &= ~_runs_at_least(u8, longest)
    return kept.view(bool)


_LINES: Dict[int, np.ndarray] = {}


def _runs_at_least(u8: np.ndarray, length: int) -> np.ndarray:
    """``(R, W) uint8``, 1 on the pixels of ``u8`` (0/1) in a run at least ``length`` px long along its row."""
    if length <= 1:
        return u8.copy()
    if length not in _LINES:
        _LINES[length] = np.ones((1, length), np.uint8)
    line = _LINES[length]
    starts = cv2.erode(u8, line, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.dilate(starts, line, anchor=(length - 1, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)


class BandPoints(NamedTuple):
    """One band's white pixels after the filters (:meth:`KMeansDetector._points`)."""

    xs: np.ndarray  # (N,) float64 x (px) of the kept pixels, ascending, one per pixel (a column white in several
    # band rows weighs more)
    ys: np.ndarray  # (N,) float64 their rows (px, in the image) with row_fit; else empty
    white: np.ndarray  # (R, W) bool: the band's white after the slope filter, before the others (debug image)
    saturated: bool  # every band row more than max_white_frac white


@register
class KMeansDetector(LaneDetector):
    """K-Means on one search row (paper section VI-3, REU ``kmeans`` node).

    Input: the preprocessor's ``(H, W) uint8`` white mask (non-zero = white).
    Output: ``TWO_LINES`` (two centroids at least the lane gap apart), ``ONE_LINE`` (one cluster;
    the other line from state or the assumed lane width), ``HELD`` (no white pixels; the previous
    centroids), ``NO_LINES`` (no pixels and no state, or held too long). ``cy`` is the search row.
    """

    name = "kmeans"
    Config = KMeansConfig

    def __init__(self, config: Optional[KMeansConfig] = None) -> None:
        super().__init__(config)
        # Pay scikit-learn's one-time costs (lazy imports, thread-pool discovery: ~40 ms) here, not on
        # the first camera frame.
        with common.sklearn_single_thread():
            KMeans(n_clusters=2, n_init=1, random_state=RANDOM_STATE).fit(np.array([[0.0], [1.0], [5.0]]))

    def reset(self) -> None:
        self._left = None  # type: Optional[float]
        self._right = None  # type: Optional[float]
        self._lane_width = None  # type: Optional[float]
        self._assumed = None  # type: Optional[str]  # side whose centroid was assumed, not observed
        self._held = 0
        self._alt_needed = False  # the last frame needed the alternate bands (a cost hint: see _detect)

    # -- steps ---------------------------------------------------------------

    def _search_rows(self, h: int) -> Tuple[int, int, int]:
        cfg = self.config
        row = int(round(cfg.search_row_frac * (h - 1)))
        half = int(round(cfg.band_half_frac * h))
        return row, max(0, row - half), min(h, row + half + 1)

    def _points(self, image: np.ndarray, bands: Sequence[Tuple[int, int]]) -> List[BandPoints]:
        """White pixels of each band (rows ``r0:r1``) after filtering.

        The bands' rows are filtered together, one below the other: the slope, saturation and run filters each
        run once for all of them (their cost is mostly fixed per call), and each row is filtered as on its own.
        """
        cfg = self.config
        w = image.shape[1]
        rows = np.concatenate([np.arange(r0, r1) for r0, r1 in bands])
        white = image[rows] > 0  # (sum of the bands' heights, W)
        if cfg.min_abs_slope > 0.0:
            white &= self._steep_only(image, bands)
        white_per_row = np.count_nonzero(white, axis=1)
        # A row mostly white is glare or a puddle, not paint: dropped.
        rows_ok = white_per_row <= cfg.max_white_frac * w
        # Runs of white along a row narrower than paint are speckle or cracks; wider ones are blobs,
        # stop bars or crosswalks (the paper's "extraneous white features").
        kept = keep_runs(white, cfg.min_run_px, cfg.max_run_frac * w, white_per_row)
        out = []  # type: List[BandPoints]
        start = 0
        for r0, r1 in bands:
            here = slice(start, start + r1 - r0)
            start += r1 - r0
            ok = rows_ok[here]
            if not ok.any():
                out.append(BandPoints(_NO_X, _NO_X, white[here], bool(white_per_row[here].any())))
                continue
            band = kept[here][ok]
            counts = np.count_nonzero(band, axis=0)
            # Column histogram limit: paint continues across the band rows, isolated specks do not.
            need = max(1, int(math.ceil(cfg.column_min_frac * band.shape[0] - 1e-9)))
            cols = np.flatnonzero(counts >= need)
            if cfg.row_fit:
                # Every kept pixel of the kept columns with its row, column-major so the subsampling below
                # thins each column evenly like the histogram path.
                ci, ri = np.nonzero(band[:, cols].T)
                xs = cols[ci].astype(np.float64)
                ys = (np.flatnonzero(ok)[ri] + r0).astype(np.float64)
            else:
                xs = np.repeat(cols, counts[cols]).astype(np.float64)
                ys = _NO_X
            if len(xs) > cfg.max_points:
                pick = np.linspace(0, len(xs) - 1, cfg.max_points).round().astype(np.int64)
                xs = xs[pick]
                ys = ys[pick] if len(ys) else ys
            out.append(BandPoints(xs, ys, white[here], False))
        return out

    def _steep_only(self, image: np.ndarray, bands: Sequence[Tuple[int, int]]) -> np.ndarray:
        """``(sum of the bands' heights, W) bool`` for the bands' rows, one band below the other: the white pixels
        of blobs that do not lie flatter than a lane line.

        Each 8-connected white blob of a window ``slope_window_frac`` of the height taller than the band on
        each side is kept when its pixels' least-squares line ``x(y)`` has ``|dy/dx| >= min_abs_slope``:
        lane lines run toward the horizon, while a sunlit strip between tree shadows, a shadow's edge, a stop
        bar or a crosswalk stripe lies across the road (DBSCAN's Hough segments pass the same slope limit).
        The windows are labelled in one image, one below the other with a row of zeros between them (no blob
        spans two), each pixel's row counted from its own window's top: every blob as if its window was alone.
        """
        cfg = self.config
        h, w = image.shape
        m = int(round(cfg.slope_window_frac * h))
        windows = [(max(0, r0 - m), min(h, r1 + m)) for r0, r1 in bands]
        stack = np.zeros((sum(w1 - w0 + 1 for w0, w1 in windows), w), np.uint8)
        # The windows' first rows and the bands' rows, in the stack.
        tops, band_rows = [], []  # type: List[int], List[int]
        top = 0
        for (r0, r1), (w0, w1) in zip(bands, windows):
            np.greater(image[w0:w1], 0, out=stack[top: top + w1 - w0].view(bool))
            tops.append(top)
            band_rows.extend(range(top + r0 - w0, top + r1 - w0))
            top += w1 - w0 + 1
        # each stack row's row within its own window
        window_row = np.arange(len(stack)) - np.repeat(tops, [w1 - w0 + 1 for w0, w1 in windows])
        n, labels = cv2.connectedComponents(stack, connectivity=8)
        if n <= 1:
            return np.zeros((sum(r1 - r0 for r0, r1 in bands), w), bool)
        # Each blob's sums over its pixels, added up run by run (a run of white along a row lies in one blob): a
        # tenth of the additions. They are all sums of integers, exact in float64 in any order, so the moments
        # below are those of the pixel by pixel sums to the bit. cv2.findNonZero: (M, 1, 2) int32 x, y, row-major.
        xy = cv2.findNonZero(stack).reshape(-1, 2)
        flat = xy[:, 1] * (w + 1) + xy[:, 0]  # a column of gap between rows: no run continues on the next row
        cut = np.flatnonzero(np.diff(flat) != 1)
        first, last = np.concatenate(([0], cut + 1)), np.concatenate((cut, [len(flat) - 1]))
        x0, x1, row = xy[first, 0], xy[last, 0], xy[first, 1]
        lab = labels[row, x0].astype(np.intp)
        length = (x1 - x0 + 1).astype(np.float64)
        y = window_row[row].astype(np.float64)
        sum_x = 0.5 * (x0 + x1).astype(np.float64) * length  # x0 + ... + x1, an integer
        cnt = np.bincount(lab, length, n)
        cnt[0] = 1.0
        sx, sy = np.bincount(lab, sum_x, n), np.bincount(lab, length * y, n)
        mx, my = sx / cnt, sy / cnt
        syy = np.bincount(lab, length * y * y, n) / cnt - my * my
        sxy = np.bincount(lab, sum_x * y, n) / cnt - mx * my
        # The blob's x as a least-squares line of y, x = a y + b: a = cov(x, y) / var(y) is its dx/dy (a thick
        # upright line has a ~ 0 whatever its width; a strip at |dy/dx| = 0.25 has |a| = 4). A blob of one or
        # two rows cannot be judged: kept (the run filters see it).
        steep = (syy < 0.5) | (np.abs(sxy) * cfg.min_abs_slope <= syy)
        steep[0] = False
        return steep[labels[band_rows]]

    def _centroids(self, xs: np.ndarray, ys: np.ndarray, row: int, warm: bool = True) -> np.ndarray:
        """Sorted 1 or 2 K-Means centroids (px) of the x coordinates ``xs``.

        With ``row_fit`` (``ys`` given), each centroid is its cluster's least-squares line ``x(y)`` at the
        search row instead of the cluster's mean x: in a tall band a line's pixels span many rows, and
        in perspective their mean x is the line's x at their mean row, which moves with the dashes.
        """
        if xs.min() == xs.max():
            # K-Means cannot make two clusters of one distinct value.
            return np.array([self._x_at_row(xs, ys, row)])
        init = None  # type: Optional[np.ndarray]  # k-means++
        if warm and self.config.warm_start and self._left is not None and self._right is not None \
                and self._right > self._left:
            init = np.array([self._left, self._right])
        fit = kmeans1d.two_means(xs, init, RANDOM_STATE)
        if fit is None:
            fit = self._sklearn_two_means(xs, init)
        centres, labels = fit
        if len(ys) == 0:
            return np.sort(centres)
        return np.sort(np.array([self._x_at_row(xs[labels == k], ys[labels == k], row)
                                 for k in range(2) if np.any(labels == k)]))

    @staticmethod
    def _sklearn_two_means(xs: np.ndarray, init: Optional[np.ndarray]) -> Tuple[np.ndarray, np.ndarray]:
        """scikit-learn's ``KMeans`` itself: ``(2,)`` centroids and ``(N,)`` labels, where :mod:`kmeans1d` cannot
        promise its result (a point equidistant from both centres within rounding, an empty cluster)."""
        km = KMeans(n_clusters=2, init="k-means++" if init is None else init.reshape(2, 1), n_init=1,
                    algorithm="lloyd", random_state=RANDOM_STATE)
        with common.sklearn_single_thread():
            km.fit(xs.reshape(-1, 1))
        return km.cluster_centers_.reshape(-1), km.labels_

    @staticmethod
    def _x_at_row(xs: np.ndarray, ys: np.ndarray, row: int) -> float:
        """x (px) of the points ``xs, ys`` at ``row``: their line's, or their mean x (no rows, or one row)."""
        if len(ys) == 0:
            return float(xs.mean())
        fit = common.fit_x_of_y(np.stack([xs, ys], 1))
        return float(xs.mean()) if fit is None else float(fit[0] * row + fit[1])

    # -- detection ------------------------------------------------------------

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        cfg = self.config  # type: KMeansConfig
        h, w = image.shape
        row, r0, r1 = self._search_rows(h)
        alt_rows = self._alternate_rows(h, row) if cfg.alt_bands > 0 else []
        half = int(round(cfg.band_half_frac * h))
        alt_bands = [(max(0, y - half), min(h, y + half + 1)) for y in alt_rows]
        # Filtering bands costs mostly per call: when the last frame needed the alternate bands (consecutive frames
        # are alike), they are filtered with the search band, else only when needed. The results are the same.
        together = self._alt_needed and bool(alt_bands)
        points = self._points(image, [(r0, r1)] + (alt_bands if together else []))
        xs, ys, white, saturated = points[0]
        self._alt_needed = False
        centres = np.zeros(0)
        est = None  # type: Optional[LaneEstimate]
        band = (r0, r1)
        if len(xs) and (debug or self._may_be_two_lines(xs, ys, w, 1.0)):
            centres = self._centroids(xs, ys, row)
            if self._two_lines(centres, w, 1.0):
                self._held = 0
                self._left, self._right = float(centres[0]), float(centres[1])
                self._lane_width = self._right - self._left
                self._assumed = None
                est = self._two_line_estimate(image, row, r0, r1)
        if est is None and cfg.alt_bands > 0 and (len(xs) == 0 or cfg.alt_on_one_line):
            self._alt_needed = True
            alt_points = points[1:] if together else (self._points(image, alt_bands) if alt_bands else [])
            alt = self._alternate(image, len(xs) > 0, alt_rows, alt_bands, alt_points)
            if alt is not None:
                est, band, xs, white, centres = alt
        if est is None and len(xs):
            self._held = 0
            side = self._one_line(self._x_at_row(xs, ys, row), w)
            assert self._left is not None and self._right is not None
            seen = self._right if side == "right" else self._left
            est = common.make_estimate(LaneStatus.ONE_LINE, 0.5 * (self._left + self._right), row, image,
                                       ((seen, float(r0), seen, float(r1 - 1)),))
        if est is None:
            est = self._held_estimate(image, row)
        dbg = self._draw(image, est, band[0], band[1], xs, white, centres, saturated) if debug else None
        return est, dbg

    def _two_lines(self, centres: np.ndarray, w: int, scale: float) -> bool:
        """Whether sorted centroids are two lines of a lane, at a row where the lane is ``scale`` times as wide as at
        the search row: at least the minimum lane gap apart, and ``width_min_ratio`` .. ``width_max_ratio`` times
        the expected lane width (``lane_width_frac``) apart (a shadow edge or a piece of the next lane beside a
        line is not a lane)."""
        cfg = self.config
        if len(centres) != 2:
            return False
        d = centres[1] - centres[0]
        expected = cfg.lane_width_frac * w * scale
        return bool(d >= cfg.min_lane_gap_frac * w * scale and d > 0
                    and cfg.width_min_ratio * expected <= d <= cfg.width_max_ratio * expected)

    def _may_be_two_lines(self, xs: np.ndarray, ys: np.ndarray, w: int, scale: float) -> bool:
        """False when the points ``xs`` cannot give centroids that :meth:`_two_lines` accepts, so the fit can be
        skipped: a cluster's mean lies within the points' span, so two centroids are at most the span apart, and
        a span below the smallest lane width allowed (``width_min_ratio``) cannot be two lines. With ``row_fit``
        (rows ``ys`` given) a centroid is a fitted line's x at the row, which may lie outside: always True."""
        cfg = self.config
        if len(ys):
            return True
        least = cfg.width_min_ratio * cfg.lane_width_frac * w * scale
        # A margin far above the rounding of a mean (a centroid may exceed the span by an ulp).
        return bool(xs.max() - xs.min() >= least - 1e-6 * (1.0 + least))

    def _two_line_estimate(self, image: np.ndarray, row: int, r0: int, r1: int) -> LaneEstimate:
        assert self._left is not None and self._right is not None
        lines = ((self._left, float(r0), self._left, float(r1 - 1)),
                 (self._right, float(r0), self._right, float(r1 - 1)))
        return common.make_estimate(LaneStatus.TWO_LINES, 0.5 * (self._left + self._right), row, image, lines)

    def width_scale(self, y: float, h: int) -> float:
        """Lane width in the image at row ``y`` over the lane width at the search row (flat ground, pinhole).

        A fixed width on the ground spans pixels in proportion to the row's distance below the horizon
        (``horizon_row_frac``); 1.0 at the search row; at least 0.05 (a row at or above the horizon).
        """
        yh = self.config.horizon_row_frac * (h - 1)
        row = self._search_rows(h)[0]
        if row - yh <= 1e-6:
            return 1.0
        return max(0.05, (y - yh) / (row - yh))

    def _alternate_rows(self, h: int, row: int) -> List[int]:
        """The alternate bands' rows: ``alt_band_step_frac`` of the height apart above and below the search row
        ``row``, nearest first (above before below), inside the image."""
        cfg = self.config
        step = max(1, int(round(cfg.alt_band_step_frac * (h - 1))))
        return [y for k in range(1, cfg.alt_bands + 1) for y in (row - k * step, row + k * step) if 0 <= y <= h - 1]

    def _alternate(self, image: np.ndarray, have_main: bool, rows: Sequence[int], bands: Sequence[Tuple[int, int]],
                   points: Sequence[BandPoints]
                   ) -> Optional[Tuple[LaneEstimate, Tuple[int, int], np.ndarray, np.ndarray, np.ndarray]]:
        """The lane from the nearest other band when the search band shows no two lines.

        Bands ``alt_band_step_frac`` of the height apart above and below the search row, nearest first (above
        before below). The first band whose centroids are two lines (the minimum gap scaled to its row) at a
        plausible lane width (``width_min_ratio`` .. ``width_max_ratio`` times ``lane_width_frac`` scaled to the row:
        a shadow edge or a piece of the next lane beside a line is not a lane) gives a
        ``TWO_LINES`` estimate at its row, and the lane width and lines at the search row projected from it
        (the lines' vanishing point assumed at the image's centre column) become the state, marked assumed:
        a line seen later at the search row replaces them. Without such a band, and only when the search
        band has no paint at all, the nearest band with paint gives ``ONE_LINE`` (the other line at the lane
        width scaled to that row; the state is not changed). None: no band helps.

        Returns:
            (estimate, (r0, r1) of the band used, its points' x, its ``(R, W) bool`` white (see :class:`BandPoints`),
            its centroids).
        """
        cfg = self.config
        h, w = image.shape
        one = None  # type: Optional[Tuple[int, int, int, np.ndarray, np.ndarray, np.ndarray]]
        for y, (a0, a1), (xs, ys, white, _) in zip(rows, bands, points):
            if len(xs) == 0:
                continue
            scale = self.width_scale(y, h)
            # Centroids lie within the points' span: a span below the gap cannot be two lines (no fit needed).
            wide = xs.max() - xs.min() >= cfg.min_lane_gap_frac * w * scale and self._may_be_two_lines(xs, ys, w, scale)
            centres = self._centroids(xs, ys, y, warm=False) if wide else np.zeros(0)
            if wide and self._two_lines(centres, w, scale):
                self._held = 0
                left, right = float(centres[0]), float(centres[1])
                vx = (w - 1) / 2.0
                width = (right - left) / scale
                mid = vx + (0.5 * (left + right) - vx) / scale
                self._lane_width = width
                self._left, self._right = mid - 0.5 * width, mid + 0.5 * width
                self._assumed = "both"
                lines = ((left, float(a0), left, float(a1 - 1)), (right, float(a0), right, float(a1 - 1)))
                est = common.make_estimate(LaneStatus.TWO_LINES, 0.5 * (left + right), y, image, lines)
                return est, (a0, a1), xs, white, centres
            if one is None:
                one = (y, a0, a1, xs, ys, white)
        if one is None or have_main:
            return None
        y, a0, a1, xs, ys, white = one
        self._held = 0
        x = self._x_at_row(xs, ys, y)
        scale = self.width_scale(y, h)
        width = (self._lane_width if self._lane_width is not None else cfg.lane_width_frac * w) * scale
        if self._left is not None and self._right is not None:
            vx = (w - 1) / 2.0
            ref = vx + (0.5 * (self._left + self._right) - vx) * scale
        else:
            ref = (w - 1) / 2.0
        cx = x - 0.5 * width if x > ref else x + 0.5 * width
        est = common.make_estimate(LaneStatus.ONE_LINE, cx, y, image, ((x, float(a0), x, float(a1 - 1)),))
        return est, (a0, a1), xs, white, np.array([x])

    def _one_line(self, x: float, w: int) -> str:
        """Update the side the single line ``x`` lies on; keep (or assume) the other line; return the side."""
        cfg = self.config
        if self._left is not None and self._right is not None:
            ref = 0.5 * (self._left + self._right)
        else:
            ref = (w - 1) / 2.0
        width = self._lane_width if self._lane_width is not None else cfg.lane_width_frac * w
        gap = cfg.min_lane_gap_frac * w
        if x > ref:
            self._right = x
            # Keep a left line seen earlier (the REU node's behaviour) while it still lies left of the
            # new right line; an assumed one is re-assumed from the new line, so it cannot go stale.
            if self._left is None or self._assumed in ("left", "both") or x - self._left < max(gap, 1.0):
                self._left = x - max(width, 1.0)
                self._assumed = "left"
            elif self._assumed == "right":
                self._assumed = None
            return "right"
        self._left = x
        if self._right is None or self._assumed in ("right", "both") or self._right - x < max(gap, 1.0):
            self._right = x + max(width, 1.0)
            self._assumed = "right"
        elif self._assumed == "left":
            self._assumed = None
        return "left"

    def _held_estimate(self, image: np.ndarray, row: int) -> LaneEstimate:
        if self._left is None or self._right is None or self._held >= self.config.max_held_frames:
            h, w = image.shape
            return LaneEstimate.none(w, h)
        self._held += 1
        return common.make_estimate(LaneStatus.HELD, 0.5 * (self._left + self._right), row, image)

    def _draw(self, image: np.ndarray, est: LaneEstimate, r0: int, r1: int, xs: np.ndarray, white: np.ndarray,
              centres: np.ndarray, saturated: bool) -> np.ndarray:
        canvas = common.debug_canvas(image)
        common.draw_row(canvas, r0, common.BLUE)
        common.draw_row(canvas, r1 - 1, common.BLUE)
        yrow = 0.5 * (r0 + r1 - 1)
        # Rejected white columns grey, the ones clustered red.
        all_x = np.flatnonzero(white.any(axis=0))
        common.draw_points(canvas, np.stack([all_x, np.full(len(all_x), yrow)], 1), common.GREY, 2)
        common.draw_points(canvas, np.stack([xs, np.full(len(xs), yrow)], 1), common.RED, 2)
        for i, c in enumerate(centres):
            common.draw_points(canvas, np.array([[c, yrow]]), common.CLUSTER_COLOURS[i % 2], 7)
        if self._left is not None and self._right is not None and est.has_center:
            for x in (self._left, self._right):
                common.draw_segments(canvas, np.array([[x, r0 - 12, x, r1 + 11]], np.float32), common.YELLOW, 2)
        label = self.name + (" saturated" if saturated else "")
        return common.draw_target(canvas, est, label)
