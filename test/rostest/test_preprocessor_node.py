#!/usr/bin/env python3
"""rostest: the preprocessor node on recorded frames (camera node playing test/data/synthetic_frames.bag).

Checks: output encoding, shape and stamp (each output stamp is a camera stamp, frame_id kept); a change
of crop_top_frac through dynamic_reconfigure.client changes the next output's height; an invalid
combination is rejected and the old config stays.
"""
import sys
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from sensor_msgs.msg import Image

from lane_following.ros.testing import Collector


class TestPreprocessorNode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_preprocessor_node")
        cls.raw = Collector("image_raw", Image)
        cls.out = Collector("lane/preprocessed", Image)
        cls.client = Client("preprocessor", timeout=30)

    def test_1_output_format_and_stamps(self):
        outs = self.out.wait_for(10, timeout=20)
        self.assertGreaterEqual(len(outs), 10)
        rospy.sleep(0.5)  # every output's input has surely been received by our raw collector too
        raw_stamps = {m.header.stamp for m in self.raw.snapshot()}
        raw0 = self.raw.snapshot()[0]
        top = round(0.45 * raw0.height)  # config/preprocessor.yaml's default crop (rostest keeps defaults)
        for m in outs[2:]:
            self.assertEqual(m.encoding, "mono8")
            self.assertEqual(m.width, raw0.width)
            self.assertEqual(m.height, raw0.height - top)
            self.assertEqual(m.step, m.width)
            self.assertEqual(len(m.data), m.height * m.width)
            self.assertEqual(m.header.frame_id, raw0.header.frame_id)
            self.assertIn(m.header.stamp, raw_stamps, "output stamp must be an input frame's stamp")
        # a white-line mask: mostly black, some white
        data = bytes(outs[-1].data)
        white = sum(1 for b in data[::7] if b == 255)
        self.assertGreater(white, 10)
        self.assertLess(white, len(data[::7]) // 2)

    def test_2_reconfigure_crop_changes_height(self):
        self.client.update_configuration({"crop_top_frac": 0.75})
        self.out.clear()
        outs = self.out.wait_for(5, timeout=10)
        h = outs[-1].height
        raw_h = self.raw.snapshot()[-1].height
        self.assertEqual(h, raw_h - round(0.75 * raw_h))

    def test_3_invalid_combination_is_rejected(self):
        before = self.client.get_configuration(timeout=10)
        result = self.client.update_configuration({"threshold_lower": 250, "threshold_upper": 100})
        self.assertEqual(result["threshold_lower"], before["threshold_lower"])
        self.assertEqual(result["threshold_upper"], before["threshold_upper"])
        self.out.clear()
        self.assertGreaterEqual(len(self.out.wait_for(3, timeout=10)), 3, "node keeps working")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_preprocessor_node", TestPreprocessorNode, sys.argv)
