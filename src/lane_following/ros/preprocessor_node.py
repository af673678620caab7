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

import time
from typing import Any, Callable, Optional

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


#: ``sink(header, mask, gray)``: the in-process consumer of each frame's output (see :class:`PreprocessorNode`).
Sink = Callable[[Any, Optional[Any], Optional[Any]], None]


class PreprocessorNode:
    """The preprocessor's ROS side; on its own node (``main``) or inside the ``lane_pipeline`` node.

    Args:
        sink: None (its own node): every frame's mask is published on ``lane/preprocessed``. Given (the
            fused ``lane_pipeline`` node), each frame's output goes to ``sink(header, mask, gray)`` in the
            image callback instead, and the topics are published only while something subscribes them:
            ``mask`` is the ``lane/preprocessed`` array (None when ``want`` is "gray" and nobody
            subscribes it), ``gray`` the ``lane/roi_gray`` array (only when ``want`` is "gray").
        want: "mask" or "gray": what the sink needs (the detector's ``INPUT``).
        namespace: where the cfg server and its parameters live ("" = this node's private namespace;
            the fused node uses "/preprocessor", so the tuning surface is the same as with the two nodes).
    """

    def __init__(self, sink: Optional[Sink] = None, want: str = "mask", namespace: str = "") -> None:
        if want not in ("mask", "gray"):
            raise ValueError("want must be mask or gray, got %r" % (want,))
        self.preprocessor: Any = None
        self._sink, self._want = sink, want
        self.pub = rospy.Publisher("lane/preprocessed", Image, queue_size=1)
        self.pub_debug = rospy.Publisher("lane/preprocessed/debug", Image, queue_size=1)
        self.pub_gray = rospy.Publisher("lane/roi_gray", Image, queue_size=1)
        self.bridge = ReconfigureBridge(PreprocessorCfgType, [PreprocessConfig], self._on_config, namespace=namespace)
        self.dropped = 0
        self.callback_cpu_start: Optional[float] = None
        self.sub = rospy.Subscriber("image_raw", Image, self._on_image, queue_size=1, buff_size=2 ** 24)

    def _on_config(self, configs: Any, level: int) -> None:
        (config,) = configs
        self.preprocessor = Preprocessor(config)  # a fresh instance rebuilds its cached matrices

    def _on_image(self, msg: Image) -> None:
        if self._sink is not None:
            self.callback_cpu_start = time.thread_time()  # the fused node's CPU split (lane_pipeline_node)
        preprocessor = self.preprocessor
        if preprocessor is None:
            return
        sink = self._sink
        want_gray = (sink is not None and self._want == "gray") or has_subscribers(self.pub_gray)
        want_mask = sink is None or self._want == "mask" or has_subscribers(self.pub)
        want_debug = preprocessor.config.debug_overlay and has_subscribers(self.pub_debug)
        mask = gray = debug = None
        try:
            frame = _to_bgr_or_mono(msg)
            if want_mask or want_debug:
                result = preprocessor.process(frame, debug=want_debug)
                mask, debug = result.image, result.debug
            if want_gray:
                gray = preprocessor.crop_gray(frame)
        except (ImageFormatError, ValueError) as exc:
            self.dropped += 1
            rospy.logwarn_throttle(2.0, "preprocessor: dropped frame (%d so far): %s" % (self.dropped, exc))
            return
        if mask is not None and (sink is None or has_subscribers(self.pub)):
            self.pub.publish(image_msg(mask, "mono8", msg.header))
        if gray is not None and has_subscribers(self.pub_gray):
            self.pub_gray.publish(image_msg(gray, "mono8", msg.header))
        if debug is not None:
            self.pub_debug.publish(image_msg(debug, "bgr8", msg.header))
        if sink is not None:
            sink(msg.header, mask if want_mask else None, gray)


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
