"""RateLimiter (the asynchronous DeepLSD node's inference_rate_hz) on a fake clock: times are passed in."""
from __future__ import annotations

import math

import pytest

from lane_following.ratelimit import RateLimiter


def _starts(limiter: RateLimiter, frames_hz: float, duration_s: float, job_s: float) -> list:
    """Start times of a worker fed frames at ``frames_hz`` whose job takes ``job_s``, as the node's worker:
    at each frame (or when the worker is free again) it starts when the limiter allows."""
    busy_until, starts = 0.0, []
    for k in range(int(round(duration_s * frames_hz))):
        t = k / frames_hz  # exact multiples (no accumulated rounding): 6 / 30 is 0.2
        if t >= busy_until and limiter.ready(t):
            limiter.start(t)
            starts.append(t)
            busy_until = t + job_s
    return starts


def test_no_cap_starts_on_every_frame_the_worker_is_free() -> None:
    starts = _starts(RateLimiter(0.0), 30.0, 1.0, 0.0)
    assert len(starts) == 30
    assert RateLimiter().rate_hz == 0.0 and RateLimiter().period_s == 0.0


def test_cap_of_5_hz_on_30_hz_frames() -> None:
    starts = _starts(RateLimiter(5.0), 30.0, 2.0, 0.01)
    assert starts == [k / 30.0 for k in range(0, 60, 6)]  # every 6th frame: 5 a second, not 30
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert min(gaps) >= 0.2 - 1e-9


def test_a_job_slower_than_the_period_is_not_held_back_further() -> None:
    # 0.3 s a job, cap 5 Hz (0.2 s): the job itself is the limit, the cap adds no wait.
    starts = _starts(RateLimiter(5.0), 100.0, 3.0, 0.3)
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert max(gaps) == pytest.approx(0.3, abs=0.011)


def test_wait_s_counts_down_from_the_last_start() -> None:
    lim = RateLimiter(4.0)
    assert lim.wait_s(10.0) == 0.0 and lim.ready(10.0)  # never started
    lim.start(10.0)
    assert lim.wait_s(10.0) == pytest.approx(0.25)
    assert lim.wait_s(10.1) == pytest.approx(0.15)
    assert not lim.ready(10.2499)
    assert lim.ready(10.25) and lim.wait_s(11.0) == 0.0


def test_changing_the_rate_applies_to_the_next_start() -> None:
    lim = RateLimiter(1.0)
    lim.start(0.0)
    assert not lim.ready(0.5)
    lim.rate_hz = 2.0
    assert lim.ready(0.5)
    lim.rate_hz = 0.0  # cap removed
    lim.start(0.6)
    assert lim.ready(0.6)


def test_a_clock_that_went_back_allows_a_start_and_reset_forgets() -> None:
    lim = RateLimiter(5.0)
    lim.start(100.0)
    assert lim.ready(3.0)  # a restarted simulation clock
    assert not lim.ready(100.1)
    lim.reset()
    assert lim.ready(100.1)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_invalid_rates_raise(bad: float) -> None:
    with pytest.raises(ValueError):
        RateLimiter(bad)
    lim = RateLimiter(5.0)
    with pytest.raises(ValueError):
        lim.rate_hz = bad
    assert lim.rate_hz == 5.0
