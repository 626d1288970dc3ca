"""What the command line's modules share: exit codes, the error line, argument types.

:mod:`pinodual.cli` (the parser and ``main``) and :mod:`pinodual.commands` (the
subcommands it registers) both import this module, so neither imports the other
for these: ``cli`` imports ``commands`` to register them, and nothing imports back.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["EXIT_DIVERGED", "EXIT_OK", "EXIT_USAGE", "NUMERIC_TYPES", "finite_float",
           "path_arg", "print_error"]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_DIVERGED = 3


def print_error(message: str, kind: str = "error") -> None:
    """Print ``message`` as one line ``pinodual: <kind>: ...`` on stderr."""
    line = " ".join(str(message).split())
    print(f"pinodual: {kind}: {line}", file=sys.stderr)


def finite_float(text: str) -> float:
    """Argument type: a finite number (surrounding blanks ignored)."""
    text = text.strip()
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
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
