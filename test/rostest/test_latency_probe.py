#!/usr/bin/env python3
"""rostest: latency_probe's black-box step response through preprocessor -> lane_detector (dbscan) ->
vehicle_controller measures every step, with sane numbers, and reads each node's CPU use."""
import json
import sys
import unittest

import rospy
import rostest
from std_msgs.msg import String

from lane_following.ros.testing import Collector


class TestLatencyProbe(unittest.TestCase):
    def test_step_response_is_measured(self):
        rospy.init_node("test_latency_probe")
        results = Collector("latency_probe/result", String)
        msgs = results.wait_for(1, timeout=100)
        self.assertTrue(msgs, "latency_probe published its result")
        r = json.loads(msgs[-1].data)
        self.assertNotIn("error", r, r.get("error"))
        self.assertEqual(r["mode"], "step")
        self.assertEqual(r["algorithm"], "dbscan")
        self.assertEqual(r["steps"], 4)
        self.assertEqual(r["responded"], 4, "every step changed the steering sign: %s" % r["step_ms_each"])
        each = r["step_ms_each"]
        # A response needs at least one frame through three nodes (> 0.5 ms) and on any machine well under 1 s.
        self.assertTrue(all(0.5 < v < 1000.0 for v in each), each)
        s = r["step_ms"]
        self.assertLessEqual(s["p50"], s["max"])
        self.assertAlmostEqual(s["max"], max(each), places=2)
        # The lane centre moves before the steering does: frame -> LaneCenter is part of frame -> SteeringCmd
        # (the probe's two subscriber threads may be scheduled in either order: a few ms of slack).
        self.assertGreaterEqual(r["frame_to_lane_center_ms"]["n"], 2)
        self.assertLessEqual(r["frame_to_lane_center_ms"]["p50"], s["p50"] + 5.0)
        cpu = r["cpu_percent"]
        self.assertEqual(set(cpu), {"preprocessor", "lane_detector", "vehicle_controller"})
        self.assertTrue(all(0.0 <= v <= 100.0 * 64 for v in cpu.values()), cpu)
        self.assertGreater(cpu["lane_detector"], 0.0, "the detector worked during the steps")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_latency_probe", TestLatencyProbe, sys.argv)
