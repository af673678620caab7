"""Node ``lane_detector`` (paper section VI): one detector from the registry, chosen by ``~algorithm``.

Subscribes:
    lane/preprocessed (sensor_msgs/Image, mono8): for detectors with INPUT == "preprocessed"
        (largest_contour, lsrl, kmeans, dbscan).
    lane/roi_gray (sensor_msgs/Image, mono8): for detectors with INPUT == "gray" (deeplsd), which must see
        texture: the preprocessor's ROI in grayscale, same pixel frame as lane/preprocessed.
Publishes:
    lane/center (lane_following/LaneCenter): header copied from the frame.
    lane/debug (sensor_msgs/Image, bgr8): lines, clusters, fits and target; only while subscribed.
Parameters:
    ~algorithm (str): largest_contour | lsrl | kmeans | dbscan | deeplsd (fixed at start).
    the algorithm's own cfg (cfg/<Algorithm>.cfg) through dynamic_reconfigure on this node.

Synchronous detectors run in the subscriber callback (queue_size=1: always the newest frame, never a
re-processed old one).  Asynchronous detectors (class attribute ASYNC, e.g. deeplsd at ~0.1 s a frame)
run in one worker thread on the newest frame only, while a timer publishes the latest result at the
config's ``publish_rate_hz`` with its age, marked stale once older than ``stale_s`` so the controller
stops (paper section VI-5: the DBW heartbeat must not wait for the network).
"""
from __future__ import annotations

import importlib
import threading
from typing import Any, Optional, Tuple

import rospy
from sensor_msgs.msg import Image

from lane_following.detectors import ALGORITHMS, LaneEstimate, detector_class
from lane_following.imgmsg import ImageFormatError, image_to_mono8
from lane_following.msg import LaneCenter
from lane_following.ros.common import ReconfigureBridge, freeze_gc, has_subscribers, image_msg, safe_timer, stamp_to_sec
from lane_following.ros.lane_msgs import estimate_to_msg


class LaneDetectorNode:
    def __init__(self) -> None:
        self.algorithm = str(rospy.get_param("~algorithm", "dbscan"))
        if self.algorithm not in ALGORITHMS:
            raise SystemExit("lane_detector: unknown ~algorithm %r; known: %s"
                             % (self.algorithm, ", ".join(ALGORITHMS)))
        cls = detector_class(self.algorithm)  # imports this algorithm only (no torch for the classical ones)
        self.detector = cls()
        self.is_async = bool(getattr(cls, "ASYNC", False))
        self.pub = rospy.Publisher("lane/center", LaneCenter, queue_size=1)
        self.pub_debug = rospy.Publisher("lane/debug", Image, queue_size=1)
        self.dropped = 0
        self._lock = threading.Lock()
        self._newest: Optional[Tuple[Any, Any]] = None  # (header, gray) waiting for the async worker
        self._latest: Optional[Tuple[Any, LaneEstimate]] = None  # (header, estimate) of the async worker
        self._wake = threading.Event()
        cfg_module = importlib.import_module("lane_following.cfg.%sConfig" % cls.Config.CFG)
        self.bridge = ReconfigureBridge(cfg_module, [cls.Config], self._on_config, node_params=("algorithm",))
        topic = "lane/preprocessed" if cls.INPUT == "preprocessed" else "lane/roi_gray"
        if hasattr(self.detector, "warmup"):
            self.detector.warmup()  # load the model and run it once before the first real frame
        if self.is_async:
            self._worker = threading.Thread(target=self._work, name="detector_worker", daemon=True)
            self._worker.start()
            rate = float(getattr(self.detector.config, "publish_rate_hz", 30.0))
            self._timer = safe_timer(1.0 / rate, self._publish_latest, lambda exc: None)
        self.sub = rospy.Subscriber(topic, Image, self._on_image, queue_size=1, buff_size=2 ** 24)
        rospy.loginfo("lane_detector: %s on %s%s", self.algorithm, topic, " (asynchronous)" if self.is_async else "")

    def _on_config(self, configs: Any, level: int) -> None:
        (config,) = configs
        with self._lock:
            # A ValueError (e.g. a weights file that does not load) makes the bridge keep the old values.
            self.detector.configure(config)

    def _on_image(self, msg: Image) -> None:
        try:
            gray = image_to_mono8(msg)
        except ImageFormatError as exc:
            self.dropped += 1
            rospy.logwarn_throttle(2.0, "lane_detector: dropped frame (%d so far): %s" % (self.dropped, exc))
            return
        if self.is_async:
            with self._lock:
                self._newest = (msg.header, gray)  # older waiting frames are simply replaced
            self._wake.set()
            return
        self._run(msg.header, gray)

    def _run(self, header: Any, gray: Any) -> Optional[LaneEstimate]:
        want_debug = has_subscribers(self.pub_debug)
        try:
            with self._lock:
                out = self.detector.detect(gray, debug=want_debug)
        except ValueError as exc:
            self.dropped += 1
            rospy.logwarn_throttle(2.0, "lane_detector: frame rejected: %s" % exc)
            return None
        if not self.is_async:
            age = max(0.0, rospy.get_time() - stamp_to_sec(header.stamp))
            self.pub.publish(estimate_to_msg(out.estimate, header, self.algorithm, age))
        if out.debug is not None:
            self.pub_debug.publish(image_msg(out.debug, "bgr8", header))
        return out.estimate

    # -- asynchronous detectors ------------------------------------------------------------------
    def _work(self) -> None:
        while not rospy.is_shutdown():
            if not self._wake.wait(timeout=0.5):
                continue
            self._wake.clear()
            with self._lock:
                job, self._newest = self._newest, None
            if job is None:
                continue
            try:
                est = self._run(job[0], job[1])
            except Exception as exc:  # noqa: BLE001 - the worker must survive any one frame
                rospy.logerr_throttle(2.0, "lane_detector: worker error: %s" % exc)
                continue
            if est is not None:
                with self._lock:
                    self._latest = (job[0], est)

    def _publish_latest(self, event: Any) -> None:
        with self._lock:
            latest = self._latest
            stale_s = float(getattr(self.detector.config, "stale_s", 0.5))
        if latest is None:
            return
        header, est = latest
        age = max(0.0, rospy.get_time() - stamp_to_sec(header.stamp))
        self.pub.publish(estimate_to_msg(est, header, self.algorithm, age, stale=age > stale_s))


def main() -> None:
    rospy.init_node("lane_detector")
    LaneDetectorNode()
    freeze_gc()
    rospy.spin()
