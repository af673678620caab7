"""Shared plumbing of the thin ROS nodes: dynamic_reconfigure bridging, safe timers, image messages.

Everything here is ROS-side glue; algorithms live in the core modules.
"""
from __future__ import annotations

import math
import traceback
from typing import Any, Callable, Dict, Optional, Sequence, Tuple, Type

import rospy
from dynamic_reconfigure.server import Server

from lane_following.params import ConfigBase


class ReconfigureBridge:
    """A dynamic_reconfigure server whose values land in frozen core configs.

    The server takes its initial values from the parameter server (YAML under
    ``config/`` loaded by the launch file) and clamps them to the cfg ranges.
    Each request is turned into one instance of every ``config_classes`` entry;
    an invalid combination (:class:`ConfigError`), or a ``ValueError`` raised by
    ``on_change`` while applying it, is logged once per reason and the previous
    valid values are returned to the client, so nothing changes.

    Args:
        cfg_type: the generated ``lane_following.cfg.<Name>Config``.
        config_classes: core dataclasses sharing this cfg's parameters.
        on_change: called with the tuple of new configs (and the raw level) after
            each accepted change, including the first.
    """

    def __init__(self, cfg_type: Any, config_classes: Sequence[Type[ConfigBase]],
                 on_change: Callable[[Tuple[ConfigBase, ...], int], None], namespace: str = "") -> None:
        self._classes = tuple(config_classes)
        self._on_change = on_change
        self._last_good: Optional[Dict[str, Any]] = None
        self.configs: Optional[Tuple[ConfigBase, ...]] = None
        self._reported: set = set()
        self.server = Server(cfg_type, self._callback, namespace=namespace)

    def _callback(self, config: Dict[str, Any], level: int) -> Dict[str, Any]:
        try:
            configs = tuple(cls.from_mapping(config) for cls in self._classes)
            self._apply(configs, level)
        except ValueError as exc:  # ConfigError, or the node could not apply it (e.g. a model file)
            reason = str(exc)
            if reason not in self._reported:
                self._reported.add(reason)
                rospy.logerr("%s: rejected parameter change: %s; keeping the previous values",
                             rospy.get_name(), reason)
            if self._last_good is None:
                # The very first values (from YAML) are invalid: fall back to the cfg defaults.
                configs = tuple(cls() for cls in self._classes)
                self._apply(configs, level)
                good = dict(config)
                for c in configs:
                    good.update(c.as_dict())
                self._last_good = good
            return dict(self._last_good)
        self._last_good = dict(config)
        return config

    def _apply(self, configs: Tuple[ConfigBase, ...], level: int) -> None:
        self._on_change(configs, level)
        self.configs = configs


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


def stamp_to_sec(stamp: Any) -> float:
    return float(stamp.secs) + 1e-9 * float(stamp.nsecs)


def finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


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
