"""Where the package's data files (config/, models/) are: the source tree, or the installed share dir.

Presets (``config/presets``) are read by :mod:`lane_following.presets`.
"""
from __future__ import annotations

import os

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
