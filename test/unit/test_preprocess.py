"""lane_following.preprocess: each step of paper section V with exactly known pixels."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lane_following.params import ConfigError, load_cfg_spec
from lane_following.preprocess import (
    PreprocessConfig,
    PreprocessError,
    Preprocessor,
    parse_points,
    roi_bounds,
)
from lane_following.synth import RoadScene, render_road

from conftest import REPO

# Every step off: the output is the cropped grey ROI itself.  Tests of the paper's white threshold pin the
# fixed mode (adaptive extraction has its own tests in test_preprocess_adaptive.py).
RAW = dict(blur_enable=False, threshold_enable=False, crop_top_frac=0.0, threshold_mode="fixed")


def _cfg(**changes):
    return PreprocessConfig(**changes)


def _run(image, **changes):
    return Preprocessor(_cfg(**changes)).process(image)


def test_defaults_are_the_cfg_defaults():
    spec = load_cfg_spec(str(REPO / "cfg" / "Preprocessor.cfg")).by_name()
    cfg = PreprocessConfig()
    for name in PreprocessConfig.field_names():
        assert getattr(cfg, name) == spec[name].default, name


# ---- 1. ROI crop --------------------------------------------------------------

def test_crop_bounds_exact():
    h, w = 100, 200
    img = (np.arange(h * w) % 251).astype(np.uint8).reshape(h, w)
    res = _run(img, **dict(RAW, crop_top_frac=0.25, crop_bottom_frac=0.75, crop_left_frac=0.1, crop_right_frac=0.6))
    assert res.roi == (20, 25, 120, 75)
    assert res.image.shape == (50, 100)
    np.testing.assert_array_equal(res.image, img[25:75, 20:120])


def test_default_crop_keeps_bottom_55_percent():
    assert roi_bounds(480, 640, PreprocessConfig()) == (0, 216, 640, 480)


@pytest.mark.parametrize("shape", [(2, 2), (2, 100), (100, 1)])
def test_degenerate_roi_raises(shape):
    img = np.zeros(shape, np.uint8)
    with pytest.raises(PreprocessError, match="ROI"):
        Preprocessor().process(img)
    assert issubclass(PreprocessError, ValueError)


def test_smallest_roi_runs():
    img = np.zeros((4, 4), np.uint8)
    res = _run(img, crop_top_frac=0.5)
    assert res.image.shape == (2, 4)


# ---- 2. median blur -----------------------------------------------------------

def test_blur_removes_a_lone_pixel_but_keeps_a_block():
    img = np.zeros((40, 40), np.uint8)
    img[10, 10] = 255  # salt
    img[20:29, 20:29] = 255  # a 9x9 block
    res = _run(img, **dict(RAW, blur_enable=True, blur_kernel=5))
    assert res.image[10, 10] == 0
    assert res.image[22:27, 22:27].min() == 255  # the block's interior survives a 5x5 median
    off = _run(img, **RAW)
    assert off.image[10, 10] == 255


def test_blur_kernel_one_is_identity():
    img = np.random.default_rng(1).integers(0, 256, (20, 30), dtype=np.uint8)
    np.testing.assert_array_equal(_run(img, **dict(RAW, blur_enable=True, blur_kernel=1)).image, img)


def test_crop_first_equals_blur_first_inside_the_roi():
    """Cropping before the blur changes only the ROI's outer kernel // 2 rows (the documented trade)."""
    img = render_road(RoadScene(noise_sigma=6.0, seed=3)).image
    k = 5
    res = _run(img, crop_top_frac=0.45, blur_kernel=k, threshold_mode="fixed")
    full = cv2.inRange(cv2.cvtColor(cv2.medianBlur(img, k), cv2.COLOR_BGR2GRAY), 180, 255)[216:]
    half = k // 2
    np.testing.assert_array_equal(res.image[half:-half, half:-half], full[half:-half, half:-half])


# ---- 3. grayscale + 4. threshold ---------------------------------------------

def test_threshold_bounds_inclusive():
    ramp = np.tile(np.arange(256, dtype=np.uint8), (2, 1))
    res = _run(ramp, **dict(RAW, threshold_enable=True, threshold_lower=100, threshold_upper=200))
    expected = np.where((ramp >= 100) & (ramp <= 200), 255, 0).astype(np.uint8)
    np.testing.assert_array_equal(res.image, expected)
    assert res.image[0, 99] == 0 and res.image[0, 100] == 255 and res.image[0, 200] == 255 and res.image[0, 201] == 0


def test_threshold_equal_bounds_keep_one_value():
    ramp = np.tile(np.arange(256, dtype=np.uint8), (2, 1))
    res = _run(ramp, **dict(RAW, threshold_enable=True, threshold_lower=255, threshold_upper=255))
    assert np.count_nonzero(res.image[0]) == 1 and res.image[0, 255] == 255


def test_grayscale_then_threshold_uses_luma():
    img = np.zeros((2, 3, 3), np.uint8)
    img[:, 0] = (255, 255, 255)  # white: grey 255
    img[:, 1] = (255, 0, 0)  # saturated blue: grey 29
    img[:, 2] = (0, 255, 255)  # yellow: grey 226
    res = _run(img, **dict(RAW, threshold_enable=True, threshold_lower=180))
    np.testing.assert_array_equal(res.image[0], [255, 0, 255])


def test_colour_threshold_needs_all_three_channels():
    img = np.zeros((2, 3, 3), np.uint8)
    img[:, 0] = (200, 190, 185)
    img[:, 1] = (0, 255, 255)  # yellow: grey 226 would pass, its blue channel does not
    img[:, 2] = (255, 255, 179)
    res = _run(img, **dict(RAW, threshold_enable=True, threshold_lower=180, grayscale_enable=False))
    np.testing.assert_array_equal(res.image[0], [255, 0, 0])


def test_output_is_mono_even_with_grayscale_and_threshold_off():
    img = np.full((4, 5, 3), (10, 100, 200), np.uint8)
    res = _run(img, **dict(RAW, grayscale_enable=False))
    assert res.image.shape == (4, 5) and res.image.dtype == np.uint8
    assert res.image[0, 0] == cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)[0, 0]


def test_mono_and_neutral_bgr_inputs_agree():
    grey = render_road(RoadScene(seed=5, noise_sigma=4.0)).image[:, :, 1].copy()
    bgr = np.dstack([grey, grey, grey])
    pre = Preprocessor(_cfg(warp_enable=True, mask_enable=True))
    np.testing.assert_array_equal(pre.process(grey).image, pre.process(bgr).image)


# ---- 5. polygon mask ----------------------------------------------------------

def test_polygon_mask_zeroes_outside():
    img = np.full((21, 41), 255, np.uint8)
    res = _run(img, **dict(RAW, threshold_enable=True, mask_enable=True, mask_polygon="0,0;1,0;0,1"))
    expected = np.zeros((21, 41), np.uint8)
    cv2.fillPoly(expected, [np.array([[0, 0], [40, 0], [0, 20]], np.int32)], 255)
    np.testing.assert_array_equal(res.image, expected)
    assert res.image[0, 0] == 255 and res.image[0, 40] == 255 and res.image[20, 0] == 255
    assert res.image[20, 40] == 0 and res.image[12, 30] == 0


def test_polygon_is_in_roi_coordinates():
    img = np.full((40, 40), 255, np.uint8)
    res = _run(img, **dict(RAW, crop_top_frac=0.5, threshold_enable=True, mask_enable=True,
                           mask_polygon="0.5,0;1,0;1,1;0.5,1"))
    assert res.image.shape == (20, 40)
    assert res.image[:, :19].max() == 0 and res.image[:, 21:].min() == 255


# ---- 6. perspective warp ------------------------------------------------------

QUAD = "0.3,0.2;0.7,0.2;0.9,0.9;0.1,0.9"


def test_warp_matrix_maps_source_points_to_rectangle_corners():
    h, w = 101, 201
    pre = Preprocessor(_cfg(**dict(RAW, warp_enable=True, warp_src=QUAD, warp_dst_margin_frac=0.2)))
    res = pre.process(np.zeros((h, w), np.uint8))
    src = np.array([[0.3 * 200, 0.2 * 100], [0.7 * 200, 0.2 * 100], [0.9 * 200, 0.9 * 100], [0.1 * 200, 0.9 * 100]])
    dst = cv2.perspectiveTransform(src.reshape(1, 4, 2), res.warp_matrix).reshape(4, 2)
    np.testing.assert_allclose(dst, [[40, 0], [160, 0], [160, 100], [40, 100]], atol=1e-3)


def test_warp_moves_pixels_to_the_corners():
    h, w = 101, 201
    img = np.zeros((h, w), np.uint8)
    for fx, fy in parse_points(QUAD):
        x, y = int(round(fx * (w - 1))), int(round(fy * (h - 1)))
        img[y - 1:y + 2, x - 1:x + 2] = 255
    res = _run(img, **dict(RAW, threshold_enable=True, warp_enable=True, warp_src=QUAD, warp_dst_margin_frac=0.2))
    out = res.image
    assert set(np.unique(out)) <= {0, 255}  # nearest-neighbour keeps a thresholded image binary
    for x, y in ((40, 0), (160, 0), (160, 100), (40, 100)):
        assert out[max(0, y - 1):y + 2, x - 1:x + 2].max() == 255, (x, y)
    assert out[50, 100] == 0 and out[:, :30].max() == 0  # nothing elsewhere


def test_warp_off_has_no_matrix():
    assert _run(np.zeros((10, 10), np.uint8)).warp_matrix is None


# ---- 7. Canny -----------------------------------------------------------------

def test_canny_toggles_edges():
    img = np.zeros((40, 40), np.uint8)
    img[10:30, 10:30] = 255
    off = _run(img, **dict(RAW, threshold_enable=True))
    on = _run(img, **dict(RAW, threshold_enable=True, canny_enable=True))
    assert off.image[20, 20] == 255 and np.count_nonzero(off.image) == 400
    assert on.image[20, 20] == 0  # the interior has no edge
    assert on.image[10:30, 9:11].max() == 255 and on.image[9:11, 10:30].max() == 255  # the borders do
    assert 0 < np.count_nonzero(on.image) < 200


# ---- configuration ------------------------------------------------------------

@pytest.mark.parametrize("changes,match", [
    (dict(crop_top_frac=0.6, crop_bottom_frac=0.6), "crop_top_frac"),
    (dict(crop_top_frac=0.7, crop_bottom_frac=0.6), "crop_top_frac"),
    (dict(crop_left_frac=0.5, crop_right_frac=0.5), "crop_left_frac"),
    (dict(blur_kernel=4), "odd"),
    (dict(blur_kernel=4, blur_enable=False), "odd"),
    (dict(threshold_lower=201, threshold_upper=200), "threshold_lower"),
    (dict(canny_low=151, canny_high=150), "canny_low"),
    (dict(mask_polygon="0,0;1,1"), "at least 3"),
    (dict(mask_polygon="0,0;0.5,0.5;1,1"), "degenerate"),
    (dict(mask_polygon="0,0;1,0;banana"), "mask_polygon"),
    (dict(mask_polygon="0,0;1,0;0,1.5"), "outside"),
    (dict(mask_polygon="0,0;1,0;0,nan"), "finite"),
    (dict(mask_polygon=""), "mask_polygon"),
    (dict(warp_src="0,0;1,0;1,1"), "exactly 4"),
    (dict(warp_src="0,0;1,0;1,1;0,1;0.5,0.5"), "exactly 4"),
    (dict(warp_src="0,0;1,0;0,1;1,1"), "degenerate"),  # a symmetric bow tie has zero area
    (dict(warp_src="0,0;1,0;0.5,0.2;0,1"), "convex"),  # a dart
    (dict(warp_src="0,0;0.5,0;1,0;0,1"), "degenerate"),
    (dict(warp_src="0,1;1,1;1,0;0,0"), "ordered"),  # counter-clockwise on screen
    (dict(crop_top_frac=1.5), "maximum"),
    (dict(blur_kernel=33), "maximum"),
    (dict(threshold_lower=-1), "minimum"),
    (dict(blur_enable=1), "bool"),
    (dict(crop_top_frac=float("nan")), "finite"),
])
def test_invalid_configs_raise(changes, match):
    with pytest.raises(ConfigError, match=match):
        PreprocessConfig(**changes)


def test_from_mapping_ignores_other_keys_and_validates():
    cfg = PreprocessConfig.from_mapping({"threshold_lower": 200, "groups": {}, "speed": 3})
    assert cfg.threshold_lower == 200 and cfg.blur_kernel == 5
    with pytest.raises(ConfigError):
        PreprocessConfig.from_mapping({"canny_low": 500, "canny_high": 100})


EXTREMES = [
    dict(blur_kernel=31),
    dict(blur_kernel=1),
    dict(threshold_lower=0, threshold_upper=0),
    dict(threshold_lower=255, threshold_upper=255),
    dict(canny_enable=True, canny_low=0, canny_high=0),
    dict(canny_enable=True, canny_low=1000, canny_high=1000),
    dict(warp_enable=True, warp_dst_margin_frac=0.0),
    dict(warp_enable=True, warp_dst_margin_frac=0.45),
    dict(crop_top_frac=0.0, crop_bottom_frac=1.0, crop_left_frac=0.0, crop_right_frac=1.0),
    dict(crop_top_frac=0.0, crop_bottom_frac=0.01, crop_left_frac=0.99, crop_right_frac=1.0),
    dict(grayscale_enable=False, threshold_enable=False, mask_enable=True, warp_enable=True, canny_enable=True),
    dict(grayscale_enable=False, blur_kernel=31, mask_enable=True, warp_enable=True),
]


@pytest.mark.parametrize("changes", EXTREMES)
@pytest.mark.parametrize("shape", [(480, 640, 3), (480, 640), (200, 200, 3)])
def test_config_bounds_run(changes, shape):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, size=shape, dtype=np.uint8)
    res = Preprocessor(_cfg(**changes)).process(img, debug=True)
    x0, y0, x1, y1 = res.roi
    assert res.image.shape == (y1 - y0, x1 - x0) and res.image.dtype == np.uint8
    assert res.debug.shape == shape[:2] + (3,)


def test_tiny_roi_with_largest_kernel_and_warp():
    img = np.random.default_rng(2).integers(0, 256, (20, 20, 3), dtype=np.uint8)
    res = _run(img, crop_top_frac=0.9, blur_kernel=31, warp_enable=True, canny_enable=True)
    assert res.image.shape == (2, 20)


# ---- contracts ----------------------------------------------------------------

@pytest.mark.parametrize("changes", [{}, dict(mask_enable=True, warp_enable=True, canny_enable=True), RAW,
                                     dict(RAW, crop_top_frac=0.5)])
def test_input_not_mutated_and_not_aliased(changes):
    img = render_road(RoadScene(seed=9, clutter=3)).image
    before = img.copy()
    res = Preprocessor(_cfg(**changes)).process(img, debug=True)
    np.testing.assert_array_equal(img, before)
    assert not np.shares_memory(res.image, img)
    assert not np.shares_memory(res.debug, img)
    assert res.image.flags.c_contiguous


@pytest.mark.parametrize("bad", [
    np.zeros((10, 10), np.float32),
    np.zeros((10, 10, 4), np.uint8),
    np.zeros((10, 10, 1), np.uint8),
    np.zeros((10,), np.uint8),
    np.zeros((0, 10), np.uint8),
    [[0, 1], [2, 3]],
])
def test_bad_input_raises(bad):
    with pytest.raises(PreprocessError):
        Preprocessor().process(bad)


def test_cached_geometry_per_size():
    pre = Preprocessor(_cfg(warp_enable=True, mask_enable=True))
    a = pre.process(np.zeros((480, 640), np.uint8)).warp_matrix
    b = pre.process(np.zeros((480, 640), np.uint8)).warp_matrix
    c = pre.process(np.zeros((240, 320), np.uint8)).warp_matrix
    assert a is b  # computed once per size
    assert not np.allclose(a, c)


def test_debug_overlay():
    img = render_road(RoadScene(seed=4)).image
    res = Preprocessor().process(img, debug=True)
    assert Preprocessor().process(img).debug is None
    x0, y0, x1, y1 = res.roi
    d = res.debug.astype(int)
    assert np.all(d[: y0 - 1] <= (img[: y0 - 1].astype(int) >> 1) + 1)  # outside the ROI: dimmed
    white = res.image > 0
    assert white.any()
    inner = res.debug[y0 + 1:y1 - 1, x0 + 1:x1 - 1][white[1:-1, 1:-1]]  # inside the green ROI box
    np.testing.assert_array_equal(inner, np.tile([0, 0, 255], (len(inner), 1)))  # white pixels shown red


def test_synthetic_lane_lines_survive_defaults():
    """On a clean synthetic frame the default pipeline keeps the lane lines at their true x."""
    frame = render_road(RoadScene(noise_sigma=2.0, seed=11))
    res = Preprocessor().process(frame.image)
    y0 = res.roi[1]
    for row in (260, 320, 380):
        assert frame.left_painted[row] and frame.right_painted[row]
        cols = np.nonzero(res.image[row - y0])[0]
        left = cols[cols < frame.center_x[row]]
        right = cols[cols > frame.center_x[row]]
        assert abs(left.mean() - frame.left_x[row]) < 1.5
        assert abs(right.mean() - frame.right_x[row]) < 1.5


# ---- CLI ----------------------------------------------------------------------

def test_cli_preprocess_writes_pngs_and_summary(tmp_path, capsys):
    import json

    from lane_following.cli.main import main

    src = tmp_path / "in"
    src.mkdir()
    frame = render_road(RoadScene(seed=1))
    cv2.imwrite(str(src / "f0.png"), frame.image)
    cv2.imwrite(str(src / "f1.png"), frame.image[:, ::-1])
    config = tmp_path / "pp.yaml"
    config.write_text("threshold_lower: 200\ncrop_top_frac: 0.5\n")
    out = tmp_path / "out"
    assert main(["preprocess", str(src), "--out", str(out), "--config", str(config), "--debug"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 2 and summary["config"]["threshold_lower"] == 200
    assert summary["records"][1]["roi"] == [0, 240, 640, 480]
    written = cv2.imread(str(out / "000000.png"), cv2.IMREAD_UNCHANGED)
    expected = Preprocessor(PreprocessConfig(threshold_lower=200, crop_top_frac=0.5)).process(frame.image).image
    np.testing.assert_array_equal(written, expected)
    assert (out / "000001_debug.png").is_file()
    config.write_text("threshold_lowr: 200\n")  # a typo is an error, not silently ignored
    assert main(["preprocess", str(src), "--out", str(out), "--config", str(config)]) == 1
    assert "threshold_lowr" in capsys.readouterr().err


def test_cli_bench_prints_both_configs(capsys):
    import json

    from lane_following.cli.main import main

    assert main(["bench-preprocess", "--frames", "3", "--scenes", "2", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    names = [r["config"] for r in report["results"]]
    assert "default" in names and "warp+canny" in names
    assert all(r["frames"] == 3 and r["p99"] >= r["p50"] > 0 for r in report["results"])
