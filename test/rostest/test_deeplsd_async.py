#!/usr/bin/env python3
"""rostest: the asynchronous DeepLSD lane_detector keeps publishing at its fixed rate while inference is slow,
and marks the estimate stale once the frames stop (so the controller stops).

The test feeds lane/roi_gray itself: grayscale ROIs of synthetic road frames (our own generator) at 5 Hz,
far slower than the 30 Hz publish rate, then stops.
"""
import sys
import time
import unittest

import cv2
import rospy
import rostest
from sensor_msgs.msg import Image

from lane_following.msg import LaneCenter
from lane_following.ros.common import image_msg
from lane_following.ros.testing import Collector, wait_for_subscribers
from lane_following.synth import RoadScene, render_road


class TestDeepLsdAsync(unittest.TestCase):
    def test_async_publishing_and_staleness(self):
        rospy.init_node("test_deeplsd_async")
        out = Collector("lane/center", LaneCenter, queue_size=1000)
        pub = rospy.Publisher("lane/roi_gray", Image, queue_size=1)
        self.assertTrue(wait_for_subscribers(pub, timeout=60))
        gray = cv2.cvtColor(render_road(RoadScene(seed=1)).image, cv2.COLOR_BGR2GRAY)[216:, :]
        t_end = time.monotonic() + 4.0
        stamps = set()
        while time.monotonic() < t_end:
            m = image_msg(gray, "mono8")
            m.header.stamp = rospy.Time.now()
            stamps.add(m.header.stamp)
            pub.publish(m)
            time.sleep(0.2)
        msgs = [m for m in out.snapshot() if m.header.stamp in stamps]
        self.assertGreater(len(msgs), 40, "about 30 Hz of estimates for 5 Hz of frames (got %d)" % len(msgs))
        self.assertTrue(any(m.status == LaneCenter.TWO_LINES for m in msgs))
        self.assertLess(len({m.header.stamp for m in msgs}), len(msgs), "the latest estimate is re-published")
        self.assertFalse(msgs[-1].stale)
        out.clear()
        time.sleep(1.5)  # frames stopped: stale_s (0.5 s) passes
        after = out.snapshot()
        self.assertGreater(len(after), 20, "keeps publishing without frames")
        self.assertTrue(after[-1].stale, "an old estimate is marked stale")
        self.assertGreater(after[-1].age, 0.5)


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_deeplsd_async", TestDeepLsdAsync, sys.argv)
