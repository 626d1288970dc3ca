"""Safe file and folder writes: a reader never sees a half-written result, no user file is lost.

Files are written to a temporary name in the same folder and renamed. Results
folders are built as a hidden ``.<name>.<random>.partial`` folder that holds an
``INCOMPLETE`` marker until it has been renamed into place; they carry a
manifest (:data:`MANIFEST`) listing every file pinodual wrote. An existing
folder is only ever replaced when it is empty or holds nothing but files
listed in such manifests. New files and folders get the usual permissions of
the umask (0644 / 0755 under umask 022).
"""

from __future__ import annotations

import errno
import json
import os
import secrets
import shutil
import socket
import stat
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from pinodual.exceptions import ResultsError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "INCOMPLETE_MARKER",
    "MANIFEST",
    "atomic_dir",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
    "interrupted",
    "mark_interrupted",
    "os_reason",
    "parse_toml",
    "read_input_file",
    "stale_partials",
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

MANIFEST = ".pinodual-manifest.json"
"""Name of the file listing every file pinodual wrote into a results folder."""

_MARKER_HEAD = "pinodual: this folder was not completely written"
_OLD_MARKER_TEXT = "this folder was not completely written\n"  # written by pinodual <= 0.1.0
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


def _kind(mode: int) -> str:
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
        raise OSError(0, f"is {_kind(st.st_mode)}, not a regular file")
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
            raise OSError(0, f"is {_kind(mode)}, not a regular file")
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


# --- single files -------------------------------------------------------------------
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
            raise ResultsError(f"{flag} {target} is {_kind(st.st_mode)}; "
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
    only if it is a regular file (never a symbolic link, device or FIFO).

    Raises:
        ResultsError: The folder does not exist or is not writable, the disk is
            full, or ``path`` is not a regular file. Nothing is left behind.
    """
    target = Path(path)
    folder = target.parent
    if not folder.is_dir():
        raise ResultsError(f"cannot write {target}: folder {folder} does not exist")
    try:
        st = os.lstat(target)
    except OSError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ResultsError(f"cannot write {target}: it is {_kind(st.st_mode)}, "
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


# --- results folders ----------------------------------------------------------------
def _read_small(path: Path, max_bytes: int) -> bytes | None:
    """The bytes of a regular file (not a link) of at most ``max_bytes``, else None."""
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return None
        return read_input_file(path, max_bytes)
    except OSError:
        return None


def _is_marker(path: Path) -> bool:
    raw = _read_small(path, 4096)
    if raw is None:
        return False
    head = raw.decode("utf-8", "replace")
    return head.startswith(_MARKER_HEAD) or head == _OLD_MARKER_TEXT


def _manifest_files(path: Path) -> set[str] | None:
    """The relative paths a manifest lists, or None if it is not pinodual's."""
    raw = _read_small(path, 1 << 24)
    if raw is None:
        return None
    try:
        data = json.loads(raw.decode("utf-8"))
    except ValueError:
        return None
    if not isinstance(data, dict) or "pinodual" not in data:
        return None
    files = data.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return {f for f in files if f and not f.startswith("/") and ".." not in f.split("/")}


def _tree(root: Path) -> Iterator[tuple[str, os.stat_result]]:
    """Every entry under ``root`` as (relative posix path, lstat), symlinks not followed."""
    stack = [""]
    while stack:
        rel = stack.pop()
        with os.scandir(root / rel if rel else root) as it:
            for entry in it:
                sub = f"{rel}/{entry.name}" if rel else entry.name
                st = entry.stat(follow_symlinks=False)
                yield sub, st
                if stat.S_ISDIR(st.st_mode):
                    stack.append(sub)


def _foreign_entry(root: Path) -> str | None:
    """The first entry under ``root`` that pinodual did not write, or None.

    Owned: files listed in a manifest of their own folder or of a folder above
    them (inside ``root``), the manifests themselves, pinodual's INCOMPLETE
    markers, and the folders leading to those files. A folder without a
    manifest of its own at the top is not walked: its first entry is foreign.
    """
    with os.scandir(root) as it:
        top = sorted(entry.name for entry in it)
    if not top:
        return None
    if MANIFEST not in top or _manifest_files(root / MANIFEST) is None:
        return next((n for n in top if n != MANIFEST), top[0])
    entries = sorted(_tree(root))
    owned: set[str] = set()
    for rel, st in entries:
        if rel.rsplit("/", 1)[-1] == MANIFEST and stat.S_ISREG(st.st_mode):
            listed = _manifest_files(root / rel)
            if listed is None:
                continue
            base = rel.rsplit("/", 1)[0] + "/" if "/" in rel else ""
            owned.add(rel)
            owned.update(base + f for f in listed)
    dirs: set[str] = set()
    for rel in owned:
        while "/" in rel:
            rel = rel.rsplit("/", 1)[0]
            dirs.add(rel)
    for rel, st in entries:
        if stat.S_ISDIR(st.st_mode):
            if rel not in dirs:
                return rel
        elif not stat.S_ISREG(st.st_mode):
            return rel
        elif rel not in owned and not (rel.rsplit("/", 1)[-1] == INCOMPLETE_MARKER
                                       and _is_marker(root / rel)):
            return rel
    return None


def check_output_dir(path: str | Path, flag: str = "--out") -> Path:
    """Check that ``path`` may become a results folder; return it as a Path.

    Accepted: a new name (its parents are created later), an empty folder, or a
    folder that holds only files pinodual wrote (see :data:`MANIFEST`).

    Raises:
        ResultsError: ``path`` is empty, ends in ``.`` or ``..``, is a file, a
            symbolic link, a device or FIFO, or a folder holding anything
            pinodual did not write. One line that names the folder and what to do.
    """
    text = os.fspath(path)
    if not text:
        raise ResultsError(f"{flag}: empty path")
    last = text.rstrip(os.sep).rsplit(os.sep, 1)[-1]
    if last in ("", ".", ".."):
        raise ResultsError(f"{flag} {text}: give the results folder a name of its own "
                           "(e.g. results), not '.', '..' or '/'")
    target = Path(text)
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise ResultsError(f"{flag} {target}: {os_reason(exc)}") from None
    if stat.S_ISLNK(st.st_mode):
        raise ResultsError(f"{flag} {target} is a symbolic link; pinodual does not replace "
                           "links, choose a new folder")
    if not stat.S_ISDIR(st.st_mode):
        what = "a file" if stat.S_ISREG(st.st_mode) else _kind(st.st_mode)
        raise ResultsError(f"{flag} {target} is {what}, not a folder; choose a new folder")
    try:
        foreign = _foreign_entry(target)
    except OSError as exc:
        raise ResultsError(f"{flag} {target}: cannot list the folder ({os_reason(exc)})") \
            from None
    if foreign is not None:
        raise ResultsError(f"{flag} {target} holds files pinodual did not write (e.g. "
                           f"{foreign}); choose a new folder or remove it")
    return target


def _marker_text() -> str:
    return f"{_MARKER_HEAD}\npid {os.getpid()}\nhost {socket.gethostname()}\n"


def _stale(partial: Path) -> bool:
    """True for a pinodual partial folder whose writer is gone (same host, pid not alive)."""
    marker = partial / INCOMPLETE_MARKER
    if not _is_marker(marker):
        return False
    text = (_read_small(marker, 4096) or b"").decode("utf-8", "replace")
    fields = dict(line.split(" ", 1) for line in text.splitlines()[1:] if " " in line)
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
    (see :func:`_stale`: same host, writer's process gone); read them first to
    resume an interrupted job. Sorted by name.
    """
    target = Path(path)
    out = []
    for partial in sorted(target.parent.glob(f".{target.name}.*.partial")):
        with suppress(OSError):
            if stat.S_ISDIR(os.lstat(partial).st_mode) and _stale(partial):
                out.append(partial)
    return out


def _remove_stale_partials(target: Path) -> None:
    """Delete ``.<name>.*.partial`` folders left by interrupted pinodual runs."""
    for partial in stale_partials(target):
        with suppress(OSError):
            shutil.rmtree(partial)


def _write_manifest(folder: Path) -> None:
    from pinodual import __version__

    files = sorted(rel for rel, st in _tree(folder) if stat.S_ISREG(st.st_mode)
                   and rel not in (MANIFEST, INCOMPLETE_MARKER))
    atomic_write_text(folder / MANIFEST, json.dumps(
        {"pinodual": __version__, "files": files}, indent=1) + "\n")


def _mkdir_unique(folder: Path, prefix: str, suffix: str) -> Path:
    for candidate in _unique(folder, prefix, suffix):
        try:
            os.mkdir(candidate, 0o777)
        except FileExistsError:
            continue
        return candidate
    raise AssertionError("unreachable")  # pragma: no cover


def _commit(tmp: Path, target: Path) -> None:
    """Rename the finished ``tmp`` to ``target``, replacing only what pinodual wrote."""
    try:
        os.replace(tmp, target)  # target absent, or an empty folder
        return
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
    check_output_dir(target, flag="results folder")  # it holds files now: all pinodual's?
    old = _mkdir_unique(target.parent, f".{target.name}.", ".old")
    try:
        os.replace(target, old)
    except OSError:
        old.rmdir()
        raise
    foreign = _foreign_or_unknown(old)
    if foreign is not None:  # a file arrived in the meantime: put it all back
        os.replace(old, target)
        raise ResultsError(f"results folder {target} holds files pinodual did not write "
                           f"(e.g. {foreign}); choose a new folder or remove it")
    try:
        os.replace(tmp, target)
    except OSError:
        with suppress(OSError):
            os.replace(old, target)
        raise
    if _foreign_or_unknown(old) is None:
        shutil.rmtree(old, ignore_errors=True)


def _foreign_or_unknown(folder: Path) -> str | None:
    """:func:`_foreign_entry`, or the folder itself when it cannot be listed."""
    try:
        return _foreign_entry(folder)
    except OSError:
        return folder.name


@contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Build a results folder under a temporary name and rename it to ``path`` at the end.

    ``path`` is checked first (:func:`check_output_dir`); stale partial folders
    of interrupted pinodual runs next to it are removed. The body writes into
    the yielded folder. On success a manifest listing every file is added, the
    folder is renamed to ``path`` (replacing an empty folder or one pinodual
    wrote) and then its ``INCOMPLETE`` marker is removed. If the body is
    interrupted (Ctrl-C, SIGTERM), the temporary folder keeps the marker and
    its hidden name; if the body raises an error or the final rename fails, the
    temporary folder is removed. ``path`` is left untouched in every failure.

    Raises:
        ResultsError: ``path`` is refused by :func:`check_output_dir`, or the
            folder cannot be created or renamed (the message says why).
    """
    target = check_output_dir(path, flag="results folder")
    created = _missing_parents(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_partials(target)
        tmp = _mkdir_unique(target.parent, f".{target.name}.", ".partial")
    except OSError as exc:
        _discard(None, created)
        raise ResultsError(f"cannot create {target}: {os_reason(exc)}") from None
    try:
        (tmp / INCOMPLETE_MARKER).write_text(_marker_text())
    except OSError as exc:
        _discard(tmp, created)
        raise ResultsError(f"cannot write {target}: {os_reason(exc)}") from None
    try:
        yield tmp
    except Exception as exc:
        if not _interrupted:  # an error, not a stop: leave nothing behind
            _discard(tmp, created)
        if isinstance(exc, OSError) and not isinstance(exc, ResultsError):
            raise ResultsError(f"cannot write {target}: {os_reason(exc)}") from None
        raise
    if _interrupted:
        raise ResultsError(f"interrupted: {target} was not written (partial files in {tmp})")
    try:
        _write_manifest(tmp)
        _commit(tmp, target)
    except BaseException as exc:
        _discard(tmp, created)
        if isinstance(exc, ResultsError):
            raise
        if isinstance(exc, OSError):
            raise ResultsError(f"cannot write {target}: {os_reason(exc)}") from None
        raise
    try:
        (target / INCOMPLETE_MARKER).unlink(missing_ok=True)
    except OSError as exc:
        raise ResultsError(f"wrote {target} but cannot remove its {INCOMPLETE_MARKER} marker: "
                           f"{os_reason(exc)}") from None


def _missing_parents(target: Path) -> list[Path]:
    """The folders above ``target`` that do not exist yet, deepest first."""
    missing = []
    parent = target.parent
    while not os.path.lexists(parent) and parent != parent.parent:
        missing.append(parent)
        parent = parent.parent
    return missing


def _discard(tmp: Path | None, created: list[Path]) -> None:
    """Remove our partial folder and the (still empty) parents we created for it."""
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    for folder in created:
        try:
            folder.rmdir()
        except OSError:
            break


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
