#!/usr/bin/env python3
"""rostest: vehicle_controller in twist mode publishes cmd_vel: linear.x = speed, angular.z < 0 for a lane
centre right of the image centre."""
import sys
import unittest

import rospy
import rostest
from geometry_msgs.msg import Twist

from lane_following.ros.testing import Collector


class TestTwist(unittest.TestCase):
    def test_cmd_vel(self):
        rospy.init_node("test_controller_twist")
        out = Collector("cmd_vel", Twist, queue_size=200)
        msgs = out.wait_for(30, timeout=15)
        self.assertGreaterEqual(len(msgs), 30)
        last = msgs[-1]
        self.assertAlmostEqual(last.linear.x, 1.0, places=5)
        self.assertLess(last.angular.z, -0.01)


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_controller_twist", TestTwist, sys.argv)
