"""Node ``camera``: a V4L2 device, video file, image folder or bag -> ``image_raw``.

This is how a real vehicle's camera and recorded footage enter the pipeline.

Publishes:
    image_raw (sensor_msgs/Image, bgr8): header.stamp = capture time, frame_id from the config.
    camera_info (sensor_msgs/CameraInfo): pinhole K from ``focal_px``, principal point at the centre.

Parameters (cfg/Camera.cfg, dynamic_reconfigure): source, loop, rate_hz, frame_id, focal_px,
    device_width, device_height.  Changing ``source``, ``loop`` or the device size reopens the source.
"""
from __future__ import annotations

import threading
from typing import Any, Iterator, Optional

import numpy as np
import rospy
from sensor_msgs.msg import CameraInfo, Image

from lane_following.capture import CameraConfig, CaptureError, camera_matrix, open_frames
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
        self.bridge = ReconfigureBridge(CameraCfgType, [CameraConfig], self._on_config)

    def _on_config(self, configs: Any, level: int) -> None:
        (new,) = configs
        with self._lock:
            old = self.config
            self.config = new
            if old is None or any(getattr(old, f) != getattr(new, f) for f in _REOPEN_FIELDS):
                self._frames, self._ended = None, False
            if old is None or old.rate_hz != new.rate_hz:
                if self._timer is not None:
                    self._timer.shutdown()
                self._timer = safe_timer(1.0 / new.rate_hz, self._tick, self._on_error)

    def _on_error(self, exc: BaseException) -> None:
        self._frames = None  # reopen on the next tick

    def _tick(self, event: Any) -> None:
        with self._lock:
            config = self.config
            if config is None or self._ended:
                return
            if self._frames is None:
                try:
                    self._frames = open_frames(config)
                except CaptureError as exc:
                    rospy.logerr_throttle(5.0, "camera: %s" % exc)
                    return
            try:
                frame = next(self._frames)
            except StopIteration:
                rospy.loginfo("camera: end of %s", config.source)
                self._ended = True
                return
            except (CaptureError, ValueError) as exc:
                rospy.logerr_throttle(5.0, "camera: %s" % exc)
                self._frames = None
                return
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
    rospy.init_node("camera")
    CameraNode()
    freeze_gc()
    rospy.spin()
