"""Tests of lane_following.sim.extract (``lanefollow course extract``).

Synthetic: a top-down image drawn here (two 3 m lanes on a rounded rectangle: solid outer and inner
edges, a dashed centre line, a yellow bar, a tyre mark cutting an edge line, white clutter) whose lane
centrelines are known in closed form.  Real: the Lot H photo in ../shared/data (skipped when absent).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Dict, Tuple

import cv2
import numpy as np
import pytest
import yaml

from lane_following.params import ConfigError
from lane_following.sim import extract as ex
from lane_following.sim.mapfile import parse_angle

DATA = Path(os.environ.get("LANE_FOLLOWING_DATA", str(Path(__file__).resolve().parents[2] / ".." / "shared" / "data")))
LOT_H = DATA / "lot_h"
REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "config" / "courses" / "lot_h_real.yaml"

PPM = 40.0  # px/m of the synthetic photo
ORIGIN_PX = (60.0, 1000.0)  # (x_center_img, y_center_img)
CENTRE = (15.0, 12.0)  # m, middle of the course
HALF = (11.0, 8.0)  # m, half sizes of the dashed centre line
RADIUS = 6.0  # m, corner radius of the dashed centre line
WIDTH = 3.0  # m, lane width


def rounded_rect(half_x: float, half_y: float, radius: float, n_arc: int = 400) -> np.ndarray:
    """Closed counter-clockwise rounded rectangle about CENTRE, (N, 2) metres (straights are single
    segments between the corner arcs)."""
    pts = []
    for q, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
        phi = np.linspace(q * math.pi / 2, (q + 1) * math.pi / 2, n_arc)
        cx, cy = CENTRE[0] + sx * (half_x - radius), CENTRE[1] + sy * (half_y - radius)
        pts.append(np.stack([cx + radius * np.cos(phi), cy + radius * np.sin(phi)], axis=1))
    return np.vstack(pts)


def rounded_rect_length(half_x: float, half_y: float, radius: float) -> float:
    return 4 * (half_x - radius) + 4 * (half_y - radius) + 2 * math.pi * radius


def offset(d: float) -> Tuple[float, float, float]:
    """Half sizes and radius of the centre line offset outwards by d metres."""
    return HALF[0] + d, HALF[1] + d, RADIUS + d


def draw_course(seed: int = 0, centre: bool = True, edges: bool = True) -> Tuple[np.ndarray, ex.MapInfo]:
    """The synthetic photo, (H, W, 3) uint8 BGR, and its frame."""
    rng = np.random.default_rng(seed)
    info = ex.MapInfo("synthetic.png", PPM, ORIGIN_PX[0], ORIGIN_PX[1], math.radians(30.0), "synthetic.yaml")
    h, w = 1040, 1280
    img = np.clip(rng.normal(105.0, 7.0, (h, w, 1)) + np.array([0.0, 2.0, 4.0]), 0, 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (3, 3), 0)
    paint = (232, 236, 238)
    thick = int(round(0.12 * PPM))

    def poly(points: np.ndarray, closed: bool, colour, thickness: int) -> None:
        q = np.round(info.world_to_pixel(points) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [q], closed, colour, thickness, cv2.LINE_AA, shift=4)

    # Clutter first, paint on top of it: dark tyre marks, a light concrete slab, a stray white stroke.
    poly(np.array([[2.0, 1.0], [28.0, 24.0]]), False, (60, 60, 62), 8)
    cv2.rectangle(img, (560, 420), (640, 470), (215, 215, 215), -1)
    poly(np.array([[10.0, 9.0], [12.0, 11.5]]), False, paint, thick)
    if edges:
        poly(rounded_rect(*offset(WIDTH)), True, paint, thick)
        poly(rounded_rect(*offset(-WIDTH)), True, paint, thick)
    if centre:
        line = ex.resample_closed(rounded_rect(*offset(0.0)), 6000)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])
        for start in np.arange(0.0, s[-1] - 1.5, 2.7):  # 1.5 m dashes, 1.2 m gaps
            sel = (s >= start) & (s <= start + 1.5)
            poly(line[sel], False, paint, thick)
    # A yellow stop bar across both lanes of the left straight, and a tyre mark cutting the outer edge.
    x0 = CENTRE[0] - HALF[0]
    poly(np.array([[x0 - WIDTH, CENTRE[1] + 2.0], [x0 + WIDTH, CENTRE[1] + 2.0]]), False, (0, 190, 225), thick)
    poly(np.array([[CENTRE[0] + 2.0, CENTRE[1] - HALF[1] - WIDTH - 1.0],
                   [CENTRE[0] + 2.5, CENTRE[1] - HALF[1] - WIDTH + 1.0]]), False, (55, 55, 55), 7)
    return img, info


@pytest.fixture(scope="module")
def synthetic() -> Tuple[np.ndarray, ex.MapInfo, ex.Extraction]:
    img, info = draw_course()
    return img, info, ex.extract_from_image(img, info)


TRUTH = {"outer": offset(WIDTH / 2), "inner": offset(-WIDTH / 2)}


@pytest.mark.parametrize("lane", ["outer", "inner"])
def test_synthetic_centreline_recovered_within_cm(synthetic, lane):
    _, _, result = synthetic
    truth = rounded_rect(*TRUTH[lane])
    d = ex.curve_distance(result.lanes[lane].points, truth)
    assert d.mean_ab < 0.03 and d.mean_ba < 0.03, d
    assert d.hausdorff < 0.08, d


@pytest.mark.parametrize("lane", ["outer", "inner"])
def test_synthetic_length_direction_and_start(synthetic, lane):
    _, _, result = synthetic
    got = result.lanes[lane]
    assert got.length_m == pytest.approx(rounded_rect_length(*TRUTH[lane]), rel=0.005)
    assert got.direction == {"outer": "ccw", "inner": "cw"}[lane]
    assert (ex.signed_area(got.points) > 0) == (lane == "outer")
    # Starts on the left straight at the course's mid height.
    assert got.points[0, 0] == pytest.approx(CENTRE[0] - TRUTH[lane][0], abs=0.05)
    assert got.points[0, 1] == pytest.approx(CENTRE[1], abs=0.3)
    assert got.width_m == pytest.approx(WIDTH, abs=0.05)
    step = np.hypot(*np.diff(np.vstack([got.points, got.points[:1]]), axis=0).T)
    assert np.allclose(step, 0.5, atol=0.02)


def test_synthetic_paint_lines_identified(synthetic):
    _, _, result = synthetic
    for name, d in (("outer_edge", WIDTH), ("centre", 0.0), ("inner_edge", -WIDTH)):
        dist = ex.curve_distance(result.lines[name], rounded_rect(*offset(d)))
        assert dist.mean < 0.03, (name, dist)


def test_paint_mask_keeps_white_rejects_yellow_and_slab():
    img, info = draw_course()
    mask = ex.white_paint_mask(img, PPM)
    x0 = CENTRE[0] - HALF[0]
    u, v = np.round(info.world_to_pixel(np.array([[x0 - WIDTH, CENTRE[1] - 1.0],  # outer edge paint
                                                  [x0 - WIDTH / 2, CENTRE[1] + 2.0]]))).astype(int).T  # yellow
    assert mask[v[0], u[0]] == 255
    assert mask[v[1], u[1]] == 0
    assert np.count_nonzero(mask[425:465, 565:635]) < 0.05 * 40 * 70  # inside the concrete slab


def test_skeleton_of_ring_is_one_closed_stroke():
    mask = np.zeros((200, 200), np.uint8)
    cv2.circle(mask, (100, 100), 60, 255, 7)
    skel = ex.skeletonize(mask)
    nb = cv2.filter2D(skel, -1, np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]], np.float32),
                      borderType=cv2.BORDER_CONSTANT)
    assert np.all(nb[skel > 0] == 2)
    strokes = ex.trace_strokes(skel)
    assert len(strokes) == 1 and strokes[0][1]
    pts = strokes[0][0]
    assert np.all(np.abs(np.hypot(pts[:, 0] - 100, pts[:, 1] - 100) - 60) <= 1.5)
    # Raw 8-connected pixel paths overestimate length (diagonal zig-zags); smoothed, it is the circle's.
    smooth = ex.smooth_closed(ex.resample_closed(pts, 800), 8.0)
    assert ex.polyline_length(smooth) == pytest.approx(2 * math.pi * 60, rel=0.01)


def test_linking_bridges_dashes_but_not_neighbouring_lines():
    def dashes(y: float) -> list:
        return [(np.array([[x, y], [x + 15.0, y]]), False) for x in np.arange(0.0, 300.0, 27.0)]

    chains = ex.link_strokes(dashes(0.0) + dashes(30.0), ppm=10.0)
    assert len(chains) == 2
    for c in chains:
        assert not c.closed and len(c.strokes) == 12
        assert np.ptp(c.points[:, 1]) < 1e-6
    # A 3 m gap exceeds max_gap_m = 2.5 m.
    far = [(np.array([[0.0, 0.0], [15.0, 0.0]]), False), (np.array([[45.0, 0.0], [60.0, 0.0]]), False)]
    assert len(ex.link_strokes(far, ppm=10.0)) == 2


def test_blank_photo_raises_extraction_error():
    img = np.full((300, 300, 3), 100, np.uint8)
    with pytest.raises(ex.ExtractionError, match="no white paint"):
        ex.extract_from_image(img, ex.MapInfo("x", PPM, 0.0, 300.0))


def test_missing_centre_line_raises_extraction_error():
    img, info = draw_course(centre=False)
    with pytest.raises(ex.ExtractionError, match="loop"):
        ex.extract_from_image(img, info)


@pytest.mark.parametrize("bad", [np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3), np.float32), "image"])
def test_malformed_image_raises_value_error(bad):
    with pytest.raises(ValueError):
        ex.extract_from_image(bad, ex.MapInfo("x", PPM, 0.0, 0.0))


def test_config_ranges_are_checked():
    with pytest.raises(ConfigError, match="work_ppm"):
        ex.ExtractConfig(work_ppm=0.0)
    with pytest.raises(ConfigError, match="finite"):
        ex.ExtractConfig(max_gap_m=float("nan"))
    with pytest.raises(ConfigError, match="int"):
        ex.ExtractConfig(min_contrast=45.5)


@pytest.mark.parametrize("changes", [{"smooth_sigma_m": 0.0, "close_m": 0.0, "spur_m": 0.0, "min_blob_m2": 0.0},
                                     {"work_ppm": 5.0}, {"max_gap_m": 0.0}, {"spacing_m": 10.0}])
def test_config_bounds_run_or_fail_cleanly(synthetic, changes):
    img, info, _ = synthetic
    try:
        result = ex.extract_from_image(img, info, ex.ExtractConfig(**changes))
    except ex.ExtractionError:
        assert changes.get("max_gap_m") == 0.0 or changes.get("work_ppm") == 5.0
    else:
        assert set(result.lanes) == {"outer", "inner"}
        assert all(np.all(np.isfinite(lane.points)) for lane in result.lanes.values())


def test_map_yaml_parsing(tmp_path):
    (tmp_path / "m.yaml").write_text("field_image_file: 'p.jpg'\npixels_per_meter: 93.0\n"
                                     "x_center_img: 150\ny_center_img: 3200\nnorth_angle: deg(45)\n")
    info = ex.read_map_yaml(str(tmp_path / "m.yaml"))
    assert info.image_path == str(tmp_path / "p.jpg")
    assert info.north_angle_deg == pytest.approx(45.0)
    assert np.allclose(info.pixel_to_world(np.array([[243.0, 3107.0]])), [[1.0, 1.0]])
    assert np.allclose(info.world_to_pixel(info.pixel_to_world(np.array([[5.0, 7.0]]))), [[5.0, 7.0]])
    (tmp_path / "bad.yaml").write_text("field_image_file: p.jpg\npixels_per_meter: 0\nx_center_img: 0\n"
                                       "y_center_img: 0\n")
    with pytest.raises(ex.MapFileError, match="pixels_per_meter"):
        ex.read_map_yaml(str(tmp_path / "bad.yaml"))
    (tmp_path / "nokey.yaml").write_text("pixels_per_meter: 10\n")
    with pytest.raises(ex.MapFileError, match="field_image_file"):
        ex.read_map_yaml(str(tmp_path / "nokey.yaml"))
    with pytest.raises(ex.MapFileError, match="does not exist"):
        ex.extract_course(str(tmp_path / "m.yaml"))  # p.jpg is missing


def test_parse_angle():
    assert parse_angle("deg(90)") == pytest.approx(math.pi / 2)
    assert parse_angle("rad(0.5)") == pytest.approx(0.5)
    assert parse_angle(1.25) == 1.25
    for bad in ("north", "deg(x)", True, None, "nan"):
        with pytest.raises(ex.MapFileError):
            parse_angle(bad)


def test_similarity_fit_recovers_transform():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(50, 2)) * 10
    theta = math.radians(37.0)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    dst = 1.02 * src @ rot.T + np.array([3.0, -4.0])
    scale, got, t = ex.fit_similarity(src, dst)
    assert scale == pytest.approx(1.02) and math.degrees(got) == pytest.approx(37.0)
    assert np.allclose(t, [3.0, -4.0])


def _to_latlon(points_map: np.ndarray, north_deg: float, origin=(42.4722, -83.2501)) -> np.ndarray:
    """Inverse of a north-at-``north_deg`` map placement: map metres -> lat/lon (tiny-area inverse)."""
    theta = math.radians(north_deg - 90.0)  # map angle of east
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    en = (points_map - np.array([15.0, 12.0])) @ rot  # rot.T inverse
    ref = ex.latlon_to_local(np.array([[origin[0] + 1e-3, origin[1] + 1e-3]]), origin)[0] / 1e-3
    return np.stack([origin[0] + en[:, 1] / ref[1], origin[1] + en[:, 0] / ref[0]], axis=1)


def _right_offset(points: np.ndarray, d: float) -> np.ndarray:
    """Points shifted d metres to the right of a closed polyline's direction of travel."""
    t = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    t /= np.hypot(t[:, 0], t[:, 1])[:, None]
    return points + d * np.stack([t[:, 1], -t[:, 0]], axis=1)


def test_gps_fit_recovers_north_and_right_offset(synthetic):
    _, _, result = synthetic
    lanes = {k: v.points for k, v in result.lanes.items()}
    gps = {k: _to_latlon(_right_offset(v, 0.6)[::3], 45.0) for k, v in lanes.items()}
    fit = ex.fit_gps(gps, lanes, math.radians(30.0))
    # The common right offset is modelled, so it biases neither the scale nor the angle.
    assert fit.north_angle_deg == pytest.approx(45.0, abs=0.1)
    assert fit.scale == pytest.approx(1.0, abs=0.002)
    for k in lanes:
        assert fit.right_offset_m[k] == pytest.approx(0.6, abs=0.03)
        assert fit.residual[k].mean_ab == pytest.approx(0.6, abs=0.03)


def test_yaml_writer_round_trip(synthetic, tmp_path):
    _, _, result = synthetic
    data = ex.course_yaml_dict(result, "synthetic_course")
    text = ex.dump_course_yaml(data)
    assert yaml.safe_load(text) == data
    path = tmp_path / "c.yaml"
    ex.write_course_yaml(str(path), result, "synthetic_course")
    lanes = ex.read_course_lanes(str(path))
    assert lanes["outer"].shape == result.lanes["outer"].points.shape
    assert np.abs(lanes["inner"] - result.lanes["inner"].points).max() <= 0.005 + 1e-9
    assert data["lanes"]["outer"]["direction"] == "ccw" and data["lanes"]["inner"]["direction"] == "cw"
    (tmp_path / "broken.yaml").write_text("lanes: {outer: {points: [[1, 2], [3]]}}\n")
    with pytest.raises(ex.MapFileError):
        ex.read_course_lanes(str(tmp_path / "broken.yaml"))


def _write_synthetic_inputs(tmp_path: Path) -> Dict[str, Path]:
    img, info = draw_course()
    cv2.imwrite(str(tmp_path / "synthetic.png"), img)
    (tmp_path / "synthetic.yaml").write_text(
        "field_image_file: synthetic.png\npixels_per_meter: %.1f\nx_center_img: %.1f\ny_center_img: %.1f\n"
        "north_angle: deg(30)\n" % (PPM, ORIGIN_PX[0], ORIGIN_PX[1]))
    wp = tmp_path / "wp" / "waypoints_sim"
    wp.mkdir(parents=True)
    for lane, fname in ex.WAYPOINT_FILES.items():
        pts = ex.resample_closed(rounded_rect(*TRUTH[lane]), 60)
        pts = pts if lane == "outer" else pts[::-1]
        (wp / fname).write_text("waypoints:\n" + "".join("- [%.3f, %.3f]\n" % tuple(p) for p in pts))
    return {"map": tmp_path / "synthetic.yaml", "wp": tmp_path / "wp"}


def test_cli_body_writes_files_and_prints_comparison(tmp_path, capsys):
    from lane_following.cli.main import main

    paths = _write_synthetic_inputs(tmp_path)
    argv = ["course", "extract", str(paths["map"]), "--out", str(tmp_path / "o.yaml"), "--csv", str(tmp_path / "o.csv"),
            "--compare-waypoints", str(paths["wp"]), "--debug-png", str(tmp_path / "d.png"), "--name", "syn"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "waypoints_sim" in printed and "extracted -> sim: mean" in printed
    data = yaml.safe_load((tmp_path / "o.yaml").read_text())
    assert data["name"] == "syn" and set(data["lanes"]) == {"outer", "inner"}
    rows = (tmp_path / "o.csv").read_text().splitlines()
    assert rows[0] == "lane,direction,s_m,x_m,y_m"
    assert len(rows) == 1 + len(data["lanes"]["outer"]["points"]) + len(data["lanes"]["inner"]["points"])
    png = cv2.imread(str(tmp_path / "d.png"))
    assert png is not None and png.shape[2] == 3
    cmp = ex.compare_waypoints(ex.extract_course(str(paths["map"])), str(paths["wp"]))
    assert cmp.sim["outer"].mean < 0.05 and cmp.sim["inner"].mean < 0.05
    assert cmp.gps is None
    with pytest.raises(ex.MapFileError, match="neither"):
        ex.compare_waypoints(ex.extract_course(str(paths["map"])), str(tmp_path))


# --------------------------------------------------------------------------
# The real Lot H photo
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def lot_h() -> ex.Extraction:
    if not (LOT_H / "lotH.yaml").is_file() or not (LOT_H / "lotH.jpg").is_file():
        pytest.skip("Lot H photo not available at %s" % LOT_H)
    return ex.extract_course(str(LOT_H / "lotH.yaml"))


def test_lot_h_matches_sim_waypoints(lot_h):
    if not (LOT_H / "waypoints_sim").is_dir():
        pytest.skip("waypoints_sim not available")
    cmp = ex.compare_waypoints(lot_h, str(LOT_H))
    for lane in ("outer", "inner"):
        assert lot_h.lanes[lane].length_m == pytest.approx(cmp.lengths["waypoints_sim"][lane], rel=0.03)
        assert cmp.sim[lane].mean_ab < 0.5 and cmp.sim[lane].mean_ba < 0.5, cmp.sim[lane]
        assert lot_h.lanes[lane].width_m == pytest.approx(3.0, abs=0.2)
    assert lot_h.lanes["outer"].direction == "ccw" and ex.signed_area(lot_h.lanes["outer"].points) > 0
    assert lot_h.lanes["inner"].direction == "cw" and ex.signed_area(lot_h.lanes["inner"].points) < 0
    if cmp.gps is not None:
        # GPS north lands near the map's declared 45 deg, and the as-driven points sit right of centre.
        assert cmp.gps.north_angle_deg == pytest.approx(45.0, abs=3.0)
        assert all(0.2 < v < 1.0 for v in cmp.gps.right_offset_m.values())


def test_shipped_lot_h_yaml_is_what_the_extractor_produces(lot_h):
    assert SHIPPED.is_file(), "config/courses/lot_h_real.yaml is missing"
    shipped = yaml.safe_load(SHIPPED.read_text())
    now = ex.course_yaml_dict(lot_h, "lot_h_real")
    assert {k: v for k, v in shipped.items() if k != "lanes"} == {k: v for k, v in now.items() if k != "lanes"}
    for lane in ("outer", "inner"):
        a, b = shipped["lanes"][lane], now["lanes"][lane]
        assert {k: v for k, v in a.items() if k != "points"} == {k: v for k, v in b.items() if k != "points"}
        pa, pb = np.asarray(a["points"]), np.asarray(b["points"])
        assert pa.shape == pb.shape
        # Equal to the cm they are rounded to (a value on a rounding boundary may flip by one cm
        # between numpy/OpenCV builds).
        assert np.abs(pa - pb).max() <= 0.01 + 1e-9, "regenerate with: lanefollow course extract ... --out"


def test_shipped_lot_h_yaml_is_well_formed():
    if not SHIPPED.is_file():
        pytest.fail("config/courses/lot_h_real.yaml is missing")
    lanes = ex.read_course_lanes(str(SHIPPED))
    data = yaml.safe_load(SHIPPED.read_text())
    assert data["lanes"]["outer"]["direction"] == "ccw" and data["lanes"]["inner"]["direction"] == "cw"
    for name, pts in lanes.items():
        step = np.hypot(*np.diff(np.vstack([pts, pts[:1]]), axis=0).T)
        assert 0.4 < step.mean() < 0.6 and step.max() < 0.7
        assert np.all(np.round(pts, 2) == pts)
        assert (ex.signed_area(pts) > 0) == (name == "outer")
        assert os.path.basename(str(SHIPPED)) == "lot_h_real.yaml"
