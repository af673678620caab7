"""The lane-centre result every detector returns (paper section VI) and the controller consumes (section VII).

Kept apart from the detectors so that a consumer (the vehicle controller, message conversion) imports these
types without loading any detector, their OpenCV/scikit-learn/torch dependencies included.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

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
