#!/usr/bin/env python3
"""rostest: out-of-range, non-finite, mistyped or unknown reconfigure values are refused, never clamped.

For each bad request: the reply carries the previous values, ``get_configuration``, ``dynparam get`` and the
parameter server still hold them, and the node logs the rejection on /rosout every time (identical repeats
are spaced beyond the node's 1 s fold window). /rosout is read directly (rostest starts no rosout node, so
there is no /rosout_agg). A valid change is accepted. A node started with a bad
initial value (out of range, NaN, unknown key) exits non-zero naming the parameter.

Deterministic: the test waits until each node's /rosout publisher is connected to this node (the nodes'
bus info), and until each dynamic_reconfigure server answers, before it acts; every wait is for a
condition, never a fixed sleep, except the spacing of identical repeats.
"""
import ast
import math
import os
import subprocess
import sys
import time
import unittest
import xmlrpc.client

import rosgraph
import roslib.packages
import rospkg
import rospy
import rostest
from dynamic_reconfigure.client import Client
from rosgraph_msgs.msg import Log

from lane_following.ros.common import REJECTION_LOG_WINDOW_S
from lane_following.ros.testing import Collector

NODES = ("/preprocessor", "/vehicle_controller")
TIMEOUT = 60.0  # s: generous, for a loaded 2-core machine


def _wait(cond, timeout=TIMEOUT, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not rospy.is_shutdown():
        if cond():
            return True
        time.sleep(0.05)
    raise AssertionError("timed out after %.0f s waiting for %s" % (timeout, what))


def _rosout_connected(node):
    """True once ``node``'s /rosout publisher is connected to this node (its XML-RPC bus info says so)."""
    me = rospy.get_name()
    try:
        uri = rosgraph.Master(me).lookupNode(node)
        code, _, info = xmlrpc.client.ServerProxy(uri).getBusInfo(me)
    except Exception:  # noqa: BLE001 - not up yet
        return False
    return code == 1 and any(c[4] == "/rosout" and c[2] == "o" and c[1] == me and c[5] for c in info)


def _same(a, b):
    return math.isclose(a, b) if isinstance(a, float) and isinstance(b, float) else a == b


def _dynparam(*args):
    """``rosrun dynamic_reconfigure dynparam ARGS`` (found like rosrun does; Debian ships no rosrun)."""
    (script,) = roslib.packages.find_resource("dynamic_reconfigure", "dynparam")[:1]
    out = subprocess.run([sys.executable, script] + list(args), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, timeout=TIMEOUT, check=False)
    return out.returncode, out.stdout.decode(), out.stderr.decode()


class TestReconfigureRejection(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_reconfigure_rejection")
        cls.logs = Collector("/rosout", Log, queue_size=1000)
        cls.clients = {n: Client(n, timeout=TIMEOUT) for n in NODES}  # waits for the services
        for n in NODES:
            _wait(lambda n=n: _rosout_connected(n), what="%s's /rosout connection" % n)

    # ---------------------------------------------------------------- helpers

    def errors(self, node, *needles):
        return [m for m in self.logs.snapshot() if m.name == node and m.level == Log.ERROR
                and "rejected parameter change" in m.msg and all(s in m.msg for s in needles)]

    def assert_logged(self, node, count, *needles):
        """Exactly ``count`` rejection errors of ``node`` containing every needle arrive (waits for them)."""
        _wait(lambda: len(self.errors(node, *needles)) >= count, what="%d logs %s from %s" % (count, needles, node))
        self.assertEqual(len(self.errors(node, *needles)), count, [m.msg for m in self.errors(node, *needles)])

    def cached(self, node, name, value):
        """Wait until the client's cached configuration (it follows parameter_updates, asynchronously) shows
        ``value`` for ``name``; return it."""
        client = self.clients[node]
        _wait(lambda: _same(client.get_configuration(timeout=TIMEOUT)[name], value),
              what="%s %s=%r on parameter_updates" % (node, name, value))
        return client.get_configuration(timeout=TIMEOUT)[name]

    def assert_refused(self, node, name, value, *needles):
        """One bad request: refused, previous value everywhere, one more error log naming it."""
        client = self.clients[node]
        before = self.cached(node, name, rospy.get_param(node + "/" + name))  # the server's current value
        n0 = len(self.errors(node, *needles))
        reply = client.update_configuration({name: value})
        self.assertEqual(reply[name], before, "the reply must carry the previous value")
        self.assertEqual(rospy.get_param(node + "/" + name), before, "parameter server changed")
        self.assertEqual(self.cached(node, name, before), before)  # re-published unchanged on parameter_updates
        self.assert_logged(node, n0 + 1, *needles)
        return before

    # ---------------------------------------------------------------- tests

    def test_1_out_of_range_is_refused_not_clamped(self):
        before = self.assert_refused("/preprocessor", "crop_top_frac", 1.5, "crop_top_frac=1.5", "above its maximum")
        self.assertEqual(before, 0.5)  # the launch file's value, not the cfg default 0.45
        self.assert_refused("/preprocessor", "threshold_lower", -5, "threshold_lower=-5", "below its minimum")
        self.assert_refused("/vehicle_controller", "sensitivity", -1.0, "sensitivity=-1.0", "below its minimum")
        self.assert_refused("/vehicle_controller", "steering_ratio", 0.0, "steering_ratio=0.0", "below its minimum")

    def test_2_non_finite_and_bad_enum_are_refused(self):
        self.assert_refused("/preprocessor", "warp_dst_margin_frac", float("nan"), "warp_dst_margin_frac=nan",
                            "must be finite")
        self.assert_refused("/vehicle_controller", "mode", "warp_drive", "mode='warp_drive'", "is not one of")

    def test_3_invalid_combination_is_refused(self):
        self.assert_refused("/preprocessor", "blur_kernel", 4, "blur_kernel must be odd")

    def test_4_every_rejection_is_logged(self):
        node, needles = "/vehicle_controller", ("sensitivity=-2.0",)
        n0 = len(self.errors(node, *needles))
        for k in range(3):
            if k:
                time.sleep(REJECTION_LOG_WINDOW_S + 0.3)  # beyond the fold window of identical repeats
            reply = self.clients[node].update_configuration({"sensitivity": -2.0})
            self.assertGreater(reply["sensitivity"], 0.0)
            self.assert_logged(node, n0 + k + 1, *needles)
        # Different reasons back to back: each logged at once.
        m0 = len(self.errors(node))
        for value in (-3.0, 6.0, -4.0):
            self.clients[node].update_configuration({"sensitivity": value})
        self.assert_logged(node, m0 + 3)

    def test_5_dynparam_set_is_refused_and_get_shows_the_previous_values(self):
        before = rospy.get_param("/vehicle_controller/sensitivity")
        n0 = len(self.errors("/vehicle_controller", "sensitivity=-1"))
        _dynparam("set", "/vehicle_controller", "sensitivity", "-1")
        rc, out, err = _dynparam("get", "/vehicle_controller")
        self.assertEqual(rc, 0, err)
        self.assertEqual(ast.literal_eval(out.strip())["sensitivity"], before)
        self.assert_logged("/vehicle_controller", n0 + 1, "sensitivity=-1")

    def test_6_valid_change_is_accepted(self):
        client = self.clients["/preprocessor"]
        errors0 = len(self.errors("/preprocessor"))
        reply = client.update_configuration({"crop_top_frac": 0.55})
        self.assertTrue(math.isclose(reply["crop_top_frac"], 0.55))
        self.assertTrue(math.isclose(rospy.get_param("/preprocessor/crop_top_frac"), 0.55))
        self.cached("/preprocessor", "crop_top_frac", 0.55)  # published on parameter_updates
        reply = self.clients["/vehicle_controller"].update_configuration({"sensitivity": 0.8})
        self.assertTrue(math.isclose(reply["sensitivity"], 0.8))
        client.update_configuration({"crop_top_frac": 0.5})  # back to the launch file's values
        self.clients["/vehicle_controller"].update_configuration({"sensitivity": 0.65})
        self.assertEqual(len(self.errors("/preprocessor")), errors0, "a valid change must not log a rejection")

    def test_7_bad_initial_values_stop_the_node(self):
        script = os.path.join(rospkg.RosPack().get_path("lane_following"), "scripts", "preprocessor")
        cases = [("_crop_top_frac:=1.5", "crop_top_frac=1.5 is above its maximum"),
                 ("_crop_top_frac:=.nan", "crop_top_frac=nan must be finite"),
                 ("_crop_top_fra:=0.5", "unknown parameter 'crop_top_fra'")]
        for k, (arg, needle) in enumerate(cases):
            proc = subprocess.run([sys.executable, script, "__name:=bad_preprocessor_%d" % k, arg],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=TIMEOUT, check=False)
            out = proc.stdout.decode()
            self.assertNotEqual(proc.returncode, 0, "%s: the node must not start\n%s" % (arg, out))
            self.assertIn("refusing to start", out, arg)
            self.assertIn(needle, out, arg)


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_reconfigure_rejection", TestReconfigureRejection, sys.argv)
