"""Which joints make each arm, and the checks on them.

An arm's joints are given as a :data:`JointSpec` (a name prefix or a list of
names) and picked out of the model by :func:`select_joints`. They must be 1-DoF
revolute or prismatic joints ([rad] or [m]) on the chain from the arm's base
frame ({1} for arm A, {4} for arm B) to its end effector ({2}, {3}), neither
moving the base nor shared with the other arm (:func:`check_arms`);
:func:`arm_chain` lists that chain, root first. :func:`within_limits` checks a
configuration against the joints' position ranges.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import ordered_names
from pinodual.exceptions import ModelError
from pinodual.models.candidates import listing, unknown_joint
from pinodual.models.loading import MimicJoint, frame_id

__all__ = ["JointSpec", "arm_chain", "check_arms", "check_one_dof", "joint_names",
           "select_joints", "within_limits"]

JointSpec = str | Sequence[str]
"""An arm's joints: a name prefix (``"left_"``: every joint whose name starts
with it, in model order) or a list or tuple of joint names (in that order).
Unordered collections (``set``, ``frozenset``, dict views) are refused with
:class:`~pinodual.ArgumentTypeError`: their order, hence the order of the
arm's joints, can change from one process to the next."""


def joint_names(model: pin.Model) -> list[str]:
    """The names of ``model``'s joints in model order (the universe left out)."""
    return [str(model.names[j]) for j in range(1, model.njoints)]


def select_joints(model: pin.Model, spec: JointSpec, arm: str, keyword: str) -> list[str]:
    """Joint names of one arm from a prefix or a list (see :data:`JointSpec`)."""
    names = joint_names(model)
    if isinstance(spec, str):
        chosen = [n for n in names if n.startswith(spec)]
        if not chosen:
            raise ModelError(f"arm {arm} ({keyword}={spec!r}): no joint name starts with "
                             f"{spec!r}; {listing('joints', names)}")
        return chosen
    chosen = ordered_names(spec, keyword,
                           "a list or tuple of joint names, or a name prefix (str)")
    if not chosen:
        raise ModelError(f"arm {arm} ({keyword}): the joint list is empty; "
                         f"{listing('joints', names)}")
    for n in chosen:
        if n not in names:
            raise unknown_joint(f"arm {arm} ({keyword}): joint", n, names)
    if len(set(chosen)) != len(chosen):
        raise ModelError(f"arm {arm} ({keyword}): a joint is listed twice: {chosen}")
    return chosen


def check_one_dof(model: pin.Model) -> None:
    """Raise ModelError naming the first joint of ``model`` that is not 1-DoF (nq = nv = 1)."""
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != 1 or joint.nv != 1:
            kind = "a continuous joint" if joint.nq == 2 and joint.nv == 1 else \
                f"nq={joint.nq}, nv={joint.nv}"
            raise ModelError(
                f"joint '{model.names[j]}' is {kind}; only 1-DoF revolute or prismatic "
                "joints are supported (lock it with DualArm.from_urdf(..., locked=...))")


def within_limits(model: pin.Model, q0: NDArray[np.float64]) -> None:
    """Raise ModelError naming the first joint whose ``q0`` value is outside its range."""
    lo, up = model.lowerPositionLimit, model.upperPositionLimit
    if np.all((q0 >= lo) & (q0 <= up)):
        return
    for j in range(1, model.njoints):
        iq = model.joints[j].idx_q
        if not lo[iq] <= q0[iq] <= up[iq]:
            raise ModelError(f"q0: joint '{model.names[j]}' = {q0[iq]:g} is outside its range "
                             f"[{lo[iq]:g}, {up[iq]:g}] (q0 is refused, not clamped)")


def arm_chain(model: pin.Model, base: str, ee: str) -> list[str]:
    """Joints that move ``ee`` but not ``base``, root first."""
    fb, fe = frame_id(model, base), frame_id(model, ee)
    below = set(model.supports[model.frames[fb].parentJoint])
    return [str(model.names[j]) for j in model.supports[model.frames[fe].parentJoint]
            if j != 0 and j not in below]


def check_arms(model: pin.Model, frames: Mapping[int, str], a_names: Sequence[str],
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
        chain = arm_chain(model, base, ee)
        below = set(model.supports[model.frames[frame_id(model, base)].parentJoint])
        for n in joints:
            if model.getJointId(n) in below:
                raise ModelError(f"joint '{n}' of arm {arm} moves the arm's base frame "
                                 f"'{base}'")
            if n not in chain:
                raise ModelError(f"joint '{n}' of arm {arm} does not move its end "
                                 f"effector '{ee}'; joints between '{base}' and '{ee}' "
                                 f"are: {', '.join(chain) or 'none'}")
