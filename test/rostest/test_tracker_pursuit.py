#!/usr/bin/env python3
"""rostest: the lane tracker and pure pursuit in the closed loop with the simulator (DBSCAN: tracker_pursuit_sim.test;
birdseye_track searching around the tracker's prediction: tracker_guided_sim.test): the car drives 15 m of the
outer lane (through its first corner) without a departure; lane/model comes with every lane/center (same stamps,
so at the detector's rate), mostly TRACKED, and agrees with the simulator's ground truth."""
import sys
import time
import unittest

import rospy
import rostest

from lane_following.msg import LaneCenter, LaneModel, SimTruth
from lane_following.ros.testing import Collector, wait_connected


class TestTrackerPursuit(unittest.TestCase):
    def test_tracker_and_pure_pursuit_drive_the_lane(self):
        rospy.init_node("test_tracker_pursuit")
        self.assertEqual(rospy.get_param("/vehicle_controller/steering_law"), "pure_pursuit")
        self.assertTrue(rospy.get_param("/lane_detector/lane_model/tracker"))
        if rospy.get_param("/lane_detector/algorithm") == "birdseye_track":  # tracker_guided_sim.test
            # its dynamic_reconfigure server has set the default on the node's namespace by now
            for _ in range(300):
                if rospy.has_param("/lane_detector/guide_from_tracker"):
                    break
                time.sleep(0.1)
            self.assertTrue(rospy.get_param("/lane_detector/guide_from_tracker"))
        truth = Collector("sim/truth", SimTruth, queue_size=5000)
        centers = Collector("lane/center", LaneCenter, queue_size=2000)
        models = Collector("lane/model", LaneModel, queue_size=2000)
        self.assertFalse(wait_connected([truth, centers, models], timeout=60), "topics connected")
        first = truth.wait_for(1, timeout=60)
        self.assertTrue(first, "simulator publishes its ground truth")
        d0 = first[0].distance
        # synchronous mode: the simulation slows down with the load (13 m in 120 s at a load average of ~20)
        msgs = truth.wait_for(1, timeout=360, pred=lambda m: m.distance - d0 > 15.0)
        t_all = truth.snapshot()
        self.assertTrue(msgs, "the vehicle moves along the lane (distance %.1f m)" % (t_all[-1].distance - d0))
        dep = next((m for m in t_all if m.departures > 0), None)
        self.assertTrue(dep is None, "no lane departure (first at %.1f m, cte %.2f m)"
                        % ((dep.distance - d0, dep.cte) if dep else (0.0, 0.0)))
        self.assertLess(max(abs(m.cte) for m in t_all), 0.5)
        # every lane/center of the run has its lane/model (published just before it, same stamp)
        c_stamps = [m.header.stamp for m in centers.snapshot()]
        m_by_stamp = {m.header.stamp: m for m in models.snapshot()}
        self.assertGreater(len(c_stamps), 100)
        paired = [s for s in c_stamps[1:-1] if s in m_by_stamp]
        self.assertGreaterEqual(len(paired), 0.98 * len(c_stamps[1:-1]), "a lane/model for each lane/center")
        statuses = [m_by_stamp[s].status for s in paired]
        tracked = sum(1 for s in statuses if s == LaneModel.TRACKED)
        self.assertGreater(tracked, 0.8 * len(statuses), "mostly TRACKED")
        # the model against the truth at the same instant (truth at 100 Hz, nearest stamp)
        truths = [(m.header.stamp.to_sec(), m) for m in t_all]
        errs = []
        for s in paired[len(paired) // 2:]:
            model = m_by_stamp[s]
            if model.status != LaneModel.TRACKED:
                continue
            t = s.to_sec()
            near = min(truths, key=lambda tm: abs(tm[0] - t))[1]
            errs.append(abs(model.lateral_offset - near.cte))
        self.assertTrue(errs)
        self.assertLess(sorted(errs)[len(errs) // 2], 0.15, "median |offset - cte| (m)")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_tracker_pursuit", TestTrackerPursuit, sys.argv)
