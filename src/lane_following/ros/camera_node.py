"""Node ``camera``: a V4L2 device, video file, image folder or bag -> ``image_raw``.

This is how a real vehicle's camera and recorded footage enter the pipeline.

Publishes:
    image_raw (sensor_msgs/Image, bgr8): header.stamp = capture time, frame_id from the config.
    camera_info (sensor_msgs/CameraInfo): pinhole K from ``focal_px``, principal point at the centre.

Parameters (cfg/Camera.cfg, dynamic_reconfigure): source, loop, rate_hz, frame_id, focal_px,
    device_width, device_height; the device controls auto_exposure, exposure, gain, auto_white_balance,
    white_balance_k (-1 = leave as is).  Changing ``source``, ``loop`` or the device size reopens the source;
    a changed control is sent to the open device at once.  A control the device refuses is logged once
    (per value).

A missing or lost source is retried with exponential back-off (``capture.RETRY_INITIAL_S`` = 0.5 s doubling
to ``capture.RETRY_MAX_S`` = 5 s); the node says once what it is waiting for, and once when it is back.
OpenCV's own log is set to errors only: its V4L2 backend prints three warnings per failed open, which the
node's single message replaces.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Iterator, Optional

import cv2
import numpy as np
import rospy
from sensor_msgs.msg import CameraInfo, Image

from lane_following.capture import (CameraConfig, CaptureError, ControlReporter, DeviceCapture, Reopener,
                                    camera_matrix, open_frames)
from lane_following.cfg import CameraConfig as CameraCfgType
from lane_following.ros.common import ReconfigureBridge, freeze_gc, image_msg, safe_timer

_REOPEN_FIELDS = ("source", "loop", "device_width", "device_height")


class CameraNode:
    def __init__(self) -> None:
        self.pub_image = rospy.Publisher("image_raw", Image, queue_size=1)
        self.pub_info = rospy.Publisher("camera_info", CameraInfo, queue_size=1)
        self.config: Optional[CameraConfig] = None
        self._frames: Optional[Iterator[np.ndarray]] = None
        self._ended = False
        self._timer: Any = None
        self._lock = threading.Lock()
        self._reopen = Reopener()
        self._controls = ControlReporter()
        self._said_not_device = False
        self.bridge = ReconfigureBridge(CameraCfgType, [CameraConfig], self._on_config)

    def _on_config(self, configs: Any, level: int) -> None:
        (new,) = configs
        with self._lock:
            old = self.config
            self.config = new
            if old is None or any(getattr(old, f) != getattr(new, f) for f in _REOPEN_FIELDS):
                self._close()
                self._ended = False
                self._reopen = Reopener()  # a new source: try it now, and say again what is awaited
            elif isinstance(self._frames, DeviceCapture) and new.controls_changed(old):
                self._report_controls(self._frames.set_controls(new), new)
            if old is None or old.rate_hz != new.rate_hz:
                if self._timer is not None:
                    self._timer.shutdown()
                self._timer = safe_timer(1.0 / new.rate_hz, self._tick, self._on_error)

    def _close(self) -> None:
        if isinstance(self._frames, DeviceCapture):
            self._frames.close()
        self._frames = None

    def _on_error(self, exc: BaseException) -> None:
        self._close()  # reopen on a later tick

    def _report_controls(self, results: Any, config: CameraConfig) -> None:
        for r in self._controls.new(results):
            rospy.logwarn("camera: %s" % r.message(config.source))

    def _lost(self, config: CameraConfig, exc: Exception) -> None:
        self._close()
        text = self._reopen.failed(time.monotonic(), config.source, str(exc))
        if text is not None:
            rospy.logwarn("camera: %s" % text)

    def _tick(self, event: Any) -> None:
        with self._lock:
            config = self.config
            if config is None or self._ended:
                return
            if self._frames is None:
                if not self._reopen.due(time.monotonic()):
                    return
                try:
                    self._frames = open_frames(config)
                except CaptureError as exc:
                    self._lost(config, exc)
                    return
                if isinstance(self._frames, DeviceCapture):
                    self._report_controls(self._frames.control_results, config)
                elif config.requested_controls and not self._said_not_device:
                    self._said_not_device = True
                    rospy.logwarn("camera: %s is not a device: the controls %s do not apply to it"
                                  % (config.source, ", ".join(config.requested_controls)))
            try:
                frame = next(self._frames)
            except StopIteration:
                rospy.loginfo("camera: end of %s", config.source)
                self._ended = True
                return
            except (CaptureError, ValueError) as exc:
                self._lost(config, exc)
                return
            text = self._reopen.opened(time.monotonic(), config.source)
            if text is not None:
                rospy.loginfo("camera: %s" % text)
        stamp = rospy.Time.now()  # capture time: the frame was just read
        msg = image_msg(frame, "bgr8")
        msg.header.stamp = stamp
        msg.header.frame_id = config.frame_id
        self.pub_image.publish(msg)
        self.pub_info.publish(self._camera_info(msg, config))

    @staticmethod
    def _camera_info(img: Image, config: CameraConfig) -> CameraInfo:
        info = CameraInfo()
        info.header = img.header
        info.width, info.height = img.width, img.height
        k = camera_matrix(img.width, img.height, config.focal_px)
        info.K = k.flatten().tolist()
        info.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.P = np.hstack([k, np.zeros((3, 1))]).flatten().tolist()
        info.distortion_model = "plumb_bob"
        info.D = [0.0] * 5
        return info


def main() -> None:
    # The node reports open/read failures itself, once per outage; OpenCV's V4L2 backend would add three
    # warnings per failed open. Errors still get through.
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    rospy.init_node("camera")
    CameraNode()
    freeze_gc()
    rospy.spin()
