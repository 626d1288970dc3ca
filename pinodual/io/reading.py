"""Reading input files: regular files only, size capped, never blocking; TOML text."""

from __future__ import annotations

import errno
import os
import stat
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["os_reason", "parse_toml", "read_input_file"]

_READ_CHUNK = 1 << 16


def os_reason(exc: BaseException) -> str:
    """What an OS error says, never ``None``: ``"No space left on device (ENOSPC)"``."""
    code = getattr(exc, "errno", None)
    text = getattr(exc, "strerror", None)
    if not text and code:
        text = os.strerror(code)
    if not text:
        text = str(exc) or type(exc).__name__
    name = errno.errorcode.get(code) if isinstance(code, int) and code else None
    return f"{text} ({name})" if name else str(text)


def kind_of(mode: int) -> str:
    """What a file of this mode is, as a phrase ("a FIFO", "a directory", ...)."""
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    return "not a regular file"


# --- reading ------------------------------------------------------------------------
def read_input_file(path: str | Path, max_bytes: int) -> bytes:
    """Read a regular file of at most ``max_bytes`` bytes.

    FIFOs, devices, sockets and folders (also behind a symbolic link) are
    refused before they are opened; the file is opened non-blocking and checked
    again, and at most ``max_bytes + 1`` bytes are ever read.

    Raises:
        OSError: With ``errno`` 0 and a one-phrase ``strerror`` ("file not
            found", "is a directory, not a file", "is a FIFO, not a regular
            file", "file is larger than N bytes", ...), for the caller to wrap
            into its own PinodualError.
    """
    name = os.fspath(path)
    try:
        st = os.stat(name)
    except FileNotFoundError:
        raise OSError(0, "file not found") from None
    except OSError as exc:
        raise OSError(0, f"cannot read file ({os_reason(exc)})") from None
    if stat.S_ISDIR(st.st_mode):
        raise OSError(0, "is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise OSError(0, f"is {kind_of(st.st_mode)}, not a regular file")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(name, flags | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise OSError(0, "file not found") from None
    except OSError as exc:
        raise OSError(0, f"cannot read file ({os_reason(exc)})") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):  # replaced between stat and open
            raise OSError(0, f"is {kind_of(mode)}, not a regular file")
        chunks: list[bytes] = []
        size = 0
        while size <= max_bytes:
            chunk = os.read(fd, min(_READ_CHUNK, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        if exc.errno == 0:
            raise
        raise OSError(0, f"cannot read file ({os_reason(exc)})") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise OSError(0, f"file is larger than {max_bytes} bytes")
    return b"".join(chunks)



def parse_toml(text: str | bytes) -> dict[str, Any]:
    """Parse TOML text (UTF-8 bytes or a string) into a dict.

    Raises:
        ValueError: With a one-phrase reason ("file is not UTF-8 text", "invalid
            TOML (...)", nesting too deep, an integer beyond Python's digit
            limit), for the caller to wrap into its own PinodualError.

    """
    try:
        s = text.decode("utf-8") if isinstance(text, bytes) else text
    except UnicodeDecodeError:
        raise ValueError("file is not UTF-8 text") from None
    try:
        return tomllib.loads(s)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"invalid TOML ({exc})") from None
    except RecursionError:
        raise ValueError("invalid TOML (arrays or tables nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer beyond Python's digit limit
        raise ValueError(f"invalid TOML ({str(exc).split(':')[0]})") from None
