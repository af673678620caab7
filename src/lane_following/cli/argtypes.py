"""argparse ``type=`` helpers shared by every ``lanefollow`` subcommand: numbers that are finite and in range,
files that exist and are files.

A bad value is refused by argparse itself: the usage line, ``argument --x: <reason>`` and exit code 2, before
anything runs.  Each helper is a callable object whose ``repr`` argparse never shows; the reason names the
accepted range.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import math
import os
from typing import Any, Optional


def _number_text(value: float) -> str:
    return ("%d" % value) if float(value).is_integer() and abs(value) < 1e15 else ("%g" % value)


class FiniteFloat:
    """``type=`` for a finite float in a range: ``FiniteFloat(lo=0, lo_open=True)`` is ``> 0``.

    Args:
        lo, hi: bounds (None = unbounded).
        lo_open, hi_open: the bound itself is excluded.
    """

    def __init__(self, lo: Optional[float] = None, hi: Optional[float] = None, lo_open: bool = False,
                 hi_open: bool = False) -> None:
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open
        self.__name__ = "number"  # argparse's fallback message names the type

    def describe(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append("%s %s" % (">" if self.lo_open else ">=", _number_text(self.lo)))
        if self.hi is not None:
            parts.append("%s %s" % ("<" if self.hi_open else "<=", _number_text(self.hi)))
        return "a finite number" + (" " + " and ".join(parts) if parts else "")

    def __call__(self, text: str) -> float:
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError("%r is not a number (expected %s)" % (text, self.describe())) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError("%r is not finite (expected %s)" % (text, self.describe()))
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)) \
                or self.hi is not None and (value > self.hi or (self.hi_open and value == self.hi)):
            raise argparse.ArgumentTypeError("%s is out of range (expected %s)" % (text, self.describe()))
        return value


class BoundedInt:
    """``type=`` for an integer in ``[lo, hi]`` (None = unbounded); ``'3.0'`` and ``'1e3'`` are refused."""

    def __init__(self, lo: Optional[int] = None, hi: Optional[int] = None) -> None:
        self.lo, self.hi = lo, hi
        self.__name__ = "integer"

    def describe(self) -> str:
        if self.lo is not None and self.hi is not None:
            return "an integer from %d to %d" % (self.lo, self.hi)
        if self.lo is not None:
            return "an integer >= %d" % self.lo
        if self.hi is not None:
            return "an integer <= %d" % self.hi
        return "an integer"

    def __call__(self, text: str) -> int:
        try:
            value = int(str(text).strip(), 10)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError("%r is not an integer (expected %s)" % (text, self.describe())) from None
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            raise argparse.ArgumentTypeError("%d is out of range (expected %s)" % (value, self.describe()))
        return value


def finite_float(lo: Optional[float] = None, hi: Optional[float] = None, lo_open: bool = False,
                 hi_open: bool = False) -> FiniteFloat:
    """A finite float in ``[lo, hi]`` (an open bound with ``lo_open`` / ``hi_open``)."""
    return FiniteFloat(lo, hi, lo_open, hi_open)


def int_range(lo: Optional[int] = None, hi: Optional[int] = None) -> BoundedInt:
    """An integer in ``[lo, hi]``."""
    return BoundedInt(lo, hi)


class CfgFloat:
    """``type=`` for a finite float in the cfg range of one field of a
    :class:`~lane_following.params.ConfigBase` (``cfg_field`` metadata): the ``.cfg`` stays the one source of
    the range.  ``config`` is the class, or ``"module:Class"`` imported only when a value is parsed (a detector
    module may import torch, too slow for building the parser)."""

    def __init__(self, config: Any, name: str, lo_open: bool = False, hi_open: bool = False) -> None:
        self.config, self.name, self.lo_open, self.hi_open = config, name, lo_open, hi_open
        self.__name__ = "number"

    def _resolve(self) -> FiniteFloat:
        cls = self.config
        if isinstance(cls, str):
            module, _, attr = cls.partition(":")
            cls = getattr(importlib.import_module(module), attr)
        for f in dataclasses.fields(cls):
            if f.name == self.name:
                return FiniteFloat(f.metadata.get("min"), f.metadata.get("max"), self.lo_open, self.hi_open)
        raise KeyError("%s has no field %r" % (cls.__name__, self.name))

    def __call__(self, text: str) -> float:
        return self._resolve()(text)


def cfg_float(config: Any, name: str, lo_open: bool = False, hi_open: bool = False) -> CfgFloat:
    """A finite float in the cfg range of ``config.name`` (see :class:`CfgFloat`); ``lo_open`` / ``hi_open``
    exclude a bound where the command needs more than the cfg allows."""
    return CfgFloat(config, name, lo_open, hi_open)


positive_float = finite_float(0.0, lo_open=True)  # > 0
nonneg_float = finite_float(0.0)  # >= 0
positive_int = int_range(1)  # >= 1
nonneg_int = int_range(0)  # >= 0
seed_int = int_range(0, 2 ** 31 - 1)  # cfg/Simulator.cfg's seed range (numpy takes any int >= 0)


def existing_file(text: str) -> str:
    """``type=`` for a path that must be an existing file: a directory or a missing path is refused as such."""
    if os.path.isdir(text):
        raise argparse.ArgumentTypeError("%s: is a directory, expected a file" % text)
    if not os.path.exists(text):
        raise argparse.ArgumentTypeError("%s: no such file" % text)
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError("%s: not a regular file" % text)
    return text



def existing_dir(text: str) -> str:
    """``type=`` for a path that must be an existing directory."""
    if not os.path.exists(text):
        raise argparse.ArgumentTypeError("%s: no such directory" % text)
    if not os.path.isdir(text):
        raise argparse.ArgumentTypeError("%s: not a directory" % text)
    return text


__all__ = ["BoundedInt", "CfgFloat", "FiniteFloat", "cfg_float", "existing_dir", "existing_file", "finite_float",
           "int_range", "nonneg_float", "nonneg_int", "positive_float", "positive_int", "seed_int"]


def image_size(text: str) -> "tuple":
    """``type=`` for ``WxH`` (two integers 16-8192, e.g. ``640x480``): returns ``(width, height)``."""
    parts = str(text).lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise argparse.ArgumentTypeError("%r is not a size WxH (e.g. 640x480)" % text)
    w, h = int(parts[0]), int(parts[1])
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError("%s is out of range (expected width and height 16-8192)" % text)
    return w, h
