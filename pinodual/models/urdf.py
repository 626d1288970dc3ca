"""DH table to URDF, through yourdfpy's data model.

Layout of a generated arm with prefix ``p`` (``a_``, ``b_``, ...) and ``n``
joints, all names fixed, for both DH conventions::

    world --p_base_joint (fixed: offset, rpy)--> p_base            = DH frame 0
    p_base --p_joint1 (revolute about z)--> p_link1
    p_link{i-1} --p_joint{i} (revolute about z)--> p_link{i}
    p_link{n} --p_ee_joint (fixed)--> p_ee          = DH frame n times the flange

Standard DH: joint ``i`` sits at DH frame ``i-1`` and turns about its z axis;
its origin is ``M_{i-1} Rz(theta_offset_i)`` with ``M_k = Tz(d_k) Tx(a_k)
Rx(alpha_k)`` (``M_0 = I``), so link ``p_link{i}`` carries the frame
``F_{i-1} Rz(theta_i + theta_offset_i)``, DH frame ``i`` is ``p_link{i} @ M_i``
and ``p_ee_joint``'s origin is ``M_n`` times the flange.

Modified (Craig) DH: joint ``i`` sits at DH frame ``i`` and turns about its own
z axis; its origin in ``p_link{i-1}`` (= DH frame ``i-1``) is
``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_offset_i) Tz(d_i)``. Rz and Tz commute,
so ``p_link{i}`` carries exactly DH frame ``i`` and ``p_ee_joint``'s origin is
the flange.

For the dual arm, ``a_base`` is the paper's frame {1}, ``a_ee`` {2}, ``b_ee``
{3} and ``b_base`` {4}.

Base placements use URDF's roll-pitch-yaw convention, R = Rz(yaw) Ry(pitch)
Rx(roll), the same as ``pinocchio.rpy.rpyToMatrix``. Offsets are in metres in
world axes, angles in radians.

The text written depends only on the model: it is byte-identical wherever and
whenever it is generated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree
from numpy.typing import NDArray

from pinodual._validate import file_path, finite_array, finite_float, shown
from pinodual.exceptions import ArgumentTypeError, DimensionError, DimensionTypeError
from pinodual.io import atomic_write_bytes
from pinodual.models.dh import DHParameters, DHTable, baxter_table, mdh_transform

__all__ = [
    "PAPER_B_OFFSET",
    "ArmPlacement",
    "build_robot",
    "dual_arm_urdf",
    "multi_arm_urdf",
    "rpy_matrix",
    "single_arm_urdf",
    "write_urdf",
]

PAPER_B_OFFSET = (0.0, 0.5, 0.0)
"""Default position of arm B's base in the world [m] (the paper's 0.5 m along y)."""

_COLOURS = (
    (0.16, 0.42, 0.78, 1.0),  # arm A: blue
    (0.90, 0.47, 0.13, 1.0),  # arm B: orange
    (0.25, 0.62, 0.30, 1.0),
    (0.60, 0.30, 0.65, 1.0),
)
_JOINT_GREY = (0.35, 0.35, 0.38, 1.0)
_LINK_RADIUS = 0.022  # [m]
_JOINT_RADIUS = 0.035  # [m]


def rpy_matrix(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """Rotation Rz(yaw) Ry(pitch) Rx(roll) (URDF convention), angles in [rad].

    Raises:
        DimensionError: An angle is not a finite number.

    """
    roll = finite_float(roll, "roll", unit="rad", exc=DimensionError)
    pitch = finite_float(pitch, "pitch", unit="rad", exc=DimensionError)
    yaw = finite_float(yaw, "yaw", unit="rad", exc=DimensionError)
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _vec3(values: Sequence[float], what: str) -> tuple[float, float, float]:
    if values is None or isinstance(values, (str, bytes)):
        raise DimensionTypeError(f"{what} needs 3 numbers, got {shown(values)}")
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except OverflowError:
        raise DimensionError(f"{what} must be finite (an integer is too large for a float)"
                             ) from None
    except (TypeError, ValueError):
        raise DimensionTypeError(f"{what} needs 3 numbers, got {shown(values)}") from None
    if arr.shape != (3,):
        raise DimensionError(f"{what} needs 3 values, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise DimensionError(f"{what} must be finite, got {tuple(arr)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _table(table: object, what: str = "table") -> DHTable:
    if not isinstance(table, DHTable):
        raise ArgumentTypeError(f"{what} must be a DHTable, got {type(table).__name__}")
    return table


@dataclass(frozen=True)
class ArmPlacement:
    """One arm of a generated model: its table, name prefix and base placement.

    Attributes:
        table: The arm's DH table.
        prefix: Name prefix of every link and joint of the arm (``"a_"``).
        offset: Base position in the world [m].
        rpy: Base orientation in the world, roll-pitch-yaw [rad].
        colour: RGBA colour of the links.

    """

    table: DHTable
    prefix: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    colour: tuple[float, float, float, float] = _COLOURS[0]

    def __post_init__(self) -> None:
        _table(self.table)
        if not isinstance(self.prefix, str):
            raise ArgumentTypeError(f"prefix must be a str, got {type(self.prefix).__name__}")
        object.__setattr__(self, "offset", _vec3(self.offset, "base offset"))
        object.__setattr__(self, "rpy", _vec3(self.rpy, "base rpy"))
        rgba = finite_array(self.colour, "colour", (4,))
        if np.any(rgba < 0.0) or np.any(rgba > 1.0):
            raise DimensionError(f"colour must be 4 values (RGBA) in [0, 1], got {rgba.tolist()}")
        object.__setattr__(self, "colour", tuple(float(c) for c in rgba))

    def base_transform(self) -> NDArray[np.float64]:
        """Pose of the arm's base (DH frame 0) in the world, 4x4."""
        T = np.eye(4)
        T[:3, :3] = rpy_matrix(*self.rpy)
        T[:3, 3] = self.offset
        return T


def _translation(x: float, y: float, z: float) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _rot_z(angle: float) -> NDArray[np.float64]:
    T = np.eye(4)
    c, s = math.cos(angle), math.sin(angle)
    T[:2, :2] = ((c, -s), (s, c))
    return T


def _fixed_part(a: float, alpha: float, d: float) -> NDArray[np.float64]:
    """M = Tz(d) Tx(a) Rx(alpha), the constant part of a DH link transform."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [[1.0, 0.0, 0.0, a], [0.0, ca, -sa, 0.0], [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]]
    )


def _material(name: str, rgba: Sequence[float]) -> yourdfpy.Material:
    return yourdfpy.Material(name=name, color=yourdfpy.Color(rgba=np.array(rgba, dtype=float)))


def _link_visuals(a: float, d: float, material: str, prefix: str, i: int) -> list[yourdfpy.Visual]:
    """Sphere at the joint, then cylinders along the DH offsets d (z) and a (x)."""
    visuals = [
        yourdfpy.Visual(
            name=f"{prefix}link{i}_joint",
            origin=np.eye(4),
            geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=_JOINT_RADIUS)),
            material=yourdfpy.Material(name="joint"),
        )
    ]
    if abs(d) > 1e-9:
        visuals.append(
            yourdfpy.Visual(
                name=f"{prefix}link{i}_d",
                origin=_translation(0.0, 0.0, d / 2),
                geometry=yourdfpy.Geometry(
                    cylinder=yourdfpy.Cylinder(radius=_LINK_RADIUS, length=abs(d))
                ),
                material=yourdfpy.Material(name=material),
            )
        )
    if abs(a) > 1e-9:
        origin = _translation(a / 2, 0.0, d)
        origin[:3, :3] = rpy_matrix(0.0, math.pi / 2, 0.0)
        visuals.append(
            yourdfpy.Visual(
                name=f"{prefix}link{i}_a",
                origin=origin,
                geometry=yourdfpy.Geometry(
                    cylinder=yourdfpy.Cylinder(radius=_LINK_RADIUS, length=abs(a))
                ),
                material=yourdfpy.Material(name=material),
            )
        )
    return visuals


def _segment(
    name: str, p0: NDArray[np.float64], p1: NDArray[np.float64], material: str
) -> list[yourdfpy.Visual]:
    """A cylinder from point ``p0`` to point ``p1`` of one link frame [m]; none below 1 nm."""
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    if length < 1e-9:
        return []
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    origin = np.eye(4)
    origin[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    origin[:3, 3] = (p0 + p1) / 2
    return [
        yourdfpy.Visual(
            name=name,
            origin=origin,
            geometry=yourdfpy.Geometry(
                cylinder=yourdfpy.Cylinder(radius=_LINK_RADIUS, length=length)
            ),
            material=yourdfpy.Material(name=material),
        )
    ]


def _joint_sphere(prefix: str, i: int) -> yourdfpy.Visual:
    return yourdfpy.Visual(
        name=f"{prefix}link{i}_joint",
        origin=np.eye(4),
        geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=_JOINT_RADIUS)),
        material=yourdfpy.Material(name="joint"),
    )


def _limit(dj: DHParameters) -> yourdfpy.Limit:
    return yourdfpy.Limit(
        effort=dj.effort if dj.effort is not None else 100.0,
        velocity=dj.velocity if dj.velocity is not None else 10.0,
        lower=dj.lower,
        upper=dj.upper,
    )


def _standard_chain(
    arm: ArmPlacement, mat: str
) -> tuple[list[yourdfpy.Link], list[yourdfpy.Joint], NDArray[np.float64]]:
    """Links and revolute joints of a standard-DH arm, and the p_ee origin in p_link{n}.

    Joint ``i``'s origin in ``p_link{i-1}`` is ``M_{i-1} Rz(theta_offset_i)``
    with ``M_k = Tz(d_k) Tx(a_k) Rx(alpha_k)``, ``M_0 = I``: the joint sits at
    DH frame ``i-1``, turning about its z axis.
    """
    p = arm.prefix
    links: list[yourdfpy.Link] = []
    joints: list[yourdfpy.Joint] = []
    parent = f"{p}base"
    prev_fixed = np.eye(4)
    for i, dj in enumerate(arm.table.joints, start=1):
        link = f"{p}link{i}"
        links.append(yourdfpy.Link(name=link, visuals=_link_visuals(dj.a, dj.d, mat, p, i)))
        joints.append(
            yourdfpy.Joint(
                name=f"{p}joint{i}",
                type="revolute",
                parent=parent,
                child=link,
                origin=prev_fixed @ _rot_z(dj.theta_offset),
                axis=np.array([0.0, 0.0, 1.0]),
                limit=_limit(dj),
            )
        )
        parent = link
        prev_fixed = _fixed_part(dj.a, dj.alpha, dj.d)
    if arm.table.flange is None:
        return links, joints, prev_fixed
    ee_origin = prev_fixed @ arm.table.flange_transform()
    links[-1].visuals.extend(
        _segment(f"{p}link{arm.table.n}_flange", prev_fixed[:3, 3], ee_origin[:3, 3], mat)
    )
    return links, joints, ee_origin


def _modified_chain(
    arm: ArmPlacement, mat: str, base: yourdfpy.Link
) -> tuple[list[yourdfpy.Link], list[yourdfpy.Joint], NDArray[np.float64]]:
    """Links and revolute joints of a modified-DH arm, and the p_ee origin in p_link{n}.

    Joint ``i``'s origin in ``p_link{i-1}`` (DH frame ``i-1``) is
    ``Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_offset_i) Tz(d_i)``: the joint sits at
    DH frame ``i`` and turns about its z axis, so ``p_link{i}`` is DH frame ``i``.
    Each link draws the path to the next joint: ``a`` along its x axis, then
    ``d`` along the next joint's axis. ``base`` receives the path to joint 1.
    """
    p = arm.prefix
    table = arm.table
    links: list[yourdfpy.Link] = []
    joints: list[yourdfpy.Joint] = []
    parent = f"{p}base"
    parent_visuals = base.visuals
    origin0 = np.zeros(3)
    for i, dj in enumerate(table.joints, start=1):
        origin = mdh_transform(dj.a, dj.alpha, dj.d, dj.theta_offset)
        corner = np.array([dj.a, 0.0, 0.0])
        parent_visuals.extend(_segment(f"{parent}_a", origin0, corner, mat))
        parent_visuals.extend(_segment(f"{parent}_d", corner, origin[:3, 3], mat))
        link = f"{p}link{i}"
        links.append(yourdfpy.Link(name=link, visuals=[_joint_sphere(p, i)]))
        joints.append(
            yourdfpy.Joint(
                name=f"{p}joint{i}",
                type="revolute",
                parent=parent,
                child=link,
                origin=origin,
                axis=np.array([0.0, 0.0, 1.0]),
                limit=_limit(dj),
            )
        )
        parent = link
        parent_visuals = links[-1].visuals
    ee_origin = table.flange_transform()
    if table.flange is not None:
        corner = np.array([table.flange.a, 0.0, 0.0])
        parent_visuals.extend(_segment(f"{parent}_flange_a", origin0, corner, mat))
        parent_visuals.extend(_segment(f"{parent}_flange_d", corner, ee_origin[:3, 3], mat))
    return links, joints, ee_origin


def build_robot(arms: Sequence[ArmPlacement], name: str = "pinodual") -> yourdfpy.Robot:
    """Build the yourdfpy model of one or more DH arms fixed to a ``world`` link.

    Each arm's table may be standard or modified DH (see the module docstring
    for where each convention puts the joints). Arms appear in the file, and
    in Pinocchio's q, in the order given; give prefixes in alphabetical order
    (``a_``, ``b_``, ...) so that Pinocchio's URDF parser, which visits sibling
    subtrees by joint name, keeps that order.

    Raises:
        ArgumentTypeError: ``arms`` is not a list or tuple of :class:`ArmPlacement`,
            or ``name`` is not a str.
        DimensionError: Two arms share a prefix (their links would share names).

    """
    if not isinstance(arms, (list, tuple)) or not all(isinstance(a, ArmPlacement) for a in arms):
        raise ArgumentTypeError(f"arms must be a list or tuple of ArmPlacement, got {shown(arms)}")
    if not isinstance(name, str):
        raise ArgumentTypeError(f"name must be a str, got {type(name).__name__}")
    prefixes = [a.prefix for a in arms]
    for i, p in enumerate(prefixes):
        if p in prefixes[:i]:
            raise DimensionError(f"arms[{i}]: prefix {p!r} is already used by "
                                 f"arms[{prefixes.index(p)}]; each arm needs its own prefix")
    links: list[yourdfpy.Link] = [yourdfpy.Link(name="world")]
    joints: list[yourdfpy.Joint] = []
    materials = [_material("joint", _JOINT_GREY)]
    for arm in arms:
        p = arm.prefix
        mat = f"{p}colour"
        materials.append(_material(mat, arm.colour))
        pedestal = yourdfpy.Visual(
            name=f"{p}base_plate",
            origin=_translation(0.0, 0.0, -0.01),
            geometry=yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=0.07, length=0.02)),
            material=yourdfpy.Material(name="joint"),
        )
        base = yourdfpy.Link(name=f"{p}base", visuals=[pedestal])
        links.append(base)
        joints.append(
            yourdfpy.Joint(
                name=f"{p}base_joint",
                type="fixed",
                parent="world",
                child=f"{p}base",
                origin=arm.base_transform(),
            )
        )
        if arm.table.convention == "modified":
            arm_links, arm_joints, ee_origin = _modified_chain(arm, mat, base)
        else:
            arm_links, arm_joints, ee_origin = _standard_chain(arm, mat)
        links.extend(arm_links)
        joints.extend(arm_joints)
        tip = yourdfpy.Visual(
            name=f"{p}ee_tip",
            origin=np.eye(4),
            geometry=yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=0.025)),
            material=yourdfpy.Material(name=mat),
        )
        links.append(yourdfpy.Link(name=f"{p}ee", visuals=[tip]))
        joints.append(
            yourdfpy.Joint(
                name=f"{p}ee_joint", type="fixed", parent=f"{p}link{arm.table.n}",
                child=f"{p}ee", origin=ee_origin,
            )
        )
    return yourdfpy.Robot(name=name, links=links, joints=joints, materials=materials)


def _to_bytes(robot: yourdfpy.Robot) -> bytes:
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    tree = urdf.write_xml()
    return bytes(
        etree.tostring(tree, xml_declaration=True, pretty_print=True, encoding="UTF-8")
    )


def multi_arm_urdf(arms: Sequence[ArmPlacement], name: str = "pinodual") -> bytes:
    """URDF text (UTF-8 bytes) of any number of arms; see :func:`build_robot`."""
    return _to_bytes(build_robot(arms, name=name))


def dual_arm_urdf(
    table: DHTable | None = None,
    offset: Sequence[float] = PAPER_B_OFFSET,
    rpy: Sequence[float] = (0.0, 0.0, 0.0),
    a_offset: Sequence[float] = (0.0, 0.0, 0.0),
    a_rpy: Sequence[float] = (0.0, 0.0, 0.0),
) -> bytes:
    """URDF text of two copies of ``table`` (default: Baxter, Table 1).

    Args:
        table: DH table of both arms; ``None`` for :func:`pinodual.models.dh.baxter_table`.
        offset: Arm B's base position in the world [m].
        rpy: Arm B's base orientation in the world, roll-pitch-yaw [rad].
        a_offset: Arm A's base position in the world [m].
        a_rpy: Arm A's base orientation in the world, roll-pitch-yaw [rad].

    """
    t = _table(table) if table is not None else baxter_table()
    arms = [
        ArmPlacement(t, "a_", a_offset, a_rpy, _COLOURS[0]),  # type: ignore[arg-type]
        ArmPlacement(t, "b_", offset, rpy, _COLOURS[1]),  # type: ignore[arg-type]
    ]
    return multi_arm_urdf(arms, name=f"dual_{t.name}")


def single_arm_urdf(
    table: DHTable | None = None,
    a_offset: Sequence[float] = (0.0, 0.0, 0.0),
    a_rpy: Sequence[float] = (0.0, 0.0, 0.0),
) -> bytes:
    """URDF text of one arm with the ``a_`` prefix (default: Baxter, Table 1)."""
    t = _table(table) if table is not None else baxter_table()
    arm = ArmPlacement(t, "a_", a_offset, a_rpy, _COLOURS[0])  # type: ignore[arg-type]
    return multi_arm_urdf([arm], name=t.name)


def write_urdf(text: bytes, path: str | Path) -> None:
    """Write URDF text (bytes) atomically (temporary file, then rename).

    Raises:
        ArgumentTypeError: ``text`` is not bytes (encode a str first), or ``path`` is
            not a path.

    """
    if not isinstance(text, (bytes, bytearray)):
        raise ArgumentTypeError(f"text must be bytes (the URDF as written by "
                                f"multi_arm_urdf), got {type(text).__name__}")
    file_path(path, "path")
    atomic_write_bytes(path, bytes(text))
