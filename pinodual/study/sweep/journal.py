"""The journal of a sweep: the finished rows, one JSON line each, kept for a resume.

While a sweep runs, its partial folder holds :data:`JOURNAL`: a header line
naming the journal format and the pinodual version, then one line
``{"key": <run key>, "row": {...}}`` per finished run, flushed at once. The file
is removed once the sweep's folder is complete; after an interruption or an
error the next sweep into the same folder reads it back
(:mod:`pinodual.study.sweep.resume`). Reading never trusts the file: its kind,
its size and each line's length are bounded before anything is parsed.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Container, Mapping
from contextlib import suppress
from pathlib import Path
from typing import Any, NamedTuple

from pinodual.io import create_stream, os_reason

__all__ = [
    "JOURNAL",
    "JOURNAL_MAX_BYTES",
    "JOURNAL_MAX_LINE",
    "Entries",
    "Journal",
    "journal_entries",
    "read_journal",
]

JOURNAL = "journal.jsonl"
"""The file of finished rows kept in a sweep's partial folder (removed once it is complete)."""
JOURNAL_MAX_BYTES = 4 << 30
"""Largest journal read on resume [bytes]; a larger one is ignored (its runs are run again)."""
JOURNAL_MAX_LINE = 1 << 20
"""Longest journal line read [bytes]; a longer line is an invalid row."""
_JOURNAL_FORMAT = 2  # 2: run keys cover the contents of the files a run reads


def _journal_header() -> str:
    from pinodual import __version__

    return json.dumps({"pinodual_sweep_journal": _JOURNAL_FORMAT, "pinodual": __version__})


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "a special file"


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a journal value")


class Entries(NamedTuple):
    """What a journal holds: rows by run key, lines that are no entry, why it was not read."""

    rows: dict[str, list[dict[str, Any]]]
    bad_lines: int
    problem: str | None


def journal_entries(path: Path, keys: Container[str] | None = None) -> Entries:
    """The entries of the journal ``path`` (only those of ``keys``, if given).

    The file is read line by line, never more than :data:`JOURNAL_MAX_BYTES`
    in all nor :data:`JOURNAL_MAX_LINE` per line; it is opened only if it is a
    regular file (not a link, FIFO or device), and checked again once open. A
    line that is not JSON (``NaN`` and ``Infinity`` included), not an entry
    ``{"key": ..., "row": {...}}`` or too long is counted in ``bad_lines``; a
    last line without its newline (cut short by an interruption) is skipped.
    ``problem`` says why nothing was read: not a regular file, too large,
    unreadable, or a journal of another pinodual version (a missing journal
    is no problem: the sweep stopped before it was opened).
    """
    rows: dict[str, list[dict[str, Any]]] = {}
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return Entries(rows, 0, None)
    except OSError as exc:
        return Entries(rows, 0, f"cannot be read ({os_reason(exc)})")
    if not stat.S_ISREG(st.st_mode):
        return Entries(rows, 0, f"is {_kind(st.st_mode)}, not a regular file")
    if st.st_size > JOURNAL_MAX_BYTES:
        return Entries(rows, 0, f"is larger than {JOURNAL_MAX_BYTES} bytes")
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0)
             | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        return Entries(rows, 0, f"cannot be read ({os_reason(exc)})")
    bad = 0
    limit = JOURNAL_MAX_LINE + 1
    try:
        with os.fdopen(fd, "rb") as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if not stat.S_ISREG(mode):  # replaced between lstat and open
                return Entries(rows, 0, f"is {_kind(mode)}, not a regular file")
            header = fh.readline(limit)
            if header.rstrip(b"\n") != _journal_header().encode("utf-8"):
                return Entries(rows, 0, "was not written by this pinodual version")
            total = len(header)
            while True:
                line = fh.readline(limit)
                total += len(line)
                if not line:
                    break
                if total > JOURNAL_MAX_BYTES:
                    return Entries(rows, bad, f"is larger than {JOURNAL_MAX_BYTES} bytes")
                if not line.endswith(b"\n"):
                    if len(line) < limit:
                        break  # the last line, cut short
                    bad += 1  # too long: skip the rest of it
                    while line and not line.endswith(b"\n") and total <= JOURNAL_MAX_BYTES:
                        line = fh.readline(limit)
                        total += len(line)
                    continue
                try:
                    entry = json.loads(line.decode("utf-8"), parse_constant=_no_constant)
                except (ValueError, RecursionError):
                    bad += 1
                    continue
                if not isinstance(entry, dict) or set(entry) != {"key", "row"} or \
                        not isinstance(entry["key"], str) or not isinstance(entry["row"], dict):
                    bad += 1
                    continue
                if keys is None or entry["key"] in keys:
                    rows.setdefault(entry["key"], []).append(entry["row"])
    except OSError as exc:
        return Entries(rows, bad, f"cannot be read ({os_reason(exc)})")
    return Entries(rows, bad, None)


def read_journal(path: str | Path) -> dict[str, dict[str, Any]]:
    """The entries of a journal by run key (the first one of each key).

    {} for a journal of another pinodual version, one that is not a regular
    file or is larger than :data:`JOURNAL_MAX_BYTES`. Lines that are no journal
    entry and a last line cut short by an interruption are skipped. The rows
    are as stored: a resumed sweep also checks each row against its run (see
    :func:`~pinodual.study.sweep.run_sweep`).
    """
    return {k: v[0] for k, v in journal_entries(Path(path)).rows.items()}


class Journal:
    """Append-only file of finished rows (one JSON line each, flushed at once).

    Created with its header line (the file must not exist); ``rows`` counts the
    rows added.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows = 0
        self.fh = create_stream(path)
        try:
            self._write(_journal_header() + "\n")
        except BaseException:
            self.close()
            raise

    def _write(self, text: str) -> None:
        self.fh.write(text)
        self.fh.flush()

    def add(self, key: str, row: Mapping[str, Any]) -> None:
        """Append the row of the run ``key`` (strict JSON: no NaN, no infinity)."""
        self._write(json.dumps({"key": key, "row": row}, allow_nan=False) + "\n")
        self.rows += 1

    def close(self) -> None:
        """Close the file; an error closing it is ignored (what was flushed stays)."""
        with suppress(OSError):  # a full disk: what was flushed stays
            self.fh.close()
