"""Frame inputs of the ``detect`` and ``preprocess`` commands: the ``--allow-truncated`` switch and its report."""
from __future__ import annotations

import sys
from typing import Any, Sequence

ALLOW_TRUNCATED_HELP = ("use a video that ends before the frame count its container declares (truncated or damaged) "
                        "as far as it goes: a warning, exit code 0; without it the command reports the frames read "
                        "and expected and exits with code 1 (after processing what was read)")


def add_allow_truncated(parser: Any) -> None:
    parser.add_argument("--allow-truncated", action="store_true", help=ALLOW_TRUNCATED_HELP)


def report_truncated(command: str, truncated: Sequence[Any], allowed: bool) -> int:
    """Print one line per :class:`~lane_following.frames.Truncation` to stderr; the exit code (1 = not allowed)."""
    for cut in truncated:
        if allowed:
            print("lanefollow %s: warning: %s" % (command, cut.message()), file=sys.stderr)
        else:
            print("lanefollow %s: error: %s; pass --allow-truncated to accept it" % (command, cut.message()),
                  file=sys.stderr)
    return 1 if truncated and not allowed else 0


__all__ = ["ALLOW_TRUNCATED_HELP", "add_allow_truncated", "report_truncated"]
