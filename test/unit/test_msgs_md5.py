"""STYLE (Messages): the DBW message copies keep Dataspeed's md5sums, and the core's constants match the .msg text.

A real Dataspeed DBW stack only accepts ``SteeringCmd`` / ``UlcCmd`` whose
md5sum equals its own, so any edit of a field name, type or order shows up here.
genmsg (a build tool, Debian's python3-genmsg) computes the sums exactly as
catkin does; those tests skip when it is not importable.  The constant checks
parse the ``.msg`` text and need nothing.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Dict

import pytest

from lane_following.control import law
from lane_following.detectors.base import LaneStatus

REPO = Path(__file__).resolve().parents[2]
MSG_DIR = REPO / "msg"
STD_MSGS_DIR = Path("/usr/share/std_msgs/msg")

# Dataspeed's published md5sums (dbw_polaris_msgs 1.1.3, dataspeed_ulc_msgs with pedals_mode).
DATASPEED_MD5 = {
    "SteeringCmd": "905123e0b4f4261e0fc889af8c2e1e5a",
    "SteeringReport": "d69c596b4b3137253a040eceaaa57690",
    "UlcCmd": "c077cb9e394f275987b41811e66c5a76",
    "UlcReport": "736e1af2387f6f861087797282d1a3e5",
}

_CONST = re.compile(r"^\s*(?P<type>\w+)\s+(?P<name>[A-Z][A-Z0-9_]*)\s*=\s*(?P<value>[^#\s]+)")


def msg_constants(name: str) -> Dict[str, float]:
    """``NAME -> value`` of every constant line (``type NAME=value``) of ``msg/<name>.msg``."""
    out = {}  # type: Dict[str, float]
    for line in (MSG_DIR / (name + ".msg")).read_text().splitlines():
        m = _CONST.match(line)
        if m:
            out[m.group("name")] = float(m.group("value"))
    return out


def _md5(name: str) -> str:
    genmsg = pytest.importorskip("genmsg", reason="genmsg (python3-genmsg) is not importable")
    from genmsg import msg_loader

    if not (STD_MSGS_DIR / "Header.msg").is_file():
        pytest.fail("std_msgs/Header.msg not found at %s (needed by the message headers)" % STD_MSGS_DIR)
    ctx = msg_loader.MsgContext.create_default()
    spec = msg_loader.load_msg_from_file(ctx, str(MSG_DIR / (name + ".msg")), "lane_following/" + name)
    msg_loader.load_depends(ctx, spec, {"std_msgs": [str(STD_MSGS_DIR)], "lane_following": [str(MSG_DIR)]})
    return genmsg.compute_md5(ctx, spec)


@pytest.mark.parametrize("name", sorted(DATASPEED_MD5))
def test_md5_equals_dataspeed(name: str) -> None:
    assert _md5(name) == DATASPEED_MD5[name]


def test_steering_cmd_constants_mirrored() -> None:
    c = msg_constants("SteeringCmd")
    assert c["CMD_ANGLE"] == law.STEERING_CMD_ANGLE
    assert c["CMD_TORQUE"] == law.STEERING_CMD_TORQUE
    assert c["ANGLE_MAX"] == law.STEERING_ANGLE_MAX
    assert c["VELOCITY_MAX"] == law.STEERING_VELOCITY_MAX


def test_ulc_cmd_constants_mirrored() -> None:
    c = msg_constants("UlcCmd")
    assert c["SPEED_MODE"] == law.ULC_SPEED_MODE
    assert c["YAW_RATE_MODE"] == law.ULC_YAW_RATE_MODE


def test_lane_center_status_constants_equal_lane_status() -> None:
    c = msg_constants("LaneCenter")
    assert {k: int(v) for k, v in c.items()} == {s.name: int(s) for s in LaneStatus}


def test_constant_parser_reads_every_constant_line() -> None:
    # Guards the parser itself: SteeringCmd declares exactly these five constants.
    assert set(msg_constants("SteeringCmd")) == {"CMD_ANGLE", "CMD_TORQUE", "ANGLE_MAX", "VELOCITY_MAX", "TORQUE_MAX"}


def test_lane_model_status_constants_equal_lane_model_status() -> None:
    from lane_following.lane_model import LaneModelStatus

    c = msg_constants("LaneModel")
    assert {name: int(v) for name, v in c.items()} == {s.name: int(s) for s in LaneModelStatus}
