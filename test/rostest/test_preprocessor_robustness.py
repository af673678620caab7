#!/usr/bin/env python3
"""rostest: a burst of malformed images does not kill the preprocessor, and good frames keep flowing
with their header (stamp, frame_id) unchanged."""
import sys
import time
import unittest

import numpy as np
import rospy
import rostest
from sensor_msgs.msg import Image

from lane_following.ros.testing import Collector, wait_for_subscribers


def good_frame(seq):
    img = np.zeros((480, 640, 3), np.uint8)
    img[:, 300:310] = 255  # a white stripe survives thresholding
    msg = Image(height=480, width=640, encoding="bgr8", is_bigendian=0, step=640 * 3, data=img.tobytes())
    msg.header.stamp = rospy.Time(1000 + seq, 500)
    msg.header.frame_id = "cam_test"
    return msg


def malformed():
    yield Image(height=480, width=640, encoding="bgr8", step=640 * 3, data=b"\x00" * 100)  # short data
    yield Image(height=480, width=640, encoding="bgr8", step=100, data=b"\x00" * 48000)  # step too small
    yield Image(height=4, width=4, encoding="yuv422_weird", step=8, data=b"\x00" * 32)  # unknown encoding
    yield Image(height=0, width=0, encoding="mono8", step=0, data=b"")  # empty
    yield Image(height=2, width=2, encoding="mono8", step=2, data=b"\x00" * 4)  # too small for the ROI


class TestRobustness(unittest.TestCase):
    def test_malformed_burst_then_good_frames(self):
        rospy.init_node("test_preprocessor_robustness")
        out = Collector("lane/preprocessed", Image)
        pub = rospy.Publisher("image_raw", Image, queue_size=100)
        self.assertTrue(wait_for_subscribers(pub))
        time.sleep(0.5)
        for _ in range(20):
            for m in malformed():
                pub.publish(m)
                time.sleep(0.005)
        time.sleep(0.5)
        self.assertEqual(out.snapshot(), [], "malformed frames must be dropped, not published")
        for seq in range(10):
            pub.publish(good_frame(seq))
            time.sleep(0.05)
        outs = out.wait_for(5, timeout=10)
        self.assertGreaterEqual(len(outs), 5, "good frames must keep flowing after the burst")
        for m in outs:
            self.assertEqual(m.header.frame_id, "cam_test")
            self.assertEqual(m.header.stamp.nsecs, 500)
            self.assertGreaterEqual(m.header.stamp.secs, 1000)
            self.assertEqual(m.encoding, "mono8")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_preprocessor_robustness", TestRobustness, sys.argv)
