"""Frame capture for the camera node: a V4L2 device, or any input :mod:`lane_following.frames` reads.

* :class:`DeviceCapture`: a V4L2 device through OpenCV, with the controls that decide what paint looks like
  (auto exposure, exposure, gain, auto white balance, white balance temperature) applied where the device
  supports them (:func:`apply_controls`; each unsupported or ignored request is reported once by
  :class:`ControlReporter`).
* :class:`Reopener`: when to retry a missing or lost source (exponential back-off) and what to say about it,
  once per outage.

ROS-free, and it never logs or sleeps: results and messages are returned; the node adds stamps, publishing
and logging.
"""
from __future__ import annotations

import enum
import math
import os
from dataclasses import dataclass
from typing import Any, Callable, Iterator, List, Optional, Sequence, Set, Tuple

import numpy as np

from lane_following.params import ConfigBase, ConfigError, cfg_field

LEAVE = -1  # a control's "leave as the device has it" value (cfg/Camera.cfg)
AUTO_OFF, AUTO_ON = 0, 1  # auto_exposure / auto_white_balance (cfg/Camera.cfg)
# V4L2 exposure_auto menu values, which OpenCV's V4L2 backend passes through for CAP_PROP_AUTO_EXPOSURE:
V4L2_EXPOSURE_MANUAL = 1
V4L2_EXPOSURE_APERTURE_PRIORITY = 3  # automatic exposure time, fixed iris (what UVC webcams offer)
RETRY_INITIAL_S = 0.5  # s, first wait before reopening a missing or lost source
RETRY_MAX_S = 5.0  # s, the wait doubles up to this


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
    auto_exposure: int = cfg_field(-1, -1, 1)
    exposure: int = cfg_field(-1, -1, 100000)
    gain: int = cfg_field(-1, -1, 10000)
    auto_white_balance: int = cfg_field(-1, -1, 1)
    white_balance_k: int = cfg_field(-1, -1, 10000)

    def check(self) -> None:
        if not self.source.strip():
            raise ConfigError("Camera.source is empty")
        if self.auto_exposure == AUTO_ON and self.exposure != LEAVE:
            raise ConfigError("Camera.exposure=%d is ignored while auto_exposure is on (1): set auto_exposure 0 "
                              "(manual) or exposure -1 (leave)" % self.exposure)
        if self.auto_white_balance == AUTO_ON and self.white_balance_k != LEAVE:
            raise ConfigError("Camera.white_balance_k=%d is ignored while auto_white_balance is on (1): set "
                              "auto_white_balance 0 or white_balance_k -1" % self.white_balance_k)
        if self.white_balance_k != LEAVE and not 1000 <= self.white_balance_k <= 10000:
            raise ConfigError("Camera.white_balance_k=%d: a colour temperature is 1000-10000 K (-1 = leave)"
                              % self.white_balance_k)

    @property
    def requested_controls(self) -> Tuple[str, ...]:
        """Names of the device controls set to a value (not -1 = leave)."""
        return tuple(name for name, _, _ in CONTROLS if getattr(self, name) != LEAVE)

    def controls_changed(self, other: "CameraConfig") -> bool:
        """Whether ``other`` asks for different device controls (applied live, without reopening)."""
        return any(getattr(self, name) != getattr(other, name) for name, _, _ in CONTROLS)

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


# --------------------------------------------------------------------------
# Device controls
# --------------------------------------------------------------------------

def _auto_exposure_value(v: int) -> float:
    return float(V4L2_EXPOSURE_APERTURE_PRIORITY if v == AUTO_ON else V4L2_EXPOSURE_MANUAL)


#: (cfg name, OpenCV property name, cfg value -> device value), in the order they are applied: an automatic
#: mode is switched off before the manual value it governs is set (a device refuses a manual exposure while its
#: auto exposure is on).
CONTROLS: Tuple[Tuple[str, str, Callable[[int], float]], ...] = (
    ("auto_exposure", "CAP_PROP_AUTO_EXPOSURE", _auto_exposure_value),
    ("exposure", "CAP_PROP_EXPOSURE", float),
    ("gain", "CAP_PROP_GAIN", float),
    ("auto_white_balance", "CAP_PROP_AUTO_WB", float),
    ("white_balance_k", "CAP_PROP_WB_TEMPERATURE", float),
)


class ControlStatus(enum.Enum):
    """What became of one control request."""

    APPLIED = "applied"
    UNSUPPORTED = "unsupported"  # VideoCapture.set returned False
    IGNORED = "ignored"  # set returned True, but the device reads back another value


@dataclass(frozen=True)
class ControlResult:
    """One control request sent to the device.

    Attributes:
        name: the cfg parameter (``exposure``).
        prop: the OpenCV property (``CAP_PROP_EXPOSURE``).
        requested: the value sent to the device (device units; auto_exposure as V4L2's menu value).
        status: what happened.
        read_back: the value the device reports afterwards (NaN if it reports none).
    """

    name: str
    prop: str
    requested: float
    status: ControlStatus
    read_back: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.status is ControlStatus.APPLIED

    def message(self, source: str) -> str:
        if self.status is ControlStatus.UNSUPPORTED:
            return ("%s does not support %s=%g (%s): left as the device has it"
                    % (source, self.name, self.requested, self.prop))
        return ("%s did not take %s=%g (%s): it reads back %g" % (source, self.name, self.requested, self.prop,
                                                                  self.read_back))


#: A read-back within this of the request counts as applied (devices round to their step).
READ_BACK_TOLERANCE = 0.5


def apply_controls(cap: Any, config: CameraConfig, previous: Optional[CameraConfig] = None,
                   cv2_module: Any = None) -> List[ControlResult]:
    """Send the configured device controls (not ``-1`` = leave) to an open ``cv2.VideoCapture``.

    Args:
        cap: the capture (anything with OpenCV's ``set(prop, value) -> bool`` and ``get(prop) -> float``).
        config: the requested controls.
        previous: the config last applied; only the controls that differ from it are sent (None: all).
        cv2_module: where the ``CAP_PROP_*`` ids come from (default: ``cv2``).

    Returns:
        One result per control sent, in :data:`CONTROLS` order.
    """
    if cv2_module is None:
        import cv2 as cv2_module
    out = []
    for name, prop, to_device in CONTROLS:
        value = getattr(config, name)
        if value == LEAVE or (previous is not None and getattr(previous, name) == value):
            continue
        prop_id = getattr(cv2_module, prop)
        requested = to_device(value)
        if not cap.set(prop_id, requested):
            out.append(ControlResult(name, prop, requested, ControlStatus.UNSUPPORTED))
            continue
        got = float(cap.get(prop_id))
        status = ControlStatus.APPLIED if abs(got - requested) <= READ_BACK_TOLERANCE else ControlStatus.IGNORED
        out.append(ControlResult(name, prop, requested, status, got))
    return out


class ControlReporter:
    """Which control failures are new: each (control, requested value) is reported once per node lifetime.

    The controls are re-sent at every reopen of a device, and a user tuning a value live gets one report per
    value tried, never one per frame or per reconnect.
    """

    def __init__(self) -> None:
        self._seen: Set[Tuple[str, float, ControlStatus]] = set()

    def new(self, results: Sequence[ControlResult]) -> List[ControlResult]:
        fresh = []
        for r in results:
            key = (r.name, r.requested, r.status)
            if not r.ok and key not in self._seen:
                self._seen.add(key)
                fresh.append(r)
        return fresh


# --------------------------------------------------------------------------
# The device
# --------------------------------------------------------------------------

class DeviceCapture:
    """An open V4L2 device; iterating yields ``(H, W, 3) uint8`` BGR frames.

    Args:
        config: source, requested size and controls.
        opener: ``opener(device, api) -> VideoCapture`` (default ``cv2.VideoCapture``; tests pass a fake).

    Attributes:
        control_results: what became of the controls sent at open and by :meth:`set_controls` since.

    Raises:
        CaptureError: the device cannot be opened.
    """

    def __init__(self, config: CameraConfig, opener: Optional[Callable[..., Any]] = None) -> None:
        import cv2

        self._cv2 = cv2
        self.source = config.source.strip()
        device = int(self.source) if self.source.isdigit() else self.source
        self._cap = (opener or cv2.VideoCapture)(device, cv2.CAP_V4L2)
        if not self._cap.isOpened():
            self._cap.release()
            raise CaptureError("cannot open video device %r" % self.source)
        if config.device_width:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, config.device_width)
        if config.device_height:
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, config.device_height)
        self._config = config
        self.control_results = apply_controls(self._cap, config, cv2_module=cv2)

    def set_controls(self, config: CameraConfig) -> List[ControlResult]:
        """Send the controls that differ from the last config (live reconfigure); returns their results."""
        results = apply_controls(self._cap, config, previous=self._config, cv2_module=self._cv2)
        self._config = config
        self.control_results = list(results)
        return results

    def read(self) -> np.ndarray:
        """The next frame. Raises CaptureError when the device stops delivering (unplugged, driver error)."""
        ok, frame = self._cap.read()
        if not ok or frame is None:
            raise CaptureError("video device %r stopped delivering frames" % self.source)
        if frame.ndim == 2:
            frame = self._cv2.cvtColor(frame, self._cv2.COLOR_GRAY2BGR)
        return frame

    def __iter__(self) -> "DeviceCapture":
        return self

    def __next__(self) -> np.ndarray:
        return self.read()

    def close(self) -> None:
        self._cap.release()


def _device_frames(config: CameraConfig) -> Iterator[np.ndarray]:
    return DeviceCapture(config)


# --------------------------------------------------------------------------
# Retrying a missing or lost source
# --------------------------------------------------------------------------

class Reopener:
    """When to retry opening a source that is missing or was lost, and what to say, once per outage.

    Waits ``initial_s`` after a failure, doubling after each further failure up to ``max_s``; a success
    resets it.  The first failure of an outage returns a message naming what is awaited and how often it is
    retried; later failures return None; the first success after an outage returns a recovery message.
    The caller passes the time (a monotonic clock, s), so nothing here sleeps or reads a clock.
    """

    def __init__(self, initial_s: float = RETRY_INITIAL_S, max_s: float = RETRY_MAX_S) -> None:
        if not (math.isfinite(initial_s) and math.isfinite(max_s)) or initial_s <= 0 or max_s < initial_s:
            raise ValueError("need 0 < initial_s <= max_s, got %r, %r" % (initial_s, max_s))
        self.initial_s = float(initial_s)
        self.max_s = float(max_s)
        self.failures = 0  # consecutive failures in the current outage
        self._next_try = -math.inf
        self._outage_start = math.nan

    @property
    def waiting(self) -> bool:
        return self.failures > 0

    def delay_s(self, failures: int) -> float:
        """Wait after the ``failures``-th consecutive failure (s)."""
        return min(self.max_s, self.initial_s * 2.0 ** max(0, failures - 1))

    def due(self, now: float) -> bool:
        """Whether a (re)open should be tried at ``now``."""
        return now >= self._next_try

    def failed(self, now: float, what: str, reason: str) -> Optional[str]:
        """Record a failed open (or a lost source) at ``now``; the message to log, on the first failure only."""
        self.failures += 1
        self._next_try = now + self.delay_s(self.failures)
        if self.failures > 1:
            return None
        self._outage_start = now
        return ("waiting for %s (%s); retrying after %g s, the wait doubling up to %g s"
                % (what, reason, self.initial_s, self.max_s))

    def opened(self, now: float, what: str) -> Optional[str]:
        """Record a successful open; the message to log when it ends an outage."""
        text = None
        if self.failures:
            text = "%s is delivering after %.1f s of waiting (%d failed attempt%s)" % (
                what, now - self._outage_start, self.failures, "" if self.failures == 1 else "s")
        self.failures = 0
        self._next_try = -math.inf
        return text
