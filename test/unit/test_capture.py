"""Camera capture core: config checks, camera matrix, looping a recorded source from memory."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lane_following.capture import CameraConfig, CaptureError, camera_matrix, open_frames
from lane_following.params import ConfigError


def _folder(tmp_path, n=3):
    for i in range(n):
        img = np.full((20, 30, 3), 40 * i, np.uint8)
        cv2.imwrite(str(tmp_path / ("%02d.png" % i)), img)
    return str(tmp_path)


def test_loop_replays_the_folder_in_order(tmp_path) -> None:
    frames = open_frames(CameraConfig(source=_folder(tmp_path), loop=True))
    values = [int(next(frames)[0, 0, 0]) for _ in range(7)]
    assert values == [0, 40, 80, 0, 40, 80, 0]


def test_no_loop_ends(tmp_path) -> None:
    frames = list(open_frames(CameraConfig(source=_folder(tmp_path), loop=False)))
    assert len(frames) == 3 and frames[0].shape == (20, 30, 3)


def test_missing_source_is_a_capture_error(tmp_path) -> None:
    with pytest.raises(CaptureError):
        open_frames(CameraConfig(source=str(tmp_path / "nope")))


def test_empty_source_string_is_rejected() -> None:
    with pytest.raises(ConfigError):
        CameraConfig(source="  ")


def test_device_names_are_recognised() -> None:
    assert CameraConfig(source="0").is_device and CameraConfig(source="/dev/video2").is_device
    assert not CameraConfig(source="/tmp/video.mp4").is_device


def test_camera_matrix() -> None:
    k = camera_matrix(640, 480, 440.0)
    assert k[0, 0] == 440.0 and k[1, 1] == 440.0 and k[0, 2] == 319.5 and k[1, 2] == 239.5
    assert not camera_matrix(640, 480, 0.0).any()
