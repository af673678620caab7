"""Shared by the controller unit tests: feed a core camera-rate estimates and timer ticks in time order."""
from __future__ import annotations

from typing import Any, Callable, List, Optional

from lane_following.control.controller import Command, VehicleControllerCore


def drive_frames(core: VehicleControllerCore, estimate: Callable[[int, float], Optional[Any]], start: float,
                 n_frames: int, duration: float, fps: float) -> List[Command]:
    """Frames ``estimate(i, t)`` at ``start + i / fps`` (captured and received at t; None = a dropped frame) for
    ``i < n_frames``, and ``on_timer`` ticks every ``core.timer_period`` over ``duration`` s, in time order."""
    frames = [(start + i / fps, 0, i) for i in range(n_frames)]
    ticks = [(start + k * core.timer_period, 1, k) for k in range(int(duration / core.timer_period) + 1)]
    out = []  # type: List[Command]
    for t, kind, i in sorted(frames + ticks):
        if kind == 0:
            e = estimate(i, t)
            if e is not None:
                out.append(core.on_lane_center(e, t, t))
        else:
            c = core.on_timer(t)
            if c is not None:
                out.append(c)
    return out
