"""Where the package's data files (config/, models/) are: the source tree, or the installed share dir.

Presets (``config/presets``) are read by :mod:`lane_following.presets`.  Paths are resolved from the real
location of this file (``os.path.realpath``), never through the catkin workspace's link to the package
(``.ws/src/lane_following``, one symlink or a folder of symlinks): data beside the repository
(``../shared/data``) is found the same way whether the package was imported from the checkout or from ``.ws``.
"""
from __future__ import annotations

import os

_HERE = os.path.dirname(os.path.realpath(__file__))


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


def shared_data_dir() -> str:
    """The reference data folder (not shipped): ``$LANE_FOLLOWING_DATA``, else ``../shared/data`` beside the
    repository (resolved from the package's real path; it may not exist, the caller says what it needs)."""
    env = os.environ.get("LANE_FOLLOWING_DATA")
    if env:
        return os.path.realpath(env)
    try:
        root = package_root()
    except FileNotFoundError:
        root = os.path.dirname(os.path.dirname(_HERE))
    return os.path.join(os.path.dirname(os.path.realpath(root)), "shared", "data")
