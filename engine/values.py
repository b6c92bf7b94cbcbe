"""Checked scalar values for every reader of user input (scene files, scene dataclasses, mesh
parameters): each converter takes the value and where it came from (``file: key`` or
``material.red.kd``) and returns the value in its canonical type, or raises a
:class:`~engine.errors.SceneError` saying ``<where>: expected ..., got ...``.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from spectra.naming import did_you_mean

from .errors import SceneError


def field_error(where: str, message: str) -> SceneError:
    return SceneError(f"{where}: {message}")


def describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{type(value).__name__} {value!r}"


def suggest(word: str, choices: Any) -> str:
    return did_you_mean(word, choices, n=1)


def finite_float(value: int | float) -> float:
    """``float(value)``, with inf for an integer beyond float64 (which ``float`` refuses)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def as_number(value: Any, where: str, *, minimum: float | None = None, positive: bool = False,
               maximum: float | None = None, below: float | None = None) -> float:
    """A finite real number (not a boolean) within the bounds → float."""
    if positive and below is not None:
        expect = f"a number between 0 and {below:g} (exclusive)"
    else:
        expect = "a finite number" + (" > 0" if positive else f" >= {minimum:g}" if minimum is not None
                                      else "")
        expect += f" <= {maximum:g}" if maximum is not None else f" < {below:g}" if below is not None else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise field_error(where, f"expected {expect}, got {describe(value)}")
    x = finite_float(value)
    if not (math.isfinite(x) and (not positive or x > 0) and (minimum is None or x >= minimum)
            and (maximum is None or x <= maximum) and (below is None or x < below)):
        raise field_error(where, f"expected {expect}, got {value!r}")
    return x


def as_int(value: Any, where: str, *, minimum: int = 1, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise field_error(where, f"expected a whole number, got {describe(value)}")
    if value < minimum or (maximum is not None and value > maximum):
        bound = f"from {minimum} to {maximum}" if maximum is not None else f">= {minimum}"
        raise field_error(where, f"expected a whole number {bound}, got {value}")
    return int(value)


def as_bool(value: Any, where: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise field_error(where, f"expected True or False, got {describe(value)}")
    return bool(value)


def as_choice(value: Any, where: str, choices: tuple[str, ...], *, optional: bool = False) -> str | None:
    if value is None and optional:
        return None
    if not isinstance(value, str) or value.lower() not in choices:
        hint = suggest(value, choices) if isinstance(value, str) else ""
        extra = " or None" if optional else ""
        raise field_error(where, f"expected one of {', '.join(map(repr, choices))}{extra}, "
                                  f"got {describe(value)}{hint}")
    return value.lower()


def as_string(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise field_error(where, f"expected a string, got {describe(value)}")
    return value


def as_vector(value: Any, where: str, *, optional: bool = False, non_negative: bool = False,
              unit: bool = False, size: int = 3) -> tuple[float, ...] | None:
    """``size`` finite numbers → a tuple of floats; ``unit``: not zero, normalised to length 1."""
    if value is None and optional:
        return None
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__") or len(value) != size:
        raise field_error(where, f"expected a list of {size} numbers, got {describe(value)}")
    out = tuple(as_number(v, f"{where}[{i}]", minimum=0.0 if non_negative else None)
                for i, v in enumerate(value))
    if unit:
        big = max(abs(v) for v in out)
        with np.errstate(over="ignore", under="ignore"):
            n = float(np.linalg.norm(out))
        if not 0 < n < math.inf and big > 0:  # |v|² under- or overflows: scale first
            out = tuple(v / big for v in out)
            n = float(np.linalg.norm(out))
        if not n > 0:
            raise field_error(where, f"must not be the zero vector; expected a direction, "
                                      f"got {list(value)!r}")
        out = tuple(v / n for v in out)
    return out
