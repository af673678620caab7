"""The REU presets (``config/presets/reu/<algorithm>.yaml``) load strictly and hold the original code's values."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from lane_following.control.controller import VehicleControllerConfig
from lane_following.detectors import ALGORITHMS
from lane_following.preprocess import PreprocessConfig
from lane_following.presets import PresetError, load_preset, preset_path, section_class, section_config

W = 640  # px, the ACTor camera width the original's pixel values refer to

# The original's values (issue 15), in our names: {algorithm: {section: {key: value}}}.
GENERIC = {"preprocessor_mode": "generic", "crop_top_frac": 0.55, "blur_enable": True, "blur_kernel": 5,
           "grayscale_enable": True, "threshold_enable": True, "threshold_mode": "fixed", "threshold_lower": 220,
           "canny_enable": True, "mask_enable": False, "warp_enable": False,
           "squeeze_factor_top": 0.1, "squeeze_factor_bottom": 0.4}
CONTROLLER = {"speed": 1.0, "twist_law": "reu", "twist_multiplier": 1.0, "sensitivity": 1.0,
              "accel_limit": 0.0, "decel_limit": 0.0, "drive_on": False}
ORIGINAL = {
    "largest_contour": {
        "preprocessor": GENERIC,
        "lane_detector": {"dilate_kernel_px": 5, "dilate_iterations": 3, "follow_side": "right",
                          "search_half_only": True, "offset_top_frac": 180.0 / W, "offset_bottom_frac": 180.0 / W,
                          "other_side_fallback": False},
    },
    "lsrl": {
        "preprocessor": {"preprocessor_mode": "generic", "crop_top_frac": 0.5, "blur_enable": False,
                         "threshold_mode": "fixed", "threshold_lower": 200},
        "lane_detector": {"warp_width_frac": 0.5, "hough_rho_px": 3.0, "hough_threshold": 20, "min_abs_slope": 1.5,
                          "extension_factor": 1.5, "min_side_points": 10, "angle_law": "reu", "dead_band": 0.15,
                          "src_top_half_width_frac": 0.5, "src_bottom_half_width_frac": 1.54,
                          "crop_lines_hor": 0.5, "crop_lines_ver": 0.5, "triangle_mask": True,
                          "lookahead_frac": 0.75},
    },
    "kmeans": {
        "preprocessor": GENERIC,
        "lane_detector": {"search_row_frac": 0.5, "band_half_frac": 0.0, "min_lane_gap_frac": 100.0 / W,
                          "min_run_px": 1, "max_run_frac": 1.0, "max_white_frac": 1.0, "alt_bands": 0,
                          "min_abs_slope": 0.0, "width_min_ratio": 0.0, "width_max_ratio": 10.0},
    },
    "dbscan": {
        "preprocessor": GENERIC,
        "lane_detector": {"hough_threshold": 20, "min_line_length_px": 10, "max_line_gap_px": 10, "hough_rho_px": 3.0,
                          "min_abs_slope": 0.5, "extension_max_length_px": 100, "percent_downsample": 10.0,
                          "eps_px": 70.0, "min_samples": 3, "min_cluster_points": 10, "canny_enable": False,
                          "centre_mode": "centroid"},
    },
    "deeplsd": {
        "preprocessor": {"crop_top_frac": 0.55},
        "lane_detector": {"min_abs_slope": 0.3, "min_length_px": 10.0, "eps_px": 100.0, "min_samples": 2,
                          "offset_top_frac": 100.0 / W, "offset_bottom_frac": 100.0 / W, "publish_rate_hz": 60.0,
                          "paint_mask_threshold": 170, "paint_mask_dilate_px": 5, "paint_contrast": 0.0,
                          "extension_factor": 2.0, "extension_mode": "per_end", "inference_rate_hz": 5.0,
                          "one_line_target": "image_centre"},
    },
}


# Detectors the original REU code did not have: no reu preset (there are no original values to hold).
NOT_IN_ORIGINAL = ("birdseye_track",)


def test_every_algorithm_has_an_reu_preset() -> None:
    assert sorted(ORIGINAL) == sorted(a for a in ALGORITHMS if a not in NOT_IN_ORIGINAL)


@pytest.mark.parametrize("algorithm", NOT_IN_ORIGINAL)
def test_a_detector_the_original_lacked_has_no_reu_preset(algorithm: str) -> None:
    with pytest.raises(PresetError, match="has no preset for %r" % algorithm):
        load_preset(algorithm, "reu")


@pytest.mark.parametrize("algorithm", sorted(ORIGINAL))
def test_reu_preset_loads_strictly_and_holds_the_original_values(algorithm: str) -> None:
    preset = load_preset(algorithm, "reu")  # strict: raises PresetError on anything unknown or invalid
    assert preset_path(algorithm, "reu").endswith("/reu/%s.yaml" % algorithm)
    wanted = dict(ORIGINAL[algorithm], vehicle_controller=CONTROLLER)
    for section, values in wanted.items():
        config = section_class(section, algorithm).from_mapping(preset.get(section, {}), strict=True)
        for key, value in values.items():
            got = getattr(config, key)
            if isinstance(value, float):
                assert math.isclose(got, value, rel_tol=1e-9), (algorithm, section, key, got, value)
            else:
                assert got == value, (algorithm, section, key, got, value)


def test_deeplsd_cut_lines_give_ten_over_the_roi() -> None:
    preset = load_preset("deeplsd", "reu")
    roi_rows = 480 - int(round(PreprocessConfig.from_mapping(preset["preprocessor"]).crop_top_frac * 480))
    spacing = section_class("lane_detector", "deeplsd").from_mapping(preset["lane_detector"]).cut_spacing_px
    assert roi_rows // spacing in (9, 10)  # 10 horizontal cut lines including the bottom row


@pytest.mark.parametrize("algorithm", sorted(ORIGINAL))
def test_every_value_is_commented_with_its_original_name(algorithm: str) -> None:
    with open(preset_path(algorithm, "reu")) as f:
        lines = [ln for ln in f if re.match(r"\s+\w+\s*:\s*\S", ln)]
    assert lines and all("#" in ln for ln in lines), [ln for ln in lines if "#" not in ln]


def test_reu_presets_differ_from_ours_where_the_original_did() -> None:
    ours = VehicleControllerConfig.from_mapping(load_preset("dbscan", "course").get("vehicle_controller", {}))
    reu = VehicleControllerConfig.from_mapping(load_preset("dbscan", "reu")["vehicle_controller"])
    assert (ours.twist_law, reu.twist_law) == ("ours", "reu")
    assert ours.sensitivity != reu.sensitivity


def test_lsrl_pers_quad_is_the_inverse_of_the_original_warp() -> None:
    # The original warped the whole crop (rows x cols) onto a trapezoid (bottom edge int(0.17 cols) ..
    # int(0.5 cols) - int(0.17 cols), output int(0.5 cols) wide): the output's bottom corners come from 1.54
    # widths either side of the centre, its top corners from the crop's top corners.
    import cv2

    rows, cols = 240, 640
    trap = np.float32([[0, 0], [320, 0], [320 - 108, rows], [108, rows]])
    m = cv2.getPerspectiveTransform(np.float32([[0, 0], [cols, 0], [cols, rows], [0, rows]]), trap)
    corners = cv2.perspectiveTransform(np.float32([[[0, 0], [320, 0], [320, rows], [0, rows]]]), np.linalg.inv(m))[0]
    cfg = load_preset("lsrl", "reu")["lane_detector"]
    half_bottom = (corners[2, 0] - corners[3, 0]) / 2.0 / (cols - 1)
    assert cfg["src_bottom_half_width_frac"] == pytest.approx(half_bottom, abs=0.01)
    assert corners[0, 0] == pytest.approx(0.0, abs=1e-3) and corners[1, 0] == pytest.approx(cols, abs=1e-3)


def test_lsrl_fit_window_and_triangle_mask() -> None:
    from lane_following.detectors.lsrl import LsrlDetector

    pts = np.array([[10.0, 10.0], [160.0, 200.0], [300.0, 230.0], [160.0, 60.0]], np.float32)
    # crop 0.5 / 0.5 of a 320 x 240 view: x in [80, 240], y in [120, 240]
    inside = LsrlDetector.window_points(pts, (80.0, 240.0, 120.0, 240.0, None))
    assert inside.tolist() == [[160.0, 200.0]]
    # lines leaning left (m = dx/dy < 0): the upper-left triangle of the window, 60 px high, |m| * 60 wide
    corner = np.array([[85.0, 125.0], [235.0, 125.0], [85.0, 200.0]], np.float32)
    kept = LsrlDetector.window_points(corner, (80.0, 240.0, 120.0, 240.0, -0.8))
    assert kept.tolist() == [[235.0, 125.0], [85.0, 200.0]]
    kept = LsrlDetector.window_points(corner, (80.0, 240.0, 120.0, 240.0, 0.8))  # leaning right: upper right
    assert kept.tolist() == [[85.0, 125.0], [85.0, 200.0]]


def test_lsrl_reu_window_options_are_off_in_our_presets() -> None:
    from lane_following.detectors.lsrl import LsrlConfig

    for setting in ("course", "highway"):
        cfg = LsrlConfig.from_mapping(load_preset("lsrl", setting).get("lane_detector", {}), strict=True)
        assert (cfg.crop_lines_hor, cfg.crop_lines_ver, cfg.triangle_mask) == (1.0, 0.0, False)


def test_the_easy_birdseye_squeeze_is_the_originals() -> None:
    """The original node moved the ROI's top corners ``0.2 * cols / 2`` and the bottom ones ``0.8 * cols / 2``
    inward (its factors are of the half width, ours of the width): the same corners at 640 px, within a pixel."""
    import cv2

    from lane_following.preprocess import squeeze_matrix

    cfg = load_preset("dbscan", "reu")["preprocessor"]
    rows = 216  # the ROI under crop 55 % of 480
    m = squeeze_matrix(rows, W, cfg["squeeze_factor_top"], cfg["squeeze_factor_bottom"])
    corners = np.array([[[0.0, 0.0], [W - 1.0, 0.0], [W - 1.0, rows - 1.0], [0.0, rows - 1.0]]], np.float32)
    got = cv2.perspectiveTransform(corners, m)[0]
    half = W / 2.0
    want = [[0.2 * half, 0.0], [W - 0.2 * half, 0.0], [W - 0.8 * half, rows], [0.8 * half, rows]]
    assert np.abs(got - np.array(want)).max() <= 1.0 + 1e-6, got


def test_deeplsd_reu_options_are_off_in_our_presets() -> None:
    from lane_following.detectors.deeplsd import DeepLsdConfig

    def reu_options(cfg):
        return (cfg.paint_mask_threshold, cfg.extension_factor, cfg.extension_mode, cfg.inference_rate_hz,
                cfg.one_line_target)

    ours = (0, 1.0, "total", 0.0, "line_offset")
    assert reu_options(DeepLsdConfig()) == ours
    for setting in ("course", "highway", "beyond"):
        cfg = section_config(load_preset("deeplsd", setting), "lane_detector", "deeplsd")
        assert reu_options(cfg) == ours, setting
    reu = section_config(load_preset("deeplsd", "reu"), "lane_detector", "deeplsd")
    assert reu_options(reu) == (170, 2.0, "per_end", 5.0, "image_centre")
    assert reu.extension_total() == 5.0  # the original's extension 2: each end by 2 lengths


def test_deeplsd_reu_controller_waits_for_the_5_hz_estimates() -> None:
    # At 5 Hz inference an estimate is 0.2 s plus the inference old when the next one comes: the controller's
    # stale_timeout (0.15 s by default) would stop the car between every two estimates.
    preset = load_preset("deeplsd", "reu")
    det = section_class("lane_detector", "deeplsd").from_mapping(preset["lane_detector"], strict=True)
    ctrl = VehicleControllerConfig.from_mapping(preset["vehicle_controller"], strict=True)
    assert ctrl.stale_timeout >= 1.0 / det.inference_rate_hz + 0.25
    assert VehicleControllerConfig().stale_timeout < 1.0 / det.inference_rate_hz
