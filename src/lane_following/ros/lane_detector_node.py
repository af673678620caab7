"""Node ``lane_detector`` (paper section VI): one detector from the registry, chosen by ``~algorithm``.

Subscribes:
    lane/preprocessed (sensor_msgs/Image, mono8): for detectors with INPUT == "preprocessed"
        (largest_contour, lsrl, kmeans, dbscan, birdseye_track).
    lane/roi_gray (sensor_msgs/Image, mono8): for detectors with INPUT == "gray" (deeplsd), which must see
        texture: the preprocessor's ROI in grayscale, same pixel frame as lane/preprocessed.
    camera_info (sensor_msgs/CameraInfo): the intrinsics of the lane model's camera geometry (with
        ``~lane_model/use_camera_info``; until one arrives, or without it, the cfg's values).
    odom (nav_msgs/Odometry): speed and yaw rate that move the lane tracker between frames.
    vehicle/ulc_cmd (UlcCmd), cmd_vel (geometry_msgs/Twist): the commanded speed (and Twist yaw rate), which
        move the tracker instead while no odom has arrived for ODOM_TIMEOUT s (a car without odometry still
        decays the confidence and declares the lane lost by distance).
        These three only while ``~lane_model/tracker`` is on (nothing else uses the motion).
Publishes:
    lane/center (lane_following/LaneCenter): header copied from the frame; with ``~lane_model/tracker`` the
        tracker's view (HELD at the tracked centre with decaying confidence while blind, NO_LINES once lost).
    lane/model (lane_following/LaneModel): the metric lane estimate, same header, for every lane/center
        while subscribed (without a subscriber and without the tracker the model's fit is skipped: the
        paper's steering law does not use it, and the vehicle_controller subscribes only for a law that does).
    lane/debug (sensor_msgs/Image, bgr8): lines, clusters, fits and target; only while subscribed.
Parameters:
    ~algorithm (str): largest_contour | lsrl | kmeans | dbscan | deeplsd | birdseye_track (fixed at start).
    the algorithm's own cfg (cfg/<Algorithm>.cfg) through dynamic_reconfigure on this node.
    ~lane_model/...: cfg/LaneModel.cfg (camera geometry, lane model, tracker) through dynamic_reconfigure
        on ``/lane_detector/lane_model``; a metric detector (birdseye_track: ``set_camera``) is given the
        same camera geometry whenever it changes (cfg, robot file or camera_info).

Synchronous detectors run in the subscriber callback (queue_size=1: always the newest frame, never a
re-processed old one).  Asynchronous detectors (class attribute ASYNC, e.g. deeplsd at ~0.1 s a frame)
run in one worker thread on the newest frame only, while a timer publishes the latest result at the
config's ``publish_rate_hz`` with its age, marked stale once older than ``stale_s`` so the controller
stops (paper section VI-5: the DBW heartbeat must not wait for the network).  The config's
``inference_rate_hz`` (0 = none) caps how many inferences the worker starts a second, on wall time (the
original REU node: 5 Hz inference, 60 Hz re-publishing); the frame is taken when the cap allows, so it is
still the newest, and the callbacks never wait for the worker.
"""
from __future__ import annotations

import importlib
import threading
import time
from typing import Any, Optional, Tuple

import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image

from lane_following.cfg import LaneModelConfig as LaneModelCfgType
from lane_following.detectors import ALGORITHMS, LaneEstimate, detector_class
from lane_following.geometry import CameraGeometry, CameraGeometryConfig, GeometryError, roi_origin
from lane_following.imgmsg import ImageFormatError, image_to_mono8
from lane_following.lane_model import LaneModel, LaneModelConfig, LaneModelEstimator
from lane_following.msg import LaneCenter
from lane_following.msg import LaneModel as LaneModelMsg
from lane_following.msg import UlcCmd
from lane_following.ratelimit import RateLimiter
from lane_following.ros.common import (
    ReconfigureBridge,
    freeze_gc,
    has_subscribers,
    heartbeat_timer,
    image_msg,
    keep_large_allocations_on_the_heap,
    set_cv_threads,
    stamp_to_sec,
)
from lane_following.ros.lane_msgs import estimate_to_msg, model_to_msg

ODOM_TIMEOUT = 0.5  # s: without odom for this long the tracker moves by the commanded speed

MAX_CAP_WAIT_S = 0.1  # s: the async worker re-checks the inference_rate_hz cap at least this often while it waits

CV_THREADS = 1  # Hough, contours and dilation on the 640x264 mask: under 1 ms on one core; see set_cv_threads


class LaneDetectorNode:
    """The lane detector's ROS side; on its own node (``main``) or inside the ``lane_pipeline`` node.

    Args:
        subscribe: True (its own node): frames come from ``lane/preprocessed`` (or ``lane/roi_gray``).
            False (the fused ``lane_pipeline`` node): the caller hands each frame to :meth:`on_frame`.
    """

    def __init__(self, subscribe: bool = True) -> None:
        self.algorithm = str(rospy.get_param("~algorithm", "dbscan"))
        if self.algorithm not in ALGORITHMS:
            raise SystemExit("lane_detector: unknown ~algorithm %r; known: %s"
                             % (self.algorithm, ", ".join(ALGORITHMS)))
        cls = detector_class(self.algorithm)  # imports this algorithm only (no torch for the classical ones)
        self.detector = cls()
        self.is_async = bool(getattr(cls, "ASYNC", False))
        self.pub = rospy.Publisher("lane/center", LaneCenter, queue_size=1)
        self.pub_model = rospy.Publisher("lane/model", LaneModelMsg, queue_size=1)
        self.lane_model = LaneModelEstimator()
        self._geo_cfg = CameraGeometryConfig()
        self._robot_values: Optional[dict] = None
        self._camera_info: Optional[Tuple[Any, int, int]] = None  # (K, width, height)
        self.geometry = self._geo_cfg.geometry()
        self._sync_camera()
        self._odo = [0.0, 0.0, None]  # distance (m) and yaw (rad) integrated from odom, last odom stamp (s)
        self._odo_at_frame: Optional[Tuple[float, float]] = None
        self._odom_heard: Optional[float] = None  # receive time (s) of the last odom
        self._command = (0.0, 0.0)  # commanded speed (m/s) and yaw rate (rad/s)
        self._frame_stamp: Optional[float] = None
        self.pub_debug = rospy.Publisher("lane/debug", Image, queue_size=1)
        self.dropped = 0
        self._lock = threading.Lock()
        self._newest: Optional[Tuple[Any, Any]] = None  # (header, gray) waiting for the async worker
        self._latest: Optional[Tuple[Any, LaneEstimate, Optional[LaneModel]]] = None  # (header, est, model)
        self._wake = threading.Event()
        self._inference_cap = RateLimiter()  # the async worker's inference_rate_hz (worker thread only)
        self._motion_subs: Tuple[Any, ...] = ()  # odom, ulc_cmd, cmd_vel: only while the tracker is on
        cfg_module = importlib.import_module("lane_following.cfg.%sConfig" % cls.Config.CFG)
        self.bridge = ReconfigureBridge(cfg_module, [cls.Config], self._on_config,
                                        node_params=("algorithm", "lane_model"))
        self.lane_model_bridge = ReconfigureBridge(LaneModelCfgType, [CameraGeometryConfig, LaneModelConfig],
                                                   self._on_lane_model_config, namespace="lane_model")
        rospy.Subscriber("camera_info", CameraInfo, self._on_camera_info, queue_size=1)
        self.input = cls.INPUT
        topic = "lane/preprocessed" if cls.INPUT == "preprocessed" else "lane/roi_gray"
        if hasattr(self.detector, "warmup"):
            self.detector.warmup()  # load the model and run it once before the first real frame
        if self.is_async:
            self._worker = threading.Thread(target=self._work, name="detector_worker", daemon=True)
            self._worker.start()
            rate = float(getattr(self.detector.config, "publish_rate_hz", 30.0))
            self._timer = heartbeat_timer(1.0 / rate, self._publish_latest, lambda exc: None)
        self.sub = None
        if subscribe:
            self.sub = rospy.Subscriber(topic, Image, self._on_image, queue_size=1, buff_size=2 ** 24)
        rospy.loginfo("lane_detector: %s on %s%s", self.algorithm, topic if subscribe else "frames in this process",
                      " (asynchronous)" if self.is_async else "")

    def _on_config(self, configs: Any, level: int) -> None:
        (config,) = configs
        with self._lock:
            # A ValueError (e.g. a weights file that does not load) makes the bridge keep the old values.
            self.detector.configure(config)

    def _on_lane_model_config(self, configs: Any, level: int) -> None:
        geo_cfg, lm_cfg = configs
        robot = geo_cfg.robot_file_values()  # a GeometryError (ValueError) keeps the previous values
        if geo_cfg.robot_file and robot is None:
            rospy.logwarn("lane_detector: robot_file %s does not exist; using the cfg's camera geometry",
                          geo_cfg.robot_file)
        with self._lock:
            self._geo_cfg, self._robot_values = geo_cfg, robot
            self.geometry = self._make_geometry()
            self._sync_camera()
            self.lane_model.configure(lm_cfg)
            self._subscribe_motion(lm_cfg.tracker)

    def _subscribe_motion(self, want: bool) -> None:
        """The vehicle's motion (odom, else the commanded speed) moves the tracker only: subscribed while it is
        on. Without it they cost a message each (UlcCmd comes with every 50-100 Hz controller command)."""
        if want and not self._motion_subs:
            self._motion_subs = (rospy.Subscriber("odom", Odometry, self._on_odom, queue_size=10),
                                 rospy.Subscriber("vehicle/ulc_cmd", UlcCmd, self._on_ulc_cmd, queue_size=1),
                                 rospy.Subscriber("cmd_vel", Twist, self._on_cmd_vel, queue_size=1))
        elif not want and self._motion_subs:
            for sub in self._motion_subs:
                sub.unregister()
            self._motion_subs = ()
            self._odo = [0.0, 0.0, None]
            self._odom_heard = None
            self._command = (0.0, 0.0)

    def _sync_camera(self) -> None:
        """The lane model's camera for a detector that works on the ground (call with the lock held, or
        before the subscribers exist); the detector recomputes its maps only when it changed."""
        if hasattr(self.detector, "set_camera"):
            self.detector.set_camera(self.geometry)

    def _make_geometry(self) -> CameraGeometry:
        geometry = self._geo_cfg.geometry(self._robot_values)
        if self._geo_cfg.use_camera_info and self._camera_info is not None:
            geometry = geometry.with_camera_info(*self._camera_info)
        return geometry

    def _on_camera_info(self, msg: CameraInfo) -> None:
        info = (tuple(msg.K), int(msg.width), int(msg.height))
        if info == self._camera_info:
            return
        with self._lock:
            old = self._camera_info
            self._camera_info = info
            try:
                self.geometry = self._make_geometry()
                self._sync_camera()
            except (GeometryError, ValueError) as exc:
                self._camera_info = old
                rospy.logwarn_throttle(10.0, "lane_detector: camera_info ignored: %s" % exc)
                return
        if old is None:
            rospy.loginfo("lane_detector: lane model intrinsics from camera_info (%dx%d, fx %.1f px)",
                          info[1], info[2], info[0][0])

    def _on_odom(self, msg: Odometry) -> None:
        t = stamp_to_sec(msg.header.stamp)
        with self._lock:
            last = self._odo[2]
            if last is not None and 0.0 < t - last < 1.0:
                dt = t - last
                self._odo[0] += abs(float(msg.twist.twist.linear.x)) * dt
                self._odo[1] += float(msg.twist.twist.angular.z) * dt
            self._odo[2] = t
            self._odom_heard = rospy.get_time()

    def _on_ulc_cmd(self, msg: Any) -> None:
        self._command = (max(0.0, float(msg.linear_velocity)), 0.0)

    def _on_cmd_vel(self, msg: Twist) -> None:
        self._command = (max(0.0, float(msg.linear.x)), float(msg.angular.z))

    def _motion(self, stamp: float) -> Tuple[float, float]:
        """The vehicle's travelled distance and yaw change since the previous frame (call with the lock held,
        once per frame): odometry where it is heard, else the commanded motion."""
        dt = 0.0 if self._frame_stamp is None else min(max(stamp - self._frame_stamp, 0.0), 1.0)
        self._frame_stamp = stamp
        if self._odom_heard is None or rospy.get_time() - self._odom_heard > ODOM_TIMEOUT:
            # No odometry: the commanded motion (the "commanded, or from odometry when present").
            self._odo[0] += self._command[0] * dt
            self._odo[1] += self._command[1] * dt
        now = (self._odo[0], self._odo[1])
        ds, dyaw = (0.0, 0.0) if self._odo_at_frame is None else (now[0] - self._odo_at_frame[0],
                                                                   now[1] - self._odo_at_frame[1])
        self._odo_at_frame = now
        return ds, dyaw

    def _lane_model(self, est: LaneEstimate, motion: Tuple[float, float],
                    want_model: bool = True) -> Tuple[Optional[LaneModel], LaneEstimate]:
        """The frame's lane model and the estimate to publish (call with the lock held); ``motion`` is
        :meth:`_motion`'s as left by ``LaneModelEstimator.prepare`` ((0, 0) with the tracker).

        Without the tracker the estimate passes unchanged, so while ``want_model`` is false (nobody
        subscribes lane/model: the paper's steering law) the model's fit (about 1 ms a frame) is skipped
        and the model is None.
        """
        if not want_model and not self.lane_model.config.tracker:
            return None, est
        origin = roi_origin((self.geometry.width, self.geometry.height), (est.width, est.height))
        return self.lane_model.process(est, self.geometry, origin, motion[0], motion[1])


    def _on_image(self, msg: Image) -> None:
        try:
            # A read-only view on the message's bytes: detectors never modify their input (contract test).
            gray = image_to_mono8(msg, copy=False)
        except ImageFormatError as exc:
            self.dropped += 1
            rospy.logwarn_throttle(2.0, "lane_detector: dropped frame (%d so far): %s" % (self.dropped, exc))
            return
        self.on_frame(msg.header, gray)

    def on_frame(self, header: Any, gray: Any) -> None:
        """One ``(h, w) uint8`` frame (the detector's ``INPUT``) with its header: detected now, or handed to
        the asynchronous worker (which takes only the newest)."""
        if self.is_async:
            with self._lock:
                self._newest = (header, gray)  # older waiting frames are simply replaced
            self._wake.set()
            return
        self._run(header, gray)

    def _run(self, header: Any, gray: Any) -> Optional[Tuple[LaneEstimate, Optional[LaneModel]]]:
        want_debug = has_subscribers(self.pub_debug)
        want_model = has_subscribers(self.pub_model)
        try:
            with self._lock:
                # The motion bookkeeping runs for every frame, the lane model only where it is used.
                motion = self.lane_model.prepare(self.detector, *self._motion(stamp_to_sec(header.stamp)))
                out = self.detector.detect(gray, debug=want_debug)
                model, est = self._lane_model(out.estimate, motion, want_model)
        except ValueError as exc:
            self.dropped += 1
            rospy.logwarn_throttle(2.0, "lane_detector: frame rejected: %s" % exc)
            return None
        if not self.is_async:
            age = max(0.0, rospy.get_time() - stamp_to_sec(header.stamp))
            # The model first: the controller pairs each lane/center with the lane/model of its stamp.
            if model is not None:
                self.pub_model.publish(model_to_msg(model, header, self.algorithm))
            self.pub.publish(estimate_to_msg(est, header, self.algorithm, age))
        if out.debug is not None:
            self.pub_debug.publish(image_msg(out.debug, "bgr8", header))
        return est, model

    # -- asynchronous detectors ------------------------------------------------------------------
    def _work(self) -> None:
        while not rospy.is_shutdown():
            if not self._wake.wait(timeout=0.5):
                continue
            with self._lock:
                rate = float(getattr(self.detector.config, "inference_rate_hz", 0.0))
            self._inference_cap.rate_hz = rate
            delay = self._inference_cap.wait_s(time.monotonic())
            if delay > 0.0:
                # Too soon after the last start: wait (short steps, so shutdown and a raised cap are seen) and
                # take whatever frame is newest then; the frame callback keeps replacing it meanwhile.
                time.sleep(min(delay, MAX_CAP_WAIT_S))
                continue
            self._wake.clear()
            with self._lock:
                job, self._newest = self._newest, None
            if job is None:
                continue
            self._inference_cap.start(time.monotonic())
            try:
                result = self._run(job[0], job[1])
            except Exception as exc:  # noqa: BLE001 - the worker must survive any one frame
                rospy.logerr_throttle(2.0, "lane_detector: worker error: %s" % exc)
                continue
            if result is not None:
                with self._lock:
                    self._latest = (job[0], result[0], result[1])

    def _publish_latest(self, event: Any) -> None:
        with self._lock:
            latest = self._latest
            stale_s = float(getattr(self.detector.config, "stale_s", 0.5))
        if latest is None:
            return
        header, est, model = latest
        age = max(0.0, rospy.get_time() - stamp_to_sec(header.stamp))
        if model is not None:
            self.pub_model.publish(model_to_msg(model, header, self.algorithm))
        self.pub.publish(estimate_to_msg(est, header, self.algorithm, age, stale=age > stale_s))


def main() -> None:
    keep_large_allocations_on_the_heap()  # before anything allocates: see its docstring (rospy's recv)
    rospy.init_node("lane_detector")
    set_cv_threads(CV_THREADS)
    LaneDetectorNode()
    freeze_gc()
    rospy.spin()
