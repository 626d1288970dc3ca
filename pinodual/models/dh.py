"""Standard Denavit-Hartenberg tables.

Convention (standard, "distal" DH, as in Spong and in the paper's Table 1):
the transform from DH frame ``i-1`` to DH frame ``i`` is::

    T_i = Rz(theta_i + theta_offset_i) @ Tz(d_i) @ Tx(a_i) @ Rx(alpha_i)

so joint ``i`` rotates about the z axis of frame ``i-1``. Lengths ``a`` and
``d`` are in metres, angles ``alpha``, ``theta_offset``, ``lower`` and
``upper`` in radians. Modified (proximal, Craig) DH is a different
convention and is not accepted here.

A joint declared without ``lower``/``upper`` gets the range [-pi, pi]: it
becomes a bounded revolute joint (one coordinate in q), never a URDF
``continuous`` joint (which Pinocchio represents by two coordinates).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import DHTableError
from pinodual.io import read_input_file

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["MAX_JOINTS", "DHJoint", "DHTable", "baxter_table", "dh_transform"]

MAX_JOINTS = 64
"""Largest number of joints a table may have."""

_JOINT_KEYS = ("a", "alpha", "d", "theta_offset", "lower", "upper", "velocity", "effort")
_REQUIRED_KEYS = ("a", "alpha", "d")
_TOP_KEYS = ("name", "joints")
_MAX_FILE_BYTES = 1 << 20


def _show(value: object) -> str:
    """``repr`` of a value, shortened to 40 characters for messages."""
    try:
        text = repr(value)
    except ValueError:  # an integer beyond Python's digit limit for str()
        return "an integer with thousands of digits"
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def _is_finite(value: int | float) -> bool:
    """``math.isfinite`` that is False for integers too large for a float (>= 2**1024)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def dh_transform(a: float, alpha: float, d: float, theta: float) -> NDArray[np.float64]:
    """Return the 4x4 homogeneous transform Rz(theta) Tz(d) Tx(a) Rx(alpha).

    Args:
        a: Link length along the new x axis [m].
        alpha: Link twist about the new x axis [rad].
        d: Link offset along the previous z axis [m].
        theta: Joint angle about the previous z axis, offset included [rad].

    Returns:
        The pose of DH frame ``i`` in DH frame ``i-1``.

    """
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True)
class DHJoint:
    """One revolute joint of a standard DH table.

    Attributes:
        a: Link length [m].
        alpha: Link twist [rad].
        d: Link offset [m].
        theta_offset: Constant added to the joint angle [rad].
        lower: Lower position limit [rad].
        upper: Upper position limit [rad].
        velocity: Velocity limit [rad/s], or ``None`` when unknown.
        effort: Effort limit [N m], or ``None`` when unknown.

    """

    a: float
    alpha: float
    d: float
    theta_offset: float = 0.0
    lower: float = -math.pi
    upper: float = math.pi
    velocity: float | None = None
    effort: float | None = None

    def __post_init__(self) -> None:
        for name in ("a", "alpha", "d", "theta_offset", "lower", "upper"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise DHTableError(f"'{name}' must be a number, got {_show(value)}")
            if not _is_finite(value):
                raise DHTableError(f"'{name}' must be finite, got {_show(value)}")
        for name in ("velocity", "effort"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise DHTableError(f"'{name}' must be a number, got {_show(value)}")
            if not _is_finite(value) or value <= 0.0:
                raise DHTableError(f"'{name}' must be finite and positive, got {_show(value)}")
        if not self.lower < self.upper:
            raise DHTableError(
                f"lower limit {self.lower!r} must be below upper limit {self.upper!r}"
            )

    def transform(self, theta: float) -> NDArray[np.float64]:
        """Pose of this joint's DH frame in the previous one at angle ``theta`` [rad]."""
        return dh_transform(self.a, self.alpha, self.d, theta + self.theta_offset)


@dataclass(frozen=True)
class DHTable:
    """An ordered standard-DH table of revolute joints, base to tip.

    Attributes:
        joints: The joints, joint 1 first.
        name: A short name used in generated models.

    """

    joints: tuple[DHJoint, ...]
    name: str = "arm"
    _source: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if len(self.joints) == 0:
            raise DHTableError("the table has no joints", self._source)
        if len(self.joints) > MAX_JOINTS:
            raise DHTableError(
                f"the table has {len(self.joints)} joints; at most {MAX_JOINTS} are allowed",
                self._source,
            )
        object.__setattr__(self, "joints", tuple(self.joints))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower joint limits [rad], shape (n,)."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper joint limits [rad], shape (n,)."""
        return np.array([j.upper for j in self.joints])

    def forward(self, q: Sequence[float] | NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """DH frames 0..n in frame 0 at joint angles ``q`` [rad].

        Returns:
            ``n + 1`` 4x4 transforms; entry ``i`` is the pose of DH frame ``i``
            in the base frame 0 (entry 0 is the identity).

        """
        qa = np.asarray(q, dtype=float).reshape(-1)
        if qa.shape != (self.n,):
            raise DHTableError(f"q must have {self.n} entries, got {qa.shape[0]}", self._source)
        frames = [np.eye(4)]
        for joint, theta in zip(self.joints, qa, strict=True):
            frames.append(frames[-1] @ joint.transform(float(theta)))
        return frames

    @classmethod
    def from_toml(cls, path: str | Path) -> DHTable:
        """Load a table from a TOML file (see ``docs/dh.md`` for the format).

        Raises:
            DHTableError: The file is missing, unreadable, not TOML, or any entry
                is missing, unknown, not a finite number, or out of range. The
                message names the file, the joint index and the problem.

        """
        src = str(path)
        try:
            raw = read_input_file(path, _MAX_FILE_BYTES)
        except OSError as exc:
            raise DHTableError(str(exc.strerror), src) from None
        return cls.from_toml_string(raw, source=src)

    @classmethod
    def from_toml_string(cls, text: str | bytes, source: str | None = None) -> DHTable:
        """Parse a table from TOML text; ``source`` names it in error messages.

        Raises:
            DHTableError: The text is not UTF-8, not TOML, nested too deeply for
                the parser, or not a valid table (see :meth:`from_toml`).

        """
        src = source if source is not None else "<string>"
        try:
            s = text.decode("utf-8") if isinstance(text, bytes) else text
            data = tomllib.loads(s)
        except UnicodeDecodeError:
            raise DHTableError("file is not UTF-8 text", src) from None
        except tomllib.TOMLDecodeError as exc:
            raise DHTableError(f"invalid TOML ({exc})", src) from None
        except ValueError as exc:  # e.g. an integer beyond Python's digit limit
            raise DHTableError(f"invalid TOML ({str(exc).split(':')[0]})", src) from None
        except RecursionError:
            raise DHTableError("invalid TOML (arrays or tables nested too deeply)", src) from None
        return cls.from_dict(data, source=src)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> DHTable:
        """Build a table from the mapping a TOML file parses to."""
        src = source if source is not None else "<dict>"
        if not isinstance(data, Mapping):
            raise DHTableError("the table must be a mapping", src)
        unknown = sorted(set(data) - set(_TOP_KEYS))
        if unknown:
            raise DHTableError(
                f"unknown key(s) {', '.join(map(repr, unknown))}; "
                f"valid keys are {', '.join(_TOP_KEYS)}",
                src,
            )
        name = data.get("name", "arm")
        if not isinstance(name, str) or not name.isidentifier():
            raise DHTableError(f"'name' must be an identifier string, got {name!r}", src)
        if "joints" not in data:
            raise DHTableError("missing key 'joints' (an array of [[joints]] tables)", src)
        rows = data["joints"]
        if not isinstance(rows, list) or not all(isinstance(r, Mapping) for r in rows):
            raise DHTableError("'joints' must be an array of tables ([[joints]])", src)
        if len(rows) == 0:
            raise DHTableError("the table has no joints", src)
        if len(rows) > MAX_JOINTS:
            raise DHTableError(
                f"the table has {len(rows)} joints; at most {MAX_JOINTS} are allowed", src
            )
        joints = [_parse_joint(row, i, src) for i, row in enumerate(rows)]
        return cls(tuple(joints), name=name, _source=src)

    def to_toml(self) -> str:
        """The table as TOML text that :meth:`from_toml_string` reads back exactly."""
        lines = [f'name = "{self.name}"', ""]
        for j in self.joints:
            lines.append("[[joints]]")
            for key in _JOINT_KEYS:
                value = getattr(j, key)
                if value is not None:
                    lines.append(f"{key} = {float(value)!r}")
            lines.append("")
        return "\n".join(lines)


def _parse_joint(row: Mapping[str, Any], index: int, src: str) -> DHJoint:
    unknown = sorted(set(row) - set(_JOINT_KEYS))
    if unknown:
        raise DHTableError(
            f"unknown key(s) {', '.join(map(repr, unknown))}; "
            f"valid keys are {', '.join(_JOINT_KEYS)}",
            src,
            index,
        )
    for key in _REQUIRED_KEYS:
        if key not in row:
            raise DHTableError(f"missing key '{key}'", src, index)
    if ("lower" in row) != ("upper" in row):
        raise DHTableError("give both 'lower' and 'upper', or neither", src, index)
    values: dict[str, float] = {}
    for key, value in row.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DHTableError(f"'{key}' must be a number, got {_show(value)}", src, index)
        if not _is_finite(value):
            raise DHTableError(f"'{key}' must be finite, got {_show(value)}", src, index)
        values[key] = float(value)
    try:
        return DHJoint(**values)
    except DHTableError as exc:
        raise DHTableError(exc.problem, src, index) from None


# Joint limits of the Baxter arm (Rethink Robotics' baxter_description URDF, as
# shipped by example-robot-data): lower [rad], upper [rad], velocity [rad/s],
# effort [N m], for s0, s1, e0, e1, w0, w1, w2.
_BAXTER_LIMITS = (
    (-1.70167993878, 1.70167993878, 1.5, 50.0),
    (-2.147, 1.047, 1.5, 50.0),
    (-3.05417993878, 3.05417993878, 1.5, 50.0),
    (-0.05, 2.618, 1.5, 50.0),
    (-3.059, 3.059, 4.0, 15.0),
    (-1.57079632679, 2.094, 4.0, 15.0),
    (-3.059, 3.059, 4.0, 15.0),
)
# Table 1 of the paper has no theta offsets, whereas Rethink's own DH table
# writes joint 2 as theta_2 + pi/2: Table 1's theta_2 is Rethink's s1 + pi/2,
# so the s1 range is shifted by pi/2 to express it in Table 1's coordinate.
_TABLE1_MINUS_RETHINK = (0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0)

_TABLE1 = (
    # a [m], alpha [rad], d [m]  (the paper's Table 1, exactly as printed)
    (0.069, -math.pi / 2, 0.270),
    (0.0, math.pi / 2, 0.0),
    (0.069, -math.pi / 2, 0.364),
    (0.0, math.pi / 2, 0.0),
    (0.01, -math.pi / 2, 0.374),
    (0.0, math.pi / 2, 0.0),
    (0.0, 0.0, 0.28),
)


def baxter_table(limits: bool = True) -> DHTable:
    """The Baxter arm of the paper's Table 1.

    Args:
        limits: Attach the real arm's joint position, velocity and effort limits
            (Rethink Robotics' published ranges, expressed in Table 1's joint
            coordinates). With ``False`` every joint gets [-pi, pi] and no
            velocity limit.

    Returns:
        A 7-joint table named ``"baxter"``; ``a``, ``alpha`` and ``d`` are the
        printed values, all theta offsets are zero.

    """
    joints = []
    for i, (a, alpha, d) in enumerate(_TABLE1):
        if limits:
            lo, up, vel, eff = _BAXTER_LIMITS[i]
            shift = _TABLE1_MINUS_RETHINK[i]
            joints.append(DHJoint(a, alpha, d, 0.0, lo + shift, up + shift, vel, eff))
        else:
            joints.append(DHJoint(a, alpha, d))
    return DHTable(tuple(joints), name="baxter")
