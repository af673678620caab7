"""The dashboard's web application (tornado): routes, the token check, the page, the browser's websocket.

ROS-free: every request is served by a *backend* (``lane_following.ros.dashboard_node.DashboardNode``; a fake
in the unit tests) with these members:

    access (:class:`lane_following.dashboard.Access`), controller (str), fps (float), loop (the IOLoop),
    executor (for blocking calls), lock, status (dict), series ({name: Series}), clients (set of sockets),
    image_topics (list); discover_soon(force), describe() -> list, set_value(node, name, value) -> dict, estop(on),
    preset(node) -> str, load_preset(node, text) -> dict, watch(socket, topic, on), pump(topic),
    release_unwatched().

Read-only requests (the page, ``GET /api/servers``, ``GET /api/preset``) need no token; every
state-changing request (``POST /api/set``, ``/api/arm``, ``/api/estop``, ``/api/preset``) is refused with 403
unless its :data:`~lane_following.dashboard.TOKEN_HEADER` carries the token. The websocket carries only
view requests and frame acknowledgements (no state change); tornado refuses cross-origin websockets.
"""
from __future__ import annotations

import json
import os
import time
from typing import Any, Dict

import tornado.web
import tornado.websocket

from lane_following.dashboard import TOKEN_HEADER, FrameGate, token_ok
from lane_following.params import ConfigError


def make_app(backend: Any, static: str) -> tornado.web.Application:
    """The application serving ``static`` (index.html, app.js, style.css) over ``backend``."""
    return tornado.web.Application([
        (r"/", _Index, {"node": backend, "static": static}),
        (r"/ws", Socket, {"node": backend}),
        (r"/api/servers", _Servers, {"node": backend}),
        (r"/api/set", _Set, {"node": backend}),
        (r"/api/arm", _Arm, {"node": backend}),
        (r"/api/estop", _Estop, {"node": backend}),
        (r"/api/preset", _Preset, {"node": backend}),
        (r"/static/(.*)", tornado.web.StaticFileHandler, {"path": static}),
    ])


class _Handler(tornado.web.RequestHandler):
    def initialize(self, node: Any, **_: Any) -> None:
        self.node = node

    def check_token(self) -> bool:
        if token_ok(self.node.access, self.request.headers.get(TOKEN_HEADER)):
            return True
        self.set_status(403)
        self.finish({"ok": False, "reason": "missing or wrong token (header %s)" % TOKEN_HEADER})
        return False

    def body(self) -> Dict[str, Any]:
        try:
            data = json.loads(self.request.body or b"{}")
        except ValueError:
            data = None
        if not isinstance(data, dict):
            raise tornado.web.HTTPError(400, "expected a JSON object")
        return data

    async def run(self, fn: Any, *args: Any) -> Any:
        return await self.node.loop.run_in_executor(self.node.executor, fn, *args)


class _Index(_Handler):
    def initialize(self, node: Any, static: str = "") -> None:  # noqa: D401
        self.node = node
        self.static = static

    def get(self) -> None:
        with open(os.path.join(self.static, "index.html"), "r") as fh:
            page = fh.read()
        config = {"token": self.node.access.token if self.node.access.embed_token else None,
                  "controller": self.node.controller, "fps": self.node.fps, "tokenHeader": TOKEN_HEADER}
        self.set_header("Cache-Control", "no-store")
        self.write(page.replace("/*CONFIG*/null", json.dumps(config)))


class _Servers(_Handler):
    def get(self) -> None:
        self.node.discover_soon(force=True)
        self.finish({"servers": self.node.describe(), "images": self.node.image_topics})


class _Set(_Handler):
    async def post(self) -> None:
        if not self.check_token():
            return
        data = self.body()
        self.finish(await self.run(self.node.set_value, str(data.get("node")), str(data.get("name")),
                                   data.get("value")))


class _Arm(_Handler):
    async def post(self) -> None:
        if not self.check_token():
            return
        on = bool(self.body().get("on"))
        self.finish(await self.run(self.node.set_value, self.node.controller, "drive_on", on))


class _Estop(_Handler):
    def post(self) -> None:  # on the IOLoop itself: never queued behind a slow reconfigure call
        if not self.check_token():
            return
        on = bool(self.body().get("on", True))
        self.node.estop(on)
        self.finish({"ok": True, "estop": on})


class _Preset(_Handler):
    async def get(self) -> None:
        node = self.get_argument("node")
        try:
            text = await self.run(self.node.preset, node)
        except (ConfigError, KeyError) as exc:
            self.set_status(400)
            self.finish({"ok": False, "reason": str(exc)})
            return
        self.set_header("Content-Type", "text/yaml; charset=utf-8")
        self.set_header("Content-Disposition", 'attachment; filename="%s.yaml"' % node.strip("/").replace("/", "_"))
        self.finish(text)

    async def post(self) -> None:
        if not self.check_token():
            return
        node = self.get_argument("node")
        try:
            result = await self.run(self.node.load_preset, node, self.request.body.decode("utf-8"))
        except (ConfigError, KeyError) as exc:
            result = {"ok": False, "reason": str(exc)}
        self.finish(result)


class Socket(tornado.websocket.WebSocketHandler):
    """One browser: status, plot points and parameter updates pushed; frames of the views it watches."""

    def initialize(self, node: Any) -> None:
        self.node = node
        self.gates: Dict[str, FrameGate] = {}
        self.sent_seq: Dict[str, int] = {}

    def open(self) -> None:
        self.node.clients.add(self)
        self.node.discover_soon(force=True)
        self.send_text(json.dumps({"type": "servers", "servers": self.node.describe(),
                                   "images": self.node.image_topics}))
        with self.node.lock:
            status = dict(self.node.status)
        self.send_text(json.dumps({"type": "status", "status": status}))
        with self.node.lock:  # the plots' last 30 s, so a new page has its history at once
            points = {name: list(s.points) for name, s in self.node.series.items()}
        self.send_text(json.dumps({"type": "history", "now": time.monotonic(), "points": points}))

    def on_message(self, message: Any) -> None:
        try:
            data = json.loads(message)
        except ValueError:
            return
        kind, topic = data.get("type"), str(data.get("topic", ""))
        if kind == "watch":
            self.node.watch(self, topic, bool(data.get("on", True)))
            self.sent_seq.pop(topic, None)
            self.node.pump(topic)
        elif kind == "ack" and topic in self.gates:
            self.gates[topic].acked()
            self.node.pump(topic)

    def on_close(self) -> None:
        self.node.clients.discard(self)
        self.gates.clear()
        self.node.release_unwatched()

    def send_text(self, text: str) -> None:
        try:
            self.write_message(text)
        except tornado.websocket.WebSocketClosedError:
            self.node.clients.discard(self)

    def send_binary(self, data: bytes) -> None:
        try:
            self.write_message(data, binary=True)
        except tornado.websocket.WebSocketClosedError:
            self.node.clients.discard(self)


