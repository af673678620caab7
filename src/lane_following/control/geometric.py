"""Geometric steering laws on the metric lane model (beyond the paper's image-space law, section VII).

``steering_law`` in ``cfg/VehicleController.cfg`` chooses:

* ``paper`` -- :func:`lane_following.control.law.lane_offset_angle` on the pixel centre (the default,
  bit-exact as before).
* ``pure_pursuit`` -- the centre-line point at the look-ahead distance ``L`` from the rear axle
  (:func:`lane_following.lane_model.lookahead_point`, vehicle frame ``(x, y)``) is reached on the arc of
  curvature ``2 y / L^2`` (Coulter 1992; Autoware's pure_pursuit, f1tenth_planning).  ``L`` grows with
  speed: ``max(lookahead_min_m, min(lookahead_time_s * v, lookahead_max_m))``; with
  ``lookahead_curvature_gain`` ``c`` > 0 it also shrinks in tight curves, to ``c / |kappa_lane|``, not below
  ``lookahead_curve_min_m`` (a regulated pure pursuit: a long look-ahead cuts a 4 m corner by ~0.3 m even on
  the true lane, see :func:`lookahead_distance`).
* ``curvature`` -- curvature feed-forward plus feedback on the lane pose:
  ``kappa_lane - k_offset * d - k_heading * psi`` (openpilot-style lateral control on a lane model).

Either curvature becomes the road-wheel angle ``atan(wheelbase * kappa)`` of the kinematic bicycle model,
which the controller then clamps to the road-wheel limit and rate-limits as for the paper's law; in twist
mode the bicycle model turns the angle back into ``v * kappa`` (yaw rate), so both modes steer the same arc.

ROS-free pure functions.
"""
from __future__ import annotations

import math
from typing import Any

from lane_following.control.law import ControlInputError
from lane_following.lane_model import lookahead_point

STEERING_LAWS = ("paper", "pure_pursuit", "curvature")


def lookahead_distance(speed: float, time_s: float, min_m: float, max_m: float, curvature: float = 0.0,
                       curvature_gain: float = 0.0, curve_min_m: float = 0.5) -> float:
    """Pure-pursuit look-ahead (m).

    ``L = max(min_m, min(time_s * speed, max_m))``; a negative speed counts as 0, and a ``max_m`` below ``min_m``
    gives ``min_m`` (every value the cfg allows runs).  With ``curvature_gain`` ``c`` > 0 (0 = off) a tight
    curve shortens it: ``max(curve_min_m, min(L, c / |curvature|))`` (never longer than ``L``).  Entering an
    arc from a straight, pure pursuit cuts inside, the more the longer ``L`` is against the radius (a
    kinematic bicycle with this package's steering rate limit and lag, at 1.5 m/s through a 90 deg corner of
    4 m radius, following the TRUE lane: max |CTE| 0.30 m at L 3.5 m, 0.21 m at 3.0 m, 0.15 m at 2.5 m,
    0.09 m at 2.0 m), so a long look-ahead is for stability on straights and a short one for tight corners.
    """
    if not all(math.isfinite(v) for v in (speed, time_s, min_m, max_m, curvature, curvature_gain, curve_min_m)):
        raise ControlInputError("look-ahead inputs must be finite: %r"
                                % ((speed, time_s, min_m, max_m, curvature, curvature_gain, curve_min_m),))
    if min_m <= 0.0 or curve_min_m <= 0.0:
        raise ControlInputError("the shortest look-ahead must be > 0 m, got %r, %r" % (min_m, curve_min_m))
    if curvature_gain < 0.0:
        raise ControlInputError("the look-ahead curvature gain must be >= 0, got %r" % curvature_gain)
    L = max(min_m, min(time_s * max(speed, 0.0), max_m))
    if curvature_gain > 0.0 and abs(curvature) > 1e-9:
        L = max(min(curve_min_m, L), min(L, curvature_gain / abs(curvature)))
    return L


def pure_pursuit_curvature(model: Any, lookahead_m: float) -> float:
    """Curvature (1/m, > 0 = left) of the arc from the rear axle through the look-ahead point.

    Args:
        model: a valid :class:`lane_following.lane_model.LaneModel`.
        lookahead_m: distance to the look-ahead point (m), > 0.

    Raises:
        ControlInputError: an invalid model or look-ahead.
    """
    if not getattr(model, "valid", False):
        raise ControlInputError("pure pursuit needs a valid lane model, got %r" % (model,))
    if not (math.isfinite(lookahead_m) and lookahead_m > 0.0):
        raise ControlInputError("look-ahead must be > 0 m, got %r" % lookahead_m)
    x, y = lookahead_point(model, lookahead_m)
    return 2.0 * y / (x * x + y * y)


def curvature_feedback(model: Any, k_offset: float, k_heading: float) -> float:
    """``kappa_lane - k_offset * d - k_heading * psi`` (1/m): feed-forward of the lane's curvature plus
    feedback on the lateral offset ``d`` (m, + = left of centre) and heading error ``psi`` (rad, + = left).

    Raises:
        ControlInputError: an invalid model or gain.
    """
    if not getattr(model, "valid", False):
        raise ControlInputError("the curvature law needs a valid lane model, got %r" % (model,))
    if not (math.isfinite(k_offset) and math.isfinite(k_heading)):
        raise ControlInputError("gains must be finite, got %r, %r" % (k_offset, k_heading))
    return model.curvature - k_offset * model.lateral_offset_m - k_heading * model.heading_error_rad


def road_wheel_angle_for_curvature(curvature: float, wheelbase: float) -> float:
    """Kinematic bicycle: the road-wheel angle (rad, > 0 left) driving an arc of ``curvature`` (1/m)."""
    if not (math.isfinite(curvature) and math.isfinite(wheelbase)) or wheelbase <= 0.0:
        raise ControlInputError("curvature %r and wheelbase %r m must be finite, wheelbase > 0"
                                % (curvature, wheelbase))
    return math.atan(wheelbase * curvature)


def geometric_road_wheel_angle(model: Any, law: str, speed: float, wheelbase: float, lookahead_time_s: float,
                               lookahead_min_m: float, lookahead_max_m: float, k_offset: float,
                               k_heading: float, lookahead_curvature_gain: float = 0.0,
                               lookahead_curve_min_m: float = 0.5) -> float:
    """The (unclamped) road-wheel angle (rad) of ``law`` (``pure_pursuit`` or ``curvature``) on ``model``."""
    if law == "pure_pursuit":
        if not getattr(model, "valid", False):
            raise ControlInputError("pure pursuit needs a valid lane model, got %r" % (model,))
        L = lookahead_distance(speed, lookahead_time_s, lookahead_min_m, lookahead_max_m, model.curvature,
                               lookahead_curvature_gain, lookahead_curve_min_m)
        kappa = pure_pursuit_curvature(model, L)
    elif law == "curvature":
        kappa = curvature_feedback(model, k_offset, k_heading)
    else:
        raise ControlInputError("unknown geometric steering law %r (known: pure_pursuit, curvature)" % (law,))
    return road_wheel_angle_for_curvature(kappa, wheelbase)
