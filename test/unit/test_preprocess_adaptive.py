"""lane_following.preprocess: adaptive marking extraction (issue 11) and the fixed mode kept bit-exact.

The lighting families of lane_following.synth give frames with known paint; the true paint pixels are
found by rendering the same scene again with black asphalt, white paint and every lighting effect off.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lane_following.params import ConfigError
from lane_following.preprocess import (
    PreprocessConfig,
    Preprocessor,
    contrast_lut,
    contrast_mask,
    keep_elongated,
    paint_bands,
    paint_intensity,
)
from lane_following.synth import LIGHTING_FAMILIES, RoadScene, lighting_scenes, render_road

ROI_TOP = 216  # the default crop of a 480-row frame
# Flat test images without perspective: one expected line width (fraction of the width) for every row.
FLAT = dict(crop_top_frac=0.0, blur_enable=False, adaptive_width_top_frac=0.08, adaptive_width_bottom_frac=0.08)


def _reference_fixed(image, cfg):
    """Today's (paper) pipeline written out step by step: the fixed mode must give exactly this."""
    h, w = image.shape[:2]
    y0, y1 = int(round(cfg.crop_top_frac * h)), int(round(cfg.crop_bottom_frac * h))
    x0, x1 = int(round(cfg.crop_left_frac * w)), int(round(cfg.crop_right_frac * w))
    out = image[y0:y1, x0:x1]
    if cfg.blur_enable and cfg.blur_kernel > 1:
        out = cv2.medianBlur(out, cfg.blur_kernel)
    if out.ndim == 3 and (cfg.grayscale_enable or not cfg.threshold_enable):
        out = cv2.cvtColor(out, cv2.COLOR_BGR2GRAY)
    if cfg.threshold_enable:
        lo, hi = cfg.threshold_lower, cfg.threshold_upper
        out = cv2.inRange(out, (lo, lo, lo), (hi, hi, hi)) if out.ndim == 3 else cv2.inRange(out, lo, hi)
    rh, rw = y1 - y0, x1 - x0
    scale = np.array([rw - 1, rh - 1], dtype=np.float64)
    if cfg.mask_enable:
        mask = np.zeros((rh, rw), np.uint8)
        cv2.fillPoly(mask, [np.round(np.asarray(cfg.polygon_points) * scale).astype(np.int32)], 255)
        out = cv2.bitwise_and(out, mask)
    if cfg.warp_enable:
        quad = (np.asarray(cfg.warp_points) * scale).astype(np.float32)
        left, right = cfg.warp_dst_margin_frac * (rw - 1), (1.0 - cfg.warp_dst_margin_frac) * (rw - 1)
        dst = np.array([[left, 0.0], [right, 0.0], [right, rh - 1.0], [left, rh - 1.0]], dtype=np.float32)
        flags = cv2.INTER_NEAREST if cfg.threshold_enable else cv2.INTER_LINEAR
        out = cv2.warpPerspective(out, cv2.getPerspectiveTransform(quad, dst), (rw, rh), flags=flags,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if cfg.canny_enable:
        out = cv2.Canny(out, cfg.canny_low, cfg.canny_high)
    return out


def _paint_truth(scene: RoadScene, core: bool = True) -> np.ndarray:
    """``(h, w) bool`` of the default ROI: the true paint (``core``: coverage > 3/4; else any coverage)."""
    bare = scene.replace(asphalt_texture=0.0, noise_sigma=0.0, paint_brightness=255.0, asphalt_brightness=0.0,
                         shadows=0, shadow_bars=0, specular=0, paint_wear=0.0, headlights=False, blur_px=0.0,
                         glare=False, clutter=0)
    green = render_road(bare).image[ROI_TOP:, :, 1]
    return green > 191 if core else green > 0


# ---- fixed mode: the paper's threshold, unchanged --------------------------------

@pytest.mark.parametrize("changes", [
    {},
    dict(threshold_lower=150, threshold_upper=240),
    dict(grayscale_enable=False),
    dict(blur_enable=False),
    dict(mask_enable=True, warp_enable=True, canny_enable=True),
    dict(threshold_enable=False, warp_enable=True),
    dict(crop_top_frac=0.3, crop_left_frac=0.1, crop_right_frac=0.9, blur_kernel=7),
])
def test_fixed_mode_output_is_unchanged(changes):
    cfg = PreprocessConfig(threshold_mode="fixed", **changes)
    pre = Preprocessor(cfg)
    scenes = [RoadScene(seed=2, noise_sigma=5.0, clutter=3, shadows=2, glare=True),
              RoadScene(seed=3, left_line="dashed", curvature_1pm=0.05, paint_brightness=170.0)]
    scenes += lighting_scenes("overcast", 1) + lighting_scenes("hard_shadows", 1)
    for scene in scenes:
        image = render_road(scene).image
        np.testing.assert_array_equal(pre.process(image).image, _reference_fixed(image, cfg))
        grey = image[:, :, 1].copy()
        np.testing.assert_array_equal(pre.process(grey).image, _reference_fixed(grey, cfg))


def test_adaptive_is_the_default_and_fixed_needs_asking():
    assert PreprocessConfig().threshold_mode == "adaptive"
    with pytest.raises(ConfigError, match="threshold_mode"):
        PreprocessConfig(threshold_mode="otsu")


# ---- adaptive mode on the lighting families --------------------------------------

# Least mean recall of the true paint's core over the family's scenes.  Wet glare saturates the camera
# where the sun's reflection lies on the paint (no method can see paint at 255 on road at 255), and worn
# paint has bare patches the truth still counts as paint.
MIN_RECALL = {"overcast": 0.9, "bright_concrete": 0.9, "dark_asphalt": 0.9, "wet_glare": 0.6,
              "hard_shadows": 0.9, "worn_paint": 0.7, "night": 0.9}


@pytest.mark.parametrize("family", LIGHTING_FAMILIES)
def test_adaptive_finds_the_paint_in_every_lighting_family(family):
    adaptive = Preprocessor()
    recall, false_pos = [], []
    for scene in lighting_scenes(family, 6, seed=1):
        mask = adaptive.process(render_road(scene).image).image > 0
        core = _paint_truth(scene)
        away = ~cv2.dilate(_paint_truth(scene, core=False).astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
        recall.append((mask & core).sum() / core.sum())
        false_pos.append((mask & away).sum() / away.sum())
    assert np.mean(recall) >= MIN_RECALL[family], recall
    assert max(false_pos) < 0.01, false_pos  # road 7 px or more from any paint: at most 1 % marked


@pytest.mark.parametrize("family", ["overcast", "dark_asphalt", "worn_paint"])
def test_fixed_threshold_misses_these_families(family):
    """The weakness the adaptive mode removes, measured: the paper's threshold of 180 sees no paint here."""
    fixed = Preprocessor(PreprocessConfig(threshold_mode="fixed"))
    for scene in lighting_scenes(family, 3, seed=1):
        mask = fixed.process(render_road(scene).image).image > 0
        assert (mask & _paint_truth(scene)).sum() < 0.05 * _paint_truth(scene).sum()


@pytest.mark.parametrize("texture,noise", [(4.0, 2.0), (8.0, 2.0), (12.0, 2.0), (8.0, 8.0), (12.0, 6.0)])
def test_adaptive_does_not_mark_plain_asphalt_texture(texture, noise):
    pre = Preprocessor()
    for seed in range(3):
        road = RoadScene(left_line="none", right_line="none", asphalt_texture=texture, noise_sigma=noise, seed=seed)
        assert (pre.process(render_road(road).image).image > 0).mean() < 0.002


def test_yellow_paint_on_concrete_is_found_by_its_colour():
    """Yellow paint whose grey level equals the concrete's is invisible in grey, not in colour."""
    img = np.full((100, 200, 3), (170, 178, 182), np.uint8)  # concrete, grey ~177
    img[:, 90:104] = (40, 190, 215)  # yellow paint, grey ~181
    cfg = PreprocessConfig(**FLAT)
    with_colour = Preprocessor(cfg).process(img).image
    grey_only = Preprocessor(cfg.replace(adaptive_yellow_gain=0.0)).process(img).image
    assert with_colour[:, 92:102].min() == 255 and with_colour[:, :85].max() == 0 and with_colour[:, 110:].max() == 0
    assert grey_only.max() == 0


def test_shadow_edges_and_wide_bright_areas_are_not_paint():
    img = np.full((120, 640), 90, np.uint8)  # expected line width: 0.08 * 640 = 51 px
    img[:, 330:] = 35  # a hard shadow edge along the lane
    img[:, 20:260] = 250  # a wide bright area (a white car, sky), 4.7 line widths
    assert Preprocessor(PreprocessConfig(**FLAT)).process(img).image.max() == 0


def test_a_smooth_glare_ridge_is_not_paint():
    xx = np.arange(640, dtype=np.float64)
    ridge = 120.0 * np.exp(-0.5 * ((xx - 320.0) / 120.0) ** 2)
    img = np.clip(np.full((120, 640), 35.0) + ridge[None, :], 0, 255).astype(np.uint8)
    cfg = PreprocessConfig(**FLAT)
    assert Preprocessor(cfg).process(img).image.max() == 0
    # Without the plateau test the ridge's crest passes: the test is what rejects it.
    assert Preprocessor(cfg.replace(adaptive_ridge_ratio=0.0)).process(img).image[:, 315:325].min() == 255


def test_a_glare_streak_about_a_line_width_wide_is_not_paint():
    """A specular streak on a wet road (a Gaussian a little wider than the expected line, sigma 70 px for a
    51 px line) passes the plateau test at a ratio of 0.5; the default 0.6 rejects it, and keeps paint."""
    xx = np.arange(640, dtype=np.float64)
    streak = np.clip(60.0 + 40.0 * np.exp(-0.5 * ((xx - 320.0) / 70.0) ** 2), 0, 255).astype(np.uint8)
    img = np.repeat(streak[None, :], 120, axis=0)
    cfg = PreprocessConfig(**FLAT)
    assert cfg.adaptive_ridge_ratio == 0.6
    assert Preprocessor(cfg).process(img).image.max() == 0
    assert Preprocessor(cfg.replace(adaptive_ridge_ratio=0.5)).process(img).image.max() == 255
    paint = np.full((120, 640), 60, np.uint8)
    paint[:, 300:340] = 100  # paint of the same contrast
    assert Preprocessor(cfg).process(paint).image[:, 302:338].min() == 255


def test_a_line_running_out_of_the_image_is_kept_to_the_edge():
    img = np.full((60, 200), 80, np.uint8)
    img[:, :6] = 200  # paint cut by the left border: road on its right only
    img[:, 100:110] = 200
    out = Preprocessor(PreprocessConfig(**FLAT)).process(img).image
    assert out[:, :6].min() == 255 and out[:, 100:110].min() == 255
    assert out[:, 10:95].max() == 0 and out[:, 115:].max() == 0


def test_a_sunlit_gap_at_the_image_edge_and_road_between_dark_seams_are_not_paint():
    img = np.full((60, 640), 90, np.uint8)  # expected line width 51 px
    img[:, 40:300] = 40  # a shadow; the 40 px of sun between it and the left edge are road, not paint
    for x in (420, 480, 540):  # dark tar seams 15 px wide, 45 px apart: plain road between them
        img[:, x:x + 15] = 45
    out = Preprocessor(PreprocessConfig(**FLAT)).process(img).image
    assert out.max() == 0
    img[:, 150:160] = 130  # paint in the shadow is found
    assert Preprocessor(PreprocessConfig(**FLAT)).process(img).image[:, 151:159].min() == 255


def test_contrast_margin_is_the_larger_of_floor_and_fraction():
    lut = contrast_lut(14, 0.1)
    assert lut[0] == 14 and lut[100] == 14 and lut[200] == 20 and lut[255] == 26
    assert PreprocessConfig().adaptive_contrast_min == 12
    img = np.full((40, 200), 190, np.uint8)  # bright concrete
    img[:, 60:70] = 208  # +18: over the floor, under 10 % of 190
    img[:, 140:150] = 212  # +22: over both
    out = Preprocessor(PreprocessConfig(adaptive_contrast_frac=0.1, adaptive_contrast_min=14, **FLAT)).process(img)
    assert out.image[:, 60:70].max() == 0 and out.image[:, 140:150].min() == 255


def test_paint_bands_cover_every_row_and_widen_downwards():
    bands = paint_bands(264, 640, 0.03, 0.06, 6)
    assert bands[0][0] == 0 and bands[-1][1] == 264
    assert all(a[1] == b[0] for a, b in zip(bands, bands[1:]))
    distances = [b[2] for b in bands]
    assert distances == sorted(distances) and distances[0] < distances[-1]
    assert all(b[3] % 2 == 1 and b[3] >= 3 for b in bands)
    assert len(paint_bands(3, 640, 0.03, 0.06, 32)) == 3  # never more bands than rows


def test_keep_elongated_drops_blobs_and_keeps_stripes():
    mask = np.zeros((200, 300), np.uint8)
    cv2.circle(mask, (60, 60), 14, 255, -1)  # a blob
    cv2.line(mask, (150, 10), (250, 190), 255, 12)  # a slanted line
    cv2.rectangle(mask, (20, 150), (80, 162), 255, -1)  # a short dash, 5:1
    out = keep_elongated(mask, 4.0)
    assert out[60, 60] == 0 and out[100, 200] == 255 and out[156, 50] == 255
    assert np.array_equal(out[mask == 0], mask[mask == 0])  # never adds pixels
    assert keep_elongated(mask, 0.0) is mask


def test_paint_intensity_adds_yellowness_only():
    px = np.array([[[255, 255, 255], [120, 120, 120], [40, 190, 215], [200, 120, 60]]], np.uint8)
    grey = cv2.cvtColor(px, cv2.COLOR_BGR2GRAY)
    out = paint_intensity(px, 1.0, 40)
    assert out[0, 0] == grey[0, 0] and out[0, 1] == grey[0, 1]  # neutral: unchanged
    assert out[0, 2] == min(255, int(grey[0, 2]) + 190 - 40 - 40)  # yellow: + (min(R, G) - B - offset)
    assert out[0, 3] == grey[0, 3]  # blue: no yellowness
    mono = np.full((4, 4), 7, np.uint8)
    assert paint_intensity(mono, 1.0, 40) is mono


def test_contrast_mask_is_vectorised_per_band_and_binary():
    img = render_road(RoadScene(seed=7)).image[ROI_TOP:, :, 1].copy()
    bands = paint_bands(img.shape[0], img.shape[1], 0.03, 0.06, 4)
    out, strong = contrast_mask(img, bands, contrast_lut(14, 0.08), 0.5, 2.0)
    assert strong.shape == img.shape and not (strong & ~out).any()  # strong pixels are paint pixels
    assert out.shape == img.shape and out.dtype == np.uint8 and set(np.unique(out)) <= {0, 255}


@pytest.mark.parametrize("changes", [dict(adaptive_bands=1), dict(adaptive_bands=32), dict(adaptive_width_top_frac=0.25,
                                     adaptive_width_bottom_frac=0.002), dict(adaptive_contrast_min=255),
                                     dict(adaptive_min_elongation=50.0), dict(adaptive_ridge_ratio=1.0)])
@pytest.mark.parametrize("shape", [(4, 4), (5, 3), (480, 640)])
def test_adaptive_config_bounds_run(changes, shape):
    img = np.random.default_rng(0).integers(0, 256, size=shape + (3,), dtype=np.uint8)
    res = Preprocessor(PreprocessConfig(crop_top_frac=0.5, **changes)).process(img)
    assert res.image.dtype == np.uint8 and set(np.unique(res.image)) <= {0, 255}
