"""Safe file and folder I/O: bounded reads, atomic writes, results folders that lose no file.

Reading (:mod:`pinodual.io.reading`): regular files only, at most a given size,
never blocking on a FIFO. Single files (:mod:`pinodual.io.files`) are written
to a temporary name in the same folder and renamed. Results folders
(:mod:`pinodual.io.folders`) are built under a hidden partial name, written
relative to an open descriptor, listed in a manifest of exactly what was
written, and renamed into place; an existing folder is only replaced when it
holds nothing but files pinodual wrote.
"""

from pinodual.io.files import atomic_write_bytes, atomic_write_text, check_output_file
from pinodual.io.folders import (
    INCOMPLETE_MARKER,
    MANIFEST,
    atomic_dir,
    check_output_dir,
    create_stream,
    interrupted,
    mark_interrupted,
    remove_written,
    stale_partials,
)
from pinodual.io.reading import os_reason, parse_toml, read_input_file

__all__ = [
    "INCOMPLETE_MARKER",
    "MANIFEST",
    "atomic_dir",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
    "create_stream",
    "interrupted",
    "mark_interrupted",
    "os_reason",
    "parse_toml",
    "read_input_file",
    "remove_written",
    "stale_partials",
]
