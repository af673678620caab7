#!/usr/bin/env python3
"""rostest: the simulator node. Enable + a straight SteeringCmd + a UlcCmd at 50 Hz moves the car along the
lane; the DBW reports engaged; when the commands stop it disengages after its 100 ms timeout."""
import sys
import time
import unittest

import rospy
import rostest
from std_msgs.msg import Bool, Empty

from lane_following.msg import SimTruth, SteeringCmd, SteeringReport, UlcCmd
from lane_following.ros.testing import Collector, wait_connected, wait_for_subscribers


class TestSimulatorNode(unittest.TestCase):
    def test_straight_drive_then_timeout(self):
        rospy.init_node("test_simulator_node")
        truth = Collector("sim/truth", SimTruth, queue_size=1000)
        enabled = Collector("vehicle/dbw_enabled", Bool)
        report = Collector("vehicle/steering_report", SteeringReport, queue_size=1000)
        pub_en = rospy.Publisher("vehicle/enable", Empty, queue_size=1)
        pub_st = rospy.Publisher("vehicle/steering_cmd", SteeringCmd, queue_size=1)
        pub_ulc = rospy.Publisher("vehicle/ulc_cmd", UlcCmd, queue_size=1)
        self.assertFalse(wait_connected([truth, enabled, report], timeout=60), "the simulator's topics connected")
        for p in (pub_en, pub_st, pub_ulc):
            self.assertTrue(wait_for_subscribers(p, timeout=30))
        self.assertTrue(truth.wait_for(1, timeout=30))
        d0 = truth.snapshot()[-1].distance
        pub_en.publish(Empty())
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            pub_st.publish(SteeringCmd(steering_wheel_angle_cmd=0.0, enable=True, cmd_type=SteeringCmd.CMD_ANGLE))
            pub_ulc.publish(UlcCmd(linear_velocity=2.0, enable_pedals=True, pedals_mode=UlcCmd.SPEED_MODE))
            time.sleep(0.01)  # 100 Hz: a scheduling hiccup of a loaded machine stays far from the 100 ms timeout
        last = truth.snapshot()[-1]
        self.assertGreater(last.distance - d0, 1.0, "moved along the lane")
        self.assertGreater(last.s, 0.5)
        self.assertTrue(enabled.snapshot()[-1].data, "engaged while commanded")
        self.assertTrue(report.snapshot()[-1].enabled)
        time.sleep(0.5)  # no commands: the DBW times out after 100 ms
        self.assertFalse(enabled.snapshot()[-1].data, "disengaged after the command timeout")
        self.assertTrue(report.snapshot()[-1].timeout)


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_simulator_node", TestSimulatorNode, sys.argv)
