"""Sub-commands of ``pinodual`` beyond ``urdf``; each adds itself to the parser."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the sub-commands to ``sub`` (an argparse sub-parser action)."""
    del sub


def _unused(args: argparse.Namespace) -> int:  # pragma: no cover
    return 0
