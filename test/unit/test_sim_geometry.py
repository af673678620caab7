"""sim.geometry: lane projection (cte sign and size), arc-length lookups, curvature, lap counting."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lane_following.sim.geometry import (Lane, LaneError, LapCounter, polygon_area, stadium_centerline,
                                         wrap_angle)


def circle(radius: float, n: int = 60, direction: str = "ccw") -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    if direction == "cw":
        a = -a
    return np.column_stack([radius * np.cos(a), radius * np.sin(a)])


@pytest.fixture
def ccw_circle() -> Lane:
    return Lane("c", circle(10.0), "ccw")


def test_circle_length_and_radius_from_coarse_points(ccw_circle) -> None:
    # 60 points ~1 m apart: the spline must recover the true circle, not the polygon.
    assert ccw_circle.length_m == pytest.approx(2 * math.pi * 10.0, rel=1e-3)
    assert ccw_circle.min_radius_m == pytest.approx(10.0, rel=0.01)
    r = np.hypot(*ccw_circle.points.T)
    assert np.max(np.abs(r - 10.0)) < 2e-3
    assert ccw_circle.spacing_m == pytest.approx(0.1, rel=0.01)


@pytest.mark.parametrize("direction,outside_sign", [("ccw", -1.0), ("cw", +1.0)])
def test_circle_cte_sign_and_magnitude(direction, outside_sign) -> None:
    lane = Lane("c", circle(10.0, direction=direction), direction)
    ang = np.linspace(-3.0, 3.0, 13)
    for d in (0.3, 1.2):
        out = lane.project((10.0 + d) * np.cos(ang), (10.0 + d) * np.sin(ang))
        inn = lane.project((10.0 - d) * np.cos(ang), (10.0 - d) * np.sin(ang))
        # Counter-clockwise driving: the centre is on the left, so outside is right (negative).
        np.testing.assert_allclose(out.cte_m, outside_sign * d, atol=3e-3)
        np.testing.assert_allclose(inn.cte_m, -outside_sign * d, atol=3e-3)
        kappa = np.asarray(out.curvature_1pm)
        np.testing.assert_allclose(kappa, -outside_sign * 0.1, atol=2e-3)


def test_circle_heading_is_tangent(ccw_circle) -> None:
    ang = np.linspace(-3.0, 3.0, 7)
    p = ccw_circle.project(10.5 * np.cos(ang), 10.5 * np.sin(ang))
    np.testing.assert_allclose(wrap_angle(p.heading_rad - (ang + math.pi / 2)), 0.0, atol=2e-3)


def test_straight_projection_and_extrapolation() -> None:
    lane = Lane("s", [[0.0, 0.0], [100.0, 0.0]], "ccw", closed=False)
    p = lane.project(42.0, 1.25)
    assert (p.s_m, p.cte_m, p.heading_rad) == pytest.approx((42.0, 1.25, 0.0), abs=1e-9)
    assert lane.project(60.0, -0.7).cte_m == pytest.approx(-0.7)
    # Beyond the ends the end segments extend: cte stays perpendicular, s goes outside [0, L].
    assert lane.project(-5.0, 2.0)[:2] == pytest.approx((-5.0, 2.0))
    assert lane.project(103.0, -1.0)[:2] == pytest.approx((103.0, -1.0))
    assert lane.min_radius_m == math.inf


def test_projection_is_vectorised_and_keeps_shape(ccw_circle) -> None:
    x = np.array([[11.0, 0.0], [-9.0, 0.0]])
    y = np.array([[0.0, 12.0], [0.0, -10.0]])
    p = ccw_circle.project(x, y)
    assert np.shape(p.s_m) == (2, 2) and np.shape(p.cte_m) == (2, 2)
    np.testing.assert_allclose(p.cte_m, [[-1.0, -2.0], [1.0, 0.0]], atol=3e-3)
    for i in range(2):
        for j in range(2):
            q = ccw_circle.project(float(x[i, j]), float(y[i, j]))
            assert q.s_m == pytest.approx(float(p.s_m[i, j]), abs=1e-9)


def test_hint_agrees_with_global_search_and_falls_back() -> None:
    lane = Lane("o", stadium_centerline(20.0, 8.0), "ccw")
    rng = np.random.default_rng(1)
    s_true = rng.uniform(0, lane.length_m, 50)
    x, y, yaw = lane.pose_at(s_true)
    off = rng.uniform(-1.4, 1.4, 50)
    px, py = x - np.sin(yaw) * off, y + np.cos(yaw) * off
    g = lane.project(px, py)
    h = lane.project(px, py, hint_s=s_true + rng.uniform(-1, 1, 50))
    np.testing.assert_allclose(h.s_m, g.s_m, atol=1e-9)
    np.testing.assert_allclose(h.cte_m, off, atol=1e-4)  # offsets along the interpolated normal
    # A hint on the far side of the course (outside the window) must not give a wrong local answer.
    far = lane.project(float(px[0]), float(py[0]), hint_s=float(s_true[0]) + lane.length_m / 2)
    assert far.s_m == pytest.approx(float(g.s_m[0]), abs=1e-9)


def test_pose_at_round_trip_and_wrap() -> None:
    lane = Lane("o", stadium_centerline(20.0, 8.0), "ccw")
    for s in (0.0, 7.3, 33.3, 80.0):
        x, y, yaw = lane.pose_at(s)
        p = lane.project(x, y)
        assert p.s_m == pytest.approx(s, abs=1e-6)
        assert abs(p.cte_m) < 1e-6
        assert lane.pose_at(s + 2 * lane.length_m) == pytest.approx((x, y, yaw), abs=1e-9)
    assert lane.heading_error(0.3, 0.0) == pytest.approx(0.3, abs=1e-6)  # start heads +x
    assert lane.delta_s(lane.length_m - 1.0, 1.0) == pytest.approx(2.0)
    assert lane.delta_s(1.0, lane.length_m - 1.0) == pytest.approx(-2.0)


def test_curvature_of_stadium_sections() -> None:
    lane = Lane("o", stadium_centerline(20.0, 8.0), "ccw")
    assert lane.min_radius_m == pytest.approx(8.0, rel=0.01)
    assert lane.curvature_at(lane.length_m - 5.0) == pytest.approx(0.0, abs=1e-3)  # bottom straight
    assert lane.curvature_at(10.0 + 4 * math.pi) == pytest.approx(1 / 8.0, rel=0.01)  # middle of a curve
    cw = Lane("i", stadium_centerline(20.0, 8.0, "cw"), "cw")
    assert cw.curvature_at(10.0 + 4 * math.pi) == pytest.approx(-1 / 8.0, rel=0.01)


def test_offset_points_are_at_the_offset() -> None:
    lane = Lane("o", stadium_centerline(20.0, 8.0), "ccw")
    left = lane.offset_points(1.5)
    p = lane.project(left[:, 0], left[:, 1])
    np.testing.assert_allclose(p.cte_m, 1.5, atol=2e-3)


@pytest.mark.parametrize("bad,exc_text", [
    (np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]]), "NaN"),
    (np.zeros((5, 3)), "shape"),
    (np.array([[0.0, 0.0], [1.0, 0.0]]), "at least 3"),
    (np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), "no area"),
])
def test_bad_centrelines_raise(bad, exc_text) -> None:
    with pytest.raises(LaneError, match=exc_text):
        Lane("bad", bad, "ccw")


def test_direction_must_match_point_order() -> None:
    pts = circle(5.0)
    assert polygon_area(pts) > 0
    with pytest.raises(LaneError, match="driving order"):
        Lane("x", pts, "cw")
    with pytest.raises(LaneError):
        Lane("x", pts, "left")
    with pytest.raises(LaneError):
        Lane("x", pts, "ccw", width_m=0.0)


def test_bad_queries_raise(ccw_circle) -> None:
    with pytest.raises(LaneError):
        ccw_circle.project(float("nan"), 0.0)
    with pytest.raises(LaneError):
        ccw_circle.project(np.zeros(3), np.zeros(2))
    with pytest.raises(LaneError):
        ccw_circle.pose_at(float("inf"))
    assert isinstance(LaneError("x"), ValueError)


# ------------------------------------------------------------------------------------------ laps

def feed(counter: LapCounter, lane: Lane, s0: float, speed: float, seconds: float, dt: float = 0.05,
         t0: float = 0.0) -> None:
    n = int(round(seconds / dt))
    for k in range(1, n + 1):
        counter.update(float(lane.wrap_s(s0 + speed * k * dt)), t0 + k * dt)


def test_lap_counting_on_closed_lane() -> None:
    lane = Lane("o", stadium_centerline(20.0, 8.0), "ccw")
    L, v = lane.length_m, 2.0
    c = LapCounter(lane, line_s=0.0, s0=0.0, t0=0.0)
    feed(c, lane, 0.0, v, 3.5 * L / v)
    assert c.laps == 3
    assert c.lap_times == pytest.approx([L / v] * 3, abs=1e-6)  # crossing instants interpolated
    assert c.lap_fraction == pytest.approx(0.5, abs=1e-3)


def test_lap_counter_ignores_reversing_over_the_line() -> None:
    lane = Lane("o", stadium_centerline(20.0, 8.0), "ccw")
    L = lane.length_m
    c = LapCounter(lane, line_s=10.0, s0=10.0)
    t = 0.0
    for s in np.concatenate([np.arange(10.0, 10.0 + L + 2.0, 0.5),  # one lap and 2 m more
                             np.arange(10.0 + L + 2.0, 10.0 + L - 3.0, -0.5),  # back over the line
                             np.arange(10.0 + L - 3.0, 10.0 + L + 5.0, 0.5)]):  # and forward again
        t += 0.25
        c.update(float(lane.wrap_s(s)), t)
    assert c.laps == 1


def test_lap_counter_off_line_start_only_starts_the_timer() -> None:
    lane = Lane("o", stadium_centerline(20.0, 8.0), "ccw")
    L, v = lane.length_m, 1.5
    c = LapCounter(lane, line_s=0.0, s0=L - 10.0)
    feed(c, lane, L - 10.0, v, (10.0 + L + 1.0) / v)
    assert c.laps == 1
    assert c.lap_times[0] == pytest.approx(L / v, abs=1e-6)


def test_lap_counter_needs_a_closed_lane() -> None:
    lane = Lane("s", [[0.0, 0.0], [10.0, 0.0]], "ccw", closed=False)
    with pytest.raises(LaneError):
        LapCounter(lane, 0.0, 0.0)
