"""One strict source of configuration (issue 10, item 4).

* every YAML under ``config/`` (except ``config/courses/``, which holds course geometry, not parameters) loads
  strictly against the cfgs through the one loader, ``lane_following.presets``;
* presets hold overrides only: no value restates its cfg default unless its line says ``# pin``;
* a misspelt section or key, a wrong type, an out-of-range value or a duplicated key fails naming the file
  and the key;
* every ``<rosparam command="load" file=...>`` of the launch files (and the rostests) names an existing file
  that passes the same checks;
* the nodes' check of dynamic_reconfigure values (``lane_following.ros.common.cfg_violations``, run against
  the real cfg files without a build) refuses out-of-range, non-finite, mistyped and unknown values, and
  ``RejectionLog`` logs every rejection except identical repeats within its window.
"""
from __future__ import annotations

import re
import types
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Dict, Iterator, List, Tuple

import pytest

from conftest import REPO
from lane_following.detectors import ALGORITHMS
from lane_following.lane_model import lane_model_configs
from lane_following.params import ConfigError, load_cfg_spec
from lane_following.presets import (
    LANE_MODEL_KEY,
    SECTIONS,
    PresetError,
    load_preset,
    preset_path,
    read_yaml,
    section_class,
    settings,
    validate_preset,
    validate_section,
)
from lane_following.preprocess import PreprocessConfig

CONFIG = REPO / "config"
CONFIG_YAMLS = sorted(p for p in CONFIG.rglob("*.y*ml") if (CONFIG / "courses") not in p.parents)
LAUNCH_FILES = sorted((REPO / "launch").glob("*.launch")) + sorted((REPO / "test" / "rostest").glob("*.test"))


def _kind(path: Path) -> Tuple[str, str]:
    """``("preset", algorithm)`` for config/presets/<setting>/<algorithm>.yaml, ``("node", section)`` for
    config/<section>.yaml (one node's parameters)."""
    rel = path.relative_to(CONFIG).parts
    if len(rel) == 3 and rel[0] == "presets" and path.stem in ALGORITHMS:
        return "preset", path.stem
    if len(rel) == 1 and path.stem in SECTIONS:
        return "node", path.stem
    raise AssertionError("%s: not a preset (config/presets/<setting>/<algorithm>.yaml) nor a node parameter "
                         "file (config/<%s>.yaml)" % (path, "|".join(SECTIONS)))


def test_config_has_presets() -> None:
    assert len(CONFIG_YAMLS) >= 10 and settings() == ["beyond", "course", "highway", "reu"]


@pytest.mark.parametrize("path", CONFIG_YAMLS, ids=lambda p: str(p.relative_to(CONFIG)))
def test_every_yaml_under_config_loads_strictly(path: Path) -> None:
    kind, name = _kind(path)
    if kind == "preset":
        preset = load_preset(name, str(path))
        for section in preset:
            values = {k: v for k, v in preset[section].items() if k != LANE_MODEL_KEY}
            section_class(section, name).from_mapping(values, strict=True)
            if LANE_MODEL_KEY in preset[section]:
                lane_model_configs(preset[section][LANE_MODEL_KEY])
    else:
        validate_section(name, read_yaml(str(path)), source=str(path))


@pytest.mark.parametrize("setting", ["beyond", "course", "highway"])
def test_every_setting_has_every_algorithm(setting: str) -> None:
    for algorithm in ALGORITHMS:
        assert Path(preset_path(algorithm, setting)) == CONFIG / "presets" / setting / ("%s.yaml" % algorithm)


@pytest.mark.parametrize("path", CONFIG_YAMLS, ids=lambda p: str(p.relative_to(CONFIG)))
def test_no_value_restates_its_cfg_default(path: Path) -> None:
    """YAML holds overrides only; a deliberate pin of a default says so with ``# pin`` on its line."""
    kind, name = _kind(path)
    data = read_yaml(str(path))
    sections = data if kind == "preset" else {name: data}
    lines = path.read_text().splitlines()
    for section, values in sections.items():
        default = section_class(section, name if kind == "preset" else None)()
        items = [(default, key, value) for key, value in (values or {}).items() if key != LANE_MODEL_KEY]
        if section == "lane_detector":  # the nested cfg/LaneModel.cfg mapping
            geo, lm = lane_model_configs({})
            items += [(geo if hasattr(geo, k) else lm, k, v)
                      for k, v in ((values or {}).get(LANE_MODEL_KEY) or {}).items()]
        for obj, key, value in items:
            if getattr(obj, key) != value:
                continue
            pinned = [ln for ln in lines if re.match(r"\s*%s\s*:" % re.escape(key), ln) and "# pin" in ln]
            assert pinned, "%s: %s.%s = %r restates the cfg default (remove it, or mark it '# pin: why')" % (
                path.relative_to(REPO), section, key, value)


def test_course_is_the_default_setting() -> None:
    assert load_preset("kmeans") == load_preset("kmeans", "course")
    assert load_preset("kmeans") == load_preset("kmeans", str(CONFIG / "presets" / "course" / "kmeans.yaml"))


def test_highway_presets_change_preprocessing_and_detection() -> None:
    for algorithm in ALGORITHMS:
        preset = load_preset(algorithm, "highway")
        assert PreprocessConfig.from_mapping(preset["preprocessor"], strict=True) != PreprocessConfig()
        if algorithm != "deeplsd":  # not tuned for highways: the cfg defaults
            assert preset["lane_detector"], algorithm


# --------------------------------------------------------------------------
# Errors name the file and the key
# --------------------------------------------------------------------------

def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "my_preset.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("text, algorithm, pattern", [
    ("preprocessor:\n  crop_top_fra: 0.5\n", "kmeans", r"section preprocessor: unknown parameter 'crop_top_fra'"
                                                       r".*cfg/Preprocessor\.cfg.*did you mean 'crop_top_frac'"),
    ("lane_detector:\n  eps_px: 20.0\n", "kmeans", r"section lane_detector: unknown parameter 'eps_px'.*KMeans"
                                                   r".*another algorithm"),
    ("vehicle_controler:\n  sensitivity: 0.5\n", "kmeans", r"unknown section 'vehicle_controler'.*did you mean "
                                                            r"'vehicle_controller'"),
    ("vehicle_controller:\n  sensitivity: -1.0\n", "kmeans", r"section vehicle_controller: .*sensitivity"),
    ("vehicle_controller:\n  sensitivity: .nan\n", "kmeans", r"sensitivity must be finite"),
    ("vehicle_controller:\n  mode: dbw2\n", "kmeans", r"section vehicle_controller: .*mode"),
    ("preprocessor:\n  blur_kernel: 5.0\n", "kmeans", r"blur_kernel must be int"),
    ("preprocessor:\n  crop_top_frac: 0.5\n  crop_top_frac: 0.6\n", "kmeans", r"line 3: duplicated key "
                                                                            r"'crop_top_frac'"),
    ("preprocessor: [1, 2]\n", "kmeans", r"section preprocessor must map parameter names to values"),
    ("- a\n- b\n", "kmeans", r"expected a mapping at the top level"),
    ("preprocessor: {crop_top_frac: [\n", "kmeans", r"cannot read"),
])
def test_bad_preset_names_file_and_key(tmp_path: Path, text: str, algorithm: str, pattern: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(PresetError) as info:
        load_preset(algorithm, path)
    assert path in str(info.value)
    assert re.search(pattern, str(info.value)), str(info.value)


def test_missing_presets_are_named(tmp_path: Path) -> None:
    with pytest.raises(PresetError, match="no such file"):
        load_preset("kmeans", str(tmp_path / "missing.yaml"))
    with pytest.raises(PresetError, match="is a directory"):
        load_preset("kmeans", str(tmp_path))
    with pytest.raises(PresetError, match="unknown preset 'hiway'.*course, highway"):
        load_preset("kmeans", "hiway")
    with pytest.raises(PresetError, match="unknown algorithm"):
        validate_preset({"lane_detector": {}}, "no_such_detector")


def test_empty_preset_is_the_cfg_defaults(tmp_path: Path) -> None:
    assert load_preset("dbscan", _write(tmp_path, "# nothing overridden\n")) == {}


def test_strict_from_mapping_names_the_key() -> None:
    with pytest.raises(ConfigError, match=r"unknown parameter 'threshold_lowr'.*did you mean 'threshold_lower'"):
        PreprocessConfig.from_mapping({"threshold_lowr": 100}, strict=True)
    # Lenient (a dynamic_reconfigure config also holds 'groups'): unknown keys are ignored.
    assert PreprocessConfig.from_mapping({"groups": {}, "threshold_lower": 100}).threshold_lower == 100


def test_the_second_loader_is_gone() -> None:
    from lane_following import resources
    from lane_following.detectors import common

    for name in ("load_preset", "preset_path", "detector_config", "PresetError", "PRESET_DIR"):
        assert not hasattr(common, name), name
    assert not hasattr(resources, "load_preset") and not hasattr(resources, "load_yaml")


# --------------------------------------------------------------------------
# Launch files
# --------------------------------------------------------------------------

_SUBST = re.compile(r"\$\((find|arg) ([^)\s]+)\)")


def _expand(text: str, args: Dict[str, str], depth: int = 0) -> Iterator[Tuple[str, Dict[str, str]]]:
    """Every value ``text`` takes: ``$(find lane_following)`` = the repo, ``$(arg X)`` = X's default, with
    ``lane_detector`` taking every algorithm. Yields ``(path, chosen args)``."""
    assert depth < 10, "recursive $(arg) in %r" % text
    if text.startswith("$(eval ") and text.endswith(")"):
        # the one $(eval) form of a rosparam file: a preset setting (every one under config/presets that has a
        # preset for the algorithm; the default setting, course, has one for every algorithm) or a file
        expr = " ".join(text[len("$(eval "):-1].split())
        settings = sorted(p.name for p in (CONFIG / "presets").iterdir() if p.is_dir())
        for setting in settings:
            for algorithm in ALGORITHMS:
                if setting != "course" and not (CONFIG / "presets" / setting / (algorithm + ".yaml")).is_file():
                    continue  # e.g. no reu preset for a detector the original did not have
                names = {"preset": setting, "lane_detector": algorithm}
                value = eval(expr, {"find": lambda package: str(REPO), "__builtins__": {}}, names)  # noqa: S307
                yield value, names
        return
    m = _SUBST.search(text)
    if m is None:
        yield text, {}
        return
    kind, name = m.group(1), m.group(2)
    if kind == "find":
        assert name == "lane_following", "rosparam file from another package: %s" % text
        choices = [(str(REPO), {})]
    elif name == "lane_detector":
        choices = [(a, {"lane_detector": a}) for a in ALGORITHMS]
    else:
        assert name in args, "$(arg %s) has no default in %r" % (name, text)
        choices = list(_expand(args[name], args, depth + 1))
    for value, chosen in choices:
        for rest, chosen2 in _expand(text[:m.start()] + value + text[m.end():], args, depth + 1):
            yield rest, dict(chosen, **chosen2)


def _rosparam_loads() -> List[Tuple[Path, str, str, Dict[str, str]]]:
    """``(launch file, node name or "", resolved file, chosen args)`` for every rosparam load."""
    out = []
    for launch in LAUNCH_FILES:
        root = ET.parse(str(launch)).getroot()
        parents = {child: parent for parent in root.iter() for child in parent}
        args = {a.get("name"): a.get("default", a.get("value")) for a in root.iter("arg")
                if parents[a].tag != "include"}  # an <include>'s <arg> passes a value on, it declares nothing
        args = {k: v for k, v in args.items() if v is not None}
        for el in root.iter("rosparam"):
            if el.get("command", "load") != "load" or el.get("file") is None:
                continue
            parent = parents.get(el)
            node = parent.get("name", "") if parent is not None and parent.tag == "node" else ""
            node = el.get("ns") or node
            for path, chosen in _expand(el.get("file"), args):
                out.append((launch, node, path, chosen))
    return out


ROSPARAM_LOADS = _rosparam_loads()


def test_launch_files_load_presets() -> None:
    assert any(launch.name == "lane_following.launch" for launch, _, _, _ in ROSPARAM_LOADS)


@pytest.mark.parametrize("launch, node, path, chosen", ROSPARAM_LOADS,
                         ids=["%s:%s" % (x[0].name, Path(x[2]).relative_to(REPO)) for x in ROSPARAM_LOADS])
def test_launch_rosparam_files_exist_and_load(launch: Path, node: str, path: str, chosen: Dict[str, str]) -> None:
    assert Path(path).is_file(), "%s loads %s, which does not exist" % (launch.name, path)
    data = read_yaml(path)
    if node:  # inside a <node> (or ns=): one node's parameters
        validate_section(node, data, chosen.get("lane_detector"), source=path)
    else:  # at the root: a preset, sections named after the nodes
        validate_preset(data, chosen.get("lane_detector", "dbscan"), source=path)


# --------------------------------------------------------------------------
# The nodes' check of reconfigure values (no build needed: the cfg is executed by load_cfg_spec)
# --------------------------------------------------------------------------

def _cfg_type(stem: str) -> types.SimpleNamespace:
    """A stand-in for the generated ``lane_following.cfg.<stem>Config`` module (the fields the server uses)."""
    spec = load_cfg_spec(str(REPO / "cfg" / ("%s.cfg" % stem)))
    params = [{"name": p.name, "type": p.type, "edit_method": repr(p.edit_method) if p.edit_method else ""}
              for p in spec.params]
    fake = types.SimpleNamespace(config_description={"parameters": params, "groups": []},
                                 min={p.name: p.min if p.min is not None else "" for p in spec.params},
                                 max={p.name: p.max if p.max is not None else "" for p in spec.params})
    fake.__name__ = "lane_following.cfg.%sConfig" % stem
    return fake


@pytest.fixture(scope="module")
def ros_common():
    pytest.importorskip("rospy")
    pytest.importorskip("dynamic_reconfigure.server")
    from lane_following.ros import common

    return common


def test_cfg_violations_refuse_instead_of_clamping(ros_common) -> None:
    cfg = _cfg_type("Preprocessor")
    ok = PreprocessConfig().as_dict()
    assert ros_common.cfg_violations(cfg, dict(ok, groups={})) == []
    cases = {
        "crop_top_frac": (1.5, "above its maximum 1.0"),
        "threshold_lower": (-1, "below its minimum 0"),
        "warp_dst_margin_frac": (float("nan"), "must be finite"),
        "blur_kernel": (5.0, "must be int"),
        "blur_enable": ("yes", "must be bool"),
    }
    for name, (value, text) in cases.items():
        problems = ros_common.cfg_violations(cfg, dict(ok, **{name: value}))
        assert len(problems) == 1 and name in problems[0] and text in problems[0], problems
    problems = ros_common.cfg_violations(cfg, dict(ok, crop_top_fra=0.5))
    assert problems == ["unknown parameter 'crop_top_fra' (not in cfg/Preprocessor.cfg; did you mean "
                        "'crop_top_frac'?)"]


def test_cfg_violations_check_enums(ros_common) -> None:
    from lane_following.control.controller import VehicleControllerConfig

    cfg = _cfg_type("VehicleController")
    ok = VehicleControllerConfig().as_dict()
    assert ros_common.cfg_violations(cfg, dict(ok, mode="twist")) == []
    (problem,) = ros_common.cfg_violations(cfg, dict(ok, mode="warp_drive"))
    assert "mode='warp_drive' is not one of 'dbw', 'twist'" in problem


def test_rejection_log_logs_every_rejection_but_folds_identical_bursts(ros_common) -> None:
    now = [100.0]
    log = ros_common.RejectionLog(window_s=1.0, clock=lambda: now[0])
    assert log.message("a") == "a"
    assert log.message("b") == "b"  # another reason: logged at once
    now[0] += 0.2
    assert log.message("a") is None  # identical, 0.2 s later: counted
    assert log.message("a") is None
    now[0] += 0.9
    assert log.message("a") == "a (and 2 identical rejections in the last 1.1 s)"
    now[0] += 1.0
    assert log.message("a") == "a"


# Nodes of this package whose private parameters a ReconfigureBridge checks: launch type -> (section, node params).
_BRIDGED = {"preprocessor": ("preprocessor", ()), "lane_detector": ("lane_detector", ("algorithm",)),
            "vehicle_controller": ("vehicle_controller", ("use_dataspeed_msgs",)), "simulator": ("simulator", ()),
            "camera": ("camera", ())}


def _roslaunch_value(text: str):
    """A ``<param value=...>`` as roslaunch types it when no ``type`` is given: bool, int, float, else str."""
    if text.strip().lower() in ("true", "false"):
        return text.strip().lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _launch_node_params() -> List[Tuple[str, str, Dict[str, object], str]]:
    """``(launch file, node type, {param: value}, algorithm)`` for each bridged node of this package."""
    out = []
    for launch in LAUNCH_FILES:
        for node in ET.parse(str(launch)).getroot().iter("node"):
            if node.get("pkg") != "lane_following" or node.get("type") not in _BRIDGED:
                continue
            params = {p.get("name"): p.get("value") for p in node.findall("param") if p.get("value") is not None}
            algorithm = params.get("algorithm") or "dbscan"
            if "$(" in algorithm:
                algorithm = "dbscan"
            values = {k: _roslaunch_value(v) for k, v in params.items() if "$(" not in v}
            out.append((launch.name, node.get("type"), values, algorithm))
    return out


LAUNCH_NODE_PARAMS = _launch_node_params()


@pytest.mark.parametrize("launch, node_type, values, algorithm", LAUNCH_NODE_PARAMS,
                         ids=["%s:%s" % (x[0], x[1]) for x in LAUNCH_NODE_PARAMS])
def test_launch_node_params_are_cfg_names_in_range(launch: str, node_type: str, values: Dict[str, object],
                                                   algorithm: str) -> None:
    """A node refuses to start on an unknown or out-of-range private parameter: the launch files must not set one."""
    section, own = _BRIDGED[node_type]
    cfg_values = {k: v for k, v in values.items() if k not in own}
    validate_section(section, cfg_values, algorithm, source="%s <node type=%s>" % (launch, node_type))


def test_beyond_presets_turn_on_the_tracker_and_pure_pursuit() -> None:
    for algorithm in ALGORITHMS:
        preset = load_preset(algorithm, "beyond")
        ctrl = preset["vehicle_controller"]
        assert preset["lane_detector"][LANE_MODEL_KEY]["tracker"] is True
        assert ctrl["steering_law"] == "pure_pursuit"
        # from the near edge of the view, 2.5 m (the cfg default 3.5 m cuts the inner lane's 4 m corner)
        assert ctrl["lookahead_min_m"] == 2.5
        if algorithm != "birdseye_track":  # the five paper detectors (issue 12's corner fix): 2.5 m up to 2.5 m/s
            assert preset["lane_detector"][LANE_MODEL_KEY] == {"tracker": True, "lane_width_sigma_m": 0.1,
                                                               "q_width": 0.00001}
            assert ctrl["lookahead_time_s"] == 1.0


def test_lane_model_mapping_is_checked_strictly(tmp_path: Path) -> None:
    p = tmp_path / "p.yaml"
    p.write_text("lane_detector:\n  lane_model:\n    trackr: true\n")
    with pytest.raises(PresetError, match="lane_model.*trackr.*did you mean 'tracker'"):
        load_preset("dbscan", str(p))
    p.write_text("lane_detector:\n  lane_model:\n    gate_sigma: 0.1\n")
    with pytest.raises(PresetError, match="gate_sigma"):
        load_preset("dbscan", str(p))
