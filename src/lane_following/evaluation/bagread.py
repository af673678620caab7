"""Reading the comfort signals out of a ROS 1 bag, without ROS (paper section VIII).

Uses the pure-Python ``rosbags`` library (``rosbags.rosbag1.Reader`` with the ROS 1 Noetic type store), so it
runs anywhere.  Two kinds of recording are understood:

* ours (the simulator or the vehicle): ``sensor_msgs/Imu`` on ``.../imu/data_raw`` (angular velocity z),
  ``sensor_msgs/NavSatFix`` GPS fixes, and optionally ground truth (``nav_msgs/Odometry`` or
  ``geometry_msgs/TwistStamped``, whose linear speed serves when there are no fixes);
* the paper's real runs: ``std_msgs/Float64`` topics without headers, ``<ns>/imu`` (yaw rate, rad/s),
  ``<ns>/velocity`` (speed from consecutive GPS fixes, m/s), ``<ns>/acceleration``, ``<ns>/distance``,
  under varying namespaces (``/actor1``, ``/actor2/actor2``, ``/robot1``).

The namespace is detected from the topic names; what is missing is listed in :attr:`BagSignals.notes`
rather than raised.  A file that is not a readable bag raises :class:`BagReadError`.
"""
from __future__ import annotations

import dataclasses
import os
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

# Roles of the topics this module looks for.
ROLE_IMU = "imu"
ROLE_FIX = "fix"
ROLE_VELOCITY = "velocity"
ROLE_ACCELERATION = "acceleration"
ROLE_DISTANCE = "distance"

_SCALAR_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float32")
_IMU_LEAVES = ("imu", "yaw_rate", "angular_z", "imu_data")
_VELOCITY_LEAVES = ("velocity", "speed", "velocity_data")
_ACCEL_LEAVES = ("acceleration", "acceleration_data")
_DISTANCE_LEAVES = ("distance",)
# Trailing components that belong to a sensor, not to the vehicle namespace: /actor1/imu/data_raw -> /actor1.
_SENSOR_SUFFIXES = ("imu", "data_raw", "data", "fix", "gps", "navsat", "odom", "ground_truth", "twist")


class BagReadError(ValueError):
    """The file cannot be read as a ROS 1 bag (missing, not a bag, damaged index)."""


@dataclasses.dataclass(frozen=True)
class TopicSeries:
    """One scalar signal read from a topic.

    Attributes:
        topic: topic name. msgtype: ROS 2-style type name (``std_msgs/msg/Float64``).
        t: (N,) float64 s (bag receive time or header stamp, see :attr:`BagSignals.time_base`), sorted.
        values: (N,) float64 (NaN kept as read; the analysis removes it).
    """

    topic: str
    msgtype: str
    t: np.ndarray
    values: np.ndarray


@dataclasses.dataclass(frozen=True)
class FixSeries:
    """GPS fixes from ``sensor_msgs/NavSatFix``.

    Attributes:
        t: (N,) float64 s. lat, lon: (N,) float64 degrees. status: (N,) int (NavSatStatus.status, -1 = no fix).
    """

    topic: str
    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    status: np.ndarray


@dataclasses.dataclass(frozen=True)
class BagSignals:
    """Everything the comfort analysis needs from one bag.

    Attributes:
        path: the bag file.
        namespace: the detected vehicle namespace (``/actor2``), None when nothing relevant was found.
        topics: every connection as ``(topic, msgtype, message_count)``.
        start, end: first and last message time in the bag (s), None for an empty bag.
        imu, velocity, acceleration, distance: the selected scalar topics, or None.
        fixes: GPS fixes, or None.
        time_base: ``"receive"`` (bag time) or ``"header"`` (message stamps).
        notes: data-quality notes (missing topics, namespace choices).
    """

    path: str
    namespace: Optional[str]
    topics: Tuple[Tuple[str, str, int], ...]
    start: Optional[float]
    end: Optional[float]
    imu: Optional[TopicSeries]
    fixes: Optional[FixSeries]
    velocity: Optional[TopicSeries]
    acceleration: Optional[TopicSeries]
    distance: Optional[TopicSeries]
    time_base: str
    notes: Tuple[str, ...]


def _split_topic(topic: str) -> Tuple[str, str]:
    """``/actor2/actor2/velocity`` -> (``/actor2/actor2``, ``velocity``); sensor suffixes go to the leaf."""
    parts = [p for p in topic.split("/") if p]
    if not parts:
        return "/", ""
    leaf = [parts.pop()]
    while parts and parts[-1] in _SENSOR_SUFFIXES:
        leaf.insert(0, parts.pop())
    return "/" + "/".join(parts), "/".join(leaf)


def classify_topic(topic: str, msgtype: str) -> Optional[str]:
    """The role of a topic (one of the ``ROLE_*`` names), or None when it is not a comfort signal."""
    _, leaf = _split_topic(topic)
    last = leaf.split("/")[-1] if leaf else ""
    first = leaf.split("/")[0] if leaf else ""
    if msgtype == "sensor_msgs/msg/Imu":
        return ROLE_IMU
    if msgtype == "sensor_msgs/msg/NavSatFix":
        return ROLE_FIX
    if msgtype in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/TwistStamped"):
        return ROLE_VELOCITY
    if msgtype in _SCALAR_TYPES:
        if last in _IMU_LEAVES or first == "imu":
            return ROLE_IMU
        if last in _VELOCITY_LEAVES:
            return ROLE_VELOCITY
        if last in _ACCEL_LEAVES:
            return ROLE_ACCELERATION
        if last in _DISTANCE_LEAVES:
            return ROLE_DISTANCE
    return None


_TYPE_RANK = {  # lower is preferred within one role
    "sensor_msgs/msg/Imu": 0, "sensor_msgs/msg/NavSatFix": 0, "nav_msgs/msg/Odometry": 1,
    "geometry_msgs/msg/TwistStamped": 1, "std_msgs/msg/Float64": 2, "std_msgs/msg/Float32": 2,
}


def select_topics(connections: Sequence[Tuple[str, str, int]]) -> Tuple[Optional[str], Dict[str, Tuple[str, str]],
                                                                        List[str]]:
    """Choose the namespace and one topic per role.

    The namespace with the most roles (then the most messages) wins; a role missing there is taken from a
    namespace that shares its first component (``/actor2`` for ``/actor2/actor2``), with a note.

    Args:
        connections: ``(topic, msgtype, message_count)`` of every connection.

    Returns:
        ``(namespace, {role: (topic, msgtype)}, notes)``.
    """
    by_ns = {}  # type: Dict[str, Dict[str, List[Tuple[int, int, str, str]]]]
    for topic, msgtype, count in connections:
        role = classify_topic(topic, msgtype)
        if role is None:
            continue
        ns, _ = _split_topic(topic)
        by_ns.setdefault(ns, {}).setdefault(role, []).append((_TYPE_RANK.get(msgtype, 9), -count, topic, msgtype))
    notes = []  # type: List[str]
    if not by_ns:
        return None, {}, notes

    def score(ns: str) -> Tuple[int, int, int]:
        roles = by_ns[ns]
        key = int(ROLE_IMU in roles) + int(ROLE_FIX in roles or ROLE_VELOCITY in roles)
        return key, len(roles), sum(-c[1] for cands in roles.values() for c in cands)

    namespace = max(sorted(by_ns), key=score)
    if len(by_ns) > 1:
        others = [ns for ns in sorted(by_ns) if ns != namespace]
        notes.append("namespace %s chosen; also present: %s" % (namespace, ", ".join(others)))
    head = namespace.strip("/").split("/")[0]
    chosen = {}  # type: Dict[str, Tuple[str, str]]
    for role in (ROLE_IMU, ROLE_FIX, ROLE_VELOCITY, ROLE_ACCELERATION, ROLE_DISTANCE):
        cands = by_ns[namespace].get(role)
        if not cands:
            related = [ns for ns in sorted(by_ns) if ns != namespace and ns.strip("/").split("/")[0] == head
                       and role in by_ns[ns]]
            if related:
                cands = by_ns[related[0]][role]
                notes.append("%s topic taken from related namespace %s" % (role, related[0]))
        if cands:
            _, _, topic, msgtype = sorted(cands)[0]
            chosen[role] = (topic, msgtype)
    return namespace, chosen, notes


def _stamp(msg) -> Optional[float]:
    header = getattr(msg, "header", None)
    if header is None:
        return None
    st = header.stamp
    sec = getattr(st, "sec", getattr(st, "secs", 0))
    nsec = getattr(st, "nanosec", getattr(st, "nsecs", 0))
    value = float(sec) + float(nsec) * 1e-9
    return value if value > 0 else None


def _scalar(msg, msgtype: str, role: str) -> Tuple[float, ...]:
    """The number(s) a message contributes: yaw rate, speed, (lat, lon, status), ..."""
    if msgtype in _SCALAR_TYPES:
        return (float(msg.data),)
    if msgtype == "sensor_msgs/msg/Imu":
        return (float(msg.angular_velocity.z),)
    if msgtype == "sensor_msgs/msg/NavSatFix":
        return (float(msg.latitude), float(msg.longitude), float(msg.status.status))
    if msgtype == "nav_msgs/msg/Odometry":
        lin = msg.twist.twist.linear
        return (float(np.hypot(lin.x, lin.y)),)
    if msgtype == "geometry_msgs/msg/TwistStamped":
        lin = msg.twist.linear
        return (float(np.hypot(lin.x, lin.y)),)
    raise BagReadError("unsupported message type %s for %s" % (msgtype, role))  # pragma: no cover


def read_bag(path: str, time_base: str = "auto") -> BagSignals:
    """Read the comfort signals of one ROS 1 bag.

    Args:
        path: bag file.
        time_base: ``"receive"`` uses the bag's receive times; ``"header"`` uses message header stamps where a
            message has one; ``"auto"`` uses header stamps only when every selected topic carries them
            (mixing the two clocks would misalign the signals), else receive times.

    Returns:
        A :class:`BagSignals`; an empty bag or missing topics give None fields and notes, not an exception.

    Raises:
        BagReadError: the file is missing or is not a readable ROS 1 bag.
        ValueError: ``time_base`` is not one of the three names.
    """
    if time_base not in ("auto", "receive", "header"):
        raise ValueError("time_base must be auto, receive or header, got %r" % time_base)
    try:
        from rosbags.rosbag1 import Reader, ReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - rosbags is a pinned dependency
        raise BagReadError("the rosbags library is needed to read bags (%s)" % exc) from None
    if os.path.isdir(path):
        raise BagReadError("%s: is a directory, not a bag" % path)
    if not os.path.isfile(path):
        raise BagReadError("%s: no such file" % path)
    store = get_typestore(Stores.ROS1_NOETIC)
    try:
        with Reader(path) as reader:
            conns = [(c.topic, c.msgtype, int(c.msgcount)) for c in reader.connections]
            namespace, chosen, notes = select_topics(conns)
            start = end = None  # type: Optional[float]
            if reader.message_count:
                start, end = reader.start_time * 1e-9, reader.end_time * 1e-9
            raw = {}  # type: Dict[str, List[Tuple[float, Optional[float], Tuple[float, ...]]]]
            topic_role = {topic: role for role, (topic, _) in chosen.items()}
            wanted = [c for c in reader.connections if c.topic in topic_role]
            bad = 0
            for conn, ts, data in reader.messages(connections=wanted):
                role = topic_role[conn.topic]
                try:
                    msg = store.deserialize_ros1(data, conn.msgtype)
                except Exception:  # noqa: BLE001 - rosbags raises several types for a bad payload
                    bad += 1
                    continue
                raw.setdefault(role, []).append((ts * 1e-9, _stamp(msg), _scalar(msg, conn.msgtype, role)))
            if bad:
                notes.append("%d messages could not be deserialized and were skipped" % bad)
    except ReaderError as exc:
        raise BagReadError("%s: not a readable ROS 1 bag (%s)" % (path, exc)) from None
    except (OSError, EOFError, KeyError, IndexError) as exc:
        raise BagReadError("%s: damaged bag (%s: %s)" % (path, type(exc).__name__, exc)) from None

    if not conns:
        notes.append("empty bag (no connections, no messages)")
    elif not chosen:
        notes.append("no comfort topics (imu, GPS fix, velocity) among: %s"
                     % ", ".join(sorted(c[0] for c in conns)))
    use_header = False
    if time_base == "header":
        use_header = True
    elif time_base == "auto" and raw:
        use_header = all(all(h is not None for _, h, _ in rows) for rows in raw.values())
    base = "header" if use_header else "receive"

    def series(role: str) -> Optional[TopicSeries]:
        rows = raw.get(role)
        if role not in chosen:
            return None
        topic, msgtype = chosen[role]
        if not rows:
            notes.append("%s topic %s has no messages" % (role, topic))
            return None
        t = np.array([(h if (use_header and h is not None) else r) for r, h, _ in rows], dtype=np.float64)
        v = np.array([vals[0] for _, _, vals in rows], dtype=np.float64)
        order = np.argsort(t, kind="stable")
        return TopicSeries(topic, msgtype, t[order], v[order])

    fixes = None  # type: Optional[FixSeries]
    if ROLE_FIX in chosen and raw.get(ROLE_FIX):
        rows = raw[ROLE_FIX]
        t = np.array([(h if (use_header and h is not None) else r) for r, h, _ in rows], dtype=np.float64)
        arr = np.array([vals for _, _, vals in rows], dtype=np.float64)
        order = np.argsort(t, kind="stable")
        fixes = FixSeries(chosen[ROLE_FIX][0], t[order], arr[order, 0], arr[order, 1],
                          arr[order, 2].astype(np.int64))
    elif ROLE_FIX in chosen:
        notes.append("GPS fix topic %s has no messages" % chosen[ROLE_FIX][0])
    imu = series(ROLE_IMU)
    vel = series(ROLE_VELOCITY)
    acc = series(ROLE_ACCELERATION)
    dist = series(ROLE_DISTANCE)
    if conns and chosen:
        if imu is None and ROLE_IMU not in chosen:
            notes.append("no IMU / yaw-rate topic")
        if fixes is None and vel is None and ROLE_FIX not in chosen and ROLE_VELOCITY not in chosen:
            notes.append("no GPS fix or velocity topic")
    return BagSignals(path=str(path), namespace=namespace, topics=tuple(conns), start=start, end=end, imu=imu,
                      fixes=fixes, velocity=vel, acceleration=acc, distance=dist, time_base=base,
                      notes=tuple(notes))
