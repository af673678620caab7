"""Frame-to-frame consistency of a detector's lane centre over a clip (no labels needed).

On real footage without labels, a wrong centre shows as a jump: the lane centre of a vehicle driving along
its lane moves smoothly from frame to frame, so a frame whose centre is far from the median of its
neighbours (a kerb taken for a line, a patch edge, the next lane's line) is an outlier.  This is the check
the road-image figures of the README use beside the debug-image grid; it cannot see an error that persists
over the whole window (a detector locked onto the wrong line for many frames), which the grid shows.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["ClipConsistency", "centre_outliers", "clip_consistency"]

DEFAULT_HALF_WINDOW = 7  # neighbours on each side (frames): a quarter of a second at 30 fps
DEFAULT_TOLERANCE = 0.03  # |centre - neighbours' median| above this fraction of the width is an outlier


def centre_outliers(centres: Sequence[float], half_window: int = DEFAULT_HALF_WINDOW,
                    tolerance: float = DEFAULT_TOLERANCE) -> np.ndarray:
    """``(N,) bool``: which centres lie more than ``tolerance`` from the median of their window.

    Args:
        centres: per frame, the lane centre as a fraction of the image width (NaN: no centre that frame).
        half_window: frames on each side in the window (the frame itself included in the median).
        tolerance: the largest distance from the median (fraction of the width) that is consistent.

    Returns:
        True where a centre is an outlier; False where it is consistent or NaN.  A centre alone in its
        window (every neighbour NaN) is consistent with itself.

    Raises:
        ValueError: ``half_window < 1`` or a tolerance that is not a positive finite number.
    """
    if half_window < 1:
        raise ValueError("half_window must be >= 1, got %r" % (half_window,))
    if not (np.isfinite(tolerance) and tolerance > 0.0):
        raise ValueError("tolerance must be a positive number, got %r" % (tolerance,))
    c = np.asarray(centres, dtype=np.float64).reshape(-1)
    out = np.zeros(len(c), dtype=bool)
    for i in np.flatnonzero(np.isfinite(c)):
        window = c[max(0, i - half_window):i + half_window + 1]
        out[i] = abs(c[i] - float(np.nanmedian(window))) > tolerance
    return out


@dataclass(frozen=True)
class ClipConsistency:
    """Consistency of one clip: frames, frames with a centre, outliers among them (counts and shares)."""

    frames: int
    with_centre: int
    outliers: int

    @property
    def outlier_frac(self) -> float:
        return self.outliers / self.with_centre if self.with_centre else float("nan")


def clip_consistency(centres: Sequence[float], half_window: int = DEFAULT_HALF_WINDOW,
                     tolerance: float = DEFAULT_TOLERANCE) -> ClipConsistency:
    """:func:`centre_outliers` summed over one clip."""
    c = np.asarray(centres, dtype=np.float64).reshape(-1)
    bad = centre_outliers(c, half_window, tolerance)
    return ClipConsistency(frames=int(len(c)), with_centre=int(np.isfinite(c).sum()), outliers=int(bad.sum()))


