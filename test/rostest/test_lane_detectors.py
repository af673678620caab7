#!/usr/bin/env python3
"""rostest: each classical detector node and birdseye_track on recorded frames (the test plays
test/data/synthetic_frames.bag on image_raw -> preprocessor -> one lane_detector per algorithm, in namespaces
named after the algorithm).

The test is the only image source, so every lane centre must carry the stamp of a frame it published.
Checks per algorithm: lane/center stamps are played frames' stamps; a lane centre found (not NO_LINES)
near the recorded ground truth; a malformed frame on the detector's input is dropped with a warning and
does not kill it; for kmeans a dynamic_reconfigure change of search_row_frac moves the look-ahead row cy
of every frame captured after the change; for birdseye_track (which takes the lane model's camera geometry)
a change of lookahead_frac moves the median look-ahead row, and with a camera_geometry (on ``~lane_model``)
whose ROI sees no ground its frames are rejected (no lane centre) until the camera is set back.
"""
import os
import sys
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import Image

from lane_following.frames import iter_frames
from lane_following.msg import LaneCenter
from lane_following.ros.testing import Collector, FramePlayer, wait_connected, wait_for_subscribers, wait_until

ALGORITHMS = ("largest_contour", "lsrl", "kmeans", "dbscan", "birdseye_track")
BAG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "synthetic_frames.bag")
NODES = ["/%s/lane_detector" % a for a in ALGORITHMS]
ROI_H, ROI_W = 264, 640  # 480-row frames less the cfg's default crop_top_frac 0.45 (216 rows)


class TestLaneDetectors(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_lane_detectors")
        cls.player = FramePlayer("/image_raw", [f.image for f in iter_frames([BAG])])
        cls.centers = {a: Collector("/%s/lane/center" % a, LaneCenter, queue_size=500) for a in ALGORITHMS}
        cls.log = Collector("/rosout", Log, queue_size=1000)  # rostest runs no rosout node: /rosout itself
        missing = wait_connected(cls.centers.values())
        assert not missing, "not connected: %s" % missing
        assert wait_until(lambda: cls.log.connected(publishers=NODES), 30), "/rosout of every detector connected"
        assert wait_for_subscribers(cls.player.pub, 1, timeout=30), "the preprocessor subscribes image_raw"
        # The preprocessor's connections to the four detectors: each answers a played frame.
        assert cls.player.play_until(lambda: all(cls._mine(a) for a in ALGORITHMS), timeout=60), \
            "every detector answers the played frames"

    @classmethod
    def _mine(cls, alg, after=None, pred=None):
        """Centres of ``alg`` for played frames (stamp after ``after`` when given)."""
        return [m for m in cls.centers[alg].snapshot()
                if m.header.frame_id == cls.player.frame_id and (after is None or m.header.stamp > after)
                and (pred is None or pred(m))]

    def _warned(self):
        return {m.name for m in self.log.snapshot() if m.name in NODES and m.level >= Log.WARN}

    def test_1_centers_with_matching_stamps(self):
        t0 = rospy.Time.now()
        self.assertTrue(self.player.play_until(lambda: all(len(self._mine(a, t0)) >= 10 for a in ALGORITHMS), 60))
        for alg in ALGORITHMS:
            msgs = self.centers[alg].snapshot()
            for m in msgs:  # the test is the only image source: every centre is one of its frames'
                self.assertEqual(m.header.frame_id, self.player.frame_id, alg)
                self.assertIn(m.header.stamp, self.player.stamps, "%s: stamp must be a played frame's" % alg)
                self.assertEqual(m.algorithm, alg)
            found = [m for m in msgs if m.status != LaneCenter.NO_LINES]
            self.assertGreater(len(found), 0.8 * len(msgs), "%s finds the lane on most frames" % alg)
            for m in found:
                self.assertEqual((m.width, m.height), (ROI_W, ROI_H))
                # The recorded lanes are centred or mildly offset: the centre stays in the middle half.
                self.assertLess(abs(m.offset), 0.5, "%s offset %.2f" % (alg, m.offset))

    def test_2_malformed_frame_does_not_kill(self):
        pub = rospy.Publisher("/lane/preprocessed", Image, queue_size=10)  # every detector listens here
        self.assertTrue(wait_for_subscribers(pub, n=len(ALGORITHMS), timeout=30), "all five detectors connected")
        for _ in range(5):
            pub.publish(Image(height=10, width=10, encoding="mono8", step=10, data=b"\x00" * 7))
            rospy.sleep(0.01)
        self.assertTrue(wait_until(lambda: self._warned() == set(NODES), 20),
                        "each detector reports the dropped frame (warnings from %s)" % sorted(self._warned()))
        t = rospy.Time.now()
        self.assertTrue(self.player.play_until(lambda: all(len(self._mine(a, t)) >= 3 for a in ALGORITHMS), 60),
                        "every detector keeps answering after the malformed frames")

    def test_3_reconfigure_moves_the_search_row(self):
        client = Client("/kmeans/lane_detector", timeout=30)
        before = client.get_configuration(timeout=10)
        self.addCleanup(client.update_configuration, {"search_row_frac": before["search_row_frac"],
                                                      "alt_bands": before["alt_bands"]})
        # The search row alone: with alternate bands a frame without two lines at the row reports another row.
        client.update_configuration({"alt_bands": 0})
        for frac in (0.3, 0.8):
            client.update_configuration({"search_row_frac": frac})
            t = rospy.Time.now()  # frames captured from now on are detected with the new value

            def found(after=t):
                return self._mine("kmeans", after, lambda c: c.status != LaneCenter.NO_LINES)

            self.assertTrue(self.player.play_until(lambda: len(found()) >= 3, 30))
            for m in found():
                self.assertAlmostEqual(m.cy, frac * (ROI_H - 1), delta=6.0)

    def test_4_birdseye_track_reconfigure(self):
        client = Client("/birdseye_track/lane_detector", timeout=30)
        before = client.get_configuration(timeout=10)
        self.addCleanup(client.update_configuration, {"lookahead_frac": before["lookahead_frac"]})
        means = {}
        for frac in (0.3, 0.8):
            client.update_configuration({"lookahead_frac": frac})
            t = rospy.Time.now()

            def found(after=t):
                return self._mine("birdseye_track", after, lambda c: c.status != LaneCenter.NO_LINES)

            self.assertTrue(self.player.play_until(lambda: len(found()) >= 5, 30))
            row = frac * (ROI_H - 1)
            for m in found():
                # The row asked for, or the nearest row of the stretch the lines cover (their segments' rows).
                ys = list(m.lines[1::2])
                self.assertTrue(abs(m.cy - row) < 0.5 or min(ys) - 1.0 <= m.cy <= max(ys) + 1.0, (frac, m.cy, ys))
                if not min(ys) - 1.0 <= row <= max(ys) + 1.0:
                    self.assertNotAlmostEqual(m.cy, row, delta=0.5)
            means[frac] = sum(m.cy for m in found()) / len(found())
        self.assertGreater(means[0.8], means[0.3] + 5.0, means)

    def test_5_birdseye_track_takes_the_lane_model_camera(self):
        lm = Client("/birdseye_track/lane_detector/lane_model", timeout=30)
        before = lm.get_configuration(timeout=10)
        self.addCleanup(lm.update_configuration, {"camera_pitch_deg": before["camera_pitch_deg"]})
        # Pitched up 30 deg: no ROI row sees the ground; every frame is rejected with a warning, none answered.
        lm.update_configuration({"camera_pitch_deg": -30.0})
        t = rospy.Time.now()
        self.player.play_until(lambda: False, 3)
        self.assertEqual(self._mine("birdseye_track", t), [], "no lane centre from a camera that sees no ground")
        lm.update_configuration({"camera_pitch_deg": before["camera_pitch_deg"]})
        t = rospy.Time.now()
        self.assertTrue(self.player.play_until(
            lambda: len(self._mine("birdseye_track", t, lambda c: c.status != LaneCenter.NO_LINES)) >= 3, 30),
            "the node answers again with its camera back")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_lane_detectors", TestLaneDetectors, sys.argv)
