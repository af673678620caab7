"""The dashboard's ROS-free core: widgets from each cfg's description, value checks, presets, access and the
token check on every state-changing request (the real tornado application over a fake backend)."""
from __future__ import annotations

import json
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Dict, List

import pytest

pytest.importorskip("tornado")
import tornado.ioloop  # noqa: E402
import tornado.testing  # noqa: E402

from conftest import REPO  # noqa: E402
from lane_following.dashboard import (TOKEN_HEADER, FrameGate, Series, access_for, coerce, is_loopback,  # noqa: E402
                                      preset_text, reconfigure_servers, token_ok, values_from_preset,
                                      violation,
                                      widgets_from_description)
from lane_following.dashboard_web import make_app  # noqa: E402
from lane_following.params import ConfigError, load_cfg_spec  # noqa: E402

CFG_FILES = sorted((REPO / "cfg").glob("*.cfg"))


def description_tree(path) -> Dict[str, Any]:
    """A cfg's description in the shape ``dynamic_reconfigure.encoding.decode_description`` returns.

    The groups are children of the default group in the order the cfg adds them (their ids); an enum's
    ``edit_method`` is the string the generator stores.
    """
    spec = load_cfg_spec(str(path))
    root: Dict[str, Any] = {"name": "Default", "id": 0, "parent": 0, "type": "", "state": True,
                            "parameters": [], "groups": {}}
    for p in spec.params:
        param = {"name": p.name, "type": p.type, "default": p.default, "level": p.level,
                 "description": p.description, "edit_method": repr(p.edit_method) if p.edit_method else "",
                 "min": {"bool": False, "str": ""}.get(p.type, p.min),
                 "max": {"bool": True, "str": ""}.get(p.type, p.max)}
        if p.group == "Default":
            root["parameters"].append(param)
        else:
            group = root["groups"].setdefault(p.group, {"name": p.group, "id": len(root["groups"]) + 1, "parent": 0,
                                                        "type": "", "state": True, "parameters": [], "groups": {}})
            group["parameters"].append(param)
    return root


@pytest.mark.parametrize("path", CFG_FILES, ids=lambda p: p.stem)
def test_widgets_follow_the_cfg(path) -> None:
    spec = load_cfg_spec(str(path))
    tree = widgets_from_description(description_tree(path))
    widgets = {w.name: w for w in tree.all_widgets()}
    assert sorted(widgets) == sorted(p.name for p in spec.params)
    kinds = {"bool": "checkbox", "int": "int", "double": "slider", "str": "text"}
    for p in spec.params:
        w = widgets[p.name]
        assert w.type == p.type and w.default == p.default and w.description == p.description
        if p.edit_method:
            assert w.kind == "dropdown"
            assert [o.value for o in w.options] == spec.enum_values(p.name)
        else:
            assert w.kind == kinds[p.type], p.name
        if p.type in ("int", "double") and not p.edit_method:
            assert (w.minimum, w.maximum) == (p.min, p.max), p.name
    groups = [g.name for g in tree.groups]
    expected = []
    for p in spec.params:
        if p.group != "Default" and p.group not in expected:
            expected.append(p.group)
    assert groups == expected
    json.dumps(tree.as_dict())  # what the page receives


def _controller_widgets():
    tree = widgets_from_description(description_tree(REPO / "cfg" / "VehicleController.cfg"))
    return {w.name: w for w in tree.all_widgets()}


def test_widget_kinds_of_known_parameters() -> None:
    w = _controller_widgets()
    assert w["drive_on"].kind == "checkbox"
    assert w["sensitivity"].kind == "slider" and w["sensitivity"].minimum == 0.05
    assert w["mode"].kind == "dropdown" and [o.value for o in w["mode"].options] == ["dbw", "twist"]


def test_coerce_and_violation_use_the_servers_words() -> None:
    w = _controller_widgets()
    assert coerce(w["sensitivity"], "0.5") == 0.5
    assert coerce(w["drive_on"], "true") is True
    with pytest.raises(ValueError, match="must be bool"):
        coerce(w["drive_on"], 1)
    with pytest.raises(ValueError, match="must be double"):
        coerce(w["sensitivity"], "abc")
    with pytest.raises(ValueError, match="must be double"):
        coerce(w["sensitivity"], True)
    assert violation(w["sensitivity"], 0.01) == "sensitivity=0.01 is below its minimum 0.05"
    assert violation(w["sensitivity"], float("nan")) == "sensitivity=nan must be finite"
    assert violation(w["sensitivity"], 1.0) is None
    assert "is not one of 'dbw', 'twist'" in violation(w["mode"], "fast")
    pre_tree = widgets_from_description(description_tree(REPO / "cfg" / "Preprocessor.cfg"))
    pre = {x.name: x for x in pre_tree.all_widgets()}
    with pytest.raises(ValueError, match="must be int"):
        coerce(pre["threshold_lower"], 3.5)
    assert coerce(pre["threshold_lower"], 3.0) == 3 and isinstance(coerce(pre["threshold_lower"], 3.0), int)
    assert violation(pre["threshold_lower"], 300) == "threshold_lower=300 is above its maximum 255"


def test_preset_round_trip_in_the_one_format() -> None:
    w = _controller_widgets()
    values = {name: x.default for name, x in w.items()}
    values.update(sensitivity=0.8, speed=1.5)
    text = preset_text("/vehicle_controller", values, w.values())
    assert text.splitlines()[1] == "vehicle_controller:"
    import yaml

    from lane_following.presets import validate_preset

    data = yaml.safe_load(text)
    assert data == {"vehicle_controller": {"sensitivity": 0.8, "speed": 1.5}}  # overrides only
    validate_preset(data, "dbscan")
    assert values_from_preset("/vehicle_controller", text, w.values()) == values


def test_preset_load_is_strict() -> None:
    w = _controller_widgets()
    with pytest.raises(ConfigError, match="sensitivty"):
        values_from_preset("/vehicle_controller", "vehicle_controller: {sensitivty: 0.5}\n", w.values())
    with pytest.raises(ConfigError, match="below its minimum"):
        values_from_preset("/vehicle_controller", "vehicle_controller: {sensitivity: 0.0}\n", w.values())
    with pytest.raises(ConfigError, match="no section 'vehicle_controller'"):
        values_from_preset("/vehicle_controller", "preprocessor: {}\n", w.values())
    with pytest.raises(ConfigError, match="not a preset section"):
        preset_text("/dashboard", {}, w.values())


def test_lane_detector_preset_needs_its_algorithm() -> None:
    tree = widgets_from_description(description_tree(REPO / "cfg" / "Dbscan.cfg"))
    widgets = tree.all_widgets()
    values = {x.name: x.default for x in widgets}
    text = preset_text("/lane_detector", values, widgets, algorithm="dbscan")
    assert values_from_preset("/lane_detector", text, widgets, algorithm="dbscan") == values


def test_access_rules() -> None:
    for host in ("127.0.0.1", "localhost", "::1", "127.0.1.5"):
        assert is_loopback(host)
        a = access_for(host)
        assert a.embed_token and len(a.token) >= 16
    assert access_for("127.0.0.1").token != access_for("127.0.0.1").token
    for host in ("0.0.0.0", "192.168.1.4", "::", "myhost"):
        assert not is_loopback(host)
        with pytest.raises(ConfigError, match="needs a token"):
            access_for(host)
    with pytest.raises(ConfigError, match="at least 16"):
        access_for("0.0.0.0", "short")
    a = access_for("0.0.0.0", "x" * 20)
    assert not a.embed_token and a.token == "x" * 20
    assert token_ok(a, "x" * 20)
    assert not token_ok(a, "x" * 19) and not token_ok(a, None) and not token_ok(a, "")


def test_frame_gate_one_in_flight_and_throttled() -> None:
    g = FrameGate(10.0)
    assert g.ready(0.0)
    g.sent(0.0)
    assert not g.ready(1.0)  # not acknowledged yet
    g.acked()
    assert g.ready(1.0)
    g.sent(1.0)
    g.acked()
    assert not g.ready(1.05) and g.ready(1.1)
    with pytest.raises(ConfigError):
        FrameGate(0.0)


def test_series_keeps_the_window() -> None:
    s = Series(window_s=30.0)
    for t in range(100):
        s.add(float(t), float(t))
    assert s.points[0][0] == 69.0 and len(s.points) == 31
    assert [p[0] for p in s.since(97.0)] == [98.0, 99.0]


class FakeBackend:
    def __init__(self, host: str = "127.0.0.1", token: Any = None) -> None:
        self.access = access_for(host, token)
        self.controller = "/vehicle_controller"
        self.fps = 10.0
        self.loop = None
        self.executor = ThreadPoolExecutor(max_workers=1)
        self.lock = threading.Lock()
        self.status: Dict[str, Any] = {}
        self.series: Dict[str, Series] = {}
        self.clients: set = set()
        self.image_topics: List[str] = []
        self.calls: List[Any] = []

    def describe(self):
        return []

    def discover_soon(self, force=False):
        pass

    def set_value(self, node, name, value):
        self.calls.append(("set", node, name, value))
        return {"ok": True, "accepted": value}

    def estop(self, on):
        self.calls.append(("estop", on))

    def load_preset(self, node, text):
        self.calls.append(("preset", node))
        return {"ok": True}

    def preset(self, node):
        return "vehicle_controller: {}\n"


class TokenCheckTest(tornado.testing.AsyncHTTPTestCase):
    """Every state-changing request without the right token is refused before the backend sees it."""

    def get_app(self):
        self.backend = FakeBackend()
        self.backend.loop = tornado.ioloop.IOLoop.current()
        return make_app(self.backend, str(REPO / "web" / "dashboard"))

    def post(self, path, body, token):
        headers = {TOKEN_HEADER: token} if token is not None else {}
        return self.fetch(path, method="POST", body=json.dumps(body), headers=headers)

    def test_state_changing_requests_need_the_token(self):
        requests = [("/api/set", {"node": "/vehicle_controller", "name": "speed", "value": 1.0}),
                    ("/api/arm", {"on": True}), ("/api/estop", {"on": True}),
                    ("/api/preset?node=/vehicle_controller", {})]
        for path, body in requests:
            for token in (None, "", "wrong-token-wrong-token"):
                r = self.post(path, body, token)
                assert r.code == 403, (path, token, r.code)
                assert TOKEN_HEADER in json.loads(r.body)["reason"]
        assert self.backend.calls == []
        for path, body in requests:
            r = self.post(path, body, self.backend.access.token)
            assert r.code == 200, (path, r.code, r.body)
        assert [c[0] for c in self.backend.calls] == ["set", "set", "estop", "preset"]
        assert self.backend.calls[1] == ("set", "/vehicle_controller", "drive_on", True)  # arm = drive_on

    def test_reading_needs_no_token_and_the_local_page_carries_it(self):
        assert self.fetch("/api/servers").code == 200
        page = self.fetch("/").body.decode()
        assert self.backend.access.token in page
        assert self.fetch("/static/app.js").code == 200


class RemoteTokenTest(tornado.testing.AsyncHTTPTestCase):
    """A non-loopback bind: the page does not contain the token."""

    def get_app(self):
        self.backend = FakeBackend("0.0.0.0", "s3cret-token-0123456789")
        self.backend.loop = tornado.ioloop.IOLoop.current()
        return make_app(self.backend, str(REPO / "web" / "dashboard"))

    def test_page_without_token(self):
        page = self.fetch("/").body.decode()
        assert "s3cret-token-0123456789" not in page and '"token": null' in page
        r = self.fetch("/api/estop", method="POST", body="{}", headers={TOKEN_HEADER: "s3cret-token-0123456789"})
        assert r.code == 200 and self.backend.calls == [("estop", True)]


def test_reconfigure_servers_found_like_rqt_reconfigure() -> None:
    topics = ["/a/parameter_descriptions", "/b/parameter_descriptions", "/rosout"]
    services = ["/a/set_parameters", "/a/get_loggers", "/c/set_parameters", "/b/set_parameters"]
    assert reconfigure_servers(topics, services) == ["/a", "/b"]  # /c has no description topic
