"""geometry: the pinhole + mounting model against the simulator's renderer (projection and rendered paint),
camera_info intrinsics, the Gazelle-Sim robot file, the cfg defaults."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lane_following.geometry import CameraGeometry, CameraGeometryConfig, GeometryError, read_robot_file, roi_origin
from lane_following.sim.camera import CameraModel, GroundRenderer
from lane_following.sim.course import GroundMap

CAMERAS = [CameraModel(), CameraModel(x_m=0.8, y_m=0.12, z_m=1.25, pitch_deg=18.0, focal_px=610.0, width=800,
                                      height=600)]
POSES = [(0.0, 0.0, 0.0), (12.5, -3.0, 2.1)]


def _visible_ground(cam: CameraModel) -> np.ndarray:
    """Vehicle-frame ground points (m) that the camera sees, on a grid."""
    xs, ys = np.meshgrid(np.linspace(cam.x_m + 1.5, cam.x_m + 15.0, 12), np.linspace(-4.0, 4.0, 9))
    return np.column_stack([xs.ravel(), ys.ravel()])


def _to_world(pose, pv: np.ndarray) -> np.ndarray:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + c * pv[:, 0] - s * pv[:, 1], y + s * pv[:, 0] + c * pv[:, 1]])


@pytest.mark.parametrize("cam", CAMERAS, ids=["sim_default", "other"])
@pytest.mark.parametrize("pose", POSES)
def test_ground_image_ground_round_trip_against_the_renderer_projection(cam, pose) -> None:
    geo = CameraGeometry.from_sim_camera(cam)
    pv = _visible_ground(cam)
    uv = cam.project_world(pose, _to_world(pose, pv))  # what the renderer draws where
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    assert inside.sum() >= 20
    back = geo.image_to_ground(uv[inside])
    assert np.max(np.hypot(*(back - pv[inside]).T)) < 0.01  # the 1 cm (it is ~1e-12)
    np.testing.assert_allclose(geo.ground_to_image(pv[inside]), uv[inside], atol=1e-6)


def test_rendered_paint_lands_on_the_painted_ground_lines_within_1_cm() -> None:
    ppm, asphalt, paint = 100.0, 100, 235
    xmin, xmax, ymin, ymax = -5.0, 40.0, -6.0, 6.0
    img = np.full((int((ymax - ymin) * ppm), int((xmax - xmin) * ppm), 3), asphalt, np.uint8)
    ground = GroundMap(img.copy(), ppm, -xmin * ppm, ymax * ppm)
    for y_line in (-1.5, 1.5):
        lo = int(round(ground.world_to_pixel(np.array([[0.0, y_line + 0.075]]))[0, 1]))
        hi = int(round(ground.world_to_pixel(np.array([[0.0, y_line - 0.075]]))[0, 1]))
        img[lo:hi + 1, :] = paint
    cam = CameraModel()
    frame = GroundRenderer(GroundMap(img, ppm, -xmin * ppm, ymax * ppm), cam).render((0.0, 0.0, 0.0))
    geo = CameraGeometry.from_sim_camera(cam)
    for v in (260, 300, 340, 380):  # rows where both lines lie wholly inside the image
        row = frame[v, :, 1].astype(int) > (asphalt + paint) // 2
        edges = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(int), [0]])))
        centres = [(a + b - 1) / 2.0 for a, b in zip(edges[::2], edges[1::2])]
        assert len(centres) == 2, (v, centres)
        g = geo.image_to_ground([[u, float(v)] for u in centres])
        np.testing.assert_allclose(sorted(g[:, 1]), [-1.5, 1.5], atol=0.01)


def test_horizon_and_points_behind_are_nan() -> None:
    geo = CameraGeometry()
    assert math.isclose(geo.horizon_v, 240.0 - 440.0 * math.tan(math.radians(36.0)))
    assert np.isnan(geo.image_to_ground([[320.0, geo.horizon_v - 5.0]])).all()
    assert np.isnan(geo.ground_to_image([[-3.0, 0.0]])).all()


def test_camera_info_replaces_intrinsics_only() -> None:
    geo = CameraGeometry.from_sim_camera(CameraModel())
    info = CameraModel(focal_px=500.0, width=800, height=600).camera_info()
    g2 = geo.with_camera_info(info["K"], info["width"], info["height"])
    assert (g2.fx, g2.fy, g2.cx, g2.cy, g2.width, g2.height) == (500.0, 500.0, 400.0, 300.0, 800, 600)
    assert (g2.height_m, g2.pitch_rad, g2.x_m) == (geo.height_m, geo.pitch_rad, geo.x_m)
    with pytest.raises(GeometryError):
        geo.with_camera_info([0.0] * 9, 640, 480)


def test_cfg_defaults_are_the_simulator_camera() -> None:
    assert CameraGeometryConfig().geometry() == CameraGeometry.from_sim_camera(CameraModel())


def test_actor_robot_file_gives_the_simulator_default_camera(shared_data) -> None:
    path = shared_data / "lot_h" / "ACTor_camera_robot.yaml"
    if not path.is_file():
        pytest.skip("no ACTor robot file in ../shared/data/lot_h")
    values = read_robot_file(str(path))
    cam = CameraModel()
    assert values["x_m"] == cam.x_m and values["height_m"] == cam.z_m and values["focal_px"] == cam.focal_px
    assert math.isclose(values["pitch_rad"], math.radians(cam.pitch_deg))
    cfg = CameraGeometryConfig(robot_file=str(path), camera_height_m=1.0)
    assert cfg.geometry(cfg.robot_file_values()).height_m == cam.z_m  # the file wins over the cfg value


def test_robot_file_parsing(tmp_path) -> None:
    p = tmp_path / "robot.yaml"
    p.write_text("camera_x: 0.5\ncamera_z: 1.2  # high\ncamera_phi: deg(20)\ncamera_f: 300\nother: x\n")
    v = read_robot_file(str(p))
    assert v == {"x_m": 0.5, "height_m": 1.2, "pitch_rad": pytest.approx(math.radians(20.0)), "focal_px": 300.0}
    p.write_text("camera_z: high\n")
    with pytest.raises(GeometryError, match="camera_z"):
        read_robot_file(str(p))
    assert CameraGeometryConfig(robot_file=str(tmp_path / "missing.yaml")).robot_file_values() is None


def test_roi_origin_is_bottom_aligned_and_centred() -> None:
    assert roi_origin((640, 480), (640, 264)) == (0.0, 216.0)
    assert roi_origin((640, 480), (600, 480)) == (20.0, 0.0)
