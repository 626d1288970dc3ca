"""Partial results folders left by pinodual runs that ended: found, read, cleaned.

A folder being built carries an ``INCOMPLETE`` marker naming the writer (pid,
host) and listing every file written so far. A partial folder whose writer
is gone is *stale*: a resumed sweep reads its journal, and the next write of
the same results folder removes what the marker lists, never anything else.
"""

from __future__ import annotations

import json
import os
import socket
import stat
from contextlib import suppress
from pathlib import Path

from pinodual.io.fdtree import (
    DIR_FLAGS,
    INCOMPLETE_MARKER,
    MARKER_CAP,
    MARKER_HEAD,
    is_marker,
    parent_dirs,
    read_at,
    remove_files_at,
    remove_tree_at,
)

__all__ = ["marker_text", "remove_stale_partials", "stale_partials"]


def marker_text() -> str:
    """The head of a new marker: who writes the folder; file lines are appended as written."""
    return (f"{MARKER_HEAD}\npid {os.getpid()}\nhost {socket.gethostname()}\n"
            "files written so far:\n")


def _marker_fields(raw: bytes) -> tuple[dict[str, str], set[str] | None]:
    """The marker's ``pid`` / ``host`` fields and the files it lists (None: not listed)."""
    fields: dict[str, str] = {}
    files: set[str] | None = None
    for line in raw.decode("utf-8", "replace").splitlines()[1:]:
        key, _, value = line.partition(" ")
        if key == "file":
            try:
                rel = json.loads(value)
            except ValueError:
                continue
            if isinstance(rel, str) and rel and not rel.startswith("/") \
                    and ".." not in rel.split("/"):
                files = (files or set()) | {rel}
        elif line == "files written so far:":
            files = files or set()
        elif value:
            fields[key] = value
    return fields, files


def _stale(partial: Path) -> bool:
    """True for a pinodual partial folder whose writer is gone (same host, pid not alive)."""
    try:
        fd = os.open(partial, DIR_FLAGS)
    except OSError:
        return False
    try:
        raw = read_at(INCOMPLETE_MARKER, fd, MARKER_CAP)
    finally:
        os.close(fd)
    if not is_marker(raw):
        return False
    assert raw is not None
    fields, _ = _marker_fields(raw)
    if not fields:
        return True  # an older pinodual's marker: no pid recorded
    if fields.get("host") != socket.gethostname():
        return False
    try:
        pid = int(fields.get("pid", ""))
    except ValueError:
        return False
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def stale_partials(path: str | Path) -> list[Path]:
    """The ``.<name>.*.partial`` folders next to ``path`` left by pinodual runs that ended.

    These are the folders :func:`atomic_dir` removes before it writes ``path``
    (same host, writer's process gone); read them first to resume an
    interrupted job. Sorted by name.
    """
    target = Path(path)
    out = []
    for partial in sorted(target.parent.glob(f".{target.name}.*.partial")):
        with suppress(OSError):
            if stat.S_ISDIR(os.lstat(partial).st_mode) and _stale(partial):
                out.append(partial)
    return out


def remove_stale_partials(target: Path, parent_fd: int) -> None:
    """Delete what interrupted pinodual runs wrote in ``.<name>.*.partial`` folders.

    A partial folder's marker lists every file written into it; only those,
    the marker and the folders left empty are removed, so a file someone else
    put there stays. Markers of pinodual 0.1.0 list nothing: such a folder is
    removed whole, as that version did.
    """
    for partial in stale_partials(target):
        with suppress(OSError):
            fd = os.open(partial.name, DIR_FLAGS, dir_fd=parent_fd)
            try:
                raw = read_at(INCOMPLETE_MARKER, fd, MARKER_CAP) or b""
                _, files = _marker_fields(raw)
                if files is None:
                    remove_tree_at(fd)
                else:
                    remove_files_at(fd, files, parent_dirs(files))
                    os.unlink(INCOMPLETE_MARKER, dir_fd=fd)
            finally:
                os.close(fd)
            os.rmdir(partial.name, dir_fd=parent_fd)
