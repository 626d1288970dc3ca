"""Two single-arm models merged into one world: what :meth:`DualArm.from_arms` builds.

:func:`merge_arms` loads each arm's URDF, keeps the joints between its ``base``
and ``ee`` frames (every other joint locked by
:func:`~pinodual.models.reduction.lock_configuration`), renames its joints and
frames with the prefix ``a_`` or ``b_`` (:func:`prefixed`) and appends it to one
world model with ``pin.appendModel``, so that arm A's ``base`` frame is at
``T_w1 = base_a`` and arm B's at ``T_w4 = base_b`` [m, rad]. Frames {1}..{4}
are ``a_<base>``, ``a_<ee>``, ``b_<ee>``, ``b_<base>``. Each arm's
:class:`ArmPart` records how it was built, so that
:func:`pinodual.models.geometry.build_geometry` rebuilds its geometry the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import check_rotation, file_path, shown
from pinodual.exceptions import ArgumentTypeError, ModelError
from pinodual.models.arm_joints import arm_chain
from pinodual.models.candidates import missing_frames
from pinodual.models.loading import given_package_dirs
from pinodual.models.reduction import lock_configuration, read_urdf

__all__ = ["ArmPart", "MergedArms", "checked_placement", "frame_pair", "merge_arms",
           "prefixed"]


@dataclass(frozen=True)
class ArmPart:
    """How :meth:`DualArm.from_arms` built one arm (to rebuild its visual geometry).

    Attributes:
        urdf_path: The single-arm URDF file.
        prefix: The prefix of its joint and frame names in the merged model.
        locked_ids: Joint indices of the single-arm model locked out of it.
        q_ref: The configuration of the single-arm model they were locked at [rad].
        placement: Placement of the single-arm model's root in the world, T_w_root.

    """

    urdf_path: Path
    prefix: str
    locked_ids: tuple[int, ...]
    q_ref: NDArray[np.float64]
    placement: pin.SE3


class MergedArms(NamedTuple):
    """What :func:`merge_arms` built, the arguments of ``DualArm(...)``.

    Attributes:
        model: The world model holding both arms (joints ``a_*`` then ``b_*``).
        frames: Paper frame number (1..4) -> frame name.
        a_joints: Arm A's joint names, root first.
        b_joints: Arm B's joint names, root first.
        locked: Locked joint name (prefixed) -> its value [rad or m].
        parts: How each arm was built, arm A's then arm B's.

    """

    model: pin.Model
    frames: dict[int, str]
    a_joints: list[str]
    b_joints: list[str]
    locked: dict[str, float]
    parts: list[ArmPart]


def prefixed(model: pin.Model, prefix: str) -> pin.Model:
    """A copy of ``model`` with ``prefix`` before every joint and frame name."""
    out = pin.Model(model)
    for j in range(1, out.njoints):
        out.names[j] = prefix + out.names[j]
    for i in range(1, len(out.frames)):  # frame 0 is the universe
        out.frames[i].name = prefix + out.frames[i].name
    return out


def checked_placement(value: pin.SE3, name: str) -> pin.SE3:
    """A copy of a finite ``pin.SE3`` whose rotation is one (see :func:`check_rotation`)."""
    if not isinstance(value, pin.SE3):
        raise ModelError(f"{name} must be a pinocchio.SE3 placement, got {type(value).__name__}")
    if not np.all(np.isfinite(value.homogeneous)):
        raise ModelError(f"{name} must be finite")
    check_rotation(value.rotation, f"{name}'s rotation", exc=ModelError)
    return pin.SE3(value)


def frame_pair(value: str | tuple[str, str], name: str) -> tuple[str, str]:
    """A frame name (for both arms) or a pair (arm A's, arm B's), as a pair."""
    if isinstance(value, str):
        return value, value
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(
            isinstance(v, str) for v in value):
        raise ArgumentTypeError(f"{name} must be a frame name or a pair of frame names "
                                f"(arm A's, arm B's), got {shown(value)}")
    return str(value[0]), str(value[1])


def merge_arms(
    urdf_a: str | Path,
    urdf_b: str | Path | None,
    *,
    base_a: pin.SE3,
    base_b: pin.SE3,
    ee: str | tuple[str, str],
    base: str | tuple[str, str],
    package_dirs: Sequence[str | Path] | None,
) -> MergedArms:
    """Arm A of ``urdf_a`` and arm B of ``urdf_b`` (default ``urdf_a``) in one world.

    :meth:`DualArm.from_arms <pinodual.DualArm.from_arms>` documents the
    arguments and the errors.
    """
    file_path(urdf_a, "urdf_a", exc=ModelError)
    if urdf_b is not None:
        file_path(urdf_b, "urdf_b", exc=ModelError)
    placements = (checked_placement(base_a, "base_a"), checked_placement(base_b, "base_b"))
    world = pin.Model()
    world.name = "dual_arm"
    locked: dict[str, float] = {}
    joints: list[list[str]] = []
    parts: list[ArmPart] = []
    ees = frame_pair(ee, "ee")
    bases = frame_pair(base, "base")
    for prefix, path, T_w_base, ee_i, base_i in zip(
            ("a_", "b_"), (urdf_a, urdf_a if urdf_b is None else urdf_b), placements, ees,
            bases, strict=True):
        single, _, mimics = read_urdf(path, given_package_dirs(package_dirs))
        missing_frames(single, [(base_i, f"base, in {path}"), (ee_i, f"ee, in {path}")])
        chain = arm_chain(single, base_i, ee_i)
        if not chain:
            raise ModelError(f"{path}: no joint between frames '{base_i}' and '{ee_i}'")
        lock_ids, q_ref, values = lock_configuration(single, chain, {}, mimics, str(path))
        reduced = pin.buildReducedModel(single, lock_ids, q_ref) if lock_ids else single
        data = reduced.createData()
        pin.framesForwardKinematics(reduced, data, pin.neutral(reduced))
        T_root_base = data.oMf[reduced.getFrameId(base_i)]
        T_w_root = T_w_base * T_root_base.inverse()
        world = pin.appendModel(world, prefixed(reduced, prefix), 0, T_w_root)
        parts.append(ArmPart(Path(path), prefix, tuple(lock_ids), q_ref.copy(), T_w_root))
        locked.update({prefix + n: v for n, v in values.items()})
        joints.append([prefix + n for n in chain])
    frames = {1: "a_" + bases[0], 2: "a_" + ees[0], 3: "b_" + ees[1], 4: "b_" + bases[1]}
    return MergedArms(world, frames, joints[0], joints[1], locked, parts)
