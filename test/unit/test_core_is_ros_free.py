"""STYLE: only lane_following.ros may import rospy, messages or dynamic_reconfigure.

Every core module is imported in a fresh interpreter in which those names are
blocked; an import of any of them fails the test.
"""
from __future__ import annotations

import subprocess
import sys

from conftest import REPO
from core_modules import core_module_names

BLOCKER = r'''
import importlib, importlib.abc, sys
BLOCKED = ("rospy", "genpy", "rosbag", "roslib", "dynamic_reconfigure", "std_msgs", "sensor_msgs",
           "geometry_msgs", "nav_msgs", "tf2_ros", "cv_bridge", "lane_following.msg", "lane_following.cfg",
           "lane_following.ros")
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name in BLOCKED or name.startswith(tuple(b + "." for b in BLOCKED)):
            raise ImportError("core imported ROS module " + name)
        return None
sys.meta_path.insert(0, Block())
for m in sys.argv[1:]:
    importlib.import_module(m)
print("ok", len(sys.argv) - 1)
'''


def test_there_are_core_modules() -> None:
    names = core_module_names()
    assert "lane_following.params" in names
    assert not any(n.startswith("lane_following.ros") for n in names)


def test_core_modules_import_without_ros() -> None:
    names = core_module_names()
    proc = subprocess.run([sys.executable, "-c", BLOCKER] + names, cwd=str(REPO / "src"),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == "ok %d" % len(names)
