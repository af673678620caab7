"""Shared plumbing of the thin ROS nodes: dynamic_reconfigure bridging, safe timers, image messages.

Everything here is ROS-side glue; algorithms live in the core modules.
"""
from __future__ import annotations

import ast
import copy
import math
import threading
import time
import traceback
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Type

import rospy
from dynamic_reconfigure.encoding import encode_config, extract_params
from dynamic_reconfigure.server import Server

from lane_following.heap import (  # noqa: F401 - re-exported for the image nodes
    MMAP_THRESHOLD_BYTES,
    TRIM_THRESHOLD_BYTES,
    keep_large_allocations_on_the_heap,
)
from lane_following.params import ConfigBase, ConfigError, unknown_key_message


#: Identical rejections (same reason) within this window are counted, not logged again (s); see RejectionLog.
REJECTION_LOG_WINDOW_S = 1.0


class RejectionLog:
    """Says when a rejected parameter change is logged: every time, except identical repeats in a burst.

    Every rejection is logged, except one whose reason equals a rejection logged less than ``window_s``
    ago: those are counted, and the count is reported with the next logged rejection of that reason. A
    tool retrying a bad value in a tight loop then costs one line a second instead of flooding /rosout
    (and the rosout log on the car) at the service-call rate; a person typing a value sees every refusal.

    Args:
        clock: monotonic seconds (injected by tests).
    """

    def __init__(self, window_s: float = REJECTION_LOG_WINDOW_S, clock: Callable[[], float] = time.monotonic) -> None:
        self.window_s = float(window_s)
        self._clock = clock
        self._last: Dict[str, float] = {}
        self._suppressed: Dict[str, int] = {}

    def message(self, reason: str) -> Optional[str]:
        """The text to log for a rejection with ``reason`` now, or None to stay quiet (an identical repeat)."""
        now = self._clock()
        last = self._last.get(reason)
        if last is not None and now - last < self.window_s:
            self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
            return None
        self._last[reason] = now
        n = self._suppressed.pop(reason, 0)
        if n:
            return "%s (and %d identical rejections in the last %.1f s)" % (reason, n, now - last)
        return reason


def cfg_violations(cfg_type: Any, config: Mapping[str, Any]) -> List[str]:
    """What is wrong with ``config`` against a generated ``<Name>Config`` module: one text per parameter.

    Checked: the type (bool / int / double / str, as the cfg declares it), finiteness, the cfg's min/max
    and enum constants (``edit_method``). Keys the cfg does not have are also reported (``groups``, which
    dynamic_reconfigure adds, is allowed).
    """
    problems: List[str] = []
    names = set()
    for param in extract_params(cfg_type.config_description):
        name, ptype = param["name"], param["type"]
        names.add(name)
        if name not in config:
            continue
        value = config[name]
        expected = {"bool": (bool,), "int": (int,), "double": (int, float), "str": (str,)}.get(ptype, (object,))
        if not isinstance(value, expected) or (ptype in ("int", "double") and isinstance(value, bool)):
            problems.append("%s=%r must be %s" % (name, value, ptype))
            continue
        if ptype == "double" and not math.isfinite(value):
            problems.append("%s=%r must be finite" % (name, value))
            continue
        lo, hi = cfg_type.min.get(name), cfg_type.max.get(name)
        if ptype in ("int", "double"):
            if lo is not None and value < lo:
                problems.append("%s=%r is below its minimum %r" % (name, value, lo))
            elif hi is not None and value > hi:
                problems.append("%s=%r is above its maximum %r" % (name, value, hi))
        if param.get("edit_method"):
            allowed = [c["value"] for c in ast.literal_eval(param["edit_method"])["enum"]]
            if value not in allowed:
                problems.append("%s=%r is not one of %s" % (name, value, ", ".join(repr(a) for a in allowed)))
    for key in sorted(str(k) for k in config if k not in names and k != "groups"):
        problems.append(unknown_key_message(key, sorted(names), _cfg_name(cfg_type)))
    return problems


def _cfg_name(cfg_type: Any) -> str:
    """``lane_following.cfg.PreprocessorConfig`` -> ``Preprocessor`` (the cfg file stem)."""
    name = getattr(cfg_type, "__name__", "").rsplit(".", 1)[-1]
    return name[: -len("Config")] if name.endswith("Config") else name


class StrictServer(Server):
    """dynamic_reconfigure's ``Server`` refusing out-of-range values instead of clamping them.

    The stock server clamps every value to the cfg's min/max in ``_clamp`` before the node's callback sees
    it, both at start (values from the parameter server) and on each request: ``sensitivity -1`` silently
    became 0 and a NaN passed (no comparison is true for NaN). Here ``_clamp`` changes nothing; it raises
    :class:`ConfigError` listing every :func:`cfg_violations`. At start the error propagates (the node does
    not start); on a request the whole change is refused: the server keeps its values, re-publishes them on
    ``parameter_updates`` (so a GUI showing the refused value snaps back) and returns them as the reply.
    """

    def __init__(self, cfg_type: Any, callback: Callable[[Any, int], Any], namespace: str = "",
                 on_reject: Optional[Callable[[Mapping[str, Any], str], None]] = None) -> None:
        self._on_reject = on_reject
        super().__init__(cfg_type, callback, namespace=namespace)

    def _clamp(self, config: Any) -> None:  # called by Server.__init__ and Server.update_configuration
        problems = cfg_violations(self.type, config)
        if problems:
            raise ConfigError("; ".join(problems))

    def update_configuration(self, changes: Mapping[str, Any]) -> Any:
        with self.mutex:
            new_config = copy.deepcopy(self.config)
            new_config.update(changes)
            try:
                self._clamp(new_config)
            except ConfigError as exc:
                if self._on_reject is not None:
                    self._on_reject(changes, str(exc))
                self.update_topic.publish(encode_config(self.config))
                return self.config
            return self._change_config(new_config, self._calc_level(new_config, self.config))


class ReconfigureBridge:
    """A dynamic_reconfigure server whose values land in frozen core configs, refusing bad values.

    Initial values come from the parameter server (a preset loaded by the launch file) over the cfg
    defaults. At start, a key in the node's private namespace that is neither a cfg parameter nor one
    of ``node_params``, a value of the wrong type, out of the cfg range or not finite, a bad enum
    constant, or an invalid combination stops the node (``SystemExit`` naming the parameter, after
    ``rospy.logfatal``): a car must not drive on a silently "corrected" YAML.

    After start, each request is checked the same way (:class:`StrictServer`: nothing is clamped),
    then turned into one instance of every ``config_classes`` entry; a refused value, an invalid
    combination (:class:`ConfigError`) or a ``ValueError`` raised by ``on_change`` while applying it
    is logged with ``rospy.logerr`` every time (identical repeats within 1 s are counted instead, see
    :class:`RejectionLog`), and the previous values stay and are returned to the client.

    Args:
        cfg_type: the generated ``lane_following.cfg.<Name>Config``.
        config_classes: core dataclasses sharing this cfg's parameters.
        on_change: called with the tuple of new configs (and the raw level) after
            each accepted change, including the first.
        node_params: private parameters the node reads itself (e.g. ``algorithm``), not in the cfg.
    """

    def __init__(self, cfg_type: Any, config_classes: Sequence[Type[ConfigBase]],
                 on_change: Callable[[Tuple[ConfigBase, ...], int], None], namespace: str = "",
                 node_params: Sequence[str] = ()) -> None:
        self._classes = tuple(config_classes)
        self._on_change = on_change
        self._last_good: Optional[Dict[str, Any]] = None
        self.configs: Optional[Tuple[ConfigBase, ...]] = None
        self._log = RejectionLog()
        self._check_parameter_server(cfg_type, namespace, node_params)
        try:
            self.server = StrictServer(cfg_type, self._callback, namespace=namespace, on_reject=self._rejected)
        except (ConfigError, ValueError) as exc:
            self._refuse_to_start(str(exc))

    def _check_parameter_server(self, cfg_type: Any, namespace: str, node_params: Sequence[str]) -> None:
        ns = rospy.resolve_name("~" + namespace.lstrip("~") if not namespace.startswith("/") else namespace)
        try:
            present = rospy.get_param(ns, {})
        except KeyError:
            present = {}
        if not isinstance(present, dict):
            return
        values = {k: v for k, v in present.items() if k not in node_params}
        problems = cfg_violations(cfg_type, values)  # all at once: one restart to fix a YAML, not one per key
        if problems:
            self._refuse_to_start("in %s: %s" % (ns, "; ".join(problems)))

    def _refuse_to_start(self, reason: str) -> None:
        text = ("%s: refusing to start: bad initial parameter value(s) from the parameter server (a preset "
                "or <param> in the launch file): %s" % (rospy.get_name(), reason))
        rospy.logfatal(text)
        raise SystemExit(text)

    def _rejected(self, changes: Mapping[str, Any], reason: str) -> None:
        requested = {k: v for k, v in changes.items() if k != "groups"}
        kept = {k: self._last_good.get(k) for k in requested} if self._last_good else {}
        text = self._log.message(reason)
        if text is not None:
            rospy.logerr("%s: rejected parameter change %s: %s; keeping %s", rospy.get_name(),
                         _fmt(requested), text, _fmt(kept))

    def _callback(self, config: Dict[str, Any], level: int) -> Dict[str, Any]:
        try:
            configs = tuple(cls.from_mapping(config) for cls in self._classes)
            self._apply(configs, level)
        except ValueError as exc:  # ConfigError, or the node could not apply it (e.g. a model file)
            if self._last_good is None:
                raise  # the initial values: StrictServer's constructor fails, the node does not start
            changed = {k: v for k, v in config.items() if k != "groups" and self._last_good.get(k) != v}
            self._rejected(changed, str(exc))
            return dict(self._last_good)
        self._last_good = dict(config)
        return config

    def _apply(self, configs: Tuple[ConfigBase, ...], level: int) -> None:
        self._on_change(configs, level)
        self.configs = configs


def _fmt(values: Mapping[str, Any]) -> str:
    return "{%s}" % ", ".join("%s: %r" % (k, v) for k, v in sorted(values.items()))


def safe_timer(period_s: float, body: Callable[[Any], None], on_error: Callable[[BaseException], None]) -> rospy.Timer:
    """A ``rospy.Timer`` whose body cannot die silently.

    An exception in a rospy Timer callback kills the timer thread without a
    trace; here it is logged (throttled) and ``on_error`` is called, which must
    put the node into a safe state (e.g. command speed 0).
    """

    def _wrapped(event: Any) -> None:
        try:
            body(event)
        except Exception as exc:  # noqa: BLE001 - any failure must end in a safe command
            rospy.logerr_throttle(1.0, "%s: timer error: %s\n%s" % (rospy.get_name(), exc, traceback.format_exc()))
            try:
                on_error(exc)
            except Exception as exc2:  # noqa: BLE001
                rospy.logfatal_throttle(1.0, "%s: safe-state handler failed: %s" % (rospy.get_name(), exc2))

    return rospy.Timer(rospy.Duration(period_s), _wrapped)


class WallTicker:
    """Calls ``body(None)`` every ``period_s`` s of wall time in one daemon thread; ``shutdown()`` stops it.

    The drop-in for a wall-clock ``rospy.Timer`` on a fast timer that must be cheap: rospy's Timer builds a
    ``TimerEvent`` and does ``genpy`` Time arithmetic and a ``rospy.sleep`` every tick (about 150-180 us of
    CPU a tick on this project's machine, 1.5-1.8 % of a core at 100 Hz doing nothing), this loop waits on
    ``time.sleep`` until the next tick of a fixed grid on ``time.monotonic`` (about 60 us a tick, mostly
    the wake-up itself; ``Event.wait`` with a timeout cost about 120). ``shutdown`` takes effect at the
    next tick. Ticks keep their phase; a late tick is not caught up with a burst (as rospy's Timer:
    the next one is a period after the late one). Exceptions are handled as in :func:`safe_timer`.
    Sim time (``/use_sim_time``) needs the ROS clock: :func:`heartbeat_timer` then uses ``safe_timer``.

    With ``scheduled=True`` there is no grid: ``body`` returns the delay (s) until its next call, counted from
    its return (``None``, a failure or a value that is not a finite number: ``period_s``; clamped to
    ``[0, period_s]``), so that a deadline that moves (the controller's heartbeat, pushed back by every
    command) costs no wake-ups in between. :attr:`late_peak` is how late the wake-ups have been lately (s):
    the worst lateness of a sleep, decaying by half every :data:`LATE_HALF_LIFE_S` s.
    """

    LATE_HALF_LIFE_S = 10.0

    def __init__(self, period_s: float, body: Callable[[Any], Any], on_error: Callable[[BaseException], None],
                 name: str = "wall_ticker", clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, scheduled: bool = False) -> None:
        if not period_s > 0.0:
            raise ValueError("period_s must be > 0, got %r" % (period_s,))
        self.period_s = float(period_s)
        self.scheduled = bool(scheduled)
        self.late_peak = 0.0  # s, written by the ticking thread only
        self._clock, self._sleep = clock, sleep  # injected by tests
        self._body = body
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period, stop, clock, sleep = self.period_s, self._stop, self._clock, self._sleep
        due = clock() + period
        woke = due
        while True:
            delay = due - clock()
            if delay > 0.0:
                sleep(delay)  # cheaper than Event.wait(timeout), which builds a lock per call
                now = clock()
                late = now - due
                decay = 0.5 ** ((now - woke) / self.LATE_HALF_LIFE_S)
                woke = now
                self.late_peak = max(late, self.late_peak * decay)
            if stop.is_set() or rospy.is_shutdown():
                return
            delay = None
            try:
                delay = self._body(None)
            except Exception as exc:  # noqa: BLE001 - any failure must end in a safe command
                rospy.logerr_throttle(1.0, "%s: timer error: %s\n%s" % (rospy.get_name(), exc, traceback.format_exc()))
                try:
                    self._on_error(exc)
                except Exception as exc2:  # noqa: BLE001
                    rospy.logfatal_throttle(1.0, "%s: safe-state handler failed: %s" % (rospy.get_name(), exc2))
            if self.scheduled:
                if not (isinstance(delay, (int, float)) and 0.0 <= delay <= period):  # NaN fails both
                    delay = 0.0 if isinstance(delay, (int, float)) and delay < 0.0 else period
                due = clock() + delay
                continue
            due += period
            now = clock()
            if due < now:  # fell behind (a loaded machine): the next tick a period from now, no burst
                due = now + period

    def shutdown(self, wait_s: float = 0.0) -> None:
        """Stop ticking; with ``wait_s``, wait up to that long for a tick in progress to end (not from a tick)."""
        self._stop.set()
        if wait_s > 0.0 and threading.current_thread() is not self._thread:
            self._thread.join(wait_s)

    def is_alive(self) -> bool:
        return self._thread.is_alive()


def heartbeat_timer(period_s: float, body: Callable[[Any], None], on_error: Callable[[BaseException], None]) -> Any:
    """A :class:`WallTicker` on wall time, :func:`safe_timer` (a ``rospy.Timer`` on ``/clock``) on sim time.

    For the fast timers of the pipeline: the controller's heartbeat, an asynchronous detector's publisher.
    """
    if rospy.rostime.is_wallclock():
        return WallTicker(period_s, body, on_error, name="heartbeat")
    return safe_timer(period_s, body, on_error)


def stamp_to_sec(stamp: Any) -> float:
    return float(stamp.secs) + 1e-9 * float(stamp.nsecs)


def finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def set_cv_threads(threads: int) -> None:
    """``cv2.setNumThreads`` for this node, chosen per node (see each node's ``CV_THREADS``).

    OpenCV's default pool has one thread per core. On the small ROI images of the pipeline (640x264) a
    parallel call costs more in waking and joining threads than it saves, and the pipeline's nodes run
    concurrently on the same few cores, each already keeping a core busy; one thread per node avoids the
    oversubscription.
    """
    import cv2

    cv2.setNumThreads(int(threads))


def has_subscribers(pub: rospy.Publisher) -> bool:
    return pub.get_num_connections() > 0


def image_msg(array: Any, encoding: str, header: Any = None) -> Any:
    """A ``sensor_msgs/Image`` holding ``array`` (see :func:`lane_following.imgmsg.array_to_image`)."""
    from sensor_msgs.msg import Image

    from lane_following.imgmsg import array_to_image

    msg = array_to_image(array, encoding, Image())
    if header is not None:
        msg.header = header
    return msg


def freeze_gc() -> None:
    """Exempt everything loaded at start-up from the cyclic garbage collector's full passes.

    A node that has imported OpenCV, scikit-learn or torch holds a few hundred thousand objects; Python's
    full collection then pauses it for 0.1-0.2 s, longer than the DBW's 100 ms command timeout. Freezing
    them after start-up (``gc.freeze``, Python >= 3.7) removes that pause; later garbage is still collected.
    """
    import gc

    gc.collect()
    gc.freeze()
