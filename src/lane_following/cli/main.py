"""Entry point of ``lanefollow``.

Each module ``lane_following.cli.cmd_*`` defines ``register(subparsers)``, which
adds its subcommands with ``subparsers.add_parser(...)`` and sets
``func=callable(args) -> int`` on each parser via ``set_defaults``.  Modules are
discovered automatically, so adding a subcommand touches no other file.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import List, Optional

import lane_following.cli as _cli_pkg


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lanefollow",
        description="Low-resource lane following: preprocess, detect, simulate, evaluate.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(_cli_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            module = importlib.import_module("lane_following.cli." + info.name)
            module.register(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, OSError, KeyError) as exc:
        # Bad input (a malformed file, an invalid parameter): one clear line, no traceback.
        print("lanefollow %s: error: %s" % (args.command, exc), file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
