"""The Preprocessor (paper section V): raw camera frame -> white-line mask of the road ROI.

The paper's node applies a median blur, grayscale conversion, white-pixel
thresholding and a crop of the top of the frame, each step switchable and tuned
through dynamic_reconfigure; some detectors add a bird's-eye perspective warp
(section VI-B, LSRL) and Canny edges.  Here the steps run in this order:

1. **ROI crop** (``crop_*_frac``).  First, although the paper lists it last:
   a crop is a free numpy view, and every later step is local (a pixel's output
   depends only on a small neighbourhood), so cropping first gives the same
   result inside the ROI at a fraction of the cost.  The only difference is in
   the median blur's outermost ``blur_kernel // 2`` rows/columns of the ROI,
   which see replicated ROI pixels instead of the pixels just outside it.
2. **Median blur** (``blur_*``): removes speckle noise while keeping edges.
3. **Grayscale** (``grayscale_enable``).
4. **Marking extraction** (``threshold_*``, ``adaptive_*``), one of two modes:

   * ``fixed`` (the paper): ``cv2.inRange`` with a lower AND an upper bound,
     both inclusive; on a colour image (grayscale off) a pixel is white when
     all three channels are within the bounds.  One global level cannot serve
     every light: on an overcast frame the paint sits at grey ~150 on a road at
     ~120 and a threshold of 180 leaves an empty mask, while on sunlit concrete
     the whole road passes it.
   * ``adaptive`` (the default): a pixel is paint when it is brighter than the
     road on BOTH sides of it, a line width away, by a contrast margin
     (:func:`contrast_mask`).  This is the symmetric local threshold that Veit
     et al. (*Evaluation of road marking feature extraction*, ITSC 2008) found
     among the best road-marking extractors.  The road on each side is the
     horizontal mean over a window one line width wide; the distance and the
     window follow the expected paint width, which perspective makes grow
     linearly from the ROI's top row to its bottom row (``adaptive_width_*``,
     stepped over ``adaptive_bands`` bands).  Requiring both sides keeps
     shadow edges out (a step edge is darker on one side only) and rejects
     wide bright areas (sky, a white car, sun glare: bright on both sides);
     the margin is the larger of an absolute floor (``adaptive_contrast_min``:
     asphalt grain is not paint) and a fraction of the road's brightness
     (``adaptive_contrast_frac``: concrete at 190 needs more than asphalt at
     40).  On colour input the intensity is the grey level plus
     ``adaptive_yellow_gain`` times the yellowness ``min(R, G) - B``, so
     yellow paint stands out even where its grey level equals the concrete's.
     The grayscale switch does not apply in this mode (the colour cue needs
     the colour ROI).
5. **Polygon mask** (``mask_*``): zero everything outside a polygon.
6. **Perspective warp** (``warp_*``): the source quad onto a rectangle of the
   ROI's size (bird's-eye view).
7. **Canny** (``canny_*``).

Variants (``preprocessor_mode``, the REU code's ``preprocessor`` launch argument; one dispatch at the top
of :meth:`Preprocessor.process`, each variant a function of its own):

* ``generic`` (the default): the steps above.
* ``easy_birdseye``: steps 1-4 and 7 of the generic pipeline, with a bird's-eye *squeeze* in place of the
  polygon mask and the quad warp: the ROI's top and bottom edges are pulled inward by
  ``squeeze_factor_top`` / ``squeeze_factor_bottom`` of its width on each side (:func:`squeeze_matrix`).
* ``crop_only``: the ROI in grayscale (:func:`crop_only`).
* ``passthrough``: the whole frame in grayscale (:func:`passthrough`), for detectors that crop and
  threshold themselves.  The bus is mono8, so a colour frame is converted.

The output is always ``(h, w) uint8`` mono8: if both grayscale and threshold are
off, the colour ROI is still converted to grey before the mask (downstream
detectors read one channel).  Everything that depends only on the config and
the input size (ROI bounds, polygon mask, warp matrix) is computed once and
cached per input size.

Cost (``lanefollow bench-preprocess``, 640x480, a shared 2-core dev machine):
about 0.8 ms p50 with the fixed threshold, of which about 0.7 ms is the 5x5 median
blur of the three colour channels; about 1.1 ms with the warp and Canny on.
The adaptive extraction adds a few vectorised passes per band (see the README's table).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import cv2
import numpy as np

from lane_following.params import ConfigBase, ConfigError, cfg_field

__all__ = [
    "OPENCV_THREADS",
    "THRESHOLD_MODES",
    "PREPROCESSOR_MODES",
    "PreprocessConfig",
    "PreprocessError",
    "PreprocessResult",
    "Preprocessor",
    "contrast_lut",
    "crop_only",
    "passthrough",
    "squeeze_matrix",
    "contrast_mask",
    "keep_elongated",
    "paint_bands",
    "paint_intensity",
    "parse_points",
    "roi_bounds",
]

Roi = Tuple[int, int, int, int]  # x0, y0, x1, y1 (px, exclusive ends) in the input frame

_MIN_AREA_FRAC = 1e-4  # a polygon/quad smaller than this fraction of the ROI is degenerate
_MAX_CACHED_SIZES = 8  # input sizes whose masks/matrices are kept (a node sees one size)
THRESHOLD_MODES = ("adaptive", "fixed")
PREPROCESSOR_MODES = ("generic", "easy_birdseye", "crop_only", "passthrough")
# OpenCV threads the preprocessor node uses: every call here works on a band of a few dozen rows, where
# handing work to a pool costs more than it saves (measured 1.4 ms p50 with 1 thread, 2.8 ms with 2 on
# 2 cores), and the detector and controller need the other core.
OPENCV_THREADS = 1
_ELONGATION_BLOCK_PX = 2  # block size (px) at which keep_elongated labels the regions


class PreprocessError(ValueError):
    """An input image the Preprocessor cannot process (wrong type, shape, dtype, or a ROI under 2 px)."""


@dataclass(frozen=True)
class PreprocessConfig(ConfigBase):
    """Parameters of the Preprocessor; mirrors ``cfg/Preprocessor.cfg`` (names, types, defaults, ranges).

    Fractions are of the input image (``crop_*``) or of the ROI (``mask_polygon``,
    ``warp_src``, ``warp_dst_margin_frac``); a point (fx, fy) of the ROI sits at
    pixel (fx * (w - 1), fy * (h - 1)), so 1.0 is the last row/column.
    """

    CFG = "Preprocessor"

    preprocessor_mode: str = cfg_field("generic")
    squeeze_factor_top: float = cfg_field(0.0, 0.0, 0.45)
    squeeze_factor_bottom: float = cfg_field(0.35, 0.0, 0.45)
    crop_top_frac: float = cfg_field(0.45, 0.0, 1.0)
    crop_bottom_frac: float = cfg_field(1.0, 0.0, 1.0)
    crop_left_frac: float = cfg_field(0.0, 0.0, 1.0)
    crop_right_frac: float = cfg_field(1.0, 0.0, 1.0)
    blur_enable: bool = cfg_field(True)
    blur_kernel: int = cfg_field(5, 1, 31)
    grayscale_enable: bool = cfg_field(True)
    threshold_enable: bool = cfg_field(True)
    threshold_mode: str = cfg_field("adaptive")
    threshold_lower: int = cfg_field(180, 0, 255)
    threshold_upper: int = cfg_field(255, 0, 255)
    adaptive_contrast_min: int = cfg_field(12, 1, 255)
    adaptive_contrast_frac: float = cfg_field(0.08, 0.0, 1.0)
    adaptive_width_top_frac: float = cfg_field(0.03, 0.002, 0.25)
    adaptive_width_bottom_frac: float = cfg_field(0.06, 0.002, 0.25)
    adaptive_bands: int = cfg_field(6, 1, 32)
    adaptive_yellow_gain: float = cfg_field(1.0, 0.0, 4.0)
    adaptive_yellow_offset: int = cfg_field(40, 0, 255)
    adaptive_ridge_ratio: float = cfg_field(0.6, 0.0, 1.0)
    adaptive_min_elongation: float = cfg_field(5.0, 0.0, 50.0)
    adaptive_strong_factor: float = cfg_field(2.5, 0.0, 20.0)
    mask_enable: bool = cfg_field(False)
    mask_polygon: str = cfg_field("0.0,1.0;0.35,0.0;0.65,0.0;1.0,1.0")
    warp_enable: bool = cfg_field(False)
    warp_src: str = cfg_field("0.35,0.0;0.65,0.0;1.0,1.0;0.0,1.0")
    warp_dst_margin_frac: float = cfg_field(0.25, 0.0, 0.45)
    canny_enable: bool = cfg_field(False)
    canny_low: int = cfg_field(50, 0, 1000)
    canny_high: int = cfg_field(150, 0, 1000)
    debug_overlay: bool = cfg_field(True)

    def check(self) -> None:
        if self.preprocessor_mode not in PREPROCESSOR_MODES:
            raise ConfigError("preprocessor_mode must be one of %s, got %r" % (", ".join(PREPROCESSOR_MODES),
                                                                             self.preprocessor_mode))
        if self.crop_top_frac >= self.crop_bottom_frac:
            raise ConfigError("crop_top_frac (%g) must be < crop_bottom_frac (%g)"
                              % (self.crop_top_frac, self.crop_bottom_frac))
        if self.crop_left_frac >= self.crop_right_frac:
            raise ConfigError("crop_left_frac (%g) must be < crop_right_frac (%g)"
                              % (self.crop_left_frac, self.crop_right_frac))
        if self.threshold_mode not in THRESHOLD_MODES:
            raise ConfigError("threshold_mode must be one of %s, got %r" % (", ".join(THRESHOLD_MODES),
                                                                          self.threshold_mode))
        if self.blur_kernel % 2 == 0:
            raise ConfigError("blur_kernel must be odd, got %d" % self.blur_kernel)
        if self.threshold_lower > self.threshold_upper:
            raise ConfigError("threshold_lower (%d) must be <= threshold_upper (%d)"
                              % (self.threshold_lower, self.threshold_upper))
        if self.canny_low > self.canny_high:
            raise ConfigError("canny_low (%d) must be <= canny_high (%d)" % (self.canny_low, self.canny_high))
        polygon = parse_points(self.mask_polygon, "mask_polygon")
        if len(polygon) < 3:
            raise ConfigError("mask_polygon needs at least 3 points, got %d" % len(polygon))
        if abs(_signed_area(polygon)) < _MIN_AREA_FRAC:
            raise ConfigError("mask_polygon %r is degenerate (zero area)" % self.mask_polygon)
        quad = parse_points(self.warp_src, "warp_src")
        if len(quad) != 4:
            raise ConfigError("warp_src needs exactly 4 points (top-left, top-right, bottom-right, bottom-left), "
                              "got %d" % len(quad))
        _check_quad(quad)

    @property
    def polygon_points(self) -> List[Tuple[float, float]]:
        """``mask_polygon`` parsed: [(fx, fy), ...] in fractions of the ROI."""
        return parse_points(self.mask_polygon, "mask_polygon")

    @property
    def warp_points(self) -> List[Tuple[float, float]]:
        """``warp_src`` parsed: [TL, TR, BR, BL] as (fx, fy) fractions of the ROI."""
        return parse_points(self.warp_src, "warp_src")


def parse_points(text: str, name: str = "points") -> List[Tuple[float, float]]:
    """Parse ``"x,y;x,y;..."`` (fractions in [0, 1]) into a list of (x, y).

    Raises:
        ConfigError: not that syntax, a non-finite number, or a value outside [0, 1].
    """
    points = []
    for i, item in enumerate(str(text).strip().rstrip(";").split(";")):
        parts = item.split(",")
        if len(parts) != 2:
            raise ConfigError("%s: point %d %r is not 'x,y' (expected 'x,y;x,y;...')" % (name, i + 1, item.strip()))
        try:
            x, y = float(parts[0]), float(parts[1])
        except ValueError:
            raise ConfigError("%s: point %d %r is not two numbers" % (name, i + 1, item.strip())) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError("%s: point %d %r is not finite" % (name, i + 1, item.strip()))
        if not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
            raise ConfigError("%s: point %d (%g, %g) is outside [0, 1] (fractions of the ROI)" % (name, i + 1, x, y))
        points.append((x, y))
    return points


def _signed_area(points: List[Tuple[float, float]]) -> float:
    """Shoelace area; > 0 for clockwise-on-screen order (image y points down)."""
    total = 0.0
    for (x0, y0), (x1, y1) in zip(points, points[1:] + points[:1]):
        total += x0 * y1 - x1 * y0
    return 0.5 * total


def _check_quad(quad: List[Tuple[float, float]]) -> None:
    """A warp source must be a convex quad in TL, TR, BR, BL order (clockwise on screen)."""
    crosses = []
    for i in range(4):
        (ax, ay), (bx, by), (cx, cy) = quad[i], quad[(i + 1) % 4], quad[(i + 2) % 4]
        crosses.append((bx - ax) * (cy - by) - (by - ay) * (cx - bx))
    area = _signed_area(quad)
    if abs(area) < _MIN_AREA_FRAC or any(abs(c) < 1e-9 for c in crosses):
        raise ConfigError("warp_src %s is degenerate (three points in a line or zero area)" % quad)
    if not (all(c > 0 for c in crosses) or all(c < 0 for c in crosses)):
        raise ConfigError("warp_src %s is not a convex quad" % quad)
    if area < 0:
        raise ConfigError("warp_src %s must be ordered top-left, top-right, bottom-right, bottom-left" % quad)


def roi_bounds(height: int, width: int, config: PreprocessConfig) -> Roi:
    """The ROI ``(x0, y0, x1, y1)`` (px, exclusive ends) of a ``height`` x ``width`` frame.

    Raises:
        PreprocessError: the ROI would be under 2 px high or wide.
    """
    y0 = int(round(config.crop_top_frac * height))
    y1 = int(round(config.crop_bottom_frac * height))
    x0 = int(round(config.crop_left_frac * width))
    x1 = int(round(config.crop_right_frac * width))
    if y1 - y0 < 2 or x1 - x0 < 2:
        raise PreprocessError("ROI %dx%d px of a %dx%d frame is degenerate (need >= 2x2; crop_*_frac too tight)"
                              % (x1 - x0, y1 - y0, width, height))
    return x0, y0, x1, y1


@dataclass(frozen=True, eq=False)  # holds arrays: equality would be ambiguous
class PreprocessResult:
    """One preprocessed frame.

    Attributes:
        image: ``(h, w) uint8`` mono8, the processed ROI (0/255 after the threshold or Canny).
        roi: ``(x0, y0, x1, y1)`` px in the input frame (exclusive ends); ``image`` covers it
            (after a warp, in bird's-eye coordinates of the same size).
        debug: ``(H, W, 3) uint8`` BGR overlay on the input (ROI box, mask polygon, warp quad,
            white pixels tinted red), or None when not requested.
        warp_matrix: ``(3, 3) float64`` perspective matrix from ROI pixels to ``image`` pixels,
            None when the warp is off.
    """

    image: np.ndarray
    roi: Roi
    debug: Optional[np.ndarray] = None
    warp_matrix: Optional[np.ndarray] = None


Band = Tuple[int, int, int, int]  # row0, row1 (exclusive) of the ROI; distance to the road samples, window (px)


def paint_bands(height: int, width: int, width_top_frac: float, width_bottom_frac: float, bands: int
                ) -> List[Band]:
    """Split an ROI of ``height`` x ``width`` px into horizontal bands with their road-sampling geometry.

    The widest expected paint line at a band's middle row is interpolated linearly between the top
    and bottom rows (on a flat road the width in pixels of a ground stripe is proportional to the
    row's distance below the horizon, so linear in the row).  A pixel anywhere on a line up to that
    wide must see road on both sides: the road samples sit ``distance = width + 1`` px away and
    average a window of ``max(3, distance)`` px (odd).

    Returns:
        ``[(row0, row1, distance_px, window_px), ...]`` covering every row once, top to bottom.
    """
    n = max(1, min(int(bands), height))
    edges = np.linspace(0, height, n + 1).round().astype(int)
    out = []
    for r0, r1 in zip(edges[:-1], edges[1:]):
        if r1 <= r0:
            continue
        t = 0.5 * (r0 + r1 - 1) / max(height - 1, 1)
        line_px = (width_top_frac + (width_bottom_frac - width_top_frac) * t) * width
        distance = int(round(line_px)) + 1
        window = max(3, distance | 1)
        out.append((int(r0), int(r1), distance, window))
    return out


def contrast_lut(contrast_min: int, contrast_frac: float) -> np.ndarray:
    """``(256,) uint8``: the contrast a pixel needs over road of brightness v, ``max(min, ceil(frac * v))``."""
    v = np.arange(256, dtype=np.float64)
    need = np.maximum(float(contrast_min), np.ceil(contrast_frac * v - 1e-9))
    return np.clip(need, 1, 255).astype(np.uint8)


@functools.lru_cache(maxsize=64)
def _row_kernel(width: int) -> np.ndarray:
    """A ``1 x width`` structuring element (one row); cached (read-only), one per band width."""
    kernel = np.ones((1, max(1, int(width))), np.uint8)
    kernel.flags.writeable = False
    return kernel


def paint_intensity(roi: np.ndarray, yellow_gain: float, yellow_offset: int = 0) -> np.ndarray:
    """``(h, w) uint8`` the intensity the adaptive extraction compares: grey + gain * yellowness.

    Yellowness is ``min(R, G) - B - offset`` (saturated at 0): ``min(R, G) - B`` is about 100-150 on
    yellow paint, 0 on white paint and grey road, 20-60 on dry grass, sand and warm-lit concrete (the
    offset removes those), so white paint keeps its grey level and yellow paint gains contrast on concrete.

    Args:
        roi: ``(h, w, 3) uint8`` BGR or ``(h, w) uint8`` grey (returned as is).
        yellow_gain: weight of the yellowness (0 = grey only).
        yellow_offset: yellowness (grey levels) that counts as none.
    """
    if roi.ndim == 2:
        return roi
    gray = cv2.cvtColor(roi, cv2.COLOR_BGR2GRAY)
    if yellow_gain <= 0.0:
        return gray
    b, g, r = cv2.split(roi)
    yellow = cv2.subtract(cv2.min(g, r), b)
    if yellow_offset > 0:
        yellow = cv2.subtract(yellow, int(yellow_offset))
    return cv2.addWeighted(gray, 1.0, yellow, float(yellow_gain), 0.0)


def contrast_mask(intensity: np.ndarray, bands: List[Band], lut: np.ndarray, ridge_ratio: float = 0.0,
                  strong_factor: float = 0.0) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Symmetric local threshold: 255 where a pixel is brighter than the road on both sides by the margin.

    For each band, the road left and right of pixel x is the mean of ``window`` px ending (starting)
    ``distance`` px from x; the pixel is paint when ``min(I - left, I - right) >= lut[max(left, right)]``
    and, with ``ridge_ratio`` > 0, at least ``ridge_ratio`` times the same contrast against the road
    ``2 * distance`` away; and it must exceed the margin against the road ``2 * distance`` away on at
    least one side (a strip of road between two dark seams is bright against the seams only).  The road
    samples are taken after a one-row closing one line width wide, which fills dark seams and cracks;
    beyond the ROI's left/right edges the road is the band's median road.  Every step is an OpenCV call
    on whole bands (saturating uint8 arithmetic), none per pixel.

    Args:
        intensity: ``(h, w) uint8``.
        bands: from :func:`paint_bands` for this size.
        lut: from :func:`contrast_lut`.
        ridge_ratio: 0-1, the plateau test (0 = off).
        strong_factor: also mark where the contrast is at least this multiple of ``lut[0]`` (the absolute
            floor of the margin; 0 = no).

    Returns:
        ``(mask, strong)``: ``(h, w) uint8`` 0/255 each; ``strong`` (None when ``strong_factor`` is 0) is
        the paint whose contrast reaches ``strong_factor`` times the floor ``lut[0]``.
    """
    h, w = intensity.shape
    # The road samples of every band go into whole-ROI planes (left, right and the two far ones); the
    # comparisons then run once on the whole ROI rather than band by band (a dozen OpenCV calls a band).
    planes = np.empty((4, h, w), np.uint8)
    left, right, far_left, far_right = planes
    for r0, r1, distance, window in bands:
        band = intensity[r0:r1]
        # The road is sampled after a closing one line width wide: dark seams, cracks and tar lines as
        # narrow as paint are filled first, so the plain road between two of them is not brighter than
        # "the road" (a shadow is wider and stays).
        closed = cv2.morphologyEx(band, cv2.MORPH_CLOSE, _row_kernel(distance))
        road = cv2.blur(closed, (window, 1), borderType=cv2.BORDER_REPLICATE)
        shift = distance + window // 2
        far = 2 * distance + window // 2
        # Outside the ROI the road is the band's typical road (the median of its road samples): a line
        # running out of the image at its left or right edge is still paint there, a sunlit gap between
        # a shadow and the edge (as bright as the typical road) is not.
        level = _median_u8(road[::4, ::8])
        padded = cv2.copyMakeBorder(road, 0, 0, far, far, cv2.BORDER_CONSTANT, value=level)
        left[r0:r1] = padded[:, far - shift:far - shift + w]
        right[r0:r1] = padded[:, far + shift:far + shift + w]
        far_left[r0:r1] = padded[:, :w]
        far_right[r0:r1] = padded[:, 2 * far:]
    contrast = cv2.min(cv2.subtract(intensity, left), cv2.subtract(intensity, right))
    need = cv2.LUT(cv2.max(left, right), lut)
    strong = None
    if strong_factor > 0.0:
        strong_level = max(0, min(255, int(math.ceil(strong_factor * int(lut[0])))) - 1)  # threshold() is '>'
        strong = cv2.threshold(contrast, strong_level, 255, cv2.THRESH_BINARY)[1]
    far_left = cv2.subtract(intensity, far_left)
    far_right = cv2.subtract(intensity, far_right)
    if ridge_ratio > 0.0:
        # Paint is a plateau: the road two line widths away is no darker than one width away.  On
        # a smooth bright ridge (glare, a reflection) the contrast keeps growing with the distance.
        need = cv2.max(need, cv2.convertScaleAbs(cv2.min(far_left, far_right), alpha=ridge_ratio))
    mask = cv2.compare(contrast, need, cv2.CMP_GE)
    # And paint is brighter than the road beyond it on at least one side: a strip of plain road
    # between two dark seams or cracks is bright only against the seams.
    out = cv2.bitwise_and(mask, cv2.compare(cv2.max(far_left, far_right), need, cv2.CMP_GE))
    if strong is not None:
        strong = cv2.bitwise_and(strong, out)
    return out, strong


def _median_u8(sample: np.ndarray) -> float:
    """``float(np.median(sample))`` of a small uint8 array, without ``np.median``'s overhead (~15 us)."""
    flat = sample.ravel()
    n = flat.size
    if n == 0:
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(flat, k)[k])
    part = np.partition(flat, (k - 1, k))
    return 0.5 * (float(part[k - 1]) + float(part[k]))


def keep_elongated(mask: np.ndarray, min_elongation: float, strong: Optional[np.ndarray] = None) -> np.ndarray:
    """Drop the connected regions of ``mask`` that are not long and thin (nor clearly paint).

    A region's elongation is ``sqrt(l1 / l2)`` of the eigenvalues of its pixel covariance: a stripe's
    length over its width at any angle (a rectangle L x w gives L / w), about 1-2 for a round or
    ragged blob.  Regions below ``min_elongation`` are dropped, unless they are long anyway (a major
    axis of at least half the mask's height: a wide line or a line with a blob attached is still a
    line), or most of their pixels are in ``strong`` (clear paint, for example a dash cut short by the
    image border).  Asphalt texture, stains and patches as bright as faded paint make faint blobs; lane
    paint is long, or bright.

    Args:
        mask: ``(h, w) uint8`` 0/255.
        min_elongation: the least length/width ratio kept (0 keeps every region).
        strong: ``(h, w) uint8`` 0/255 pixels of high contrast, or None.

    Returns:
        ``(h, w) uint8`` 0/255 (``mask`` itself when nothing is dropped).
    """
    if min_elongation <= 0.0:
        return mask
    h, w = mask.shape
    # The regions are measured on 2x2 blocks (a block is set when any of its pixels is): the ratio does
    # not depend on the scale, and labelling every pixel would cost as much as the extraction itself.
    f = _ELONGATION_BLOCK_PX if min(h, w) >= 4 * _ELONGATION_BLOCK_PX else 1
    small = cv2.resize(mask, (-(-w // f), -(-h // f)), interpolation=cv2.INTER_AREA) if f > 1 else mask
    n, labels = cv2.connectedComponents(small, connectivity=8, ltype=cv2.CV_16U)
    if n <= 1:
        return mask
    points = cv2.findNonZero(small).reshape(-1, 2)  # several times faster than np.nonzero
    xs, ys = points[:, 0], points[:, 1]
    lab = labels[ys, xs].astype(np.intp)
    count = np.bincount(lab, minlength=n).astype(np.float64)
    count[0] = 1.0
    xs_f, ys_f = xs.astype(np.float64), ys.astype(np.float64)
    mx = np.bincount(lab, xs_f, n) / count
    my = np.bincount(lab, ys_f, n) / count
    # 1/12 px^2: the spread of one block itself, so a 1-block-wide line has a finite width.
    cxx = np.bincount(lab, xs_f * xs_f, n) / count - mx * mx + 1.0 / 12.0
    cyy = np.bincount(lab, ys_f * ys_f, n) / count - my * my + 1.0 / 12.0
    cxy = np.bincount(lab, xs_f * ys_f, n) / count - mx * my
    half_tr = 0.5 * (cxx + cyy)
    root = np.sqrt(np.maximum(0.25 * (cxx - cyy) ** 2 + cxy * cxy, 0.0))
    l1, l2 = half_tr + root, np.maximum(half_tr - root, 1e-9)
    long_enough = 4.0 * np.sqrt(l1) >= 0.5 * small.shape[0]  # major axis length of a uniform stripe: sqrt(12 l1)
    keep = (l1 >= min_elongation * min_elongation * l2) | long_enough
    if strong is not None:
        strong_small = cv2.resize(strong, (small.shape[1], small.shape[0]), interpolation=cv2.INTER_AREA) \
            if f > 1 else strong
        keep |= np.bincount(lab, strong_small[ys, xs] >= 128, n) >= 0.5 * count
    if keep[1:].all():
        return mask
    keep[0] = False  # the background
    table = np.where(keep, np.uint8(255), np.uint8(0))
    if n <= 256:  # the usual case: an 8-bit look-up table is several times faster than a gather
        kept = cv2.LUT(labels.astype(np.uint8), np.pad(table, (0, 256 - n)))
    else:
        kept = table[labels]
    if f > 1:
        # Back to full size: pyrUp smooths, so any non-zero covers a kept block (and at most a pixel
        # beyond it, which the AND with the mask confines to paint pixels); cheaper than a nearest resize.
        up = cv2.pyrUp(kept)[:h, :w]
        kept = cv2.threshold(up, 0, 255, cv2.THRESH_BINARY)[1]
    return cv2.bitwise_and(mask, kept)


@dataclass(frozen=True, eq=False)
class _SizeCache:
    roi: Roi
    mask: Optional[np.ndarray]  # (h, w) uint8 0/255
    polygon_px: np.ndarray  # (N, 2) int32, ROI px
    warp_matrix: Optional[np.ndarray]  # (3, 3) float64
    quad_px: np.ndarray  # (4, 2) float32, ROI px
    bands: List[Band]  # adaptive extraction geometry (empty in fixed mode)


class Preprocessor:
    """Paper section V preprocessing with cached per-size geometry.

    A Preprocessor is immutable in its config; a reconfigure builds a new one
    (cheap: the caches fill on the first frame of each size).

    Args:
        config: the parameters (default: the cfg defaults).
    """

    def __init__(self, config: Optional[PreprocessConfig] = None) -> None:
        self._config = config if config is not None else PreprocessConfig()
        self._polygon = self._config.polygon_points
        self._quad = self._config.warp_points
        self._cache: Dict[Tuple[int, int], _SizeCache] = {}
        self._lut = contrast_lut(self._config.adaptive_contrast_min, self._config.adaptive_contrast_frac)
        self._inner = None  # type: Optional[Preprocessor]  # easy_birdseye: the generic steps it runs first
        self._squeeze_key = None  # type: Optional[Tuple[int, int]]
        self._squeeze = np.eye(3)

    @property
    def config(self) -> PreprocessConfig:
        return self._config

    def _geometry(self, height: int, width: int) -> _SizeCache:
        key = (height, width)
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        cfg = self._config
        roi = roi_bounds(height, width, cfg)
        w, h = roi[2] - roi[0], roi[3] - roi[1]
        scale = np.array([w - 1, h - 1], dtype=np.float64)
        polygon_px = np.round(np.asarray(self._polygon) * scale).astype(np.int32)
        mask = None
        if cfg.mask_enable:
            mask = np.zeros((h, w), dtype=np.uint8)
            cv2.fillPoly(mask, [polygon_px], 255)
        quad_px = (np.asarray(self._quad) * scale).astype(np.float32)
        matrix = None
        if cfg.warp_enable:
            left = cfg.warp_dst_margin_frac * (w - 1)
            right = (1.0 - cfg.warp_dst_margin_frac) * (w - 1)
            dst = np.array([[left, 0.0], [right, 0.0], [right, h - 1.0], [left, h - 1.0]], dtype=np.float32)
            matrix = cv2.getPerspectiveTransform(quad_px, dst)
        bands = []  # type: List[Band]
        if cfg.threshold_enable and cfg.threshold_mode == "adaptive":
            bands = paint_bands(h, w, cfg.adaptive_width_top_frac, cfg.adaptive_width_bottom_frac,
                                cfg.adaptive_bands)
        entry = _SizeCache(roi, mask, polygon_px, matrix, quad_px, bands)
        if len(self._cache) >= _MAX_CACHED_SIZES:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = entry
        return entry

    def crop_gray(self, image: np.ndarray) -> np.ndarray:
        """The ROI of ``image`` as ``(h, w) uint8`` grayscale, without blur or threshold.

        The input of detectors that must see texture (``LaneDetector.INPUT == "gray"``, DeepLSD), in the
        same pixel frame as :meth:`process`'s output when no warp is configured.
        """
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim not in (2, 3):
            raise PreprocessError("expected a (H, W) or (H, W, 3) uint8 frame, got %s %s" % (image.dtype, image.shape))
        if self.config.preprocessor_mode == "passthrough":
            x0, y0, x1, y1 = 0, 0, image.shape[1], image.shape[0]
        else:
            x0, y0, x1, y1 = roi_bounds(image.shape[0], image.shape[1], self.config)
        roi = image[y0:y1, x0:x1]
        if roi.ndim == 3:
            return cv2.cvtColor(roi, cv2.COLOR_BGR2GRAY)
        return roi.copy()

    def process(self, image: np.ndarray, debug: bool = False) -> PreprocessResult:
        """Run the enabled steps on one frame (never modifies ``image``).

        Args:
            image: ``(H, W, 3) uint8`` BGR or ``(H, W) uint8`` mono.
            debug: also return the debug overlay (costs a full-frame copy).

        Returns:
            A :class:`PreprocessResult`.

        Raises:
            PreprocessError: not a uint8 (H, W) / (H, W, 3) array, or a ROI under 2 px.
        """
        _check_image(image)
        cfg = self._config
        if cfg.preprocessor_mode != "generic":
            return self._variant(image, debug)
        geo = self._geometry(image.shape[0], image.shape[1])
        x0, y0, x1, y1 = geo.roi
        out = image[y0:y1, x0:x1]  # a view: every step below writes a new array
        adaptive = cfg.threshold_enable and cfg.threshold_mode == "adaptive"
        if adaptive:
            # The median runs on the one intensity channel: a third of the cost of the colour median.
            out = paint_intensity(out, cfg.adaptive_yellow_gain, cfg.adaptive_yellow_offset)
            if cfg.blur_enable and cfg.blur_kernel > 1:
                out = cv2.medianBlur(out, cfg.blur_kernel)
            out, strong = contrast_mask(out, geo.bands, self._lut, cfg.adaptive_ridge_ratio,
                                        cfg.adaptive_strong_factor if cfg.adaptive_min_elongation > 0.0 else 0.0)
            out = keep_elongated(out, cfg.adaptive_min_elongation, strong)
        elif cfg.blur_enable and cfg.blur_kernel > 1:
            out = cv2.medianBlur(out, cfg.blur_kernel)
        if not adaptive and out.ndim == 3 and (cfg.grayscale_enable or not cfg.threshold_enable):
            out = cv2.cvtColor(out, cv2.COLOR_BGR2GRAY)
        if cfg.threshold_enable and not adaptive:
            lo, hi = cfg.threshold_lower, cfg.threshold_upper
            if out.ndim == 3:
                out = cv2.inRange(out, (lo, lo, lo), (hi, hi, hi))
            else:
                out = cv2.inRange(out, lo, hi)
        pre_warp = out
        if geo.mask is not None:
            out = cv2.bitwise_and(out, geo.mask)
            pre_warp = out
        if geo.warp_matrix is not None:
            # Nearest keeps a thresholded image strictly 0/255; a grey image gets bilinear.
            flags = cv2.INTER_NEAREST if cfg.threshold_enable else cv2.INTER_LINEAR
            out = cv2.warpPerspective(out, geo.warp_matrix, (x1 - x0, y1 - y0), flags=flags,
                                      borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        if cfg.canny_enable:
            out = cv2.Canny(out, cfg.canny_low, cfg.canny_high)
        if out is image or np.shares_memory(out, image):
            out = out.copy()  # every step off: never hand out a view of the caller's frame
        out = np.ascontiguousarray(out)
        dbg = self._debug(image, geo, pre_warp) if debug else None
        return PreprocessResult(image=out, roi=geo.roi, debug=dbg, warp_matrix=geo.warp_matrix)

    def _variant(self, image: np.ndarray, debug: bool) -> PreprocessResult:
        """The non-generic variants (``preprocessor_mode``), see the module docstring."""
        cfg = self._config
        if cfg.preprocessor_mode == "passthrough":
            out = passthrough(image)
            roi = (0, 0, image.shape[1], image.shape[0])
            return PreprocessResult(image=out, roi=roi, debug=_variant_debug(image, roi) if debug else None)
        if cfg.preprocessor_mode == "crop_only":
            roi = roi_bounds(image.shape[0], image.shape[1], cfg)
            out = crop_only(image, roi)
            return PreprocessResult(image=out, roi=roi, debug=_variant_debug(image, roi) if debug else None)
        return self._easy_birdseye(image, debug)

    def _easy_birdseye(self, image: np.ndarray, debug: bool) -> PreprocessResult:
        """Generic crop, blur, grayscale and extraction; then the squeeze warp; then Canny if on."""
        cfg = self._config
        if self._inner is None:
            import dataclasses

            self._inner = Preprocessor(dataclasses.replace(cfg, preprocessor_mode="generic", mask_enable=False,
                                                           warp_enable=False, canny_enable=False))
        base = self._inner.process(image, debug=debug)
        h, w = base.image.shape[:2]
        key = (h, w)
        if self._squeeze_key != key:
            self._squeeze = squeeze_matrix(h, w, cfg.squeeze_factor_top, cfg.squeeze_factor_bottom)
            self._squeeze_key = key
        flags = cv2.INTER_NEAREST if cfg.threshold_enable else cv2.INTER_LINEAR
        out = cv2.warpPerspective(base.image, self._squeeze, (w, h), flags=flags, borderMode=cv2.BORDER_CONSTANT,
                                  borderValue=0)
        if cfg.canny_enable:
            out = cv2.Canny(out, cfg.canny_low, cfg.canny_high)
        return PreprocessResult(image=np.ascontiguousarray(out), roi=base.roi, debug=base.debug,
                                warp_matrix=self._squeeze)

    def _debug(self, image: np.ndarray, geo: _SizeCache, pre_warp: np.ndarray) -> np.ndarray:
        """Input dimmed outside the ROI, white pixels of the ROI in red, ROI box green, mask yellow, quad magenta."""
        cfg = self._config
        x0, y0, x1, y1 = geo.roi
        bgr = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
        dim = (bgr >> 1).astype(np.uint8)
        dim[y0:y1, x0:x1] = bgr[y0:y1, x0:x1]
        if cfg.threshold_enable:
            roi = dim[y0:y1, x0:x1]
            roi[pre_warp > 0] = (0, 0, 255)
        offset = np.array([x0, y0], dtype=np.int32)
        cv2.rectangle(dim, (x0, y0), (x1 - 1, y1 - 1), (0, 255, 0), 1)
        if cfg.mask_enable:
            cv2.polylines(dim, [geo.polygon_px + offset], True, (0, 255, 255), 1)
        if cfg.warp_enable:
            quad = np.round(geo.quad_px).astype(np.int32) + offset
            cv2.polylines(dim, [quad], True, (255, 0, 255), 1)
        return dim


def squeeze_matrix(height: int, width: int, top: float, bottom: float) -> np.ndarray:
    """``(3, 3) float64`` perspective matrix of the easy bird's-eye squeeze of a ``height`` x ``width`` ROI.

    The ROI rectangle maps onto a trapezoid of the same size whose top corners are pulled inward by
    ``top * (width - 1)`` and bottom corners by ``bottom * (width - 1)`` on each side (``bottom > top``
    narrows the near road, which the perspective widens, so converging lane lines come out parallel).

    Args:
        top, bottom: squeeze fractions in ``[0, 0.5)``.
    """
    if not (0.0 <= top < 0.5 and 0.0 <= bottom < 0.5):
        raise PreprocessError("squeeze factors must lie in [0, 0.5), got top=%r bottom=%r" % (top, bottom))
    sx, sy = float(width - 1), float(height - 1)
    src = np.array([[0.0, 0.0], [sx, 0.0], [sx, sy], [0.0, sy]], np.float32)
    dst = np.array([[top * sx, 0.0], [(1.0 - top) * sx, 0.0], [(1.0 - bottom) * sx, sy], [bottom * sx, sy]],
                   np.float32)
    return cv2.getPerspectiveTransform(src, dst)


def crop_only(image: np.ndarray, roi: Roi) -> np.ndarray:
    """The ``roi`` of ``image`` as a new ``(h, w) uint8`` grayscale array (``crop_only`` variant)."""
    x0, y0, x1, y1 = roi
    out = image[y0:y1, x0:x1]
    if out.ndim == 3:
        return cv2.cvtColor(out, cv2.COLOR_BGR2GRAY)
    return np.ascontiguousarray(out).copy()


def passthrough(image: np.ndarray) -> np.ndarray:
    """The whole frame as a new ``(H, W) uint8`` grayscale array (``passthrough`` variant)."""
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image.copy()


def _variant_debug(image: np.ndarray, roi: Roi) -> np.ndarray:
    """Input dimmed outside ``roi``, the ROI box in green (crop_only, passthrough)."""
    x0, y0, x1, y1 = roi
    bgr = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    dim = (bgr >> 1).astype(np.uint8)
    dim[y0:y1, x0:x1] = bgr[y0:y1, x0:x1]
    cv2.rectangle(dim, (x0, y0), (x1 - 1, y1 - 1), (0, 255, 0), 1)
    return dim


def _check_image(image: np.ndarray) -> None:
    if not isinstance(image, np.ndarray):
        raise PreprocessError("Preprocessor needs a numpy array, got %s" % type(image).__name__)
    if image.dtype != np.uint8:
        raise PreprocessError("Preprocessor needs uint8 pixels, got %s" % image.dtype)
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise PreprocessError("Preprocessor needs an (H, W, 3) BGR or (H, W) mono image, got shape %s"
                              % (image.shape,))
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise PreprocessError("Preprocessor got an empty %s image" % (image.shape,))
