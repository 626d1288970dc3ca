"""What the command line's modules share: exit codes, the error line, argument types.

:mod:`pinodual.cli` (the parser and ``main``) and :mod:`pinodual.commands` (the
subcommands it registers) both import this module, so neither imports the other
for these: ``cli`` imports ``commands`` to register them, and nothing imports back.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["EXIT_DIVERGED", "EXIT_OK", "EXIT_USAGE", "NUMERIC_TYPES", "decimal", "finite_float",
           "integer", "path_arg", "print_error"]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_DIVERGED = 3


def print_error(message: str, kind: str = "error") -> None:
    """Print ``message`` as one line ``pinodual: <kind>: ...`` on stderr."""
    line = " ".join(str(message).split())
    print(f"pinodual: {kind}: {line}", file=sys.stderr)


_DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
                      r"|[+-]?(?:inf|infinity|nan)", re.IGNORECASE | re.ASCII)
_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
_MAX_DIGITS = 1000


def decimal(text: str) -> float:
    """``text`` as a number: an ASCII decimal, or inf / nan, surrounding blanks ignored.

    Decimals are ``[+-]digits[.digits][e[+-]digits]`` (``.5`` and ``5.`` too).
    Python's ``float`` also takes ``1_0`` (10), Arabic-Indic and full-width digits;
    a flag does not, as a CSV target does not (a typo ``1_0`` for ``1.0`` is no number).

    Raises:
        argparse.ArgumentTypeError: Not such a number.
    """
    text = text.strip()
    if not _DECIMAL.fullmatch(text):
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")
    return float(text)


def integer(text: str) -> int:
    """``text`` as an integer of ASCII digits with an optional sign, blanks ignored.

    Raises:
        argparse.ArgumentTypeError: Not such an integer.
    """
    text = text.strip()
    if not _INTEGER.fullmatch(text):
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}")
    if len(text) > _MAX_DIGITS:  # int() refuses more than 4300 digits
        raise argparse.ArgumentTypeError(f"not an integer of at most {_MAX_DIGITS} digits, "
                                         f"got {len(text)} characters")
    return int(text)


def finite_float(text: str) -> float:
    """Argument type: a finite number (surrounding blanks ignored)."""
    text = text.strip()
    value = decimal(text)
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def path_arg(text: str) -> str:
    """Argument type: a non-empty path, kept as typed (a trailing slash matters)."""
    if not text:
        raise argparse.ArgumentTypeError("empty path")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"not a valid path: {text!r}")
    return text


NUMERIC_TYPES: set[Callable[[str], Any]] = {finite_float}
"""Argument types whose values may be negative numbers (``-1e-3``): pinodual.cli's parser
keeps them as values."""
