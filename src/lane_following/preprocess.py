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
4. **White threshold** (``threshold_*``): ``cv2.inRange`` with a lower AND an
   upper bound, both inclusive; on a colour image (grayscale off) a pixel is
   white when all three channels are within the bounds.
5. **Polygon mask** (``mask_*``): zero everything outside a polygon.
6. **Perspective warp** (``warp_*``): the source quad onto a rectangle of the
   ROI's size (bird's-eye view).
7. **Canny** (``canny_*``).

The output is always ``(h, w) uint8`` mono8: if both grayscale and threshold are
off, the colour ROI is still converted to grey before the mask (downstream
detectors read one channel).  Everything that depends only on the config and
the input size (ROI bounds, polygon mask, warp matrix) is computed once and
cached per input size.

Cost (``lanefollow bench-preprocess``, 640x480, a shared 2-core dev machine):
about 0.8 ms p50 with the defaults, of which about 0.7 ms is the 5x5 median
blur of the three colour channels; about 1.1 ms with the warp and Canny on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import cv2
import numpy as np

from lane_following.params import ConfigBase, ConfigError, cfg_field

__all__ = [
    "PreprocessConfig",
    "PreprocessError",
    "PreprocessResult",
    "Preprocessor",
    "parse_points",
    "roi_bounds",
]

Roi = Tuple[int, int, int, int]  # x0, y0, x1, y1 (px, exclusive ends) in the input frame

_MIN_AREA_FRAC = 1e-4  # a polygon/quad smaller than this fraction of the ROI is degenerate
_MAX_CACHED_SIZES = 8  # input sizes whose masks/matrices are kept (a node sees one size)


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

    crop_top_frac: float = cfg_field(0.45, 0.0, 1.0)
    crop_bottom_frac: float = cfg_field(1.0, 0.0, 1.0)
    crop_left_frac: float = cfg_field(0.0, 0.0, 1.0)
    crop_right_frac: float = cfg_field(1.0, 0.0, 1.0)
    blur_enable: bool = cfg_field(True)
    blur_kernel: int = cfg_field(5, 1, 31)
    grayscale_enable: bool = cfg_field(True)
    threshold_enable: bool = cfg_field(True)
    threshold_lower: int = cfg_field(180, 0, 255)
    threshold_upper: int = cfg_field(255, 0, 255)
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
        if self.crop_top_frac >= self.crop_bottom_frac:
            raise ConfigError("crop_top_frac (%g) must be < crop_bottom_frac (%g)"
                              % (self.crop_top_frac, self.crop_bottom_frac))
        if self.crop_left_frac >= self.crop_right_frac:
            raise ConfigError("crop_left_frac (%g) must be < crop_right_frac (%g)"
                              % (self.crop_left_frac, self.crop_right_frac))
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


@dataclass(frozen=True, eq=False)
class _SizeCache:
    roi: Roi
    mask: Optional[np.ndarray]  # (h, w) uint8 0/255
    polygon_px: np.ndarray  # (N, 2) int32, ROI px
    warp_matrix: Optional[np.ndarray]  # (3, 3) float64
    quad_px: np.ndarray  # (4, 2) float32, ROI px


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
        entry = _SizeCache(roi, mask, polygon_px, matrix, quad_px)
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
        geo = self._geometry(image.shape[0], image.shape[1])
        x0, y0, x1, y1 = geo.roi
        out = image[y0:y1, x0:x1]  # a view: every step below writes a new array
        if cfg.blur_enable and cfg.blur_kernel > 1:
            out = cv2.medianBlur(out, cfg.blur_kernel)
        if out.ndim == 3 and (cfg.grayscale_enable or not cfg.threshold_enable):
            out = cv2.cvtColor(out, cv2.COLOR_BGR2GRAY)
        if cfg.threshold_enable:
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
