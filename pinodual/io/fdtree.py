"""Folders read and changed through open descriptors: no link is ever followed.

The helpers walk a folder opened with ``O_NOFOLLOW``, tell which entries
pinodual wrote (files listed in a manifest of their folder or one above,
the manifests, pinodual's ``INCOMPLETE`` markers), and remove exactly those.
"""

from __future__ import annotations

import json
import os
import stat
from contextlib import suppress
from dataclasses import dataclass, field

__all__ = [
    "DIR_FLAGS",
    "INCOMPLETE_MARKER",
    "MANIFEST",
    "MARKER_CAP",
    "NEW_FILE_FLAGS",
    "NOFOLLOW",
    "foreign_at",
    "is_marker",
    "lstat_at",
    "manifest_listing",
    "open_dir_at",
    "parent_dirs",
    "read_at",
    "remove_files_at",
    "remove_owned_at",
    "remove_tree_at",
]

INCOMPLETE_MARKER = "INCOMPLETE"
"""Name of the file that marks a results folder whose writing was interrupted."""

MANIFEST = ".pinodual-manifest.json"
"""Name of the file listing every file pinodual wrote into a results folder."""

MARKER_HEAD = "pinodual: this folder was not completely written"
_OLD_MARKER_TEXT = "this folder was not completely written\n"  # written by pinodual <= 0.1.0
MARKER_CAP = 1 << 26  # bytes: a marker lists one line per written file
_MANIFEST_CAP = 1 << 24
NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
DIR_FLAGS = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | NOFOLLOW | _CLOEXEC
NEW_FILE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW | _CLOEXEC


def lstat_at(name: str, dir_fd: int) -> os.stat_result | None:
    """The status of ``name`` in ``dir_fd`` (a link's own), or None when it does not exist."""
    try:
        return os.stat(name, dir_fd=dir_fd, follow_symlinks=False)
    except FileNotFoundError:
        return None


def read_at(name: str, dir_fd: int, max_bytes: int) -> bytes | None:
    """The bytes of the regular file ``name`` in ``dir_fd`` (no link, no FIFO), else None."""
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | NOFOLLOW | _CLOEXEC, dir_fd=dir_fd)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 16, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return None if size > max_bytes else b"".join(chunks)
    except OSError:
        return None
    finally:
        os.close(fd)


def open_dir_at(rel: str, dir_fd: int, create: bool = False) -> int:
    """Open the folder ``rel`` (``a/b``) below ``dir_fd`` without following links."""
    fd = os.dup(dir_fd)
    try:
        for part in (p for p in rel.split("/") if p):
            if create and lstat_at(part, fd) is None:
                with suppress(FileExistsError):
                    os.mkdir(part, 0o777, dir_fd=fd)
            sub = os.open(part, DIR_FLAGS, dir_fd=fd)
            os.close(fd)
            fd = sub
    except BaseException:
        os.close(fd)
        raise
    return fd


@dataclass
class _Scan:
    """What a walk of a folder found: entries, manifests by folder, valid markers."""

    entries: list[tuple[str, os.stat_result]] = field(default_factory=list)
    manifests: dict[str, set[str] | None] = field(default_factory=dict)
    markers: set[str] = field(default_factory=set)

    def owned(self) -> set[str]:
        """Files listed in a manifest of their folder or one above, the manifests, markers."""
        out = set(self.markers)
        for rel, listed in self.manifests.items():
            if listed is None:
                continue
            base = rel.rsplit("/", 1)[0] + "/" if "/" in rel else ""
            out.add(rel)
            out.update(base + f for f in listed)
        return out


def manifest_listing(raw: bytes | None) -> set[str] | None:
    """The relative paths a manifest's text lists, or None if it is not pinodual's."""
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


def is_marker(raw: bytes | None) -> bool:
    """True when ``raw`` is the text of one of pinodual's INCOMPLETE markers."""
    if raw is None:
        return False
    head = raw[:4096].decode("utf-8", "replace")
    return head.startswith(MARKER_HEAD) or head == _OLD_MARKER_TEXT


def _scan(fd: int) -> _Scan:
    """Walk the folder open as ``fd`` (links not followed), reading manifests and markers."""
    scan = _Scan()
    stack = [("", os.dup(fd))]
    while stack:
        rel, dfd = stack.pop()
        try:
            with os.scandir(dfd) as it:
                names = sorted(entry.name for entry in it)
            for name in names:
                sub = f"{rel}/{name}" if rel else name
                st = lstat_at(name, dfd)
                if st is None:
                    continue
                scan.entries.append((sub, st))
                if stat.S_ISDIR(st.st_mode):
                    stack.append((sub, os.open(name, DIR_FLAGS, dir_fd=dfd)))
                elif stat.S_ISREG(st.st_mode) and name == MANIFEST:
                    scan.manifests[sub] = manifest_listing(read_at(name, dfd, _MANIFEST_CAP))
                elif stat.S_ISREG(st.st_mode) and name == INCOMPLETE_MARKER \
                        and is_marker(read_at(name, dfd, MARKER_CAP)):
                    scan.markers.add(sub)
        finally:
            os.close(dfd)
    scan.entries.sort()
    return scan


def foreign_at(fd: int) -> str | None:
    """The first entry of the folder open as ``fd`` that pinodual did not write, or None.

    Owned: files listed in a manifest of their own folder or of a folder above
    them, the manifests themselves, pinodual's INCOMPLETE markers, and the
    folders leading to those files. A folder without a manifest of its own at
    the top is not walked: its first entry is foreign.
    """
    with os.scandir(fd) as it:
        top = sorted(entry.name for entry in it)
    if not top:
        return None
    if MANIFEST not in top or manifest_listing(read_at(MANIFEST, fd, _MANIFEST_CAP)) is None:
        return next((n for n in top if n != MANIFEST), top[0])
    scan = _scan(fd)
    owned = scan.owned()
    dirs: set[str] = set()
    for rel in owned:
        while "/" in rel:
            rel = rel.rsplit("/", 1)[0]
            dirs.add(rel)
    for rel, st in scan.entries:
        if stat.S_ISDIR(st.st_mode):
            if rel not in dirs:
                return rel
        elif not stat.S_ISREG(st.st_mode) or rel not in owned:
            return rel
    return None


def remove_files_at(fd: int, files: set[str], dirs: set[str]) -> None:
    """Unlink the regular ``files`` below ``fd``, then the ``dirs`` that are left empty."""
    for rel in sorted(files):
        parent, _, name = rel.rpartition("/")
        with suppress(OSError):
            dfd = open_dir_at(parent, fd)
            try:
                st = lstat_at(name, dfd)
                if st is not None and stat.S_ISREG(st.st_mode):
                    os.unlink(name, dir_fd=dfd)
            finally:
                os.close(dfd)
    for rel in sorted(dirs, key=lambda d: -d.count("/")):
        parent, _, name = rel.rpartition("/")
        with suppress(OSError):
            dfd = open_dir_at(parent, fd)
            try:
                os.rmdir(name, dir_fd=dfd)
            finally:
                os.close(dfd)


def parent_dirs(files: set[str]) -> set[str]:
    """Every folder on the way to ``files`` (``a/b/c.txt`` -> ``a``, ``a/b``)."""
    out: set[str] = set()
    for rel in files:
        while "/" in rel:
            rel = rel.rsplit("/", 1)[0]
            out.add(rel)
    return out


def remove_owned_at(fd: int) -> None:
    """Remove what pinodual wrote in the folder open as ``fd`` (manifests' files, markers)."""
    owned = _scan(fd).owned()
    remove_files_at(fd, owned, parent_dirs(owned))


def remove_tree_at(fd: int) -> None:
    """Remove every file and folder below ``fd`` (links removed, never followed)."""
    with os.scandir(fd) as it:
        names = [entry.name for entry in it]
    for name in names:
        st = lstat_at(name, fd)
        if st is None:
            continue
        if stat.S_ISDIR(st.st_mode):
            sub = os.open(name, DIR_FLAGS, dir_fd=fd)
            try:
                remove_tree_at(sub)
            finally:
                os.close(sub)
            os.rmdir(name, dir_fd=fd)
        else:
            os.unlink(name, dir_fd=fd)
