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
* ``stanley`` -- Hoffmann et al. 2007 (Stanford's Stanley; Autoware's and PythonRobotics' form): the road-wheel
  angle ``-psi_f - atan(k e_f / (k_soft + v))`` on the heading error ``psi_f`` and cross-track error ``e_f`` of
  the FRONT axle against the centre line (:func:`front_axle_errors`).  It holds the front axle on the lane, so
  the rear axle runs inside a curve by ``R - sqrt(R^2 - wheelbase^2)`` (0.40 m in a 4 m corner with the 1.75 m
  wheelbase): here for completeness and for wide curves; the rear-axle laws above track tight corners better.

Either curvature becomes the road-wheel angle ``atan(wheelbase * kappa)`` of the kinematic bicycle model (Stanley
gives the angle itself), which the controller then clamps to the road-wheel limit and rate-limits as for the
paper's law; in twist mode the bicycle model turns the angle back into ``v * kappa`` (yaw rate), so both modes
steer the same arc.

ROS-free pure functions.
"""
from __future__ import annotations

import math
from typing import Any, Tuple

import numpy as np

from lane_following.control.law import ControlInputError
from lane_following.lane_model import lateral_residuals, lookahead_point

STEERING_LAWS = ("paper", "pure_pursuit", "curvature", "stanley")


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


def front_axle_errors(model: Any, wheelbase: float) -> Tuple[float, float]:
    """``(e_f, psi_f)``: the front axle's signed lateral distance (m, + = left) from the centre-line arc and the
    vehicle's heading (rad, + = left) against the arc's tangent at the front axle's foot point.

    Raises:
        ControlInputError: an invalid model or wheelbase.
    """
    if not getattr(model, "valid", False):
        raise ControlInputError("the front-axle errors need a valid lane model, got %r" % (model,))
    if not (math.isfinite(wheelbase) and wheelbase > 0.0):
        raise ControlInputError("wheelbase must be > 0 m, got %r" % (wheelbase,))
    x = np.array([model.lateral_offset_m, model.heading_error_rad, model.curvature, 3.0])
    e_f = float(lateral_residuals(x, np.array([[wheelbase, 0.0]]), np.zeros(1))[0])
    # the front axle in the lane frame (u along the tangent at the rear axle's foot point, v left of it)
    k, psi = model.curvature, model.heading_error_rad
    u = math.cos(psi) * wheelbase
    v = model.lateral_offset_m + math.sin(psi) * wheelbase
    tangent = math.atan2(k * u, 1.0 - k * v)  # the tangent's yaw at the foot point (exact on the arc)
    return e_f, psi - tangent


def stanley_road_wheel_angle(model: Any, speed: float, wheelbase: float, gain: float, softening: float) -> float:
    """Stanley's road-wheel angle (rad, + = left): ``-psi_f - atan(gain * e_f / (softening + v))``.

    Raises:
        ControlInputError: an invalid model, gain or softening.
    """
    if not (math.isfinite(gain) and gain >= 0.0 and math.isfinite(softening) and softening > 0.0
            and math.isfinite(speed)):
        raise ControlInputError("stanley needs a finite gain >= 0, softening > 0 m/s and speed, got %r, %r, %r"
                                % (gain, softening, speed))
    e_f, psi_f = front_axle_errors(model, wheelbase)
    return -psi_f - math.atan(gain * e_f / (softening + max(speed, 0.0)))


def road_wheel_angle_for_curvature(curvature: float, wheelbase: float) -> float:
    """Kinematic bicycle: the road-wheel angle (rad, > 0 left) driving an arc of ``curvature`` (1/m)."""
    if not (math.isfinite(curvature) and math.isfinite(wheelbase)) or wheelbase <= 0.0:
        raise ControlInputError("curvature %r and wheelbase %r m must be finite, wheelbase > 0"
                                % (curvature, wheelbase))
    return math.atan(wheelbase * curvature)


def geometric_road_wheel_angle(model: Any, law: str, speed: float, wheelbase: float, lookahead_time_s: float,
                               lookahead_min_m: float, lookahead_max_m: float, k_offset: float,
                               k_heading: float, lookahead_curvature_gain: float = 0.0,
                               lookahead_curve_min_m: float = 0.5, stanley_gain: float = 2.5,
                               stanley_softening: float = 1.0) -> float:
    """The (unclamped) road-wheel angle (rad) of ``law`` (``pure_pursuit``, ``curvature`` or ``stanley``) on
    ``model``."""
    if law == "stanley":
        return stanley_road_wheel_angle(model, speed, wheelbase, stanley_gain, stanley_softening)
    if law == "pure_pursuit":
        if not getattr(model, "valid", False):
            raise ControlInputError("pure pursuit needs a valid lane model, got %r" % (model,))
        L = lookahead_distance(speed, lookahead_time_s, lookahead_min_m, lookahead_max_m, model.curvature,
                               lookahead_curvature_gain, lookahead_curve_min_m)
        kappa = pure_pursuit_curvature(model, L)
    elif law == "curvature":
        kappa = curvature_feedback(model, k_offset, k_heading)
    else:
        raise ControlInputError("unknown geometric steering law %r (known: pure_pursuit, curvature, stanley)"
                                % (law,))
    return road_wheel_angle_for_curvature(kappa, wheelbase)
