#!/usr/bin/env python3
"""rostest: ``follow_lane_one_car.launch vehicle_namespace:=actor2`` puts every node and topic under /actor2.

Waits until the car drives (lane centres, commands, comfort samples flowing under /actor2), then reads the
master's system state: every node but the master's /rosout and this test lies under /actor2/, and so does
every published or subscribed topic but /rosout, /rosout_agg and /clock (simulated time is the master's).
Also checks the argument mapping: lane_name northbound -> the inner lane, the preprocessor argument in the
node's parameters.
"""
import glob
import os
import sys
import unittest

import rosgraph
import rospy
import rostest
from std_msgs.msg import Float64

from lane_following.msg import LaneCenter, SteeringCmd
from lane_following.ros.testing import Collector, wait_connected

NS = "/actor2/"
GLOBAL_TOPICS = ("/rosout", "/rosout_agg", "/clock")
EXPECTED_NODES = ("simulator", "preprocessor", "lane_detector", "vehicle_controller", "comfort_metrics",
                  "comfort_recorder")


class TestVehicleNamespace(unittest.TestCase):
    def test_everything_under_the_namespace(self):
        rospy.init_node("test_vehicle_namespace")
        centers = Collector(NS + "lane/center", LaneCenter, queue_size=100)
        steering = Collector(NS + "vehicle/steering_cmd", SteeringCmd, queue_size=100)
        speed = Collector(NS + "comfort/velocity", Float64, queue_size=100)
        self.assertFalse(wait_connected([centers, steering, speed], timeout=90), "topics under /actor2")
        self.assertTrue(centers.wait_for(5, timeout=60), "lane centres under /actor2")
        self.assertTrue(steering.wait_for(5, timeout=60), "steering commands under /actor2")
        self.assertTrue(speed.wait_for(3, timeout=60), "comfort speed under /actor2")

        master = rosgraph.Master("/test_vehicle_namespace")
        pubs, subs, _ = master.getSystemState()
        me = rospy.get_name()
        nodes = {n for _, ns in pubs + subs for n in ns}
        for name in EXPECTED_NODES:
            self.assertIn(NS + name, nodes)
        stray_nodes = sorted(n for n in nodes if not n.startswith(NS) and n not in ("/rosout", me))
        self.assertEqual(stray_nodes, [], "nodes outside /actor2")
        topics = {t for t, ns in pubs + subs if any(n != me for n in ns)}
        stray = sorted(t for t in topics if not t.startswith(NS) and t not in GLOBAL_TOPICS)
        self.assertEqual(stray, [], "topics outside /actor2")
        for t in ("image_raw", "lane/preprocessed", "lane/center", "vehicle/steering_cmd", "vehicle/ulc_cmd",
                  "vehicle/gps/fix", "vehicle/imu/data_raw", "comfort/velocity", "comfort/yaw_rate", "tf"):
            self.assertIn(NS + t, topics)

        # measure_comfort records a bag: it is being written now (.active until the launch ends). The bags of
        # earlier runs of this test are removed, so /tmp holds at most the last one.
        prefix = rospy.get_param("~bag_prefix", "")
        if prefix:
            active = glob.glob(prefix + "_*.bag.active")
            self.assertTrue(active, "comfort bag being recorded under %s_*.bag.active" % prefix)
            for old in glob.glob(prefix + "_*.bag"):
                os.remove(old)
        self.assertEqual(rospy.get_param(NS + "simulator/lane"), "inner")  # lane_name northbound
        self.assertEqual(rospy.get_param(NS + "preprocessor/preprocessor_mode"), "generic")
        self.assertEqual(rospy.get_param(NS + "lane_detector/algorithm"), "dbscan")


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_vehicle_namespace", TestVehicleNamespace, sys.argv)
