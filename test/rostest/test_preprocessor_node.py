#!/usr/bin/env python3
"""rostest: the preprocessor node on the camera node's frames (a folder our generator wrote) and, where stamps
are checked, on the test's own recorded frames (test/data/synthetic_frames.bag, with a frame_id of their own).

Checks: output encoding, shape and header (each output of a test frame carries that frame's stamp and
frame_id); a change of crop_top_frac through dynamic_reconfigure.client changes the height of every frame
captured after the change; an invalid combination is rejected, the old config stays and frames keep flowing.
"""
import os
import sys
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from sensor_msgs.msg import Image

from lane_following.frames import iter_frames
from lane_following.ros.testing import Collector, FramePlayer, wait_connected, wait_for_subscribers

BAG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "synthetic_frames.bag")
CAMERA_FRAME_ID = "test_camera"  # preprocessor_pipeline.test's camera


class TestPreprocessorNode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_preprocessor_node")
        frames = [f.image for f in iter_frames([BAG])]
        cls.frame_h, cls.frame_w = frames[0].shape[:2]
        cls.player = FramePlayer("image_raw", frames)
        cls.out = Collector("lane/preprocessed", Image, queue_size=500)
        cls.client = Client("preprocessor", timeout=30)
        assert not wait_connected([cls.out]), "lane/preprocessed connected"
        assert wait_for_subscribers(cls.player.pub, 1, timeout=30), "the preprocessor subscribes image_raw"

    def _after(self, t, frame_id):
        return [m for m in self.out.snapshot() if m.header.frame_id == frame_id and m.header.stamp > t]

    def _camera_after(self, t, n):
        """Wait for ``n`` outputs of camera frames captured after ``t``; all such outputs."""
        return self.out.wait_for(n, timeout=20, pred=lambda m: m.header.frame_id == CAMERA_FRAME_ID
                                 and m.header.stamp > t)

    def test_1_output_format_and_stamps(self):
        crop = self.client.get_configuration(timeout=10)["crop_top_frac"]
        t0 = rospy.Time.now()
        self.assertTrue(self.player.play_until(lambda: len(self._after(t0, self.player.frame_id)) >= 10, 60))
        outs = [m for m in self.out.snapshot() if m.header.frame_id == self.player.frame_id]
        top = round(crop * self.frame_h)
        for m in outs:
            self.assertIn(m.header.stamp, self.player.stamps, "output stamp must be an input frame's stamp")
            self.assertEqual(m.encoding, "mono8")
            self.assertEqual(m.width, self.frame_w)
            self.assertEqual(m.height, self.frame_h - top)
            self.assertEqual(m.step, m.width)
            self.assertEqual(len(m.data), m.height * m.width)
        # a white-line mask: mostly black, some white
        data = bytes(outs[-1].data)
        white = sum(1 for b in data[::7] if b == 255)
        self.assertGreater(white, 10)
        self.assertLess(white, len(data[::7]) // 2)

    def test_2_reconfigure_crop_changes_height(self):
        before = self.client.get_configuration(timeout=10)
        self.addCleanup(self.client.update_configuration, {"crop_top_frac": before["crop_top_frac"]})
        for crop in (0.75, 0.3):
            self.client.update_configuration({"crop_top_frac": crop})
            outs = self._camera_after(rospy.Time.now(), 3)  # captured from now on: cropped with the new value
            self.assertGreaterEqual(len(outs), 3)
            for m in outs:
                self.assertEqual(m.height, self.frame_h - round(crop * self.frame_h))

    def test_3_invalid_combination_is_rejected(self):
        before = self.client.get_configuration(timeout=10)
        result = self.client.update_configuration({"threshold_lower": 250, "threshold_upper": 100})
        self.assertEqual(result["threshold_lower"], before["threshold_lower"])
        self.assertEqual(result["threshold_upper"], before["threshold_upper"])
        outs = self._camera_after(rospy.Time.now(), 3)
        self.assertGreaterEqual(len(outs), 3, "node keeps working")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_preprocessor_node", TestPreprocessorNode, sys.argv)
