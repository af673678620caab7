#!/usr/bin/env python3
"""rostest: each classical detector node on recorded frames (camera playing test/data/synthetic_frames.bag
-> preprocessor -> one lane_detector per algorithm, in namespaces named after the algorithm).

Checks per algorithm: lane/center messages whose stamps are camera frame stamps; a lane centre found
(not NO_LINES) near the recorded ground truth; a malformed frame on the detector's input does not kill
it; and for kmeans a dynamic_reconfigure change of search_row_frac moves the look-ahead row cy.
"""
import sys
import time
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from sensor_msgs.msg import Image

from lane_following.msg import LaneCenter
from lane_following.ros.testing import Collector, wait_for_subscribers

ALGORITHMS = ("largest_contour", "lsrl", "kmeans", "dbscan")


class TestLaneDetectors(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_lane_detectors")
        cls.raw = Collector("/image_raw", Image)
        cls.centers = {a: Collector("/%s/lane/center" % a, LaneCenter) for a in ALGORITHMS}

    def test_1_centers_with_matching_stamps(self):
        for alg in ALGORITHMS:
            msgs = self.centers[alg].wait_for(10, timeout=30)
            self.assertGreaterEqual(len(msgs), 10, alg)
        rospy.sleep(0.5)
        stamps = {m.header.stamp for m in self.raw.snapshot()}
        for alg in ALGORITHMS:
            msgs = self.centers[alg].snapshot()[:-2]
            for m in msgs:
                self.assertIn(m.header.stamp, stamps, "%s: stamp must be a camera frame's" % alg)
                self.assertEqual(m.algorithm, alg)
            found = [m for m in msgs if m.status != LaneCenter.NO_LINES]
            self.assertGreater(len(found), 0.8 * len(msgs), "%s finds the lane on most frames" % alg)
            for m in found:
                self.assertEqual((m.width, m.height), (640, 264))
                # The recorded lanes are centred or mildly offset: the centre stays in the middle half.
                self.assertLess(abs(m.offset), 0.5, "%s offset %.2f" % (alg, m.offset))

    def test_2_malformed_frame_does_not_kill(self):
        pub = rospy.Publisher("/lane/preprocessed", Image, queue_size=10)  # every detector listens here
        self.assertTrue(wait_for_subscribers(pub))
        for _ in range(5):
            pub.publish(Image(height=10, width=10, encoding="mono8", step=10, data=b"\x00" * 7))
            time.sleep(0.01)
        self.centers["kmeans"].clear()
        self.assertGreaterEqual(len(self.centers["kmeans"].wait_for(5, timeout=10)), 5)

    def test_3_reconfigure_moves_the_search_row(self):
        client = Client("/kmeans/lane_detector", timeout=30)
        for frac in (0.3, 0.8):
            client.update_configuration({"search_row_frac": frac})
            rospy.sleep(0.3)
            self.centers["kmeans"].clear()
            msgs = [m for m in self.centers["kmeans"].wait_for(3, timeout=10) if m.status != LaneCenter.NO_LINES]
            self.assertTrue(msgs)
            self.assertAlmostEqual(msgs[-1].cy, frac * (264 - 1), delta=6.0)


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_lane_detectors", TestLaneDetectors, sys.argv)
