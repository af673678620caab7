"""The Preprocessor's REU variants (``preprocessor_mode``): generic, easy_birdseye, crop_only, passthrough."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lane_following.params import ConfigError
from lane_following.preprocess import (
    PREPROCESSOR_MODES,
    PreprocessConfig,
    PreprocessError,
    Preprocessor,
    squeeze_matrix,
)

H, W = 480, 640


def _frame() -> np.ndarray:
    """Grey road, two white lines converging upwards (perspective) in the lower half, a bright sky."""
    img = np.full((H, W, 3), 90, np.uint8)
    img[:150] = 200
    cv2.line(img, (60, H - 1), (270, 230), (255, 255, 255), 9)
    cv2.line(img, (580, H - 1), (370, 230), (255, 255, 255), 9)
    return img


def _run(mode: str, **kw) -> np.ndarray:
    return Preprocessor(PreprocessConfig(preprocessor_mode=mode, **kw)).process(_frame()).image


def test_generic_is_the_default_and_unchanged() -> None:
    assert PreprocessConfig().preprocessor_mode == "generic"
    assert np.array_equal(_run("generic"), Preprocessor().process(_frame()).image)


def test_passthrough_is_the_whole_frame_in_grey() -> None:
    frame = _frame()
    out = Preprocessor(PreprocessConfig(preprocessor_mode="passthrough")).process(frame)
    assert np.array_equal(out.image, cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
    assert out.roi == (0, 0, W, H)
    assert out.image.base is None or not np.shares_memory(out.image, frame)


def test_crop_only_is_the_roi_in_grey_without_threshold() -> None:
    frame = _frame()
    out = Preprocessor(PreprocessConfig(preprocessor_mode="crop_only", crop_top_frac=0.55)).process(frame)
    top = int(round(0.55 * H))
    assert np.array_equal(out.image, cv2.cvtColor(frame[top:], cv2.COLOR_BGR2GRAY))
    assert {90, 255} <= set(np.unique(out.image))  # grey levels, not a mask


def test_squeeze_matrix_maps_the_roi_corners_inward() -> None:
    m = squeeze_matrix(100, 201, 0.1, 0.3)
    corners = np.array([[[0, 0], [200, 0], [200, 99], [0, 99]]], np.float32)
    got = cv2.perspectiveTransform(corners, m)[0]
    assert np.allclose(got, [[20, 0], [180, 0], [140, 99], [60, 99]], atol=1e-3)
    with pytest.raises(PreprocessError):
        squeeze_matrix(100, 200, 0.5, 0.1)


def _line_columns(mask: np.ndarray, row: int) -> np.ndarray:
    cols = np.flatnonzero(mask[row] > 0)
    return np.array([cols[cols < mask.shape[1] // 2].mean(), cols[cols >= mask.shape[1] // 2].mean()])


def test_easy_birdseye_straightens_converging_lines() -> None:
    cfg = dict(threshold_mode="fixed", threshold_lower=220)
    generic = _run("generic", **cfg)
    bev = _run("easy_birdseye", squeeze_factor_top=0.0, squeeze_factor_bottom=0.3, **cfg)
    assert generic.shape == bev.shape and set(np.unique(bev)) <= {0, 255}
    top, bottom = 60, generic.shape[0] - 10
    gap_generic = np.diff(_line_columns(generic, bottom))[0] - np.diff(_line_columns(generic, top))[0]
    gap_bev = np.diff(_line_columns(bev, bottom))[0] - np.diff(_line_columns(bev, top))[0]
    # the lines converge by > 300 px over the ROI in the camera view, by far less after the squeeze
    assert gap_generic > 300.0
    assert abs(gap_bev) < 0.5 * gap_generic


def test_easy_birdseye_with_no_squeeze_is_the_generic_extraction() -> None:
    cfg = dict(threshold_mode="fixed", squeeze_factor_top=0.0, squeeze_factor_bottom=0.0)
    assert np.array_equal(_run("easy_birdseye", **cfg), _run("generic", **cfg))


def test_easy_birdseye_canny_runs_last() -> None:
    out = _run("easy_birdseye", threshold_mode="fixed", canny_enable=True)
    assert set(np.unique(out)) <= {0, 255} and 0 < np.count_nonzero(out) < out.size // 10


@pytest.mark.parametrize("mode", PREPROCESSOR_MODES)
def test_every_mode_gives_mono8_and_leaves_the_input(mode: str) -> None:
    frame = _frame()
    copy = frame.copy()
    res = Preprocessor(PreprocessConfig(preprocessor_mode=mode)).process(frame, debug=True)
    assert res.image.dtype == np.uint8 and res.image.ndim == 2 and res.image.flags["C_CONTIGUOUS"]
    assert res.debug is not None and res.debug.shape == frame.shape
    assert np.array_equal(frame, copy)


def test_crop_gray_follows_the_mode() -> None:
    frame = _frame()
    assert Preprocessor(PreprocessConfig(preprocessor_mode="passthrough")).crop_gray(frame).shape == (H, W)
    assert Preprocessor(PreprocessConfig(preprocessor_mode="crop_only")).crop_gray(frame).shape == (H - 216, W)


def test_unknown_mode_is_refused() -> None:
    with pytest.raises(ConfigError):
        PreprocessConfig(preprocessor_mode="birdseye")
