"""Node ``preprocessor`` (paper section V): raw camera frames -> white-line mask of the ROI.

Subscribes:
    image_raw (sensor_msgs/Image): bgr8, rgb8, mono8 (any encoding lane_following.imgmsg reads).
Publishes:
    lane/preprocessed (sensor_msgs/Image, mono8): header (stamp, frame_id) copied from the input.
    lane/preprocessed/debug (sensor_msgs/Image, bgr8): ROI and mask over the input; only while subscribed.
    lane/roi_gray (sensor_msgs/Image, mono8): the ROI in grayscale without blur/threshold, for detectors that
        must see texture (DeepLSD); only while subscribed.
Parameters (cfg/Preprocessor.cfg, dynamic_reconfigure; initial values: the cfg defaults, overridden by the
preset's ``preprocessor`` section that the launch file loads):
    crop_*_frac, blur_*, grayscale_enable, threshold_*, mask_*, warp_*, canny_*, debug_overlay.
    An out-of-range value or invalid combination is refused with its reason logged every time; the previous
    config stays (see lane_following.ros.common.ReconfigureBridge).
"""
from __future__ import annotations

from typing import Any

import cv2
import rospy
from sensor_msgs.msg import Image

from lane_following.cfg import PreprocessorConfig as PreprocessorCfgType
from lane_following.imgmsg import ImageFormatError, image_to_bgr, image_to_mono8
from lane_following.preprocess import OPENCV_THREADS, PreprocessConfig, Preprocessor
from lane_following.ros.common import (
    ReconfigureBridge,
    freeze_gc,
    has_subscribers,
    image_msg,
    keep_large_allocations_on_the_heap,
)


class PreprocessorNode:
    def __init__(self) -> None:
        self.preprocessor: Any = None
        self.pub = rospy.Publisher("lane/preprocessed", Image, queue_size=1)
        self.pub_debug = rospy.Publisher("lane/preprocessed/debug", Image, queue_size=1)
        self.pub_gray = rospy.Publisher("lane/roi_gray", Image, queue_size=1)
        self.bridge = ReconfigureBridge(PreprocessorCfgType, [PreprocessConfig], self._on_config)
        self.dropped = 0
        self.sub = rospy.Subscriber("image_raw", Image, self._on_image, queue_size=1, buff_size=2 ** 24)

    def _on_config(self, configs: Any, level: int) -> None:
        (config,) = configs
        self.preprocessor = Preprocessor(config)  # a fresh instance rebuilds its cached matrices

    def _on_image(self, msg: Image) -> None:
        preprocessor = self.preprocessor
        if preprocessor is None:
            return
        try:
            frame = _to_bgr_or_mono(msg)
            want_debug = preprocessor.config.debug_overlay and has_subscribers(self.pub_debug)
            result = preprocessor.process(frame, debug=want_debug)
        except (ImageFormatError, ValueError) as exc:
            self.dropped += 1
            rospy.logwarn_throttle(2.0, "preprocessor: dropped frame (%d so far): %s" % (self.dropped, exc))
            return
        self.pub.publish(image_msg(result.image, "mono8", msg.header))
        if has_subscribers(self.pub_gray):
            self.pub_gray.publish(image_msg(preprocessor.crop_gray(frame), "mono8", msg.header))
        if result.debug is not None:
            self.pub_debug.publish(image_msg(result.debug, "bgr8", msg.header))


def _to_bgr_or_mono(msg: Image) -> Any:
    """Mono encodings stay single-channel (no needless colour conversion); the rest become BGR.

    bgr8 and mono8 frames are read-only views on the message's bytes (no 0.9 MB copy a frame): the
    Preprocessor only reads its input, and its first step is a crop (a view) to the ROI.
    """
    if msg.encoding.lower() in ("mono8", "8uc1", "mono16", "16uc1"):
        return image_to_mono8(msg, copy=False)
    return image_to_bgr(msg, copy=False)


def main() -> None:
    keep_large_allocations_on_the_heap()  # before anything allocates: see its docstring (rospy's recv)
    rospy.init_node("preprocessor")
    cv2.setNumThreads(OPENCV_THREADS)
    PreprocessorNode()
    freeze_gc()
    rospy.spin()
