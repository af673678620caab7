"""DeepLSD lane detection (paper section VI-5).

Pipeline per frame:

1. the grayscale frame (``INPUT = "gray"``: the cropped grayscale ROI, not the
   preprocessor's white mask: DeepLSD must see texture; or, with
   ``paint_mask_threshold > 0``, the original REU node's input, a dilated and
   smoothed mask of the pixels brighter than the threshold: :func:`paint_mask`)
   is resized by ``input_scale`` and passed through the DeepLSD network
   (:mod:`lane_following.detectors.deeplsd_net`), giving a line distance
   field ``df`` and a line angle field;
2. line segments are extracted from the fields (:func:`segments_from_fields`):
   a surrogate image is built from ``df`` (a ridge, bright on the lines),
   split into horizontal strips by the paper's *cut lines* (so curves become
   short straight pieces, paper Fig. 8), OpenCV's LSD grows line-support
   regions on each strip, each segment is moved onto the ridge crest, and
   DeepLSD's outlier filter keeps segments whose samples agree with the
   distance *and* angle fields;
3. the paper's lane logic: polygon mask, length and slope filters, a paint
   filter (:func:`paint_filter`: DeepLSD finds dark lines too, and the course's
   tar seams, cracks and shadow edges outnumber its lane lines; only segments
   brighter than the road around them are kept), optionally the segments
   lengthened (``extension_factor``: about their midpoints, or by the
   original's per-end rule, ``extension_mode``), points sampled along the segments, DBSCAN, the two lines
   reaching nearest the bottom of the image (the vehicle), where the clusters that continue a line already chosen (the
   dashes of a centre line, a line broken by the cut lines or the image
   border) are joined to it rather than taken for the other line
   (:func:`join_line_clusters`); lane centre between the two lines (the mean
   of their centroids, or, by default, of their least-squares lines at the
   mean centroid row: ``centre_mode``, as the DBSCAN detector); one line: its
   centroid plus the static perspective offset towards the lane (as the
   DBSCAN and Largest Contour detectors, sections VI-1 and VI-4), or, as the
   original REU node, the image centre plus the offset away from the line
   (``one_line_target``).
   ``paint_contrast = 0`` and ``same_line_px = 0`` give the paper's plain
   logic, which on the simulated Lot H course takes seams and second dashes
   for lane lines (median lane-centre error ~80 px on centred frames, and a
   departure after ~10-20 s of the outer-lane trial).

``flip_average`` (default off) also runs the network on the mirrored frame
and averages the fields: the convolutions are not mirror-symmetric, the fields
then are.  The bundled model, trained with mirrored frames, is already nearly
symmetric (median 0.9 px lane-centre difference between a frame and its
mirror, 0.1 px with the option) and scores the same on the benchmark, so the
option is off by default: it doubles the network time.

The detector is stateless between frames (no HELD status); the asynchronous
node (paper: inference took 0.15 s, so the centre is published from the last
finished frame) holds the last estimate, re-published at ``publish_rate_hz``;
``inference_rate_hz`` caps how often it infers (the original: 5 Hz inference,
60 Hz re-publishing).  For such a node the two halves are
separately callable: :meth:`DeepLsdDetector.predict_fields` (the network, the
slow part) and :meth:`DeepLsdDetector.lane_from_fields`.

The network is loaded once per weights file and cached process-wide
(:func:`load_model`); inference is deterministic on the CPU (eval mode, no
dropout, ``torch.inference_mode``) and runs a copy of the network laid out for
the CPU (:func:`inference_net`: channels-last tensors, a batch norm folded,
oneDNN convolutions, frozen by TorchScript), whose fields equal the network's
to float rounding.  The paper used the authors' released weights;
pointing ``weights`` at ``deeplsd_md.tar`` loads them (see
:mod:`~lane_following.detectors.deeplsd_net` for the assumptions), but they
are large for a CPU: use ``input_scale`` <= 0.25 with them.
"""
from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from lane_following.detectors import common
from lane_following.detectors.base import LaneDetector, LaneEstimate, LaneStatus, as_gray, register
from lane_following.params import ConfigBase, ConfigError, cfg_field

if TYPE_CHECKING:  # torch is imported on first use: without it the other detectors, presets and cfgs still work
    from lane_following.detectors.deeplsd_net import DeepLSDNet

TORCH_HINT = ("DeepLSD needs PyTorch, which is not installed: pip install torch==2.13.0 (CPU; on Python 3.8 "
              "torch 2.4.1+cpu from https://download.pytorch.org/whl/cpu); the other detectors do not need it")


def _net_module() -> Any:
    """``lane_following.detectors.deeplsd_net`` (imports torch); ImportError with :data:`TORCH_HINT` without it."""
    try:
        import torch  # noqa: F401
    except ImportError as exc:
        raise ImportError(TORCH_HINT) from exc
    from lane_following.detectors import deeplsd_net

    return deeplsd_net


def _torch() -> Any:
    _net_module()
    import torch

    return torch

#: The bundled model, trained by ``lanefollow train-deeplsd`` (see deeplsd_train).
PACKAGE_ROOT = Path(__file__).resolve().parents[3]
BUNDLED_WEIGHTS = PACKAGE_ROOT / "models" / "deeplsd_lane_small.pt"
MIN_NET_SIDE_PX = 8  # three 2x poolings need at least this many pixels per side
#: As the DBSCAN detector (section VI-4): "centroid" = the paper's mean of the two cluster centroids;
#: "common_row" = each cluster's least-squares line x(y) at the mean centroid row, averaged (the centroids of
#: a dashed and a solid line sit at different rows, which biases the literal mean).
CENTRE_MODES = ("centroid", "common_row")
#: One line seen: "line_offset" = its centroid plus the offset towards the lane (sections VI-1, VI-4: ours);
#: "image_centre" = the image centre plus the offset, on the side away from the line, at the middle row (the
#: original REU node: 320 +- 100 px at 640 px width, whatever the line's position).
ONE_LINE_TARGETS = ("line_offset", "image_centre")
#: How ``extension_factor`` lengthens a segment: "total" = to that multiple of its length about its midpoint
#: (as the DBSCAN and LSRL detectors); "per_end" = each end by that multiple of its length, a total of
#: 1 + 2 x extension_factor (the original REU DeepLSD node's rule).
EXTENSION_MODES = ("total", "per_end")
#: The original REU node smoothed its paint mask with a 5x5 Gaussian before inference (``paint_mask``).
PAINT_MASK_BLUR_PX = 5
SIDE_SLOPE = common.SIDE_SLOPE  # |dx/dy| above which a single line's lean (not its position) tells which side it is


@dataclass(frozen=True)
class DeepLsdConfig(ConfigBase):
    """Mirror of ``cfg/DeepLsd.cfg`` (units there)."""

    CFG = "DeepLsd"

    weights: str = cfg_field("")
    input_scale: float = cfg_field(0.25, 0.05, 1.0)
    num_threads: int = cfg_field(0, 0, 64)
    flip_average: bool = cfg_field(False)
    paint_mask_threshold: int = cfg_field(0, 0, 254)
    paint_mask_dilate_px: int = cfg_field(5, 1, 31)
    df_threshold_px: float = cfg_field(3.0, 0.5, 5.0)
    lsd_angle_tol_deg: float = cfg_field(22.5, 1.0, 60.0)
    lsd_density: float = cfg_field(0.7, 0.0, 0.99)
    inlier_df_px: float = cfg_field(1.5, 0.1, 5.0)
    inlier_angle_deg: float = cfg_field(20.0, 1.0, 90.0)
    inlier_ratio: float = cfg_field(0.5, 0.0, 1.0)
    cut_spacing_px: int = cfg_field(24, 0, 2000)
    mask_enable: bool = cfg_field(False)
    mask_polygon: str = cfg_field("0.0,1.0;0.35,0.0;0.65,0.0;1.0,1.0")
    min_length_px: float = cfg_field(8.0, 0.0, 2000.0)
    min_abs_slope: float = cfg_field(0.3, 0.0, 100.0)
    paint_contrast: float = cfg_field(30.0, 0.0, 255.0)
    paint_window_px: int = cfg_field(31, 3, 255)
    extension_factor: float = cfg_field(1.0, 1.0, 5.0)
    extension_mode: str = cfg_field("total")
    point_step_px: float = cfg_field(4.0, 0.5, 100.0)
    max_points: int = cfg_field(2000, 10, 20000)
    eps_px: float = cfg_field(25.0, 1.0, 1000.0)
    min_samples: int = cfg_field(3, 1, 100)
    min_cluster_points: int = cfg_field(5, 1, 10000)
    same_line_px: float = cfg_field(80.0, 0.0, 1000.0)
    centre_mode: str = cfg_field("common_row")
    offset_top_frac: float = cfg_field(0.28, 0.0, 1.0)
    offset_bottom_frac: float = cfg_field(0.53, 0.0, 1.0)
    one_line_target: str = cfg_field("line_offset")
    # asynchronous node (paper section VI-5: inference must not hold up the DBW heartbeat)
    publish_rate_hz: float = cfg_field(30.0, 1.0, 200.0)
    inference_rate_hz: float = cfg_field(0.0, 0.0, 200.0)
    stale_s: float = cfg_field(0.5, 0.05, 5.0)

    def check(self) -> None:
        if self.centre_mode not in CENTRE_MODES:
            raise ConfigError("DeepLsdConfig.centre_mode must be one of %s, got %r" % (CENTRE_MODES, self.centre_mode))
        if self.one_line_target not in ONE_LINE_TARGETS:
            raise ConfigError("DeepLsdConfig.one_line_target must be one of %s, got %r"
                              % (ONE_LINE_TARGETS, self.one_line_target))
        if self.extension_mode not in EXTENSION_MODES:
            raise ConfigError("DeepLsdConfig.extension_mode must be one of %s, got %r"
                              % (EXTENSION_MODES, self.extension_mode))
        if self.mask_enable:
            parse_polygon(self.mask_polygon)  # raises ConfigError with the reason

    def polygon(self) -> np.ndarray:
        return parse_polygon(self.mask_polygon)

    def extension_total(self) -> float:
        """The multiple of its length a kept segment is lengthened to (1 = no extension; ``extension_mode``)."""
        if self.extension_mode == "per_end":
            return 1.0 + 2.0 * self.extension_factor
        return self.extension_factor


def parse_polygon(text: str) -> np.ndarray:
    """``'x,y;x,y;...'`` (fractions of the image width/height) -> ``(K, 2) float64``, ``K >= 3``.

    Raises:
        ConfigError: malformed text, fewer than 3 vertices, non-finite values.
    """
    try:
        pts = [tuple(float(v) for v in p.split(",")) for p in text.replace(" ", "").split(";") if p]
    except ValueError:
        raise ConfigError("mask_polygon %r is not 'x,y;x,y;...'" % text) from None
    if len(pts) < 3 or any(len(p) != 2 for p in pts):
        raise ConfigError("mask_polygon %r needs at least 3 'x,y' vertices" % text)
    arr = np.asarray(pts, np.float64)
    if not np.all(np.isfinite(arr)):
        raise ConfigError("mask_polygon %r has non-finite values" % text)
    return arr


# --------------------------------------------------------------------------
# Model loading (cached)
# --------------------------------------------------------------------------

_CACHE = {}  # type: Dict[Tuple[str, int, int], Tuple[DeepLSDNet, Dict[str, object]]]
_CACHE_LOCK = threading.Lock()  # the asynchronous node may load from its worker thread


def resolve_weights(weights: str) -> Path:
    """The weights file for a ``weights`` parameter.

    ``""`` is the bundled model; an absolute path is used as given; a relative path is tried against
    the working directory, then against the package root (a ROS node runs in ``~/.ros``).
    """
    if not weights:
        return BUNDLED_WEIGHTS
    p = Path(os.path.expanduser(weights))
    if p.is_absolute() or p.exists():
        return p
    return PACKAGE_ROOT / p


def load_model(weights: str = "") -> Tuple[DeepLSDNet, Dict[str, object]]:
    """Load (once per file version) and return ``(net, meta)``; see :func:`deeplsd_net.load_checkpoint`.

    Raises:
        CheckpointError: missing, unsafe or malformed weights.
    """
    path = resolve_weights(weights)
    try:
        st = path.stat()
    except OSError:
        raise _net_module().CheckpointError("DeepLSD weights file not found: %s (weights=%r)"
                                            % (path, weights)) from None
    key = (str(path.resolve()), int(st.st_mtime_ns), int(st.st_size))
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is None:
            hit = _net_module().load_checkpoint(str(path))
            _CACHE[key] = hit
        return hit


_FUSED = {}  # type: Dict[int, Tuple[Any, Any]]  # id(net) -> (net, its FusedDeepLSDNet)


def inference_net(net: Any) -> Any:
    """The network that :meth:`DeepLsdDetector.predict_fields` runs for ``net``, made once per network object
    and cached with it: its :class:`~lane_following.detectors.deeplsd_net.FusedDeepLSDNet` (channels-last)
    and ``net`` itself (NCHW), each frozen by TorchScript where that works
    (:func:`~lane_following.detectors.deeplsd_net.freeze_for_inference`), whichever is faster for the input
    size (:class:`~lane_following.detectors.deeplsd_net.FastestPerShape`); the same fields to float
    rounding.  Any other module is run as given.
    """
    mod = _net_module()
    if not isinstance(net, mod.DeepLSDNet):
        return net
    with _CACHE_LOCK:
        hit = _FUSED.get(id(net))
        if hit is None or hit[0] is not net:
            hit = (net, mod.FastestPerShape([mod.freeze_for_inference(mod.fuse_for_inference(net)),
                                             mod.freeze_for_inference(net)]))
            _FUSED[id(net)] = hit
        return hit[1]


# --------------------------------------------------------------------------
# Fields -> segments
# --------------------------------------------------------------------------

def _bilinear(field: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``(H, W)`` ``field`` at float pixel positions (clamped to the image)."""
    h, w = field.shape
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 2) if w > 1 else np.zeros(x.shape, np.int64)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 2) if h > 1 else np.zeros(y.shape, np.int64)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    top = field[y0, x0] * (1 - fx) + field[y0, x1] * fx
    bot = field[y1, x0] * (1 - fx) + field[y1, x1] * fx
    return top * (1 - fy) + bot * fy


def _nearest(field: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    h, w = field.shape
    xi = np.clip(np.rint(x).astype(np.int64), 0, w - 1)
    yi = np.clip(np.rint(y).astype(np.int64), 0, h - 1)
    return field[yi, xi]


_LSD_CACHE = {}  # type: Dict[Tuple[float, float], object]


def _lsd(angle_tol_deg: float, density: float):
    key = (float(angle_tol_deg), float(density))
    lsd = _LSD_CACHE.get(key)
    if lsd is None:
        # scale 1: the fields are already at the network resolution (the default 0.8 would blur the ridge);
        # log_eps 0 is LSD's own a-contrario threshold (NFA <= 1).
        lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD, 1.0, 0.6, 2.0, float(angle_tol_deg), 0.0,
                                            float(density), 1024)
        _LSD_CACHE[key] = lsd
    return lsd


def check_fields(df: np.ndarray, line_level: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Validate a pair of fields; returns float32 copies-or-views.

    Raises:
        ValueError: not 2-D, shapes differ, too small, NaN or infinite values.
    """
    df = np.asarray(df, dtype=np.float32)
    line_level = np.asarray(line_level, dtype=np.float32)
    if df.ndim != 2 or df.shape != line_level.shape:
        raise ValueError("df and line_level must be (H, W) arrays of one shape, got %s and %s"
                         % (df.shape, line_level.shape))
    if df.shape[0] < 3 or df.shape[1] < 3:
        raise ValueError("fields must be at least 3x3, got %s" % (df.shape,))
    if not (np.all(np.isfinite(df)) and np.all(np.isfinite(line_level))):
        raise ValueError("df / line_level contain NaN or infinite values")
    return df, line_level


def segments_from_fields(df: np.ndarray, line_level: np.ndarray, df_threshold_px: float = 3.0,
                         cut_rows: Sequence[int] = (), lsd_angle_tol_deg: float = 22.5, lsd_density: float = 0.7,
                         inlier_df_px: float = 1.5, inlier_angle_deg: float = 20.0, inlier_ratio: float = 0.5,
                         merge_px: float = 1.5) -> np.ndarray:
    """Line segments from DeepLSD's distance and angle fields.

    DeepLSD feeds LSD a surrogate gradient (magnitude from ``df``, direction from the angle field);
    OpenCV's LSD only takes an image, so the surrogate is an image whose gradient has that form: the ridge
    ``255 * max(0, 1 - df / df_threshold_px)``.  Its gradient is perpendicular to each line with constant
    magnitude inside the ridge and flips sign at the crest, so LSD grows one region on each flank of a line;
    each segment is moved onto the crest by the distance the field itself reports (the median ``df`` under
    it), the two flanks' segments are merged, and DeepLSD's outlier filter (``filtering='normal'``) keeps
    a segment when more than ``inlier_ratio`` of its samples have ``df < inlier_df_px`` and a field angle
    within ``inlier_angle_deg`` of the segment's direction.

    Args:
        df: ``(H, W) float`` distance to the nearest line (px), e.g. the network's ``df``.
        line_level: ``(H, W) float`` line direction (rad, ``atan2(dy, dx) mod pi``).
        df_threshold_px: ridge half-width (px): pixels farther from a line than this are not line support.
        cut_rows: rows (field px) at which the surrogate is cut (the paper's horizontal cut lines):
            LSD runs on each strip between cuts separately, so no segment crosses a cut.
        lsd_angle_tol_deg: LSD's region-growing angle tolerance (deg).
        lsd_density: LSD's minimal density of aligned points in a segment's rectangle (0-1).
        inlier_df_px, inlier_angle_deg, inlier_ratio: the outlier filter (above).
        merge_px: segments this close to a longer, parallel, overlapping one are merged into it (px).

    Returns:
        ``(N, 4) float32`` segments ``x1, y1, x2, y2`` in field pixels (pixel centres at integers).

    Raises:
        ValueError: invalid fields (see :func:`check_fields`).
    """
    df, line_level = check_fields(df, line_level)
    h, w = df.shape
    tau = max(float(df_threshold_px), 1e-3)
    ridge = np.clip(1.0 - df / tau, 0.0, 1.0)
    if not np.any(ridge > 0):
        return common.EMPTY_SEGMENTS
    surrogate = np.rint(ridge * 255.0).astype(np.uint8)
    bounds = sorted({int(r) for r in cut_rows if 0 < int(r) < h} | {0, h})
    lsd = _lsd(lsd_angle_tol_deg, lsd_density)
    found = []  # type: List[np.ndarray]
    for r0, r1 in zip(bounds[:-1], bounds[1:]):
        if r1 - r0 < 3:
            continue
        strip = surrogate[r0:r1]
        if not strip.any():
            continue
        lines = lsd.detect(strip)[0]
        if lines is None:
            continue
        segs = np.asarray(lines, np.float64).reshape(-1, 4)
        segs[:, [1, 3]] += r0
        # Half a pixel: OpenCV's LSD reports coordinates with pixel centres at +0.5.
        found.append(segs - 0.5)
    if not found:
        return common.EMPTY_SEGMENTS
    segs = np.concatenate(found, axis=0)
    segs = _onto_crest(segs, df, tau)
    segs = _inlier_filter(segs, df, line_level, inlier_df_px, inlier_angle_deg, inlier_ratio)
    for _ in range(3):  # a segment grown by a merge may now cover another one
        n_before = len(segs)
        segs = _merge_parallel(segs, merge_px)
        if len(segs) == n_before:
            break
    return segs.astype(np.float32)


def _onto_crest(segs: np.ndarray, df: np.ndarray, tau: float, n: int = 9) -> np.ndarray:
    """Translate each segment along its normal to the ridge crest (where df is smallest)."""
    if len(segs) == 0:
        return segs
    p1, p2 = segs[:, 0:2], segs[:, 2:4]
    d = p2 - p1
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / length[:, None]
    t = np.linspace(0.2, 0.8, n)[None, :, None]
    pts = p1[:, None, :] + t * d[:, None, :]  # (N, n, 2), away from the ends, whose df is not lateral
    # On the segment, half a pixel to its normal's side and to the other side: one sampling call.
    xs = np.stack([pts[..., 0], pts[..., 0] + 0.5 * nrm[:, None, 0], pts[..., 0] - 0.5 * nrm[:, None, 0]])
    ys = np.stack([pts[..., 1], pts[..., 1] + 0.5 * nrm[:, None, 1], pts[..., 1] - 0.5 * nrm[:, None, 1]])
    on, plus, minus = _bilinear(df, xs, ys)
    plus, minus = plus.mean(axis=1), minus.mean(axis=1)
    shift = np.minimum(np.median(on, axis=1), tau) * np.where(plus < minus, 1.0, -1.0)
    off = nrm * shift[:, None]
    return np.concatenate([p1 + off, p2 + off], axis=1)


def _inlier_filter(segs: np.ndarray, df: np.ndarray, line_level: np.ndarray, df_thresh: float,
                   angle_deg: float, ratio: float, n: int = 16) -> np.ndarray:
    if len(segs) == 0:
        return segs
    p1, p2 = segs[:, 0:2], segs[:, 2:4]
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    pts = p1[:, None, :] + t * (p2 - p1)[:, None, :]
    df_s = _bilinear(df, pts[..., 0], pts[..., 1])
    ang_s = _nearest(line_level, pts[..., 0], pts[..., 1])
    seg_ang = np.mod(np.arctan2(p2[:, 1] - p1[:, 1], p2[:, 0] - p1[:, 0]), math.pi)[:, None]
    diff = np.abs(np.mod(ang_s - seg_ang + math.pi / 2.0, math.pi) - math.pi / 2.0)  # pi-periodic
    inlier = (df_s < df_thresh) & (diff < math.radians(angle_deg))
    return segs[inlier.mean(axis=1) > min(ratio, 1.0 - 1e-9)]


def _merge_parallel(segs: np.ndarray, tol_px: float, angle_deg: float = 6.0) -> np.ndarray:
    """Greedy merge of near-duplicate segments (the two flanks of one line), longest first.

    Each segment, longest first, merges into the first kept segment that is parallel (within
    ``angle_deg``), within ``tol_px`` across and overlapping it along (to within ``tol_px``), which grows
    to cover both; otherwise it is kept.  A kept segment only grows along its own line, so whether a
    segment is parallel to it and near its line is decided by the segment that founded it: that test is
    done for all pairs at once (with a margin for rounding), and the exact test, with the kept segment's
    current extent, only against the kept segments that pass it (a Python loop over pairs took ~40 % of
    DeepLSD's post-processing on a full frame; a vectorised test against all kept segments per segment
    still took ~2.5 ms of the ~6).
    """
    n = len(segs)
    if n < 2:
        return segs
    segs = np.asarray(segs, np.float64)
    d = segs[:, 2:4] - segs[:, 0:2]
    length = np.hypot(d[:, 0], d[:, 1])
    order = np.argsort(-length, kind="stable")
    cos_tol = math.cos(math.radians(angle_deg))
    # Candidate pairs [i, j]: segment i parallel to and within tol_px (plus a rounding margin) of j's line.
    ok = length >= 1e-9
    u = d / np.where(ok, length, 1.0)[:, None]
    cos_ij = np.abs(d @ u.T) / np.where(ok, length, 1.0)[:, None]
    r1 = segs[:, None, 0:2] - segs[None, :, 0:2]
    r2 = segs[:, None, 2:4] - segs[None, :, 0:2]
    ac1 = np.abs(r1[..., 0] * u[None, :, 1] - r1[..., 1] * u[None, :, 0])
    ac2 = np.abs(r2[..., 0] * u[None, :, 1] - r2[..., 1] * u[None, :, 0])
    cand = (cos_ij >= cos_tol - 1e-9) & (np.maximum(ac1, ac2) <= tol_px + 1e-6) & ok[:, None] & ok[None, :]
    cand_lists = [np.flatnonzero(row).tolist() for row in cand]
    kept = []  # type: List[List[float]]
    kept_of = {}  # type: Dict[int, int]  # founding segment -> its index in kept
    for i in order.tolist():
        s = segs[i].tolist()
        vx, vy = s[2] - s[0], s[3] - s[1]
        lv = float(length[i])
        hit = -1
        if lv >= 1e-9 and kept:
            for k in sorted(kept_of[j] for j in cand_lists[i] if j in kept_of):
                ax, ay, bx, by = kept[k]
                ux, uy = bx - ax, by - ay
                lu = float(np.hypot(ux, uy))
                if lu < 1e-9:
                    continue
                ux, uy = ux / lu, uy / lu
                if abs(ux * vx + uy * vy) / lv < cos_tol:
                    continue
                r1x, r1y, r2x, r2y = s[0] - ax, s[1] - ay, s[2] - ax, s[3] - ay
                al1, al2 = r1x * ux + r1y * uy, r2x * ux + r2y * uy
                across = max(abs(r1x * uy - r1y * ux), abs(r2x * uy - r2y * ux))
                amin, amax = min(al1, al2), max(al1, al2)
                if across <= tol_px and min(amax, lu) - max(amin, 0.0) > -tol_px:
                    hit = k
                    lo, hi = min(0.0, amin), max(lu, amax)
                    kept[k] = [ax + lo * ux, ay + lo * uy, ax + hi * ux, ay + hi * uy]
                    break
        if hit < 0:
            kept_of[i] = len(kept)
            kept.append(s)
    return np.asarray(kept, np.float64).reshape(-1, 4)


# --------------------------------------------------------------------------
# Paint mask (the original REU network input) and paint filter (ours)
# --------------------------------------------------------------------------

def paint_mask(gray: np.ndarray, threshold: int, dilate_px: int, blur_px: int = PAINT_MASK_BLUR_PX) -> np.ndarray:
    """The network input of the original REU DeepLSD node: bright paint only (``paint_mask_threshold``).

    The original dilated the frame (a 5x5 square), kept the pixels brighter than 170 (``cv2.threshold``,
    binary) and smoothed the mask with a 5x5 Gaussian before inference, so the network sees white blobs on
    black and dark structures (tar seams, cracks, shadow edges) cannot give lines.  A grey dilation followed
    by a threshold equals the threshold followed by a binary dilation (a pixel of the dilated frame is
    brighter than the threshold where any pixel of its window is), which is what is computed here.  Unlike
    :func:`paint_image` (ours, on the segments), the test is global: paint in shadow below the threshold is
    lost, sunlit road above it is kept.

    Args:
        gray: ``(H, W) uint8`` detector input.
        threshold: grey level; pixels strictly brighter are paint (as ``cv2.THRESH_BINARY``).
        dilate_px: side of the square dilation (px, 1 = none).
        blur_px: side of the Gaussian smoothing (px, odd; 1 = none).

    Returns:
        ``(H, W) uint8``: 255 on (dilated) paint, 0 elsewhere, smoothed at the edges.
    """
    mask = cv2.threshold(gray, int(threshold), 255, cv2.THRESH_BINARY)[1]
    k = max(1, int(dilate_px))
    if k > 1:
        mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)))
    b = max(1, int(blur_px))
    if b > 1:
        mask = cv2.GaussianBlur(mask, (b | 1, b | 1), 0)
    return mask


def paint_image(gray: np.ndarray, window_px: int, reach_px: int = 0) -> np.ndarray:
    """How much brighter than the road around it each pixel is (intensity units).

    DeepLSD finds every line-like structure, dark ones too (tar seams, cracks, shadow edges: paper section
    VI-5, "the model detected noise, such as cracks"); lane paint is brighter than the road around it.  The
    road level is estimated by a grey closing over a ``window_px`` square, which fills dark structures
    narrower than the window (seams, cracks), followed by a grey opening, which removes bright ones (the
    paint); the contrast is ``gray`` minus that level, saturated at 0, so it does not depend on the
    illumination.  A plain white top-hat (opening only) is not enough: the strip of bare road between two
    close dark seams then looks like paint.  A final grey dilation over ``2 reach_px + 1`` lets a segment a
    few pixels off the stripe's centre still see it.

    Args:
        gray: ``(H, W) uint8`` detector input.
        window_px: side of the square window (px, >= 1); wider than the widest lane line and dark seam.
        reach_px: dilation radius (px, >= 0).

    Returns:
        ``(H, W) uint8`` contrast.
    """
    k = max(1, int(window_px))
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
    road = cv2.morphologyEx(cv2.morphologyEx(gray, cv2.MORPH_CLOSE, kernel), cv2.MORPH_OPEN, kernel)
    top = cv2.subtract(gray, road)
    r = max(0, int(reach_px))
    if r > 0:
        top = cv2.dilate(top, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1)))
    return top


def paint_filter(segs: np.ndarray, paint: np.ndarray, min_contrast: float, n: int = 9) -> np.ndarray:
    """Keep the segments whose median :func:`paint_image` contrast along their inner 80 % is >= ``min_contrast``.

    Args:
        segs: ``(N, 4)`` segments (px of ``paint``).
        paint: ``(H, W)`` contrast image.
        min_contrast: intensity units.
        n: samples per segment (the ends are skipped: LSD may run a segment past the end of a dash).

    Returns:
        the kept rows of ``segs``.
    """
    if len(segs) == 0:
        return segs
    p1, p2 = segs[:, 0:2].astype(np.float64), segs[:, 2:4].astype(np.float64)
    t = np.linspace(0.1, 0.9, n)[None, :, None]
    pts = p1[:, None, :] + t * (p2 - p1)[:, None, :]
    contrast = np.median(_nearest(paint, pts[..., 0], pts[..., 1]), axis=1)
    return segs[contrast >= float(min_contrast)]


# --------------------------------------------------------------------------
# Clusters -> lane lines
# --------------------------------------------------------------------------

def same_line(a: np.ndarray, b: np.ndarray, tol_px: float) -> bool:
    """Whether clusters ``a`` and ``b`` (``(K, 2)`` points, px) are pieces of one lane line.

    Each piece's least-squares line ``x = m y + c`` gives its position and lean.  Pieces that share rows
    are one line when their lines are within ``tol_px`` of each other at the middle shared row.  Pieces
    one above the other are one line when the lower one, continued from its top end to the upper one's
    bottom end with the mean of the two slopes (exact for a curve whose lean changes linearly with the row,
    as a lane line's does in a curve), arrives within ``tol_px`` of it.  Two distinct lane lines are a lane
    width apart (hundreds of px on the course camera) along any such path.
    """
    fa, fb = common.fit_x_of_y(a), common.fit_x_of_y(b)
    if fa is None and fb is None:
        return False
    fa = fa if fa is not None else (fb[0], float(a[:, 0].mean() - fb[0] * a[:, 1].mean()))  # type: ignore[index]
    fb = fb if fb is not None else (fa[0], float(b[:, 0].mean() - fa[0] * b[:, 1].mean()))
    if float(a[:, 1].max()) < float(b[:, 1].max()):
        a, b, fa, fb = b, a, fb, fa  # a is the lower piece
    a_top, b_bottom = float(a[:, 1].min()), float(b[:, 1].max())
    if b_bottom >= a_top:  # shared rows
        y = 0.5 * (max(a_top, float(b[:, 1].min())) + min(float(a[:, 1].max()), b_bottom))
        return abs((fa[0] - fb[0]) * y + fa[1] - fb[1]) <= tol_px
    x_pred = fa[0] * a_top + fa[1] + 0.5 * (fa[0] + fb[0]) * (b_bottom - a_top)
    return abs(x_pred - (fb[0] * b_bottom + fb[1])) <= tol_px


def join_line_clusters(clusters: Sequence[np.ndarray], same_line_px: float, count: int = 2) -> List[np.ndarray]:
    """Up to ``count`` lane lines from clusters ordered lowest-reaching first (section VI-4's choice).

    DBSCAN splits one line into several clusters where it has gaps (the dashes of a centre line; a solid
    line broken where the cut lines or the image border interrupt its segments), and the paper's "two
    clusters nearest the bottom" are then often two pieces of one line: the centre is taken on that line.
    Here each cluster that is :func:`same_line` as a piece of a line already chosen joins that line; the
    others become new lines, in order, while fewer than ``count`` are chosen.  ``same_line_px <= 0`` is the
    paper's plain choice (the first ``count`` clusters).

    Returns:
        up to ``count`` ``(K_i, 2)`` point arrays (a line's pieces concatenated).
    """
    if same_line_px <= 0.0:
        return list(clusters[:count])
    lines = []  # type: List[List[np.ndarray]]
    for c in clusters:
        for pieces in lines:
            if any(same_line(p, c, same_line_px) for p in pieces):
                pieces.append(c)
                break
        else:
            if len(lines) < count:
                lines.append([c])
    return [np.concatenate(p, axis=0) for p in lines]


# --------------------------------------------------------------------------
# The detector
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class LineFields:
    """The network's output for one frame.

    Attributes:
        df: ``(h, w) float32`` distance to the nearest line (px at the network resolution).
        line_level: ``(h, w) float32`` line direction (rad, ``[0, pi]``).
        input_shape: ``(H, W)`` of the detector input the fields were computed from.
    """

    df: np.ndarray
    line_level: np.ndarray
    input_shape: Tuple[int, int]

    @property
    def scale_xy(self) -> Tuple[float, float]:
        """Input px per field px along x and y."""
        return self.input_shape[1] / float(self.df.shape[1]), self.input_shape[0] / float(self.df.shape[0])


def net_size(shape: Tuple[int, int], input_scale: float) -> Tuple[int, int]:
    """``(w, h)`` of the network input for a detector input of ``shape = (H, W)``."""
    h = max(MIN_NET_SIDE_PX, int(round(shape[0] * input_scale)))
    w = max(MIN_NET_SIDE_PX, int(round(shape[1] * input_scale)))
    return w, h


@register
class DeepLsdDetector(LaneDetector):
    """DeepLSD + the paper's lane logic (section VI-5); stateless between frames.

    Input: the cropped grayscale ROI, ``(H, W) uint8`` (``INPUT = "gray"``); a BGR frame is converted.
    The weights are loaded on first use (or by :meth:`warmup`) and cached.
    """

    name = "deeplsd"
    Config = DeepLsdConfig
    INPUT = "gray"
    ASYNC = True  # the lane_detector node runs it in a worker thread on the newest frame only

    def __init__(self, config: Optional[DeepLsdConfig] = None) -> None:
        _net_module()  # no torch: ImportError naming what to install, before any frame
        super().__init__(config)
        self._net = None  # type: Optional[DeepLSDNet]
        self._net_weights = None  # type: Optional[str]

    @property
    def net(self) -> DeepLSDNet:
        """The network of ``config.weights`` (loaded on first access, cached process-wide)."""
        cfg = self.config  # type: DeepLsdConfig  # type: ignore[assignment]
        if self._net is None or self._net_weights != cfg.weights:
            self._net = load_model(cfg.weights)[0]
            self._net_weights = cfg.weights
        return self._net

    def configure(self, config: ConfigBase) -> None:
        """Swap in a new config; new weights are loaded first, so a bad file leaves the old config in place.

        Raises:
            TypeError: not a :class:`DeepLsdConfig`.
            CheckpointError: the new ``weights`` cannot be loaded.
        """
        if isinstance(config, DeepLsdConfig) and config.weights != self._net_weights:
            net = load_model(config.weights)[0]
            super().configure(config)
            self._net, self._net_weights = net, config.weights
            return
        super().configure(config)

    def warmup(self, shape: Tuple[int, int] = (264, 640)) -> None:
        """Load the weights and run once on a blank frame of ``shape`` (the first call is slower)."""
        self.predict_fields(np.zeros(shape, np.uint8))

    def predict_fields(self, gray: np.ndarray) -> LineFields:
        """Run the network on ``(H, W) uint8`` gray (the slow half; safe to call from a worker thread).

        Raises:
            ValueError: not a uint8 mono or BGR image.
            CheckpointError: the weights cannot be loaded.
        """
        gray = as_gray(gray)
        torch = _torch()
        cfg = self.config  # type: DeepLsdConfig  # type: ignore[assignment]
        if cfg.num_threads > 0 and torch.get_num_threads() != cfg.num_threads:
            torch.set_num_threads(int(cfg.num_threads))
        w, h = net_size(gray.shape, cfg.input_scale)
        # The original REU input (bright paint only) or the grey ROI's texture (ours, the bundled model's training).
        src = gray if cfg.paint_mask_threshold <= 0 else paint_mask(gray, cfg.paint_mask_threshold,
                                                                   cfg.paint_mask_dilate_px)
        small = src if (w, h) == (src.shape[1], src.shape[0]) else cv2.resize(src, (w, h),
                                                                                interpolation=cv2.INTER_AREA)
        x = torch.from_numpy(np.ascontiguousarray(small, dtype=np.float32) / np.float32(255.0))[None, None]
        if cfg.flip_average:
            x = torch.cat([x, torch.flip(x, dims=[3])], dim=0)
        net = inference_net(self.net)
        with torch.inference_mode():
            _, df_t, ll_t = net(x)
        df = df_t.numpy()
        ll = ll_t.numpy()
        if cfg.flip_average:
            # Mirror-averaged fields make the detector left/right symmetric (convolutions are not);
            # a mirrored direction is pi - theta, averaged as doubled-angle vectors (pi-periodic).
            df = 0.5 * (df[0] + df[1, :, ::-1])
            t0, t1 = ll[0].astype(np.float64), math.pi - ll[1, :, ::-1].astype(np.float64)
            ll = np.mod(0.5 * np.arctan2(np.sin(2 * t0) + np.sin(2 * t1), np.cos(2 * t0) + np.cos(2 * t1)), math.pi)
        else:
            df, ll = df[0], ll[0]
        return LineFields(np.ascontiguousarray(df, np.float32), np.ascontiguousarray(ll, np.float32),
                          (int(gray.shape[0]), int(gray.shape[1])))

    def segments(self, fields: LineFields) -> np.ndarray:
        """All segments of the fields, ``(N, 4) float32`` in detector-input px (before the lane filters)."""
        cfg = self.config  # type: DeepLsdConfig  # type: ignore[assignment]
        sx, sy = fields.scale_xy
        cut_rows = []  # type: List[int]
        if cfg.cut_spacing_px > 0:
            # Cuts counted from the bottom row, where the lane lines matter most.
            rows = np.arange(fields.input_shape[0] - 1, -1, -float(cfg.cut_spacing_px))
            cut_rows = sorted({int(round((r + 0.5) / sy - 0.5)) for r in rows})
        segs = segments_from_fields(fields.df, fields.line_level, cfg.df_threshold_px, cut_rows,
                                    cfg.lsd_angle_tol_deg, cfg.lsd_density, cfg.inlier_df_px,
                                    cfg.inlier_angle_deg, cfg.inlier_ratio).astype(np.float64)
        if len(segs) == 0:
            return common.EMPTY_SEGMENTS
        segs[:, [0, 2]] = (segs[:, [0, 2]] + 0.5) * sx - 0.5
        segs[:, [1, 3]] = (segs[:, [1, 3]] + 0.5) * sy - 0.5
        return segs.astype(np.float32)

    def lane_filter(self, segs: np.ndarray, shape: Tuple[int, int],
                    image: Optional[np.ndarray] = None) -> np.ndarray:
        """The paper's mask, length and slope filters on input-px segments, and the paint filter.

        Args:
            segs: ``(N, 4) float32`` segments (detector-input px).
            shape: ``(H, W)`` of the detector input.
            image: the ``(H, W) uint8`` detector input; needed when ``paint_contrast > 0``.

        Raises:
            ValueError: ``paint_contrast > 0`` without ``image``, or an image of another shape.
        """
        cfg = self.config  # type: DeepLsdConfig  # type: ignore[assignment]
        if len(segs) and cfg.mask_enable:
            poly = (cfg.polygon() * np.array([shape[1] - 1, shape[0] - 1], np.float64)).astype(np.float32)
            mid = 0.5 * (segs[:, 0:2] + segs[:, 2:4])
            inside = np.array([cv2.pointPolygonTest(poly, (float(x), float(y)), False) >= 0 for x, y in mid],
                              bool)
            segs = segs[inside]
        segs = common.filter_segments(segs, cfg.min_length_px, cfg.min_abs_slope)
        if len(segs) and cfg.paint_contrast > 0.0:
            if image is None:
                raise ValueError("paint_contrast > 0 needs the detector input image")
            gray = as_gray(image)
            if gray.shape[:2] != tuple(shape):
                raise ValueError("image %s does not match the fields' input shape %s" % (gray.shape, shape))
            # The crest of a field ridge is known to about one field pixel: look that far around it.
            reach = int(math.ceil(1.0 / max(cfg.input_scale, 1e-3)))
            segs = paint_filter(segs, paint_image(gray, cfg.paint_window_px, reach), cfg.paint_contrast)
        return segs

    def lane_from_fields(self, fields: LineFields, image: Optional[np.ndarray] = None,
                         debug: bool = False) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        """Segments, filters, DBSCAN and the lane centre from the fields (the fast half).

        Args:
            fields: from :meth:`predict_fields`.
            image: the ``(H, W) uint8`` input, only for the debug image.
            debug: also return a BGR debug image ``(H, W_total, 3) uint8``.
        """
        cfg = self.config  # type: DeepLsdConfig  # type: ignore[assignment]
        h, w = fields.input_shape
        ref = np.zeros((h, w), np.uint8) if image is None else image
        all_segs = self.segments(fields)
        segs = self.lane_filter(all_segs, (h, w), image)
        pts = np.zeros((0, 2), np.float32)
        labels = np.zeros(0, np.int64)
        chosen = []  # type: List[np.ndarray]
        extension = cfg.extension_total()
        if len(segs) and extension > 1.0:
            segs = common.extend_segments(segs, extension, float("inf"))
        if len(segs):
            pts, seg_idx = common.sample_segments(segs, cfg.point_step_px)
            if extension > 1.0:
                # Extension reaches past the border (as the DBSCAN detector's segment points, these are dropped).
                inside = (pts[:, 0] >= 0) & (pts[:, 0] <= w - 1) & (pts[:, 1] >= 0) & (pts[:, 1] <= h - 1)
                pts, seg_idx = pts[inside], seg_idx[inside]
            if len(pts) > cfg.max_points:
                keep = np.linspace(0, len(pts) - 1, cfg.max_points).round().astype(np.int64)
                pts, seg_idx = pts[keep], seg_idx[keep]
            labels = _dbscan(pts, cfg.eps_px, cfg.min_samples)
            clusters = common.clusters_nearest_bottom(pts, labels, len(pts), cfg.min_cluster_points)
            chosen = join_line_clusters(clusters, cfg.same_line_px, 2)
        estimate = self._centre(chosen, ref)
        dbg = None
        if debug:
            dbg = self._debug(ref, fields, all_segs, segs, pts, labels, chosen, estimate)
        return estimate, dbg

    def _centre(self, chosen: List[np.ndarray], ref: np.ndarray) -> LaneEstimate:
        cfg = self.config  # type: DeepLsdConfig  # type: ignore[assignment]
        h, w = ref.shape[:2]
        if not chosen:
            return common.make_estimate(LaneStatus.NO_LINES, float("nan"), float("nan"), ref)
        fits = [common.fit_x_of_y(c) for c in chosen]
        lines = _cluster_lines(chosen, fits)
        cents = np.array([c.mean(axis=0) for c in chosen], np.float64)
        if len(chosen) >= 2:
            cy = float(cents[:, 1].mean())
            cx = float(cents[:, 0].mean())
            if cfg.centre_mode == "common_row" and all(f is not None for f in fits):
                cx = float(np.mean([m * cy + b for m, b in fits]))  # type: ignore[misc]
            return common.make_estimate(LaneStatus.TWO_LINES, cx, cy, ref, lines)
        x, y = float(cents[0, 0]), float(cents[0, 1])
        if cfg.one_line_target == "image_centre":
            # The original REU node: the middle row, the offset from the image centre away from the line's side
            # (its centroid left or right of the centre), wherever the line is.
            ty = float(h // 2)
            off = common.lane_offset_px(ty, h, w, cfg.offset_top_frac, cfg.offset_bottom_frac)
            tx = w / 2.0 - off if x >= w / 2.0 else w / 2.0 + off
            return common.make_estimate(LaneStatus.ONE_LINE, tx, ty, ref, lines)
        fit = fits[0]
        # In perspective a right line leans right toward the bottom (dx/dy > 0), a left line left.
        is_right = fit[0] > 0 if fit is not None and abs(fit[0]) > SIDE_SLOPE else x > (w - 1) / 2.0
        off = common.lane_offset_px(y, h, w, cfg.offset_top_frac, cfg.offset_bottom_frac)
        return common.make_estimate(LaneStatus.ONE_LINE, x - off if is_right else x + off, y, ref, lines)

    def _debug(self, ref: np.ndarray, fields: LineFields, all_segs: np.ndarray, segs: np.ndarray,
               pts: np.ndarray, labels: np.ndarray, chosen: List[np.ndarray], estimate: LaneEstimate) -> np.ndarray:
        canvas = common.debug_canvas(ref)
        common.draw_segments(canvas, all_segs, common.GREY, 1)
        common.draw_segments(canvas, segs, common.YELLOW, 2)
        if len(pts):
            common.draw_clusters(canvas, pts, labels, chosen)
        common.draw_target(canvas, estimate, self.name)
        heat = np.clip(255.0 * (1.0 - fields.df / 5.0), 0, 255).astype(np.uint8)
        heat = cv2.applyColorMap(cv2.resize(heat, (ref.shape[1], ref.shape[0]), interpolation=cv2.INTER_NEAREST),
                                 cv2.COLORMAP_JET)
        return common.side_by_side(canvas, heat)

    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        return self.lane_from_fields(self.predict_fields(image), image, debug)


def _dbscan(points: np.ndarray, eps: float, min_samples: int) -> np.ndarray:
    """DBSCAN labels ``(M,) int64`` (-1 = noise) of ``(M, 2)`` points (paper section VI-4).

    The labels are scikit-learn's ``DBSCAN(eps, min_samples).fit_predict`` (test
    ``test_dbscan_equals_scikit_learn``), about half its time (0.7 against 1.6 ms for 300 points: its
    input checks and estimator machinery were most of it).  Neighbours are the pairs within ``eps``
    (scipy's k-d tree), core points have at least ``min_samples`` neighbours, themselves included.
    scikit-learn grows the clusters from the core points in index order, so a cluster is a connected
    set of core points, numbered in the order of its lowest index, and a border point (not core, with a
    core neighbour) joins the lowest-numbered cluster among its core neighbours.
    """
    m = len(points)
    if m == 0:
        return np.zeros(0, np.int64)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    p = np.asarray(points, np.float64)
    pairs = cKDTree(p).query_pairs(float(eps), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    core = np.bincount(i, minlength=m) + np.bincount(j, minlength=m) + 1 >= int(min_samples)
    labels = np.full(m, -1, np.int64)
    core_idx = np.flatnonzero(core)
    if len(core_idx) == 0:
        return labels
    both = core[i] & core[j]
    graph = coo_matrix((np.ones(int(both.sum()), np.int8), (i[both], j[both])), shape=(m, m))
    comp = connected_components(graph, directed=False)[1][core_idx]
    _, first = np.unique(comp, return_index=True)  # core_idx ascends: each component's lowest core point
    rank = np.zeros(int(comp.max()) + 1, np.int64)
    rank[comp[np.sort(first)]] = np.arange(len(first))
    labels[core_idx] = rank[comp]
    to_i, to_j = core[j] & ~core[i], core[i] & ~core[j]  # border point i with core neighbour j, and j with i
    border = np.concatenate([i[to_i], j[to_j]])
    if len(border):
        none = np.iinfo(np.int64).max
        lowest = np.full(m, none, np.int64)
        np.minimum.at(lowest, border, np.concatenate([labels[j[to_i]], labels[i[to_j]]]))
        hit = lowest < none
        labels[hit] = lowest[hit]
    return labels


def _cluster_lines(chosen: Sequence[np.ndarray], fits: Sequence[Optional[Tuple[float, float]]]
                   ) -> Tuple[Tuple[float, float, float, float], ...]:
    """Each chosen cluster as its fitted line over its vertical extent (as the DBSCAN detector reports)."""
    out = []
    for pts, fit in zip(chosen, fits):
        y0, y1 = float(pts[:, 1].min()), float(pts[:, 1].max())
        if fit is None:  # a horizontal cluster: its x extent at its row
            out.append((float(pts[:, 0].min()), y0, float(pts[:, 0].max()), y0))
        else:
            out.append((fit[0] * y0 + fit[1], y0, fit[0] * y1 + fit[1], y1))
    return tuple(out)
