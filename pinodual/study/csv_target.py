"""A frame task's target read from a CSV file of sampled poses.

File format: UTF-8 text, one header line naming the seven columns ``t, x, y,
z, roll, pitch, yaw`` (in any order; blanks around names ignored), then one row
per sample. ``t`` is the time [s], strictly increasing; ``x, y, z`` the
target's position [m] and ``roll, pitch, yaw`` its orientation [rad]
(``R = Rz(yaw) Ry(pitch) Rx(roll)``, the URDF convention), both expressed in
the task's reference frame. At least two rows; every value finite.

Numbers are ASCII decimals, ``[+-]digits[.digits][(e|E)[+-]digits]`` (``.5``
and ``5.`` too), with blanks or tabs around them; ``inf``, ``infinity`` and
``nan`` (any case, with a sign) are read and then refused as not finite.
Anything else Python's ``float`` would take (``1_0``, Arabic-Indic and other
non-ASCII digits, Unicode spaces) is refused as not a number. Consecutive times
differ by at least :data:`MIN_CSV_STEP` (1 us), so the feed-forward (at most
about ``4 max_position / MIN_CSV_STEP`` m/s and ``pi / MIN_CSV_STEP`` rad/s) is
finite. Errors name the file, the line (blank lines counted) and the column,
never the file's text.

Between samples (``t_k <= t <= t_k+1``, ``s = (t - t_k) / (t_k+1 - t_k)``):

- position: linear interpolation ``p = (1 - s) p_k + s p_k+1``;
- orientation: geodesic interpolation ``R = R_k exp(s log(R_k^T R_k+1))``.

Feed-forward ``[v; w]`` (m/s, rad/s, in the reference frame): estimated at each
sample by finite differences, then interpolated linearly in ``s``:

- interior samples: the three-point formula, second order also for uneven
  steps, ``v_k = (h-^2 p_k+1 - h+^2 p_k-1 + (h+^2 - h-^2) p_k) / (h- h+ (h- + h+))``
  with ``h- = t_k - t_k-1``, ``h+ = t_k+1 - t_k``; and the central angular
  velocity ``w_k = log(R_k+1 R_k-1^T) / (t_k+1 - t_k-1)`` (world-axis rate,
  ``d/dt R = S(w) R``);
- first and last samples: one-sided first-order differences.

For a smooth trajectory sampled every h the feed-forward is accurate to
O(h^2) away from the ends (``tests/test_experiment_format.py`` checks a
sampled sinusoid). Before the first sample the target holds the first pose,
after the last the last pose, with zero feed-forward (at ``t_0`` and ``t_N-1``
themselves the samples' own feed-forward applies).
"""

from __future__ import annotations

import array
import csv
import io
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import file_path, finite_float, shown
from pinodual.control.tasks.targets import TargetSample, Trajectory
from pinodual.exceptions import ArgumentTypeError, ConfigError, OptionError
from pinodual.io import read_input_file
from pinodual.models.urdf import rpy_matrix

__all__ = ["COLUMNS", "MAX_CSV_BYTES", "MIN_CSV_STEP", "CsvPose", "read_pose_csv"]

COLUMNS = ("t", "x", "y", "z", "roll", "pitch", "yaw")
"""The columns of a pose CSV file."""
MAX_CSV_BYTES = 64 << 20
"""Largest pose CSV file read [bytes]."""
MIN_CSV_STEP = 1e-6
"""Smallest time step between two samples [s]."""
_CACHE_ENTRIES = 4096  # rotations, velocities and steps kept by a CsvPose

_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
                     r"|[+-]?(?:inf|infinity|nan)", re.IGNORECASE | re.ASCII)


def read_pose_csv(path: str | Path, key: str | None = None, max_position: float = 100.0,
                  max_angle: float = 2 * math.pi) -> NDArray[np.float64]:
    """The samples of a pose CSV file, shape (N, 7) in the order of :data:`COLUMNS`.

    The time and memory are linear in the file's size: a file of plain ASCII
    text (the numbers, commas, blanks and line ends any CSV writer produces) is
    parsed by numpy's text reader in one pass; any other file (quoted cells,
    non-ASCII text, letters) is read row by row with :mod:`csv`, values going
    straight into an array. Both give the same values and the same errors.

    Raises:
        ArgumentTypeError: ``path`` is not a str or path-like object.
        OptionError: ``max_position`` or ``max_angle`` is not a number > 0.
        ConfigError: The file cannot be read, is not CSV, lacks or repeats a
            column, has fewer than two rows, a value that is not an ASCII
            decimal number or not finite, a position beyond ``max_position``
            [m], an angle beyond ``max_angle`` [rad], or a ``t`` that does not
            increase by at least :data:`MIN_CSV_STEP`. The message names the
            file, ``key``, the line and the column, never the file's text.

    """
    file_path(path, "path", exc=ConfigError)
    max_position = finite_float(max_position, "max_position", lo=0.0, lo_open=True, unit="m")
    max_angle = finite_float(max_angle, "max_angle", lo=0.0, lo_open=True, unit="rad")
    src = str(path)
    try:
        raw = read_input_file(path, MAX_CSV_BYTES)
    except OSError as exc:
        raise ConfigError(f"CSV target {src}: {exc.strerror}", None, key) from None
    where = _Where(src, key, max_position, max_angle)
    plain = _read_plain(raw, where)
    if plain is not None:
        return plain
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"CSV target {src}: not UTF-8 text", None, key) from None
    del raw
    return _read_rows(text, where)


class _Where:
    """The file, key and bounds of one read, and the messages naming them."""

    def __init__(self, src: str, key: str | None, max_position: float, max_angle: float
                 ) -> None:
        self.src, self.key = src, key
        self.bounds = (None, max_position, max_position, max_position,
                       max_angle, max_angle, max_angle)

    def error(self, text: str) -> ConfigError:
        return ConfigError(f"CSV target {self.src}: {text}", None, self.key)

    def header(self, header: list[str], line: int) -> None:
        """Refuse a header that does not name the seven columns once each."""
        if sorted(header) != sorted(COLUMNS):
            raise self.error(f"line {line}: the header must name the columns "
                             f"{', '.join(COLUMNS)}; {_header_problem(header)}")

    def cell(self, text: str, line: int, j: int) -> float:
        """The value of one cell (column ``COLUMNS[j]``), checked as a number in its bounds."""
        cell = text.strip(" \t")
        if not _NUMBER.fullmatch(cell):
            raise self.error(f"line {line}, column {COLUMNS[j]}: not a number (an ASCII "
                             "decimal such as -0.25 or 1.5e-3 is expected)")
        value = float(cell)
        self.value(value, line, j)
        return value

    def value(self, value: float, line: int, j: int) -> None:
        if not math.isfinite(value):
            raise self.error(f"line {line}, column {COLUMNS[j]}: must be finite, got {value!r}")
        bound = self.bounds[j]
        if bound is not None and abs(value) > bound:
            raise self.error(f"line {line}, column {COLUMNS[j]}: must be within "
                             f"+-{bound:.6g}, got {value!r}")

    def row(self, cells: list[str], line: int, order: list[int]) -> list[float]:
        if len(cells) != 7:
            raise self.error(f"line {line} has {len(cells)} values, expected 7")
        return [self.cell(cells[col], line, j) for j, col in enumerate(order)]

    def values(self, data: NDArray[np.float64], line_of: Any) -> None:
        """Refuse the first value (row by row, in the order of COLUMNS) that is out of bounds."""
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(data)
            limits = np.array([np.inf if b is None else b for b in self.bounds])
            bad |= np.abs(data) > limits
        if bad.any():
            r, j = divmod(int(np.argmax(bad.ravel())), 7)
            self.value(float(data[r, j]), line_of(r), j)

    def steps(self, data: NDArray[np.float64], line_of: Any) -> NDArray[np.float64]:
        steps = np.diff(data[:, 0])
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0)) + 1
            now, before = float(data[k, 0]), float(data[k - 1, 0])
            raise self.error(f"column t must strictly increase; line {line_of(k)} has "
                             f"t = {now!r} after {before!r}")
        if np.any(steps < MIN_CSV_STEP):
            k = int(np.argmax(steps < MIN_CSV_STEP)) + 1
            raise self.error(f"line {line_of(k)}, column t: the step from the previous "
                             f"sample is {float(steps[k - 1]):.3g} s, below the minimum "
                             f"{MIN_CSV_STEP:g} s (MIN_CSV_STEP)")
        return data


# --- plain files: numpy's reader --------------------------------------------------------
# Plain: printable ASCII but '"', tabs and line ends; '\r' only before '\n'; no line
# longer than csv's field limit. csv then splits every line at its commas, and
# numpy's reader (Python's own string-to-double conversion) reads the same numbers.
_PLAIN = bytes(c for c in range(0x20, 0x7F) if c != ord('"')) + b"\t\n\r"
_BLANKS = re.compile(rb"(?:[ \t,]*\r?\n)*")
_BLANK_LINE = re.compile(rb"^[ \t,]*\r?(?:\n|\Z)", re.MULTILINE)
_NONBLANK_LINE = re.compile(rb"^[^\n]*[^ \t,\r\n][^\n]*", re.MULTILINE)
_CELL = rb"[ \t]*[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*"
_NOT_A_ROW = re.compile(rb"^(?!(?:" + _CELL + rb"(?:," + _CELL + rb"){6}|[ \t,]*)\r?$)",
                        re.MULTILINE)
_CHUNK = 1 << 23


def _longest_line(raw: bytes) -> int:
    """The length of the longest line of ``raw`` [bytes], in chunks (bounded memory)."""
    arr = np.frombuffer(raw, dtype=np.uint8)
    longest, start = 0, 0
    for offset in range(0, arr.size, _CHUNK):
        ends = np.flatnonzero(arr[offset:offset + _CHUNK] == 10) + offset
        if ends.size:
            longest = max(longest, int(ends[0]) - start)
            if ends.size > 1:
                longest = max(longest, int(np.diff(ends).max()) - 1)
            start = int(ends[-1]) + 1
    return max(longest, arr.size - start)


def _blank_lines_end(raw: bytes, pos: int) -> int:
    """Where the blank lines starting at ``pos`` end (``pos`` itself when there are none)."""
    match = _BLANKS.match(raw, pos)
    return pos if match is None else match.end()


def _loadtxt(raw: bytes | memoryview, start: int = 0) -> NDArray[np.float64]:
    """The rows of ``raw[start:]``, 7 numbers each (ValueError otherwise)."""
    fh = io.BytesIO(raw)
    fh.seek(start)
    block = np.loadtxt(fh, delimiter=",", comments=None, dtype=float, ndmin=2)
    if block.size == 0:
        return np.empty((0, 7))
    if block.shape[1] != 7:
        raise ValueError("not 7 columns")
    return block


def _read_plain(raw: bytes, where: _Where) -> NDArray[np.float64] | None:
    """:func:`read_pose_csv` of a plain file (see above); None when the file is not plain."""
    if not raw.isascii() or raw.translate(None, _PLAIN) or \
            raw.count(b"\r") != raw.count(b"\r\n") or \
            _longest_line(raw) > csv.field_size_limit():
        return None
    head = _blank_lines_end(raw, 0)
    eol = raw.find(b"\n", head)
    eol = len(raw) if eol < 0 else eol
    first = raw[head:eol]
    if not first.strip(b" \t,\r"):
        raise where.error("empty file")
    header_line = raw.count(b"\n", 0, head) + 1
    header = [c.strip() for c in first.rstrip(b"\r").decode("ascii").split(",")]
    where.header(header, header_line)
    order = [header.index(c) for c in COLUMNS]
    body = min(eol + 1, len(raw))
    pos = body
    for _ in range(2):  # two rows of samples
        pos = _blank_lines_end(raw, pos)
        nxt = raw.find(b"\n", pos)
        line = raw[pos:len(raw) if nxt < 0 else nxt]
        if not line.strip(b" \t,\r"):
            raise where.error("needs at least two rows of samples")
        pos = len(raw) if nxt < 0 else nxt + 1

    direct = [False]  # sample k is on line header_line + 1 + k (no blank line before it)

    def line_of(row: int) -> int:
        """The line of sample ``row`` (blank lines counted)."""
        if direct[0]:
            return header_line + 1 + row
        for k, match in enumerate(_NONBLANK_LINE.finditer(raw, body)):
            if k == row:
                return raw.count(b"\n", 0, match.start()) + 1
        raise AssertionError("row beyond the file")  # pragma: no cover

    try:
        block = _loadtxt(raw, body)
        direct[0] = block.shape[0] == raw.count(b"\n", body) + (not raw.endswith(b"\n"))
    except ValueError:  # a line that is no row of seven numbers, or blanks numpy keeps
        bad = _NOT_A_ROW.search(raw, body)
        end = len(raw) if bad is None else bad.start()
        prefix = _BLANK_LINE.sub(b"", raw[body:end])
        try:
            block = _loadtxt(prefix) if prefix else np.empty((0, 7))
        except ValueError:  # pragma: no cover - the grammar above is numpy's
            return None
        if bad is not None:
            where.values(block[:, order], line_of)  # a value of an earlier row comes first
            nxt = raw.find(b"\n", bad.start())
            text = raw[bad.start():len(raw) if nxt < 0 else nxt].rstrip(b"\r").decode("ascii")
            where.row(text.split(","), raw.count(b"\n", 0, bad.start()) + 1, order)
            return None  # pragma: no cover - that line was refused just above
    data = block if order == list(range(7)) else np.ascontiguousarray(block[:, order])
    del block
    where.values(data, line_of)
    return where.steps(data, line_of)


# --- other files: csv, row by row ---------------------------------------------------------
def _read_rows(text: str, where: _Where) -> NDArray[np.float64]:
    """:func:`read_pose_csv` of any file, read row by row with :mod:`csv`.

    Every row is read before any is refused, as a malformed row anywhere is
    reported first; values go into an array as they are read.
    """
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    header_line = 0
    order: list[int] | None = None
    values = array.array("d")
    lines = array.array("q")  # the line each sample row ends on (blank lines counted)
    first_error: ConfigError | None = None
    rows = 0
    try:
        for r in reader:
            if not (r and any(c.strip() for c in r)):
                continue
            if header is None:
                header, header_line = [c.strip() for c in r], reader.line_num
                if sorted(header) == sorted(COLUMNS):
                    order = [header.index(c) for c in COLUMNS]
                continue
            rows += 1
            if order is None or first_error is not None:
                continue
            try:
                values.extend(where.row(r, reader.line_num, order))
                lines.append(reader.line_num)
            except ConfigError as exc:
                first_error = exc
    except csv.Error as exc:  # csv's messages name no content ("field larger than ...")
        raise where.error(f"line {reader.line_num}: malformed CSV ({exc})") from None
    if header is None:
        raise where.error("empty file")
    where.header(header, header_line)
    if rows < 2:
        raise where.error("needs at least two rows of samples")
    if first_error is not None:
        raise first_error
    data = np.frombuffer(values, dtype=float).reshape(-1, 7).copy()
    return where.steps(data, lambda k: int(lines[k]))


def _header_problem(header: list[str]) -> str:
    """What is wrong with a header, naming only the expected columns and positions."""
    missing = [c for c in COLUMNS if c not in header]
    repeated = [c for c in COLUMNS if header.count(c) > 1]
    unknown = [i + 1 for i, h in enumerate(header) if h not in COLUMNS]
    parts = []
    if missing:
        parts.append(f"missing: {', '.join(missing)}")
    if repeated:
        parts.append(f"repeated: {', '.join(repeated)}")
    if unknown:
        shown_cols = ", ".join(str(i) for i in unknown[:5]) + (", ..." if len(unknown) > 5 else "")
        parts.append(f"column(s) {shown_cols} of {len(header)} name none of them")
    return "; ".join(parts)


class CsvPose(Trajectory):
    """Sampled poses, interpolated, with a finite-difference feed-forward.

    See the module docstring for the interpolation and the differentiation.
    The linear feed-forward of every sample is computed (and checked finite)
    here; rotations, angular feed-forward and geodesic steps only for the
    samples a simulation reaches, when it reaches them, with the same
    arithmetic, so a target of millions of samples costs what its size does.

    Args:
        samples: Shape (N, 7), N >= 2: ``t`` [s] increasing by at least
            :data:`MIN_CSV_STEP` per sample, ``x, y, z`` [m], ``roll, pitch,
            yaw`` [rad], in the task's reference frame (as returned by
            :func:`read_pose_csv`).

    Raises:
        ArgumentTypeError: ``samples`` is not an array of numbers.
        ConfigError: Not finite, of the wrong shape, times closer than
            :data:`MIN_CSV_STEP`, or a feed-forward that is not finite.

    """

    def __init__(self, samples: NDArray[np.float64]) -> None:
        if isinstance(samples, (str, bytes)):
            raise ArgumentTypeError(f"samples must be an array of numbers, got {shown(samples)}")
        try:
            s = np.asarray(samples, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ArgumentTypeError(f"samples must be an array of finite numbers, "
                                    f"got {type(samples).__name__}") from None
        if s.ndim != 2 or s.shape[1] != 7 or s.shape[0] < 2 or not np.all(np.isfinite(s)):
            raise ConfigError("CSV target samples must be finite, of shape (N >= 2, 7)")
        t = s[:, 0]
        steps = np.diff(t)
        if np.any(steps <= 0):
            raise ConfigError("CSV target times must strictly increase")
        if np.any(steps < MIN_CSV_STEP):
            k = int(np.argmax(steps < MIN_CSV_STEP)) + 1
            raise ConfigError(f"CSV target samples[{k}]: the time step "
                              f"{float(steps[k - 1]):.3g} s is below the minimum "
                              f"{MIN_CSV_STEP:g} s (MIN_CSV_STEP)")
        self.t = t.copy()
        self.p = s[:, 1:4].copy()
        self._rpy = s[:, 4:7].copy()
        with np.errstate(over="ignore", invalid="ignore"):  # refused below if so
            v = np.empty((t.size, 3))
            v[0] = (self.p[1] - self.p[0]) / (t[1] - t[0])
            v[-1] = (self.p[-1] - self.p[-2]) / (t[-1] - t[-2])
            hm, hp = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
            v[1:-1] = (hm * hm * self.p[2:] - hp * hp * self.p[:-2]
                       + (hp * hp - hm * hm) * self.p[1:-1]) / (hm * hp * (hm + hp))
        if not np.isfinite(v).all():  # positions too far apart for the steps
            k = int(np.argmax(~np.isfinite(v).all(axis=1)))
            raise ConfigError(f"CSV target samples[{k}]: the feed-forward is not finite "
                              "(positions too far apart for the time steps)")
        self._v = v
        # rotations, angular feed-forward and geodesic steps are computed for the
        # samples a simulation reaches, when it reaches them (a few at a time)
        self._cache: dict[tuple[str, int], NDArray[np.float64]] = {}

    def _cached(self, kind: str, k: int, make: Any) -> NDArray[np.float64]:
        value = self._cache.get((kind, k))
        if value is None:
            if len(self._cache) >= _CACHE_ENTRIES:
                self._cache.clear()
            value = self._cache[(kind, k)] = make(k)
        return value

    def _rotation(self, k: int) -> NDArray[np.float64]:
        """R_k = Rz(yaw) Ry(pitch) Rx(roll) of sample ``k``."""
        return self._cached("R", k, lambda i: rpy_matrix(*self._rpy[i]))

    def _angular(self, k: int) -> NDArray[np.float64]:
        """w_k [rad/s]: central (one-sided at the ends) difference of the rotations."""
        n = self.t.size
        lo, hi = max(k - 1, 0), min(k + 1, n - 1)
        return pin.log3(self._rotation(hi) @ self._rotation(lo).T) / (self.t[hi] - self.t[lo])

    def _velocity(self, k: int) -> NDArray[np.float64]:
        """The feed-forward [v_k; w_k] of sample ``k`` [m/s, rad/s]."""
        return self._cached("v", k, lambda i: np.concatenate([self._v[i], self._angular(i)]))

    def _step(self, k: int) -> NDArray[np.float64]:
        """log(R_k^T R_k+1) [rad], the geodesic from sample ``k`` to the next."""
        return self._cached("s", k, lambda i: pin.log3(self._rotation(i).T
                                                       @ self._rotation(i + 1)))

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The feed-forward [v; w] at every sample, shape (N, 6) [m/s, rad/s] (computed now)."""
        w = np.array([self._angular(k) for k in range(self.t.size)])
        return np.hstack([self._v, w])

    def __call__(self, t: float) -> TargetSample:
        """The interpolated pose and feed-forward at ``t`` [s].

        Raises:
            OptionError: ``t`` is not a finite number.

        """
        if not _finite_time(t):
            raise OptionError(f"t must be a finite number [s], got {shown(t)}")
        ts = self.t
        if t < ts[0] or t > ts[-1]:
            k = 0 if t < ts[0] else ts.size - 1
            return TargetSample(pin.SE3(self._rotation(k).copy(), self.p[k].copy()),
                                np.zeros(6))
        k = min(int(np.searchsorted(ts, t, side="right")) - 1, ts.size - 2)
        s = (t - ts[k]) / (ts[k + 1] - ts[k])
        p = (1.0 - s) * self.p[k] + s * self.p[k + 1]
        R = self._rotation(k) @ pin.exp3(s * self._step(k))
        vel = (1.0 - s) * self._velocity(k) + s * self._velocity(k + 1)
        return TargetSample(pin.SE3(R, p), vel)

    def __repr__(self) -> str:
        return f"CsvPose({self.t.size} samples, t = {self.t[0]:g}..{self.t[-1]:g} s)"


def _finite_time(t: Any) -> bool:
    try:
        return not isinstance(t, (str, bytes)) and math.isfinite(t)
    except TypeError:
        return False
