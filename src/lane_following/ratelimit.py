"""A cap on how often a slow job starts (the asynchronous DeepLSD node's ``inference_rate_hz``).

The original REU DeepLSD node inferred at 5 Hz and re-published the last result at 60 Hz; the
``lane_detector`` node's worker asks a :class:`RateLimiter` when it may start the next inference (on the
newest frame at that moment), while its timer keeps re-publishing at ``publish_rate_hz``.  The lock-step
trial uses the same class on simulation time.
"""
from __future__ import annotations

import math
from typing import Optional

TIME_TOL_S = 1e-9  # a start due this close to now is due now (0.4 + 0.2 > 0.6 in floating point)


class RateLimiter:
    """At most ``rate_hz`` starts a second: consecutive starts at least ``1 / rate_hz`` s apart.

    ``rate_hz = 0`` is no cap (every start is allowed at once).  A job slower than the period is not held
    back further: the cap only ever delays a start, it never adds starts to catch up.  A clock that went
    back past the last start (a restarted simulation, a looped bag) allows a start at once.
    The caller passes the time (a monotonic clock, s), so nothing here sleeps or reads a clock.
    """

    def __init__(self, rate_hz: float = 0.0) -> None:
        self._rate_hz = 0.0
        self._last_start: Optional[float] = None
        self.rate_hz = rate_hz

    @property
    def rate_hz(self) -> float:
        """The cap (Hz; 0 = none)."""
        return self._rate_hz

    @rate_hz.setter
    def rate_hz(self, value: float) -> None:
        value = float(value)
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError("rate_hz must be finite and >= 0, got %r" % (value,))
        self._rate_hz = value

    @property
    def period_s(self) -> float:
        """Least time between starts (s; 0 without a cap)."""
        return 1.0 / self._rate_hz if self._rate_hz > 0.0 else 0.0

    def wait_s(self, now: float) -> float:
        """How long from ``now`` until a start is allowed (s; 0 = now)."""
        last = self._last_start
        if last is None or self._rate_hz <= 0.0 or now < last:
            return 0.0
        return max(0.0, last + self.period_s - now)

    def ready(self, now: float) -> bool:
        """Whether a start is allowed at ``now`` (to within :data:`TIME_TOL_S`)."""
        return self.wait_s(now) <= TIME_TOL_S

    def start(self, now: float) -> None:
        """Record a start at ``now`` (s)."""
        self._last_start = float(now)

    def reset(self) -> None:
        """Forget the last start (the next start is allowed at once)."""
        self._last_start = None


__all__ = ["TIME_TOL_S", "RateLimiter"]
