"""LaneEstimate (core) <-> lane_following/LaneCenter, LaneModel (core) <-> lane_following/LaneModel."""
from __future__ import annotations

from typing import Any

from lane_following.lane import LaneEstimate, LaneStatus
from lane_following.lane_model import LaneModel, LaneModelStatus
from lane_following.msg import LaneCenter
from lane_following.msg import LaneModel as LaneModelMsg

# The message constants and the core enum must agree (checked at import: a mismatch is a build bug).
assert (LaneCenter.NO_LINES, LaneCenter.ONE_LINE, LaneCenter.TWO_LINES, LaneCenter.HELD) == (
    LaneStatus.NO_LINES, LaneStatus.ONE_LINE, LaneStatus.TWO_LINES, LaneStatus.HELD)


def estimate_to_msg(est: LaneEstimate, header: Any, algorithm: str, age_s: float = 0.0,
                    stale: bool = False) -> LaneCenter:
    msg = LaneCenter()
    msg.header = header
    msg.algorithm = algorithm
    msg.status = int(est.status)
    msg.cx, msg.cy = float(est.cx), float(est.cy)
    msg.width, msg.height = int(est.width), int(est.height)
    msg.midx = float(est.midx)
    msg.offset, msg.lookahead = float(est.offset), float(est.lookahead)
    msg.line_count = len(est.lines)
    msg.lines = [float(v) for seg in est.lines for v in seg]
    msg.confidence = float(est.confidence)
    msg.processing_ms = float(est.processing_ms)
    msg.age = float(age_s)
    msg.stale = bool(stale)
    return msg


def msg_to_estimate(msg: LaneCenter) -> LaneEstimate:
    """The core estimate of a message; raises ValueError on an unknown status or inconsistent lines."""
    status = LaneStatus(int(msg.status))
    n = int(msg.line_count)
    if len(msg.lines) != 4 * n:
        raise ValueError("LaneCenter.lines has %d values for line_count %d" % (len(msg.lines), n))
    lines = tuple(tuple(float(v) for v in msg.lines[4 * i:4 * i + 4]) for i in range(n))
    return LaneEstimate(status, float(msg.cx), float(msg.cy), int(msg.width), int(msg.height),
                        lines, float(msg.confidence), float(msg.processing_ms))  # type: ignore[arg-type]


def model_to_msg(model: LaneModel, header: Any, algorithm: str) -> LaneModelMsg:
    """``lane/model`` of a core :class:`~lane_following.lane_model.LaneModel` (same header as lane/center)."""
    msg = LaneModelMsg()
    msg.header = header
    msg.algorithm = algorithm
    msg.status = int(model.status)
    msg.lateral_offset, msg.lateral_offset_variance = float(model.lateral_offset_m), float(model.lateral_offset_var)
    msg.heading_error, msg.heading_error_variance = float(model.heading_error_rad), float(model.heading_error_var)
    msg.curvature, msg.curvature_variance = float(model.curvature), float(model.curvature_var)
    msg.lane_width, msg.lane_width_variance = float(model.lane_width_m), float(model.lane_width_var)
    msg.confidence = float(model.confidence)
    msg.lines_used = min(int(model.lines_used), 255)
    msg.lines_rejected = min(int(model.lines_rejected), 255)
    msg.blind_distance = float(model.blind_distance_m)
    return msg


def msg_to_model(msg: LaneModelMsg) -> LaneModel:
    """The core model of a ``lane/model`` message; raises ValueError on an unknown status."""
    return LaneModel(LaneModelStatus(int(msg.status)), float(msg.lateral_offset), float(msg.heading_error),
                     float(msg.curvature), float(msg.lane_width), float(msg.lateral_offset_variance),
                     float(msg.heading_error_variance), float(msg.curvature_variance),
                     float(msg.lane_width_variance), float(msg.confidence), int(msg.lines_used),
                     int(msg.lines_rejected), float(msg.blind_distance))
