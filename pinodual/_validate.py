"""Argument checks shared by the library: one place for "finite", "positive", "shape".

Each check returns the value converted (``float``, ``int``, a float array) or
raises the exception class the caller names, with a one-line message that names
the argument. ``bool`` is never accepted as a number.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import ArgumentTypeError, DimensionError, OptionError, PinodualError

__all__ = ["choice", "finite_array", "finite_float", "integer", "require_type", "shown"]


def shown(value: Any) -> str:
    """``repr`` of a value for a message, shortened to about 40 characters."""
    try:
        text = repr(value)
    except ValueError:  # an integer beyond Python's digit limit for str()
        return "an integer with thousands of digits"
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def finite_float(
    value: Any,
    name: str,
    *,
    lo: float | None = None,
    lo_open: bool = False,
    hi: float | None = None,
    unit: str = "",
    exc: type[PinodualError] = OptionError,
) -> float:
    """``value`` as a finite float within [lo, hi] (or (lo, hi] with ``lo_open``).

    Raises:
        ``exc``: Not a real number (bools and strings included), not finite, or out of range.

    """
    suffix = f" [{unit}]" if unit else ""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise exc(f"{name} must be a number{suffix}, got {shown(value)}")
    try:
        v = float(value)
    except OverflowError:
        raise exc(f"{name} must be a finite number{suffix}, got an integer too large") from None
    if not math.isfinite(v):
        raise exc(f"{name} must be a finite number{suffix}, got {shown(value)}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        rel = ">" if lo_open else ">="
        raise exc(f"{name} must be {rel} {lo:g}{suffix}, got {shown(value)}")
    if hi is not None and v > hi:
        raise exc(f"{name} must be <= {hi:g}{suffix}, got {shown(value)}")
    return v


def integer(
    value: Any, name: str, *, lo: int | None = None, exc: type[PinodualError] = OptionError
) -> int:
    """``value`` as an int >= ``lo`` (numpy integers accepted, bools and floats refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise exc(f"{name} must be an integer, got {shown(value)}")
    v = int(value)
    if lo is not None and v < lo:
        raise exc(f"{name} must be an integer >= {lo}, got {v}")
    return v


def finite_array(
    value: Any,
    name: str,
    shape: tuple[int, ...] | None = None,
    *,
    exc: type[PinodualError] = DimensionError,
) -> NDArray[np.float64]:
    """``value`` as a new float array, of ``shape`` when given, every entry finite."""
    if isinstance(value, (str, bytes)):
        raise exc(f"{name} must be numbers, got {shown(value)}")
    try:
        arr = np.array(value, dtype=float)
    except OverflowError:
        raise exc(f"{name} must be finite (an integer is too large for a float)") from None
    except (TypeError, ValueError):
        raise exc(f"{name} must be numbers, got {shown(value)}") from None
    if shape is not None and arr.shape != shape:
        raise exc(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise exc(f"{name} must be finite, got {shown(arr.tolist())}")
    return arr


def choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``; OptionError listing them otherwise."""
    if not isinstance(value, str) or value not in choices:
        raise OptionError(f"{name} must be one of {', '.join(choices)}, got {shown(value)}")
    return value


def require_type(value: Any, name: str, cls: type, what: str) -> None:
    """Raise ArgumentTypeError unless ``value`` is an instance of ``cls``."""
    if not isinstance(value, cls):
        raise ArgumentTypeError(f"{name} must be {what}, got {type(value).__name__}")
