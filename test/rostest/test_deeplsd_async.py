#!/usr/bin/env python3
"""rostest: the asynchronous DeepLSD lane_detector keeps publishing at its fixed rate while inference is slow,
starts at most inference_rate_hz inferences a second, and marks the estimate stale once the frames stop (so
the controller stops).

The test feeds lane/roi_gray itself: grayscale ROIs of synthetic road frames (our own generator) at 5 Hz,
far slower than the 30 Hz publish rate and faster than the .test's 2 Hz inference cap, then stops.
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
from lane_following.ros.testing import Collector, wait_connected, wait_for_subscribers, wait_until
from lane_following.synth import RoadScene, render_road


class TestDeepLsdAsync(unittest.TestCase):
    def test_async_publishing_and_staleness(self):
        rospy.init_node("test_deeplsd_async")
        out = Collector("lane/center", LaneCenter, queue_size=1000)
        pub = rospy.Publisher("lane/roi_gray", Image, queue_size=1)
        self.assertFalse(wait_connected([out], timeout=60), "lane/center connected")
        self.assertTrue(wait_for_subscribers(pub, timeout=60))
        gray = cv2.cvtColor(render_road(RoadScene(seed=1)).image, cv2.COLOR_BGR2GRAY)[216:, :]
        stamps = set()

        def mine():
            return [m for m in out.snapshot() if m.header.stamp in stamps]

        # Frames at 5 Hz until 60 estimates of 3 of them came back (the first inference on a loaded machine is slow).
        t_first = time.monotonic()
        deadline = t_first + 90.0
        while (len(mine()) < 60 or len({m.header.stamp for m in mine()}) < 3) and time.monotonic() < deadline:
            m = image_msg(gray, "mono8")
            m.header.stamp = rospy.Time.now()
            stamps.add(m.header.stamp)
            pub.publish(m)
            time.sleep(0.2)
        t_stop = time.monotonic()
        msgs = mine()
        self.assertGreaterEqual(len(msgs), 60, "estimates of the test's frames")
        self.assertTrue(any(m.status == LaneCenter.TWO_LINES for m in msgs))
        # 30 Hz of estimates for 5 Hz of frames: each estimate is re-published until the next one is ready.
        inferred = len({m.header.stamp for m in msgs})
        self.assertGreaterEqual(inferred, 3, "estimates of several frames")
        self.assertGreaterEqual(len(msgs), 2 * inferred, "re-published at its rate")
        # The cap: inferences start at least 0.5 s apart, all after the first frame was sent (a loaded machine
        # only makes them fewer; without the cap the worker takes about every 5 Hz frame).
        self.assertLessEqual(inferred, int(2.0 * (t_stop - t_first)) + 1, "at most inference_rate_hz")
        self.assertTrue(any(not m.stale for m in msgs), "fresh estimates are not marked stale")
        after = out.wait_for(1, timeout=30, pred=lambda m: m.stale)  # frames stopped: stale_s passes
        self.assertTrue(after, "an old estimate is marked stale")
        self.assertGreater(after[-1].age, 1.0, "stale past the .test's stale_s")
        self.assertTrue(wait_until(lambda: len(out.received_since(t_stop)) >= 20, 30),
                        "keeps publishing without frames")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_deeplsd_async", TestDeepLsdAsync, sys.argv)
