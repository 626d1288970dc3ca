"""The dual-arm model: frames {1}..{4}, placements, arm and relative Jacobians.

Frames (the paper's Fig. 1), each a frame of the Pinocchio model, named in
``arm.frames`` (the defaults are those of the generated models):

=====  ==========  ==========================================
frame  default     what
=====  ==========  ==========================================
{1}    ``a_base``  base of arm A (DH frame 0 of arm A)
{2}    ``a_ee``    end effector of arm A (DH frame 7 of arm A)
{3}    ``b_ee``    end effector of arm B
{4}    ``b_base``  base of arm B
=====  ==========  ==========================================

``T_ij`` is the pose of frame {j} in frame {i} (a point ``p_j`` in {j} has
coordinates ``T_ij p_j`` in {i}); ``R_ij`` and ``t_ij`` are its rotation and
translation. Twists are ordered [v; w] (linear, then angular), as in Pinocchio.

Any robot (docs/robots.md): :meth:`DualArm.from_urdf` loads a URDF holding
both arms, each arm given by its joints (a list of names or a name prefix) and
its base and end-effector frames; every other joint is locked
(``pin.buildReducedModel``). :meth:`DualArm.from_arms` places two single-arm
URDFs in one world (``pin.appendModel``). :meth:`DualArm.preset` builds the
robots of :mod:`pinodual.models.presets`. Arm joints must be 1-DoF revolute
or prismatic joints; continuous joints (nq = 2) are refused in an arm, and
can only be locked.

Every method computes from its own ``q`` argument, on a Pinocchio ``Data`` of
its own: nothing is cached between calls, and what a user does to
``arm.data`` (which is there for other libraries) cannot change a result.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from pinodual._deprecation import deprecated
from pinodual._validate import check_rotation, file_path, folders, ordered_names, shown
from pinodual.exceptions import (
    ArgumentTypeError,
    DimensionError,
    DimensionTypeError,
    FrameNotFound,
    ModelError,
)
from pinodual.kinematics.frames import frame_pose, frame_relative_jacobian
from pinodual.kinematics.state import KinematicState
from pinodual.models.catalogue import lookup
from pinodual.models.dh import DHTable
from pinodual.models.loading import (
    MimicJoint,
    frame_id,
    load_model_from_string,
    load_urdf_file,
    mimic_joints,
    parse_urdf,
)

__all__ = ["BAXTER_B_OFFSET", "BAXTER_Q0_ARM", "FRAMES", "ArmPart", "DualArm", "JointSpec"]

FRAMES = {1: "a_base", 2: "a_ee", 3: "b_ee", 4: "b_base"}
"""The paper's frame numbers and the default model frame names they map to."""

BAXTER_Q0_ARM = (0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0)
"""Start joint angles of each Baxter arm [rad] (Table 1 coordinates).

Elbow and wrist bent (theta_4 = 1.2 rad, theta_6 = 0.9 rad) so neither the
stretched-elbow nor the aligned-wrist singularity is near, inside the real
arm's limits; see docs/reproduction.md for how it was chosen.
"""

BAXTER_B_OFFSET = (0.0, -0.5, 0.0)
"""Arm B's base in the world for :meth:`DualArm.baxter` [m]: the paper's set-up.

Arm A's base at the origin, arm B's 0.5 m along -y, bases parallel: the
``baxter-dh`` preset and the shipped experiments (docs/reproduction.md explains
the sign). Before this release ``DualArm.baxter()`` put it at (0, +0.5, 0) m.
"""

JointSpec = str | Sequence[str]
"""An arm's joints: a name prefix (``"left_"``: every joint whose name starts
with it, in model order) or a list or tuple of joint names (in that order).
Unordered collections (``set``, ``frozenset``, dict views) are refused with
:class:`~pinodual.ArgumentTypeError`: their order, hence the order of the
arm's joints, can change from one process to the next."""

_ROLES = {1: "a_base", 2: "a_ee", 3: "b_ee", 4: "b_base"}  # keyword naming each frame


# -- helpers: names, candidates, mimic joints -----------------------------------------
def _closest(name: str, names: Sequence[str]) -> list[str]:
    """Up to 5 of ``names`` closest to ``name`` (difflib ratio, then substrings)."""
    close = difflib.get_close_matches(name, list(names), n=5, cutoff=0.6)
    low = name.lower()
    for other in names:
        if len(close) >= 5:
            break
        if other not in close and low and (low in other.lower() or other.lower() in low):
            close.append(other)
    return close


def _listing(what: str, names: Sequence[str], limit: int = 40) -> str:
    shown = ", ".join(names[:limit])
    more = "" if len(names) <= limit else f", ... ({len(names)} in all)"
    return f"{what} are: {shown}{more}"


def _missing_frames(model: pin.Model, wanted: Sequence[tuple[str, str]]) -> None:
    """Raise FrameNotFound if a ``(name, role)`` frame is missing, listing candidates.

    The message names every missing frame with its role (the keyword or frame
    number it was given for), the closest names of the model, then all frames.
    """
    missing = [(n, r) for n, r in wanted if not model.existFrame(n)]
    if not missing:
        return
    frames = [f.name for f in model.frames]
    exc = FrameNotFound(missing[0][0], frames)
    hints = []
    for name, _ in missing:
        close = _closest(name, frames)
        if close:
            to = "" if len(missing) == 1 else f" to {name}"
            hints.append(f"closest{to}: {', '.join(close)}; ")
    shown = ", ".join(f"{n} ({r})" for n, r in missing)
    exc.args = (f"the model lacks frame(s) {shown}; {''.join(hints)}"
                f"{_listing('frames', frames)}",)
    raise exc


def _joint_names(model: pin.Model) -> list[str]:
    return [str(model.names[j]) for j in range(1, model.njoints)]


def _load(path: str | Path, package_dirs: Sequence[Path] = ()
          ) -> tuple[pin.Model, bytes, dict[str, MimicJoint]]:
    """Read and screen a URDF file: (full model, its text, its mimic joints).

    Mimic joints are accepted here and built as independent joints; the caller
    refuses them in an arm and locks them otherwise (at their master's value).
    """
    model, raw = load_urdf_file(path, allow_mimic=True, extra_packages=package_dirs)
    return model, raw, mimic_joints(parse_urdf(raw, str(path), allow_mimic=True), str(path))


def _select(model: pin.Model, spec: JointSpec, arm: str, keyword: str) -> list[str]:
    """Joint names of one arm from a prefix or a list (see :data:`JointSpec`)."""
    names = _joint_names(model)
    if isinstance(spec, str):
        chosen = [n for n in names if n.startswith(spec)]
        if not chosen:
            raise ModelError(f"arm {arm} ({keyword}={spec!r}): no joint name starts with "
                             f"{spec!r}; {_listing('joints', names)}")
        return chosen
    chosen = ordered_names(spec, keyword,
                           "a list or tuple of joint names, or a name prefix (str)")
    if not chosen:
        raise ModelError(f"arm {arm} ({keyword}): the joint list is empty; "
                         f"{_listing('joints', names)}")
    for n in chosen:
        if n not in names:
            raise _unknown_joint(f"arm {arm} ({keyword}): joint", n, names)
    if len(set(chosen)) != len(chosen):
        raise ModelError(f"arm {arm} ({keyword}): a joint is listed twice: {chosen}")
    return chosen


def _unknown_joint(what: str, name: str, names: Sequence[str]) -> ModelError:
    """``{what} '{name}' not found``, the closest names, then every joint, on one line."""
    close = _closest(name, names)
    hint = f"closest: {', '.join(close)}; " if close else ""
    return ModelError(f"{what} '{name}' not found; {hint}{_listing('joints', names)}")


def _lock_configuration(
    model: pin.Model, keep: Sequence[str], locked: Mapping[str, float],
    mimics: Mapping[str, MimicJoint], source: str,
) -> tuple[list[int], NDArray[np.float64], dict[str, float]]:
    """Joints to lock, the reference configuration to lock them at, and their values.

    A joint is locked at ``locked[name]``, else (a mimic joint whose master is
    locked) at ``multiplier * master + offset``, else at its neutral value:
    0 clamped into the joint's position range.
    """
    names = _joint_names(model)
    for n in locked:
        if n not in names:
            raise _unknown_joint(f"{source}: locked joint", n, names)
        if n in keep:
            raise ModelError(f"{source}: joint '{n}' is both an arm joint and locked")
    q_ref = np.array(pin.neutral(model), dtype=float)
    values: dict[str, float] = {}
    lock_ids: list[int] = []
    order = [n for n in names if n not in keep and n not in mimics]
    order += [n for n in names if n not in keep and n in mimics]  # masters first
    for n in order:
        jid = model.getJointId(n)
        joint = model.joints[jid]
        iq = joint.idx_q
        lo, up = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        given = n in locked
        if given:
            try:
                value = float(locked[n])
            except OverflowError:
                raise ModelError(f"{source}: locked value of joint '{n}' must be finite (an "
                                 "integer is too large for a float)") from None
            except (TypeError, ValueError):
                raise ModelError(f"{source}: locked value of joint '{n}' must be a number, "
                                 f"got {shown(locked[n])}") from None
        elif n in mimics and mimics[n].master in keep:
            raise ModelError(f"{source}: joint '{n}' mimics arm joint '{mimics[n].master}', "
                             "which a locked joint cannot follow; give its value in locked= "
                             "to lock it anyway")
        elif n in mimics and mimics[n].master in values:
            m = mimics[n]
            value = m.multiplier * values[m.master] + m.offset
        else:
            value = float(np.clip(0.0, lo, up)) if joint.nq == 1 else 0.0
        if not np.isfinite(value):
            raise ModelError(f"{source}: locked value of joint '{n}' must be finite")
        if joint.nq == 1 and joint.nv == 1:
            if not lo - 1e-12 <= value <= up + 1e-12:
                raise ModelError(f"{source}: joint '{n}' locked at {value:g}, outside its "
                                 f"range [{lo:g}, {up:g}]")
            q_ref[iq] = value
        elif joint.nq == 2 and joint.nv == 1:  # continuous: (cos, sin)
            q_ref[iq:iq + 2] = (np.cos(value), np.sin(value))
        elif given:
            raise ModelError(f"{source}: joint '{n}' ({joint.shortname()}) can only be locked "
                             "at its neutral configuration")
        values[n] = value
        lock_ids.append(jid)
    return sorted(lock_ids), q_ref, {n: values[n] for n in names if n in values}


def _within_limits(model: pin.Model, q0: NDArray[np.float64]) -> None:
    """Raise ModelError naming the first joint whose ``q0`` value is outside its range."""
    lo, up = model.lowerPositionLimit, model.upperPositionLimit
    if np.all((q0 >= lo) & (q0 <= up)):
        return
    for j in range(1, model.njoints):
        iq = model.joints[j].idx_q
        if not lo[iq] <= q0[iq] <= up[iq]:
            raise ModelError(f"q0: joint '{model.names[j]}' = {q0[iq]:g} is outside its range "
                             f"[{lo[iq]:g}, {up[iq]:g}] (q0 is refused, not clamped)")


def _arm_chain(model: pin.Model, base: str, ee: str) -> list[str]:
    """Joints that move ``ee`` but not ``base``, root first."""
    fb, fe = frame_id(model, base), frame_id(model, ee)
    below = set(model.supports[model.frames[fb].parentJoint])
    return [str(model.names[j]) for j in model.supports[model.frames[fe].parentJoint]
            if j != 0 and j not in below]


def _check_arms(model: pin.Model, frames: Mapping[int, str], a_names: Sequence[str],
                b_names: Sequence[str], mimics: Mapping[str, MimicJoint] | None = None,
                source: str = "") -> None:
    """Refuse shared joints, joints off the base-to-end-effector chain, and mimic joints."""
    for arm, n in [*(("A", n) for n in a_names), *(("B", n) for n in b_names)]:
        joint = model.joints[model.getJointId(n)]
        if joint.nq != 1 or joint.nv != 1:
            kind = "a continuous joint" if joint.nq == 2 and joint.nv == 1 else \
                f"a {joint.shortname()} joint"
            raise ModelError(f"joint '{n}' of arm {arm} is {kind}; arm joints must be 1-DoF "
                             f"revolute or prismatic joints (leave it out of {arm.lower()}_joints "
                             "to lock it)")
        if mimics and n in mimics:
            raise ModelError(f"{source}: joint '{n}' is a mimic joint; mimic joints are not "
                             f"supported in an arm (it mimics '{mimics[n].master}'; leave it "
                             f"out of {arm.lower()}_joints to lock it)")
    shared = sorted(set(a_names) & set(b_names))
    if shared:
        raise ModelError(f"joints {', '.join(shared)} are in both arms")
    for arm, joints, base, ee in (("A", a_names, frames[1], frames[2]),
                                  ("B", b_names, frames[4], frames[3])):
        chain = _arm_chain(model, base, ee)
        below = set(model.supports[model.frames[frame_id(model, base)].parentJoint])
        for n in joints:
            if model.getJointId(n) in below:
                raise ModelError(f"joint '{n}' of arm {arm} moves the arm's base frame "
                                 f"'{base}'")
            if n not in chain:
                raise ModelError(f"joint '{n}' of arm {arm} does not move its end "
                                 f"effector '{ee}'; joints between '{base}' and '{ee}' "
                                 f"are: {', '.join(chain) or 'none'}")


def _prefixed(model: pin.Model, prefix: str) -> pin.Model:
    """A copy of ``model`` with ``prefix`` before every joint and frame name."""
    out = pin.Model(model)
    for j in range(1, out.njoints):
        out.names[j] = prefix + out.names[j]
    for i in range(1, len(out.frames)):  # frame 0 is the universe
        out.frames[i].name = prefix + out.frames[i].name
    return out


def _placement(value: pin.SE3, name: str) -> pin.SE3:
    """A copy of a finite ``pin.SE3`` whose rotation is one (see :func:`check_rotation`)."""
    if not isinstance(value, pin.SE3):
        raise ModelError(f"{name} must be a pinocchio.SE3 placement, got {type(value).__name__}")
    if not np.all(np.isfinite(value.homogeneous)):
        raise ModelError(f"{name} must be finite")
    check_rotation(value.rotation, f"{name}'s rotation", exc=ModelError)
    return pin.SE3(value)


def _frame_pair(value: str | tuple[str, str], name: str) -> tuple[str, str]:
    """A frame name (for both arms) or a pair (arm A's, arm B's), as a pair."""
    if isinstance(value, str):
        return value, value
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(
            isinstance(v, str) for v in value):
        raise ArgumentTypeError(f"{name} must be a frame name or a pair of frame names "
                                f"(arm A's, arm B's), got {shown(value)}")
    return str(value[0]), str(value[1])


def _dirs(package_dirs: Sequence[str | Path] | None) -> tuple[Path, ...]:
    out = folders(package_dirs, "package_dirs")
    for folder in out:
        if not folder.is_dir():
            raise ModelError(f"package_dirs: {folder} is not a folder")
    return out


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


class DualArm:
    """Two arms in one Pinocchio model, with frames {1}..{4}.

    Holds the immutable Pinocchio ``model``; every method takes the
    configuration ``q`` (shape (nq,), [rad]; [m] for prismatic joints) and
    computes from it.

    Args:
        model: A model whose joints are all 1-DoF (revolute or prismatic).
        q0: Start configuration [rad], each value within its joint's range (a value
            outside is refused, not clamped); default: 0 clamped into each joint's range.
        urdf: The URDF text the model was built from (for visual geometry), or None.
        frames: Paper frame number (1..4) -> frame name; default :data:`FRAMES`.
        a_joints: Arm A's joints (:data:`JointSpec`); default the prefix ``"a_"``.
        b_joints: Arm B's joints; default the prefix ``"b_"``.
        locked: The joints locked out of the model and their values, for the record.
        urdf_path: The file ``urdf`` was read from (its folder holds relative meshes).
        package_dirs: Extra folders for ``package://`` meshes, for the record.
        parts: How :meth:`from_arms` built the arms, for the visual geometry.

    Attributes:
        model: The Pinocchio model (only the arms' joints).
        data: A Pinocchio data of the model for the user (to hand to other
            libraries); pinodual never reads it.
        frames: Paper frame number -> model frame name ({1}..{4}).
        q0: Start configuration, shape (nq,) [rad] (read-only).
        urdf: The URDF text the model was built from (the file as read), or None
            (models merged by :meth:`from_arms`: see :attr:`parts`).
        urdf_path: The file the URDF was read from, or None.
        package_dirs: Extra folders given for ``package://`` meshes.
        a_joints: Names of arm A's joints, in the order of ``a_idx``.
        b_joints: Names of arm B's joints, in the order of ``b_idx``.
        a_idx: Velocity indices of arm A's joints (columns of :meth:`jacobian_a`).
        b_idx: Velocity indices of arm B's joints (columns of :meth:`jacobian_b`).
        locked: Joints of the source model locked out of ``model``: name ->
            value [rad or m] (empty for a model used as is).
        parts: For a model merged by :meth:`from_arms`, how each arm was built
            (:class:`ArmPart`); empty otherwise.

    Raises:
        ModelError: A frame or joint is missing (the message lists
            candidates), a joint is not 1-DoF, an arm has no joints, the arms
            share a joint, or an arm joint does not move its end effector or
            moves its own base, or a value of ``q0`` is outside its joint's range
            (the message names the joint, the value and the range).
        DimensionError: ``q0`` has the wrong shape or is not finite.
        ArgumentTypeError: ``model`` is not a ``pinocchio.Model``, a frame name is
            not a str, a joint list is not a list or tuple of names, or ``urdf``,
            ``urdf_path``, ``locked`` or ``parts`` has the wrong type.

    """

    def __init__(
        self,
        model: pin.Model,
        q0: Sequence[float] | NDArray[np.float64] | None = None,
        urdf: bytes | str | None = None,
        *,
        frames: Mapping[int, str] | None = None,
        a_joints: JointSpec = "a_",
        b_joints: JointSpec = "b_",
        locked: Mapping[str, float] | None = None,
        urdf_path: str | Path | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        parts: Sequence[ArmPart] = (),
    ) -> None:
        if not isinstance(model, pin.Model):
            raise ArgumentTypeError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        try:
            names = dict(FRAMES) if frames is None else \
                {int(k): v for k, v in frames.items()}
        except (AttributeError, TypeError, ValueError):
            raise ModelError(f"frames must map 1, 2, 3 and 4 to frame names, got {shown(frames)}"
                             ) from None
        if sorted(names) != [1, 2, 3, 4]:
            raise ModelError(f"frames must map 1, 2, 3 and 4 to frame names, got {names}")
        for k, v in names.items():
            if not isinstance(v, str):
                raise ArgumentTypeError(f"frames[{k}] must be a frame name (str), "
                                        f"got {type(v).__name__}")
        if urdf is not None and not isinstance(urdf, (str, bytes)):
            raise ArgumentTypeError(f"urdf must be the URDF text (str or bytes) or None, "
                                    f"got {type(urdf).__name__}")
        if urdf_path is not None:
            file_path(urdf_path, "urdf_path", exc=ModelError)
        if not isinstance(parts, (list, tuple)) or not all(
                isinstance(p, ArmPart) for p in parts):
            raise ArgumentTypeError(f"parts must be a list or tuple of ArmPart, "
                                    f"got {shown(parts)}")
        _missing_frames(model, [(names[k], f"{_ROLES[k]}, frame {{{k}}}") for k in sorted(names)])
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if joint.nq != 1 or joint.nv != 1:
                kind = "a continuous joint" if joint.nq == 2 and joint.nv == 1 else \
                    f"nq={joint.nq}, nv={joint.nv}"
                raise ModelError(
                    f"joint '{model.names[j]}' is {kind}; only 1-DoF revolute or prismatic "
                    "joints are supported (lock it with DualArm.from_urdf(..., locked=...))")
        a_names = _select(model, a_joints, "A", "a_joints")
        b_names = _select(model, b_joints, "B", "b_joints")
        _check_arms(model, names, a_names, b_names)
        self.model = model
        self.urdf = urdf.encode("utf-8") if isinstance(urdf, str) else urdf
        self.urdf_path = Path(urdf_path) if urdf_path is not None else None
        self.package_dirs = _dirs(package_dirs)
        self.parts = tuple(parts)
        self.data = model.createData()
        self.frames = names
        self.a_joints = tuple(a_names)
        self.b_joints = tuple(b_names)
        self.a_idx = np.array([model.joints[model.getJointId(n)].idx_v for n in a_names],
                              dtype=int)
        self.b_idx = np.array([model.joints[model.getJointId(n)].idx_v for n in b_names],
                              dtype=int)
        if locked is not None and not isinstance(locked, Mapping):
            raise ArgumentTypeError(f"locked must map joint names to values, "
                                    f"got {type(locked).__name__}")
        self.locked = dict(locked) if locked is not None else {}
        self._data = model.createData()
        if q0 is None:
            self.q0 = np.clip(np.zeros(model.nq), model.lowerPositionLimit,
                              model.upperPositionLimit)
        else:
            self.q0 = np.array(self.check_q(q0, "q0"))
            _within_limits(model, self.q0)
        self.q0.setflags(write=False)

    # -- construction ----------------------------------------------------
    @classmethod
    def baxter(
        cls,
        offset: Sequence[float] | None = None,
        rpy: Sequence[float] = (0.0, 0.0, 0.0),
        a_offset: Sequence[float] = (0.0, 0.0, 0.0),
        a_rpy: Sequence[float] = (0.0, 0.0, 0.0),
        table: DHTable | None = None,
    ) -> DualArm:
        """The paper's dual Baxter, built by the generator: the ``baxter-dh`` preset.

        Args:
            offset: Arm B's base position in the world [m] (default
                :data:`BAXTER_B_OFFSET`, (0, -0.5, 0): the paper's set-up, as the
                ``baxter-dh`` preset and the experiments; before this release the
                default was (0, +0.5, 0), which ``pinodual urdf`` still uses).
            rpy: Arm B's base roll-pitch-yaw in the world [rad].
            a_offset: Arm A's base position in the world [m].
            a_rpy: Arm A's base roll-pitch-yaw in the world [rad].
            table: DH table of both arms (default: Table 1 with Baxter's limits).

        """
        from pinodual.models.dh import baxter_table
        from pinodual.models.urdf import dual_arm_urdf

        if table is not None and not isinstance(table, DHTable):
            raise ArgumentTypeError(f"table must be a DHTable or None, got {type(table).__name__}")
        t = table if table is not None else baxter_table()
        text = dual_arm_urdf(t, offset=BAXTER_B_OFFSET if offset is None else offset, rpy=rpy,
                             a_offset=a_offset, a_rpy=a_rpy)
        model = load_model_from_string(text, source="<generated dual_baxter>")
        q0 = None
        if t.n == 7 and table is None:
            q0 = list(BAXTER_Q0_ARM) * 2
        return cls(model, q0=q0, urdf=text)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        a_joints: JointSpec | None = None,
        b_joints: JointSpec | None = None,
        a_ee: str | None = None,
        b_ee: str | None = None,
        a_base: str | None = None,
        b_base: str | None = None,
        locked: Mapping[str, float] | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        q0: Sequence[float] | NDArray[np.float64] | None = None,
    ) -> DualArm:
        """Load a URDF holding both arms; every joint outside the arms is locked.

        Each arm is given by its joints and its frames; unset keywords keep the
        names of the generated models (joints ``a_*``/``b_*``, frames
        ``a_base``, ``a_ee``, ``b_ee``, ``b_base``). The joints of neither arm
        (head, torso, grippers ...) are locked with ``pin.buildReducedModel``
        and listed in ``arm.locked``.

        Args:
            path: The URDF file.
            a_joints: Arm A's joints: a name prefix or a list of names (default ``"a_"``).
            b_joints: Arm B's joints (default ``"b_"``).
            a_ee: Frame {2}, arm A's end effector (default ``"a_ee"``).
            b_ee: Frame {3}, arm B's end effector (default ``"b_ee"``).
            a_base: Frame {1}, arm A's base (default ``"a_base"``).
            b_base: Frame {4}, arm B's base (default ``"b_base"``).
            locked: Values of locked joints, name -> [rad] (or [m] for prismatic
                joints); a locked joint not listed is held at 0 clamped into its
                range (a mimic joint at ``multiplier * master + offset``).
            package_dirs: Extra folders for ``package://`` meshes, kept in
                ``arm.package_dirs`` for the visual geometry (the model itself
                never opens a mesh).
            q0: Start configuration of the arms' joints, in model order
                (arm joints as they come in the URDF) [rad]; each value must lie
                in its joint's range (it is refused, not clamped; only the
                default is 0 clamped into each range).

        Raises:
            ArgumentTypeError: ``path`` is not a path, a joint list is not a list
                or tuple of names (a ``set`` is refused: its order is not
                fixed), a frame name is not a str, ``package_dirs`` holds
                something that is not a path.
            ModelError: The file cannot be loaded, or a joint or frame is
                missing (listing candidates), or a locked value or a value of
                ``q0`` is out of its joint's range.
            FrameNotFound: A frame is missing (a :class:`ModelError`).

        """
        file_path(path, "path", exc=ModelError)
        for keyword, value in (("a_base", a_base), ("a_ee", a_ee), ("b_ee", b_ee),
                               ("b_base", b_base)):
            if value is not None and not isinstance(value, str):
                raise ArgumentTypeError(f"{keyword} must be a frame name (str), "
                                        f"got {type(value).__name__}")
        if locked is not None and not isinstance(locked, Mapping):
            raise ArgumentTypeError(f"locked must map joint names to values, "
                                    f"got {type(locked).__name__}")
        for name in locked or {}:
            if not isinstance(name, str):
                raise ArgumentTypeError(f"locked: joint names must be str, got {shown(name)}")
        full, text, mimics = _load(path, _dirs(package_dirs))
        frames = {1: FRAMES[1] if a_base is None else a_base,
                  2: FRAMES[2] if a_ee is None else a_ee,
                  3: FRAMES[3] if b_ee is None else b_ee,
                  4: FRAMES[4] if b_base is None else b_base}
        _missing_frames(full, [(frames[k], f"{_ROLES[k]}, frame {{{k}}}") for k in sorted(frames)])
        a_names = _select(full, "a_" if a_joints is None else a_joints, "A", "a_joints")
        b_names = _select(full, "b_" if b_joints is None else b_joints, "B", "b_joints")
        _check_arms(full, frames, a_names, b_names, mimics, str(path))
        lock_ids, q_ref, values = _lock_configuration(
            full, [*a_names, *b_names], dict(locked or {}), mimics, str(path))
        model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
        return cls(model, q0=q0, urdf=text, frames=frames, a_joints=a_names,
                   b_joints=b_names, locked=values, urdf_path=path, package_dirs=package_dirs)

    @classmethod
    def from_arms(
        cls,
        urdf_a: str | Path,
        urdf_b: str | Path | None = None,
        *,
        base_a: pin.SE3,
        base_b: pin.SE3,
        ee: str | tuple[str, str],
        base: str | tuple[str, str],
        package_dirs: Sequence[str | Path] | None = None,
        q0: Sequence[float] | NDArray[np.float64] | None = None,
    ) -> DualArm:
        """Two single-arm URDFs (or one, twice) placed in one world.

        Each arm's joints are those between its ``base`` and ``ee`` frames;
        every other joint (fingers ...) is locked at 0 clamped into its range
        (listed in ``arm.locked``). Joint and frame names get the prefixes
        ``a_`` and ``b_``, so frames {1}..{4} are ``a_<base>``, ``a_<ee>``,
        ``b_<ee>``, ``b_<base>``. The models are merged with ``pin.appendModel``;
        the model has no URDF text (``arm.urdf`` is None).

        Args:
            urdf_a: Arm A's URDF file.
            urdf_b: Arm B's URDF file (default: ``urdf_a`` again).
            base_a: T_w1, the placement of arm A's ``base`` frame in the world [m, rad].
            base_b: T_w4, the placement of arm B's ``base`` frame in the world.
            ee: The end-effector frame's name in the single-arm URDF(s), or
                a pair (arm A's, arm B's) for two different URDFs.
            base: The base frame's name in the single-arm URDF(s), or a pair.
            package_dirs: Extra folders for ``package://`` meshes (kept in
                ``arm.package_dirs``).
            q0: Start configuration: arm A's joints then arm B's [rad], each
                within its joint's range.

        Raises:
            ArgumentTypeError: A file is not a path, ``ee`` or ``base`` is not a
                name or a pair of names.
            ModelError: A file cannot be loaded, a frame is missing (listing
                candidates), an arm has no joints between ``base`` and ``ee``,
                a placement is not a finite ``pin.SE3`` whose rotation is a
                rotation (orthonormal with determinant +1, to 1e-6:
                ``pinodual._validate.ROTATION_TOLERANCE``), or ``q0`` is
                outside the joint ranges.

        """
        file_path(urdf_a, "urdf_a", exc=ModelError)
        if urdf_b is not None:
            file_path(urdf_b, "urdf_b", exc=ModelError)
        placements = (_placement(base_a, "base_a"), _placement(base_b, "base_b"))
        world = pin.Model()
        world.name = "dual_arm"
        locked: dict[str, float] = {}
        joints: list[list[str]] = []
        parts: list[ArmPart] = []
        ees = _frame_pair(ee, "ee")
        bases = _frame_pair(base, "base")
        for prefix, path, T_w_base, ee_i, base_i in zip(
                ("a_", "b_"), (urdf_a, urdf_a if urdf_b is None else urdf_b), placements, ees,
                bases, strict=True):
            single, _, mimics = _load(path, _dirs(package_dirs))
            _missing_frames(single, [(base_i, f"base, in {path}"), (ee_i, f"ee, in {path}")])
            chain = _arm_chain(single, base_i, ee_i)
            if not chain:
                raise ModelError(f"{path}: no joint between frames '{base_i}' and '{ee_i}'")
            lock_ids, q_ref, values = _lock_configuration(single, chain, {}, mimics, str(path))
            reduced = pin.buildReducedModel(single, lock_ids, q_ref) if lock_ids else single
            data = reduced.createData()
            pin.framesForwardKinematics(reduced, data, pin.neutral(reduced))
            T_root_base = data.oMf[reduced.getFrameId(base_i)]
            T_w_root = T_w_base * T_root_base.inverse()
            world = pin.appendModel(world, _prefixed(reduced, prefix), 0, T_w_root)
            parts.append(ArmPart(Path(path), prefix, tuple(lock_ids), q_ref.copy(), T_w_root))
            locked.update({prefix + n: v for n, v in values.items()})
            joints.append([prefix + n for n in chain])
        frames = {1: "a_" + bases[0], 2: "a_" + ees[0], 3: "b_" + ees[1], 4: "b_" + bases[1]}
        return cls(world, q0=q0, frames=frames, a_joints=joints[0], b_joints=joints[1],
                   locked=locked, package_dirs=package_dirs, parts=parts)

    @classmethod
    def preset(cls, name: str) -> DualArm:
        """A robot of :mod:`pinodual.models.presets` by name (``"baxter"``, ``"panda-pair"`` ...).

        Built by the recipe of :mod:`pinodual.models.catalogue`, from this class.

        Raises:
            OptionError: Unknown name (the message lists the presets).
            ModelError: The robot's URDF is not installed.

        """
        return lookup(name).build(cls)

    def __repr__(self) -> str:
        frames = ", ".join(f"{k}: {v!r}" for k, v in self.frames.items())
        return (f"DualArm(nq={self.nq}, frames={{{frames}}}, a_joints={len(self.a_joints)}, "
                f"b_joints={len(self.b_joints)}, locked={sorted(self.locked)})")

    # -- basic queries ----------------------------------------------------
    @property
    def nq(self) -> int:
        """Number of configuration coordinates (14 for the dual Baxter)."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates."""
        return int(self.model.nv)

    def check_q(self, q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
        """Return ``q`` as a float array of shape (nq,), or raise DimensionError.

        (:class:`~pinodual.errors.DimensionTypeError`, an ArgumentTypeError, when
        ``q`` is not numbers.)

        ``name`` is the argument's name in the message.
        """
        try:
            qa = np.asarray(q, dtype=float)
        except OverflowError:
            raise DimensionError(f"{name} must be finite (an integer is too large for a float)"
                                 ) from None
        except (TypeError, ValueError):
            raise DimensionTypeError(f"{name} must be {self.model.nq} numbers, got {shown(q)}"
                                     ) from None
        if qa.shape != (self.model.nq,):
            raise DimensionError(f"{name} must have shape ({self.model.nq},), got {qa.shape}")
        if not np.all(np.isfinite(qa)):
            raise DimensionError(f"{name} must be finite")
        return qa

    def state(self, q: NDArray[np.float64], frames: Sequence[str] | None = None
              ) -> KinematicState:
        """A new :class:`KinematicState` at ``q`` of ``frames`` (default: {1}..{4}).

        Raises:
            DimensionError: Bad q.
            FrameNotFound: A frame is not in the model.

        """
        if frames is None:
            names = list(self.frames.values())
        elif isinstance(frames, str):  # one frame, as KinematicState takes it
            names = [frames]
        else:
            try:
                names = list(frames)
            except TypeError:
                raise ArgumentTypeError(f"frames must be a list of frame names, "
                                        f"got {type(frames).__name__}") from None
        return KinematicState(self.model, names, self.check_q(q))

    def _frame(self, frame: str | int) -> str:
        if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
            if int(frame) not in self.frames:
                raise ModelError(f"paper frame number must be 1, 2, 3 or 4, got {frame}")
            return self.frames[int(frame)]
        if not isinstance(frame, str):
            raise ArgumentTypeError(f"frame must be a frame name or a paper frame number "
                                    f"1..4, got {type(frame).__name__}")
        return frame

    def placement(self, q: NDArray[np.float64], frame: str | int) -> pin.SE3:
        """World placement T_wf of ``frame`` (a name, or a paper frame number 1..4)."""
        fid = frame_id(self.model, self._frame(frame))
        pin.framesForwardKinematics(self.model, self._data, self.check_q(q))
        return self._data.oMf[fid].copy()

    def relative_placement(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_23: frame {3} (default ``b_ee``) in frame {2} (default ``a_ee``)."""
        return frame_pose(self.state(q), self.frames[3], self.frames[2])

    def hand_a_placement(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_12: arm A's hand {2} (default ``a_ee``) in arm A's base {1} (default ``a_base``).

        (Not the cooperative "absolute" frame of the dual-arm literature, the
        mid-frame of the two hands.)
        """
        return frame_pose(self.state(q), self.frames[2], self.frames[1])

    def absolute_placement(self, q: NDArray[np.float64]) -> pin.SE3:
        """Deprecated name of :meth:`hand_a_placement` (T_12, arm A's hand in its base)."""
        deprecated("DualArm.absolute_placement is deprecated; use DualArm.hand_a_placement "
                   "(T_12, arm A's hand in its base)")
        return self.hand_a_placement(q)

    # -- Jacobians ----------------------------------------------------------
    def jacobian_a(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_A: 6 x nA Jacobian of arm A, twist [v; w] of {2}'s origin in {1} axes.

        ``v = d/dt t_12`` and ``w`` is the angular velocity of {2}, both
        expressed in frame {1}.
        """
        return self.hand_a_jacobian(q)[:, self.a_idx]

    def jacobian_b(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_B: 6 x nB Jacobian of arm B, twist [v; w] of {3}'s origin in {4} axes."""
        J = frame_relative_jacobian(self.state(q), self.frames[3], self.frames[4])
        return J[:, self.b_idx]

    def relative_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_R of eqs. (2)-(3): 6 x nv, [-psi_23 Omega_21 J_A, Omega_24 J_B].

        ``J_R @ qdot`` is the twist of frame {3} relative to frame {2},
        expressed in frame {2}: linear part ``d/dt t_23``, angular part ``w``
        with ``d/dt R_23 = S(w) R_23``. ``J_A`` is expressed in {1}, ``J_B`` in
        {4}; ``psi_23 = [[I, -S(t_23)], [0, I]]`` with ``t_23`` in {2};
        ``Omega_ij = blkdiag(R_ij, R_ij)``. Computed as the frame-pair Jacobian
        of :mod:`pinodual.control.tasks.frame` (f = {3}, r = {2}), which equals
        eq. (2) for bases fixed anywhere in the world (docs/conventions.md).
        """
        return frame_relative_jacobian(self.state(q), self.frames[3], self.frames[2])

    def hand_a_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_k = [J_A, 0]: 6 x nv, twist of {2} in {1} axes (the secondary task's Jacobian).

        ``J_k @ qdot`` is ``[d/dt t_12; w_2]``: the rate of arm A's hand origin and
        its angular velocity, both in {1} axes [m/s, rad/s].
        """
        return frame_relative_jacobian(self.state(q), self.frames[2], self.frames[1])

    def absolute_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Deprecated name of :meth:`hand_a_jacobian` (J_k = [J_A, 0])."""
        deprecated("DualArm.absolute_jacobian is deprecated; use DualArm.hand_a_jacobian "
                   "(J_k = [J_A, 0], arm A's hand in its base)")
        return self.hand_a_jacobian(q)
