"""Foxglove bridge node: a Foxglove WebSocket server (``foxglove-sdk``) for the Foxglove app on ``ws://HOST:8765``.

Channels (advertised at start; a ROS topic is subscribed only while a Foxglove client subscribes its channel):
    image topics (``image_raw``, ``lane/preprocessed``, ``lane/preprocessed/debug``, ``lane/debug``) as
    ``foxglove.CompressedImage`` (JPEG, encoded once per frame); ``lane/center`` (the lane estimate),
    ``vehicle/steering_cmd``, ``vehicle/ulc_cmd``, ``vehicle/ulc_report``, ``vehicle/dbw_enabled`` and the
    controller's ``~status`` as JSON.
Parameters (the SDK's Parameters capability): every dynamic_reconfigure parameter of every server, named
    ``/NODE/PARAM``; a set goes through the dynamic_reconfigure client and the reply carries the value the
    server accepted (a refused value comes back unchanged).
Parameters of this node: ~host (127.0.0.1; the Foxglove protocol has no access token, so another address is
    refused unless ~allow_remote is true), ~port (8765; 0: any free port, then ~port_bound says which),
    ~fps (10, per image channel).
"""
from __future__ import annotations

import json
import threading
import time
from typing import Any, Dict, List, Optional

import cv2
import foxglove
import rosgraph
import rospy
from dynamic_reconfigure.client import Client
from foxglove import Capability, Parameter
from foxglove.channels import CompressedImageChannel
from foxglove.messages import CompressedImage, Timestamp
from sensor_msgs.msg import Image
from std_msgs.msg import Bool, String

from lane_following.dashboard import coerce, is_loopback, reconfigure_servers, widgets_from_description
from lane_following.imgmsg import image_to_bgr
from lane_following.msg import LaneCenter, SteeringCmd, UlcCmd, UlcReport

IMAGE_TOPICS = ("image_raw", "lane/preprocessed", "lane/preprocessed/debug", "lane/debug")
JSON_TOPICS = (("lane/center", LaneCenter), ("vehicle/steering_cmd", SteeringCmd), ("vehicle/ulc_cmd", UlcCmd),
               ("vehicle/ulc_report", UlcReport), ("vehicle/dbw_enabled", Bool))
DISCOVERY_PERIOD = 2.0  # s
JPEG_QUALITY = 80


def msg_to_dict(msg: Any) -> Any:
    """A genpy message as plain JSON values (headers' stamps as ``{sec, nsec}``)."""
    if hasattr(msg, "__slots__"):
        return {name: msg_to_dict(getattr(msg, name)) for name in msg.__slots__}
    if hasattr(msg, "secs") and hasattr(msg, "nsecs"):
        return {"sec": int(msg.secs), "nsec": int(msg.nsecs)}
    if isinstance(msg, (list, tuple)):
        return [msg_to_dict(v) for v in msg]
    if isinstance(msg, bytes):
        return list(msg)
    if isinstance(msg, float) and msg != msg:
        return None  # NaN is not JSON
    return msg


class _Listener(foxglove.ServerListener):
    def __init__(self, node: "FoxgloveNode") -> None:
        self.node = node

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.node.subscribed(channel.topic, True)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.node.subscribed(channel.topic, False)

    def on_get_parameters(self, client: Any, param_names: List[str], request_id: Optional[str] = None) -> List[Any]:
        return self.node.get_parameters(param_names)

    def on_set_parameters(self, client: Any, parameters: List[Any], request_id: Optional[str] = None) -> List[Any]:
        return self.node.set_parameters(parameters)


class FoxgloveNode:
    def __init__(self) -> None:
        host = str(rospy.get_param("~host", "127.0.0.1"))
        port = int(rospy.get_param("~port", 8765))
        self.fps = float(rospy.get_param("~fps", 10.0))
        if not is_loopback(host) and not rospy.get_param("~allow_remote", False):
            text = ("%s: refusing to bind %s: the Foxglove protocol has no access token; set ~allow_remote true "
                    "on a trusted network" % (rospy.get_name(), host))
            rospy.logfatal(text)
            raise SystemExit(text)
        self.lock = threading.Lock()
        self.clients: Dict[str, Client] = {}
        self.widgets: Dict[str, Any] = {}
        self.values: Dict[str, Dict[str, Any]] = {}
        self.subs: Dict[str, rospy.Subscriber] = {}
        self.last_sent: Dict[str, float] = {}
        self.image_channels = {rospy.resolve_name(t): CompressedImageChannel(rospy.resolve_name(t))
                               for t in IMAGE_TOPICS}
        self.json_channels = {rospy.resolve_name(t): (foxglove.Channel(rospy.resolve_name(t),
                                                                       message_encoding="json"), ty)
                              for t, ty in JSON_TOPICS}
        status = rospy.resolve_name("/vehicle_controller/status")
        self.json_channels[status] = (foxglove.Channel(status, message_encoding="json"), String)
        self.server = foxglove.start_server(name="lane_following", host=host, port=port,
                                            capabilities=[Capability.Parameters], server_listener=_Listener(self))
        rospy.set_param("~port_bound", int(self.server.port))
        rospy.loginfo("%s: Foxglove WebSocket server on ws://%s:%d", rospy.get_name(), host, self.server.port)
        self.timer = rospy.Timer(rospy.Duration(DISCOVERY_PERIOD), lambda _e: self._discover())
        rospy.on_shutdown(self.server.stop)
        self._discover()

    # -- channels --------------------------------------------------------------------------------------

    def subscribed(self, topic: str, on: bool) -> None:
        with self.lock:
            if on and topic not in self.subs:
                if topic in self.image_channels:
                    self.subs[topic] = rospy.Subscriber(topic, Image, self._on_image, callback_args=topic,
                                                        queue_size=1, buff_size=2 ** 24)
                elif topic in self.json_channels:
                    self.subs[topic] = rospy.Subscriber(topic, self.json_channels[topic][1], self._on_json,
                                                        callback_args=topic, queue_size=5)
            elif not on and topic in self.subs:
                self.subs.pop(topic).unregister()

    def _on_image(self, msg: Image, topic: str) -> None:
        now = time.monotonic()
        if now - self.last_sent.get(topic, -1e9) < 1.0 / self.fps:
            return
        self.last_sent[topic] = now
        ok, buf = cv2.imencode(".jpg", image_to_bgr(msg), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            stamp = Timestamp(sec=int(msg.header.stamp.secs), nsec=int(msg.header.stamp.nsecs))
            self.image_channels[topic].log(CompressedImage(timestamp=stamp, frame_id=msg.header.frame_id,
                                                           data=buf.tobytes(), format="jpeg"))

    def _on_json(self, msg: Any, topic: str) -> None:
        if isinstance(msg, String):
            try:
                data = json.loads(msg.data)
            except ValueError:
                data = {"data": msg.data}
        else:
            data = msg_to_dict(msg)
        self.json_channels[topic][0].log(json.dumps(data))

    # -- parameters ------------------------------------------------------------------------------------

    def _discover(self) -> None:
        try:
            pubs, _subs, srvs = rosgraph.Master(rospy.get_name()).getSystemState()
        except Exception:  # noqa: BLE001 - master gone
            return
        found = reconfigure_servers((t for t, _ in pubs), (s for s, _ in srvs))
        for node in found:
            if node in self.clients:
                continue
            try:
                client = Client(node, timeout=5.0, config_callback=lambda c, n=node: self._on_values(n, c))
                tree = client.get_group_descriptions(timeout=5.0)
            except Exception:  # noqa: BLE001 - not ready; next time
                continue
            if tree is None:
                client.close()
                continue
            values = client.get_configuration(timeout=5.0) or {}
            with self.lock:
                self.clients[node] = client
                self.widgets[node] = {w.name: w for w in widgets_from_description(tree).all_widgets()}
                self.values.setdefault(node, {k: v for k, v in values.items() if k != "groups"})

    def _on_values(self, node: str, config: Dict[str, Any]) -> None:
        values = {k: v for k, v in config.items() if k != "groups"}
        with self.lock:
            self.values[node] = values
        self.server.publish_parameter_values([Parameter("%s/%s" % (node, k), value=v) for k, v in values.items()])

    def _all(self) -> List[Any]:
        with self.lock:
            return [Parameter("%s/%s" % (node, k), value=v) for node, vals in sorted(self.values.items())
                    for k, v in sorted(vals.items())]

    def get_parameters(self, names: List[str]) -> List[Any]:
        params = self._all()
        return [p for p in params if not names or p.name in names]

    def set_parameters(self, parameters: List[Any]) -> List[Any]:
        for p in parameters:
            node, _, name = p.name.rpartition("/")
            with self.lock:
                client, widget = self.clients.get(node), self.widgets.get(node, {}).get(name)
            if client is None or widget is None:
                continue
            try:
                value = coerce(widget, p.get_value() if hasattr(p, "get_value") else p.value)
                reply = client.update_configuration({name: value})
            except Exception as exc:  # noqa: BLE001 - a refused or failed set keeps the old value
                rospy.logwarn("%s: set %s failed: %s", rospy.get_name(), p.name, exc)
                continue
            with self.lock:
                self.values.setdefault(node, {})[name] = reply.get(name)
        names = {p.name for p in parameters}
        return [p for p in self._all() if p.name in names]


def main() -> None:
    rospy.init_node("foxglove_bridge")
    FoxgloveNode()
    rospy.spin()
