"""STYLE: each .cfg is the single source of its parameters; the core dataclasses must agree with it.

Every cfg/*.cfg is executed against a recording fake ParameterGenerator
(lane_following.params.load_cfg_spec) and compared with the ConfigBase
subclasses that name it in ``CFG``: names, types, defaults, min and max.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
from typing import Dict, List, Type

import pytest

from conftest import REPO
from core_modules import importable_core_module_names
from lane_following.params import CFG_TYPES, ConfigBase, load_cfg_spec

CFG_FILES = sorted((REPO / "cfg").glob("*.cfg"))


def _config_classes() -> Dict[str, List[Type[ConfigBase]]]:
    for name in importable_core_module_names():  # without torch, all but the DeepLSD network's own modules
        importlib.import_module(name)
    out = {}  # type: Dict[str, List[Type[ConfigBase]]]
    stack = list(ConfigBase.__subclasses__())
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        if cls.CFG:
            out.setdefault(cls.CFG, [])
            if cls not in out[cls.CFG]:
                out[cls.CFG].append(cls)
    return out


CLASSES = _config_classes()


def test_cfg_files_exist() -> None:
    assert len(CFG_FILES) >= 2


@pytest.mark.parametrize("path", CFG_FILES, ids=lambda p: p.stem)
def test_cfg_matches_dataclasses(path) -> None:
    spec = load_cfg_spec(str(path))
    assert spec.package == "lane_following"
    assert spec.name == path.stem, "gen.generate's config name must equal the file stem"
    classes = CLASSES.get(path.stem, [])
    assert classes, "no ConfigBase subclass declares CFG = %r" % path.stem
    params = spec.by_name()
    seen = {}
    for cls in classes:
        for f in dataclasses.fields(cls):
            assert f.name not in seen, "%s.%s also in %s" % (cls.__name__, f.name, seen.get(f.name))
            seen[f.name] = cls.__name__
            assert f.name in params, "%s.%s is not in %s" % (cls.__name__, f.name, path.name)
            p = params[f.name]
            assert str(f.type) == CFG_TYPES[p.type].__name__, (f.name, f.type, p.type)
            if p.type == "double":
                assert math.isclose(f.default, p.default, rel_tol=1e-9, abs_tol=1e-12), (f.name, f.default, p.default)
            else:
                assert f.default == p.default, (f.name, f.default, p.default)
            if p.type in ("int", "double"):
                assert f.metadata.get("min") == p.min, (f.name, "min", f.metadata.get("min"), p.min)
                assert f.metadata.get("max") == p.max, (f.name, "max", f.metadata.get("max"), p.max)
            if p.edit_method:
                allowed = spec.enum_values(f.name)
                assert p.default in allowed, (f.name, p.default, allowed)
    missing = sorted(set(params) - set(seen))
    assert not missing, "cfg parameters without a dataclass field: %s" % missing


@pytest.mark.parametrize("path", CFG_FILES, ids=lambda p: p.stem)
def test_cfg_defaults_are_a_valid_config(path) -> None:
    for cls in CLASSES.get(path.stem, []):
        cls()  # __post_init__ range and combination checks pass on the defaults


@pytest.mark.parametrize("path", CFG_FILES, ids=lambda p: p.stem)
def test_cfg_descriptions_are_present(path) -> None:
    for p in load_cfg_spec(str(path)).params:
        assert len(p.description) >= 8, "%s: %s needs a description with units" % (path.name, p.name)


def test_every_config_class_names_an_existing_cfg() -> None:
    stems = {p.stem for p in CFG_FILES}
    for cfg, classes in CLASSES.items():
        assert cfg in stems, "%s declare CFG=%r but cfg/%s.cfg is missing" % ([c.__name__ for c in classes], cfg, cfg)
