#!/usr/bin/env python3
"""rostest: upstream faults of the real pipeline stop the car, and it stays stopped until re-armed.

camera -> preprocessor -> lane_detector (dbscan) -> vehicle_controller (dbw mode, fault_latch true,
stale_timeout 0.15 s), see pipeline_faults.test.  Each test arms drive_on itself (false -> true) and waits
for the set speed, then injects one fault:

* detector killed (SIGKILL of the lane_detector process, found through its XML-RPC getPid),
* detector frozen (SIGSTOP, then SIGCONT),
* preprocessor killed (SIGKILL),
* camera stopped (SIGKILL of the camera node: the image stream ends).

Checks: a UlcCmd with linear_velocity 0 arrives within STOP_BOUND of the fault (the time from the fault to
the first zero-speed command received is printed); once the node is back (roslaunch respawns it, or
SIGCONT) and lane centres of new frames flow again, every command stays at speed 0 (the fault latch); after
drive_on false -> true, the car drives at the set speed again.
"""
import os
import signal
import sys
import time
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client

from lane_following.msg import LaneCenter, UlcCmd
from lane_following.ros.testing import (Collector, FakeDbw, node_pid, process_alive, wait_connected,
                                        wait_for_subscribers, wait_new_pid)

SPEED = 1.0  # m/s, pipeline_faults.test
# stale_timeout 0.15 s after the last frame (at 15 Hz up to 67 ms before the fault) + the controller's 10 ms
# tick + a loaded machine's scheduling margin.
STOP_BOUND = 0.5  # s
START_TIMEOUT = 90.0  # s: a respawned Python node imports numpy, OpenCV, scikit-learn on a loaded machine
ARM_ATTEMPTS = 5
FLOWING = 15  # lane centres of new frames (1 s at 15 Hz) that show the pipeline is back


class TestPipelineFaults(unittest.TestCase):
    latencies = {}

    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_pipeline_faults")
        cls.ulc = Collector("vehicle/ulc_cmd", UlcCmd, queue_size=5000)
        cls.centers = Collector("lane/center", LaneCenter, queue_size=1000)
        cls.dbw = FakeDbw()
        missing = wait_connected([cls.ulc, cls.centers], timeout=START_TIMEOUT)
        assert not missing, "not connected: %s" % missing
        assert wait_for_subscribers(cls.dbw.pub, timeout=30), "the controller subscribes vehicle/dbw_enabled"
        cls.client = Client("vehicle_controller", timeout=30)

    @classmethod
    def tearDownClass(cls):
        for name, latency in sorted(cls.latencies.items()):
            print("%-22s fault -> first speed-0 command received: %.3f s" % (name, latency))

    def setUp(self):
        self.client.update_configuration({"drive_on": False, "fault_latch": True})
        self.assertTrue(self.pipeline_flowing(), "lane centres flow before the fault")

    def pipeline_flowing(self):
        """Wait until FLOWING lane centres of frames captured from now on have arrived."""
        t = rospy.Time.now()
        return len(self.centers.wait_for(FLOWING, timeout=START_TIMEOUT, pred=lambda m: m.header.stamp > t)) \
            >= FLOWING

    def arm(self):
        """drive_on false -> true until a command at SPEED arrives; False after ARM_ATTEMPTS re-arms.

        On a loaded machine a frame now and then reaches the controller just past stale_timeout: a real
        (latched) stop, so the driver re-arms; the tests are about the faults they inject, not about that.
        """
        for _ in range(ARM_ATTEMPTS):
            self.client.update_configuration({"drive_on": False})
            t = time.monotonic()
            self.client.update_configuration({"drive_on": True})
            if self.ulc.wait_first(lambda m: m.linear_velocity == SPEED, since=t, timeout=10) is not None:
                return True
        return False

    def driving_at(self, t):
        """The last command received before ``t`` was at SPEED."""
        before = [m for r, m in self.ulc.items() if r < t]
        return bool(before) and before[-1].linear_velocity == SPEED

    def check_fault(self, name, inject, recover):
        """Arm, ``inject()`` the fault, check the stop; ``recover()``, check the latch; re-arm, check driving."""
        for _ in range(ARM_ATTEMPTS):
            self.assertTrue(self.arm(), "drives at %.1f m/s after drive_on" % SPEED)
            t_fault = time.monotonic()
            if self.driving_at(t_fault):  # not stopped by a late frame in between (see arm)
                break
        self.assertTrue(self.driving_at(t_fault), "%s: driving when the fault comes" % name)
        inject()
        zero = self.ulc.wait_first(lambda m: m.linear_velocity == 0.0, since=t_fault, timeout=10)
        self.assertIsNotNone(zero, "%s: speed 0" % name)
        latency = zero[0] - t_fault
        self.latencies[name] = latency
        print("%s: fault -> first speed-0 command received: %.3f s" % (name, latency))
        rospy.loginfo("%s: fault -> first speed-0 command received: %.3f s", name, latency)  # in the node's log
        self.assertLess(latency, STOP_BOUND, "%s: stop within %.2f s" % (name, STOP_BOUND))

        recover()
        self.assertTrue(self.pipeline_flowing(), "%s: lane centres flow again" % name)
        after = self.ulc.received_since(zero[0])
        self.assertGreater(len(after), 20)
        self.assertEqual([m.linear_velocity for m in after if m.linear_velocity != 0.0], [],
                         "%s: fault_latch: no motion command until re-armed" % name)

        self.assertTrue(self.arm(), "%s: drives again after the re-arm" % name)

    def kill_and_respawn(self, node):
        pid = node_pid(node)
        self.assertIsNotNone(pid, "pid of %s" % node)
        state = {}

        def inject():
            os.kill(pid, signal.SIGKILL)
            state["pid"] = pid

        def recover():
            self.assertIsNotNone(wait_new_pid(node, state["pid"], timeout=START_TIMEOUT), "%s respawned" % node)

        return inject, recover

    def test_camera_stopped(self):
        self.check_fault("camera stopped", *self.kill_and_respawn("/camera"))

    def test_detector_frozen(self):
        pid = node_pid("/lane_detector")
        self.assertIsNotNone(pid)
        self.addCleanup(lambda: process_alive(pid) and os.kill(pid, signal.SIGCONT))
        self.check_fault("detector frozen", lambda: os.kill(pid, signal.SIGSTOP),
                         lambda: os.kill(pid, signal.SIGCONT))

    def test_detector_killed(self):
        self.check_fault("detector killed", *self.kill_and_respawn("/lane_detector"))

    def test_preprocessor_killed(self):
        self.check_fault("preprocessor killed", *self.kill_and_respawn("/preprocessor"))


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_pipeline_faults", TestPipelineFaults, sys.argv)
