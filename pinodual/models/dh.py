"""Denavit-Hartenberg tables, standard (distal) and modified (proximal, Craig).

Standard DH (Spong; the paper's Table 1), :class:`DHJoint`: the transform from
DH frame ``i-1`` to DH frame ``i`` is::

    T_i = Rz(theta_i + theta_offset_i) @ Tz(d_i) @ Tx(a_i) @ Rx(alpha_i)

so joint ``i`` rotates about the z axis of frame ``i-1`` (see :func:`dh_transform`).

Modified DH (Craig), :class:`ModifiedDHJoint`: row ``i`` holds
``a_{i-1}``, ``alpha_{i-1}``, ``d_i`` and the transform from frame ``i-1`` to
frame ``i`` is::

    T_i = Rx(alpha_{i-1}) @ Tx(a_{i-1}) @ Rz(theta_i + theta_offset_i) @ Tz(d_i)

so joint ``i`` rotates about the z axis of frame ``i`` itself (see
:func:`mdh_transform`). The two conventions are two joint classes; a
:class:`DHTable` holds joints of one class, and its ``convention`` is read
from that class, never set by a flag.

Lengths ``a`` and ``d`` are in metres, angles ``alpha``, ``theta_offset``,
``lower`` and ``upper`` in radians. An optional :class:`Flange` is a constant
transform from DH frame ``n`` to the end-effector frame, written as one more
row of the table's convention with a fixed angle.

A joint declared without ``lower``/``upper`` gets the range [-pi, pi]: it
becomes a bounded revolute joint (one coordinate in q), never a URDF
``continuous`` joint (which Pinocchio represents by two coordinates).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from pinodual._validate import shown
from pinodual.exceptions import DHTableError
from pinodual.io import parse_toml, read_input_file

__all__ = [
    "CONVENTIONS",
    "MAX_JOINTS",
    "MAX_LENGTH_M",
    "DHJoint",
    "DHParameters",
    "DHTable",
    "Flange",
    "ModifiedDHJoint",
    "baxter_table",
    "dh_transform",
    "mdh_transform",
    "panda_table",
]

CONVENTIONS = ("standard", "modified")
"""Valid values of a TOML table's ``convention`` key (``"standard"`` when absent)."""

MAX_JOINTS = 64
"""Largest number of joints a table may have."""
MAX_LENGTH_M = 100.0
"""Largest magnitude of a length ``a`` or ``d`` of a joint or the flange [m]: the URDF of a
table with lengths near 1e300 overflowed to NaN (a cylinder's direction) and could not be
loaded."""

_JOINT_KEYS = ("a", "alpha", "d", "theta_offset", "lower", "upper", "velocity", "effort")
_REQUIRED_KEYS = ("a", "alpha", "d")
_FLANGE_KEYS = ("a", "alpha", "d", "theta")
_TOP_KEYS = ("name", "convention", "joints", "flange")
_MAX_FILE_BYTES = 1 << 20


def _is_finite(value: int | float) -> bool:
    """``math.isfinite`` that is False for integers too large for a float (>= 2**1024)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _check_number(name: str, value: object) -> None:
    """Raise DHTableError unless ``value`` is a finite int or float (booleans refused).

    A length (``a``, ``d``) must also be within +-:data:`MAX_LENGTH_M`.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DHTableError(f"'{name}' must be a number, got {shown(value)}")
    if not _is_finite(value):
        raise DHTableError(f"'{name}' must be finite, got {shown(value)}")
    if name in ("a", "d") and abs(value) > MAX_LENGTH_M:
        raise DHTableError(f"'{name}' must be within +-{MAX_LENGTH_M:g} m, got {shown(value)}")


def dh_transform(a: float, alpha: float, d: float, theta: float) -> NDArray[np.float64]:
    """Return the standard-DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha), 4x4.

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


def mdh_transform(a: float, alpha: float, d: float, theta: float) -> NDArray[np.float64]:
    """Return the modified-DH (Craig) link transform Rx(alpha) Tx(a) Rz(theta) Tz(d), 4x4.

    Args:
        a: Link length ``a_{i-1}`` along the previous x axis [m].
        alpha: Link twist ``alpha_{i-1}`` about the previous x axis [rad].
        d: Link offset ``d_i`` along the new z axis (joint ``i``'s axis) [m].
        theta: Joint angle ``theta_i`` about the new z axis, offset included [rad].

    Returns:
        The pose of DH frame ``i`` in DH frame ``i-1``.

    """
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True)
class DHParameters(ABC):
    """One revolute joint row of a DH table; the convention is the subclass.

    Use :class:`DHJoint` (standard) or :class:`ModifiedDHJoint` (modified);
    this base holds the fields and their checks only.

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

    convention: ClassVar[str]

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
            _check_number(name, getattr(self, name))
        for name in ("velocity", "effort"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise DHTableError(f"'{name}' must be a number, got {shown(value)}")
            if not _is_finite(value) or value <= 0.0:
                raise DHTableError(f"'{name}' must be finite and positive, got {shown(value)}")
        if not self.lower < self.upper:
            raise DHTableError(
                f"lower limit {self.lower!r} must be below upper limit {self.upper!r}"
            )

    @staticmethod
    @abstractmethod
    def link_transform(a: float, alpha: float, d: float, theta: float) -> NDArray[np.float64]:
        """Link transform of the subclass's convention (frame ``i`` in frame ``i-1``), 4x4."""

    def transform(self, theta: float) -> NDArray[np.float64]:
        """Pose of this joint's DH frame in the previous one at angle ``theta`` [rad]."""
        return self.link_transform(self.a, self.alpha, self.d, theta + self.theta_offset)


@dataclass(frozen=True)
class DHJoint(DHParameters):
    """One revolute joint of a standard DH table (see :func:`dh_transform`).

    ``a``, ``alpha`` and ``d`` are ``a_i``, ``alpha_i`` and ``d_i``: joint ``i``
    turns about z of frame ``i-1``; ``d`` runs along that axis, then ``a``
    along, and ``alpha`` about, the new x axis.
    """

    convention: ClassVar[str] = "standard"

    @staticmethod
    def link_transform(a: float, alpha: float, d: float, theta: float) -> NDArray[np.float64]:
        """Rz(theta) Tz(d) Tx(a) Rx(alpha) (:func:`dh_transform`), 4x4."""
        return dh_transform(a, alpha, d, theta)


@dataclass(frozen=True)
class ModifiedDHJoint(DHParameters):
    """One revolute joint of a modified (Craig) DH table (see :func:`mdh_transform`).

    Row ``i`` holds ``a = a_{i-1}`` and ``alpha = alpha_{i-1}`` (along and
    about x of frame ``i-1``) and ``d = d_i`` (along joint ``i``'s axis, z of
    frame ``i``), as manufacturers such as Franka Emika print their tables.
    """

    convention: ClassVar[str] = "modified"

    @staticmethod
    def link_transform(a: float, alpha: float, d: float, theta: float) -> NDArray[np.float64]:
        """Rx(alpha) Tx(a) Rz(theta) Tz(d) (:func:`mdh_transform`), 4x4."""
        return mdh_transform(a, alpha, d, theta)


_JOINT_CLASSES: dict[str, type[DHParameters]] = {
    "standard": DHJoint,
    "modified": ModifiedDHJoint,
}


@dataclass(frozen=True)
class Flange:
    """Constant transform from DH frame ``n`` to the end-effector frame (``p_ee``).

    It is one more row of the table's convention with a fixed angle: standard
    ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, modified ``Rx(alpha) Tx(a) Rz(theta) Tz(d)``.
    The Panda's flange is ``d = 0.107`` m after joint 7 in Franka's modified table.

    Attributes:
        a: Length [m].
        alpha: Twist [rad].
        d: Offset [m].
        theta: Angle [rad].

    """

    a: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        for name in _FLANGE_KEYS:
            _check_number(name, getattr(self, name))


@dataclass(frozen=True)
class DHTable:
    """An ordered DH table of revolute joints, base to tip, in one convention.

    Attributes:
        joints: The joints, joint 1 first: all :class:`DHJoint` (standard) or all
            :class:`ModifiedDHJoint` (modified).
        name: A short name used in generated models.
        flange: Transform from DH frame ``n`` to the end effector, or ``None``
            for the identity.

    """

    joints: tuple[DHParameters, ...]
    name: str = "arm"
    flange: Flange | None = None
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
        first = type(self.joints[0])
        for i, joint in enumerate(self.joints):
            if type(joint) not in _JOINT_CLASSES.values():
                raise DHTableError(
                    f"expected a DHJoint or ModifiedDHJoint, got {shown(joint)}", self._source, i
                )
            if type(joint) is not first:
                raise DHTableError(
                    f"joint is {joint.convention} DH but joint 0 is {first.convention} DH; "
                    "a table has one convention",
                    self._source,
                    i,
                )
        if self.flange is not None and not isinstance(self.flange, Flange):
            raise DHTableError(f"'flange' must be a Flange, got {shown(self.flange)}",
                               self._source)

    @property
    def convention(self) -> str:
        """``"standard"`` or ``"modified"``, from the class of the joints."""
        return self.joints[0].convention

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

    def flange_transform(self) -> NDArray[np.float64]:
        """Pose of the end-effector frame in DH frame ``n``, 4x4 (identity without flange)."""
        if self.flange is None:
            return np.eye(4)
        f = self.flange
        return type(self.joints[0]).link_transform(f.a, f.alpha, f.d, f.theta)

    def forward(self, q: Sequence[float] | NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """DH frames 0..n in frame 0 at joint angles ``q`` [rad].

        In standard DH joint ``i`` turns about z of frame ``i-1``; in modified
        DH about z of frame ``i``. The flange is not applied (see
        :meth:`end_effector`).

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

    def end_effector(self, q: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
        """Pose of the end-effector frame (DH frame ``n`` times the flange) in frame 0, 4x4."""
        return self.forward(q)[-1] @ self.flange_transform()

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
            data = parse_toml(text)
        except ValueError as exc:
            raise DHTableError(str(exc), src) from None
        return cls.from_dict(data, source=src)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> DHTable:
        """Build a table from the mapping a TOML file parses to.

        ``convention`` (``"standard"`` when absent, or ``"modified"``) picks the
        joint class; ``flange`` is an optional table with keys ``a``, ``alpha``,
        ``d``, ``theta`` (each 0 when absent).
        """
        src = source if source is not None else "<dict>"
        if not isinstance(data, Mapping):
            raise DHTableError("the table must be a mapping", src)
        _refuse_unknown(data, _TOP_KEYS, src)
        name = data.get("name", "arm")
        if not isinstance(name, str) or not name.isidentifier():
            raise DHTableError(f"'name' must be an identifier string, got {name!r}", src)
        convention = data.get("convention", "standard")
        if not isinstance(convention, str) or convention not in _JOINT_CLASSES:
            raise DHTableError(
                f"unknown convention {shown(convention)}; "
                f"valid conventions are {', '.join(map(repr, CONVENTIONS))}",
                src,
            )
        flange = _parse_flange(data["flange"], src) if "flange" in data else None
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
        joint_class = _JOINT_CLASSES[convention]
        joints = [_parse_joint(row, i, src, joint_class) for i, row in enumerate(rows)]
        return cls(tuple(joints), name=name, flange=flange, _source=src)

    def to_toml(self) -> str:
        """The table as TOML text that :meth:`from_toml_string` reads back exactly.

        A standard table is written without a ``convention`` key (the default),
        so its text is the same as before modified DH existed.
        """
        lines = [f'name = "{self.name}"']
        if self.convention != "standard":
            lines.append(f'convention = "{self.convention}"')
        lines.append("")
        for j in self.joints:
            lines.append("[[joints]]")
            for key in _JOINT_KEYS:
                value = getattr(j, key)
                if value is not None:
                    lines.append(f"{key} = {float(value)!r}")
            lines.append("")
        if self.flange is not None:
            lines.append("[flange]")
            for key in _FLANGE_KEYS:
                lines.append(f"{key} = {float(getattr(self.flange, key))!r}")
            lines.append("")
        return "\n".join(lines)


def _refuse_unknown(
    data: Mapping[str, Any], valid: Sequence[str], src: str, prefix: str = "",
    joint: int | None = None,
) -> None:
    """Raise DHTableError naming the keys of ``data`` not in ``valid``, and the valid ones."""
    unknown = sorted(set(data) - set(valid))
    if unknown:
        raise DHTableError(f"{prefix}unknown key(s) {', '.join(map(repr, unknown))}; "
                           f"valid keys are {', '.join(valid)}", src, joint)


def _parse_flange(raw: object, src: str) -> Flange:
    if not isinstance(raw, Mapping):
        raise DHTableError("'flange' must be a table ([flange])", src)
    _refuse_unknown(raw, _FLANGE_KEYS, src, prefix="flange: ")
    try:
        return Flange(**{key: raw[key] for key in _FLANGE_KEYS if key in raw})
    except DHTableError as exc:
        raise DHTableError(f"flange: {exc.problem}", src) from None


def _parse_joint(
    row: Mapping[str, Any], index: int, src: str, joint_class: type[DHParameters]
) -> DHParameters:
    _refuse_unknown(row, _JOINT_KEYS, src, joint=index)
    for key in _REQUIRED_KEYS:
        if key not in row:
            raise DHTableError(f"missing key '{key}'", src, index)
    if ("lower" in row) != ("upper" in row):
        raise DHTableError("give both 'lower' and 'upper', or neither", src, index)
    values: dict[str, float] = {}
    for key, value in row.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DHTableError(f"'{key}' must be a number, got {shown(value)}", src, index)
        if not _is_finite(value):
            raise DHTableError(f"'{key}' must be finite, got {shown(value)}", src, index)
        values[key] = float(value)
    try:
        return joint_class(**values)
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


def panda_table() -> DHTable:
    """The Franka Emika Panda arm from Franka's modified-DH table (package data).

    Read from ``pinodual/models/data/panda_mdh.toml``: the a, d, alpha of each
    joint and the flange ``d = 0.107`` m as printed in Franka's "Robot and
    interface specifications", with the joint position, velocity and effort
    limits of Franka's datasheet. The end effector (``p_ee``) is the flange,
    example-robot-data's ``panda_link8``; the hand is not part of the arm.

    Returns:
        A 7-joint modified-DH table named ``"panda"``, all theta offsets zero.

    """
    text = resources.files("pinodual.models.data").joinpath("panda_mdh.toml").read_bytes()
    return DHTable.from_toml_string(text, source="pinodual/models/data/panda_mdh.toml")
