"""Dotted keys of an experiment's configuration: their checks, and setting a value at one.

A sweep names every key it sets or sweeps by its dotted path in the validated
configuration (format 2 of ``docs/experiments.md``): ``"nipid.eta_p"``,
``"levels.0.tasks.0.K"``, or with array indices in brackets,
``"levels[0].tasks[0].K"`` (the same key). Keys and the values set at them are
checked on their text before anything is converted or copied, so that an
oversized key or value is one :class:`~pinodual.ConfigError`.
"""

from __future__ import annotations

import copy
import difflib
import re
from collections.abc import Mapping
from typing import Any

from pinodual._validate import shown
from pinodual.exceptions import ConfigError
from pinodual.study.experiments import MAX_NAME_CHARS, MAX_PATH_CHARS

__all__ = [
    "MAX_INDEX",
    "MAX_KEY_CHARS",
    "MAX_VALUE_CHARS",
    "check_key",
    "check_length",
    "check_value",
    "key_shown",
    "path_parts",
    "set_path",
]

MAX_KEY_CHARS = 200
"""Longest dotted key of ``[set]``, ``[grid.set]`` or a parameter [characters]."""
MAX_INDEX = 10_000
"""Largest array index in a dotted key (``levels[3]``); an index is at most 5 ASCII digits."""
MAX_VALUE_CHARS = MAX_PATH_CHARS
"""Longest string anywhere in a value that a sweep sets (a path's length) [characters]."""
_INDEX = re.compile(r"\[([0-9]+)\]")


def check_length(text: str, key: str, src: str, most: int) -> str:
    """``text`` if it has at most ``most`` characters.

    Raises:
        ConfigError: A longer text, naming ``key`` of the file ``src``.
    """
    if len(text) > most:
        raise ConfigError(f"must be at most {most} characters, got {len(text)}", src, key)
    return text


def path_parts(key: str) -> list[str]:
    """The parts of a dotted key, an index in brackets as a part (``a[0].b`` -> a, 0, b)."""
    return _INDEX.sub(r".\1", key).split(".")


def check_key(path: str, src: str, where: str) -> None:
    """Refuse a dotted key that is too long or holds an index beyond :data:`MAX_INDEX`.

    Checked on the text, before any part is converted to an integer (a
    5 000-digit index is refused as such).
    """
    for part in path_parts(path):
        if part.isascii() and part.isdigit() and (len(part) > 5 or int(part) > MAX_INDEX):
            raise ConfigError(f"index {shown(part)} of {shown(path)} is beyond {MAX_INDEX}",
                              src, where)
    check_length(path, where, src, MAX_KEY_CHARS)


def check_value(value: Any, src: str, where: str, depth: int = 0) -> None:
    """Refuse a string longer than :data:`MAX_VALUE_CHARS` anywhere in a value."""
    if isinstance(value, str):
        check_length(value, where, src, MAX_VALUE_CHARS)
    elif isinstance(value, list):
        for v in value:
            check_value(v, src, where, depth + 1)
    elif isinstance(value, Mapping):
        for k, v in value.items():
            check_length(str(k), where, src, MAX_NAME_CHARS)
            check_value(v, src, where, depth + 1)


def key_shown(key: str) -> str:
    """A key of the file for a message, shortened to about 40 characters."""
    return key if len(key) <= 40 else f"{key[:20]}...({len(key)} characters)"


def set_path(data: Any, path: str, value: Any, src: str, where: str) -> None:
    """Set the dotted ``path`` of ``data`` to ``value`` (a missing last table key is added).

    Raises:
        ConfigError: A part of the path does not exist (names ``where`` and the
            closest existing key), or indexes past the end of an array.
    """
    parts = path_parts(path)
    if not path or any(p == "" for p in parts):
        raise ConfigError(f"not a dotted key: {shown(path)}", src, where)
    node = data
    walked: list[str] = []
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = ".".join(walked) or "the experiment"
        if isinstance(node, list):
            if not (part.isascii() and part.isdigit()) or len(part) > 5 or \
                    int(part) >= len(node):
                raise ConfigError(f"'{here}' is an array of {len(node)}; "
                                  f"{shown(part)} is not an index of it", src, where)
            if last:
                node[int(part)] = copy.deepcopy(value)
                return
            node = node[int(part)]
        elif isinstance(node, dict):
            if part not in node and not last:
                close = difflib.get_close_matches(part, [str(k) for k in node], n=1, cutoff=0.5)
                hint = f"; did you mean '{close[0]}'?" if close else \
                    f"; it has {', '.join(str(k) for k in node)}"
                raise ConfigError(f"no key {shown(part)} in {here}{hint}", src, where)
            if last:
                node[part] = copy.deepcopy(value)
                return
            node = node[part]
        else:
            raise ConfigError(f"'{here}' is a value, not a table or an array", src, where)
        walked.append(part)
