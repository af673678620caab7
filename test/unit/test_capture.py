"""Camera capture core: config checks, camera matrix, looping a recorded source from memory, device controls
(against a fake VideoCapture) and the reopen back-off (against a fake clock)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lane_following.capture import (V4L2_EXPOSURE_APERTURE_PRIORITY, V4L2_EXPOSURE_MANUAL, CameraConfig, CaptureError,
                                    ControlReporter, ControlStatus, DeviceCapture, Reopener, apply_controls,
                                    camera_matrix, open_frames)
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


# --------------------------------------------------------------------------
# Device controls (a fake VideoCapture: there is no camera here)
# --------------------------------------------------------------------------

class FakeCapture:
    """OpenCV's VideoCapture surface: ``supported`` props take values, ``stubborn`` ones accept and keep theirs."""

    def __init__(self, opened=True, supported=(), stubborn=None, frames=()):
        self.opened = opened
        self.supported = set(supported)
        self.stubborn = dict(stubborn or {})
        self.values = {}
        self.sets = []  # (prop, value) in the order sent
        self.frames = list(frames)
        self.released = False

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self.opened

    def set(self, prop, value):
        self.sets.append((prop, value))
        if prop in self.stubborn:
            return True
        if prop in self.supported or prop in (cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT):
            self.values[prop] = value
            return True
        return False

    def get(self, prop):
        return self.stubborn.get(prop, self.values.get(prop, -1.0))

    def read(self):
        if not self.frames:
            return False, None
        return True, self.frames.pop(0)

    def release(self):
        self.released = True


ALL_CONTROLS = (cv2.CAP_PROP_AUTO_EXPOSURE, cv2.CAP_PROP_EXPOSURE, cv2.CAP_PROP_GAIN, cv2.CAP_PROP_AUTO_WB,
                cv2.CAP_PROP_WB_TEMPERATURE)


def test_controls_left_as_is_by_default_send_nothing() -> None:
    cap = FakeCapture(supported=ALL_CONTROLS)
    assert apply_controls(cap, CameraConfig()) == [] and cap.sets == []


def test_manual_exposure_switches_auto_off_first_and_reads_back() -> None:
    cap = FakeCapture(supported=ALL_CONTROLS)
    cfg = CameraConfig(auto_exposure=0, exposure=150, gain=20, auto_white_balance=0, white_balance_k=4600)
    results = apply_controls(cap, cfg)
    assert [r.name for r in results] == ["auto_exposure", "exposure", "gain", "auto_white_balance",
                                         "white_balance_k"]
    assert all(r.status is ControlStatus.APPLIED for r in results)
    assert cap.sets[0] == (cv2.CAP_PROP_AUTO_EXPOSURE, float(V4L2_EXPOSURE_MANUAL))
    assert cap.sets[1] == (cv2.CAP_PROP_EXPOSURE, 150.0) and cap.values[cv2.CAP_PROP_WB_TEMPERATURE] == 4600.0
    apply_controls(cap, CameraConfig(auto_exposure=1))
    assert cap.sets[-1] == (cv2.CAP_PROP_AUTO_EXPOSURE, float(V4L2_EXPOSURE_APERTURE_PRIORITY))


def test_unsupported_and_ignored_controls_are_named() -> None:
    cap = FakeCapture(supported=(cv2.CAP_PROP_AUTO_EXPOSURE,), stubborn={cv2.CAP_PROP_EXPOSURE: 312.0})
    results = apply_controls(cap, CameraConfig(auto_exposure=0, exposure=100, gain=5))
    by_name = {r.name: r for r in results}
    assert by_name["auto_exposure"].ok
    assert by_name["exposure"].status is ControlStatus.IGNORED and by_name["exposure"].read_back == 312.0
    assert by_name["gain"].status is ControlStatus.UNSUPPORTED
    assert "reads back 312" in by_name["exposure"].message("/dev/video0")
    assert "/dev/video0 does not support gain=5 (CAP_PROP_GAIN)" in by_name["gain"].message("/dev/video0")


def test_each_refused_control_is_reported_once_per_value() -> None:
    reporter = ControlReporter()
    cap = FakeCapture()
    first = reporter.new(apply_controls(cap, CameraConfig(gain=5, auto_white_balance=0)))
    assert [r.name for r in first] == ["gain", "auto_white_balance"]
    for _ in range(5):  # every reopen re-sends them: nothing new to say
        assert reporter.new(apply_controls(cap, CameraConfig(gain=5, auto_white_balance=0))) == []
    assert [r.name for r in reporter.new(apply_controls(cap, CameraConfig(gain=6)))] == ["gain"]  # a new value


def test_bad_control_combinations_are_refused() -> None:
    with pytest.raises(ConfigError, match="exposure=100 is ignored while auto_exposure is on"):
        CameraConfig(auto_exposure=1, exposure=100)
    with pytest.raises(ConfigError, match="white_balance_k=4000 is ignored"):
        CameraConfig(auto_white_balance=1, white_balance_k=4000)
    with pytest.raises(ConfigError, match="1000-10000 K"):
        CameraConfig(white_balance_k=500)
    assert CameraConfig(gain=3).controls_changed(CameraConfig()) and not CameraConfig().controls_changed(
        CameraConfig(rate_hz=10.0))
    assert CameraConfig(gain=3, auto_exposure=0).requested_controls == ("auto_exposure", "gain")
    assert CameraConfig().requested_controls == ()


def test_device_capture_opens_applies_reads_and_sends_only_changes() -> None:
    gray = np.full((4, 6), 7, np.uint8)
    cap = FakeCapture(supported=ALL_CONTROLS, frames=[gray])
    calls = []

    def opener(device, api):
        calls.append((device, api))
        return cap

    dev = DeviceCapture(CameraConfig(source="2", gain=10, device_width=320), opener=opener)
    assert calls == [(2, cv2.CAP_V4L2)] and cap.values[cv2.CAP_PROP_FRAME_WIDTH] == 320
    assert [r.name for r in dev.control_results] == ["gain"]
    frame = next(dev)
    assert frame.shape == (4, 6, 3) and frame[0, 0, 2] == 7
    with pytest.raises(CaptureError, match="stopped delivering"):
        next(dev)
    n = len(cap.sets)
    results = dev.set_controls(CameraConfig(source="2", gain=10, auto_exposure=0, device_width=320))
    assert [r.name for r in results] == ["auto_exposure"] and len(cap.sets) == n + 1
    dev.close()
    assert cap.released


def test_device_that_cannot_open_is_a_capture_error_and_released() -> None:
    cap = FakeCapture(opened=False)
    with pytest.raises(CaptureError, match="cannot open video device '/dev/video9'"):
        DeviceCapture(CameraConfig(source="/dev/video9"), opener=lambda d, a: cap)
    assert cap.released


# --------------------------------------------------------------------------
# Back-off (a fake clock)
# --------------------------------------------------------------------------

def test_backoff_doubles_to_its_cap_and_speaks_once_per_outage() -> None:
    r = Reopener(0.5, 5.0)
    now, tries, said = 0.0, [], []
    while now < 30.0:  # the camera node's 30 Hz timer, the device missing throughout
        if r.due(now):
            tries.append(round(now, 3))
            text = r.failed(now, "/dev/video9", "cannot open")
            if text:
                said.append(text)
        now = round(now + 1.0 / 30.0, 6)
    gaps = np.diff(tries)
    expected = [0.5, 1.0, 2.0, 4.0] + [5.0] * (len(gaps) - 4)  # s; each try waits for the next 33 ms tick
    assert all(e - 1e-9 <= g <= e + 1.0 / 30.0 + 2e-3 for g, e in zip(gaps, expected)), gaps  # tries: 1 ms
    assert len(tries) == 9 and [r.delay_s(k) for k in (1, 2, 3, 4, 5, 9)] == [0.5, 1.0, 2.0, 4.0, 5.0, 5.0]
    assert len(said) == 1 and "waiting for /dev/video9 (cannot open)" in said[0] and "up to 5 s" in said[0]
    back = r.opened(now, "/dev/video9")
    assert back is not None and "/dev/video9 is delivering after 30.0 s of waiting (9 failed attempts)" in back
    assert r.due(now) and r.opened(now + 1.0, "/dev/video9") is None  # not said again while it delivers
    assert r.failed(now + 2.0, "/dev/video9", "stopped delivering frames") is not None  # a new outage: said once


def test_backoff_rejects_bad_limits() -> None:
    for lo, hi in ((0.0, 5.0), (2.0, 1.0), (float("nan"), 5.0)):
        with pytest.raises(ValueError):
            Reopener(lo, hi)
