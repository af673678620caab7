"""lane_following.synth: the rendered paint agrees with the analytic ground truth."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lane_following.synth import (
    HEADLIGHT_FULL_M,
    LIGHTING_FAMILIES,
    NIGHT_AMBIENT,
    RoadScene,
    SceneError,
    ground_to_image,
    headlight_light,
    lighting_scenes,
    make_scene_set,
    render_road,
    row_ground_distance,
)

# No texture, noise or blur: every bright pixel is paint.
CLEAN = dict(asphalt_texture=0.0, noise_sigma=0.0, asphalt_brightness=60.0, paint_brightness=240.0)

GEOMETRIES = [
    dict(),
    dict(lateral_offset_m=0.4, heading_rad=0.05),
    dict(curvature_1pm=0.06, lateral_offset_m=-0.3),
    dict(curvature_1pm=-0.1, heading_rad=-0.04),
    dict(curvature_1pm=0.2, lane_width_m=3.4),
    dict(lane_width_m=2.5, line_width_m=0.2),
]


def _paint_centroid(row: np.ndarray, x: float, half_window: int) -> float:
    """Paint-weighted centroid of a row's grey profile near x (asphalt 60 -> 0, paint 240 -> 1)."""
    lo, hi = int(math.floor(x)) - half_window, int(math.ceil(x)) + half_window + 1
    if lo < 0 or hi > row.size:
        return float("nan")  # the paint runs off the image: its centroid would be biased
    cols = np.arange(lo, hi)
    weight = np.clip((row[lo:hi].astype(float) - 60.0) / 180.0, 0.0, 1.0)
    return float((weight * cols).sum() / weight.sum())


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_paint_lies_at_ground_truth(geometry):
    frame = render_road(RoadScene(**dict(CLEAN, **geometry)))
    grey = frame.image[:, :, 1]
    checked = 0
    for v in range(10, 480, 8):
        row = grey[v]
        t = frame.row_distance_m[v]
        for xs, painted in ((frame.left_x, frame.left_painted[v]), (frame.right_x, frame.right_painted[v])):
            x = xs[v]
            if not painted or not 8 <= x <= 631:
                continue
            # Paint width in px on this row; an oblique line crosses the row over a longer run.
            width_px = 440.0 * frame.scene.line_width_m / math.hypot(t, 2.0)
            slope = abs(xs[v + 1] - xs[v - 1]) / 2.0  # px of x per row
            run_px = width_px * math.hypot(1.0, slope)
            centroid = _paint_centroid(row, x, int(2 * run_px) + 3)
            if math.isnan(centroid):
                continue
            # On a curved oblique line the run's centroid is a chord midpoint, not the arc point: allow for it.
            tol = 0.75 if slope <= 1.5 else 0.75 + 0.1 * run_px
            assert abs(centroid - x) < tol, (v, x, centroid)
            assert row[int(round(x))] > 150  # the centre pixel is paint
            checked += 1
        # Nothing bright away from both lines.
        bright = np.nonzero(row > 100)[0]
        for c in bright:
            near = [abs(c - x) for x in (frame.left_x[v], frame.right_x[v]) if np.isfinite(x)]
            assert near and min(near) < 40, (v, c)
    assert checked >= 25


def test_straight_centred_lane_is_symmetric_about_the_principal_point():
    frame = render_road(RoadScene(**CLEAN))
    rows = np.isfinite(frame.center_x)
    assert rows.all()  # the ACTor camera sees ground on every row
    np.testing.assert_allclose(frame.center_x, 319.5, atol=1e-9)
    np.testing.assert_allclose(frame.left_x + frame.right_x, 639.0, atol=1e-9)


@pytest.mark.parametrize("geometry", [dict(lateral_offset_m=0.3, heading_rad=0.02, curvature_1pm=0.05),
                                      dict(lateral_offset_m=-0.5, heading_rad=-0.04, curvature_1pm=-0.15),
                                      dict(heading_rad=0.1)])
def test_mirror_symmetry(geometry):
    scene = RoadScene(left_line="dashed", right_line="solid", **dict(CLEAN, **geometry))
    a, b = render_road(scene), render_road(scene.mirrored())
    assert b.scene.left_line == "solid" and b.scene.curvature_1pm == -scene.curvature_1pm
    np.testing.assert_allclose(b.center_x, 639.0 - a.center_x, atol=1e-6)
    np.testing.assert_allclose(b.left_x, 639.0 - a.right_x, atol=1e-6)
    np.testing.assert_allclose(b.right_x, 639.0 - a.left_x, atol=1e-6)
    np.testing.assert_array_equal(b.left_painted, a.right_painted)
    diff = np.abs(b.image.astype(int) - a.image[:, ::-1].astype(int))
    assert diff.max() <= 1  # float rounding only


def test_sign_conventions():
    cx = 319.5
    top, bottom = 10, 470
    left_of_centre = render_road(RoadScene(lateral_offset_m=0.5, **CLEAN))
    assert np.all(left_of_centre.center_x > cx)  # vehicle left of centre: the lane is to the right
    pointing_left = render_road(RoadScene(heading_rad=0.05, **CLEAN))
    assert pointing_left.center_x[top] > pointing_left.center_x[bottom] > cx - 1e-9
    curving_left = render_road(RoadScene(curvature_1pm=0.05, **CLEAN))
    assert curving_left.center_x[top] < curving_left.center_x[bottom] - 20
    assert curving_left.left_x[bottom] < curving_left.right_x[bottom]


def test_camera_geometry_matches_the_actor_camera():
    scene = RoadScene()
    dist = row_ground_distance(scene)
    # 2.5 m to 17 m ahead of the rear axle; the camera sits 1.5 m ahead of it.
    assert 2.3 < dist[-1] + 1.5 < 2.6
    assert 16.5 < dist[0] + 1.5 < 17.2
    assert np.all(np.diff(dist) < 0)
    # About 2.8 m of ground across the bottom row.
    u, v = ground_to_image(scene, [dist[-1], dist[-1]], [-1.4, 1.4])
    assert abs(v[0] - 479) < 1e-6 and abs(v[1] - 479) < 1e-6
    assert -10 < u[0] < 10 and 629 < u[1] < 649
    # Every row's distance projects back onto that row.
    _, vv = ground_to_image(scene, dist, np.zeros_like(dist))
    np.testing.assert_allclose(vv, np.arange(480), atol=1e-6)


def test_ground_truth_matches_projection_of_the_lane_line():
    """left_x from the closed form equals projecting a point of the (straight) left line."""
    scene = RoadScene(lateral_offset_m=0.2, heading_rad=0.03, **CLEAN)
    frame = render_road(scene)
    v = 300
    fwd = frame.row_distance_m[v]
    # Left line in lane frame: y = +1.5; vehicle at (0, 0.2) heading 0.03 rad.
    psi, d = 0.03, 0.2
    left = (1.5 - d - math.sin(psi) * fwd) / math.cos(psi)
    u, vv = ground_to_image(scene, fwd, -left)
    assert abs(float(vv) - v) < 1e-6
    assert abs(float(u) - frame.left_x[v]) < 1e-6


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_ground_truth_points_lie_on_the_lane_circles(geometry):
    """Back-project every ground-truth pixel to the ground and check it is on its line (independent of render)."""
    scene = RoadScene(**dict(CLEAN, **geometry))
    frame = render_road(scene)
    pitch = math.radians(scene.camera_pitch_deg)
    psi, d, k = scene.heading_rad, scene.lateral_offset_m, scene.curvature_1pm
    half = scene.lane_width_m / 2
    for xs, e in ((frame.center_x, 0.0), (frame.left_x, half), (frame.right_x, -half)):
        rows = np.nonzero(np.isfinite(xs))[0]
        assert rows.size > 100
        fwd = frame.row_distance_m[rows]
        z = fwd * math.cos(pitch) + scene.camera_height_m * math.sin(pitch)
        left = -(xs[rows] - scene.cx) * z / scene.focal_px
        qx = math.cos(psi) * fwd - math.sin(psi) * left
        qy = d + math.sin(psi) * fwd + math.cos(psi) * left
        if k == 0.0:
            np.testing.assert_allclose(qy, e, atol=1e-9)
        else:
            np.testing.assert_allclose(np.hypot(qx, qy - 1.0 / k), abs(1.0 / k - e), atol=1e-9)


def test_dashed_line_gaps_have_no_paint():
    frame = render_road(RoadScene(left_line="dashed", dash_m=1.0, gap_m=1.0, **CLEAN))
    grey = frame.image[:, :, 1]
    inside = np.isfinite(frame.left_x) & (frame.left_x > 5) & (frame.left_x < 634)
    painted = frame.left_painted
    assert painted[inside].any() and (~painted[inside]).any()
    for v in np.nonzero(inside)[0][::3]:
        x = int(round(frame.left_x[v]))
        window = grey[v, max(0, x - 3):x + 4]
        if painted[v] and painted[max(0, v - 2):v + 3].all():
            assert window.max() > 150, v
        elif not painted[max(0, v - 2):v + 3].any():
            assert window.max() < 80, v


def test_missing_line_not_painted():
    frame = render_road(RoadScene(right_line="none", **CLEAN))
    assert not frame.right_painted.any()
    assert np.isfinite(frame.right_x).all()  # the geometric boundary is still given
    grey = frame.image[:, :, 1]
    for v in range(0, 480, 20):
        x = int(round(frame.right_x[v]))
        if 0 <= x < 640:
            assert grey[v, max(0, x - 3):x + 4].max() < 80


def test_horizon_rows_have_no_ground_truth():
    frame = render_road(RoadScene(camera_pitch_deg=10.0, **CLEAN))
    no_ground = ~np.isfinite(frame.row_distance_m)
    assert no_ground[0] and not no_ground[-1]
    assert np.all(np.isnan(frame.center_x[no_ground]))
    assert np.all(np.isfinite(frame.center_x[~no_ground]))


def test_sharp_curve_ground_truth_ends_where_the_lane_turns_away():
    frame = render_road(RoadScene(curvature_1pm=0.3, **CLEAN))
    assert np.isnan(frame.left_x[0])  # the inner line (3.3 m radius) turns away before 15 m
    assert np.isfinite(frame.left_x[-1])


def test_determinism_and_seed():
    scene = RoadScene(shadows=3, clutter=4, glare=True, noise_sigma=5.0, left_line="dashed", seed=42)
    a, b = render_road(scene), render_road(scene)
    np.testing.assert_array_equal(a.image, b.image)
    c = render_road(scene.replace(seed=43))
    assert np.abs(a.image.astype(int) - c.image.astype(int)).mean() > 1.0
    np.testing.assert_array_equal(a.center_x, c.center_x)  # the geometry does not depend on the seed


def test_image_format():
    frame = render_road(RoadScene(width=320, height=240, focal_px=220.0))
    assert frame.image.shape == (240, 320, 3) and frame.image.dtype == np.uint8
    for arr in (frame.center_x, frame.left_x, frame.right_x, frame.row_distance_m):
        assert arr.shape == (240,)
    assert frame.left_painted.dtype == bool


def test_clutter_shadows_glare_change_the_image():
    base = RoadScene(**CLEAN)
    plain = render_road(base).image.astype(int)
    clutter = render_road(base.replace(clutter=6)).image.astype(int)
    shadows = render_road(base.replace(shadows=4)).image.astype(int)
    glare = render_road(base.replace(glare=True)).image.astype(int)
    assert ((clutter - plain) > 100).sum() > 200  # new white marks
    assert ((plain - shadows) > 15).sum() > 2000  # darker patches
    assert glare.mean() > plain.mean() + 5


@pytest.mark.parametrize("bad", [
    dict(curvature_1pm=0.7),
    dict(curvature_1pm=0.3, outer_left_line="solid"),
    dict(left_line="double"),
    dict(lane_width_m=float("nan")),
    dict(heading_rad=1.5),
    dict(noise_sigma=-1.0),
    dict(width=8),
    dict(shadows=2.5),
    dict(shadow_bars=21),
    dict(specular=-1),
    dict(paint_wear=1.5),
    dict(headlights=1),
    dict(seed=-1),
    dict(camera_pitch_deg=90.0),
])
def test_invalid_scenes_raise(bad):
    with pytest.raises(SceneError):
        RoadScene(**bad)
    assert issubclass(SceneError, ValueError)


def test_scene_set_is_varied_and_reproducible():
    scenes = make_scene_set(14, seed=3)
    assert len(scenes) == 14 and scenes == make_scene_set(14, seed=3)
    assert scenes != make_scene_set(14, seed=4)
    assert any(s.curvature_1pm > 0.01 for s in scenes) and any(s.curvature_1pm < -0.01 for s in scenes)
    assert any(s.left_line == "none" for s in scenes) and any(s.right_line == "none" for s in scenes)
    assert any(s.left_line == "dashed" for s in scenes)
    assert any(s.clutter for s in scenes) and any(s.shadows for s in scenes) and any(s.glare for s in scenes)
    assert any(s.noise_sigma >= 8 for s in scenes)
    assert len({s.seed for s in scenes}) == 14
    for s in scenes[:4]:
        assert render_road(s).image.shape == (480, 640, 3)
    assert make_scene_set(0) == []
    with pytest.raises(SceneError):
        make_scene_set(3, kinds=["fog"])


# ---- lighting families (issue 11) ------------------------------------------------

@pytest.mark.parametrize("family", LIGHTING_FAMILIES)
def test_lighting_families_are_reproducible_and_render(family):
    scenes = lighting_scenes(family, 4, seed=2)
    assert scenes == lighting_scenes(family, 4, seed=2) and scenes != lighting_scenes(family, 4, seed=3)
    assert len({s.seed for s in scenes}) == 4
    frame = render_road(scenes[0])
    assert frame.image.shape == (480, 640, 3) and np.isfinite(frame.center_x[300])


def test_lighting_family_appearance_is_as_documented():
    for s in lighting_scenes("overcast", 10):
        assert 110 <= s.asphalt_brightness <= 135 and 15 <= s.paint_brightness - s.asphalt_brightness <= 40
    for s in lighting_scenes("bright_concrete", 10):
        assert 170 <= s.asphalt_brightness <= 200 and s.paint_brightness <= 250
    assert all(s.specular >= 1 for s in lighting_scenes("wet_glare", 10))
    assert all(s.shadow_bars >= 2 for s in lighting_scenes("hard_shadows", 10))
    assert all(s.paint_wear >= 0.5 for s in lighting_scenes("worn_paint", 10))
    assert all(s.headlights for s in lighting_scenes("night", 10))
    assert lighting_scenes("night", 0) == []
    with pytest.raises(SceneError, match="known"):
        lighting_scenes("fog", 2)
    with pytest.raises(SceneError):
        lighting_scenes("night", -1)


def test_headlights_light_the_near_road_and_fade_with_distance():
    scene = RoadScene()
    light = headlight_light(scene)
    forward = row_ground_distance(scene)
    near = int(np.nanargmin(forward))  # the bottom row
    assert forward[near] < HEADLIGHT_FULL_M and light[near, 320] == pytest.approx(1.0, abs=0.02)
    column = light[:, 320]
    ground = np.isfinite(forward)
    assert np.all(np.diff(column[ground]) >= -1e-6)  # brighter row by row towards the vehicle
    assert light[near, 0] < light[near, 320]  # and towards the beam's centre
    assert light.min() >= NIGHT_AMBIENT and light.max() <= 1.0
    dark = render_road(scene.replace(headlights=True)).image.astype(int)
    day = render_road(scene).image.astype(int)
    assert dark[:100].mean() < 0.2 * day[:100].mean() and dark[470:].mean() > 0.8 * day[470:].mean()


def test_new_effects_draw_from_their_own_random_streams():
    """Adding specular reflections only adds light: texture and noise keep their pixels."""
    base = RoadScene(seed=8, noise_sigma=3.0)
    plain = render_road(base).image.astype(int)
    wet = render_road(base.replace(specular=2)).image.astype(int)
    assert np.all(wet >= plain) and (wet - plain).max() > 100
    assert np.array_equal(render_road(base.replace(shadow_bars=3, shadow_strength=0.0)).image, plain)
    assert np.array_equal(render_road(base.replace(paint_wear=0.0)).image, plain)


def test_shadow_bars_darken_with_hard_edges_and_wear_takes_paint_contrast():
    base = RoadScene(seed=4, asphalt_texture=0.0, noise_sigma=0.0)
    plain = render_road(base).image[:, :, 1].astype(int)
    bars = render_road(base.replace(shadow_bars=4, shadow_strength=0.6)).image[:, :, 1].astype(int)
    assert np.all(bars <= plain) and (bars < 0.5 * plain).sum() > 5000
    ratio = bars[300:] / np.maximum(plain[300:], 1)
    assert np.abs(np.diff(ratio, axis=0)).max() > 0.4  # a shadow edge within one row: hard
    frame = render_road(base)
    worn = render_road(base.replace(paint_wear=0.8)).image[:, :, 1].astype(int)
    rows = np.arange(250, 480)
    cols = np.round(frame.right_x[rows]).astype(int)
    rows, cols = rows[cols < 638], cols[cols < 638]
    assert np.all(plain[rows, cols] > 200)
    assert (worn[rows, cols] < plain[rows, cols] - 60).sum() > 20  # the paint is worn in patches
    assert np.array_equal(worn[:, 300:340], plain[:, 300:340])  # the road between the lines untouched
