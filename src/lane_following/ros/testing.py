"""Helpers for the rostest test nodes in test/rostest: collect messages, wait for connections, find and
signal nodes, play recorded frames with known stamps, stand in for the DBW's enable handshake.

The rules these helpers exist for (each was a measured flake): a test starts only once every collector
is connected and every publisher has all its expected subscribers; messages are selected by their header
stamps (a range, or the set of stamps the test published itself), never by trimming a list; times between
messages come from stamps or from hztest, not from receive times on a shared machine.
"""
from __future__ import annotations

import os
import threading
import time
from typing import Any, Callable, Iterable, List, Optional, Sequence, Set, Tuple
from xmlrpc.client import ServerProxy

import rospy
from std_msgs.msg import Bool, Empty

from lane_following.ros.common import image_msg


class Collector:
    """Subscribes a topic and keeps the messages with their receive times (thread-safe).

    ``times`` are ``time.monotonic()`` receive times, for measuring a latency against an event made by the
    test itself (a kill, a pause), never for gaps between messages.
    """

    def __init__(self, topic: str, msg_type: Any, queue_size: int = 50) -> None:
        self.topic = topic
        self.msgs: List[Any] = []
        self.times: List[float] = []
        self._lock = threading.Lock()
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=queue_size, buff_size=2 ** 24)

    def _cb(self, msg: Any) -> None:
        with self._lock:
            self.msgs.append(msg)
            self.times.append(time.monotonic())

    def clear(self) -> None:
        with self._lock:
            self.msgs, self.times = [], []

    def snapshot(self) -> List[Any]:
        with self._lock:
            return list(self.msgs)

    def items(self) -> List[Tuple[float, Any]]:
        """``(receive time, message)`` pairs in arrival order."""
        with self._lock:
            return list(zip(self.times, self.msgs))

    def received_since(self, t_mono: float) -> List[Any]:
        """Messages received at or after ``t_mono`` (``time.monotonic()``)."""
        return [m for t, m in self.items() if t >= t_mono]

    def stamped_between(self, lo: Optional[rospy.Time] = None, hi: Optional[rospy.Time] = None) -> List[Any]:
        """Messages whose ``header.stamp`` lies in ``[lo, hi]`` (either bound optional)."""
        return [m for m in self.snapshot()
                if (lo is None or m.header.stamp >= lo) and (hi is None or m.header.stamp <= hi)]

    def connected(self, n: int = 1, publishers: Optional[Iterable[str]] = None) -> bool:
        """True once ``n`` publishers (or, given, every node named in ``publishers``) are connected.

        Connected means the TCPROS handshake is done, not merely announced: ``Subscriber.get_num_connections()``
        counts a connection as soon as the master announced the publisher, before rospy's connecting thread
        has reached it, and messages published in between are lost.
        """
        return len(self._connected_publishers()) >= n and set(publishers or ()) <= self._connected_publishers()

    def _connected_publishers(self) -> Set[str]:
        # rospy's TCPROSTransport sets ``header`` (and ``callerid_pub``) on reading the publisher's handshake.
        conns = list(getattr(self.sub.impl, "connections", []) or [])
        return {getattr(c, "callerid_pub", "?") for c in conns
                if getattr(c, "header", None) is not None and getattr(c, "socket", None) is not None
                and not getattr(c, "done", False)}

    def wait_for(self, n: int = 1, timeout: float = 10.0, pred: Optional[Callable[[Any], bool]] = None) -> List[Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            msgs = [m for m in self.snapshot() if pred is None or pred(m)]
            if len(msgs) >= n:
                return msgs
            time.sleep(0.01)
        return [m for m in self.snapshot() if pred is None or pred(m)]

    def wait_first(self, pred: Callable[[Any], bool], since: float,
                   timeout: float = 10.0) -> Optional[Tuple[float, Any]]:
        """The first ``(receive time, message)`` received at or after ``since`` with ``pred(msg)``, or None."""
        deadline = time.monotonic() + timeout
        while not rospy.is_shutdown():
            for t, m in self.items():
                if t >= since and pred(m):
                    return t, m
            if time.monotonic() > deadline:
                return None
            time.sleep(0.005)
        return None


def wait_connected(collectors: Iterable[Collector], timeout: float = 30.0, n: int = 1) -> List[str]:
    """Wait until every collector has ``n`` connected publishers; returns the topics still unconnected."""
    collectors = list(collectors)
    deadline = time.monotonic() + timeout
    while not rospy.is_shutdown():
        missing = [c.topic for c in collectors if not c.connected(n)]
        if not missing or time.monotonic() > deadline:
            return missing
        time.sleep(0.02)
    return [c.topic for c in collectors]


def wait_for_subscribers(pub: rospy.Publisher, n: int = 1, timeout: float = 10.0) -> bool:
    """Wait until ``pub`` has ``n`` subscribers (counted once the handshake is done: publisher side)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not rospy.is_shutdown():
        if pub.get_num_connections() >= n:
            return True
        time.sleep(0.02)
    return pub.get_num_connections() >= n


def wait_until(pred: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while not rospy.is_shutdown():
        if pred():
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(step)
    return False


# -- nodes --------------------------------------------------------------------------------------------------

def node_pid(name: str, timeout: float = 30.0) -> Optional[int]:
    """The process id of node ``name`` (e.g. ``/lane_detector``) through its XML-RPC ``getPid``, or None."""
    master = rospy.get_master()
    deadline = time.monotonic() + timeout
    while not rospy.is_shutdown():
        try:
            code, _, uri = master.lookupNode(name)
            if code == 1:
                code, _, pid = ServerProxy(uri).getPid(rospy.get_name())
                if code == 1:
                    return int(pid)
        except (OSError, IOError):
            pass  # the node is (re)starting: its XML-RPC server is not up yet
        if time.monotonic() > deadline:
            return None
        time.sleep(0.1)
    return None


def wait_new_pid(name: str, old_pid: int, timeout: float = 60.0) -> Optional[int]:
    """Wait until node ``name`` runs in a process other than ``old_pid`` (a respawn); its pid or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not rospy.is_shutdown():
        pid = node_pid(name, timeout=max(0.1, deadline - time.monotonic()))
        if pid is not None and pid != old_pid and process_alive(pid):
            return pid
        time.sleep(0.1)
    return None


def process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    return True


# -- inputs -------------------------------------------------------------------------------------------------

class FramePlayer:
    """Publishes recorded frames (``(H, W, 3) uint8`` BGR, e.g. from ``lane_following.frames.iter_frames``)
    on a topic with fresh stamps and a frame_id of its own, and remembers every stamp it published.

    Downstream messages whose header carries ``frame_id`` must then carry one of :attr:`stamps`: the test
    knows exactly which frames it sent, so nothing depends on a collector having seen them.
    """

    def __init__(self, topic: str, images: Sequence[Any], frame_id: str = "rostest_player") -> None:
        self.frame_id = frame_id
        self._msgs = [image_msg(img, "bgr8") for img in images]
        self._next = 0
        self.stamps: Set[rospy.Time] = set()
        self.pub = rospy.Publisher(topic, type(self._msgs[0]), queue_size=10)

    def publish_one(self) -> rospy.Time:
        msg = self._msgs[self._next % len(self._msgs)]
        self._next += 1
        stamp = rospy.Time.now()
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        self.stamps.add(stamp)
        self.pub.publish(msg)
        return stamp

    def play_until(self, done: Callable[[], bool], timeout: float, rate_hz: float = 15.0) -> bool:
        """Publish at ``rate_hz`` until ``done()`` is true (True) or ``timeout`` s pass (False)."""
        deadline = time.monotonic() + timeout
        while not rospy.is_shutdown():
            if done():
                return True
            if time.monotonic() > deadline:
                return False
            self.publish_one()
            time.sleep(1.0 / rate_hz)
        return False


class FakeDbw:
    """Stands in for the DBW's enable handshake: an Empty on ``vehicle/enable`` makes ``vehicle/dbw_enabled``
    (latched) true, one on ``vehicle/disable`` false.  No timeout of its own: the tests using it are about
    the pipeline upstream of the vehicle, not about the DBW (test_simulator_node tests that)."""

    def __init__(self, ns: str = "vehicle") -> None:
        self.pub = rospy.Publisher(ns + "/dbw_enabled", Bool, queue_size=1, latch=True)
        self.pub.publish(Bool(data=False))
        self.sub_en = rospy.Subscriber(ns + "/enable", Empty, lambda m: self.pub.publish(Bool(data=True)))
        self.sub_dis = rospy.Subscriber(ns + "/disable", Empty, lambda m: self.pub.publish(Bool(data=False)))
