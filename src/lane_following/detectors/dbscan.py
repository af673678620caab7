"""Lane Line classification with DBSCAN lane detector (paper section VI-4).

1. Probabilistic Hough segments of the mask's run centres (``hough_thin``, default: the middle pixel of
   each horizontal run, one pixel a row per marking, a third of the Hough time of Canny edges; the vote
   threshold is halved since Canny gives two edges a marking), or of its Canny edges or the mask itself as
   the REU node did; filtered on slope (near horizontal segments are dropped) and on length
   (``min_segment_length_px``: the short steep pieces at the ends of a shallow bar).
2. Short segments are extended about their midpoint so that the dashes of the centre line join.
3. Points every ``sample_step_px`` along the segments inside the image, one per ``sample_step_px`` cell
   (overlapping segments add no duplicates), at most ``max_points`` (``point_source = segments``, default),
   or, as the REU node did, the segments drawn into a blank image and a downsampled subset of their pixels
   (``raster``). They are clustered by scikit-learn's ``DBSCAN(eps, min_samples)``, brute force.
4. The two clusters (with at least ``min_cluster_points``) reaching nearest the bottom of the image, i.e.
   directly in front of the vehicle, are the lane lines (``line_pair = nearest_bottom``, the paper); or
   (``line_pair = innermost``) the innermost cluster on each side of the centre column, and only the
   innermost one when one side has none: on real roads a kerb, a barrier's foot or a concrete patch beyond
   the ego lane's line often reaches lower in the image than the ego lane's dashed line. The lane centre
   is the mean of the two lines' least-squares fits evaluated at one row, the mean centroid row moved into
   the rows both clusters reach, or into the shorter cluster's rows when they share none
   (``centre_mode = common_row``, the default), or, literally as in the paper, the mean of the two
   centroids (``centre_mode = centroid``). The centroids of a dashed and a solid line, or of two lines
   clipped unequally by the image border, lie at different rows, which biased the literal mean by ~15 px
   on the synthetic course frames.
5. With a single cluster, the centre is its centroid moved toward the lane by a perspective-aware static
   offset (the REU node steered away from the single line).

State: none (:meth:`DbscanDetector.reset` has nothing to clear).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
from sklearn.cluster import DBSCAN

from lane_following.detectors import common
from lane_following.detectors.base import LaneDetector, LaneEstimate, LaneStatus, register
from lane_following.params import ConfigBase, ConfigError, cfg_field

CENTRE_MODES = ("centroid", "common_row")
LINE_PAIRS = ("nearest_bottom", "innermost")
POINT_SOURCES = ("segments", "raster")
SIDE_SLOPE = common.SIDE_SLOPE


@dataclass(frozen=True)
class DbscanConfig(ConfigBase):
    """Mirrors ``cfg/Dbscan.cfg`` (units there)."""

    CFG = "Dbscan"

    canny_enable: bool = cfg_field(True)
    hough_thin: bool = cfg_field(True)
    canny_low: int = cfg_field(50, 0, 1000)
    canny_high: int = cfg_field(150, 0, 1000)
    hough_rho_px: float = cfg_field(1.0, 0.5, 20.0)
    hough_theta_deg: float = cfg_field(2.0, 0.5, 30.0)
    hough_threshold: int = cfg_field(20, 0, 500)
    min_line_length_px: int = cfg_field(10, 0, 1000)
    max_line_gap_px: int = cfg_field(10, 0, 1000)
    min_abs_slope: float = cfg_field(0.5, 0.0, 100.0)
    extension_factor: float = cfg_field(2.0, 1.0, 5.0)
    extension_max_length_px: int = cfg_field(100, 0, 2000)
    min_segment_length_px: int = cfg_field(25, 0, 1000)
    point_source: str = cfg_field("segments")
    sample_step_px: float = cfg_field(12.0, 1.0, 100.0)
    line_thickness_px: int = cfg_field(2, 1, 10)
    percent_downsample: float = cfg_field(10.0, 0.0, 100.0)
    max_points: int = cfg_field(200, 10, 2000)
    eps_px: float = cfg_field(40.0, 1.0, 1000.0)
    min_samples: int = cfg_field(3, 1, 100)
    min_cluster_points: int = cfg_field(10, 1, 10000)
    centre_mode: str = cfg_field("common_row")
    line_pair: str = cfg_field("nearest_bottom")
    offset_top_frac: float = cfg_field(0.28, 0.0, 1.0)
    offset_bottom_frac: float = cfg_field(0.53, 0.0, 1.0)

    def check(self) -> None:
        if self.point_source not in POINT_SOURCES:
            raise ConfigError("DbscanConfig.point_source must be one of %s, got %r"
                              % (POINT_SOURCES, self.point_source))
        if self.centre_mode not in CENTRE_MODES:
            raise ConfigError("DbscanConfig.centre_mode must be one of %s, got %r" % (CENTRE_MODES, self.centre_mode))
        if self.line_pair not in LINE_PAIRS:
            raise ConfigError("DbscanConfig.line_pair must be one of %s, got %r" % (LINE_PAIRS, self.line_pair))


@register
class DbscanDetector(LaneDetector):
    """Hough + DBSCAN clustering of lane-line points (paper section VI-4, REU ``dbscan`` node).

    Input: the preprocessor's ``(H, W) uint8`` white mask (non-zero = white).
    Output: ``TWO_LINES`` (two clusters), ``ONE_LINE`` (one cluster + offset), ``NO_LINES``.
    ``lines`` holds each chosen cluster's fitted line over its vertical extent.
    """

    name = "dbscan"
    Config = DbscanConfig

    def __init__(self, config: Optional[DbscanConfig] = None) -> None:
        super().__init__(config)
        self._thin = np.zeros((1, 1), np.uint8)  # run_centres buffer, reused while the input size stays
        self._db = self._make_dbscan(self.config)
        # Pay scikit-learn's one-time costs (lazy imports, thread-pool discovery) before the first frame.
        self.cluster(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], np.float32))

    def configure(self, config: DbscanConfig) -> None:
        super().configure(config)
        self._db = self._make_dbscan(config)

    @staticmethod
    def _make_dbscan(cfg: DbscanConfig) -> DBSCAN:
        # Brute force: at most max_points (default 200) points, so the distance matrix is small (<= 32 MB at the
        # cfg's 2000), and building no tree is cheaper than any tree's query savings. Measured on the udacity_p1
        # course-preset points (2-core machine, load ~2.5, p50 of fit_predict): 100 points brute 0.78-0.81 ms,
        # ball_tree 0.96-0.98 ms (leaf_size 8 or 30), kd_tree 1.03-1.13 ms; 50 points 0.64 / 0.84-0.87 / 0.89-0.94.
        # leaf_size does not apply to brute force.
        return DBSCAN(eps=cfg.eps_px, min_samples=cfg.min_samples, algorithm="brute")

    def hough_input(self, image: np.ndarray) -> np.ndarray:
        """What Hough runs on: the run centres (``hough_thin``), Canny edges or the mask itself."""
        cfg = self.config
        if cfg.hough_thin:
            self._thin = common.run_centres(image, self._thin)
            return self._thin
        return common.canny(image, cfg.canny_low, cfg.canny_high) if cfg.canny_enable else image

    def segments(self, image: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Raw Hough segments and the filtered, extended ones (``(N, 4) float32`` each)."""
        cfg = self.config
        # A marking gives Canny two edge pixels a row, the run centres one: half the votes for the same line.
        votes = (cfg.hough_threshold + 1) // 2 if cfg.hough_thin else cfg.hough_threshold
        raw = common.hough_segments(self.hough_input(image), cfg.hough_rho_px, cfg.hough_theta_deg,
                                    votes, cfg.min_line_length_px, cfg.max_line_gap_px)
        kept = common.filter_segments(raw, max(cfg.min_line_length_px, cfg.min_segment_length_px), cfg.min_abs_slope)
        return raw, common.extend_segments(kept, cfg.extension_factor, cfg.extension_max_length_px)

    def points(self, segs: np.ndarray, shape: Tuple[int, int]) -> np.ndarray:
        """The ``(M, 2) float32`` points clustered, at most ``max_points`` (see ``point_source``)."""
        cfg = self.config
        if cfg.point_source == "raster":
            drawn = common.rasterize_segments(segs, shape, cfg.line_thickness_px)
            return common.downsample_points(common.mask_points(drawn), cfg.percent_downsample, cfg.max_points)
        h, w = shape[:2]
        pts, _ = common.sample_segments(segs, cfg.sample_step_px)
        # Extension reaches past the border; the raster source clips by drawing, this one drops.
        inside = (pts[:, 0] >= 0) & (pts[:, 0] <= w - 1) & (pts[:, 1] >= 0) & (pts[:, 1] <= h - 1)
        pts = pts[inside]
        pts = common.dedupe_points(pts, cfg.sample_step_px)
        return common.downsample_points(pts, 100.0, cfg.max_points)

    def cluster(self, points: np.ndarray) -> np.ndarray:
        """DBSCAN labels ``(M,) int`` (-1 = noise) of ``(M, 2)`` points."""
        if len(points) == 0:
            return np.zeros(0, np.int64)
        with common.sklearn_single_thread():
            return self._db.fit_predict(np.asarray(points, np.float64))

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        cfg = self.config  # type: DbscanConfig
        h, w = image.shape
        raw, segs = self.segments(image)
        points = self.points(segs, image.shape)
        labels = self.cluster(points)
        if cfg.line_pair == "innermost":
            chosen = common.clusters_innermost_pair(points, labels, w, h, cfg.min_cluster_points)
        else:
            chosen = common.clusters_nearest_bottom(points, labels, 2, cfg.min_cluster_points)
        fits = [common.fit_x_of_y(c) for c in chosen]
        if not chosen:
            est = LaneEstimate.none(w, h)
        elif len(chosen) == 1:
            est = self._one_line(image, chosen[0], fits[0])
        else:
            est = self._two_lines(image, chosen, fits)
        dbg = self._draw(image, est, raw, segs, points, labels, chosen) if debug else None
        return est, dbg

    def _lines(self, chosen: List[np.ndarray], fits: list) -> Tuple[Tuple[float, float, float, float], ...]:
        out = []
        for pts, fit in zip(chosen, fits):
            y0, y1 = float(pts[:, 1].min()), float(pts[:, 1].max())
            if fit is None:  # a horizontal cluster: its x extent at its row
                out.append((float(pts[:, 0].min()), y0, float(pts[:, 0].max()), y0))
            else:
                out.append((fit[0] * y0 + fit[1], y0, fit[0] * y1 + fit[1], y1))
        return tuple(out)

    def _two_lines(self, image: np.ndarray, chosen: List[np.ndarray], fits: list) -> LaneEstimate:
        cx, cy = common.two_line_centre(chosen, fits, self.config.centre_mode)
        return common.make_estimate(LaneStatus.TWO_LINES, cx, cy, image, self._lines(chosen, fits))

    def _one_line(self, image: np.ndarray, pts: np.ndarray, fit: Optional[Tuple[float, float]]) -> LaneEstimate:
        cfg = self.config
        h, w = image.shape
        lx, ly = (float(v) for v in pts.mean(axis=0))
        # In perspective a right line leans right toward the bottom (dx/dy > 0), a left line left.
        if fit is not None and abs(fit[0]) > SIDE_SLOPE:
            is_right = fit[0] > 0
        else:
            is_right = lx > (w - 1) / 2.0
        offset = common.lane_offset_px(ly, h, w, cfg.offset_top_frac, cfg.offset_bottom_frac)
        cx = lx - offset if is_right else lx + offset
        return common.make_estimate(LaneStatus.ONE_LINE, cx, ly, image, self._lines([pts], [fit]))

    def _draw(self, image, est, raw, segs, points, labels, chosen) -> np.ndarray:
        canvas = common.debug_canvas(image)
        common.draw_segments(canvas, raw, common.GREY, 1)
        common.draw_segments(canvas, segs, common.YELLOW, 1)
        common.draw_clusters(canvas, points, labels, chosen)
        for i, seg in enumerate(est.lines):
            common.draw_segments(canvas, np.array([seg], np.float32), common.CLUSTER_COLOURS[i % 2], 1)
        for pts in chosen:
            common.draw_points(canvas, pts.mean(axis=0)[None, :], common.MAGENTA, 6)
        return common.draw_target(canvas, est, self.name)
