"""Node ``comfort_metrics``: comfort signals on the car (paper section VIII), as the original REU code recorded them.

Subscribes:
    gps/fix (sensor_msgs/NavSatFix): the GPS receiver (the Piksi on the ACTor; ``vehicle/gps/fix`` in the simulator).
    imu/data (sensor_msgs/Imu): the vehicle IMU (``vehicle/imu/data_raw``).
Publishes (std_msgs/Float64, the topic names ``lanefollow comfort`` classifies; one sample per message):
    comfort/velocity: speed from consecutive fixes, paper eq. 2 (m/s), with the offline tool's glitch and
        hold repairs (lane_following.evaluation.online.OnlineSpeed), one per kept fix.
    comfort/acceleration: forward difference of that speed (m/s^2), one speed sample late.
    comfort/yaw_rate: the IMU's angular_velocity.z (rad/s, > 0 left), one per IMU message.
Parameters (cfg/Comfort.cfg, read once at start from the private namespace; defaults are the cfg's):
    ~max_speed (m/s): a faster step between two fixes is a GPS jump; ~moving_speed (m/s): above it a
    repeated fix is a receiver hold. Fix times are the message stamps (receive time where a stamp is 0).
"""
from __future__ import annotations

import rospy
from sensor_msgs.msg import Imu, NavSatFix
from std_msgs.msg import Float64

from lane_following.evaluation.comfort import ComfortConfig
from lane_following.evaluation.online import OnlineAcceleration, OnlineSpeed
from lane_following.ros.common import freeze_gc


class ComfortMetricsNode:
    def __init__(self) -> None:
        values = {k: rospy.get_param("~" + k) for k in ("max_speed", "moving_speed") if rospy.has_param("~" + k)}
        try:
            cfg = ComfortConfig.from_mapping(values, strict=True)
        except ValueError as exc:
            rospy.logfatal("comfort_metrics: refusing to start: %s" % exc)
            raise SystemExit(1) from None
        self.speed = OnlineSpeed(cfg.max_speed, cfg.moving_speed)
        self.accel = OnlineAcceleration()
        self.pub_v = rospy.Publisher("comfort/velocity", Float64, queue_size=50)
        self.pub_a = rospy.Publisher("comfort/acceleration", Float64, queue_size=50)
        self.pub_wz = rospy.Publisher("comfort/yaw_rate", Float64, queue_size=200)
        self.sub_fix = rospy.Subscriber("gps/fix", NavSatFix, self._on_fix, queue_size=50)
        self.sub_imu = rospy.Subscriber("imu/data", Imu, self._on_imu, queue_size=200)
        self._glitches = 0

    @staticmethod
    def _time(header) -> float:
        stamp = header.stamp if header.stamp and not header.stamp.is_zero() else rospy.Time.now()
        return stamp.to_sec()

    def _on_fix(self, msg: NavSatFix) -> None:
        for t, v in self.speed.add_fix(self._time(msg.header), msg.latitude, msg.longitude, msg.status.status):
            self.pub_v.publish(Float64(data=v))
            acc = self.accel.add(t, v)
            if acc is not None:
                self.pub_a.publish(Float64(data=acc[1]))
        if self.speed.glitches != self._glitches:
            self._glitches = self.speed.glitches
            rospy.logwarn_throttle(5.0, "comfort_metrics: %d GPS fix(es) dropped as glitches so far" % self._glitches)

    def _on_imu(self, msg: Imu) -> None:
        self.pub_wz.publish(Float64(data=msg.angular_velocity.z))


def main() -> None:
    rospy.init_node("comfort_metrics")
    ComfortMetricsNode()
    freeze_gc()
    rospy.spin()
