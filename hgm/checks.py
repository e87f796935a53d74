"""Checks of configuration fields: one table of rules and one message shape for every
frozen config of the package (``"{what} {key} must be {rule}, got {value!r}"``, raised as
:class:`~hgm.errors.InputError`, so the command line prints it on one line, exit 2).

A number is an ``int``, ``float`` or NumPy floating/integer scalar that is finite and not
a ``bool``; an integer is an ``int`` or NumPy integer that is not a ``bool``. A NumPy
scalar that passes is stored back on the config as the Python scalar it equals, so
configs stay JSON-serialisable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from hgm.errors import InputError


def is_number(v: Any) -> bool:
    """A finite real scalar (``bool`` excluded; an int too large for a float is not)."""
    if not isinstance(v, int | float | np.integer | np.floating) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def is_integer(v: Any) -> bool:
    """An integer scalar (``bool`` excluded)."""
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


#: rule -> (test, what the message says the value must be).
RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "positive": (lambda v: is_number(v) and v > 0, "a positive finite number"),
    "non-negative": (lambda v: is_number(v) and v >= 0, "a non-negative finite number"),
    "finite": (is_number, "a finite number"),
    "unit": (lambda v: is_number(v) and 0 <= v <= 1, "in [0, 1]"),
    "flag": (lambda v: isinstance(v, bool | np.bool_), "true or false"),
}


def check_fields(obj: object, what: str, rule: str, keys: Iterable[str]) -> None:
    """InputError naming ``what`` and the first field of ``keys`` whose value on ``obj``
    breaks ``rule`` (a key of :data:`RULES`)."""
    ok, phrase = RULES[rule]
    for key in keys:
        v = getattr(obj, key)
        if not ok(v):
            raise InputError(f"{what} {key} must be {phrase}, got {v!r}")
        _as_python(obj, key, v)


def check_integers(obj: object, what: str, bounds: Mapping[str, tuple[int, int | None]]) -> None:
    """InputError naming ``what`` and the first field of ``bounds`` (key -> (lowest,
    highest or None)) whose value on ``obj`` is not an integer in its bounds."""
    for key, (lo, hi) in bounds.items():
        v = getattr(obj, key)
        if not is_integer(v) or v < lo or (hi is not None and v > hi):
            span = f">= {lo}" if hi is None else f"from {lo} to {hi}"
            raise InputError(f"{what} {key} must be an integer {span}, got {v!r}")
        _as_python(obj, key, v)


def _as_python(obj: object, key: str, v: Any) -> None:
    """A NumPy scalar field stored back as the Python scalar it equals (``.item()``), so a
    config holds JSON-serialisable values; frozen dataclasses too (``object.__setattr__``,
    as their ``__post_init__`` may)."""
    if isinstance(v, np.generic):
        object.__setattr__(obj, key, v.item())
