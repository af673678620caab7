"""The cheap plumbing of the nodes (lane_following.ros.common): WallTicker, the heartbeat thread on wall time,
and the malloc thresholds of the image nodes.

No ROS master is needed: the ticker uses rospy only for ``is_shutdown`` and for logging a failed tick. Timing
is checked with wide bounds (a loaded machine delays wake-ups): the ticks keep a fixed grid (no drift, no
catch-up burst), a failing body calls ``on_error`` and the ticker keeps going, ``shutdown`` stops it.
"""
from __future__ import annotations

import threading
import time

import pytest

rospy = pytest.importorskip("rospy")
common = pytest.importorskip("lane_following.ros.common")


@pytest.fixture(autouse=True)
def _rostime() -> None:
    # rospy's throttled logging reads rospy.Time.now(), which refuses before init_node unless told.
    rospy.rostime.set_rostime_initialized(True)


def _wait(pred, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_ticks_never_run_ahead_of_the_grid_and_stop() -> None:
    period = 0.01
    ticks = []
    t_start = time.monotonic()
    ticker = common.WallTicker(period, lambda event: ticks.append(time.monotonic()), lambda exc: None)
    try:
        assert _wait(lambda: len(ticks) >= 30)
    finally:
        ticker.shutdown()
    assert _wait(lambda: not ticker.is_alive(), 5.0)
    n = len(ticks)
    time.sleep(0.05)
    assert len(ticks) == n, "no tick after shutdown"
    # Tick k comes no earlier than its slot on the grid (k + 1) periods after the start: a late tick is
    # followed by the next slot, never by a catch-up burst (a loaded machine only makes ticks later).
    assert all(t >= t_start + (k + 1) * period - 1e-4 for k, t in enumerate(ticks)), [
        round(t - t_start, 4) for t in ticks]


def test_a_late_tick_is_not_caught_up_with_a_burst() -> None:
    """On a simulated clock: the third tick's body takes 3.5 periods; the next tick comes a period after it
    ends (rospy.Timer's rule), not three at once to catch up, and the grid continues from there."""
    period = 0.01
    now = [100.0]
    lock = threading.Lock()
    ticks = []
    done = threading.Event()

    def clock() -> float:
        with lock:
            return now[0]

    def sleep(s: float) -> None:
        with lock:
            now[0] += s

    def body(event) -> None:
        with lock:
            ticks.append(now[0])
            if len(ticks) == 3:
                now[0] += 3.5 * period  # a stall in the body (or a wake-up that late)
        if len(ticks) >= 6:
            done.set()
            time.sleep(0.01)  # let the test stop the ticker before it runs away on the fake clock

    ticker = common.WallTicker(period, body, lambda exc: None, clock=clock, sleep=sleep)
    try:
        assert done.wait(20.0)
    finally:
        ticker.shutdown()
    rel = [round((t - 100.0) / period, 6) for t in ticks[:6]]
    assert rel == [1.0, 2.0, 3.0, 7.5, 8.5, 9.5], rel


def test_a_failing_tick_calls_on_error_and_the_ticker_goes_on() -> None:
    errors = []
    calls = []
    done = threading.Event()

    def body(event) -> None:
        calls.append(event)
        if len(calls) == 2:
            raise RuntimeError("boom")
        if len(calls) >= 5:
            done.set()

    ticker = common.WallTicker(0.005, body, errors.append)
    try:
        assert done.wait(20.0)
    finally:
        ticker.shutdown()
    assert len(errors) == 1 and isinstance(errors[0], RuntimeError)
    assert calls[0] is None  # the body gets no TimerEvent (the controller's ignores it)


def test_period_must_be_positive() -> None:
    with pytest.raises(ValueError):
        common.WallTicker(0.0, lambda event: None, lambda exc: None)


def test_heartbeat_timer_is_a_wall_ticker_on_wall_time() -> None:
    timer = common.heartbeat_timer(0.01, lambda event: None, lambda exc: None)
    try:
        assert isinstance(timer, common.WallTicker)
    finally:
        timer.shutdown()


def test_large_allocations_stay_on_the_heap_under_glibc() -> None:
    import platform

    accepted = common.keep_large_allocations_on_the_heap()
    if platform.libc_ver()[0] != "glibc":
        assert accepted is False
        return
    # glibc refuses a threshold above its maximum (mallopt returns 0): both values must be accepted.
    assert accepted is True
    assert common.MMAP_THRESHOLD_BYTES > 2 ** 24  # rospy's receive size of the image nodes (buff_size)


def test_wall_ticker_shutdown_waits_for_the_tick_in_progress() -> None:
    import threading

    started, release, ended = threading.Event(), threading.Event(), []

    def body(event) -> None:
        started.set()
        release.wait(2.0)
        ended.append(time.monotonic())

    ticker = common.WallTicker(0.01, body, lambda exc: None)
    assert started.wait(2.0)
    threading.Timer(0.2, release.set).start()
    t0 = time.monotonic()
    ticker.shutdown(wait_s=2.0)  # returns once the running tick has ended, and no tick follows
    assert ended and ended[0] >= t0 and not ticker.is_alive()
    n = len(ended)
    time.sleep(0.05)
    assert len(ended) == n


def test_scheduled_ticker_sleeps_as_long_as_the_body_says() -> None:
    """scheduled=True: no grid; the body's return is the next delay (None or NaN: the period, negative: at
    once, longer than the period: the period), and late_peak holds the worst lateness of a sleep."""
    period = 0.02
    now = [50.0]
    lock = threading.Lock()
    calls = []
    done = threading.Event()
    returns = [0.005, None, float("nan"), -1.0, 0.5, 0.004, 0.004]

    def clock() -> float:
        with lock:
            return now[0]

    def sleep(s: float) -> None:
        with lock:
            now[0] += s + (0.003 if len(calls) == 5 else 0.0)  # the sleep after the fifth call wakes 3 ms late

    def body(event):
        with lock:
            calls.append(now[0])
        if len(calls) > len(returns):
            done.set()
            time.sleep(0.01)
            return None
        return returns[len(calls) - 1]

    ticker = common.WallTicker(period, body, lambda exc: None, clock=clock, sleep=sleep, scheduled=True)
    try:
        assert done.wait(20.0)
    finally:
        ticker.shutdown()
    gaps = [round(b - a, 6) for a, b in zip(calls, calls[1:])][:7]
    assert gaps == [0.005, 0.02, 0.02, 0.0, 0.023, 0.004, 0.004], gaps
    assert ticker.late_peak == pytest.approx(0.003, rel=0.01)
