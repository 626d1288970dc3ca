"""Writing single files atomically: a temporary name in the same folder, then a rename.

A file inside a results folder that is being built (:func:`pinodual.io.atomic_dir`)
is written relative to that folder's open descriptor and recorded in its
manifest; any other file is written next to its final name.
"""

from __future__ import annotations

import errno
import os
import secrets
import stat
from collections.abc import Iterator, Sequence
from pathlib import Path

from pinodual.exceptions import ResultsError
from pinodual.io.folders import write_in_open_folder
from pinodual.io.reading import kind_of, os_reason

__all__ = ["atomic_write_bytes", "atomic_write_text", "check_output_file"]


def _unique(folder: Path, prefix: str, suffix: str) -> Iterator[Path]:
    for _ in range(100):
        yield folder / f"{prefix}{secrets.token_hex(4)}{suffix}"
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(folder))


def _create_unique_file(folder: Path, prefix: str, suffix: str) -> tuple[int, Path]:
    """Create a new file (mode 0666 minus the umask); its descriptor and path."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for candidate in _unique(folder, prefix, suffix):
        try:
            return os.open(candidate, flags, 0o666), candidate
        except FileExistsError:
            continue
    raise AssertionError("unreachable")  # pragma: no cover


def check_output_file(path: str | Path, inputs: Sequence[str | Path] = (),
                      flag: str = "--out") -> Path:
    """Check that ``path`` may be written as a regular file; return it as a Path.

    Accepted: a new name in an existing folder, or an existing regular file
    that is none of ``inputs``.

    Raises:
        ResultsError: ``path`` is empty, ends with a slash, or names a folder, a
            symbolic link, a device, FIFO or socket, one of ``inputs``, or sits
            in a folder that does not exist. The message starts with ``flag``.
    """
    text = os.fspath(path)
    if not text:
        raise ResultsError(f"{flag}: empty path")
    if text.endswith(os.sep):
        raise ResultsError(f"{flag} {text}: names a folder; give a file name inside it")
    target = Path(text)
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ResultsError(f"{flag} {target}: {os_reason(exc)}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise ResultsError(f"{flag} {target} is a directory; give a file name")
        if not stat.S_ISREG(st.st_mode):
            raise ResultsError(f"{flag} {target} is {kind_of(st.st_mode)}; "
                               "pinodual only replaces regular files")
        for src in inputs:
            try:
                same = os.path.samefile(target, src)
            except OSError:
                same = False
            if same:
                raise ResultsError(f"{flag} {target} is the input file {src}; "
                                   "choose another name")
    folder = target.parent
    if not folder.is_dir():
        raise ResultsError(f"{flag} {target}: folder {folder} does not exist")
    return target


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    The file gets mode 0666 minus the umask. An existing ``path`` is replaced
    only if it is a regular file (never a symbolic link, device or FIFO). Inside
    a results folder being built by :func:`pinodual.io.atomic_dir`, the file is
    created relative to the folder's open descriptor (no link followed, the
    temporary name created exclusively), only over a file pinodual wrote there,
    and listed in the folder's manifest.

    Raises:
        ResultsError: The folder does not exist or is not writable, the disk is
            full, or ``path`` is not a regular file. Nothing is left behind.
    """
    target = Path(path)
    if write_in_open_folder(target, data):
        return
    folder = target.parent
    if not folder.is_dir():
        raise ResultsError(f"cannot write {target}: folder {folder} does not exist")
    try:
        st = os.lstat(target)
    except OSError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ResultsError(f"cannot write {target}: it is {kind_of(st.st_mode)}, "
                           "not a regular file")
    tmp: Path | None = None
    try:
        fd, tmp = _create_unique_file(folder, f".{target.name}.", ".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise ResultsError(f"cannot write {target}: {os_reason(exc)}") from None
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` atomically (see :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


