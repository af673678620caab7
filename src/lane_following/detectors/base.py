"""The detector interface: one typed result, one abstract base, one registry.

Every lane detector (paper section VI) takes the preprocessed frame and returns
a :class:`LaneEstimate` in that frame's pixel coordinates.  The controller
(paper section VII) only needs ``cx``, ``cy``, ``midx`` and the height.
"""
from __future__ import annotations

import abc
import enum
import math
import time
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple, Type

import numpy as np

from lane_following.params import ConfigBase

Segment = Tuple[float, float, float, float]  # x1, y1, x2, y2 (px)


class LaneStatus(enum.IntEnum):
    """What a detector saw; values equal the ``LaneCenter`` message constants."""

    NO_LINES = 0
    ONE_LINE = 1
    TWO_LINES = 2
    HELD = 3  # no usable lines in this frame: the estimate reuses earlier state


@dataclass(frozen=True)
class LaneEstimate:
    """One frame's lane centre.

    Attributes:
        status: what was seen.
        cx: lane centre x (px) at the look-ahead row; ``nan`` when NO_LINES.
        cy: look-ahead row (px, 0 = top); ``nan`` when NO_LINES.
        width, height: size of the detector's input image (px).
        lines: the lane lines found, as segments (x1, y1, x2, y2) in px.
        confidence: in [0, 1].
        processing_ms: detector time for this frame (set by :meth:`LaneDetector.detect`).
    """

    status: LaneStatus
    cx: float
    cy: float
    width: int
    height: int
    lines: Tuple[Segment, ...] = ()
    confidence: float = 0.0
    processing_ms: float = 0.0

    @property
    def midx(self) -> float:
        """Image centre x (px)."""
        return self.width / 2.0

    @property
    def has_center(self) -> bool:
        return self.status != LaneStatus.NO_LINES and math.isfinite(self.cx) and math.isfinite(self.cy)

    @property
    def offset(self) -> float:
        """Normalised lateral offset (cx - midx) / midx in [-1, 1]; > 0 = centre right of image centre."""
        if not self.has_center:
            return float("nan")
        return float(np.clip((self.cx - self.midx) / self.midx, -1.0, 1.0))

    @property
    def lookahead(self) -> float:
        """Normalised look-ahead (height - cy) / height in [0, 1]."""
        if not self.has_center:
            return float("nan")
        return float(np.clip((self.height - self.cy) / self.height, 0.0, 1.0))

    @staticmethod
    def none(width: int, height: int) -> "LaneEstimate":
        return LaneEstimate(LaneStatus.NO_LINES, float("nan"), float("nan"), int(width), int(height))


@dataclass(frozen=True)
class DetectorOutput:
    """An estimate plus, on request, a BGR debug image ``(H, W, 3) uint8``."""

    estimate: LaneEstimate
    debug: Optional[np.ndarray] = field(default=None, compare=False)


class LaneDetector(abc.ABC):
    """Base of all detectors.

    Subclasses set ``name``, ``Config`` (a :class:`ConfigBase` subclass whose
    ``CFG`` names the algorithm's ``.cfg``) and ``INPUT`` (which image they
    take: ``"preprocessed"`` = the preprocessor's mono8 output, or ``"gray"``
    = the cropped grayscale frame, for detectors that must see texture), and
    implement :meth:`_detect`.  State kept between frames is documented in the
    subclass and cleared by :meth:`reset`.
    """

    name: str = ""
    Config: Type[ConfigBase] = ConfigBase
    INPUT: str = "preprocessed"

    def __init__(self, config: Optional[ConfigBase] = None) -> None:
        self.config = config if config is not None else self.Config()
        self.reset()

    def configure(self, config: ConfigBase) -> None:
        """Swap in a new (already validated) config; state is kept."""
        if not isinstance(config, self.Config):
            raise TypeError("%s expects %s, got %s" % (self.name, self.Config.__name__, type(config).__name__))
        self.config = config

    def reset(self) -> None:  # noqa: B027 - optional hook, most detectors are stateless
        """Forget state kept between frames. Override when there is any."""

    def detect(self, image: np.ndarray, debug: bool = False) -> DetectorOutput:
        """Run on one frame.

        Args:
            image: ``(H, W) uint8`` (or ``(H, W, 3) uint8`` BGR, converted to gray).
            debug: also return a debug image.

        Returns:
            the estimate with ``processing_ms`` filled in, and the debug image if asked.
        """
        image = as_gray(image)
        t0 = time.perf_counter()
        estimate, debug_img = self._detect(image, debug)
        ms = (time.perf_counter() - t0) * 1000.0
        estimate = _with_ms(estimate, ms)
        return DetectorOutput(estimate, debug_img)

    @abc.abstractmethod
    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        """Detect on ``(H, W) uint8``; never modify ``image``."""


def _with_ms(estimate: LaneEstimate, ms: float) -> LaneEstimate:
    from dataclasses import replace

    return replace(estimate, processing_ms=ms)


def as_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W) uint8`` view/copy of a mono or BGR frame; raises ``ValueError`` on anything else."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError("detector input must be uint8, got %s" % image.dtype)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 3:
        import cv2

        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim != 2 or image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError("detector input must be (H, W) or (H, W, 3), got shape %s" % (image.shape,))
    return image


DETECTORS: Dict[str, Type[LaneDetector]] = {}


def register(cls: Type[LaneDetector]) -> Type[LaneDetector]:
    """Class decorator adding a detector to :data:`DETECTORS` under ``cls.name``."""
    if not cls.name:
        raise ValueError("detector class %s has no name" % cls.__name__)
    DETECTORS[cls.name] = cls
    return cls


def create(name: str, config: Any = None) -> LaneDetector:
    """Instantiate a registered detector by name; ``config`` may be a mapping or a config object."""
    from lane_following import detectors as _pkg  # noqa: F401  (imports every algorithm module)

    if name not in DETECTORS:
        raise KeyError("unknown detector %r; known: %s" % (name, ", ".join(sorted(DETECTORS))))
    cls = DETECTORS[name]
    if config is not None and not isinstance(config, ConfigBase):
        config = cls.Config.from_mapping(config)
    return cls(config)
