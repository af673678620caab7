"""Frame capture for the camera node: a V4L2 device, or any input :mod:`lane_following.frames` reads.

ROS-free; the node adds stamps and publishing.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Iterator, List

import numpy as np

from lane_following.params import ConfigBase, ConfigError, cfg_field


@dataclass(frozen=True)
class CameraConfig(ConfigBase):
    """Mirrors ``cfg/Camera.cfg``."""

    CFG = "Camera"

    source: str = cfg_field("/dev/video0")
    loop: bool = cfg_field(True)
    rate_hz: float = cfg_field(30.0, 0.1, 120.0)
    frame_id: str = cfg_field("camera")
    focal_px: float = cfg_field(440.0, 0.0, 5000.0)
    device_width: int = cfg_field(640, 0, 4096)
    device_height: int = cfg_field(480, 0, 4096)

    def check(self) -> None:
        if not self.source.strip():
            raise ConfigError("Camera.source is empty")

    @property
    def is_device(self) -> bool:
        s = self.source.strip()
        return s.isdigit() or s.startswith("/dev/video")


class CaptureError(ValueError):
    """The source cannot be opened or stopped delivering frames."""


def camera_matrix(width: int, height: int, focal_px: float) -> np.ndarray:
    """Pinhole K ``(3, 3) float64`` with the principal point at the image centre (zeros if focal unknown)."""
    if focal_px <= 0:
        return np.zeros((3, 3))
    return np.array([[focal_px, 0.0, (width - 1) / 2.0], [0.0, focal_px, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def open_frames(config: CameraConfig) -> Iterator[np.ndarray]:
    """Yield ``(H, W, 3) uint8`` BGR frames from the configured source until it ends.

    Raises:
        CaptureError: the device or file cannot be opened, or a device stops delivering.
    """
    if config.is_device:
        return _device_frames(config)
    if not os.path.exists(config.source):
        raise CaptureError("camera source %r does not exist" % config.source)
    from lane_following.frames import iter_frames

    if not config.loop:
        return (f.image for f in iter_frames([config.source], loop=False))
    return _replay(config.source)


LOOP_CACHE_BYTES = 256 * 2 ** 20  # decoded frames kept for looping (a 640x480 frame is 0.9 MB)


def _replay(source: str) -> Iterator[np.ndarray]:
    """Loop a recorded source, decoding it only once when it fits in :data:`LOOP_CACHE_BYTES`.

    Decoding (bz2 bag chunks, video, PNG) can cost more than a frame period; replaying from memory
    keeps the set rate.  A source too large for the cache is re-read on every pass.
    """
    from lane_following.frames import iter_frames

    cache: List[np.ndarray] = []
    size = 0
    for f in iter_frames([source], loop=False):
        if size <= LOOP_CACHE_BYTES:
            cache.append(f.image)
            size += f.image.nbytes
        yield f.image
    if not cache:
        raise CaptureError("%s holds no frames" % source)
    while True:
        if size > LOOP_CACHE_BYTES:
            for f in iter_frames([source], loop=False):
                yield f.image
        else:
            for img in cache:
                yield img


def _device_frames(config: CameraConfig) -> Iterator[np.ndarray]:
    import cv2

    s = config.source.strip()
    cap = cv2.VideoCapture(int(s) if s.isdigit() else s, cv2.CAP_V4L2)
    if not cap.isOpened():
        raise CaptureError("cannot open video device %r" % s)
    if config.device_width:
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, config.device_width)
    if config.device_height:
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, config.device_height)
    try:
        while True:
            ok, frame = cap.read()
            if not ok or frame is None:
                raise CaptureError("video device %r stopped delivering frames" % s)
            if frame.ndim == 2:
                frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            yield frame
    finally:
        cap.release()

