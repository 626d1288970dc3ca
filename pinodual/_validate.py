"""Argument checks shared by the library: one place for "finite", "positive", "shape".

Each check returns the value converted (``float``, ``int``, a float array) or
raises the exception class the caller names, with a one-line message that names
the argument. ``bool`` is never accepted as a number.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, MappingView
from collections.abc import Set as AbstractSet
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import (
    ArgumentTypeError,
    DimensionError,
    DimensionTypeError,
    OptionError,
    PinodualError,
)

__all__ = [
    "ROTATION_TOLERANCE",
    "check_rotation",
    "choice",
    "file_path",
    "finite_array",
    "finite_float",
    "folders",
    "integer",
    "ordered_names",
    "require_type",
    "shown",
]

ROTATION_TOLERANCE = 1e-6
"""How far a rotation matrix may be from one: ``|R^T R - I| <= tol`` entrywise and
``|det R - 1| <= tol`` (the bound the targets use)."""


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
    """``value`` as a new float array, of ``shape`` when given, every entry finite.

    With the default ``exc``, a value that is not numbers raises
    :class:`~pinodual.errors.DimensionTypeError` (an ArgumentTypeError).
    """
    type_exc = DimensionTypeError if exc is DimensionError else exc
    if isinstance(value, (str, bytes)):
        raise type_exc(f"{name} must be numbers, got {shown(value)}")
    try:
        arr = np.array(value, dtype=float)
    except OverflowError:
        raise exc(f"{name} must be finite (an integer is too large for a float)") from None
    except (TypeError, ValueError):
        raise type_exc(f"{name} must be numbers, got {shown(value)}") from None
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


def file_path(value: Any, name: str, *, exc: type[PinodualError] = OptionError) -> Path:
    """``value`` (a ``str`` or ``os.PathLike``) as a :class:`~pathlib.Path`.

    Raises:
        ArgumentTypeError: Not a str or path-like object (``None``, an int, bytes ...).
        ``exc``: The path is empty or holds a NUL character (no file can have it).

    """
    if not isinstance(value, (str, os.PathLike)):
        raise ArgumentTypeError(f"{name} must be a file path (str or pathlib.Path), "
                                f"got {type(value).__name__}")
    text = os.fspath(value)
    if not isinstance(text, str):
        raise ArgumentTypeError(f"{name} must be a file path (str or pathlib.Path), "
                                f"got a path of {type(text).__name__}")
    if not text:
        raise exc(f"{name} must not be empty")
    if "\x00" in text:
        raise exc(f"{name} must not hold a NUL character")
    return Path(text)


def _unordered(value: Any) -> bool:
    return isinstance(value, (AbstractSet, MappingView, Mapping))


def ordered_names(value: Any, name: str, expected: str = "a list or tuple of names"
                  ) -> list[str]:
    """``value`` (a list or tuple of ``str``, or a 1-D array of them) as a list.

    Unordered collections (``set``, ``frozenset``, dict views, mappings) are
    refused: their order can change from one process to the next. ``expected``
    says what was expected, in the message.

    Raises:
        ArgumentTypeError: Not a list or tuple, unordered, or an item that is not a str.

    """
    if _unordered(value):
        raise ArgumentTypeError(f"{name} must be {expected}, got an unordered "
                                f"{type(value).__name__} (its order can change from one "
                                "process to the next)")
    ordered = isinstance(value, (list, tuple)) or (
        isinstance(value, np.ndarray) and value.ndim == 1)
    if not ordered:
        raise ArgumentTypeError(f"{name} must be {expected}, got {type(value).__name__}")
    out = []
    for i, item in enumerate(value):
        if not isinstance(item, str):
            raise ArgumentTypeError(f"{name}[{i}] must be a str, got {type(item).__name__}")
        out.append(str(item))
    return out


def folders(value: Any, name: str) -> tuple[Path, ...]:
    """Folder arguments (one path, or a list or tuple of paths) as paths, in their order.

    Nothing is checked on disk. ``None`` gives ``()``.

    Raises:
        ArgumentTypeError: An unordered collection, or an item that is not a path.
        OptionError: An empty path or one with a NUL character.

    """
    if value is None:
        return ()
    if isinstance(value, (str, os.PathLike)):
        return (file_path(value, name),)
    if _unordered(value) or not isinstance(value, (list, tuple)):
        raise ArgumentTypeError(f"{name} must be a folder or a list or tuple of folders, "
                                f"got {type(value).__name__}")
    return tuple(file_path(v, f"{name}[{i}]") for i, v in enumerate(value))


def check_rotation(R: NDArray[np.float64], name: str, *, tol: float = ROTATION_TOLERANCE,
                   exc: type[PinodualError] = DimensionError) -> None:
    """Raise ``exc`` unless ``R`` is a finite 3x3 rotation to :data:`ROTATION_TOLERANCE`.

    Orthonormal (``|R^T R - I| <= tol`` entrywise) with ``|det R - 1| <= tol``.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise exc(f"{name} must be a finite 3x3 rotation matrix")
    if not (np.abs(R.T @ R - np.eye(3)).max() <= tol and abs(np.linalg.det(R) - 1.0) <= tol):
        raise exc(f"{name} is not a rotation matrix (R^T R = I and det R = +1 to {tol:g}), "
                  f"det R = {np.linalg.det(R):.6g}")
