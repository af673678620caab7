"""optional_launch: what is installed is started, what is not is skipped (auto) or refused (true)."""
import os

import pytest

from lane_following.ros.optional_launch import main, parse_args, resolve


def _finder(packages):
    def find(name):
        if name not in packages:
            raise LookupError(name)
        return packages[name]
    return find


def test_installed_launch_file_is_launched(tmp_path):
    (tmp_path / "launch").mkdir()
    (tmp_path / "launch" / "dbw.launch").write_text("<launch/>")
    r = resolve(launch="dbw_polaris_can/launch/dbw.launch", find_package=_finder({"dbw_polaris_can": str(tmp_path)}))
    assert r.argv == ["roslaunch", "--wait", os.path.join(str(tmp_path), "launch", "dbw.launch")]


def test_missing_package_or_file_is_skipped_with_the_reason(tmp_path):
    r = resolve(launch="dbw_polaris_can/launch/dbw.launch", find_package=_finder({}))
    assert r.argv is None and "dbw_polaris_can is not installed" in r.reason
    r = resolve(launch="dbw_polaris_can/launch/dbw.launch", find_package=_finder({"dbw_polaris_can": str(tmp_path)}))
    assert r.argv is None and "has no launch/dbw.launch" in r.reason
    r = resolve(launch=str(tmp_path / "nope.launch"), find_package=_finder({}))
    assert r.argv is None and "does not exist" in r.reason


def test_gui_needs_a_display():
    find = _finder({"rqt_reconfigure": "/opt/rqt"})
    assert resolve(run="rqt_reconfigure/rqt_reconfigure", display=True, env={}, find_package=find).argv is None
    r = resolve(run="rqt_reconfigure/rqt_reconfigure", display=True, env={"DISPLAY": ":0"}, find_package=find)
    assert r.argv == ["rosrun", "rqt_reconfigure", "rqt_reconfigure"]
    assert resolve(run="rqt_reconfigure/rqt_reconfigure", env={}, find_package=_finder({})).argv is None


def test_malformed_targets_are_errors():
    with pytest.raises(ValueError):
        resolve(find_package=_finder({}))
    with pytest.raises(ValueError):
        resolve(run="rqt_reconfigure", find_package=_finder({}))
    with pytest.raises(SystemExit):
        parse_args(["--launch", "a/b", "--run", "c/d"])


def test_main_exit_codes_without_the_package(capsys):
    pytest.importorskip("rospkg")  # ROS's own (Debian python3-rospkg); absent from the Python 3.8 test venv
    # this machine has no Dataspeed driver: auto skips (0), true refuses (2); roslaunch's __name:= args are ignored
    assert main(["--launch", "no_such_package_xyz/launch/x.launch", "--mode", "auto", "__name:=dbw_driver"]) == 0
    assert "skipped: package no_such_package_xyz is not installed" in capsys.readouterr().out
    assert main(["--launch", "no_such_package_xyz/launch/x.launch", "--mode", "true"]) == 2
    assert "required but not available" in capsys.readouterr().err
