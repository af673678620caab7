"""sim.conditions: every named condition is deterministic for a seed and changes the image in the way it
claims; potholes jolt the camera where they are drawn; bad input raises; the bench-render command."""
from __future__ import annotations

import argparse
import json
import math

import cv2
import numpy as np
import pytest

from lane_following.cli import cmd_course
from lane_following.sim.conditions import (CONDITIONS, POTHOLE_PITCH_RAD, POTHOLE_ROLL_RAD, POTHOLE_TRACK_M,
                                           ConditionError, ConditionModel, parse_condition_names)
from lane_following.sim.course import GroundMap
from lane_following.sim.geometry import Lane

PPM = 40.0
ASPHALT = 110
PAINT = 230
REQUIRED = {"sunny", "cloudy", "tree_shadows", "sun_glare", "puddles", "faded_paint", "potholes", "sensor_noise",
            "blur", "varying_light", "clear"}


def _ground() -> GroundMap:
    """40 x 20 m of textured asphalt with a white line along y = 1.5 m (world frame)."""
    rng = np.random.default_rng(0)
    h, w = int(20 * PPM), int(40 * PPM)
    img = np.clip(rng.normal(ASPHALT, 6, size=(h, w, 1)), 0, 255).astype(np.uint8).repeat(3, axis=2)
    g = GroundMap(img, PPM, 0.0, 10.0 * PPM)
    v = int(round(g.world_to_pixel(np.array([[0.0, 1.5]]))[0, 1]))
    img[v - 2:v + 3, :] = PAINT
    return GroundMap(img, PPM, 0.0, 10.0 * PPM)


def _lane() -> Lane:
    """A straight open lane along +x at y = 0, 36 m long (inside the ground above)."""
    return Lane("straight", np.column_stack([np.linspace(2.0, 38.0, 50), np.zeros(50)]), "ccw", closed=False)


@pytest.fixture(scope="module")
def ground() -> GroundMap:
    return _ground()


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    """A camera-like frame: textured asphalt, two white lane lines, a darker top."""
    rng = np.random.default_rng(1)
    f = np.clip(rng.normal(ASPHALT, 8, size=(480, 640, 3)), 0, 255).astype(np.uint8)
    cv2.line(f, (150, 479), (300, 0), (PAINT, PAINT, PAINT), 12)
    cv2.line(f, (500, 479), (340, 0), (PAINT, PAINT, PAINT), 12)
    return f


def _mean_abs(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(np.abs(a.astype(int) - b.astype(int))))


# ---------------------------------------------------------------- names


def test_all_paper_conditions_are_named() -> None:
    assert REQUIRED <= set(CONDITIONS)
    for spec in CONDITIONS.values():
        assert set(spec.stages) <= {"ground", "image", "jolt"} and len(spec.description) > 10


def test_names_parse_from_lists_and_strings() -> None:
    assert parse_condition_names("sunny, blur,sunny") == ("sunny", "blur")
    assert parse_condition_names(["clear"]) == ()
    assert parse_condition_names(None) == ()
    with pytest.raises(ConditionError, match="known"):
        parse_condition_names(["snow"])
    with pytest.raises(ConditionError):
        ConditionModel([3])


# ---------------------------------------------------------------- image-space conditions


IMAGE = sorted(n for n, s in CONDITIONS.items() if "image" in s.stages)


@pytest.mark.parametrize("name", IMAGE)
def test_image_conditions_are_deterministic_and_change_the_frame(name, frame) -> None:
    before = frame.copy()
    a = ConditionModel([name], seed=5).apply(frame, 2.0, 10.0)
    b = ConditionModel([name], seed=5).apply(frame, 2.0, 10.0)
    np.testing.assert_array_equal(a, b)
    assert a.shape == frame.shape and a.dtype == np.uint8
    assert _mean_abs(a, frame) > 1.0, name
    np.testing.assert_array_equal(frame, before)  # input untouched


def test_clear_and_ground_only_models_return_the_frame_itself(frame) -> None:
    assert ConditionModel([]).apply(frame, 0.0, 0.0) is frame
    assert ConditionModel(["clear", "puddles"]).apply(frame, 0.0, 0.0) is frame


def test_sunny_is_brighter_and_cloudy_flatter(frame) -> None:
    sunny = ConditionModel(["sunny"]).apply(frame)
    cloudy = ConditionModel(["cloudy"]).apply(frame)
    g = [cv2.cvtColor(x, cv2.COLOR_BGR2GRAY).astype(float) for x in (frame, sunny, cloudy)]
    assert g[1].mean() > g[0].mean() + 15
    assert g[2].std() < 0.8 * g[0].std()
    # Cloudy light is bluer, sunny light warmer.
    assert cloudy[..., 0].mean() > cloudy[..., 2].mean() and sunny[..., 2].mean() > sunny[..., 0].mean()


def test_sensor_noise_has_the_stated_sigma_and_varies_per_frame_and_seed(frame) -> None:
    m = ConditionModel(["sensor_noise"], seed=1)
    flat = np.full((480, 640, 3), 128, np.uint8)
    a, b = m.apply(flat, 0.0, 0.0), m.apply(flat, 1.0 / 30.0, 0.0)
    assert 4.5 < a.astype(float).std() < 7.5 and abs(a.astype(float).mean() - 128) < 0.5
    assert _mean_abs(a, b) > 3.0
    assert _mean_abs(a, ConditionModel(["sensor_noise"], seed=2).apply(flat, 0.0, 0.0)) > 3.0


def test_blur_removes_fine_detail(frame) -> None:
    out = ConditionModel(["blur"]).apply(frame)
    lap = [cv2.Laplacian(cv2.cvtColor(x, cv2.COLOR_BGR2GRAY), cv2.CV_64F).var() for x in (frame, out)]
    assert lap[1] < 0.3 * lap[0]
    assert abs(float(out.mean()) - float(frame.mean())) < 1.0  # blur keeps the brightness


def test_varying_light_changes_over_time_within_bounds(frame) -> None:
    m = ConditionModel(["varying_light"], seed=3)
    gains = [m.light_gain(t) for t in np.linspace(0, 30, 301)]
    assert 0.6 < min(gains) < 0.95 and 1.05 < max(gains) < 1.4
    means = [float(m.apply(frame, t, 0.0).mean()) for t in (0.0, 2.7, 5.5)]
    assert max(means) - min(means) > 5.0


def test_sun_glare_brightens_around_the_sun_and_follows_the_heading(frame) -> None:
    m = ConditionModel(["sun_glare"], seed=4)
    out = m.apply(frame).astype(float)
    gain = out.mean(axis=2) - frame.astype(float).mean(axis=2)
    assert gain.min() >= 0 and gain[:120].mean() > gain[360:].mean() + 10  # the sun is near the top
    lane = _lane()  # heads +x (yaw 0)
    facing = ConditionModel(["sun_glare"], seed=4, lane=lane)
    k = facing.glare_strength(5.0)
    assert math.isclose(k, max(0.0, math.cos(facing._sun_azimuth)) ** 2, abs_tol=1e-9)
    if k < 1e-3:
        np.testing.assert_array_equal(facing.apply(frame, 0.0, 5.0), frame)
    else:
        assert _mean_abs(facing.apply(frame, 0.0, 5.0), frame) > 1.0


# ---------------------------------------------------------------- ground conditions


GROUND = sorted(n for n, s in CONDITIONS.items() if "ground" in s.stages)


@pytest.mark.parametrize("name", GROUND)
def test_ground_conditions_are_deterministic_and_change_the_texture(name, ground) -> None:
    lanes = [_lane()]
    a = ConditionModel([name], seed=7).ground_map(ground, lanes)
    b = ConditionModel([name], seed=7).ground_map(ground, lanes)
    c = ConditionModel([name], seed=8).ground_map(ground, lanes)
    np.testing.assert_array_equal(a.image, b.image)
    assert a.image.shape == ground.image.shape and a.pixels_per_meter == ground.pixels_per_meter
    assert np.count_nonzero(np.any(a.image != ground.image, axis=2)) > 200, name
    assert np.any(a.image != c.image)


def test_image_only_models_keep_the_ground_map(ground) -> None:
    assert ConditionModel(["sunny", "blur"]).ground_map(ground) is ground


def test_faded_paint_lowers_paint_contrast_only(ground) -> None:
    out = ConditionModel(["faded_paint"], seed=1).ground_map(ground)
    v = int(round(ground.world_to_pixel(np.array([[0.0, 1.5]]))[0, 1]))
    line_before = ground.image[v, :, 1].astype(float)
    line_after = out.image[v, :, 1].astype(float)
    assert line_after.mean() < line_before.mean() - 25  # worn to well under full contrast on average
    assert line_after.mean() > ASPHALT  # still paint on average, not erased
    far = slice(v + 40, v + 200)  # asphalt away from the line is untouched
    assert _mean_abs(out.image[far], ground.image[far]) < 0.5


def test_tree_shadows_only_darken(ground) -> None:
    out = ConditionModel(["tree_shadows"], seed=2).ground_map(ground, [_lane()])
    diff = out.image.astype(int) - ground.image.astype(int)
    g = diff.mean(axis=2)
    assert g.max() <= 1 and g.min() < -30
    # The shadows fall on the lane (placed along it).
    lane_rows = slice(int(ground.y_center_img - 2 * PPM), int(ground.y_center_img + 2 * PPM))
    assert (g[lane_rows] < -10).mean() > 0.05


def test_puddles_add_bright_specular_patches(ground) -> None:
    out = ConditionModel(["puddles"], seed=3).ground_map(ground, [_lane()])
    gray_b = cv2.cvtColor(np.ascontiguousarray(ground.image), cv2.COLOR_BGR2GRAY)
    gray_a = cv2.cvtColor(out.image, cv2.COLOR_BGR2GRAY)
    new_bright = (gray_a > ASPHALT + 60) & (gray_b < ASPHALT + 30)
    assert new_bright.sum() > 500
    assert (out.image[new_bright][:, 0].astype(int) >= out.image[new_bright][:, 2].astype(int)).mean() > 0.9  # sky


def test_potholes_are_drawn_where_the_camera_jolts(ground) -> None:
    lane = _lane()
    m = ConditionModel(["potholes"], seed=4, lane=lane)
    holes = m.potholes(None, s_max_m=lane.length_m)
    assert holes, "a 36 m lane gets at least one pothole"
    out = m.ground_map(ground, [lane])
    for s_p, side in holes:
        x, y, _ = lane.pose_at(s_p)
        uv = ground.world_to_pixel(np.array([[x, y - side * POTHOLE_TRACK_M]]))[0]
        u, v = int(round(uv[0])), int(round(uv[1]))
        assert out.image[v - 2:v + 3, u - 2:u + 3].mean() < 0.6 * ground.image[v - 2:v + 3, u - 2:u + 3].mean()
        # Driving over it: no jolt well before, a bounded one once the front axle (1.75 m ahead) reaches it.
        assert m.jolt(s_p - 5.0, 0.0) == (0.0, 0.0)
        pitch = [m.jolt(s, 0.0)[0] for s in np.linspace(s_p - 1.75, s_p + 3.0, 200)]
        roll = [m.jolt(s, 0.0)[1] for s in np.linspace(s_p - 1.75, s_p + 3.0, 200)]
        assert max(np.abs(pitch)) > 0.3 * POTHOLE_PITCH_RAD and max(np.abs(pitch)) < 2 * POTHOLE_PITCH_RAD
        assert max(np.abs(roll)) > 0.3 * POTHOLE_ROLL_RAD and max(np.abs(roll)) < 2.5 * POTHOLE_ROLL_RAD
        assert m.jolt(s_p + 0.3, 0.0) == m.jolt(s_p + 0.3, 99.0)  # a function of distance


def test_jolt_wraps_with_a_closed_lap() -> None:
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    loop = Lane("loop", np.column_stack([20 * np.cos(t), 20 * np.sin(t)]), "ccw")
    m = ConditionModel(["potholes"], seed=1, lane=loop)
    s_p = m.potholes(loop.length_m)[0][0]
    assert m.jolt(s_p - 1.0, 0.0) == pytest.approx(m.jolt(s_p - 1.0 + loop.length_m, 0.0))
    assert ConditionModel(["sunny"]).jolt(s_p, 0.0) == (0.0, 0.0)


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize("bad", [np.zeros((48, 64), np.uint8), np.zeros((48, 64, 3), np.float32),
                                 np.zeros((48, 64, 4), np.uint8), [[1, 2, 3]]])
def test_malformed_frames_raise(bad) -> None:
    with pytest.raises(ConditionError):
        ConditionModel(["sunny"]).apply(bad, 0.0, 0.0)


def test_non_finite_time_or_arc_length_raise(frame) -> None:
    m = ConditionModel(["sensor_noise", "potholes"])
    with pytest.raises(ConditionError):
        m.apply(frame, float("nan"), 0.0)
    with pytest.raises(ConditionError):
        m.apply(frame, 0.0, float("inf"))
    with pytest.raises(ConditionError):
        m.jolt(float("nan"), 0.0)


def test_condition_error_is_a_value_error() -> None:
    assert issubclass(ConditionError, ValueError)


# ---------------------------------------------------------------- lighting conditions (issue 11)

LIGHTING = ("overcast", "bright_concrete", "dark_asphalt", "wet_glare", "hard_shadows", "night")


def test_every_synthetic_lighting_family_has_a_condition() -> None:
    from lane_following.synth import LIGHTING_FAMILIES

    assert set(LIGHTING) <= set(CONDITIONS)
    assert set(LIGHTING_FAMILIES) - set(CONDITIONS) == {"worn_paint"}  # the simulator's faded_paint


def _synthetic_frame() -> np.ndarray:
    from lane_following.synth import RoadScene, render_road

    return render_road(RoadScene(seed=3)).image


@pytest.mark.parametrize("name", ["overcast", "dark_asphalt", "bright_concrete"])
def test_lighting_conditions_defeat_the_fixed_threshold_not_the_adaptive_one(name) -> None:
    from lane_following.preprocess import PreprocessConfig, Preprocessor

    frame = ConditionModel([name], seed=1).apply(_synthetic_frame(), 1.0, 1.0)
    fixed = Preprocessor(PreprocessConfig(threshold_mode="fixed")).process(frame).image > 0
    adaptive = Preprocessor().process(frame).image > 0
    clean = Preprocessor(PreprocessConfig(threshold_mode="fixed")).process(_synthetic_frame()).image > 0
    if name == "bright_concrete":
        assert fixed.mean() > 0.3  # the whole road passes a white threshold
    else:
        assert fixed.sum() < 0.05 * clean.sum()  # the paint falls below it
    assert (adaptive & clean).sum() > 0.8 * clean.sum() and (adaptive & ~clean).sum() < 0.05 * clean.sum()


def test_lighting_exposures_put_the_road_where_they_say(frame) -> None:
    road = frame[240:, 320].astype(float).mean()  # between the two lines
    grey = {n: cv2.cvtColor(ConditionModel([n]).apply(frame), cv2.COLOR_BGR2GRAY)[240:, 320].mean() for n in
            ("overcast", "bright_concrete", "dark_asphalt")}
    assert 110 < grey["overcast"] < 140 and 170 <= grey["bright_concrete"] <= 200
    assert grey["dark_asphalt"] == pytest.approx(0.5 * road, abs=3)


def test_night_is_dark_far_away_and_wet_glare_saturates(frame) -> None:
    night = ConditionModel(["night"]).apply(frame).astype(float)
    assert night[:60].mean() < 0.25 * frame[:60].mean() and night[-20:].mean() > 0.7 * frame[-20:].mean()
    wet = ConditionModel(["wet_glare"], seed=2).apply(frame)
    assert (wet.min(axis=2) == 255).sum() > 1000  # sun reflections clip the camera
    assert np.percentile(wet, 10) < 0.8 * np.percentile(frame, 10)  # the rest is darker than dry asphalt


def test_hard_shadows_are_hard_edged_bands_on_the_lane(ground) -> None:
    out = ConditionModel(["hard_shadows"], seed=4).ground_map(ground, [_lane()])
    g = out.image.astype(float).mean(axis=2) / np.maximum(ground.image.astype(float).mean(axis=2), 1.0)
    assert g.max() <= 1.01 and (g < 0.55).mean() > 0.02
    assert np.abs(np.diff(g, axis=1)).max() > 0.4  # from sun to shadow within a map pixel or two


# ---------------------------------------------------------------- bench-render


def test_bench_render_prints_a_row_per_condition(capsys) -> None:
    parser = argparse.ArgumentParser(prog="lanefollow")
    cmd_course.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["bench-render", "--frames", "3", "--conditions", "sunny,potholes", "--json"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["condition"] for r in out["rows"]] == ["plain", "sunny", "potholes"]
    assert out["image"] == [640, 480]
    for r in out["rows"]:
        assert 0 < r["p50_ms"] <= r["p99_ms"]
