"""Typed configuration shared by the core and the nodes.

The ``.cfg`` files in ``cfg/`` are the single source of parameter names, types,
defaults, ranges and units.  Each cfg maps onto one or more frozen dataclasses
(subclasses of :class:`ConfigBase`) whose field names, defaults and ranges are
checked against the cfg by ``test/unit/test_cfg_agreement.py``, which executes
every ``.cfg`` against a recording fake ``ParameterGenerator``
(:func:`load_cfg_spec`).

ROS-free: nothing here imports rospy or dynamic_reconfigure.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import re
import runpy
import sys
import types
from typing import Any, ClassVar, Dict, List, Mapping, Optional, Sequence, Tuple, Type, TypeVar

T = TypeVar("T", bound="ConfigBase")


def cfg_field(default: Any, lo: Any = None, hi: Any = None, doc: str = "") -> Any:
    """A dataclass field carrying the cfg range (``lo``/``hi``) as metadata."""
    return dataclasses.field(default=default, metadata={"min": lo, "max": hi, "doc": doc})


class ConfigError(ValueError):
    """An invalid parameter value or combination (the reason is the message)."""


@dataclasses.dataclass(frozen=True)
class ConfigBase:
    """Base of every cfg-backed frozen config.

    Subclasses set ``CFG`` (the cfg file stem, e.g. ``"Preprocessor"``) and may
    extend :meth:`check` for combinations; ranges and types are checked here.
    """

    CFG: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            expected = f.type if isinstance(f.type, type) else _TYPE_NAMES.get(str(f.type))
            if expected is float and isinstance(value, int) and not isinstance(value, bool):
                object.__setattr__(self, f.name, float(value))
                value = float(value)
            if expected is not None and not isinstance(value, expected):
                raise ConfigError("%s.%s must be %s, got %r" % (type(self).__name__, f.name,
                                                                 expected.__name__, value))
            if expected is int and isinstance(value, bool):
                raise ConfigError("%s.%s must be int, got bool" % (type(self).__name__, f.name))
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError("%s.%s must be finite, got %r" % (type(self).__name__, f.name, value))
            lo, hi = f.metadata.get("min"), f.metadata.get("max")
            if lo is not None and value < lo:
                raise ConfigError("%s.%s=%r is below its minimum %r" % (type(self).__name__, f.name, value, lo))
            if hi is not None and value > hi:
                raise ConfigError("%s.%s=%r is above its maximum %r" % (type(self).__name__, f.name, value, hi))
        self.check()

    def check(self) -> None:
        """Raise :class:`ConfigError` on an invalid combination. Override."""

    @classmethod
    def field_names(cls) -> Tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(cls: Type[T], values: Mapping[str, Any], base: Optional[T] = None,
                     strict: bool = False) -> T:
        """Build from a mapping (a dynamic_reconfigure config, a YAML dict).

        Fields missing from ``values`` keep ``base``'s value, else the default.

        Args:
            strict: raise :class:`ConfigError` naming the first key that is not a field (every YAML
                path uses this, so a misspelt key never falls back to the default silently). Off,
                such keys are ignored: a dynamic_reconfigure config also holds ``groups``.
        """
        if strict:
            unknown = sorted(str(k) for k in values if k not in cls.field_names())
            if unknown:
                raise ConfigError(unknown_key_message(unknown[0], cls.field_names(), cls.CFG))
        kwargs = {}
        for name in cls.field_names():
            if name in values:
                kwargs[name] = values[name]
            elif base is not None:
                kwargs[name] = getattr(base, name)
        return cls(**kwargs)

    def replace(self: T, **changes: Any) -> T:
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)


_TYPE_NAMES = {"bool": bool, "int": int, "float": float, "str": str}


def unknown_key_message(key: str, known: Sequence[str], cfg: str = "") -> str:
    """``unknown parameter 'x' (not in cfg/<cfg>.cfg; did you mean 'y'?)``: the closest known name, if any."""
    where = "not in cfg/%s.cfg" % cfg if cfg else "not a known parameter"
    close = difflib.get_close_matches(key, list(known), n=1)
    hint = "; did you mean %r?" % close[0] if close else ""
    return "unknown parameter %r (%s%s)" % (key, where, hint)


def require_finite(name: str, value: Any, error: Type[ValueError] = ValueError) -> float:
    """``float(value)``, or ``error`` naming ``name`` when it is not a finite number (NaN, inf, None, text)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error("%s must be a number, got %r" % (name, value)) from None
    if not math.isfinite(v):
        raise error("%s must be finite, got %r" % (name, value))
    return v


# --------------------------------------------------------------------------
# Executing a .cfg without ROS
# --------------------------------------------------------------------------

@dataclasses.dataclass
class CfgParam:
    """One ``gen.add(...)`` call of a cfg file."""

    name: str
    type: str  # "bool" | "int" | "double" | "str"
    level: int
    description: str
    default: Any
    min: Any
    max: Any
    group: str
    edit_method: Any


@dataclasses.dataclass
class CfgSpec:
    package: str
    node: str
    name: str
    params: List[CfgParam]

    def by_name(self) -> Dict[str, CfgParam]:
        return {p.name: p for p in self.params}

    def enum_values(self, name: str) -> List[Any]:
        em = self.by_name()[name].edit_method
        return [c["value"] for c in em["enum"]] if em else []


def _check_description(description: str) -> None:
    if '"' in description or "'" in description:
        raise ConfigError("quotes are not allowed in cfg descriptions (dynamic_reconfigure rejects them): %r"
                          % description)


class _FakeGroup:
    def __init__(self, gen: "_FakeGenerator", name: str) -> None:
        self._gen = gen
        self.name = name

    def add(self, name, paramtype, level, description, default=None, min=None, max=None,
            edit_method=""):  # noqa: A002 - mirrors dynamic_reconfigure's signature
        # The same checks as dynamic_reconfigure's generator, so a unit test catches what breaks the build.
        if not re.match(r"^[a-zA-Z][a-zA-Z0-9_]*$", name):
            raise ConfigError("cfg parameter name %r is not a valid identifier" % name)
        _check_description(description)
        expected = CFG_TYPES.get(paramtype)
        for label, value in (("default", default), ("min", min), ("max", max)):
            if value is None or expected is None:
                continue
            ok = isinstance(value, expected) and not (expected is int and isinstance(value, bool))
            if expected is float and isinstance(value, int) and not isinstance(value, bool):
                ok = True
            if not ok:
                raise ConfigError("cfg parameter %s: %s %r is not a %s" % (name, label, value, paramtype))
        self._gen.params.append(CfgParam(name, paramtype, level, description, default, min, max,
                                         self.name, edit_method))

    def add_group(self, name, type="", state=True):  # noqa: A002
        return _FakeGroup(self._gen, name)


class _FakeGenerator(_FakeGroup):
    def __init__(self) -> None:
        self.params: List[CfgParam] = []
        super().__init__(self, "Default")
        self.result: Optional[Tuple[str, str, str]] = None

    def const(self, name, paramtype, value, descr):
        _check_description(descr)
        return {"name": name, "type": paramtype, "value": value, "description": descr}

    def enum(self, constants, description):
        _check_description(description)
        return {"enum": constants, "enum_description": description}

    def generate(self, pkgname, nodename, name):
        self.result = (pkgname, nodename, name)
        return 0


def load_cfg_spec(path: str) -> CfgSpec:
    """Execute a dynamic_reconfigure ``.cfg`` with a recording fake generator.

    The real ``dynamic_reconfigure.parameter_generator_catkin`` is shadowed for
    the duration of the call only.
    """
    gens: List[_FakeGenerator] = []

    def factory() -> _FakeGenerator:
        g = _FakeGenerator()
        gens.append(g)
        return g

    mod = types.ModuleType("dynamic_reconfigure.parameter_generator_catkin")
    mod.ParameterGenerator = factory  # type: ignore[attr-defined]
    for tname in ("bool", "int", "double", "str"):
        setattr(mod, tname + "_t", tname)
    pkg = types.ModuleType("dynamic_reconfigure")
    pkg.parameter_generator_catkin = mod  # type: ignore[attr-defined]
    saved = {k: sys.modules.get(k) for k in ("dynamic_reconfigure",
                                             "dynamic_reconfigure.parameter_generator_catkin")}
    sys.modules["dynamic_reconfigure"] = pkg
    sys.modules["dynamic_reconfigure.parameter_generator_catkin"] = mod
    try:
        try:
            runpy.run_path(path, run_name="__main__")
        except SystemExit:
            pass
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    if not gens or gens[-1].result is None:
        raise ConfigError("%s did not call gen.generate()" % path)
    g = gens[-1]
    assert g.result is not None
    return CfgSpec(g.result[0], g.result[1], g.result[2], g.params)


CFG_TYPES = {"bool": bool, "int": int, "double": float, "str": str}
