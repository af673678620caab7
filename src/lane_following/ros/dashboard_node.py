"""Dashboard node: one web page to tune and watch the running stack (in place of rqt_reconfigure and
rqt_image_view, which Debian's ROS 1 does not have). Served by tornado on ``http://HOST:PORT``.

- Reconfigure: every dynamic_reconfigure server in the graph (found every 2 s), its widgets built from the
  server's own description (:func:`lane_following.dashboard.widgets_from_description`); a change goes
  through ``dynamic_reconfigure.client``; the page shows the value the server accepted and, when it kept
  its old value, the reason (the node's own "rejected parameter change" line on /rosout, else the range the
  description gives). Save a node's values as a preset section, load one.
- Live views: any ``sensor_msgs/Image`` topic, subscribed only while a browser watches it, JPEG-encoded
  once per frame for all watchers, at most ``~fps`` a second and one frame in flight per browser.
- Plot and status: lane offset, steering command, speed (command and measured), detector time over 30 s;
  the controller's ``~status`` JSON, DBW enabled, topic rates, CPU per node (local nodes, from /proc).
- Arm / disarm (``drive_on`` through reconfigure) and e-stop (``<controller>/estop``, latched Bool).

Subscribes:
    <controller>/status (std_msgs/String), lane/center (LaneCenter), vehicle/steering_cmd, vehicle/ulc_cmd,
    vehicle/ulc_report, vehicle/dbw_enabled, cmd_vel, /rosout; image topics while watched.
Publishes:
    <controller>/estop (std_msgs/Bool, latched); ~url (parameter): the address it serves.
Parameters:
    ~host (str, 127.0.0.1), ~port (int, 8080; 0: any free port), ~token (str; required for a non-loopback host),
    ~fps (double, 10), ~controller (str, /vehicle_controller).
"""
from __future__ import annotations

import asyncio
import collections
import json
import os
import struct
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Deque, Dict, List, Optional, Set, Tuple
from xmlrpc.client import ServerProxy

import cv2
import rosgraph
import rospy
import tornado.httpserver
import tornado.ioloop
import tornado.netutil
import tornado.web
from dynamic_reconfigure.client import Client
from geometry_msgs.msg import Twist
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import Image
from std_msgs.msg import Bool, String

from lane_following.dashboard import (Access, FrameGate, Series, Widget, access_for, coerce, cpu_percent,
                                      preset_text, reconfigure_servers, same_value, values_from_preset, violation,
                                      widgets_from_description)
from lane_following.dashboard_web import make_app
from lane_following.imgmsg import image_to_bgr
from lane_following.msg import LaneCenter, SteeringCmd, UlcCmd, UlcReport
from lane_following.params import ConfigError
from lane_following.resources import resource

DISCOVERY_PERIOD = 2.0  # s: between two looks for reconfigure servers and node pids
IDLE_DISCOVERY_PERIODS = 5  # with no browser connected: one look in this many periods
PUSH_PERIOD = 0.1  # s: status and plot points to the browsers
REJECTION_WAIT = 0.5  # s: how long a refused change waits for the node's /rosout line with the reason
JPEG_QUALITY = 80
SERIES = ("lane_offset", "steering_cmd", "speed_cmd", "speed_meas", "detector_ms")


class _Server:
    """One dynamic_reconfigure server: its client, widgets and last values (values updated by its topic)."""

    def __init__(self, node: str, client: Client, tree: Dict[str, Any]) -> None:
        self.node = node
        self.client = client
        self.widgets = widgets_from_description(tree)
        self.by_name: Dict[str, Widget] = {w.name: w for w in self.widgets.all_widgets()}
        self.values: Dict[str, Any] = {}


class _Feed:
    """An image topic while at least one browser watches it: the newest message and its JPEG."""

    def __init__(self, topic: str, sub: rospy.Subscriber) -> None:
        self.topic = topic
        self.sub = sub
        self.msg: Any = None
        self.seq = 0
        self.jpeg: Optional[bytes] = None
        self.jpeg_seq = -1


class DashboardNode:
    def __init__(self) -> None:
        host = str(rospy.get_param("~host", "127.0.0.1"))
        self.port = int(rospy.get_param("~port", 8080))
        token = str(rospy.get_param("~token", "") or "")
        self.fps = float(rospy.get_param("~fps", 10.0))
        self.controller = rospy.resolve_name(str(rospy.get_param("~controller", "/vehicle_controller")))
        try:
            self.access: Access = access_for(host, token or None)
            FrameGate(self.fps)
        except ConfigError as exc:
            rospy.logfatal("%s: refusing to start: %s" % (rospy.get_name(), exc))
            raise SystemExit(str(exc)) from None
        self.host = host
        asyncio.set_event_loop(asyncio.new_event_loop())  # the IOLoop runs in the main thread
        self.loop = tornado.ioloop.IOLoop.current()
        self.executor = ThreadPoolExecutor(max_workers=4, thread_name_prefix="dashboard")
        self.lock = threading.Lock()  # guards servers, feeds, series, counters (ROS threads vs the IOLoop)
        self.servers: Dict[str, _Server] = {}
        self.feeds: Dict[str, _Feed] = {}
        self.clients: Set[Any] = set()  # dashboard_web.Socket
        self.series = {name: Series() for name in SERIES}
        self.pushed_until = 0.0
        self.status: Dict[str, Any] = {}
        self.dbw_enabled: Optional[bool] = None
        self.counts: Dict[str, Deque[float]] = collections.defaultdict(lambda: collections.deque(maxlen=200))
        self.cpu: Dict[str, Optional[float]] = {}
        self._ticks: Dict[str, Tuple[int, float]] = {}
        self._pids: Dict[str, int] = {}
        self.rejections: Deque[Tuple[float, str, str]] = collections.deque(maxlen=50)
        self.image_topics: List[str] = []
        self._discoveries = 0
        self._discover_lock = threading.Lock()
        self.estop_pub = rospy.Publisher(self.controller + "/estop", Bool, queue_size=1, latch=True)
        self.estop_sent: Optional[bool] = None
        rospy.Subscriber(self.controller + "/status", String, self._on_status, queue_size=5)
        rospy.Subscriber("lane/center", LaneCenter, self._on_lane, queue_size=5)
        rospy.Subscriber("vehicle/steering_cmd", SteeringCmd, self._on_steer, queue_size=5)
        rospy.Subscriber("vehicle/ulc_cmd", UlcCmd, self._on_ulc, queue_size=5)
        rospy.Subscriber("vehicle/ulc_report", UlcReport, self._on_ulc_report, queue_size=5)
        rospy.Subscriber("vehicle/dbw_enabled", Bool, self._on_dbw, queue_size=1)
        rospy.Subscriber("cmd_vel", Twist, self._on_twist, queue_size=5)
        rospy.Subscriber("/rosout", Log, self._on_rosout, queue_size=50)

    # -- ROS callbacks (ROS threads) ---------------------------------------------------------------

    def _add(self, name: str, value: float) -> None:
        if value == value:  # NaN: no point
            with self.lock:
                self.series[name].add(time.monotonic(), value)

    def _count(self, topic: str) -> None:
        with self.lock:
            self.counts[topic].append(time.monotonic())

    def _on_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
        except ValueError:
            return
        with self.lock:
            self.status = status
        self.loop.add_callback(self._broadcast, {"type": "status", "status": status})

    def _on_lane(self, msg: LaneCenter) -> None:
        self._count("lane/center")
        self._add("lane_offset", float(msg.offset))
        self._add("detector_ms", float(msg.processing_ms))

    def _on_steer(self, msg: SteeringCmd) -> None:
        self._add("steering_cmd", float(msg.steering_wheel_angle_cmd))

    def _on_ulc(self, msg: UlcCmd) -> None:
        self._count("vehicle/ulc_cmd")
        self._add("speed_cmd", float(msg.linear_velocity))

    def _on_ulc_report(self, msg: UlcReport) -> None:
        self._add("speed_meas", float(msg.speed_meas))

    def _on_twist(self, msg: Twist) -> None:
        self._count("cmd_vel")
        self._add("speed_cmd", float(msg.linear.x))
        self._add("steering_cmd", float(msg.angular.z))

    def _on_dbw(self, msg: Bool) -> None:
        with self.lock:
            self.dbw_enabled = bool(msg.data)

    def _on_rosout(self, msg: Log) -> None:
        if "rejected parameter change" in msg.msg:
            with self.lock:
                self.rejections.append((time.monotonic(), msg.name, msg.msg))

    def _on_image(self, msg: Image, topic: str) -> None:
        with self.lock:
            feed = self.feeds.get(topic)
            if feed is None:
                return
            feed.msg = msg
            feed.seq += 1
        self._count(topic)
        self.loop.add_callback(self.pump, topic)

    # -- discovery (executor threads) -----------------------------------------------------------------

    def _discover(self) -> None:
        if not self._discover_lock.acquire(blocking=False):
            return  # one look at a time (a forced one may meet the periodic one)
        try:
            self._discover_once()
        finally:
            self._discover_lock.release()

    def _discover_once(self) -> None:
        master = rosgraph.Master(rospy.get_name())
        try:
            pubs, _subs, srvs = master.getSystemState()
            topic_types = dict(master.getTopicTypes())
        except Exception:  # noqa: BLE001 - master gone: rospy shuts down by itself
            return
        published = {t for t, _ in pubs}
        nodes = sorted({n for _, ns in pubs for n in ns})
        found = reconfigure_servers(published, (name for name, _ in srvs))
        changed = False
        for node in found:
            if node in self.servers or node == rospy.get_name():
                continue
            try:
                client = Client(node, timeout=5.0, config_callback=lambda cfg, n=node: self._on_values(n, cfg))
                tree = client.get_group_descriptions(timeout=5.0)
            except Exception:  # noqa: BLE001 - not ready yet; tried again next time
                continue
            if tree is None:
                client.close()
                continue
            server = _Server(node, client, tree)
            values = client.get_configuration(timeout=5.0) or {}
            server.values = {k: v for k, v in values.items() if k != "groups"}
            with self.lock:
                self.servers[node] = server
            changed = True
        for node in [n for n in self.servers if n not in found]:
            with self.lock:
                server = self.servers.pop(node)
            server.client.close()
            changed = True
        images = sorted(t for t, ty in topic_types.items() if ty == "sensor_msgs/Image" and t in published)
        if images != self.image_topics:
            self.image_topics = images
            changed = True
        if changed:
            self.loop.add_callback(self._broadcast, {"type": "servers", "servers": self.describe(),
                                                     "images": self.image_topics})
        if self.clients:
            self._measure_cpu(master, nodes)

    def discover_soon(self, force: bool = False) -> None:
        """Looks for servers (and, while a browser is connected, node pids) in the executor: every
        DISCOVERY_PERIOD while a browser is connected, every IDLE_DISCOVERY_PERIODS-th time otherwise."""
        self._discoveries += 1
        if force or self.clients or self._discoveries % IDLE_DISCOVERY_PERIODS == 1:
            self.loop.run_in_executor(self.executor, self._discover)

    def _measure_cpu(self, master: rosgraph.Master, nodes: List[str]) -> None:
        now = time.monotonic()
        hz = os.sysconf("SC_CLK_TCK")
        for node in nodes:
            pid = self._pids.get(node)
            if pid is None:
                try:
                    code, _, pid = ServerProxy(master.lookupNode(node)).getPid(rospy.get_name())
                except Exception:  # noqa: BLE001 - node gone or slow
                    continue
                if code != 1:
                    continue
                self._pids[node] = pid
            try:
                with open("/proc/%d/stat" % pid) as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
                ticks = int(fields[11]) + int(fields[12])  # utime + stime
            except (OSError, IndexError, ValueError):
                self._pids.pop(node, None)
                continue
            prev = self._ticks.get(node)
            self.cpu[node] = cpu_percent(prev[0] if prev else None, ticks, now - prev[1] if prev else 0.0, hz)
            self._ticks[node] = (ticks, now)

    def _on_values(self, node: str, config: Dict[str, Any]) -> None:
        values = {k: v for k, v in config.items() if k != "groups"}
        with self.lock:
            server = self.servers.get(node)
            if server is not None:
                server.values = values
        self.loop.add_callback(self._broadcast, {"type": "values", "node": node, "values": values})

    def describe(self) -> List[Dict[str, Any]]:
        with self.lock:
            servers = list(self.servers.values())
        return [{"node": s.node, "groups": s.widgets.as_dict(), "values": dict(s.values)} for s in servers]

    # -- requests (executor threads) --------------------------------------------------------------------

    def set_value(self, node: str, name: str, raw: Any) -> Dict[str, Any]:
        """Asks a server to take one value; returns what it accepted and, if refused, why."""
        t0 = time.monotonic()
        server = self.servers.get(node)
        if server is None or name not in server.by_name:
            return {"ok": False, "reason": "no parameter %s on %s" % (name, node)}
        widget = server.by_name[name]
        try:
            value = coerce(widget, raw)
        except ValueError as exc:
            return {"ok": False, "reason": str(exc), "accepted": server.values.get(name)}
        reply = server.client.update_configuration({name: value})
        accepted = reply.get(name)
        out = {"node": node, "name": name, "requested": value, "accepted": accepted,
               "ok": same_value(accepted, value), "ms": 1000.0 * (time.monotonic() - t0)}
        if not out["ok"]:
            out["reason"] = self._rejection_reason(node, t0) or violation(widget, value) or (
                "%s kept %s=%r" % (node, name, accepted))
        return out

    def _rejection_reason(self, node: str, since: float) -> Optional[str]:
        deadline = time.monotonic() + REJECTION_WAIT
        while True:
            with self.lock:
                found = [text for t, n, text in self.rejections if n == node and t >= since]
            if found or time.monotonic() >= deadline:
                return found[-1] if found else None
            time.sleep(0.02)

    def set_values(self, node: str, values: Dict[str, Any]) -> Dict[str, Any]:
        server = self.servers.get(node)
        if server is None:
            return {"ok": False, "reason": "no server %s" % node}
        t0 = time.monotonic()
        reply = server.client.update_configuration(dict(values))
        bad = [k for k, v in values.items() if not same_value(reply.get(k), v)]
        out: Dict[str, Any] = {"ok": not bad, "node": node}
        if bad:
            out["reason"] = self._rejection_reason(node, t0) or "%s kept %s" % (node, ", ".join(bad))
        return out

    def preset(self, node: str) -> str:
        server = self.servers[node]
        return preset_text(node, server.values, server.by_name.values(), self._algorithm(node))

    def load_preset(self, node: str, text: str) -> Dict[str, Any]:
        server = self.servers[node]
        values = values_from_preset(node, text, server.by_name.values(), self._algorithm(node))
        return self.set_values(node, values)

    def _algorithm(self, node: str) -> Optional[str]:
        try:
            return str(rospy.get_param(node + "/algorithm"))
        except KeyError:
            return None

    def estop(self, on: bool) -> None:
        self.estop_pub.publish(Bool(data=bool(on)))
        self.estop_sent = bool(on)

    # -- pushing to the browsers (IOLoop thread) ------------------------------------------------------

    def _broadcast(self, message: Dict[str, Any]) -> None:
        text = json.dumps(message)
        for c in list(self.clients):
            c.send_text(text)

    def _push(self) -> None:
        if not self.clients:
            return
        now = time.monotonic()
        with self.lock:
            points = {name: s.since(self.pushed_until) for name, s in self.series.items()}
            rates = {t: n / 2.0 for t, n in ((t, sum(1 for x in q if x > now - 2.0)) for t, q in self.counts.items())
                     if n}  # over the last 2 s; a topic gone quiet (or no longer watched) drops out
            dbw = self.dbw_enabled
        self.pushed_until = now
        self._broadcast({"type": "tick", "now": now, "points": points, "rates": rates, "dbw_enabled": dbw,
                         "cpu": self.cpu, "estop_sent": self.estop_sent})

    def watch(self, client: Any, topic: str, on: bool) -> None:
        if on:
            client.gates[topic] = FrameGate(self.fps)
            with self.lock:
                if topic not in self.feeds:
                    self.feeds[topic] = _Feed(topic, rospy.Subscriber(
                        topic, Image, self._on_image, callback_args=topic, queue_size=1, buff_size=2 ** 24))
        else:
            client.gates.pop(topic, None)
        self.release_unwatched()

    def release_unwatched(self) -> None:
        watched = {t for c in self.clients for t in c.gates}
        with self.lock:
            for topic in [t for t in self.feeds if t not in watched]:
                self.feeds.pop(topic).sub.unregister()

    def pump(self, topic: str) -> None:
        """Sends the newest frame of ``topic`` to each watcher whose gate is open (encoding it once)."""
        now = time.monotonic()
        with self.lock:
            feed = self.feeds.get(topic)
            if feed is None or feed.msg is None:
                return
            msg, seq = feed.msg, feed.seq
        waiting = []
        for c in list(self.clients):
            gate = c.gates.get(topic)
            if gate is None or c.sent_seq.get(topic) == seq:
                continue
            if not gate.ready(now):
                if not gate.in_flight:
                    waiting.append(gate.last_sent + 1.0 / gate.fps - now if gate.last_sent is not None else 0.0)
                continue
            if feed.jpeg_seq != seq:
                ok, buf = cv2.imencode(".jpg", image_to_bgr(msg), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                if not ok:
                    return
                feed.jpeg, feed.jpeg_seq = buf.tobytes(), seq
            header = json.dumps({"topic": topic, "seq": seq, "stamp": msg.header.stamp.to_sec(),
                                 "width": msg.width, "height": msg.height}).encode()
            gate.sent(now)
            c.sent_seq[topic] = seq
            c.send_binary(struct.pack(">I", len(header)) + header + feed.jpeg)
        if waiting:
            self.loop.call_later(max(0.0, min(waiting)), self.pump, topic)

    # -- serving -----------------------------------------------------------------------------------------

    def app(self) -> tornado.web.Application:
        return make_app(self, resource("web", "dashboard"))

    def run(self) -> None:
        server = tornado.httpserver.HTTPServer(self.app())
        try:
            sockets = tornado.netutil.bind_sockets(self.port, address=self.host)
        except OSError as exc:
            rospy.logfatal("%s: cannot listen on %s:%d: %s", rospy.get_name(), self.host, self.port, exc)
            raise SystemExit(1) from None
        server.add_sockets(sockets)
        port = int(sockets[0].getsockname()[1])  # ~port 0: a free port, chosen by the OS
        url = "http://%s:%d/" % ("[%s]" % self.host if ":" in self.host else self.host, port)
        rospy.set_param("~url", url)
        rospy.loginfo("%s: serving %s%s", rospy.get_name(), url,
                      "" if self.access.embed_token else "?token=<your token>")
        tornado.ioloop.PeriodicCallback(self._push, PUSH_PERIOD * 1000.0).start()
        tornado.ioloop.PeriodicCallback(self.discover_soon, DISCOVERY_PERIOD * 1000.0).start()
        self.discover_soon(force=True)
        rospy.on_shutdown(lambda: self.loop.add_callback(self.loop.stop))
        self.loop.start()
        self.executor.shutdown(wait=False)


def main() -> None:
    rospy.init_node("dashboard")
    DashboardNode().run()
