"""Linear Lane Search with K-Means lane detector (paper section VI-3).

Only one horizontal band of the preprocessed mask is searched. The x coordinates of its white pixels
are split into two clusters by scikit-learn's ``KMeans(n_clusters=2)``; the mean of the two centroids
is the lane centre. Extraneous white is filtered first: runs of white columns that are too narrow
(speckle) or too wide (blobs, stop bars, glare) are dropped, and a row that is mostly white is
ignored. When the centroids are closer than a minimum lane gap only one line is seen: it replaces the
line on its side (relative to the previous centre) and the other line is kept from the previous frame,
as in the REU node. With no white pixels at all, the previous centroids are reused (status HELD).

State (cleared by :meth:`KMeansDetector.reset`): the previous left and right centroids (px), which of
them (if any) was assumed from the lane width rather than seen, the last measured lane width (px), and
the count of consecutive HELD frames.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np
from sklearn.cluster import KMeans

from lane_following.detectors import common
from lane_following.detectors.base import LaneDetector, LaneEstimate, LaneStatus, register
from lane_following.params import ConfigBase, cfg_field

RANDOM_STATE = 0  # fixed seed: the same frame always gives the same centroids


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


def keep_runs(band: np.ndarray, min_len: int, max_len: float) -> np.ndarray:
    """Per row of a ``(R, W) bool`` band, keep only the runs of True ``min_len <= length <= max_len`` px long.

    Returns:
        a new ``(R, W) bool`` array.
    """
    r, w = band.shape
    padded = np.zeros((r, w + 2), np.int8)
    padded[:, 1:-1] = band
    d = np.diff(padded, axis=1)  # (R, W + 1): +1 at run starts, -1 one past run ends
    sr, sc = np.nonzero(d == 1)
    _, ec = np.nonzero(d == -1)  # row-major order: the k-th end closes the k-th start
    lengths = ec - sc
    keep = (lengths >= min_len) & (lengths <= max_len)
    delta = np.zeros((r, w + 1), np.int32)
    np.add.at(delta, (sr[keep], sc[keep]), 1)
    np.add.at(delta, (sr[keep], ec[keep]), -1)
    return np.cumsum(delta, axis=1)[:, :w] > 0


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

    # -- steps ---------------------------------------------------------------

    def _search_rows(self, h: int) -> Tuple[int, int, int]:
        cfg = self.config
        row = int(round(cfg.search_row_frac * (h - 1)))
        half = int(round(cfg.band_half_frac * h))
        return row, max(0, row - half), min(h, row + half + 1)

    def _points(self, image: np.ndarray, r0: int, r1: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """White pixels of the band after filtering.

        Returns:
            x (px, float64) of the kept white pixels, one entry per pixel (so a column white in several
            band rows weighs more); their rows y (px, float64, in the image) when ``row_fit`` is on (else
            empty); x of every white column of the band (for the debug image); and whether every band row
            was saturated (more than ``max_white_frac`` white).
        """
        cfg = self.config
        w = image.shape[1]
        band = image[r0:r1] > 0
        white_per_row = np.count_nonzero(band, axis=1)
        all_x = np.flatnonzero(band.any(axis=0))
        # A row mostly white is glare or a puddle, not paint: drop it.
        rows_ok = white_per_row <= cfg.max_white_frac * w
        if not np.any(rows_ok):
            empty = common.EMPTY_POINTS[:, 0].astype(np.float64)
            return empty, empty, all_x, bool(np.any(white_per_row))
        # Runs of white along a row narrower than paint are speckle or cracks; wider ones are blobs,
        # stop bars or crosswalks (the paper's "extraneous white features").
        kept = keep_runs(band[rows_ok], cfg.min_run_px, cfg.max_run_frac * w)
        counts = np.count_nonzero(kept, axis=0)
        # Column histogram limit: paint continues across the band rows, isolated specks do not.
        need = max(1, int(math.ceil(cfg.column_min_frac * kept.shape[0] - 1e-9)))
        cols = np.flatnonzero(counts >= need)
        if cfg.row_fit:
            # Every kept pixel of the kept columns with its row, column-major so the subsampling below
            # thins each column evenly like the histogram path.
            sel = kept[:, cols]
            ci, ri = np.nonzero(sel.T)
            xs = cols[ci].astype(np.float64)
            ys = (np.flatnonzero(rows_ok)[ri] + r0).astype(np.float64)
        else:
            xs = np.repeat(cols, counts[cols]).astype(np.float64)
            ys = common.EMPTY_POINTS[:, 0].astype(np.float64)
        if len(xs) > cfg.max_points:
            pick = np.linspace(0, len(xs) - 1, cfg.max_points).round().astype(np.int64)
            xs = xs[pick]
            ys = ys[pick] if len(ys) else ys
        return xs, ys, all_x, False

    def _centroids(self, xs: np.ndarray, ys: np.ndarray, row: int) -> np.ndarray:
        """Sorted 1 or 2 K-Means centroids (px) of the x coordinates ``xs``.

        With ``row_fit`` (``ys`` given), each centroid is its cluster's least-squares line ``x(y)`` at the
        search row instead of the cluster's mean x: in a tall band a line's pixels span many rows, and
        in perspective their mean x is the line's x at their mean row, which moves with the dashes.
        """
        if len(np.unique(xs)) < 2:
            # K-Means cannot make two clusters of one distinct value.
            return np.array([self._x_at_row(xs, ys, row)])
        init = "k-means++"  # type: object
        if self.config.warm_start and self._left is not None and self._right is not None \
                and self._right > self._left:
            init = np.array([[self._left], [self._right]])
        km = KMeans(n_clusters=2, init=init, n_init=1, algorithm="lloyd", random_state=RANDOM_STATE)
        with common.sklearn_single_thread():
            km.fit(xs.reshape(-1, 1))
        if len(ys) == 0:
            return np.sort(km.cluster_centers_.reshape(-1))
        labels = km.labels_
        return np.sort(np.array([self._x_at_row(xs[labels == k], ys[labels == k], row)
                                 for k in range(2) if np.any(labels == k)]))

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
        xs, ys, all_x, saturated = self._points(image, r0, r1)
        centres = np.zeros(0)
        if len(xs) == 0:
            est = self._held_estimate(image, row)
        else:
            self._held = 0
            centres = self._centroids(xs, ys, row)
            gap = cfg.min_lane_gap_frac * w
            if len(centres) == 2 and centres[1] - centres[0] >= gap and centres[1] - centres[0] > 0:
                self._left, self._right = float(centres[0]), float(centres[1])
                self._lane_width = self._right - self._left
                self._assumed = None
                status = LaneStatus.TWO_LINES
            else:
                side = self._one_line(self._x_at_row(xs, ys, row), w)
                status = LaneStatus.ONE_LINE
            assert self._left is not None and self._right is not None
            cx = 0.5 * (self._left + self._right)
            lines = ((self._left, float(r0), self._left, float(r1 - 1)),
                     (self._right, float(r0), self._right, float(r1 - 1)))
            if status == LaneStatus.ONE_LINE:
                seen = self._right if side == "right" else self._left
                lines = ((seen, float(r0), seen, float(r1 - 1)),)
            est = common.make_estimate(status, cx, row, image, lines)
        dbg = self._draw(image, est, r0, r1, xs, all_x, centres, saturated) if debug else None
        return est, dbg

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
            if self._left is None or self._assumed == "left" or x - self._left < max(gap, 1.0):
                self._left = x - max(width, 1.0)
                self._assumed = "left"
            elif self._assumed == "right":
                self._assumed = None
            return "right"
        self._left = x
        if self._right is None or self._assumed == "right" or self._right - x < max(gap, 1.0):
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

    def _draw(self, image: np.ndarray, est: LaneEstimate, r0: int, r1: int, xs: np.ndarray, all_x: np.ndarray,
              centres: np.ndarray, saturated: bool) -> np.ndarray:
        canvas = common.debug_canvas(image)
        common.draw_row(canvas, r0, common.BLUE)
        common.draw_row(canvas, r1 - 1, common.BLUE)
        yrow = 0.5 * (r0 + r1 - 1)
        # Rejected white columns grey, the ones clustered red.
        common.draw_points(canvas, np.stack([all_x, np.full(len(all_x), yrow)], 1), common.GREY, 2)
        common.draw_points(canvas, np.stack([xs, np.full(len(xs), yrow)], 1), common.RED, 2)
        for i, c in enumerate(centres):
            common.draw_points(canvas, np.array([[c, yrow]]), common.CLUSTER_COLOURS[i % 2], 7)
        if self._left is not None and self._right is not None and est.has_center:
            for x in (self._left, self._right):
                common.draw_segments(canvas, np.array([[x, r0 - 12, x, r1 + 11]], np.float32), common.YELLOW, 2)
        label = self.name + (" saturated" if saturated else "")
        return common.draw_target(canvas, est, label)
