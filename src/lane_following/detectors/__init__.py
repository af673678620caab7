"""Lane detectors (paper section VI). Importing this package registers every algorithm."""
from __future__ import annotations

import importlib

from lane_following.detectors.base import (DETECTORS, DetectorOutput, LaneDetector, LaneEstimate,  # noqa: F401
                                           LaneStatus, create, register)

# One module per algorithm; a module that is missing (not written yet) is skipped.
_ALGORITHM_MODULES = ("largest_contour", "lsrl", "kmeans", "dbscan", "deeplsd")
for _m in _ALGORITHM_MODULES:
    try:
        importlib.import_module("lane_following.detectors." + _m)
    except ModuleNotFoundError as _e:  # pragma: no cover - only while a module is absent
        if _e.name != "lane_following.detectors." + _m:
            raise
