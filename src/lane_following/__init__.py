"""lane_following: low-resource lane following for compute-constrained vehicles (ROS-free core)."""
from __future__ import annotations

__version__ = "0.1.0"
