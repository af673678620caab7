"""Lane detectors (paper section VI), one module per algorithm.

Nothing is imported eagerly: :data:`DETECTORS` imports every algorithm when it is read, and
:func:`detector_class` / :func:`create` import only the one asked for.
"""
from __future__ import annotations

from lane_following.detectors.base import (ALGORITHMS, DETECTORS, DetectorOutput, LaneDetector,  # noqa: F401
                                           LaneEstimate, LaneStatus, create, detector_class, register)
