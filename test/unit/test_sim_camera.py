"""sim.camera: pinhole projection against the analytic formula, rendered paint where geometry puts it,
anti-aliased far rows, sky above the horizon, distortion, jolts, camera_info, bad input."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from lane_following.sim.camera import CameraError, CameraModel, GroundRenderer
from lane_following.sim.course import GroundMap

PPM = 50.0
ASPHALT = 100
PAINT = 235


def _analytic_pixel(pose, point, x_m=1.5, y_m=0.0, z_m=2.0, pitch_deg=36.0, f=440.0, cx=320.0, cy=240.0):
    """Textbook pinhole of a camera pitched down by theta: independent of the module's matrices."""
    x0, y0, yaw = pose
    dx, dy = point[0] - x0, point[1] - y0
    fwd = math.cos(yaw) * dx + math.sin(yaw) * dy - x_m
    left = -math.sin(yaw) * dx + math.cos(yaw) * dy - y_m
    th = math.radians(pitch_deg)
    zc = fwd * math.cos(th) + z_m * math.sin(th)
    yc = -fwd * math.sin(th) + z_m * math.cos(th)
    xc = -left
    return cx + f * xc / zc, cy + f * yc / zc


def _straight_lane_map(half_width=1.5, paint_m=0.15, length=(-5.0, 40.0)):
    """Uniform asphalt with two paint lines along +x at y = +-half_width (world frame, metres)."""
    xmin, xmax, ymin, ymax = length[0], length[1], -6.0, 6.0
    w, h = int((xmax - xmin) * PPM), int((ymax - ymin) * PPM)
    img = np.full((h, w, 3), ASPHALT, np.uint8)
    g = GroundMap(img.copy(), PPM, -xmin * PPM, ymax * PPM)
    for y in (-half_width, half_width):
        v_lo = int(round(g.world_to_pixel(np.array([[0.0, y + paint_m / 2]]))[0, 1]))
        v_hi = int(round(g.world_to_pixel(np.array([[0.0, y - paint_m / 2]]))[0, 1]))
        img[v_lo:v_hi + 1, :] = PAINT
    return GroundMap(img, PPM, -xmin * PPM, ymax * PPM)


@pytest.fixture(scope="module")
def lane_map():
    return _straight_lane_map()


def _paint_centres(row: np.ndarray, thr: int = (ASPHALT + PAINT) // 2):
    """Centres (px) of the bright runs of one image row."""
    on = row.astype(int) > thr
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    return [(a + b - 1) / 2.0 for a, b in zip(edges[::2], edges[1::2])]


def _predicted_u(cam: CameraModel, pose, y_line: float, v: float) -> float:
    pts = np.column_stack([np.linspace(0.5, 40.0, 4000), np.full(4000, y_line)])
    uv = cam.project_world(pose, pts)
    ok = np.isfinite(uv[:, 1])
    order = np.argsort(uv[ok, 1])
    return float(np.interp(v, uv[ok, 1][order], uv[ok, 0][order]))


# ---------------------------------------------------------------- projection


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (3.0, -2.0, 0.7), (-10.0, 5.0, -2.5)])
def test_project_world_matches_the_analytic_pinhole(pose) -> None:
    cam = CameraModel()
    rng = np.random.default_rng(1)
    fwd = rng.uniform(2.6, 20.0, size=50)
    lat = rng.uniform(-4.0, 4.0, size=50)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = np.column_stack([pose[0] + c * fwd - s * lat, pose[1] + s * fwd + c * lat])
    got = cam.project_world(pose, pts)
    want = np.array([_analytic_pixel(pose, p) for p in pts])
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_the_optical_axis_ground_point_lands_on_the_principal_point() -> None:
    cam = CameraModel()
    d = 1.5 + 2.0 / math.tan(math.radians(36.0))  # ahead of the rear axle where the axis meets the ground
    uv = cam.project_world((0.0, 0.0, 0.0), np.array([[d, 0.0]]))
    np.testing.assert_allclose(uv[0], [320.0, 240.0], atol=1e-9)


def test_default_camera_sees_the_documented_ground_window() -> None:
    """The ACTor camera sees ground from about 2.5 m to 17 m ahead, about 2.8 m wide at the bottom row."""
    cam = CameraModel()
    pts = np.array([[2.45, 0.0], [16.9, 0.0], [2.45, 1.35], [2.45, -1.35]])
    uv = cam.project_world((0.0, 0.0, 0.0), pts)
    assert 470 < uv[0, 1] < 490 and -10 < uv[1, 1] < 10
    assert 0 <= uv[2, 0] < 20 and 620 < uv[3, 0] <= 640


def test_points_behind_the_camera_are_nan() -> None:
    # The lens plane of the 36 deg camera meets the ground 2 tan(36 deg) = 1.45 m behind the lens (x = 0.05 m).
    uv = CameraModel().project_world((0.0, 0.0, 0.0), np.array([[-3.0, 0.0], [0.0, 0.0], [0.1, 0.0], [5.0, 0.0]]))
    assert np.isnan(uv[0]).all() and np.isnan(uv[1]).all()
    assert np.isfinite(uv[2]).all() and uv[2, 1] > 480  # in front of the lens, below the image
    assert np.isfinite(uv[3]).all()


def test_points_above_the_horizon_are_nan() -> None:
    uv = CameraModel(pitch_deg=0.0).project_world((0.0, 0.0, 0.0), np.array([[-5.0, 0.0], [50.0, 0.0]]))
    assert np.isnan(uv[0]).all()
    assert 240.0 < uv[1, 1] < 260.0  # just below the horizon row of a level camera


def test_a_downward_pitch_jolt_moves_ground_features_up() -> None:
    cam = CameraModel()
    p = np.array([[8.0, 0.5]])
    v0 = cam.project_world((0, 0, 0), p)[0, 1]
    v1 = cam.project_world((0, 0, 0), p, pitch_jolt_rad=0.03)[0, 1]
    assert v1 < v0 - 5.0
    u_roll = cam.project_world((0, 0, 0), np.array([[8.0, 2.0]]), roll_jolt_rad=0.05)[0]
    u_flat = cam.project_world((0, 0, 0), np.array([[8.0, 2.0]]))[0]
    assert not np.allclose(u_roll, u_flat)


# ---------------------------------------------------------------- rendering


def test_rendered_paint_of_a_straight_lane_is_where_geometry_says(lane_map) -> None:
    cam = CameraModel()
    r = GroundRenderer(lane_map, cam)
    pose = (0.0, 0.0, 0.0)
    frame = r.render(pose)
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    for v in (60, 150, 250, 350, 420):
        found = _paint_centres(frame[v, :, 1])
        for y_line in (1.5, -1.5):
            u = _predicted_u(cam, pose, y_line, v)
            if not 40 < u < 600:  # the whole painted width must be in the image for its centre to count
                continue
            assert found, "no paint on row %d" % v
            err = min(abs(c - u) for c in found)
            assert err < 1.0, "row %d: paint at %s, geometry says %.1f" % (v, found, u)
    # Between the lines there is only asphalt.
    assert abs(float(frame[400, 300:340].mean()) - ASPHALT) < 2.0


def test_rendered_paint_follows_a_turned_pose(lane_map) -> None:
    cam = CameraModel()
    pose = (2.0, 0.4, 0.12)  # off-centre and yawed left: the lines slant
    frame = GroundRenderer(lane_map, cam).render(pose)
    checked = 0
    for v in (120, 200, 330):
        found = _paint_centres(frame[v, :, 1])
        for y_line in (1.5, -1.5):
            u = _predicted_u(cam, pose, y_line, v)
            if 40 < u < 600:
                assert min(abs(c - u) for c in found) < 1.0
                checked += 1
    assert checked >= 3


def test_render_is_deterministic_and_leaves_the_map_unchanged(lane_map) -> None:
    before = lane_map.image.copy()
    r = GroundRenderer(lane_map)
    a = r.render((1.0, 0.2, 0.05))
    b = r.render((1.0, 0.2, 0.05))
    np.testing.assert_array_equal(a, b)
    assert a is not b
    np.testing.assert_array_equal(before, lane_map.image)


def test_far_rows_are_prefiltered_not_aliased() -> None:
    """Stripes 1 px (2 cm) wide across the viewing direction: the far rows (each pixel spans 3.5-10 map
    pixels along the view) must average to mid-grey, where a plain bilinear warp aliases them."""
    h, w = 600, 2500
    img = np.zeros((h, w, 3), np.uint8)
    img[:, 1::2] = 255  # lines of constant x: across the driving direction +x
    g = GroundMap(img, PPM, 50.0, 300.0)
    cam = CameraModel()
    frame = GroundRenderer(g, cam).render((0.0, 0.0, 0.0)).astype(float)
    far = frame[0:60, 200:440, 1]
    assert abs(far.mean() - 127.5) < 5.0
    assert far.std() < 10.0, "far rows alias (std %.1f)" % far.std()
    naive = cv2.warpPerspective(img, cam.homography((0.0, 0.0, 0.0)) @ g.world_from_pixel_matrix, (640, 480),
                                flags=cv2.INTER_LINEAR).astype(float)
    assert naive[0:60, 200:440, 1].std() > 60.0  # the pattern does alias without pre-filtering
    # Near rows are magnified (a map pixel spans several image pixels): the stripes stay resolved there.
    assert frame[470:480, 200:440, 1].std() > 40.0


def test_sky_is_drawn_above_the_horizon(lane_map) -> None:
    cam = CameraModel(pitch_deg=0.0, max_range_m=60.0)
    r = GroundRenderer(lane_map, cam, sky_bgr=(200, 150, 100))
    frame = r.render((0.0, 0.0, 0.0))
    assert (frame[:230] == (200, 150, 100)).all()  # horizon at v = 240 for a level camera
    assert not (frame[300:] == (200, 150, 100)).all(axis=-1).any()


def test_rows_beyond_the_map_get_its_border_colour() -> None:
    img = np.full((200, 200, 3), 90, np.uint8)
    img[80:120, 80:120] = 200
    g = GroundMap(img, PPM, 100.0, 100.0)
    frame = GroundRenderer(g).render((-30.0, 0.0, 0.0))  # the 4 m map lies beyond the 17 m view
    assert (frame == 90).all()


def test_lens_distortion_moves_paint_to_the_distorted_position(lane_map) -> None:
    cam = CameraModel(k1=-0.12, k2=0.02)
    r = GroundRenderer(lane_map, cam)
    assert r.camera_info()["D"][:2] == [-0.12, 0.02]
    pose = (0.0, 0.0, 0.0)
    frame = r.render(pose)
    assert frame.shape == (480, 640, 3)
    ideal = CameraModel()
    for v in (150, 300):
        found = _paint_centres(frame[v, :, 1])
        u_d = _predicted_u(cam, pose, 1.5, v)
        u_i = _predicted_u(ideal, pose, 1.5, v)
        assert abs(u_d - u_i) > 3.0  # the distortion is visible at this row
        assert min(abs(c - u_d) for c in found) < 1.5


def test_distort_and_undistort_are_inverse() -> None:
    cam = CameraModel(k1=-0.2, k2=0.05)
    uv = np.random.default_rng(2).uniform([0, 0], [640, 480], size=(200, 2))
    np.testing.assert_allclose(cam.distort_pixels(cam.undistort_pixels(uv)), uv, atol=1e-6)


def test_camera_info_holds_the_intrinsics() -> None:
    info = CameraModel().camera_info()
    assert (info["width"], info["height"]) == (640, 480)
    assert info["K"] == [440.0, 0.0, 320.0, 0.0, 440.0, 240.0, 0.0, 0.0, 1.0]
    assert info["P"][:3] == [440.0, 0.0, 320.0] and len(info["P"]) == 12
    assert info["D"] == [0.0] * 5 and info["distortion_model"] == "plumb_bob"


def test_band_layout_prefilters_far_rows_more() -> None:
    g = GroundMap(np.full((400, 400, 3), 100, np.uint8), PPM, 200.0, 200.0)
    bands = GroundRenderer(g).bands
    assert bands[0].v0 == 0 and bands[-1].v1 == 480
    assert all(a.v1 == b.v0 for a, b in zip(bands, bands[1:]))
    assert bands[0].level > bands[-1].level or bands[0].n > bands[-1].n
    assert bands[-1].level == 0 and bands[-1].n == 1  # near rows: full resolution


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize("kwargs", [dict(focal_px=0.0), dict(z_m=0.0), dict(width=8), dict(pitch_deg=float("nan")),
                                    dict(k1=-1.0), dict(height=2.5), dict(max_range_m=0.0), dict(pitch_deg=95.0)])
def test_invalid_camera_parameters_raise(kwargs) -> None:
    with pytest.raises(CameraError):
        CameraModel(**kwargs)


def test_camera_error_is_a_value_error() -> None:
    assert issubclass(CameraError, ValueError)


@pytest.mark.parametrize("pose", [(float("nan"), 0.0, 0.0), (0.0, 0.0), "abc", (0.0, 0.0, float("inf"))])
def test_bad_poses_raise(lane_map, pose) -> None:
    r = GroundRenderer(lane_map)
    with pytest.raises(CameraError):
        r.render(pose)


def test_bad_jolts_and_points_raise(lane_map) -> None:
    r = GroundRenderer(lane_map)
    with pytest.raises(CameraError):
        r.render((0, 0, 0), pitch_jolt_rad=float("nan"))
    with pytest.raises(CameraError):
        r.project_world((0, 0, 0), np.zeros((3, 3)))
    with pytest.raises(CameraError):
        GroundRenderer(lane_map, max_supersample=3)
