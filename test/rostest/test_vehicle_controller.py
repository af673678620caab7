#!/usr/bin/env python3
"""rostest: vehicle_controller in dbw mode fed 10 Hz LaneCenters (fake_lane_center, centre right of image).

Checks: drive_on through dynamic_reconfigure.client publishes Empty on vehicle/enable and the UlcCmd speed
becomes the set speed; the steering command is negative (a lane centre right of the image centre steers
right, REP 103) and within the road-wheel limit times the ratio; the heartbeat sends several commands per
detection (counted by SteeringCmd.count, the controller's own counter; the rate itself is hztest's); speed 0
soon after the detections stop and, without the fault latch, driving again when they return; with the
latch, stopped until drive_on is switched off and on; drive_on false publishes Empty on vehicle/disable and
speed 0.  Every test arms the controller itself (drive_on false -> true), so none depends on another.
"""
import math
import sys
import time
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from std_msgs.msg import Bool, Empty

from lane_following.msg import LaneCenter, SteeringCmd, UlcCmd
from lane_following.ros.testing import Collector, FakeDbw, wait_connected, wait_for_subscribers, wait_until

SPEED = 1.5  # m/s
STOP_BOUND = 0.5  # s: stale_timeout 0.15 s + the last detection's age (<= 0.1 s) + a loaded machine's margin


def unwrapped_count(cmds):
    """Commands the controller sent from the first to the last of ``cmds`` (SteeringCmd.count is uint8)."""
    return 1 + sum((b.count - a.count) % 256 for a, b in zip(cmds, cmds[1:]))


class TestVehicleController(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_vehicle_controller")
        cls.steer = Collector("vehicle/steering_cmd", SteeringCmd, queue_size=2000)
        cls.ulc = Collector("vehicle/ulc_cmd", UlcCmd, queue_size=2000)
        cls.enable = Collector("vehicle/enable", Empty)
        cls.disable = Collector("vehicle/disable", Empty)
        cls.centers = Collector("lane/center", LaneCenter, queue_size=500)
        cls.dbw = FakeDbw()
        cls.pause = rospy.Publisher("fake/pause", Bool, queue_size=1, latch=True)
        cls.client = Client("vehicle_controller", timeout=30)
        missing = wait_connected([cls.steer, cls.ulc, cls.enable, cls.disable, cls.centers])
        assert not missing, "not connected: %s" % missing
        assert wait_for_subscribers(cls.pause, timeout=30), "fake_lane_center subscribes fake/pause"
        assert wait_for_subscribers(cls.dbw.pub, timeout=30), "the controller subscribes vehicle/dbw_enabled"

    def setUp(self):
        self.pause.publish(Bool(data=False))
        self.client.update_configuration({"drive_on": False, "fault_latch": False})

    def arm(self):
        """drive_on false -> true (again, up to 5 times); returns the receive time of the first command at SPEED.

        On a loaded machine a detection now and then arrives just past stale_timeout; with the fault latch
        that stop stays until a re-arm, so arming retries (the tests are about what they inject).
        """
        for _ in range(5):
            self.client.update_configuration({"drive_on": False})
            t = time.monotonic()
            self.client.update_configuration({"drive_on": True, "speed": SPEED})
            first = self.ulc.wait_first(lambda m: m.linear_velocity == SPEED, since=t, timeout=10)
            if first is not None:
                return first[0]
        self.fail("drives at %.1f m/s after drive_on" % SPEED)

    def stop_latency(self):
        """Pause the detections while driving; the time from the pause to the first speed-0 command (s)."""
        for _ in range(5):
            t_pause = time.monotonic()
            before = [m for r, m in self.ulc.items() if r < t_pause]
            if before and before[-1].linear_velocity == SPEED:
                break
            self.arm()  # stopped by a late detection since the last arm (see arm): re-arm
        self.pause.publish(Bool(data=True))
        zero = self.ulc.wait_first(lambda m: m.linear_velocity == 0.0, since=t_pause, timeout=5)
        self.assertIsNotNone(zero, "speed 0 after the detections stopped")
        latency = zero[0] - t_pause
        print("detections paused -> speed 0 received: %.3f s" % latency)
        rospy.loginfo("detections paused -> speed 0 received: %.3f s", latency)  # in the node's log
        # the last detection came up to 100 ms before the pause; stale_timeout is 0.15 s
        self.assertLess(latency, STOP_BOUND)
        return zero[0]

    def test_1_drive_on_enables_and_drives(self):
        self.client.update_configuration({"drive_on": False})
        t = time.monotonic()
        t_drive = self.arm()
        self.assertTrue(self.enable.received_since(t), "Empty on vehicle/enable")
        ulc = self.ulc.wait_first(lambda m: True, since=t_drive)[1]
        self.assertTrue(ulc.enable_pedals and ulc.enable_shifting and ulc.shift_from_park)
        self.assertEqual(ulc.pedals_mode, UlcCmd.SPEED_MODE)
        # the steering ramps at the rate limit (300 deg/s of steering wheel): settled after 0.5 s
        self.assertTrue(wait_until(lambda: len(self.steer.received_since(t_drive + 0.5)) >= 5, 10))
        steers = self.steer.received_since(t_drive + 0.5)
        for st in steers:
            self.assertEqual(st.cmd_type, SteeringCmd.CMD_ANGLE)
            self.assertTrue(st.enable)
            self.assertLess(st.steering_wheel_angle_cmd, -0.05, "centre right of image -> steer right (< 0)")
            self.assertLessEqual(abs(st.steering_wheel_angle_cmd), math.radians(37.0) * 16.2 + 1e-4)
            self.assertGreater(st.steering_wheel_angle_velocity, 0.0)

    def test_2_heartbeat_fills_gaps_between_slow_detections(self):
        self.arm()
        t = time.monotonic()
        wait_until(lambda: len(self.centers.received_since(t)) >= 21, 30)
        detections = len(self.centers.received_since(t)) - 1  # intervals between the received detections
        cmds = self.steer.received_since(t)
        self.assertGreaterEqual(detections, 20)
        sent = unwrapped_count(cmds)
        print("%d detections, %d commands sent (%.1f per detection)" % (detections, sent, sent / detections))
        # A 20 ms heartbeat between 100 ms detections: about 6 commands per detection (a re-send every
        # heartbeat_period - heartbeat_margin, 17 ms, the margin widening to 8 ms on a loaded machine, so 6
        # to 9); without it, 1.
        self.assertGreaterEqual(sent, 3 * detections)

    def test_3_speed_zero_soon_after_detections_stop_then_resumes(self):
        self.arm()
        t_zero = self.stop_latency()
        steer = self.steer.wait_first(lambda m: True, since=t_zero)
        self.assertIsNotNone(steer)
        self.assertLess(steer[1].steering_wheel_angle_cmd, 0.0, "steering held, not zeroed")
        self.pause.publish(Bool(data=False))
        t = time.monotonic()
        self.assertIsNotNone(self.ulc.wait_first(lambda m: m.linear_velocity == SPEED, since=t, timeout=10),
                             "fault_latch false: driving resumes when the detections return")

    def test_3b_latched_stop_needs_rearm(self):
        self.client.update_configuration({"fault_latch": True})
        self.arm()
        t_zero = self.stop_latency()
        self.pause.publish(Bool(data=False))
        t = time.monotonic()
        self.assertTrue(wait_until(lambda: len(self.centers.received_since(t)) >= 10, 30), "detections return")
        after = self.ulc.received_since(t_zero)
        self.assertGreater(len(after), 10)
        self.assertTrue(all(m.linear_velocity == 0.0 for m in after), "fault_latch: stays stopped until re-armed")
        self.arm()  # re-arm: drive_on false -> true clears the latch

    def test_4_drive_off_disables(self):
        self.arm()
        t = time.monotonic()
        self.client.update_configuration({"drive_on": False})
        self.assertTrue(self.disable.wait_first(lambda m: True, since=t, timeout=5), "Empty on vehicle/disable")
        zero = self.ulc.wait_first(lambda m: m.linear_velocity == 0.0, since=t, timeout=5)
        self.assertIsNotNone(zero)
        wait_until(lambda: len(self.ulc.received_since(zero[0])) >= 20, 10)
        after = self.ulc.received_since(zero[0])
        self.assertGreaterEqual(len(after), 20)
        self.assertTrue(all(m.linear_velocity == 0.0 for m in after), "speed 0 once drive_on is off")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_vehicle_controller", TestVehicleController, sys.argv)
