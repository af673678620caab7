"""The browser dashboard's ROS-free logic: access rules, widgets from a reconfigure description, presets,
frame flow control and the plot's rolling series (the node is ``lane_following.ros.dashboard_node``).

Widgets are built from a dynamic_reconfigure server's own description as ``dynamic_reconfigure.encoding.
decode_description`` returns it (the group tree ``{"name", "id", "parent", "type", "state", "parameters":
[...], "groups": {name: group}}``, each parameter ``{"name", "type", "default", "min", "max",
"description", "edit_method", "level"}``), so any server found at run time gets its page, as in
rqt_reconfigure: a double is a slider with a numeric entry, an int a stepped slider, a bool a checkbox, an
enum (``edit_method``) a drop-down, a str a text field.

Access: the dashboard binds to the loopback by default; there it makes a random token itself and writes it
into the page it serves (another web site in the same browser cannot read it, so it cannot post to the
dashboard either). A non-loopback bind needs a token given on the command line, which the page does not
contain: the user opens ``http://HOST:PORT/?token=...``. Every state-changing request carries the token
(header :data:`TOKEN_HEADER`) and is refused without the right one (:func:`token_ok`).
"""
from __future__ import annotations

import ast
import hmac
import ipaddress
import math
import secrets
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Deque, Dict, Iterable, List, Mapping, Optional, Tuple

from lane_following.params import ConfigError

#: The request header carrying the access token.
TOKEN_HEADER = "X-Dashboard-Token"
#: A token given on the command line must be at least this long (characters).
MIN_TOKEN_LEN = 16
#: Default throttle of a live image view (frames per second).
DEFAULT_FPS = 10.0
#: The plots' time window (s).
PLOT_WINDOW_S = 30.0


# -- access -------------------------------------------------------------------------------------------

def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1); False for anything else (0.0.0.0 too)."""
    name = host.strip().strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class Access:
    """Who may change state: the token every state-changing request must carry.

    Attributes:
        host: the bind address.
        token: the token to check.
        embed_token: True on a loopback bind (the served page contains the token); False otherwise.
    """

    host: str
    token: str
    embed_token: bool


def access_for(host: str, token: Optional[str] = None) -> Access:
    """The access rule for a bind address and an optional command-line token.

    Raises:
        ConfigError: a non-loopback bind without a token, or a token shorter than :data:`MIN_TOKEN_LEN`.
    """
    if token is not None and token != "":
        if len(token) < MIN_TOKEN_LEN:
            raise ConfigError("the dashboard token must be at least %d characters (got %d)"
                              % (MIN_TOKEN_LEN, len(token)))
        return Access(host, token, embed_token=is_loopback(host))
    if not is_loopback(host):
        raise ConfigError("binding the dashboard to %s (not the loopback) needs a token: give ~token "
                          "(lanefollow dashboard --token ...), at least %d characters" % (host, MIN_TOKEN_LEN))
    return Access(host, secrets.token_urlsafe(24), embed_token=True)


def token_ok(access: Access, given: Optional[str]) -> bool:
    """Whether a request's token is the right one (constant-time comparison)."""
    if not given:
        return False
    return hmac.compare_digest(access.token.encode("utf-8"), str(given).encode("utf-8"))


# -- discovery -----------------------------------------------------------------------------------------

def reconfigure_servers(published_topics: Iterable[str], services: Iterable[str]) -> List[str]:
    """The dynamic_reconfigure servers of a graph: nodes with a ``set_parameters`` service and a
    ``parameter_descriptions`` topic (what rqt_reconfigure looks for), sorted."""
    topics = set(published_topics)
    out = []
    for srv in services:
        if srv.endswith("/set_parameters"):
            node = srv[: -len("/set_parameters")]
            if node + "/parameter_descriptions" in topics:
                out.append(node)
    return sorted(set(out))


# -- widgets --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Option:
    """One constant of an enum parameter."""

    name: str
    value: Any
    description: str


@dataclass(frozen=True)
class Widget:
    """One parameter's control.

    Attributes:
        kind: ``slider`` (double), ``int`` (stepped slider), ``checkbox`` (bool), ``dropdown`` (enum), ``text``.
        type: the cfg type (``double``, ``int``, ``bool``, ``str``).
        minimum, maximum: the cfg range (None for bool/str).
        step: the slider step (1 for int; range / 1000 for double).
    """

    name: str
    kind: str
    type: str
    default: Any
    minimum: Optional[float]
    maximum: Optional[float]
    step: Optional[float]
    description: str
    options: Tuple[Option, ...] = ()

    def as_dict(self) -> Dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "type": self.type, "default": self.default,
                "min": self.minimum, "max": self.maximum, "step": self.step, "description": self.description,
                "options": [{"name": o.name, "value": o.value, "description": o.description} for o in self.options]}


@dataclass(frozen=True)
class WidgetGroup:
    """A cfg group (the root is the server's default group) with its widgets and subgroups."""

    name: str
    widgets: Tuple[Widget, ...]
    groups: Tuple["WidgetGroup", ...] = ()

    def as_dict(self) -> Dict[str, Any]:
        return {"name": self.name, "widgets": [w.as_dict() for w in self.widgets],
                "groups": [g.as_dict() for g in self.groups]}

    def all_widgets(self) -> List[Widget]:
        out = list(self.widgets)
        for g in self.groups:
            out.extend(g.all_widgets())
        return out


def _finite_or_none(value: Any) -> Optional[float]:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def widget_from_param(param: Mapping[str, Any]) -> Widget:
    """The widget of one parameter description (see the module docstring for its keys)."""
    ptype = str(param["type"])
    name = str(param["name"])
    desc = str(param.get("description", ""))
    edit = param.get("edit_method") or ""
    if edit:
        enum = ast.literal_eval(edit)["enum"]
        options = tuple(Option(str(c["name"]), c["value"], str(c.get("description", ""))) for c in enum)
        return Widget(name, "dropdown", ptype, param.get("default"), None, None, None, desc, options)
    if ptype == "bool":
        return Widget(name, "checkbox", ptype, bool(param.get("default")), None, None, None, desc)
    if ptype == "str":
        return Widget(name, "text", ptype, str(param.get("default", "")), None, None, None, desc)
    lo, hi = _finite_or_none(param.get("min")), _finite_or_none(param.get("max"))
    if ptype == "int":
        return Widget(name, "int", ptype, int(param.get("default", 0)), lo, hi, 1.0, desc)
    step = (hi - lo) / 1000.0 if lo is not None and hi is not None and hi > lo else None
    return Widget(name, "slider", ptype, float(param.get("default", 0.0)), lo, hi, step, desc)


def widgets_from_description(tree: Mapping[str, Any]) -> WidgetGroup:
    """The widget tree of a server's group description (``decode_description``'s result), in cfg order."""
    params = tuple(widget_from_param(p) for p in tree.get("parameters", ()))
    children = tree.get("groups", {}) or {}
    subgroups: Iterable[Any] = children.values() if isinstance(children, Mapping) else children
    ordered = sorted(subgroups, key=lambda g: g.get("id", 0))
    return WidgetGroup(str(tree.get("name", "Default")), params,
                       tuple(widgets_from_description(g) for g in ordered))


def coerce(widget: Widget, raw: Any) -> Any:
    """A value from the page (JSON) as the parameter's type, without range checks (the server judges those).

    Raises:
        ValueError: not convertible (the text says why, in the StrictServer's words).
    """
    name = widget.name
    if widget.type == "bool":
        if isinstance(raw, bool):
            return raw
        if isinstance(raw, str) and raw.lower() in ("true", "false"):
            return raw.lower() == "true"
        raise ValueError("%s=%r must be bool" % (name, raw))
    if widget.type == "str":
        return str(raw)
    if isinstance(raw, bool):
        raise ValueError("%s=%r must be %s" % (name, raw, widget.type))
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise ValueError("%s=%r must be %s" % (name, raw, widget.type)) from None
    if widget.type == "int":
        if not value.is_integer():
            raise ValueError("%s=%r must be int" % (name, raw))
        return int(value)
    return value


def violation(widget: Widget, value: Any) -> Optional[str]:
    """Why the server's description says ``value`` is refused (range, finiteness, enum), or None.

    The same words as ``lane_following.ros.common.cfg_violations``; a refused combination is only known
    to the node, which logs it (the dashboard reads that from /rosout).
    """
    name = widget.name
    if widget.type in ("int", "double"):
        if isinstance(value, float) and not math.isfinite(value):
            return "%s=%r must be finite" % (name, value)
        if widget.minimum is not None and value < widget.minimum:
            return "%s=%r is below its minimum %r" % (name, value, _num(widget.minimum, widget.type))
        if widget.maximum is not None and value > widget.maximum:
            return "%s=%r is above its maximum %r" % (name, value, _num(widget.maximum, widget.type))
    if widget.options and value not in [o.value for o in widget.options]:
        return "%s=%r is not one of %s" % (name, value, ", ".join(repr(o.value) for o in widget.options))
    return None


def _num(v: float, ptype: str) -> Any:
    return int(v) if ptype == "int" else v


def same_value(a: Any, b: Any) -> bool:
    """Equality as the server reports it back (doubles compared to 1e-9 relative)."""
    if isinstance(a, float) or isinstance(b, float):
        try:
            return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
        except (TypeError, ValueError):
            return False
    return a == b


# -- presets ------------------------------------------------------------------------------------------

def preset_section_name(node: str) -> Optional[str]:
    """The preset section of a node (its base name, when it is one of the preset sections), else None."""
    from lane_following.presets import SECTIONS

    base = node.rstrip("/").rsplit("/", 1)[-1]
    return base if base in SECTIONS else None


def preset_text(node: str, values: Mapping[str, Any], widgets: Iterable[Widget],
                algorithm: Optional[str] = None) -> str:
    """A node's current values as a preset YAML (the one format, ``lane_following.presets``).

    Only values that differ from the cfg default are written (a preset holds overrides); the result is
    checked with :func:`lane_following.presets.validate_section` before it is returned.

    Raises:
        ConfigError: the node has no preset section, or the values do not validate.
    """
    import yaml

    from lane_following.presets import validate_section

    section = preset_section_name(node)
    if section is None:
        raise ConfigError("%s is not a preset section (sections are named after the nodes)" % node)
    overrides: Dict[str, Any] = {}
    for w in widgets:
        if w.name in values and not same_value(values[w.name], w.default):
            overrides[w.name] = values[w.name]
    validate_section(section, overrides, algorithm, source="%s's current values" % node)
    head = "# preset section of %s, saved from the dashboard (values that differ from the cfg defaults)\n" % node
    return head + yaml.safe_dump({section: overrides}, default_flow_style=False, sort_keys=True)


def values_from_preset(node: str, text: str, widgets: Iterable[Widget],
                       algorithm: Optional[str] = None) -> Dict[str, Any]:
    """The full configuration a preset YAML gives a node: the cfg defaults, overridden by its section.

    Raises:
        ConfigError: not YAML, no section for this node, or the section does not validate (the message
        names the key, as :func:`lane_following.presets.validate_preset` does).
    """
    import yaml

    from lane_following.presets import validate_section

    section = preset_section_name(node)
    if section is None:
        raise ConfigError("%s is not a preset section (sections are named after the nodes)" % node)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError("the preset is not YAML: %s" % exc) from None
    if not isinstance(data, Mapping) or section not in data:
        raise ConfigError("the preset has no section %r (it has: %s)"
                          % (section, ", ".join(str(k) for k in data) if isinstance(data, Mapping) else "nothing"))
    overrides = validate_section(section, data[section], algorithm, source="preset")
    out = {w.name: w.default for w in widgets}
    out.update(overrides)
    return out


# -- live views and plots --------------------------------------------------------------------------------

@dataclass
class FrameGate:
    """Flow control of one browser's image view: at most one frame in flight, at most ``fps`` a second.

    The server calls :meth:`ready` before encoding a frame for this client, :meth:`sent` after sending it,
    and :meth:`acked` when the browser says it has shown it.
    """

    fps: float = DEFAULT_FPS
    in_flight: bool = False
    last_sent: Optional[float] = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 0.0 < self.fps <= 60.0):
            raise ConfigError("fps=%r must be in (0, 60]" % self.fps)

    def ready(self, now: float) -> bool:
        if self.in_flight:
            return False
        return self.last_sent is None or now - self.last_sent >= 1.0 / self.fps - 1e-6

    def sent(self, now: float) -> None:
        self.in_flight = True
        self.last_sent = now

    def acked(self) -> None:
        self.in_flight = False


@dataclass
class Series:
    """One plotted signal over the last ``window_s`` seconds: ``(t, value)`` pairs, oldest first."""

    window_s: float = PLOT_WINDOW_S
    points: Deque[Tuple[float, float]] = field(default_factory=deque)

    def add(self, t: float, value: float) -> None:
        self.points.append((float(t), float(value)))
        while self.points and self.points[0][0] < t - self.window_s:
            self.points.popleft()

    def since(self, t: float) -> List[Tuple[float, float]]:
        return [p for p in self.points if p[0] > t]


def cpu_percent(prev_ticks: Optional[int], ticks: int, dt_s: float, hz: int = 100) -> Optional[float]:
    """CPU use in % of one core from two readings of a process's utime + stime (clock ticks)."""
    if prev_ticks is None or dt_s <= 0 or ticks < prev_ticks:
        return None
    return 100.0 * (ticks - prev_ticks) / hz / dt_s
