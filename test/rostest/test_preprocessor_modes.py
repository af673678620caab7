#!/usr/bin/env python3
"""rostest: every ``preprocessor_mode`` of the preprocessor node on recorded frames (test/data/synthetic_frames.bag).

For each mode the test switches the node with dynamic_reconfigure, publishes frames one at a time with fresh
stamps (after the reconfigure reply, so every one is processed with the new mode) and checks each output
(found by its stamp) byte for byte against the ROS-free core run on the same frame with the node's reported
configuration, plus the shape each mode must have (the ROI, the ROI, the ROI, the whole frame).
"""
import os
import sys
import unittest

import numpy as np
import rospy
import rostest
from dynamic_reconfigure.client import Client
from sensor_msgs.msg import Image

from lane_following.frames import iter_frames
from lane_following.preprocess import PREPROCESSOR_MODES, PreprocessConfig, Preprocessor
from lane_following.ros.testing import Collector, FramePlayer, wait_connected, wait_for_subscribers

BAG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "synthetic_frames.bag")
FRAMES_PER_MODE = 4


class TestPreprocessorModes(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_preprocessor_modes")
        cls.frames = [f.image for f in iter_frames([BAG])][:FRAMES_PER_MODE]
        cls.player = FramePlayer("image_raw", cls.frames, frame_id="modes_player")
        cls.out = Collector("lane/preprocessed", Image, queue_size=200)
        cls.client = Client("preprocessor", timeout=30)
        assert not wait_connected([cls.out]), "lane/preprocessed connected"
        assert wait_for_subscribers(cls.player.pub, 1, timeout=30), "the preprocessor subscribes image_raw"

    def _run_mode(self, mode):
        reply = self.client.update_configuration({"preprocessor_mode": mode})
        self.assertEqual(reply["preprocessor_mode"], mode)
        known = {k: reply[k] for k in PreprocessConfig.field_names() if k in reply}
        core = Preprocessor(PreprocessConfig.from_mapping(known))
        self.assertEqual(core.config.preprocessor_mode, mode)
        for i, frame in enumerate(self.frames):
            # the player cycles through its frames in order, len(frames) per mode: frame i is the i-th sent here
            stamp = self.player.publish_one()
            got = self.out.wait_for(1, timeout=30, pred=lambda m, s=stamp: m.header.stamp == s)
            self.assertEqual(len(got), 1, "%s: no output for frame %d" % (mode, i))
            msg = got[0]
            self.assertEqual(msg.encoding, "mono8")
            image = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width)
            want = core.process(frame).image
            self.assertEqual(image.shape, want.shape, mode)
            self.assertTrue(np.array_equal(image, want), "%s: frame %d differs from the core's output" % (mode, i))
            h, w = frame.shape[:2]
            if mode == "passthrough":
                self.assertEqual(image.shape, (h, w))
            else:
                self.assertEqual(image.shape, (h - int(round(core.config.crop_top_frac * h)), w))
        return image

    def test_each_mode_on_recorded_frames(self):
        self.addCleanup(self.client.update_configuration, {"preprocessor_mode": "generic"})
        last = {}
        for mode in PREPROCESSOR_MODES:
            last[mode] = self._run_mode(mode)
        # the modes really differ: a mask (0/255) in generic, grey levels in crop_only / passthrough
        self.assertTrue(set(np.unique(last["generic"])) <= {0, 255})
        self.assertGreater(len(np.unique(last["crop_only"])), 10)
        self.assertFalse(np.array_equal(last["generic"], last["easy_birdseye"]))


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_preprocessor_modes", TestPreprocessorModes, sys.argv)
