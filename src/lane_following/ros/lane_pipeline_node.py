"""Node ``lane_pipeline``: the preprocessor and the lane detector in one process (``fused:=true``).

The same two components as the ``preprocessor`` and ``lane_detector`` nodes (paper sections V and VI),
joined the way a nodelet manager joins C++ nodes: each camera frame is preprocessed in the image callback
and the mask goes straight to the detector, with no ``lane/preprocessed`` message in between. That saves
the publish of the 640x264 mask, its receive in a second process and that process's per-message
overhead (README, "the low-resource budget"), and a hop of latency. Everything else is unchanged:

* launched under the detector's name (``lane_detector``): its parameters, cfg server and topics are the
  ``lane_detector`` node's;
* the preprocessor's cfg server and parameters stay at ``preprocessor`` in the node's namespace
  (``/preprocessor`` by default), so presets, ``dynparam`` and rqt_reconfigure work as with two nodes;
* ``lane/preprocessed``, ``lane/roi_gray`` and ``lane/preprocessed/debug`` are still published, but only
  while something subscribes them (a viewer, a recorder).

Subscribes ``image_raw`` (and what the lane_detector node subscribes except its input topic); publishes
what both nodes publish, and ``~cpu_stages`` (std_msgs/String, JSON, every ``STAGES_PERIOD`` s while
subscribed): the CPU time its image thread spent in each component, cumulative since start (``t``: the
``time.monotonic`` of the message, ``preprocess_s``: from the image callback's start to the mask,
``detect_s``: the detector and its publishing, ``frames``), so that a benchmark can split the one process's
CPU between the two components (what remains of the process's CPU is rospy: the receive of the camera frame,
the other threads; an asynchronous detector's inference runs in its worker thread and is not in ``detect_s``).
``lane_following.launch fused:=true`` starts it instead of the two nodes.
"""
from __future__ import annotations

import json
import time
from typing import Any, Optional

import rospy
from std_msgs.msg import String

from lane_following.ros.common import freeze_gc, has_subscribers, keep_large_allocations_on_the_heap, set_cv_threads
from lane_following.ros.lane_detector_node import CV_THREADS, LaneDetectorNode
from lane_following.ros.preprocessor_node import PreprocessorNode

PREPROCESSOR_NAMESPACE = "preprocessor"  # relative: resolved in this node's namespace, as the two-node launch
STAGES_PERIOD = 0.5  # s, between two ~cpu_stages messages


class LanePipelineNode:
    def __init__(self) -> None:
        self.detector = LaneDetectorNode(subscribe=False)
        self._gray_input = self.detector.input == "gray"
        self.preprocessor = PreprocessorNode(sink=self._on_frame, want="gray" if self._gray_input else "mask",
                                             namespace=rospy.resolve_name(PREPROCESSOR_NAMESPACE))

        self.pub_stages = rospy.Publisher("~cpu_stages", String, queue_size=2)
        self._stage_s = [0.0, 0.0]  # preprocess, detect: CPU s of the image thread
        self._frames = 0
        self._stages_at = 0.0

    def _on_frame(self, header: Any, mask: Optional[Any], gray: Optional[Any]) -> None:
        t_pre = time.thread_time()
        frame = gray if self._gray_input else mask
        if frame is not None:
            self.detector.on_frame(header, frame)
        t_det = time.thread_time()
        started = self.preprocessor.callback_cpu_start
        if started is not None:
            self._stage_s[0] += t_pre - started
        self._stage_s[1] += t_det - t_pre
        self._frames += 1
        now = time.monotonic()
        if now - self._stages_at >= STAGES_PERIOD and has_subscribers(self.pub_stages):
            self._stages_at = now
            self.pub_stages.publish(String(data=json.dumps(
                {"t": now, "preprocess_s": self._stage_s[0], "detect_s": self._stage_s[1], "frames": self._frames})))


def main() -> None:
    keep_large_allocations_on_the_heap()  # before anything allocates: see its docstring (rospy's recv)
    rospy.init_node("lane_pipeline")
    set_cv_threads(CV_THREADS)  # the preprocessor's OPENCV_THREADS is 1 as well
    LanePipelineNode()
    freeze_gc()
    rospy.spin()
