#!/usr/bin/env python3
"""rostest: vehicle_controller in dbw mode fed 10 Hz LaneCenters (fake_lane_center, centre right of image).

Checks: drive_on through dynamic_reconfigure.client publishes Empty on vehicle/enable and the UlcCmd speed
becomes the set speed; the steering command is negative (a lane centre right of the image centre steers
right, REP 103) and within the road-wheel limit times the ratio; gaps between SteeringCmds never exceed
the 20 ms heartbeat by more than scheduling jitter although detections arrive every 100 ms; speed 0
within 0.2 s after the detections stop; drive_on false publishes Empty on vehicle/disable and speed 0.
"""
import math
import sys
import time
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from std_msgs.msg import Bool, Empty

from lane_following.msg import SteeringCmd, UlcCmd
from lane_following.ros.testing import Collector, wait_for_subscribers


class TestVehicleController(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_vehicle_controller")
        cls.steer = Collector("vehicle/steering_cmd", SteeringCmd, queue_size=500)
        cls.ulc = Collector("vehicle/ulc_cmd", UlcCmd, queue_size=500)
        cls.enable = Collector("vehicle/enable", Empty)
        cls.disable = Collector("vehicle/disable", Empty)
        cls.pause = rospy.Publisher("fake/pause", Bool, queue_size=1, latch=True)
        cls.client = Client("vehicle_controller", timeout=30)
        wait_for_subscribers(cls.pause)

    def test_1_drive_on_enables_and_drives(self):
        self.ulc.clear()
        self.client.update_configuration({"drive_on": True, "speed": 1.5})
        self.assertTrue(self.enable.wait_for(1, timeout=5), "Empty on vehicle/enable")
        time.sleep(1.0)
        ulc = self.ulc.snapshot()[-1]
        self.assertAlmostEqual(ulc.linear_velocity, 1.5, places=5)
        self.assertTrue(ulc.enable_pedals and ulc.enable_shifting and ulc.shift_from_park)
        self.assertEqual(ulc.pedals_mode, UlcCmd.SPEED_MODE)
        st = self.steer.snapshot()[-1]
        self.assertEqual(st.cmd_type, SteeringCmd.CMD_ANGLE)
        self.assertTrue(st.enable)
        self.assertLess(st.steering_wheel_angle_cmd, -0.05, "centre right of image -> steer right (< 0)")
        self.assertLessEqual(abs(st.steering_wheel_angle_cmd), math.radians(37.0) * 16.2 + 1e-4)
        self.assertGreater(st.steering_wheel_angle_velocity, 0.0)

    def test_2_heartbeat_fills_gaps_between_slow_detections(self):
        self.steer.clear()
        time.sleep(2.0)
        times = list(self.steer.times)
        self.assertGreater(len(times), 80, "about 50+ commands/s while detections come at 10 Hz")
        gaps = [b - a for a, b in zip(times, times[1:])]
        gaps.sort()
        # The timer guarantees <= 20 ms in its own clock; the receiving side adds scheduling jitter of this
        # shared 2-core machine, so: p95 near the heartbeat, and never the DBW's 100 ms disengage timeout.
        self.assertLess(gaps[int(0.95 * len(gaps))], 0.030)
        self.assertLess(gaps[-1], 0.100)

    def test_3_speed_zero_soon_after_detections_stop(self):
        self.pause.publish(Bool(data=True))
        t_stop = time.monotonic()
        self.ulc.clear()
        deadline = t_stop + 2.0
        t_zero = None
        while time.monotonic() < deadline:
            msgs = self.ulc.snapshot()
            zero = [t for m, t in zip(msgs, list(self.ulc.times)) if m.linear_velocity == 0.0]
            if zero:
                t_zero = zero[0]
                break
            time.sleep(0.005)
        self.assertIsNotNone(t_zero, "speed 0 after the detections stopped")
        # the last detection came up to 100 ms before the pause; stale_timeout is 0.15 s
        self.assertLess(t_zero - t_stop, 0.2)
        steer = self.steer.snapshot()[-1]
        self.assertLess(steer.steering_wheel_angle_cmd, 0.0, "steering held, not zeroed")
        self.pause.publish(Bool(data=False))
        time.sleep(0.5)
        self.assertAlmostEqual(self.ulc.snapshot()[-1].linear_velocity, 1.5, places=5, msg="resumes")

    def test_4_drive_off_disables(self):
        self.client.update_configuration({"drive_on": False})
        self.assertTrue(self.disable.wait_for(1, timeout=5), "Empty on vehicle/disable")
        time.sleep(0.3)
        self.assertEqual(self.ulc.snapshot()[-1].linear_velocity, 0.0)


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_vehicle_controller", TestVehicleController, sys.argv)
