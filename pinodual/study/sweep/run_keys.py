"""Run keys: one digest of everything a run's row depends on.

A run's key is the SHA-256 of its experiment file's contents as validated (after
the sweep's fixed overrides), its grid's name, its gain provider, its seed, its
parameter values and the overrides they set, and the contents of every file the
run reads (its URDF or DH table, its CSV targets). The journal stores each row
under its run's key; a resumed sweep takes a row only for a run of the same key,
so a changed experiment or input file runs again (``docs/sweeps.md``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from typing import Any

from pinodual.io import read_input_file
from pinodual.models.loading import MAX_URDF_BYTES
from pinodual.study.csv_target import MAX_CSV_BYTES

__all__ = ["MAX_INPUT_BYTES", "digest", "file_digest", "run_input_files", "run_key"]

MAX_INPUT_BYTES = max(MAX_CSV_BYTES, MAX_URDF_BYTES)
"""Most bytes of an input file read for its digest."""


def digest(obj: Any) -> str:
    """SHA-256 of ``obj`` as canonical JSON (sorted keys, no spaces; other types as str)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def run_input_files(cfg: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(key, absolute path) of every file a run reads: its URDF or DH table, its CSV targets.

    Meshes and package folders are not listed: they do not change a run's numbers.
    """
    robot = cfg["robot"]
    out = [(f"robot.{k}", str(robot[k])) for k in ("urdf", "dh")
           if k in robot and robot[k] != "baxter"]
    for i, level in enumerate(cfg["levels"]):
        for j, task in enumerate(level["tasks"]):
            target = task.get("target")
            if isinstance(target, Mapping) and "csv" in target:
                out.append((f"levels[{i}].tasks[{j}].target.csv", str(target["csv"])))
    return out


def file_digest(path: str, cache: dict[str, str]) -> str:
    """SHA-256 of a file's bytes (at most :data:`MAX_INPUT_BYTES` read), cached by path.

    A file that cannot be read gets the reason instead: its run fails with that
    reason, and its row is recomputed once the file can be read.
    """
    if path not in cache:
        try:
            cache[path] = hashlib.sha256(read_input_file(path, MAX_INPUT_BYTES)).hexdigest()
        except OSError as exc:
            cache[path] = f"unreadable: {exc.strerror}"
    return cache[path]


def run_key(experiment: str, grid: str, gains: str, seed: int | None,
            params: Sequence[tuple[str, Any]], overrides: Sequence[tuple[str, Any]],
            inputs: Sequence[Sequence[str]]) -> str:
    """The key of one run.

    Args:
        experiment: :func:`digest` of the experiment's data (after the fixed overrides).
        grid: The grid's name.
        gains: The gain provider.
        seed: The seed (None: the experiment file's).
        params: (label, value) of each parameter.
        overrides: (dotted key, value) pairs the parameters set.
        inputs: [key, :func:`file_digest`] of each of :func:`run_input_files`.
    """
    return digest([experiment, grid, gains, seed, [list(p) for p in params],
                   [list(o) for o in overrides], inputs])
