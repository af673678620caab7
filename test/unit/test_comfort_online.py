"""The comfort_metrics node's core (lane_following.evaluation.online): the online speed, acceleration and
repairs agree with the offline tool on the same GPS fixes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lane_following.evaluation import signals as sg
from lane_following.evaluation.bagread import FixSeries
from lane_following.evaluation.comfort import ComfortConfig, clean_fixes
from lane_following.evaluation.online import OnlineAcceleration, OnlineSpeed

LAT0, LON0 = 42.4772, -83.2490  # Lot H, degrees
M_PER_DEG = 111195.0  # m per degree of latitude (EARTH_RADIUS_M * pi / 180)


def circle_fixes(n: int = 300, rate_hz: float = 10.0, speed: float = 2.0, radius: float = 15.0,
                 standstill: int = 30, seed: int = 0):
    """A standstill, then a circle at ``speed``: times, lat, lon (deg), status; GPS noise of 2 cm."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    s = np.clip(t - standstill / rate_hz, 0.0, None) * speed
    x = radius * np.sin(s / radius) + rng.normal(0.0, 0.02, n)
    y = radius * (1.0 - np.cos(s / radius)) + rng.normal(0.0, 0.02, n)
    lat = LAT0 + y / M_PER_DEG
    lon = LON0 + x / (M_PER_DEG * math.cos(math.radians(LAT0)))
    return t, lat, lon, np.zeros(n, int)


def offline(t, lat, lon, st, cfg=ComfortConfig()):
    tt, la, lo, n_glitch, n_hold = clean_fixes(FixSeries("fix", t, lat, lon, st), cfg)
    tv, v = sg.speed_from_fixes(tt, la, lo)
    return tv, v, n_glitch, n_hold


def online(t, lat, lon, st, cfg=ComfortConfig()):
    sp = OnlineSpeed(cfg.max_speed, cfg.moving_speed)
    out = []
    for row in zip(t, lat, lon, st):
        out.extend(sp.add_fix(*row))
    arr = np.array(out, float).reshape(-1, 2)
    return arr[:, 0], arr[:, 1], sp


def test_clean_fixes_give_the_same_speed_online_and_offline() -> None:
    t, lat, lon, st = circle_fixes()
    tv, v, _, _ = offline(t, lat, lon, st)
    to, vo, _ = online(t, lat, lon, st)
    assert np.array_equal(tv, to)
    assert np.allclose(v, vo, rtol=0, atol=1e-12)
    assert np.mean(vo[50:]) == pytest.approx(2.0, abs=0.05)


def test_holds_glitches_and_jumps_are_repaired_as_offline() -> None:
    t, lat, lon, st = circle_fixes()
    for i in (60, 61, 120, 200, 250):  # receiver holds while moving (60-61: two in a row)
        lat[i], lon[i] = lat[i - 1], lon[i - 1]
    lat[10], lon[10] = lat[9], lon[9]  # a repeat at standstill: a real 0, kept
    lat[150], lon[150] = 0.0, 0.0  # the (0, 0) glitch
    st[170] = -1  # no fix
    lat[220] += 5e-4  # a 55 m jump
    tv, v, n_glitch, n_hold = offline(t, lat, lon, st)
    to, vo, sp = online(t, lat, lon, st)
    assert np.array_equal(tv, to)
    assert np.allclose(v, vo, rtol=0, atol=1e-12)
    # 4 holds dropped: of the double hold 60-61 the offline rule keeps the first (no motion across it), so do we
    assert (sp.glitches, sp.holds) == (n_glitch, n_hold) == (3, 4)
    # no 2x step after a single hold, no jump speed (the double hold leaves a 0 and a 1.5x step, offline too)
    single = (to < 5.9) | (to > 6.3)
    assert vo[single].max() < 3.0  # 2x would be 4 m/s; GPS noise reaches 2.7


def test_a_bad_reference_fix_is_replaced_after_consecutive_jumps() -> None:
    sp = OnlineSpeed(max_speed=20.0)
    sp.add_fix(0.0, LAT0 + 0.01, LON0)  # the first fix is 1 km off
    out = []
    for i in range(1, 8):
        out.extend(sp.add_fix(0.1 * i, LAT0 + 0.2 * 0.1 * i / M_PER_DEG, LON0))
    assert sp.glitches == 3 and out  # three jumps, then the newest fix became the reference
    assert all(v == pytest.approx(0.2, rel=1e-3) for _, v in out)


def test_acceleration_is_the_forward_difference() -> None:
    t, lat, lon, st = circle_fixes()
    to, vo, _ = online(t, lat, lon, st)
    acc = OnlineAcceleration()
    got = [a for a in (acc.add(ti, vi) for ti, vi in zip(to, vo)) if a is not None]
    ta, a = sg.forward_difference(to, vo)
    assert np.array_equal(np.array([g[0] for g in got]), ta)
    assert np.allclose(np.array([g[1] for g in got]), a, atol=1e-12)


def test_invalid_parameters_are_refused() -> None:
    with pytest.raises(ValueError):
        OnlineSpeed(max_speed=0.0)
