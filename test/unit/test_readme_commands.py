"""The README's command lines work as written, so they cannot rot again.

Every command line of the README (indented code lines, and inline code spans starting with a command) is
found and checked by the first check that claims it; a command line no check claims fails the test (add a
check for a new kind of command). What is checked without a robot, a camera or a running graph:

- ``scripts/lanefollow CMD ...`` / ``rosrun lane_following lanefollow CMD ...``: the CLI's own parser accepts
  the arguments (options exist, values are in range); files the README's earlier lines write are made first.
- ``rosrun PKG EXE``: rosrun finds exactly one executable (``rosrun --prefix echo``; the workspace layout
  once made it find every script twice).
- ``roslaunch PKG FILE name:=value ...``: every ``name`` is an ``<arg>`` of that launch file, and roslaunch
  loads it with those values (``roslaunch --nodes``).
- ``rosrun dynamic_reconfigure dynparam set /NODE ...``: the executable resolves, and the values are valid
  for that node's cfg (the preset loader's checks: names, types, ranges).
- ``source``, ``bash scripts/X``: the file exists (setup.sh built the workspace).
- ``rostopic echo TOPIC``: rostopic resolves and the topic is one the README's node table names.

Needs the catkin workspace (``scripts/setup.sh``); skipped without it.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import xml.etree.ElementTree as ET
from typing import Dict, List, Tuple

import pytest
import yaml

from conftest import REPO

README = REPO / "README.md"
WS_SETUP = REPO / ".ws" / "devel" / "setup.bash"
COMMANDS = ("rosrun", "roslaunch", "rostopic", "scripts/lanefollow", "bash", "source", "lanefollow")


def readme_commands() -> List[Tuple[int, str, bool]]:
    """``(line number, command, whole)`` for every command line of the README (comments after `` #`` dropped).

    ``whole`` is True for an indented code line (a command to copy as it is) and False for an inline code
    span in the text, which may be a fragment (``lanefollow detect --config highway``, ``--lane outer|inner``).
    """
    out = []
    for n, line in enumerate(README.read_text().splitlines(), 1):
        whole = line.startswith("    ") and bool(line.strip())
        spans = [line.strip()] if whole else re.findall(r"`([^`]+)`", line)
        for span in spans:
            cmd = re.sub(r"\s+#.*$", "", span).strip()
            for part in cmd.split(" && "):
                part = part.strip()
                if part.split(" ", 1)[0] in COMMANDS and " " in part:
                    out.append((n, part, whole))
    return out


def ros_env() -> Dict[str, str]:
    out = subprocess.run(["bash", "-c", 'source "$0" >/dev/null 2>&1; env -0', str(WS_SETUP)],
                         capture_output=True, check=True).stdout.decode()
    env = dict(item.split("=", 1) for item in out.split("\0") if "=" in item)
    env["PATH"] = str(REPO / ".venv" / "bin") + os.pathsep + env.get("PATH", "")
    return env


def _rosrun_path(env, pkg, exe) -> str:
    r = subprocess.run(["rosrun", "--prefix", "echo", pkg, exe], env=env, capture_output=True, text=True,
                       stdin=subprocess.DEVNULL, timeout=120)
    assert "non-unique" not in r.stdout, r.stdout
    assert r.returncode == 0, (r.stdout, r.stderr)
    path = r.stdout.split()[0] if r.stdout.split() else ""
    assert os.access(path, os.X_OK), (pkg, exe, r.stdout, r.stderr)
    return path


def check_fragment(args: List[str]) -> None:
    """An inline ``lanefollow CMD --opt ...`` fragment: the command and every option exist.

    ``COMMAND`` stands for every command; ``a|b`` are alternatives (each must be a valid value where the
    option has choices).
    """
    from lane_following.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    if args[0] == "COMMAND":
        assert sub.choices, "no commands"
        return
    assert args[0] in sub.choices, "no command %r" % args[0]
    cmd = sub.choices[args[0]]
    if len(args) > 1 and not args[1].startswith("-") and getattr(cmd, "_subparsers", None) is not None:
        inner = next(a for a in cmd._actions if a.__class__.__name__ == "_SubParsersAction")
        assert args[1] in inner.choices, "no command %r %r" % (args[0], args[1])
        cmd, args = inner.choices[args[1]], args[1:]
    options = {o: a for a in cmd._actions for o in a.option_strings}
    for i, word in enumerate(args[1:], 1):
        if word.startswith("-"):
            assert word in options, "lanefollow %s has no option %s" % (args[0], word)
            action = options[word]
            if action.choices and i + 1 < len(args):
                for alt in args[i + 1].split("|"):
                    assert alt in action.choices, "%s %s: %r is not a choice" % (args[0], word, alt)


def check_lanefollow(args: List[str], env, tmp_path, whole: bool = True) -> None:
    from lane_following.cli.main import build_parser

    if not args:
        return  # the bare command prints its help
    if not whole:
        check_fragment(args)
        return
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        # What earlier README lines write (synth-frames --out out/synth) exists before later lines read it.
        os.makedirs("out/synth", exist_ok=True)
        for name in ("tusimple.json", "list.txt"):
            open(os.path.join("out/synth", name), "a").close()
        try:
            build_parser().parse_args(args)
        except SystemExit as exc:
            raise AssertionError("lanefollow %s: the CLI refuses these arguments (exit %s)"
                                 % (args, exc.code)) from None
    finally:
        os.chdir(cwd)


def check_roslaunch(args: List[str], env) -> None:
    pkg, launch = args[0], args[1]
    given = [a.split(":=", 1)[0] for a in args[2:] if ":=" in a]
    path = REPO / "launch" / launch
    assert pkg == "lane_following" and path.is_file(), args
    declared = {a.get("name") for a in ET.parse(str(path)).getroot().iter("arg")}
    unknown = sorted(set(given) - declared)
    assert not unknown, "%s has no <arg> %s (declared: %s)" % (launch, unknown, sorted(declared))
    r = subprocess.run(["roslaunch", "--nodes"] + args, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip(), (args, r.stdout, r.stderr)


def check_dynparam(args: List[str]) -> None:
    from lane_following.detectors import ALGORITHMS
    from lane_following.presets import PresetError, validate_section

    assert args[0] == "set", args
    node = args[1].lstrip("/")
    if len(args) == 3:
        values = yaml.safe_load(args[2])
    else:
        values = {args[2]: yaml.safe_load(args[3])}
    assert isinstance(values, dict), args
    if node == "lane_detector":  # valid for at least one algorithm's cfg
        errors = []
        for algorithm in ALGORITHMS:
            try:
                validate_section(node, values, algorithm)
                return
            except PresetError as exc:
                errors.append(str(exc))
        raise AssertionError("no algorithm's cfg takes %s: %s" % (values, errors))
    validate_section(node, values)


def readme_topics() -> set:
    return set(re.findall(r"`(~?[a-z_/]+)`", README.read_text()))


CASES = readme_commands()


def test_the_readme_has_command_lines() -> None:
    kinds = {c.split()[0] for _, c, _ in CASES}
    assert {"rosrun", "roslaunch", "scripts/lanefollow"} <= kinds, kinds
    assert len(CASES) >= 15


@pytest.mark.skipif(not WS_SETUP.is_file() or shutil.which("bash") is None,
                    reason="no catkin workspace (run scripts/setup.sh)")
@pytest.mark.parametrize("line,command,whole", CASES, ids=["L%d" % n for n, _, _ in CASES])
def test_readme_command(line, command, whole, tmp_path) -> None:
    env = ros_env()
    words = shlex.split(command)
    head = words[0]
    if head in ("scripts/lanefollow", "lanefollow"):
        check_lanefollow(words[1:], env, tmp_path, whole)
    elif head == "rosrun" and words[1:3] == ["lane_following", "lanefollow"]:
        _rosrun_path(env, "lane_following", "lanefollow")
        check_lanefollow(words[3:], env, tmp_path, whole)
    elif head == "rosrun" and words[1:3] == ["dynamic_reconfigure", "dynparam"]:
        _rosrun_path(env, "dynamic_reconfigure", "dynparam")
        check_dynparam(words[3:])
    elif head == "rosrun":
        _rosrun_path(env, words[1], words[2])
    elif head == "roslaunch":
        check_roslaunch(words[1:], env)
    elif head in ("source", "bash"):
        target = words[1].replace("$PWD/", "")
        assert (REPO / target).is_file(), "line %d: %s does not exist" % (line, target)
    elif head == "rostopic":
        assert words[1] in ("echo", "hz", "list", "info"), command
        assert shutil.which("rostopic", path=env["PATH"]), "rostopic is not installed"
        topic = words[2]
        node, _, name = topic.lstrip("/").partition("/")
        assert topic in readme_topics() or "~" + name in readme_topics(), "%s is not a documented topic" % topic
    else:
        raise AssertionError("line %d: no check for %r: add one to %s" % (line, command, __file__))
