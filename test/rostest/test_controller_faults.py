#!/usr/bin/env python3
"""rostest: vehicle_controller faults, each with the safe command within its bound and recovery
only after a re-arm (dynamic_reconfigure drive_on false -> true).

This node plays the lane detector (LaneCenter at 30 Hz, stamped at publication), the e-stop publisher
(Bool false at 10 Hz on vehicle_controller/estop) and a fake DBW (Empty on vehicle/enable -> Bool true on
vehicle/dbw_enabled, vehicle/disable -> false).  Each test re-arms first and waits until the controller
reports OK (vehicle_controller/status), so no test depends on another or on their order.

Bounds are measured on the controller's own clock: ``now`` in the status message of the first command with
the fault's reason, against the stamp of the injected LaneCenter or the time the injected message was
published (one host, one clock).  Safe commands are checked on every UlcCmd received between 0.2 s after
that status and the re-arm, while good frames (and a re-enabled DBW, a restarted e-stop) keep coming.
"""
import json
import sys
import threading
import time
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from std_msgs.msg import Bool, Empty, String

from lane_following.msg import LaneCenter, UlcCmd

W, H = 640, 264
FPS = 30.0
EVENT_BOUND = 0.3  # s: from an injected message to the controller's stop (callback latency on a loaded host)
HOLD = 1.0  # s: good input after a fault during which the car must stay stopped
SETTLE = 0.2  # s: after the fault's status, commands made before it may still be in flight


class Recorder:
    """Keeps every message of a topic with its receive time (time.monotonic)."""

    def __init__(self, topic, msg_type, convert=None):
        self._lock = threading.Lock()
        self._items = []
        self._convert = convert
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=1000, tcp_nodelay=True)

    def _cb(self, msg):
        item = self._convert(msg) if self._convert else msg
        with self._lock:
            self._items.append((time.monotonic(), item))

    def since(self, t_mono):
        with self._lock:
            return [m for t, m in self._items if t >= t_mono]

    def wait(self, pred, since, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            for m in self.since(since):
                if pred(m):
                    return m
            time.sleep(0.005)
        return None


def _wait_until(pred, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not rospy.is_shutdown():
        if pred():
            return True
        time.sleep(0.02)
    return pred()


class Source:
    """The fake detector, e-stop publisher and DBW; ``frame`` makes the next LaneCenter."""

    def __init__(self):
        self._lock = threading.Lock()
        self.pub_lane = rospy.Publisher("lane/center", LaneCenter, queue_size=10, tcp_nodelay=True)
        self.pub_estop = rospy.Publisher("vehicle_controller/estop", Bool, queue_size=10, tcp_nodelay=True)
        self.pub_dbw = rospy.Publisher("vehicle/dbw_enabled", Bool, queue_size=10, latch=True, tcp_nodelay=True)
        rospy.Subscriber("vehicle/enable", Empty, lambda m: self.set_dbw(True), queue_size=10)
        rospy.Subscriber("vehicle/disable", Empty, lambda m: self.set_dbw(False), queue_size=10)
        self.frame = self.good
        self.estop_on = True
        self.dbw_follows = True
        self.last_estop = None  # rospy time of the last e-stop heartbeat
        self.sent = []  # (stamp s, status) of every LaneCenter
        self._n = 0
        self.pub_dbw.publish(Bool(data=False))
        self._timers = [rospy.Timer(rospy.Duration(1.0 / FPS), self._on_frame),
                        rospy.Timer(rospy.Duration(0.1), self._on_estop)]

    @staticmethod
    def good(n, stamp):
        m = LaneCenter()
        m.header.stamp = stamp
        m.algorithm = "rostest"
        m.status = LaneCenter.TWO_LINES
        m.width, m.height, m.midx = W, H, W / 2.0
        m.cx, m.cy = W / 2.0 + 40.0, H / 2.0
        m.offset, m.lookahead = 40.0 / (W / 2.0), 0.5
        m.confidence = 1.0
        return m

    @staticmethod
    def no_lines(n, stamp):
        m = Source.good(n, stamp)
        m.status = LaneCenter.NO_LINES
        m.cx = m.cy = float("nan")
        m.confidence = 0.0
        return m

    def set_dbw(self, enabled):
        if self.dbw_follows:
            self.pub_dbw.publish(Bool(data=enabled))

    def _on_frame(self, event):
        with self._lock:
            now = rospy.Time.now()
            msg = self.frame(self._n, now)
            self._n += 1
            self.sent.append((msg.header.stamp.to_sec(), msg.status))
            if not rospy.is_shutdown():
                try:
                    self.pub_lane.publish(msg)
                except rospy.ROSException:  # closed at shutdown
                    pass

    def _on_estop(self, event):
        if self.estop_on and not rospy.is_shutdown():
            self.last_estop = rospy.get_time()
            try:
                self.pub_estop.publish(Bool(data=False))
            except rospy.ROSException:  # closed at shutdown
                pass

    def set_frame(self, frame):
        with self._lock:
            self.frame = frame
            self._n = 0


class TestControllerFaults(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_controller_faults")
        cls.status = Recorder("vehicle_controller/status", String, lambda m: json.loads(m.data))
        cls.ulc = Recorder("vehicle/ulc_cmd", UlcCmd)
        cls.src = Source()
        cls.client = Client("vehicle_controller", timeout=60)
        connected = _wait_until(lambda: (cls.src.pub_lane.get_num_connections() >= 1
                                         and cls.src.pub_estop.get_num_connections() >= 1
                                         and cls.src.pub_dbw.get_num_connections() >= 1
                                         and cls.status.sub.get_num_connections() >= 1
                                         and cls.ulc.sub.get_num_connections() >= 1), 60.0)
        assert connected, "every publisher and subscriber of the test connected"

    def setUp(self):
        self.src.set_frame(Source.good)
        self.src.estop_on = True
        self.src.dbw_follows = True
        self.rearm()

    def rearm(self):
        """drive_on false -> true; returns once the controller reports OK with the DBW enabled."""
        self.client.update_configuration({"drive_on": False})
        t0 = time.monotonic()
        self.client.update_configuration({"drive_on": True})
        ok = self.status.wait(lambda s: s["reason"] == "OK" and s["armed"] and s["enable_state"] == "CONFIRMED",
                              t0, 20.0)
        self.assertIsNotNone(ok, "OK after the re-arm (last status: %s)" % (self.status.since(t0)[-1:],))
        return ok

    def wait_fault(self, reason, since_mono, timeout=10.0):
        st = self.status.wait(lambda s: s["reason"] == reason, since_mono, timeout)
        self.assertIsNotNone(st, "status %s (got %s)" % (reason, [s["reason"] for s in self.status.since(since_mono)]))
        return st

    def assert_stays_stopped(self, fault, pedals, reason):
        """Every UlcCmd from SETTLE after the fault until HOLD later: speed 0, enable_pedals == pedals."""
        time.sleep(SETTLE)
        t0 = time.monotonic()
        time.sleep(HOLD)
        cmds = self.ulc.since(t0)
        self.assertGreater(len(cmds), 20, "commands keep coming while stopped")
        self.assertTrue(all(c.linear_velocity == 0.0 for c in cmds), "%s: speed 0 until re-arm" % fault)
        self.assertTrue(all(c.enable_pedals is pedals for c in cmds), "%s: enable_pedals %s" % (fault, pedals))
        self.assertTrue(all(c.linear_decel > 0.0 and c.jerk_limit_brake > 0.0 for c in cmds),
                        "%s: a stop with its decel and brake jerk limit" % fault)
        later = [s["reason"] for s in self.status.since(t0)]
        self.assertTrue(later and all(r == reason for r in later), "%s: still %s, got %s" % (fault, reason, later))

    def assert_recovers_after_rearm(self):
        st = self.rearm()
        t0 = time.monotonic()
        driving = self.ulc.wait(lambda c: c.linear_velocity == 1.5 and c.enable_pedals, t0, 5.0)
        self.assertIsNotNone(driving, "drives again after the re-arm")
        return st

    # ------------------------------------------------------------------ faults

    def test_dbw_disengaged_mid_drive(self):
        self.src.dbw_follows = False  # the driver took over: the DBW stays disengaged until the next enable
        t_mono = time.monotonic()
        t_inject = rospy.get_time()
        self.src.pub_dbw.publish(Bool(data=False))
        st = self.wait_fault("DBW_DISENGAGED", t_mono)
        self.assertLessEqual(st["now"] - t_inject, EVENT_BOUND)
        self.assertFalse(st["enable"])
        self.src.pub_dbw.publish(Bool(data=True))  # re-engaged at the DBW: still no motion without a re-arm
        self.assert_stays_stopped("DBW disengaged", False, "DBW_DISENGAGED")
        self.src.dbw_follows = True
        self.assert_recovers_after_rearm()

    def test_estop_publisher_gone(self):
        t_mono = time.monotonic()
        self.src.estop_on = False
        time.sleep(0.15)  # a heartbeat already under way when estop_on turned false has gone out by now
        last = self.src.last_estop
        st = self.wait_fault("ESTOP_SILENT", t_mono)
        self.assertLessEqual(st["now"] - last, 0.3 + EVENT_BOUND, "estop_timeout 0.3 s after the last heartbeat")
        self.src.estop_on = True  # back: still stopped until the re-arm
        self.assert_stays_stopped("e-stop silent", True, "ESTOP_SILENT")
        self.assert_recovers_after_rearm()

    def test_flickering_detection(self):
        t_mono = time.monotonic()
        n_before = len(self.src.sent)
        # 26 of 27 frames NO_LINES: one TWO_LINES every 0.9 s
        self.src.set_frame(lambda n, stamp: Source.good(n, stamp) if n % 27 == 26 else Source.no_lines(n, stamp))
        st = self.wait_fault("NO_LINES_TIMEOUT", t_mono)
        blind = [s for s, status in self.src.sent[n_before:] if status == LaneCenter.NO_LINES]
        self.assertTrue(blind)
        self.assertLessEqual(st["now"] - blind[0], 1.0 + EVENT_BOUND, "no_lines_timeout 1 s after the first NO_LINES")
        self.assert_stays_stopped("flicker", True, "NO_LINES_TIMEOUT")
        self.src.set_frame(Source.good)
        self.assert_stays_stopped("flicker, lines back", True, "NO_LINES_TIMEOUT")
        self.assert_recovers_after_rearm()

    def test_future_stamp_then_good_frames(self):
        t_mono = time.monotonic()
        future = {}

        def once(n, stamp):
            if n == 0:
                future["stamp"] = stamp.to_sec()
                return Source.good(n, stamp + rospy.Duration(1e6))
            return Source.good(n, stamp)

        self.src.set_frame(once)
        st = self.wait_fault("INVALID_INPUT", t_mono)
        self.assertEqual(st["input_fault"], "STAMP_FUTURE")
        self.assertLessEqual(st["now"] - future["stamp"], EVENT_BOUND)
        self.assert_stays_stopped("future stamp", True, "INVALID_INPUT")
        ok = self.assert_recovers_after_rearm()
        self.assertEqual(ok["dropped_out_of_order"], 0, "the future stamp did not become the reference")
        time.sleep(0.5)
        self.assertEqual(self.status.since(time.monotonic() - 0.6)[-1]["reason"], "OK")

    def test_implausible_lane_center(self):
        def one_line_5000(n, stamp):
            m = Source.good(n, stamp)
            m.status, m.cx, m.confidence = LaneCenter.ONE_LINE, 5000.0, 0.5
            return m

        def width(value):
            def make(n, stamp):
                m = Source.good(n, stamp)
                m.width = value
                return m
            return make

        def cx(value):
            def make(n, stamp):
                m = Source.good(n, stamp)
                m.cx = value
                return m
            return make

        cases = [("one_line_cx_5000", one_line_5000, "CX_RANGE"), ("width_2", width(2), "IMAGE_SIZE"),
                 ("width_2^32-1", width(2 ** 32 - 1), "IMAGE_SIZE"), ("cx_+1e30", cx(1e30), "CX_RANGE"),
                 ("cx_-1e30", cx(-1e30), "CX_RANGE")]
        for k, (name, make, fault) in enumerate(cases):
            with self.subTest(case=name):
                if k:
                    self.rearm()
                t_mono = time.monotonic()
                stamps = {}

                def once(n, stamp, make=make, stamps=stamps):
                    if n == 0:
                        stamps["bad"] = stamp.to_sec()
                        return make(n, stamp)
                    return Source.good(n, stamp)

                self.src.set_frame(once)
                st = self.wait_fault("INVALID_INPUT", t_mono)
                self.assertEqual(st["input_fault"], fault, st["detail"])
                self.assertLessEqual(st["now"] - stamps["bad"], EVENT_BOUND)
                self.assert_stays_stopped(name, True, "INVALID_INPUT")
        self.assert_recovers_after_rearm()


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_controller_faults", TestControllerFaults, sys.argv)
