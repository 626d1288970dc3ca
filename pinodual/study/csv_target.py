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

_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
                     r"|[+-]?(?:inf|infinity|nan)", re.IGNORECASE | re.ASCII)


def read_pose_csv(path: str | Path, key: str | None = None, max_position: float = 100.0,
                  max_angle: float = 2 * math.pi) -> NDArray[np.float64]:
    """The samples of a pose CSV file, shape (N, 7) in the order of :data:`COLUMNS`.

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
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"CSV target {src}: not UTF-8 text", None, key) from None
    reader = csv.reader(io.StringIO(text))
    rows: list[list[str]] = []
    lines: list[int] = []  # the file line each row ends on (blank lines counted)
    try:
        for r in reader:
            if r and any(c.strip() for c in r):
                rows.append(r)
                lines.append(reader.line_num)
    except csv.Error as exc:  # csv's messages name no content ("field larger than ...")
        raise ConfigError(f"CSV target {src}: line {reader.line_num}: malformed CSV ({exc})",
                          None, key) from None
    if not rows:
        raise ConfigError(f"CSV target {src}: empty file", None, key)
    header = [c.strip() for c in rows[0]]
    if sorted(header) != sorted(COLUMNS):
        raise ConfigError(f"CSV target {src}: line {lines[0]}: the header must name the "
                          f"columns {', '.join(COLUMNS)}; {_header_problem(header)}",
                          None, key)
    order = [header.index(c) for c in COLUMNS]
    if len(rows) < 3:
        raise ConfigError(f"CSV target {src}: needs at least two rows of samples", None, key)
    data = np.empty((len(rows) - 1, 7))
    for i, row in enumerate(rows[1:]):
        line = lines[i + 1]
        if len(row) != 7:
            raise ConfigError(f"CSV target {src}: line {line} has {len(row)} values, "
                              "expected 7", None, key)
        for j, col in enumerate(order):
            cell = row[col].strip(" \t")
            if not _NUMBER.fullmatch(cell):
                raise ConfigError(f"CSV target {src}: line {line}, column {COLUMNS[j]}: "
                                  "not a number (an ASCII decimal such as -0.25 or 1.5e-3 "
                                  "is expected)", None, key)
            value = float(cell)
            if not math.isfinite(value):
                raise ConfigError(f"CSV target {src}: line {line}, column {COLUMNS[j]}: "
                                  f"must be finite, got {value!r}", None, key)
            bound = max_position if 1 <= j <= 3 else max_angle if j >= 4 else None
            if bound is not None and abs(value) > bound:
                raise ConfigError(f"CSV target {src}: line {line}, column {COLUMNS[j]}: "
                                  f"must be within +-{bound:.6g}, got {value!r}", None, key)
            data[i, j] = value
    steps = np.diff(data[:, 0])
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        now, before = float(data[k, 0]), float(data[k - 1, 0])
        raise ConfigError(f"CSV target {src}: column t must strictly increase; line "
                          f"{lines[k + 1]} has t = {now!r} after {before!r}", None, key)
    if np.any(steps < MIN_CSV_STEP):
        k = int(np.argmax(steps < MIN_CSV_STEP)) + 1
        raise ConfigError(f"CSV target {src}: line {lines[k + 1]}, column t: the step from the "
                          f"previous sample is {float(steps[k - 1]):.3g} s, below the minimum "
                          f"{MIN_CSV_STEP:g} s (MIN_CSV_STEP)", None, key)
    return data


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
        self.R = np.array([rpy_matrix(*row) for row in s[:, 4:7]])
        n = t.size
        with np.errstate(over="ignore", invalid="ignore"):  # refused below if so
            v = np.empty((n, 3))
            w = np.empty((n, 3))
            v[0] = (self.p[1] - self.p[0]) / (t[1] - t[0])
            v[-1] = (self.p[-1] - self.p[-2]) / (t[-1] - t[-2])
            w[0] = pin.log3(self.R[1] @ self.R[0].T) / (t[1] - t[0])
            w[-1] = pin.log3(self.R[-1] @ self.R[-2].T) / (t[-1] - t[-2])
            for k in range(1, n - 1):
                hm, hp = t[k] - t[k - 1], t[k + 1] - t[k]
                v[k] = (hm * hm * self.p[k + 1] - hp * hp * self.p[k - 1]
                        + (hp * hp - hm * hm) * self.p[k]) / (hm * hp * (hm + hp))
                w[k] = pin.log3(self.R[k + 1] @ self.R[k - 1].T) / (t[k + 1] - t[k - 1])
        self.velocity = np.hstack([v, w])
        if not np.isfinite(self.velocity).all():  # positions too far apart for the steps
            k = int(np.argmax(~np.isfinite(self.velocity).all(axis=1)))
            raise ConfigError(f"CSV target samples[{k}]: the feed-forward is not finite "
                              "(positions too far apart for the time steps)")
        self._steps = [pin.log3(self.R[k].T @ self.R[k + 1]) for k in range(n - 1)]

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
            return TargetSample(pin.SE3(self.R[k].copy(), self.p[k].copy()), np.zeros(6))
        k = min(int(np.searchsorted(ts, t, side="right")) - 1, ts.size - 2)
        s = (t - ts[k]) / (ts[k + 1] - ts[k])
        p = (1.0 - s) * self.p[k] + s * self.p[k + 1]
        R = self.R[k] @ pin.exp3(s * self._steps[k])
        vel = (1.0 - s) * self.velocity[k] + s * self.velocity[k + 1]
        return TargetSample(pin.SE3(R, p), vel)

    def __repr__(self) -> str:
        return f"CsvPose({self.t.size} samples, t = {self.t[0]:g}..{self.t[-1]:g} s)"


def _finite_time(t: Any) -> bool:
    try:
        return not isinstance(t, (str, bytes)) and math.isfinite(t)
    except TypeError:
        return False
