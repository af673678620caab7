"""Presets: one YAML format and one loader for every path (launch, trial, study, demo, detect, bench).

A preset holds *overrides* of the cfg defaults, one section per node, named after the node::

    preprocessor:        # cfg/Preprocessor.cfg
    lane_detector:       # the algorithm's cfg: cfg/Dbscan.cfg for dbscan, cfg/KMeans.cfg for kmeans, ...
      lane_model:        # cfg/LaneModel.cfg (camera geometry, lane model, tracker), served on ~lane_model
    vehicle_controller:  # cfg/VehicleController.cfg
    simulator:           # cfg/Simulator.cfg
    camera:              # cfg/Camera.cfg

Every section is optional; whatever a preset does not name keeps its cfg default (the ``.cfg`` files are
the single source of names, defaults and ranges). The shipped presets are
``config/presets/<setting>/<algorithm>.yaml``: the *setting* is the camera and road they were tuned for
(``course``: the ACTor camera on Lot H, the default; ``highway``: forward dash cameras on highways), the
file name the algorithm whose cfg the ``lane_detector`` section follows. Each file stands alone, because a
launch file loads exactly one at the root namespace (``<rosparam command="load" file="..."/>``: each section
lands in its node's private namespace) and the CLI loads the same file with :func:`load_preset`.

Strict: an unknown section or key, a mistyped or out-of-range value, a bad combination or a duplicated key
raises :class:`PresetError` naming the file, the section and the key (the nodes apply the same rules to
what reaches the parameter server, see ``lane_following.ros.common.ReconfigureBridge``).
"""
from __future__ import annotations

import difflib
import importlib
import os
from typing import Any, Dict, List, Mapping, Optional, Tuple, Type

from lane_following.params import ConfigBase, ConfigError
from lane_following.resources import resource

#: Preset sections, named after the nodes whose parameters they hold.
SECTIONS: Tuple[str, ...] = ("preprocessor", "lane_detector", "vehicle_controller", "simulator", "camera")

#: The setting a bare algorithm name resolves to (the ACTor course camera).
DEFAULT_SETTING = "course"

#: Section -> (module, class) of the core dataclass mirroring its cfg; ``lane_detector`` depends on the algorithm.
_SECTION_CLASSES = {
    "preprocessor": ("lane_following.preprocess", "PreprocessConfig"),
    "vehicle_controller": ("lane_following.control.controller", "VehicleControllerConfig"),
    "simulator": ("lane_following.sim.world", "SimulatorConfig"),
    "camera": ("lane_following.capture", "CameraConfig"),
}


#: The mapping inside the ``lane_detector`` section holding ``cfg/LaneModel.cfg`` (camera geometry, lane model,
#: tracker): the lane detector node serves that cfg on ``~lane_model``, where a launch file loads it.
LANE_MODEL_KEY = "lane_model"


class PresetError(ConfigError):
    """A preset (or node parameter file) that is missing, unreadable, or not valid against the cfgs."""


def preset_dir() -> str:
    """``config/presets`` of the package (source tree or installed share directory)."""
    return resource("config", "presets")


def settings() -> List[str]:
    """The shipped settings (subdirectories of :func:`preset_dir`), sorted."""
    root = preset_dir()
    return sorted(d for d in os.listdir(root) if os.path.isdir(os.path.join(root, d)))


def preset_path(algorithm: str, name_or_path: Optional[str] = None) -> str:
    """The preset file for ``algorithm``: an existing file, or ``config/presets/<setting>/<algorithm>.yaml``.

    Args:
        algorithm: the lane detector (the file name of a shipped preset).
        name_or_path: a YAML path, or a setting name (``course``, ``highway``); None = :data:`DEFAULT_SETTING`.

    Raises:
        PresetError: neither a file nor a shipped setting with a preset for ``algorithm``.
    """
    name = DEFAULT_SETTING if name_or_path is None else str(name_or_path)
    if os.path.isdir(name):
        raise PresetError("preset %s is a directory, not a YAML file" % name)
    if os.path.isfile(name):
        return name
    if os.sep in name or name.endswith((".yaml", ".yml")):
        raise PresetError("preset %s: no such file" % name)
    known = settings()
    if name not in known:
        raise PresetError("unknown preset %r: neither a file nor a setting in %s (settings: %s)"
                          % (name, preset_dir(), ", ".join(known)))
    path = os.path.join(preset_dir(), name, "%s.yaml" % algorithm)
    if not os.path.isfile(path):
        raise PresetError("setting %r has no preset for %r (%s is missing)" % (name, algorithm, path))
    return path


def load_preset(algorithm: str, name_or_path: Optional[str] = None) -> Dict[str, Dict[str, Any]]:
    """Read and validate a preset: ``{section: {parameter: value}}`` (only the sections the file has).

    Args:
        algorithm: the lane detector whose cfg the ``lane_detector`` section must follow.
        name_or_path: see :func:`preset_path` (default: the course preset of ``algorithm``).

    Raises:
        PresetError: see the module docstring; the message names the file, section and key.
    """
    path = preset_path(algorithm, name_or_path)
    return validate_preset(read_yaml(path), algorithm, path)


def validate_preset(data: Mapping[str, Any], algorithm: str, source: str = "preset") -> Dict[str, Dict[str, Any]]:
    """Check a preset mapping section by section (see :func:`validate_section`); returns a plain copy."""
    out: Dict[str, Dict[str, Any]] = {}
    for section, values in data.items():
        if section not in SECTIONS:
            close = difflib.get_close_matches(str(section), SECTIONS, n=1)
            raise PresetError("%s: unknown section %r (sections are named after the nodes: %s%s)"
                              % (source, section, ", ".join(SECTIONS),
                                 "; did you mean %r?" % close[0] if close else ""))
        out[section] = validate_section(section, values, algorithm, source)
    return out


def validate_section(section: str, values: Any, algorithm: Optional[str] = None,
                     source: str = "preset") -> Dict[str, Any]:
    """Check one node's parameters against its cfg: every key known, every value valid, as a whole too.

    Raises:
        PresetError: naming ``source``, the section and the key (or the combination) at fault.
    """
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise PresetError("%s: section %s must map parameter names to values, got %r" % (source, section, values))
    cls = section_class(section, algorithm)
    if section == "lane_detector" and LANE_MODEL_KEY in values:
        lane_model = _validate_lane_model(values[LANE_MODEL_KEY], source)
        out = validate_section(section, {k: v for k, v in values.items() if k != LANE_MODEL_KEY}, algorithm, source)
        out[LANE_MODEL_KEY] = lane_model
        return out
    try:
        cls.from_mapping(values, strict=True)
    except ConfigError as exc:
        hint = (" (is this a preset for another algorithm than %s?)" % algorithm
                if section == "lane_detector" and "unknown parameter" in str(exc) else "")
        raise PresetError("%s: section %s: %s%s" % (source, section, exc, hint)) from None
    except (TypeError, ValueError) as exc:  # a dataclass check that raised something else
        raise PresetError("%s: section %s: %s" % (source, section, exc)) from None
    return {str(k): v for k, v in values.items()}


def _validate_lane_model(values: Any, source: str) -> Dict[str, Any]:
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise PresetError("%s: section lane_detector: %s must map parameter names to values, got %r"
                          % (source, LANE_MODEL_KEY, values))
    from lane_following.lane_model import lane_model_configs

    try:
        lane_model_configs(values)
    except (ConfigError, TypeError, ValueError) as exc:
        raise PresetError("%s: section lane_detector: %s: %s" % (source, LANE_MODEL_KEY, exc)) from None
    return {str(k): v for k, v in values.items()}


def lane_model_values(preset: Mapping[str, Mapping[str, Any]]) -> Dict[str, Any]:
    """The ``cfg/LaneModel.cfg`` values of a loaded preset (``lane_detector.lane_model``; empty if absent)."""
    return dict((preset.get("lane_detector") or {}).get(LANE_MODEL_KEY) or {})


def section_class(section: str, algorithm: Optional[str] = None) -> Type[ConfigBase]:
    """The core dataclass (mirror of the cfg) of a section; ``lane_detector`` needs the algorithm."""
    if section == "lane_detector":
        if not algorithm:
            raise PresetError("the lane_detector section needs an algorithm to be checked against")
        from lane_following.detectors import ALGORITHMS, detector_class

        if algorithm not in ALGORITHMS:
            raise PresetError("unknown algorithm %r; known: %s" % (algorithm, ", ".join(ALGORITHMS)))
        return detector_class(algorithm).Config
    if section not in _SECTION_CLASSES:
        raise PresetError("unknown section %r (sections: %s)" % (section, ", ".join(SECTIONS)))
    module, name = _SECTION_CLASSES[section]
    return getattr(importlib.import_module(module), name)


def section_config(preset: Mapping[str, Mapping[str, Any]], section: str, algorithm: Optional[str] = None,
                   **changes: Any) -> Any:
    """The validated config of one section of a loaded preset (cfg defaults where absent), with ``changes``
    (the ``lane_detector`` section's ``lane_model`` mapping is not part of the algorithm's config: see
    :func:`lane_model_values`)."""
    values = dict(preset.get(section) or {})
    if section == "lane_detector":
        values.pop(LANE_MODEL_KEY, None)
    values.update(changes)
    return section_class(section, algorithm).from_mapping(values, strict=True)


def read_yaml(path: str) -> Dict[str, Any]:
    """A YAML file's top-level mapping (empty file: ``{}``); duplicated keys are an error, not "last wins".

    Raises:
        PresetError: unreadable, not YAML, a duplicated key, or not a mapping at the top level.
    """
    import yaml  # Debian's python3-yaml (a rospy dependency); imported here so the core does not need it

    class _StrictLoader(yaml.SafeLoader):
        pass

    def _mapping(loader: Any, node: Any, deep: bool = False) -> Dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                raise PresetError("%s line %d: duplicated key %r" % (path, key_node.start_mark.line + 1, key))
            seen.add(key)
        return loader.construct_mapping(node, deep=deep)

    _StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)
    try:
        with open(path, "r") as fh:
            data = yaml.load(fh, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except (OSError, yaml.YAMLError) as exc:
        raise PresetError("cannot read %s: %s" % (path, exc)) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise PresetError("%s: expected a mapping at the top level, got %s" % (path, type(data).__name__))
    return data
