"""Where the package's data files (config/, models/) are: the source tree, or the installed share dir."""
from __future__ import annotations

import os
from typing import Any, Dict, Optional

_HERE = os.path.dirname(os.path.abspath(__file__))


def package_root() -> str:
    """The directory holding ``package.xml``, ``config/`` and ``models/``.

    The source checkout (``src/lane_following`` -> two levels up) or ``$LANE_FOLLOWING_SHARE``.

    Raises:
        FileNotFoundError: neither is found.
    """
    env = os.environ.get("LANE_FOLLOWING_SHARE")
    for cand in ([env] if env else []) + [os.path.dirname(os.path.dirname(_HERE))]:
        if cand and os.path.isfile(os.path.join(cand, "package.xml")):
            return cand
    raise FileNotFoundError("lane_following data files not found; set LANE_FOLLOWING_SHARE to the package dir")


def resource(*parts: str) -> str:
    return os.path.join(package_root(), *parts)


def load_yaml(path: str) -> Dict[str, Any]:
    import yaml

    with open(path) as fh:
        data = yaml.safe_load(fh)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError("%s: expected a mapping at the top level" % path)
    return data


def load_preset(algorithm: str, path: Optional[str] = None) -> Dict[str, Any]:
    """The per-algorithm preset (sections preprocessor, lane_detector, vehicle_controller, simulator)."""
    path = path or resource("config", "presets", "%s.yaml" % algorithm)
    if not os.path.isfile(path):
        raise FileNotFoundError("no preset for %r at %s" % (algorithm, path))
    return load_yaml(path)
