"""The original REU code's control laws, as pure functions (kept apart from the paper's law in ``law.py``).

Two laws a user of the original code will look for:

* **The Twist law** of the REU vehicle controller (``twist_law: reu`` in ``cfg/VehicleController.cfg``)::

      angular.z = -atan2(x, y) * twist_multiplier        # rad/s
      linear.x  = speed                                  # m/s

  The original controller read ``x`` and ``y`` from the ``angular.x`` / ``angular.y`` fields of the
  *lane Twist* its detectors published (a lane centre smuggled into a Twist).  Our ``LaneCenter`` carries the
  same two numbers under their own names: ``x = LaneCenter.offset = (cx - midx) / midx`` (> 0: lane
  centre right of the image centre) and ``y = LaneCenter.lookahead = (height - cy) / height`` (how far up
  the image the centre was found), the quantities the paper's DBW law uses (section VII).  The yaw rate is
  the lane-centre angle itself, independent of the speed; ours (``twist_law: ours``) turns the same angle
  into a road-wheel angle and then a yaw rate with the bicycle model ``v * tan(delta) / L``.  Example:
  ``x = -0.2, y = 0.5``: REU ``0.381 rad/s`` at any speed; ours ``2 * tan(0.381) / 1.75 = 0.457 rad/s`` at
  2 m/s.

* **LSRL's own angle law** (the original bird's-eye node; ``angle_law: reu`` in ``cfg/Lsrl.cfg``): the
  heading of the lane centre line in the bird's-eye view, in degrees, becomes a steering value
  ``s = deg / 2 * 8 / 180`` clamped to ``[-1, 1]``, and ``|s| < dead_band`` (0.15) counts as straight
  ahead (0).

REP 103 signs throughout: > 0 turns left.
"""
from __future__ import annotations

import math

from lane_following.params import require_finite

#: LSRL angle law: steering value per degree of lane heading (the original's ``deg / 2 * 8 / 180``).
LSRL_STEER_PER_DEG = 8.0 / (2.0 * 180.0)  # 1/deg
#: LSRL angle law: the original's dead-band (steering values below it are 0).
LSRL_DEAD_BAND = 0.15  # unitless


class ReuLawError(ValueError):
    """A non-finite or out-of-range input to one of the REU laws."""


def reu_twist_yaw_rate(x: float, y: float, twist_multiplier: float = 1.0) -> float:
    """The REU controller's yaw rate ``-atan2(x, y) * twist_multiplier`` (rad/s, > 0 left).

    Args:
        x: the lateral lane-centre offset, ``(cx - midx) / midx`` (unitless; > 0: centre right of the
            image centre, so the result turns right, < 0).
        y: the look-ahead, ``(height - cy) / height`` (unitless, >= 0 for a centre inside the image).
        twist_multiplier: the original's ``twist_multiplier`` (rad/s per rad, >= 0).

    Raises:
        ReuLawError: a non-finite value or a negative multiplier.
    """
    x = require_finite("x", x, ReuLawError)
    y = require_finite("y", y, ReuLawError)
    m = require_finite("twist_multiplier", twist_multiplier, ReuLawError)
    if m < 0.0:
        raise ReuLawError("twist_multiplier must be >= 0, got %r (a negative value would invert the steering)" % m)
    return -math.atan2(x, y) * m


def lsrl_reu_steering(heading_deg: float, dead_band: float = LSRL_DEAD_BAND) -> float:
    """LSRL's own angle law: lane heading (deg) -> steering value in ``[-1, 1]`` with a dead-band.

    ``s = clamp(heading_deg * 8 / (2 * 180), -1, 1)``; ``|s| < dead_band`` gives 0.  The clamp comes first,
    so a dead-band of 1 or more keeps every value but +-1 at 0.

    Args:
        heading_deg: angle of the lane centre line from the image's vertical in the bird's-eye view (deg;
            > 0: the lane bends to the right, so the result is > 0 = steer right in the original's sign;
            the detector turns it into a lane centre, see ``detectors/lsrl.py``).
        dead_band: steering values with a smaller magnitude are 0 (unitless, >= 0).

    Raises:
        ReuLawError: a non-finite value or a negative dead-band.
    """
    heading_deg = require_finite("heading_deg", heading_deg, ReuLawError)
    dead_band = require_finite("dead_band", dead_band, ReuLawError)
    if dead_band < 0.0:
        raise ReuLawError("dead_band must be >= 0, got %r" % dead_band)
    s = min(max(heading_deg * LSRL_STEER_PER_DEG, -1.0), 1.0)
    return 0.0 if abs(s) < dead_band else s
