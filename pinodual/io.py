"""Atomic file and folder writes: a reader never sees a half-written result."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pinodual.exceptions import ResultsError

__all__ = [
    "INCOMPLETE_MARKER",
    "atomic_dir",
    "atomic_write_bytes",
    "atomic_write_text",
    "interrupted",
    "mark_interrupted",
    "read_input_file",
]

_interrupted = False


def mark_interrupted() -> None:
    """Record that the process was asked to stop (set by the CLI's signal handler).

    From then on :func:`atomic_dir` refuses to commit a folder, even if the
    exception that the handler raised was swallowed by library code.
    """
    global _interrupted
    _interrupted = True


def interrupted() -> bool:
    """True once :func:`mark_interrupted` was called."""
    return _interrupted

INCOMPLETE_MARKER = "INCOMPLETE"
"""Name of the file that marks a results folder whose writing was interrupted."""


def read_input_file(path: str | Path, max_bytes: int) -> bytes:
    """Read an input file of at most ``max_bytes``.

    Raises:
        OSError: With a one-phrase ``strerror`` ("file not found", "is a
            directory, not a file", "file is larger than N bytes", ...), for the
            caller to wrap into its own PinodualError.
    """
    p = Path(path)
    try:
        if p.stat().st_size > max_bytes:
            raise OSError(0, f"file is larger than {max_bytes} bytes")
        return p.read_bytes()
    except FileNotFoundError:
        raise OSError(0, "file not found") from None
    except IsADirectoryError:
        raise OSError(0, "is a directory, not a file") from None
    except OSError as exc:
        if exc.errno == 0:
            raise
        raise OSError(0, f"cannot read file ({exc.strerror})") from None


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    Raises:
        ResultsError: The folder does not exist or is not writable. Nothing is
            left behind in that case.

    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise ResultsError(f"cannot write {target}: folder {folder} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ResultsError(f"cannot write {target}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise ResultsError(f"cannot write {target}: {exc.strerror}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` atomically (see :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


@contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Build a folder under a temporary name and rename it to ``path`` at the end.

    The body writes into the yielded folder. On success the previous ``path``
    (if any) is replaced as a whole. If the body raises or is interrupted, the
    temporary folder keeps an ``INCOMPLETE`` marker file and its hidden name, and
    the previous ``path`` is left untouched.

    Raises:
        ResultsError: The parent folder cannot be created or written.

    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial",
                                    dir=target.parent))
    except OSError as exc:
        raise ResultsError(f"cannot create {target}: {exc.strerror}") from None
    marker = tmp / INCOMPLETE_MARKER
    marker.write_text("this folder was not completely written\n")
    try:
        yield tmp
        if _interrupted:
            raise ResultsError(f"interrupted: {target} was not written (partial files in {tmp})")
        marker.unlink()
        if target.exists():
            old = target.with_name(f".{target.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(target, old)
            os.replace(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    except OSError as exc:
        raise ResultsError(f"cannot write {target}: {exc.strerror}") from None
