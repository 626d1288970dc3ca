"""Results folders: built under a hidden partial name, renamed into place, never a user file lost.

A results folder is built as a hidden ``.<name>.<random>.partial`` folder that
holds an ``INCOMPLETE`` marker until it has been renamed into place. Every
file is created relative to the partial folder's open descriptor (no link is
followed, temporary names are created exclusively), so replacing the partial
folder, or a folder inside it, by a link while it is written sends nothing
elsewhere. The marker lists each file as it is written and the finished
folder carries a manifest (:data:`MANIFEST`) listing exactly the files
pinodual wrote: a file someone else drops into the folder is never claimed.
An existing folder is only ever replaced when it is empty or holds nothing but
files listed in such manifests, and only those files are ever removed. New
files and folders get the usual permissions of the umask (0644 / 0755 under
umask 022).
"""

from __future__ import annotations

import errno
import json
import os
import secrets
import stat
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from pinodual.exceptions import ResultsError
from pinodual.io.fdtree import (
    DIR_FLAGS,
    INCOMPLETE_MARKER,
    MANIFEST,
    NEW_FILE_FLAGS,
    NOFOLLOW,
    foreign_at,
    lstat_at,
    open_dir_at,
    parent_dirs,
    remove_files_at,
    remove_owned_at,
)
from pinodual.io.partials import marker_text, remove_stale_partials, stale_partials
from pinodual.io.reading import kind_of, os_reason

__all__ = [
    "INCOMPLETE_MARKER",
    "MANIFEST",
    "atomic_dir",
    "check_output_dir",
    "create_stream",
    "interrupted",
    "mark_interrupted",
    "remove_written",
    "stale_partials",
    "write_in_open_folder",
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




# --- checking a results folder ------------------------------------------------------------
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
        what = "a file" if stat.S_ISREG(st.st_mode) else kind_of(st.st_mode)
        raise ResultsError(f"{flag} {target} is {what}, not a folder; choose a new folder")
    try:
        fd = os.open(target, DIR_FLAGS)
        try:
            foreign = foreign_at(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        raise ResultsError(f"{flag} {target}: cannot list the folder ({os_reason(exc)})") \
            from None
    if foreign is not None:
        raise ResultsError(f"{flag} {target} holds files pinodual did not write (e.g. "
                           f"{foreign}); choose a new folder or remove it")
    return target


# --- folders being built --------------------------------------------------------------------
@dataclass
class _Building:
    """A partial results folder open for writing."""

    path: str  # absolute path of the partial folder, as handed to the body
    fd: int  # the partial folder
    parent_fd: int  # the folder holding it and, at the end, the results folder
    name: str  # the partial folder's name in parent_fd
    target: Path  # the results folder, as the caller named it
    owner: _Building | None  # the results folder being built around this one
    owner_rel: str  # this results folder's path inside ``owner`` ("" at the top)
    written: set[str] = field(default_factory=set)
    dirs: set[str] = field(default_factory=set)
    marker: int = -1

    def record(self, rel: str) -> None:
        """Note that ``rel`` was written: in the manifest to come and in the marker now."""
        if rel in self.written:
            return
        self.written.add(rel)
        self.dirs |= parent_dirs({rel})
        if self.marker >= 0:
            os.write(self.marker, f"file {json.dumps(rel)}\n".encode())

    def still_ours(self) -> bool:
        """True while ``name`` in ``parent_fd`` is still the folder this object has open."""
        try:
            a = os.fstat(self.fd)
            b = lstat_at(self.name, self.parent_fd)
        except OSError:
            return False
        return b is not None and (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


_LOCK = threading.RLock()
_BUILDING: list[_Building] = []


def _building_for(path: Path) -> tuple[_Building, str] | None:
    """The innermost folder being built that holds ``path``, and ``path`` inside it."""
    full = os.path.abspath(path)
    with _LOCK:
        for b in sorted(_BUILDING, key=lambda b: -len(b.path)):
            if full.startswith(b.path + os.sep):
                rel = full[len(b.path) + 1:].replace(os.sep, "/")
                if rel and ".." not in rel.split("/"):
                    return b, rel
    return None


def _unique_name(prefix: str, suffix: str) -> Iterator[str]:
    for _ in range(100):
        yield f"{prefix}{secrets.token_hex(4)}{suffix}"
    raise FileExistsError(errno.EEXIST, "no free temporary name")


def _create_at(dir_fd: int, name: str) -> tuple[int, str]:
    """Create a new, uniquely named temporary file for ``name`` in ``dir_fd``."""
    for candidate in _unique_name(f".{name}.", ".tmp"):
        try:
            return os.open(candidate, NEW_FILE_FLAGS, 0o666, dir_fd=dir_fd), candidate
        except FileExistsError:
            continue
    raise AssertionError("unreachable")  # pragma: no cover


def _refuse_foreign(b: _Building, rel: str, dir_fd: int, name: str, shown: Path) -> None:
    st = lstat_at(name, dir_fd)
    if st is not None and (not stat.S_ISREG(st.st_mode) or rel not in b.written):
        what = "a file" if stat.S_ISREG(st.st_mode) else kind_of(st.st_mode)
        raise ResultsError(f"cannot write {shown}: {what} that pinodual did not write is "
                           "in its place")


def write_in_open_folder(path: Path, data: bytes) -> bool:
    """Write ``path`` atomically if it lies in a folder being built; False if it does not.

    The file is created under a temporary name relative to the open folder
    (each folder on the way opened without following links, missing ones
    created), synced and renamed into place; it may replace only a file
    pinodual wrote there. It is listed in the folder's manifest.

    Raises:
        ResultsError: The name is taken by something pinodual did not write,
            or the write fails (the message names the reason).
    """
    hit = _building_for(path)
    if hit is None:
        return False
    b, rel = hit
    parent, _, name = rel.rpartition("/")
    tmp: str | None = None
    dfd = -1
    try:
        dfd = open_dir_at(parent, b.fd, create=True)
        with _LOCK:
            b.dirs |= {d for d in parent_dirs({rel})}
        _refuse_foreign(b, rel, dfd, name, path)
        fd, tmp = _create_at(dfd, name)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, name, src_dir_fd=dfd, dst_dir_fd=dfd)
        tmp = None
        with _LOCK:
            b.record(rel)
    except OSError as exc:
        if isinstance(exc, ResultsError):
            raise
        raise ResultsError(f"cannot write {path}: {os_reason(exc)}") from None
    finally:
        if tmp is not None and dfd >= 0:
            with suppress(OSError):
                os.unlink(tmp, dir_fd=dfd)
        if dfd >= 0:
            os.close(dfd)
    return True


def create_stream(path: str | Path) -> IO[str]:
    """Create ``path`` (a new file in a folder being built) and open it for UTF-8 text.

    For files that grow while a folder is built (a sweep's journal): the file
    is created exclusively relative to the open folder, never through a link,
    and listed in its manifest.

    Raises:
        ResultsError: ``path`` is not inside a folder being built, the name is
            taken, or the file cannot be created.
    """
    target = Path(path)
    hit = _building_for(target)
    if hit is None:
        raise ResultsError(f"cannot write {target}: not inside a results folder being written")
    b, rel = hit
    parent, _, name = rel.rpartition("/")
    try:
        dfd = open_dir_at(parent, b.fd, create=True)
        try:
            fd = os.open(name, NEW_FILE_FLAGS, 0o666, dir_fd=dfd)
        finally:
            os.close(dfd)
    except OSError as exc:
        raise ResultsError(f"cannot write {target}: {os_reason(exc)}") from None
    with _LOCK:
        b.record(rel)
    return os.fdopen(fd, "w", encoding="utf-8")


def remove_written(path: str | Path) -> None:
    """Remove a file pinodual wrote into a folder being built (it leaves the manifest too).

    Raises:
        ResultsError: ``path`` is not a file written into a folder being built.
    """
    target = Path(path)
    hit = _building_for(target)
    if hit is None or hit[1] not in hit[0].written:
        raise ResultsError(f"cannot remove {target}: not a file pinodual wrote here")
    b, rel = hit
    parent, _, name = rel.rpartition("/")
    try:
        dfd = open_dir_at(parent, b.fd)
        try:
            os.unlink(name, dir_fd=dfd)
        finally:
            os.close(dfd)
    except OSError as exc:
        raise ResultsError(f"cannot remove {target}: {os_reason(exc)}") from None
    with _LOCK:
        b.written.discard(rel)


def _begin(parent_fd: int, target: Path, owner: _Building | None, owner_rel: str,
           shown_parent: str) -> _Building:
    """Create the partial folder for ``target`` in ``parent_fd`` and open it."""
    for candidate in _unique_name(f".{target.name}.", ".partial"):
        try:
            os.mkdir(candidate, 0o777, dir_fd=parent_fd)
        except FileExistsError:
            continue
        break
    fd = os.open(candidate, DIR_FLAGS, dir_fd=parent_fd)
    b = _Building(path=os.path.join(shown_parent, candidate), fd=fd, parent_fd=parent_fd,
                  name=candidate, target=target, owner=owner, owner_rel=owner_rel)
    try:
        b.marker = os.open(INCOMPLETE_MARKER, NEW_FILE_FLAGS | os.O_APPEND, 0o666, dir_fd=fd)
        os.write(b.marker, marker_text().encode())
    except BaseException:
        _discard(b)
        raise
    return b


def _discard(b: _Building) -> None:
    """Remove what was written into the partial folder, and the folder if it is then empty."""
    if b.marker >= 0:
        os.close(b.marker)
        b.marker = -1
    with suppress(OSError):
        remove_files_at(b.fd, b.written | {INCOMPLETE_MARKER}, b.dirs)
    if b.still_ours():
        with suppress(OSError):
            os.rmdir(b.name, dir_fd=b.parent_fd)


def _replace_existing(b: _Building, name: str) -> None:
    """Put the finished partial folder in place of the results folder ``name`` pinodual wrote."""
    pfd = b.parent_fd
    old_fd = os.open(name, DIR_FLAGS, dir_fd=pfd)
    try:
        foreign = foreign_at(old_fd)
        if foreign is not None:
            raise ResultsError(f"results folder {b.target} holds files pinodual did not write "
                               f"(e.g. {foreign}); choose a new folder or remove it")
        for old in _unique_name(f".{name}.", ".old"):
            try:
                os.mkdir(old, 0o777, dir_fd=pfd)
            except FileExistsError:
                continue
            break
        try:
            os.replace(name, old, src_dir_fd=pfd, dst_dir_fd=pfd)
        except OSError:
            os.rmdir(old, dir_fd=pfd)
            raise
        foreign = _foreign_or_unknown(old_fd)
        if foreign is not None:  # a file arrived in the meantime: put it all back
            os.replace(old, name, src_dir_fd=pfd, dst_dir_fd=pfd)
            raise ResultsError(f"results folder {b.target} holds files pinodual did not write "
                               f"(e.g. {foreign}); choose a new folder or remove it")
        try:
            os.replace(b.name, name, src_dir_fd=pfd, dst_dir_fd=pfd)
        except OSError:
            with suppress(OSError):
                os.replace(old, name, src_dir_fd=pfd, dst_dir_fd=pfd)
            raise
        with suppress(OSError):
            remove_owned_at(old_fd)
            os.rmdir(old, dir_fd=pfd)
    finally:
        os.close(old_fd)


def _foreign_or_unknown(fd: int) -> str | None:
    """:func:`foreign_at`, or ``"."`` when the folder cannot be listed."""
    with suppress(OSError):
        return foreign_at(fd)
    return "."


def _commit(b: _Building) -> None:
    """Write the manifest and rename the partial folder to its results name."""
    if not b.still_ours():
        raise ResultsError(f"cannot write {b.target}: its partial folder {b.name} was moved or "
                           "replaced while it was written; nothing was committed")
    files = sorted(b.written - {MANIFEST, INCOMPLETE_MARKER})
    from pinodual import __version__

    write_in_open_folder(Path(b.path) / MANIFEST, (json.dumps(
        {"pinodual": __version__, "files": files}, indent=1) + "\n").encode("utf-8"))
    name = b.target.name
    try:
        os.replace(b.name, name, src_dir_fd=b.parent_fd, dst_dir_fd=b.parent_fd)
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
        _replace_existing(b, name)


@contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Build a results folder under a temporary name and rename it to ``path`` at the end.

    ``path`` is checked first (:func:`check_output_dir`); what interrupted
    pinodual runs wrote in stale partial folders next to it is removed. The
    body writes into the yielded folder with :func:`pinodual.io.atomic_write_bytes`,
    :func:`pinodual.io.atomic_write_text`, :func:`create_stream` or a nested
    :func:`atomic_dir`: those writes are made relative to the folder's open
    descriptor and listed in its manifest (a file written any other way is not
    pinodual's). On success the manifest is added, the folder is renamed to
    ``path`` (replacing an empty folder or one pinodual wrote) and then its
    ``INCOMPLETE`` marker is removed. If the body is interrupted (Ctrl-C,
    SIGTERM), the temporary folder keeps the marker (which lists the files
    written so far) and its hidden name; if the body raises an error or the
    final rename fails, what was written is removed. ``path`` is left
    untouched in every failure.

    Raises:
        ResultsError: ``path`` is refused by :func:`check_output_dir`, or the
            folder cannot be created or renamed (the message says why).
    """
    target = Path(path)
    hit = _building_for(target)
    created: list[Path] = []
    parent_fd = -1
    try:
        if hit is None:
            target = check_output_dir(path, flag="results folder")
            created = _missing_parents(target)
            target.parent.mkdir(parents=True, exist_ok=True)
            parent_fd = os.open(target.parent, DIR_FLAGS & ~NOFOLLOW)
            remove_stale_partials(target, parent_fd)
            b = _begin(parent_fd, target, None, "", os.path.abspath(target.parent))
        else:
            owner, rel = hit
            parent_rel, _, name = rel.rpartition("/")
            parent_fd = open_dir_at(parent_rel, owner.fd, create=True)
            with _LOCK:
                owner.dirs |= parent_dirs({rel})
            st = lstat_at(name, parent_fd)
            if st is not None and not stat.S_ISDIR(st.st_mode):
                raise ResultsError(f"results folder {target} is {kind_of(st.st_mode)}, "
                                   "not a folder")
            b = _begin(parent_fd, target, owner, rel,
                       os.path.dirname(os.path.join(owner.path, rel)))
    except OSError as exc:
        if parent_fd >= 0:
            os.close(parent_fd)
        _discard_parents(created)
        if isinstance(exc, ResultsError):
            raise
        raise ResultsError(f"cannot create {target}: {os_reason(exc)}") from None
    with _LOCK:
        _BUILDING.append(b)
    try:
        try:
            yield Path(b.path)
        except Exception as exc:
            if not _interrupted:  # an error, not a stop: leave nothing behind
                _discard(b)
                _discard_parents(created)
            if isinstance(exc, OSError) and not isinstance(exc, ResultsError):
                raise ResultsError(f"cannot write {target}: {os_reason(exc)}") from None
            raise
        if _interrupted:
            raise ResultsError(f"interrupted: {target} was not written "
                               f"(partial files in {b.path})")
        claimed: set[str] = set()
        if b.owner is not None:  # listed in the outer marker before they appear there
            with _LOCK:
                claimed = {f"{b.owner_rel}/{rel}" for rel in b.written | {MANIFEST}
                           if rel != INCOMPLETE_MARKER} - b.owner.written
                for rel in sorted(claimed):
                    b.owner.record(rel)
        try:
            _commit(b)
        except BaseException as exc:
            if b.owner is not None:
                with _LOCK:
                    b.owner.written -= claimed
            _discard(b)
            _discard_parents(created)
            if isinstance(exc, ResultsError):
                raise
            if isinstance(exc, OSError):
                raise ResultsError(f"cannot write {target}: {os_reason(exc)}") from None
            raise
        os.close(b.marker)
        b.marker = -1
        try:
            os.unlink(INCOMPLETE_MARKER, dir_fd=b.fd)
        except OSError as exc:
            raise ResultsError(f"wrote {target} but cannot remove its {INCOMPLETE_MARKER} "
                               f"marker: {os_reason(exc)}") from None
    finally:
        with _LOCK:
            _BUILDING.remove(b)
        if b.marker >= 0:
            os.close(b.marker)
        os.close(b.fd)
        os.close(parent_fd)


def _missing_parents(target: Path) -> list[Path]:
    """The folders above ``target`` that do not exist yet, deepest first."""
    missing = []
    parent = target.parent
    while not os.path.lexists(parent) and parent != parent.parent:
        missing.append(parent)
        parent = parent.parent
    return missing


def _discard_parents(created: list[Path]) -> None:
    """Remove the (still empty) parents created for a results folder, deepest first."""
    for folder in created:
        try:
            folder.rmdir()
        except OSError:
            break
