"""Helpers for the rostest test nodes in test/rostest (collect messages, wait for subscribers)."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, List, Optional

import rospy


class Collector:
    """Subscribes a topic and keeps the messages (thread-safe)."""

    def __init__(self, topic: str, msg_type: Any, queue_size: int = 50) -> None:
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

    def wait_for(self, n: int = 1, timeout: float = 10.0, pred: Optional[Callable[[Any], bool]] = None) -> List[Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not rospy.is_shutdown():
            msgs = [m for m in self.snapshot() if pred is None or pred(m)]
            if len(msgs) >= n:
                return msgs
            time.sleep(0.02)
        return [m for m in self.snapshot() if pred is None or pred(m)]


def wait_for_subscribers(pub: rospy.Publisher, n: int = 1, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not rospy.is_shutdown():
        if pub.get_num_connections() >= n:
            return True
        time.sleep(0.05)
    return False
