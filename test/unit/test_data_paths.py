"""Data paths are resolved from the repository, not through the catkin workspace's link to the package.

``.ws/src/lane_following`` is a symlink to the repository (or a folder of symlinks to its parts); a package
imported through it must still find ``config/`` and ``../shared/data`` beside the real repository.  The last
test runs the CLI through ``.ws`` the way users do (``source .ws/devel/setup.bash``, then the workspace's
``lanefollow`` relay, the script ``rosrun lane_following lanefollow`` executes); it skips when the workspace is
not built or the Lot H photo is absent.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("LANE_FOLLOWING_DATA", str(REPO.parent / "shared" / "data")))
PROBE = ("import json; from lane_following import resources as r; "
         "print(json.dumps({'root': r.package_root(), 'data': r.shared_data_dir(), 'file': r.__file__}))")


def _probe(pythonpath: Path, **env: str) -> dict:
    e = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "PYTHONPATH": str(pythonpath)}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=e, timeout=120,
                         cwd="/")
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def _one_symlink(tmp: Path) -> Path:
    ws = tmp / "ws" / "src"
    ws.mkdir(parents=True)
    (ws / "lane_following").symlink_to(REPO)
    return ws / "lane_following"


def _folder_of_symlinks(tmp: Path) -> Path:
    pkg = tmp / "ws2" / "src" / "lane_following"
    pkg.mkdir(parents=True)
    for part in ("src", "config", "package.xml", "scripts", "cfg", "msg"):
        if (REPO / part).exists():
            (pkg / part).symlink_to(REPO / part)
    return pkg


@pytest.mark.parametrize("layout", [_one_symlink, _folder_of_symlinks], ids=["one_symlink", "folder_of_symlinks"])
def test_the_package_root_and_the_data_are_found_beside_the_real_repository(tmp_path, layout) -> None:
    pkg = layout(tmp_path)
    got = _probe(pkg / "src")
    assert got["file"].startswith(str(tmp_path))  # imported through the link, as from .ws
    assert got["root"] == os.path.realpath(REPO)
    assert got["data"] == os.path.join(os.path.dirname(os.path.realpath(REPO)), "shared", "data")


def test_lane_following_data_overrides_the_data_folder(tmp_path) -> None:
    got = _probe(_one_symlink(tmp_path) / "src", LANE_FOLLOWING_DATA=str(tmp_path))
    assert got["data"] == os.path.realpath(tmp_path)


def test_lot_h_real_names_where_it_looked_when_the_photo_is_missing(tmp_path) -> None:
    code = ("from lane_following.sim.world import make_course\n"
            "try:\n    make_course('lot_h_real')\nexcept ValueError as exc:\n    print(exc)\n")
    e = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "PYTHONPATH": str(_one_symlink(tmp_path) / "src"),
         "LANE_FOLLOWING_DATA": str(tmp_path / "nothing")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "LANE_FOLLOWING_DATA" in out.stdout and str(tmp_path / "nothing" / "lot_h" / "lotH.yaml") in out.stdout


def test_the_cli_through_the_workspace_finds_the_lot_h_photo() -> None:
    setup = REPO / ".ws" / "devel" / "setup.bash"
    if not setup.is_file() or not (REPO / ".ws" / "src" / "lane_following").exists():
        pytest.skip(".ws is not built (bash scripts/setup.sh)")
    if not (SHARED / "lot_h" / "lotH.yaml").is_file():
        pytest.skip("../shared/data/lot_h is absent (real data is optional)")
    if shutil.which("bash") is None:
        pytest.skip("no bash")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "LANEFOLLOW", "PYTHONPATH"))}
    env.pop("LANE_FOLLOWING_LOT_H_MAP", None)
    relay = REPO / ".ws" / "devel" / "lib" / "lane_following" / "lanefollow"  # what rosrun runs
    if not relay.is_file():
        pytest.skip("the workspace has no lanefollow relay (bash scripts/setup.sh)")
    cmd = 'source "%s" && "%s" course info --course lot_h_real --json' % (setup, relay)
    out = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, env=env, timeout=600, cwd="/tmp")
    assert out.returncode == 0, out.stderr[-2000:]
    info = json.loads(out.stdout[out.stdout.index("{"):])
    assert info["name"] == "lot_h_real"
    assert info["image_size_px"] == [3501, 3503]
    assert 95.0 < info["lanes"]["outer"]["length_m"] < 102.0 and 76.0 < info["lanes"]["inner"]["length_m"] < 83.0
