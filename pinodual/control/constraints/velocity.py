"""Joint velocity limits: ``|qdot_j| <= scale v_j`` with v_j the model's limit [rad/s].

The one way to keep the joint speeds within limits. ``method`` says how a
:class:`~pinodual.TaskStack` holding the limits keeps them:

- ``"constraint"`` (default): hard rows ``-scale v <= qdot <= scale v`` held above
  every level of the stack (docs/constraints.md);
- ``"scale-levels"``: the stack scales each level's feed-forward and commands,
  highest priority first, so that qdot fits the limits; the priorities hold and
  the gain providers are told their level's factor (docs/adaptive.md; what
  ``AdaptiveGain(limits_joint_speed=True)`` asked for before);
- ``"scale-all"``: the stack divides the whole qdot by its largest ratio to the
  limits, ``max_j |qdot_j| / (scale v_j)``, when that ratio exceeds 1, keeping the
  direction of qdot (the paper's set-up; what ``simulate(velocity_limits=True)``
  did before).

Joints with an infinite limit are not limited. A limit of 0 (a URDF without
limits) is refused as a constraint; ``"scale-levels"`` leaves such a joint
unlimited and ``"scale-all"`` stops the whole motion when it would move (what
the former ways did).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from pinodual._deprecation import keyword_options
from pinodual._validate import choice, finite_float
from pinodual.control.constraints.constraint import (
    Constraint,
    ConstraintRows,
    require_arm,
    vector,
)
from pinodual.exceptions import ModelError, OptionError
from pinodual.kinematics.state import KinematicState
from pinodual.models.dual_arm import DualArm

__all__ = ["METHODS", "ROUNDING_MARGIN", "JointVelocityLimits", "Method", "SpeedLimits",
           "split_speed_limits"]


ROUNDING_MARGIN = 1e-9
"""Relative amount by which the rows lie inside the limits (rounding never crosses them)."""

Method = Literal["constraint", "scale-levels", "scale-all"]
METHODS: tuple[Method, ...] = ("constraint", "scale-levels", "scale-all")
"""How a stack keeps the limits (see the module docstring)."""


class JointVelocityLimits(Constraint):
    """Bound each joint speed by ``scale`` times the model's ``velocityLimit`` [rad/s].

    Args:
        arm: The robot.
        scale: Fraction of the model's limits to allow, in (0, 1].
        method: ``"constraint"``, ``"scale-levels"`` or ``"scale-all"``: how the
            stack keeps the limits (see the module docstring).
        name: Name in the stack (default ``"joint-velocity"``, or
            ``"joint-velocity-<method>"`` for the scaling methods).

    The options are keyword-only; the former positional calls (``scale, name``)
    still bind as they did, with a DeprecationWarning.

    Attributes:
        scale: The fraction of the model's limits.
        method: How the stack keeps them.
        limits: Per joint with a finite limit, ``scale`` times its limit [rad/s].
        speed_limits: What the scaling methods divide by, per joint, shape (nv,)
            [rad/s] (read-only): ``scale`` times the model's limits, ``inf`` where
            there is none (``"scale-levels"``: also where it is 0).

    Raises:
        ArgumentTypeError: ``arm`` is not a :class:`DualArm`.
        OptionError: A bad scale or method.
        ModelError: ``method="constraint"`` and a joint with a velocity limit of 0
            (a URDF without limits).

    """

    unit = "rad/s"

    @keyword_options("scale", "name")
    def __init__(self, arm: DualArm, *, scale: float = 1.0, method: Method = "constraint",
                 name: str | None = None) -> None:
        self.arm = require_arm(arm)
        self.method: Method = choice(method, "method", METHODS)  # type: ignore[assignment]
        if name is None:
            name = "joint-velocity" if self.method == "constraint" else \
                f"joint-velocity-{self.method}"
        self.name = str(name)
        self.scale = finite_float(scale, "scale", lo=0.0, lo_open=True, hi=1.0)
        vmax = np.array(arm.model.velocityLimit, dtype=float)
        zero = np.flatnonzero(vmax <= 0.0)
        if zero.size and self.method == "constraint":
            joints = [str(arm.model.names[j]) for j in range(1, arm.model.njoints)
                      if arm.model.joints[j].idx_v in zero]
            raise ModelError(f"joints {joints} have a velocity limit of 0; give the model "
                             "velocity limits before constraining them")
        self._idx = np.flatnonzero(np.isfinite(vmax))
        self.limits = self.scale * vmax[self._idx]
        if self.method == "scale-levels":
            self.speed_limits = np.where(np.isfinite(vmax) & (vmax > 0.0), self.scale * vmax,
                                         np.inf)
        else:
            self.speed_limits = self.scale * vmax
        self.speed_limits.setflags(write=False)
        self._A = np.eye(int(arm.model.nv))[self._idx]
        self._A.setflags(write=False)
        bound = self.limits * (1.0 - ROUNDING_MARGIN)
        self._upper = np.full(int(arm.model.nv), np.inf)
        self._upper[self._idx] = bound
        self._lower = -self._upper
        for arr in (self._lower, self._upper):
            arr.setflags(write=False)

    def rows(self, state: KinematicState, dt: float) -> ConstraintRows:
        """The constant box ``-limits <= qdot <= limits`` (joints with a finite limit).

        The rows hold the limits less ``ROUNDING_MARGIN`` (1e-9) relative.
        """
        # 1e-9 relative inside the limits, so that a qdot accepted by the rows' check (to
        # 1e-12 relative) or by a solver's tolerance never exceeds a limit by rounding
        bound = self.limits * (1.0 - ROUNDING_MARGIN)
        return ConstraintRows(self._A, -bound, bound)

    def joint_bounds(self, state: KinematicState, dt: float
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`rows` as per-joint bounds [rad/s] (``-inf``/``inf`` without a finite limit)."""
        return self._lower, self._upper

    def scaled(self, qdot: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """``"scale-all"``: qdot [rad/s] divided by ``max_j |qdot_j| / limit_j`` when above 1.

        Returns the (new or the same) velocity and whether it was scaled.
        """
        ratio = float(np.max(np.abs(qdot) / self.speed_limits))
        if ratio > 1.0:
            return qdot / ratio, True
        return qdot, False

    def margin(self, q: NDArray[np.float64], qdot: NDArray[np.float64]) -> float:
        """Smallest ``scale v_j - |qdot_j|`` [rad/s] (< 0: too fast)."""
        v = vector(qdot, self._upper.shape[0], "qdot")
        if self._idx.size == 0:
            return float("inf")
        return float(np.min(self.limits - np.abs(v[self._idx])))

    def __repr__(self) -> str:
        return (f"JointVelocityLimits(name={self.name!r}, scale={self.scale:g}, "
                f"method={self.method!r})")


class SpeedLimits(NamedTuple):
    """A stack's constraints sorted by how it keeps them (:func:`split_speed_limits`).

    Attributes:
        rows: The constraints held as rows.
        levels: The :class:`JointVelocityLimits` with ``method="scale-levels"``, or ``None``.
        whole: The one with ``method="scale-all"``, or ``None``.

    """

    rows: tuple[Constraint, ...]
    levels: JointVelocityLimits | None
    whole: JointVelocityLimits | None


def split_speed_limits(constraints: Sequence[Constraint]) -> SpeedLimits:
    """The constraints a stack holds as rows, and the speed limits it keeps by scaling.

    A stack applies the level scaling first, then the rows, then the scaling of
    the whole qdot.

    Raises:
        OptionError: Two speed limits with the same scaling method.

    """
    rows: list[Constraint] = []
    scaling: dict[str, JointVelocityLimits] = {}
    for c in constraints:
        if isinstance(c, JointVelocityLimits) and c.method != "constraint":
            if c.method in scaling:
                raise OptionError(f"constraints: at most one JointVelocityLimits with method "
                                  f"{c.method!r}, got {scaling[c.method].name!r} and {c.name!r}")
            scaling[c.method] = c
        else:
            rows.append(c)
    return SpeedLimits(tuple(rows), scaling.get("scale-levels"), scaling.get("scale-all"))
