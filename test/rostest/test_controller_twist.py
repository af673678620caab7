#!/usr/bin/env python3
"""rostest: vehicle_controller in twist mode publishes cmd_vel: linear.x = speed, angular.z < 0 for a lane
centre right of the image centre (fake_lane_center); speed 0 only before the first lane centre."""
import sys
import unittest

import rospy
import rostest
from geometry_msgs.msg import Twist

from lane_following.ros.testing import Collector, wait_connected


class TestTwist(unittest.TestCase):
    def test_cmd_vel(self):
        rospy.init_node("test_controller_twist")
        out = Collector("cmd_vel", Twist, queue_size=2000)
        self.assertFalse(wait_connected([out]), "cmd_vel connected")
        driving = out.wait_for(30, timeout=30, pred=lambda m: m.linear.x == 1.0)
        self.assertGreaterEqual(len(driving), 30, "drives at the set speed")
        turning = out.wait_for(1, timeout=10, pred=lambda m: m.linear.x == 1.0 and m.angular.z < -0.01)
        self.assertTrue(turning, "centre right of image -> turn right (< 0), after the rate-limited ramp")
        for m in out.snapshot():
            self.assertLessEqual(m.angular.z, 0.0, "never turns left")
        msgs = out.snapshot()
        driving = [m for m in msgs if m.linear.x == 1.0]
        first = msgs.index(driving[0])
        self.assertTrue(all(m.linear.x == 0.0 for m in msgs[:first]), "before driving: speed 0 (no input yet)")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_controller_twist", TestTwist, sys.argv)
