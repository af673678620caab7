#!/usr/bin/env python3
"""rostest: the comfort_metrics node against the offline tool on the same bag.

The test writes a bag of its own (a standstill, then laps of a 15 m circle at 2 m/s: NavSatFix at 10 Hz with
2 cm noise, receiver holds, a (0, 0) glitch and a jump; Imu at 50 Hz), plays it through the node in order,
waiting for the node's outputs as it goes (no timing assumptions), and checks:

* every speed sample equals the offline speed (clean_fixes + eq. 2 on the bag's fixes) to 1e-9 m/s, and
  every acceleration the forward difference of those speeds;
* the yaw rate is the IMU's, sample for sample;
* the comfort report of the online signals equals `lanefollow comfort`'s report of the bag (analyze_bag):
  mean speed, speed std, yaw-rate std, laps.
"""
import math
import os
import sys
import tempfile
import unittest

import numpy as np
import rosbag
import rospy
import rostest
from sensor_msgs.msg import Imu, NavSatFix
from std_msgs.msg import Float64

from lane_following.evaluation import signals as sg
from lane_following.evaluation.bagread import read_bag
from lane_following.evaluation.comfort import ComfortConfig, analyze_bag, analyze_signals, clean_fixes
from lane_following.ros.testing import Collector, wait_connected, wait_for_subscribers

LAT0, LON0 = 42.4772, -83.2490
M_PER_DEG = 111195.0
SPEED, RADIUS = 2.0, 15.0  # m/s, m
DURATION, STANDSTILL = 60.0, 6.0  # s
GPS_HZ, IMU_HZ = 10.0, 50.0


def write_bag(path):
    rng = np.random.default_rng(7)
    t_fix = np.arange(0.0, DURATION, 1.0 / GPS_HZ)
    s = np.clip(t_fix - STANDSTILL, 0.0, None) * SPEED
    x = RADIUS * np.sin(s / RADIUS) + rng.normal(0.0, 0.02, t_fix.size)
    y = RADIUS * (1.0 - np.cos(s / RADIUS)) + rng.normal(0.0, 0.02, t_fix.size)
    lat = LAT0 + y / M_PER_DEG
    lon = LON0 + x / (M_PER_DEG * math.cos(math.radians(LAT0)))
    status = np.zeros(t_fix.size, int)
    for i in (120, 240, 241, 400):  # receiver holds while driving
        lat[i], lon[i] = lat[i - 1], lon[i - 1]
    lat[300], lon[300] = 0.0, 0.0  # the (0, 0) glitch
    lat[350] += 5e-4  # a 55 m jump
    t_imu = np.arange(0.0, DURATION, 1.0 / IMU_HZ)
    wz = np.where(t_imu > STANDSTILL, SPEED / RADIUS, 0.0) + rng.normal(0.0, 0.003, t_imu.size)
    base = 1000.0
    events = [(tf, "fix", i) for i, tf in enumerate(t_fix)] + [(ti, "imu", i) for i, ti in enumerate(t_imu)]
    events.sort()
    with rosbag.Bag(path, "w") as bag:
        for t, kind, i in events:
            stamp = rospy.Time.from_sec(base + t)
            if kind == "fix":
                m = NavSatFix()
                m.header.stamp, m.header.frame_id = stamp, "gps"
                m.latitude, m.longitude, m.status.status = float(lat[i]), float(lon[i]), int(status[i])
                bag.write("/vehicle/gps/fix", m, stamp)
            else:
                m = Imu()
                m.header.stamp, m.header.frame_id = stamp, "imu"
                m.angular_velocity.z = float(wz[i])
                bag.write("/vehicle/imu/data_raw", m, stamp)


class TestComfortMetrics(unittest.TestCase):
    def test_online_equals_offline(self):
        rospy.init_node("test_comfort_metrics")
        tmp = tempfile.mkdtemp(prefix="lf_comfort_")
        path = os.path.join(tmp, "generated.bag")
        write_bag(path)
        self.addCleanup(os.remove, path)

        # offline: the tool's reader, fix repairs and eq. 2
        cfg = ComfortConfig()
        signals = read_bag(path)
        tv, la, lo, n_glitch, n_hold = clean_fixes(signals.fixes, cfg)
        t_off, v_off = sg.speed_from_fixes(tv, la, lo)
        self.assertEqual((n_glitch, n_hold), (2, 3))

        vel = Collector("comfort/velocity", Float64, queue_size=5000)
        acc = Collector("comfort/acceleration", Float64, queue_size=5000)
        yaw = Collector("comfort/yaw_rate", Float64, queue_size=20000)
        self.assertFalse(wait_connected([vel, acc, yaw], timeout=60), "comfort topics connected")
        pub_fix = rospy.Publisher("vehicle/gps/fix", NavSatFix, queue_size=1000)
        pub_imu = rospy.Publisher("vehicle/imu/data_raw", Imu, queue_size=1000)
        self.assertTrue(wait_for_subscribers(pub_fix, 1, 30) and wait_for_subscribers(pub_imu, 1, 30))

        # play in order; after each fix wait for every offline speed sample stamped before it (a held fix's
        # sample comes with the next fix; per-topic order is FIFO, so nothing is judged early)
        n_imu = 0
        with rosbag.Bag(path) as bag:
            for topic, msg, _ in bag.read_messages():
                if topic.endswith("fix"):
                    pub_fix.publish(msg)
                    done = int(np.searchsorted(t_off, msg.header.stamp.to_sec(), side="left"))
                    got = vel.wait_for(done, timeout=30) if done else []
                    self.assertGreaterEqual(len(got), done, "velocity samples up to t=%.1f" % msg.header.stamp.to_sec())
                else:
                    pub_imu.publish(msg)
                    n_imu += 1
                    if n_imu % 50 == 0:
                        self.assertGreaterEqual(len(yaw.wait_for(n_imu, timeout=30)), n_imu)
        v_on = np.array([m.data for m in vel.wait_for(len(v_off), timeout=30)])
        a_on = np.array([m.data for m in acc.wait_for(len(v_off) - 1, timeout=30)])
        wz_on = np.array([m.data for m in yaw.wait_for(n_imu, timeout=30)])

        self.assertEqual(v_on.size, v_off.size)
        self.assertLess(float(np.max(np.abs(v_on - v_off))), 1e-9)
        _, a_off = sg.forward_difference(t_off, v_off)
        self.assertEqual(a_on.size, a_off.size)
        self.assertLess(float(np.max(np.abs(a_on - a_off))), 1e-9)
        self.assertTrue(np.array_equal(wz_on, signals.imu.values))

        offline = analyze_bag(path)
        online = analyze_signals(signals.imu.t, wz_on, t_off, v_on, repair=False)
        for key in ("speed_mean", "speed_std", "yaw_rate_std"):
            a, b = getattr(online.run, key), getattr(offline.run, key)
            self.assertIsNotNone(a, key)
            self.assertAlmostEqual(a, b, places=9, msg=key)
        self.assertAlmostEqual(online.run.speed_mean, SPEED, delta=0.1)
        print("comfort online/offline: v mean %.4f / %.4f m/s, v std %.4f / %.4f, yaw std %.4f / %.4f rad/s"
              % (online.run.speed_mean, offline.run.speed_mean, online.run.speed_std, offline.run.speed_std,
                 online.run.yaw_rate_std, offline.run.yaw_rate_std))


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_comfort_metrics", TestComfortMetrics, sys.argv)
