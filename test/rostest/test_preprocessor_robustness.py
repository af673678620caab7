#!/usr/bin/env python3
"""rostest: a burst of malformed images does not kill the preprocessor: each is dropped with a warning and
nothing is published for it, and good frames keep flowing with their header (stamp, frame_id) unchanged."""
import sys
import unittest

import numpy as np
import rospy
import rostest
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import Image

from lane_following.ros.testing import Collector, wait_connected, wait_for_subscribers, wait_until

NODE = "/preprocessor"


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
        log = Collector("/rosout", Log, queue_size=1000)
        pub = rospy.Publisher("image_raw", Image, queue_size=100)
        self.assertFalse(wait_connected([out]), "lane/preprocessed connected")
        self.assertTrue(wait_until(lambda: log.connected(publishers=[NODE]), 30), "the preprocessor's /rosout")
        self.assertTrue(wait_for_subscribers(pub, timeout=30))
        for _ in range(20):
            for m in malformed():
                pub.publish(m)
                rospy.sleep(0.005)
        self.assertTrue(log.wait_for(1, timeout=20, pred=lambda m: m.name == NODE and m.level >= Log.WARN),
                        "the preprocessor reports dropped frames")
        seq = [0]

        def feed_until_five():
            if len(out.snapshot()) >= 5 or seq[0] > 300:
                return len(out.snapshot()) >= 5
            pub.publish(good_frame(seq[0]))
            seq[0] += 1
            rospy.sleep(0.05)
            return False

        self.assertTrue(wait_until(feed_until_five, 30, step=0.0), "good frames must keep flowing after the burst")
        for m in out.snapshot():  # connected before the burst: every output is a good frame's
            self.assertEqual(m.header.frame_id, "cam_test", "malformed frames must be dropped, not published")
            self.assertEqual(m.header.stamp.nsecs, 500)
            self.assertGreaterEqual(m.header.stamp.secs, 1000)
            self.assertEqual(m.encoding, "mono8")
            self.assertEqual((m.height, m.width), (480 - round(0.45 * 480), 640))  # the cfg's default crop


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_preprocessor_robustness", TestRobustness, sys.argv)
