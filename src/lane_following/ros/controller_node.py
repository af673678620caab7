"""Node ``vehicle_controller`` (paper section VII): lane centre -> Dataspeed DBW commands or a Twist.

Subscribes:
    lane/center (lane_following/LaneCenter)
    lane/model (lane_following/LaneModel): the metric lane estimate of the same frame (same stamp), which the
        geometric steering laws (``steering_law`` pure_pursuit / curvature) steer on; the lane detector
        publishes it just before its lane/center. Subscribed only while such a law is set (the paper's law
        does not use it, and the detector skips the model's fit while nobody listens).
    ~estop (std_msgs/Bool): optional e-stop input (latched per the cfg's ``estop_latch``); with
        ``estop_timeout`` > 0 its publisher must repeat its state: silence stops the car until re-arm.
    vehicle/dbw_enabled (std_msgs/Bool, latched by the DBW): confirms an enable (until then it is re-sent);
        false afterwards (driver override, DBW timeout) stops commanding motion until re-arm.
    vehicle/steering_report (SteeringReport): ``override`` or a ``fault_*`` flag while armed stops commanding
        motion until re-arm.
Publishes (mode dbw, Dataspeed-native, under the vehicle's namespace via launch remapping/ns):
    vehicle/steering_cmd (SteeringCmd, CMD_ANGLE), vehicle/ulc_cmd (UlcCmd, SPEED_MODE),
    vehicle/enable, vehicle/disable (std_msgs/Empty) when drive_on turns true / false.
Publishes (mode twist):
    cmd_vel (geometry_msgs/Twist): linear.x = speed, angular.z = yaw rate (> 0 = left, REP 103).
Publishes (both):
    ~status (std_msgs/String): JSON of :class:`~lane_following.control.controller.ControllerStatus`
        (reason, detail, input fault, enable state, good-frame share, ...) every STATUS_PERIOD s and at
        every change of the safety reason;
    ~command_stamp (std_msgs/Header): after the commands computed from a lane estimate, that estimate's
        header (the camera frame's stamp), only while subscribed (the simulator's synchronous mode).
Parameters (cfg/VehicleController.cfg, dynamic_reconfigure): drive_on, mode, speed, speed_limit,
    sensitivity, steering_ratio, max_road_wheel_angle_deg, steering_wheel_velocity_deg, stale_timeout,
    no_lines_timeout, good_window_s, min_good_share, min_confidence, max_lane_offset, heartbeat_period,
    estop_timeout, fault_latch, ... ; ~use_dataspeed_msgs (bool): publish dbw_polaris_msgs /
    dataspeed_ulc_msgs types instead of lane_following's md5-identical copies (when installed).

A command goes out at once for each LaneCenter; the heartbeat re-sends the setpoint whenever nothing went
out for a while, so the gap never exceeds ``heartbeat_period`` (the DBW disengages after 100 ms without
commands): on wall time a lean thread (:class:`~lane_following.ros.common.WallTicker`, scheduled) sleeps
until ``heartbeat_margin`` before the heartbeat runs out (:meth:`VehicleControllerCore.next_send_due`;
every command pushes that back; the margin widens to twice the recent worst lateness of the thread's wake-ups
on a loaded machine, up to 0.4 heartbeat_period);
on sim time a ``rospy.Timer`` at half the heartbeat period.  Any failure ends in a speed-0 command.  The
fail-safe and enable logic live in :class:`~lane_following.control.controller.VehicleControllerCore`;
this node only converts messages and logs each new reason once.
"""
from __future__ import annotations

import collections
import importlib
import json
import threading
import time
from typing import Any, Optional

import rospy
from geometry_msgs.msg import Twist
from std_msgs.msg import Bool, Empty, Header, String

from lane_following.cfg import VehicleControllerConfig as VehicleControllerCfgType
from lane_following.control.controller import (
    ENABLE_WAIT,
    STEERING_REPORT_FAULTS,
    Command,
    EnableState,
    Event,
    VehicleControllerConfig,
    VehicleControllerCore,
)
from lane_following.msg import LaneCenter
from lane_following.msg import LaneModel as LaneModelMsg
from lane_following.ros.common import ReconfigureBridge, WallTicker, freeze_gc, heartbeat_timer, stamp_to_sec
from lane_following.ros.lane_msgs import msg_to_estimate, msg_to_model

MODELS_KEPT = 8  # lane/model messages kept to pair with the lane/center of the same stamp

STATUS_PERIOD = 0.5  # s: between two ~status messages when nothing changes


def _message_types(use_dataspeed: bool) -> Any:
    if use_dataspeed:
        steering = importlib.import_module("dbw_polaris_msgs.msg").SteeringCmd
        report = importlib.import_module("dbw_polaris_msgs.msg").SteeringReport
        ulc = importlib.import_module("dataspeed_ulc_msgs.msg").UlcCmd
    else:
        from lane_following.msg import SteeringCmd as steering  # noqa: N813
        from lane_following.msg import SteeringReport as report  # noqa: N813
        from lane_following.msg import UlcCmd as ulc  # noqa: N813
    return steering, report, ulc


class VehicleControllerNode:
    def __init__(self) -> None:
        self.core: Optional[VehicleControllerCore] = None
        self._lock = threading.RLock()
        self.SteeringCmd, steering_report, self.UlcCmd = _message_types(
            bool(rospy.get_param("~use_dataspeed_msgs", False)))
        self.pub_steer = rospy.Publisher("vehicle/steering_cmd", self.SteeringCmd, queue_size=1)
        self.pub_ulc = rospy.Publisher("vehicle/ulc_cmd", self.UlcCmd, queue_size=1)
        self.pub_enable = rospy.Publisher("vehicle/enable", Empty, queue_size=1, latch=False)
        self.pub_disable = rospy.Publisher("vehicle/disable", Empty, queue_size=1, latch=False)
        self.pub_twist = rospy.Publisher("cmd_vel", Twist, queue_size=1)
        self.pub_status = rospy.Publisher("~status", String, queue_size=5)
        # After the commands for a lane estimate: that estimate's (camera frame's) stamp. The simulator's
        # synchronous mode waits for it; a latency tool can pair frames and commands with it.
        self.pub_command_stamp = rospy.Publisher("~command_stamp", Header, queue_size=5)
        self._timer: Any = None
        # One message object per topic, refilled for each command (publish serialises it at once, under
        # self._lock): constructing two messages from keywords cost ~55 us a command.
        self._steer_msg = self.SteeringCmd()
        self._ulc_msg = self.UlcCmd()
        self._last_time: Optional[float] = None
        # rospy.get_time() is time.time() on wall time, through two genpy Time objects (~25 us a call, several
        # calls a command); sim time needs the ROS clock.
        self._wall_clock = rospy.rostime.is_wallclock()
        self._clock = time.time if self._wall_clock else rospy.get_time
        self._status_at: Optional[float] = None
        self._enable_state: Optional[EnableState] = None
        self._models: "collections.OrderedDict[Any, Any]" = collections.OrderedDict()  # stamp -> LaneModel
        self._model_sub: Any = None  # lane/model, only while the steering law uses it (see _on_config)
        self.bridge = ReconfigureBridge(VehicleControllerCfgType, [VehicleControllerConfig], self._on_config,
                                        node_params=("use_dataspeed_msgs",))
        rospy.Subscriber("lane/center", LaneCenter, self._on_lane, queue_size=1)
        rospy.Subscriber("~estop", Bool, self._on_estop, queue_size=1)
        rospy.Subscriber("vehicle/dbw_enabled", Bool, self._on_dbw_enabled, queue_size=1)
        rospy.Subscriber("vehicle/steering_report", steering_report, self._on_steering_report, queue_size=1)
        rospy.on_shutdown(self._on_shutdown)

    # -- inputs --------------------------------------------------------------------------------
    def _on_config(self, configs: Any, level: int) -> None:
        (config,) = configs
        with self._lock:
            if self.core is None:
                self.core = VehicleControllerCore(config.replace(drive_on=False))
            events = self.core.set_config(config)
            self._publish_events(events)
            self._subscribe_models(self.core.config.steering_law != "paper")
            if self._timer is None or abs(self._timer_period - self.core.timer_period) > 1e-9:
                if self._timer is not None:
                    self._timer.shutdown()
                self._timer_period = self.core.timer_period
                if self._wall_clock:
                    # No grid: the body says when it is due next (see _on_heartbeat); the period is its cap.
                    self._timer = WallTicker(self.core.config.heartbeat_period, self._on_heartbeat,
                                             self._on_timer_error, name="heartbeat", scheduled=True)
                else:
                    self._timer = heartbeat_timer(self._timer_period, self._on_timer, self._on_timer_error)

    def _subscribe_models(self, want: bool) -> None:
        """Subscribe lane/model only while the steering law needs it (the paper's law steers on the pixel
        centre alone): without a subscriber the lane detector skips its lane model fit (~1 ms a frame)."""
        if want and self._model_sub is None:
            self._model_sub = rospy.Subscriber("lane/model", LaneModelMsg, self._on_model, queue_size=MODELS_KEPT)
        elif not want and self._model_sub is not None:
            self._model_sub.unregister()
            self._model_sub = None
            self._models.clear()

    def _now(self) -> float:
        now = self._clock()
        if self._last_time is not None and now < self._last_time and self.core is not None:
            rospy.logwarn("vehicle_controller: time jumped back %.3f s; controller state reset",
                          self._last_time - now)
            self.core.reset()
        self._last_time = now
        return now

    def _on_model(self, msg: LaneModelMsg) -> None:
        try:
            model = msg_to_model(msg)
        except ValueError:
            model = None  # an unknown status: the frame is blind for a geometric law
        with self._lock:
            self._models[(msg.header.stamp.secs, msg.header.stamp.nsecs)] = model
            while len(self._models) > MODELS_KEPT:
                self._models.popitem(last=False)

    def _on_lane(self, msg: LaneCenter) -> None:
        with self._lock:
            if self.core is None:
                return
            now = self._now()
            try:
                est: Any = msg_to_estimate(msg)
            except ValueError:
                est = msg  # the core names what is wrong with it (INVALID_INPUT, speed 0; logged once)
            model = self._models.get((msg.header.stamp.secs, msg.header.stamp.nsecs))
            self._send(self.core.on_lane_center(est, stamp_to_sec(msg.header.stamp), now, stale=bool(msg.stale),
                                                midx=msg.midx, line_count=msg.line_count, model=model))
            if self.pub_command_stamp.get_num_connections() > 0:
                self.pub_command_stamp.publish(Header(stamp=msg.header.stamp, frame_id=msg.header.frame_id))

    def _on_estop(self, msg: Bool) -> None:
        with self._lock:
            if self.core is not None:
                self._send(self.core.set_estop(bool(msg.data), self._now()))

    def _on_dbw_enabled(self, msg: Bool) -> None:
        with self._lock:
            if self.core is not None:
                self._send(self.core.on_dbw_enabled(bool(msg.data), self._now()))
                self._log_enable_state()

    def _on_steering_report(self, msg: Any) -> None:
        with self._lock:
            if self.core is not None:
                faults = [name for name in STEERING_REPORT_FAULTS if getattr(msg, name, False)]
                self._send(self.core.on_steering_report(bool(msg.override), faults, self._now()))

    def _on_timer(self, event: Any, margin: Optional[float] = None) -> Optional[float]:
        """A heartbeat tick (``margin`` None: the fixed grid); returns the seconds until the next command is
        due (``margin`` given), or None."""
        with self._lock:
            if self.core is None:
                return None
            now = self._now()
            if self.core.enable_state is EnableState.PENDING:  # nothing to re-send otherwise: skip the lookup
                self._flush_enable(now)
            cmd = self.core.on_timer(now, margin)
            if cmd is not None:
                self._send(cmd)
            if self._status_at is None or not 0.0 <= now - self._status_at < STATUS_PERIOD:
                self._publish_status(now)
            if margin is None:
                return None
            due = self.core.next_send_due(margin)
            return margin if due is None else due - self._clock()

    def _on_heartbeat(self, event: Any) -> Optional[float]:
        """The scheduled wall-time heartbeat: a tick with the core's margin for how late this thread's wake-ups
        have been lately (:meth:`VehicleControllerCore.margin_for`); its return is the next delay."""
        core = self.core
        if core is None:
            return None
        return self._on_timer(event, core.margin_for(getattr(self._timer, "late_peak", 0.0)))

    def _on_timer_error(self, exc: BaseException) -> None:
        self._send_stop("timer error: %s" % exc)

    def _on_shutdown(self) -> None:
        # The heartbeat first: a tick still running when rospy closes the topics logged "publish() to a closed
        # topic"; the stop below is then the node's last command.
        timer = self._timer
        if isinstance(timer, WallTicker):
            timer.shutdown(wait_s=0.5)
        elif timer is not None:  # a rospy.Timer (simulated time): a thread too
            timer.shutdown()
            if isinstance(timer, threading.Thread) and timer is not threading.current_thread():
                timer.join(0.5)
        self._send_stop("node shutting down")

    # -- outputs -------------------------------------------------------------------------------
    def _publish_events(self, events: Any) -> None:
        for ev in events:
            if ev is Event.ENABLE:
                # The core retries the (unlatched) enable until the DBW reports enabled: see enable_events.
                self._flush_enable(self._now())
            elif ev is Event.DISABLE:
                rospy.loginfo("vehicle_controller: drive_on off -> disable")
                self.pub_disable.publish(Empty())
        self._log_enable_state()

    def _flush_enable(self, now: float) -> None:
        """Publish the enables the core asks for (vehicle/enable is not latched: sent only when connected)."""
        assert self.core is not None
        for ev in self.core.enable_events(now, self.pub_enable.get_num_connections() > 0):
            if ev is Event.ENABLE:
                rospy.loginfo("vehicle_controller: drive_on -> enable")
                self.pub_enable.publish(Empty())
        self._log_enable_state()

    def _log_enable_state(self) -> None:
        state = None if self.core is None else self.core.enable_state
        if state is self._enable_state:
            return
        self._enable_state = state
        if state is EnableState.CONFIRMED:
            rospy.loginfo("vehicle_controller: DBW reports enabled")
        elif state is EnableState.GAVE_UP:
            rospy.logwarn("vehicle_controller: the DBW did not report enabled within %.0f s of drive_on; "
                          "still commanding", ENABLE_WAIT)

    def _publish_status(self, now: float) -> None:
        assert self.core is not None
        self._status_at = now
        self.pub_status.publish(String(data=json.dumps(self.core.status(now).as_dict(), sort_keys=True)))

    def _send(self, cmd: Command) -> None:
        if cmd.new_reason:
            log = rospy.loginfo if cmd.ok else rospy.logwarn
            log("vehicle_controller: %s%s", cmd.reason.name, (": " + cmd.detail) if cmd.detail else "")
            self._publish_status(cmd.now if cmd.now == cmd.now else rospy.get_time())
        if cmd.mode == "twist":
            t = cmd.twist()
            tw = Twist()
            tw.linear.x = t.linear_x
            tw.angular.z = t.angular_z
            self.pub_twist.publish(tw)
        else:
            # vars(): the frozen field dataclasses are flat (dataclasses.asdict's recursive copy cost ~50 us a
            # command, at up to 100 commands a second); every field of the dataclass is set on each command.
            steer, ulc = self._steer_msg, self._ulc_msg
            for name, value in vars(cmd.steering_cmd()).items():
                setattr(steer, name, value)
            for name, value in vars(cmd.ulc_cmd()).items():
                setattr(ulc, name, value)
            self.pub_steer.publish(steer)
            self.pub_ulc.publish(ulc)

    def _send_stop(self, why: str) -> None:
        """Last resort when the core itself cannot be trusted: speed 0, steering untouched."""
        rospy.logerr_throttle(1.0, "vehicle_controller: stop: %s" % why)
        ulc = self.UlcCmd()
        ulc.linear_velocity = 0.0
        ulc.enable_pedals = True
        ulc.pedals_mode = self.UlcCmd.SPEED_MODE
        if self.core is not None:
            ulc.linear_decel = self.core.config.stop_decel
            ulc.jerk_limit_brake = ulc.jerk_limit_throttle = self.core.config.stop_jerk
        self.pub_ulc.publish(ulc)
        self.pub_twist.publish(Twist())


def main() -> None:
    rospy.init_node("vehicle_controller")
    VehicleControllerNode()
    freeze_gc()
    rospy.spin()
