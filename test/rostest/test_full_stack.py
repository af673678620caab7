#!/usr/bin/env python3
"""rostest: the whole stack in the simulator (simulator -> preprocessor -> lane_detector -> vehicle_controller
-> simulator) drives along the lane for a few seconds: it moves, it stays in its lane, the DBW stays engaged."""
import sys
import unittest

import rospy
import rostest
from std_msgs.msg import Bool

from lane_following.msg import LaneCenter, SimTruth
from lane_following.ros.testing import Collector, wait_connected


class TestFullStack(unittest.TestCase):
    def test_drives_along_the_lane(self):
        rospy.init_node("test_full_stack")
        truth = Collector("sim/truth", SimTruth, queue_size=1000)
        centers = Collector("lane/center", LaneCenter, queue_size=1000)
        enabled = Collector("vehicle/dbw_enabled", Bool)
        self.assertFalse(wait_connected([truth, centers, enabled], timeout=60), "topics connected")
        first = truth.wait_for(1, timeout=60)
        self.assertTrue(first, "simulator publishes its ground truth")
        d0 = first[0].distance
        # wait until the car has covered 10 m (about 6 s at 2 m/s after the start-up; in synchronous mode the
        # simulation slows down with the machine's load, hence the generous wall-clock timeout)
        msgs = truth.wait_for(1, timeout=300, pred=lambda m: m.distance - d0 > 10.0)
        moved = truth.snapshot()[-1].distance - d0
        self.assertTrue(msgs, "the vehicle moves along the lane (distance %.1f m)" % moved)
        last = truth.snapshot()[-1]
        dep = next((m for m in truth.snapshot() if m.departures > 0), None)
        self.assertTrue(dep is None, "no lane departure (first at %.1f m, cte %.2f m)"
                          % ((dep.distance - d0, dep.cte) if dep else (0.0, 0.0)))
        self.assertLess(max(abs(m.cte) for m in truth.snapshot()), 1.0)
        self.assertGreater(last.speed, 1.0)
        self.assertTrue(enabled.snapshot() and enabled.snapshot()[-1].data, "DBW engaged")
        found = [m for m in centers.snapshot() if m.status != LaneCenter.NO_LINES]
        self.assertGreater(len(found), 0.8 * max(1, len(centers.snapshot())))


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_full_stack", TestFullStack, sys.argv)
