"""Node ``frame_recorder``: writes what the pipeline produced to a folder, then ends the launch.

Used by the quick-start demo: records ``lane/preprocessed`` frames as PNG (and, when present,
``lane/center`` estimates) and writes ``summary.json`` once no frame came for ``~idle_timeout``
seconds after the first one (the recorded source ended) or ``~max_frames`` were written.  Launch it
with ``required="true"`` so roslaunch exits with it.

Subscribes:
    lane/preprocessed (sensor_msgs/Image)
    lane/center (lane_following/LaneCenter)
Parameters:
    ~out_dir (str), ~max_frames (int, 0 = unlimited), ~idle_timeout (s), ~start_timeout (s)
"""
from __future__ import annotations

import json
import os
import time
from typing import Any, Dict, List

import rospy
from sensor_msgs.msg import Image

from lane_following.imgmsg import ImageFormatError, image_to_mono8
from lane_following.msg import LaneCenter
from lane_following.ros.common import freeze_gc, stamp_to_sec


class FrameRecorderNode:
    def __init__(self) -> None:
        import cv2

        self._cv2 = cv2
        self.out_dir = os.path.abspath(rospy.get_param("~out_dir", "out/demo"))
        self.max_frames = int(rospy.get_param("~max_frames", 0))
        self.idle_timeout = float(rospy.get_param("~idle_timeout", 3.0))
        self.start_timeout = float(rospy.get_param("~start_timeout", 60.0))
        os.makedirs(self.out_dir, exist_ok=True)
        self.frames: List[Dict[str, Any]] = []
        self.centers: List[Dict[str, Any]] = []
        self.bad = 0
        self.t_start = time.monotonic()
        self.t_last: Any = None
        rospy.Subscriber("lane/preprocessed", Image, self._on_image, queue_size=30, buff_size=2 ** 24)
        rospy.Subscriber("lane/center", LaneCenter, self._on_center, queue_size=30)

    def _on_image(self, msg: Image) -> None:
        try:
            mask = image_to_mono8(msg)
        except ImageFormatError as exc:
            self.bad += 1
            rospy.logwarn_throttle(2.0, "frame_recorder: bad image: %s" % exc)
            return
        i = len(self.frames)
        name = "preprocessed_%04d.png" % i
        self._cv2.imwrite(os.path.join(self.out_dir, name), mask)
        self.frames.append({"file": name, "stamp": stamp_to_sec(msg.header.stamp), "width": msg.width,
                            "height": msg.height, "white_frac": float((mask > 0).mean())})
        self.t_last = time.monotonic()

    def _on_center(self, msg: LaneCenter) -> None:
        self.centers.append({"stamp": stamp_to_sec(msg.header.stamp), "status": int(msg.status),
                             "cx": float(msg.cx), "cy": float(msg.cy), "offset": float(msg.offset),
                             "algorithm": msg.algorithm, "ms": float(msg.processing_ms)})
        self.t_last = time.monotonic()

    def done(self) -> bool:
        now = time.monotonic()
        if self.max_frames and len(self.frames) >= self.max_frames:
            return True
        if self.t_last is None:
            return now - self.t_start > self.start_timeout
        return now - self.t_last > self.idle_timeout

    def write_summary(self) -> str:
        stamps = [f["stamp"] for f in self.frames]
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 2 and stamps[-1] > stamps[0] else 0.0
        summary = {"out_dir": self.out_dir, "frames": len(self.frames), "bad_messages": self.bad,
                   "frame_rate_hz": rate, "lane_centers": len(self.centers),
                   "frame_list": self.frames, "centers": self.centers}
        path = os.path.join(self.out_dir, "summary.json")
        with open(path, "w") as fh:
            json.dump(summary, fh, indent=1)
        return path


def main() -> None:
    rospy.init_node("frame_recorder")
    node = FrameRecorderNode()
    freeze_gc()
    rate = rospy.Rate(10)
    while not rospy.is_shutdown() and not node.done():
        rate.sleep()
    path = node.write_summary()
    rospy.loginfo("frame_recorder: %d frames -> %s", len(node.frames), path)
    if not node.frames:
        raise SystemExit("frame_recorder: no frames arrived")
