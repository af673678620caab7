"""Node ``optional_launch``: start another package's launch file or executable only where it is installed.

The original REU launch included the Dataspeed DBW driver and started rqt_reconfigure; neither is installed on a
development machine (nor on this one), and ``<include>`` of a missing package aborts the whole launch.
``lane_following.launch`` therefore starts this node instead, which resolves the target and then *becomes* it
(``exec``), inside the same ROS namespace (roslaunch honours ``ROS_NAMESPACE``, which the parent roslaunch set for
this node):

    optional_launch --launch dbw_polaris_can/launch/dbw.launch --mode auto
    optional_launch --run rqt_reconfigure/rqt_reconfigure --mode auto --display

``--mode auto``: a missing package (or, with ``--display``, no ``DISPLAY``/``WAYLAND_DISPLAY``) is logged and the
node exits 0; ``--mode true``: a missing target is an error (exit 2). The resolution is
:func:`resolve` (no ROS needed but ``rospkg``); unit test ``test/unit/test_optional_launch.py``.
"""
from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from typing import Callable, List, Optional, Sequence, Tuple

MODES = ("auto", "true")


@dataclass(frozen=True)
class Resolved:
    """What to run: ``argv`` to exec, or ``None`` with the reason it is skipped."""

    argv: Optional[List[str]]
    reason: str


def _split(target: str) -> Tuple[str, str]:
    if "/" not in target.strip("/"):
        raise ValueError("expected PACKAGE/PATH, got %r" % target)
    package, rest = target.strip("/").split("/", 1)
    return package, rest


def resolve(launch: Optional[str] = None, run: Optional[str] = None, display: bool = False,
            env: Optional[dict] = None, find_package: Optional[Callable[[str], str]] = None) -> Resolved:
    """Resolve ``--launch PACKAGE/PATH`` (or an absolute path) or ``--run PACKAGE/EXECUTABLE``.

    Args:
        launch: a launch file: an absolute path, or ``PACKAGE/relative/path.launch``.
        run: ``PACKAGE/EXECUTABLE`` for ``rosrun``.
        display: the target is a GUI: skip without a display.
        env: the environment (default ``os.environ``).
        find_package: package name -> its path; raises on a missing package (default: rospkg).

    Raises:
        ValueError: neither or both of launch/run, or a malformed target.
    """
    if (launch is None) == (run is None):
        raise ValueError("give exactly one of --launch and --run")
    env = os.environ if env is None else env
    if find_package is None:
        import rospkg

        pack = rospkg.RosPack()
        find_package = pack.get_path
    if display and not (env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")):
        return Resolved(None, "no display (DISPLAY / WAYLAND_DISPLAY unset)")
    if launch is not None:
        if os.path.isabs(launch):
            if not os.path.isfile(launch):
                return Resolved(None, "launch file %s does not exist" % launch)
            return Resolved(["roslaunch", "--wait", launch], "launch file %s" % launch)
        package, rel = _split(launch)
        try:
            path = os.path.join(find_package(package), rel)
        except Exception:  # rospkg.ResourceNotFound, or whatever the injected finder raises
            return Resolved(None, "package %s is not installed" % package)
        if not os.path.isfile(path):
            return Resolved(None, "package %s has no %s" % (package, rel))
        return Resolved(["roslaunch", "--wait", path], "launch file %s" % path)
    assert run is not None
    package, executable = _split(run)
    try:
        find_package(package)
    except Exception:
        return Resolved(None, "package %s is not installed" % package)
    return Resolved(["rosrun", package, executable], "rosrun %s %s" % (package, executable))


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="optional_launch", description=__doc__.split("\n\n")[0])
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--launch", help="PACKAGE/PATH.launch or an absolute path")
    target.add_argument("--run", help="PACKAGE/EXECUTABLE (rosrun)")
    parser.add_argument("--mode", type=str.lower, choices=MODES, default="auto",
                        help="auto: skip what is not installed; true: a missing target is an error")
    parser.add_argument("--display", action="store_true", help="a GUI: skip without a display")
    return parser.parse_args(list(argv))


def main(argv: Optional[Sequence[str]] = None) -> int:
    # roslaunch appends __name:= / __log:= remapping arguments: drop them before parsing.
    args = parse_args([a for a in (sys.argv[1:] if argv is None else argv) if ":=" not in a])
    try:
        resolved = resolve(launch=args.launch, run=args.run, display=args.display)
    except ValueError as exc:
        print("optional_launch: %s" % exc, file=sys.stderr)
        return 2
    if resolved.argv is None:
        if args.mode == "true":
            print("optional_launch: required but not available: %s" % resolved.reason, file=sys.stderr)
            return 2
        print("optional_launch: skipped: %s" % resolved.reason)
        return 0
    print("optional_launch: starting %s" % resolved.reason)
    sys.stdout.flush()
    os.execvp(resolved.argv[0], resolved.argv)
    return 0  # pragma: no cover - exec does not return
