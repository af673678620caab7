"""Node ``simulator``: the Vehicle node for simulation (a stand-in for the Dataspeed DBW car).

Steps :class:`lane_following.sim.world.Simulator` in real time (``real_time_factor`` x; with
``/use_sim_time`` true it publishes ``/clock`` and runs as fast as ``real_time_factor`` allows).

Subscribes:
    vehicle/steering_cmd (SteeringCmd), vehicle/ulc_cmd (UlcCmd), vehicle/enable, vehicle/disable
    (std_msgs/Empty), cmd_vel (geometry_msgs/Twist, yaw-rate mode as Gazelle-Sim).
Publishes:
    image_raw (sensor_msgs/Image, bgr8) + camera_info at ``camera_rate``;
    vehicle/dbw_enabled (std_msgs/Bool, latched), vehicle/steering_report (SteeringReport),
    vehicle/ulc_report (UlcReport) at 50 Hz; vehicle/imu/data_raw (sensor_msgs/Imu) at ``imu_rate``;
    vehicle/gps/fix (sensor_msgs/NavSatFix) at ``gps_rate``; odom (nav_msgs/Odometry) + TF map -> base_link;
    sim/truth (lane_following/SimTruth) at 50 Hz: cross-track error, laps, departures.
Parameters (cfg/Simulator.cfg, dynamic_reconfigure): vehicle, DBW, sensor and scenario values.
    A change of any value but ``real_time_factor`` and the ``sync`` group restarts the scenario.
Synchronous mode (``sync_to_controller``, on /clock only): after each camera frame the simulated clock runs on
    for ``sync_latency`` and then stops until the controller answers that frame on ``sync_topic``
    (``std_msgs/Header`` with the frame's stamp, published by ``vehicle_controller`` after its commands), or
    ``sync_timeout`` s of wall time pass. The closed loop then sees the same pipeline latency however loaded the
    machine is; with no publisher on ``sync_topic`` (no controller yet) it does not wait.
"""
from __future__ import annotations

import collections
import math
import threading
import time
from typing import Any, Deque, Optional

import rospy
from geometry_msgs.msg import TransformStamped, Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix
from std_msgs.msg import Bool, Empty, Header

from lane_following.cfg import SimulatorConfig as SimulatorCfgType
from lane_following.msg import SimTruth, SteeringCmd, SteeringReport, UlcCmd, UlcReport
from lane_following.ros.common import ReconfigureBridge, freeze_gc, image_msg
from lane_following.sim.world import Simulator, SimulatorConfig, make_course

REPORT_RATE = 50.0  # Hz, as the real DBW's reports

NOT_RESTARTING = ("real_time_factor", "sync_to_controller", "sync_latency", "sync_timeout", "sync_topic")


def _yaw_quaternion(yaw: float) -> Any:
    from geometry_msgs.msg import Quaternion

    return Quaternion(0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


class SimulatorNode:
    def __init__(self) -> None:
        self._lock = threading.RLock()
        self.sim: Optional[Simulator] = None
        self.config: Optional[SimulatorConfig] = None
        self._course_key: Any = None
        self._course: Any = None
        self.use_sim_time = bool(rospy.get_param("/use_sim_time", False))
        self.pub_clock = rospy.Publisher("/clock", Clock, queue_size=1) if self.use_sim_time else None
        self.pub_image = rospy.Publisher("image_raw", Image, queue_size=1)
        self.pub_info = rospy.Publisher("camera_info", CameraInfo, queue_size=1)
        self.pub_enabled = rospy.Publisher("vehicle/dbw_enabled", Bool, queue_size=1, latch=True)
        self.pub_steer_rep = rospy.Publisher("vehicle/steering_report", SteeringReport, queue_size=5)
        self.pub_ulc_rep = rospy.Publisher("vehicle/ulc_report", UlcReport, queue_size=5)
        self.pub_imu = rospy.Publisher("vehicle/imu/data_raw", Imu, queue_size=50)
        self.pub_gps = rospy.Publisher("vehicle/gps/fix", NavSatFix, queue_size=10)
        self.pub_odom = rospy.Publisher("odom", Odometry, queue_size=5)
        self.pub_truth = rospy.Publisher("sim/truth", SimTruth, queue_size=5)
        self._tf: Any = None
        try:
            import tf2_ros

            self._tf = tf2_ros.TransformBroadcaster()
        except ImportError:  # pragma: no cover - tf2_ros is an exec_depend
            rospy.logwarn("simulator: tf2_ros unavailable, no TF published")
        self._enabled_last: Optional[bool] = None
        self._next_report = 0.0
        # synchronous mode: frames published and not yet answered (stamps), the newest answer, and its topic
        self._sync_cond = threading.Condition()
        self._pending: Deque[Any] = collections.deque()
        self._answered: Any = None
        self._sync_sub: Any = None
        self._sync_sub_topic: Optional[str] = None
        self._sync_missed = 0  # frames the controller did not answer within sync_timeout
        self.bridge = ReconfigureBridge(SimulatorCfgType, [SimulatorConfig], self._on_config)
        rospy.Subscriber("vehicle/steering_cmd", SteeringCmd, self._on_steering, queue_size=5)
        rospy.Subscriber("vehicle/ulc_cmd", UlcCmd, self._on_ulc, queue_size=5)
        rospy.Subscriber("vehicle/enable", Empty, lambda m: self._with_sim(lambda s: s.enable()), queue_size=5)
        rospy.Subscriber("vehicle/disable", Empty, lambda m: self._with_sim(lambda s: s.disable()), queue_size=5)
        rospy.Subscriber("cmd_vel", Twist, self._on_twist, queue_size=5)

    # -- configuration -------------------------------------------------------------------------
    def _on_config(self, configs: Any, level: int) -> None:
        (config,) = configs
        with self._lock:
            old = self.config
            self.config = config
            self._sync_subscribe(config)
            if old is not None and old.replace(**{k: getattr(config, k) for k in NOT_RESTARTING}) == config:
                return  # only the speed-up or the synchronous mode changed: keep driving
            key = (config.course, config.seed)
            if key != self._course_key:
                self._course = make_course(config.course, seed=config.seed)
                self._course_key = key
            self.sim = Simulator(self._course, lane=config.lane, config=config)
            self._next_report = 0.0
            rospy.loginfo("simulator: %s, lane %s, conditions [%s], start s=%.1f m", config.course, config.lane,
                          ",".join(self.sim.condition_names) or "clear", config.start_s)

    # -- synchronous mode ----------------------------------------------------------------------
    def _sync_subscribe(self, config: SimulatorConfig) -> None:
        if config.sync_to_controller and not self.use_sim_time:
            rospy.logwarn("simulator: sync_to_controller needs /use_sim_time (a wall clock cannot be stopped); off")
        topic = config.sync_topic if (config.sync_to_controller and self.use_sim_time) else None
        if topic == self._sync_sub_topic:
            return
        if self._sync_sub is not None:
            self._sync_sub.unregister()
            self._sync_sub = None
        self._sync_sub_topic = topic
        with self._sync_cond:
            self._pending.clear()
        if topic:
            self._sync_sub = rospy.Subscriber(topic, Header, self._on_answer, queue_size=20)
            rospy.loginfo("simulator: synchronous mode on %s (latency %.3f s, timeout %.1f s)",
                          rospy.resolve_name(topic), config.sync_latency, config.sync_timeout)

    def _on_answer(self, msg: Header) -> None:
        with self._sync_cond:
            if self._answered is None or msg.stamp > self._answered:
                self._answered = msg.stamp
            while self._pending and self._pending[0] <= self._answered:
                self._pending.popleft()
            self._sync_cond.notify_all()

    def _sync_wait(self, sim_now: Any, config: SimulatorConfig) -> None:
        """Block (outside the simulator lock) while the oldest unanswered frame is ``sync_latency`` old."""
        sub = self._sync_sub
        if sub is None:
            return
        with self._sync_cond:
            if not self._pending:
                return
            oldest = self._pending[0]
            if (sim_now - oldest).to_sec() < config.sync_latency - 1e-9:
                return
            if sub.get_num_connections() == 0:  # nobody answers (no controller yet): do not wait
                self._pending.clear()
                return
            deadline = time.monotonic() + config.sync_timeout
            while self._pending and self._pending[0] == oldest and not rospy.is_shutdown():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    self._pending.popleft()
                    self._sync_missed += 1
                    rospy.logwarn_throttle(10.0, "simulator: no answer to the frame stamped %.3f within sync_timeout "
                                           "%.1f s; stepping on (%d frames unanswered so far)"
                                           % (oldest.to_sec(), config.sync_timeout, self._sync_missed))
                    break
                self._sync_cond.wait(min(left, 0.1))

    def _sync_frame(self, stamp: Any) -> None:
        if self._sync_sub is None:
            return
        with self._sync_cond:
            if self._answered is None or stamp > self._answered:
                self._pending.append(stamp)

    # -- commands ------------------------------------------------------------------------------
    def _with_sim(self, fn: Any) -> None:
        with self._lock:
            if self.sim is None:
                return
            try:
                fn(self.sim)
            except ValueError as exc:  # NaN / out-of-range command: rejected, logged, nothing applied
                rospy.logwarn_throttle(2.0, "simulator: command rejected: %s" % exc)

    def _on_steering(self, msg: SteeringCmd) -> None:
        if msg.cmd_type != SteeringCmd.CMD_ANGLE:
            rospy.logwarn_throttle(5.0, "simulator: only CMD_ANGLE steering is modelled; command ignored")
            return
        self._with_sim(lambda s: s.apply_steering_cmd(msg.steering_wheel_angle_cmd,
                                                      msg.steering_wheel_angle_velocity, msg.enable))

    def _on_ulc(self, msg: UlcCmd) -> None:
        if msg.pedals_mode != UlcCmd.SPEED_MODE:
            rospy.logwarn_throttle(5.0, "simulator: only SPEED_MODE pedals are modelled; command ignored")
            return
        self._with_sim(lambda s: s.apply_ulc_cmd(msg.linear_velocity, msg.linear_accel, msg.linear_decel,
                                                 msg.enable_pedals, msg.jerk_limit_throttle, msg.jerk_limit_brake))

    def _on_twist(self, msg: Twist) -> None:
        self._with_sim(lambda s: s.apply_twist(msg.linear.x, msg.angular.z))

    # -- stepping and publishing ---------------------------------------------------------------
    def spin(self) -> None:
        """Step ``1 / sim_rate`` s of simulated time every ``1 / (sim_rate * real_time_factor)`` s of wall time.

        Faster than real time only makes sense on /clock (``/use_sim_time``): every node's timers then run
        on simulated time, so the controller's 50 Hz heartbeat keeps the DBW engaged at any speed-up.
        """
        t_wall = time.monotonic()
        warned = False
        while not rospy.is_shutdown():
            config, sim = self.config, self.sim
            if sim is not None and config is not None:
                waited = time.monotonic()
                self._sync_wait(self._stamp(sim), config)
                t_wall += time.monotonic() - waited  # a wait for the controller is not time to catch up
            with self._lock:
                config, sim = self.config, self.sim
                if sim is None or config is None:
                    period = 0.01
                else:
                    rtf = config.real_time_factor
                    if rtf != 1.0 and not self.use_sim_time:
                        if not warned:
                            rospy.logwarn("simulator: real_time_factor %.2f needs /use_sim_time; running at 1.0", rtf)
                            warned = True
                        rtf = 1.0
                    dt = 1.0 / config.sim_rate
                    self._tick(sim, dt)
                    period = dt / rtf
            t_wall += period
            delay = t_wall - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                t_wall = time.monotonic()  # running behind: do not try to catch up in a burst

    def _stamp(self, sim: Simulator) -> Any:
        return rospy.Time.from_sec(sim.t + 1.0) if self.use_sim_time else rospy.Time.now()

    def _tick(self, sim: Simulator, dt: float) -> None:
        truth = sim.step(dt)
        if self.pub_clock is not None:
            self.pub_clock.publish(Clock(clock=self._stamp(sim)))
        stamp = self._stamp(sim)
        st = sim.state
        if st.dbw_enabled != self._enabled_last:
            self._enabled_last = st.dbw_enabled
            self.pub_enabled.publish(Bool(data=st.dbw_enabled))
        for s in sim.imu():
            m = Imu()
            m.header.stamp, m.header.frame_id = stamp, "imu"
            m.angular_velocity.z = s.angular_velocity_z
            m.orientation_covariance[0] = -1.0  # no orientation estimate
            m.linear_acceleration_covariance[0] = -1.0
            self.pub_imu.publish(m)
        for g in sim.gps():
            f = NavSatFix()
            f.header.stamp, f.header.frame_id = stamp, "gps"
            f.latitude, f.longitude, f.altitude = g.latitude, g.longitude, g.altitude
            f.position_covariance = list(g.position_covariance)
            f.position_covariance_type = g.position_covariance_type
            f.status.status, f.status.service = g.status, g.service
            self.pub_gps.publish(f)
        if sim.frame_due:
            frame = sim.render()
            img = image_msg(frame, "bgr8")
            img.header.stamp, img.header.frame_id = stamp, "camera"
            self._sync_frame(stamp)
            self.pub_image.publish(img)
            self.pub_info.publish(self._camera_info(sim, img.header))
        if sim.t >= self._next_report:
            self._next_report = sim.t + 1.0 / REPORT_RATE
            self._publish_reports(sim, st, truth, stamp)

    def _publish_reports(self, sim: Simulator, st: Any, truth: Any, stamp: Any) -> None:
        sr = SteeringReport(**sim.steering_report().__dict__)
        sr.header.stamp = stamp
        self.pub_steer_rep.publish(sr)
        ur = UlcReport(**sim.ulc_report().__dict__)
        ur.header.stamp = stamp
        self.pub_ulc_rep.publish(ur)
        od = Odometry()
        od.header.stamp, od.header.frame_id, od.child_frame_id = stamp, "map", "base_link"
        od.pose.pose.position.x, od.pose.pose.position.y = st.x, st.y
        od.pose.pose.orientation = _yaw_quaternion(st.yaw)
        od.twist.twist.linear.x, od.twist.twist.angular.z = st.speed, st.yaw_rate
        self.pub_odom.publish(od)
        if self._tf is not None:
            tf = TransformStamped()
            tf.header = od.header
            tf.child_frame_id = "base_link"
            tf.transform.translation.x, tf.transform.translation.y = st.x, st.y
            tf.transform.rotation = od.pose.pose.orientation
            self._tf.sendTransform(tf)
        tr = SimTruth()
        tr.header.stamp = stamp
        tr.lane = sim.lane_name
        tr.s, tr.cte, tr.heading_error, tr.curvature = truth.s, truth.cte, truth.heading_error, truth.curvature
        tr.speed = st.speed
        tr.out_of_lane, tr.departures, tr.max_abs_cte = truth.out_of_lane, truth.departures, truth.max_abs_cte
        tr.laps, tr.lap_times = truth.laps, list(truth.lap_times)
        tr.lap_fraction, tr.distance = truth.lap_fraction, truth.distance
        self.pub_truth.publish(tr)

    @staticmethod
    def _camera_info(sim: Simulator, header: Any) -> CameraInfo:
        d = sim.camera_info()
        info = CameraInfo()
        info.header = header
        info.width, info.height = int(d["width"]), int(d["height"])
        info.K = [float(v) for v in d["K"]]
        info.D = [float(v) for v in d.get("D", [])]
        info.P = [float(v) for v in d["P"]]
        info.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.distortion_model = "plumb_bob"
        return info


def main() -> None:
    rospy.init_node("simulator")
    node = SimulatorNode()
    freeze_gc()
    node.spin()
