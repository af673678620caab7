#!/usr/bin/env python3
"""rostest: the fused ``lane_pipeline`` node (preprocessor + detector in one process, ``fused:=true``) against
the two-node pipeline on the same recorded frames (test/data/synthetic_frames.bag, played by this test on
/image_raw).

Checks: every fused lane centre carries a played frame's stamp and equals the two-node pipeline's centre for
that frame (same cfg defaults, so the same mask and the same detector state); ``lane/preprocessed`` is still
there for a subscriber and equals the preprocessor node's mask; the preprocessor's cfg server is at
``/fused/preprocessor`` and a change there (crop_top_frac) changes the ROI the fused detector sees; a malformed
camera frame is dropped with a warning and the node keeps answering; ``~cpu_stages`` gives the CPU split
between the components while subscribed (cumulative, within the wall time it covers).
"""
import json
import os
import sys
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import Image
from std_msgs.msg import String

from lane_following.frames import iter_frames
from lane_following.msg import LaneCenter
from lane_following.ros.testing import Collector, FramePlayer, wait_connected, wait_for_subscribers, wait_until

BAG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data", "synthetic_frames.bag")
FUSED = "/fused/lane_detector"
ROI_H = 264  # 480-row frames less the cfg's default crop_top_frac 0.45


def _key(m):
    return (m.header.stamp.secs, m.header.stamp.nsecs)


class TestLanePipeline(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_lane_pipeline")
        cls.player = FramePlayer("/image_raw", [f.image for f in iter_frames([BAG])])
        cls.fused = Collector("/fused/lane/center", LaneCenter, queue_size=2000)
        cls.nodes = Collector("/nodes/lane/center", LaneCenter, queue_size=2000)
        cls.log = Collector("/rosout", Log, queue_size=1000)
        missing = wait_connected([cls.fused, cls.nodes])
        assert not missing, "not connected: %s" % missing
        assert wait_until(lambda: cls.log.connected(publishers=[FUSED]), 30), "/rosout of the fused node connected"
        # Both preprocessors (the fused node and /nodes/preprocessor) subscribe the camera.
        assert wait_for_subscribers(cls.player.pub, 2, timeout=30), "both pipelines subscribe image_raw"
        assert cls.player.play_until(lambda: cls._mine(cls.fused) and cls._mine(cls.nodes), timeout=60), \
            "both pipelines answer the played frames"

    @classmethod
    def _mine(cls, collector, after=None):
        return [m for m in collector.snapshot()
                if m.header.frame_id == cls.player.frame_id and (after is None or m.header.stamp > after)]

    def test_1_same_centres_as_the_two_nodes(self):
        t0 = rospy.Time.now()
        self.assertTrue(self.player.play_until(lambda: len(self._mine(self.fused, t0)) >= 30, 60))
        rospy.sleep(1.0)  # the two-node pipeline's answers to the last frames
        fused = {_key(m): m for m in self._mine(self.fused, t0)}
        nodes = {_key(m): m for m in self._mine(self.nodes, t0)}
        for m in fused.values():
            self.assertIn(m.header.stamp, self.player.stamps, "a fused centre carries a played frame's stamp")
            self.assertEqual(m.algorithm, "dbscan")
        both = sorted(set(fused) & set(nodes))
        # queue_size 1 may drop different frames in the two pipelines on a loaded machine; most are in both.
        self.assertGreater(len(both), 0.5 * len(fused), (len(both), len(fused), len(nodes)))
        found = 0
        for k in both:
            a, b = fused[k], nodes[k]
            self.assertEqual((a.status, a.width, a.height), (b.status, b.width, b.height), k)
            self.assertAlmostEqual(a.cx, b.cx, places=3, msg=str(k))
            self.assertAlmostEqual(a.cy, b.cy, places=3, msg=str(k))
            found += a.status != LaneCenter.NO_LINES
        self.assertGreater(found, 0.8 * len(both), "the lane is found on most frames")

    def test_2_mask_published_for_a_subscriber(self):
        fused = Collector("/fused/lane/preprocessed", Image, queue_size=200)
        nodes = Collector("/nodes/lane/preprocessed", Image, queue_size=200)
        self.assertEqual(wait_connected([fused, nodes]), [])
        t0 = rospy.Time.now()

        def pairs():
            a = {_key(m): m for m in fused.snapshot() if m.header.stamp > t0}
            b = {_key(m): m for m in nodes.snapshot() if m.header.stamp > t0}
            return [(a[k], b[k]) for k in sorted(set(a) & set(b))]

        self.assertTrue(self.player.play_until(lambda: len(pairs()) >= 3, 60), "the fused node publishes its mask")
        for a, b in pairs():
            self.assertEqual((a.height, a.width, a.encoding), (ROI_H, 640, "mono8"))
            self.assertEqual(bytes(a.data), bytes(b.data), "the same mask as the preprocessor node")

    def test_3_preprocessor_cfg_at_its_usual_name(self):
        client = Client("/fused/preprocessor", timeout=30)
        before = client.get_configuration(timeout=10)
        self.addCleanup(client.update_configuration, {"crop_top_frac": before["crop_top_frac"]})
        client.update_configuration({"crop_top_frac": 0.5})
        t = rospy.Time.now()
        self.assertTrue(self.player.play_until(lambda: len(self._mine(self.fused, t)) >= 3, 30))
        for m in self._mine(self.fused, t):
            self.assertEqual(m.height, 240, "the fused detector sees the new ROI (480 - 240 rows)")

    def test_5_cpu_split_between_the_components(self):
        stages = Collector(FUSED + "/cpu_stages", String, queue_size=100)
        self.assertEqual(wait_connected([stages]), [])
        t = rospy.Time.now()
        self.assertTrue(self.player.play_until(
            lambda: len(stages.snapshot()) >= 2 and len(self._mine(self.fused, t)) >= 10, 60),
            "the split is published while subscribed")
        rows = [json.loads(m.data) for m in stages.snapshot()]
        a, b = rows[0], rows[-1]
        self.assertGreater(b["t"], a["t"])
        self.assertGreaterEqual(b["frames"], a["frames"])
        for key in ("preprocess_s", "detect_s"):
            self.assertGreaterEqual(b[key], a[key], "cumulative")
            self.assertGreater(b[key], 0.0, "%s: the frames cost CPU time" % key)
        # The split is of this process's own time: it cannot exceed the wall time it covers (one image thread).
        self.assertLessEqual(b["preprocess_s"] - a["preprocess_s"] + b["detect_s"] - a["detect_s"],
                             b["t"] - a["t"] + 0.05)

    def test_4_malformed_frame_does_not_kill(self):
        pub = rospy.Publisher("/image_raw", Image, queue_size=10)
        self.assertTrue(wait_for_subscribers(pub, n=2, timeout=30))
        for _ in range(5):
            pub.publish(Image(height=10, width=10, encoding="bgr8", step=30, data=b"\x00" * 7))
            rospy.sleep(0.01)
        self.assertTrue(wait_until(lambda: any(m.name == FUSED and m.level >= Log.WARN for m in self.log.snapshot()),
                                   20), "the fused node reports the dropped frame")
        t = rospy.Time.now()
        self.assertTrue(self.player.play_until(lambda: len(self._mine(self.fused, t)) >= 3, 60),
                        "and keeps answering")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_lane_pipeline", TestLanePipeline, sys.argv)
