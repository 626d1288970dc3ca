"""Joint velocity limits: ``-scale v_j <= qdot_j <= scale v_j`` with v_j the model's limit."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pinodual._validate import finite_float
from pinodual.control.constraints.constraint import (
    Constraint,
    ConstraintRows,
    require_arm,
    vector,
)
from pinodual.exceptions import ModelError
from pinodual.kinematics.state import KinematicState
from pinodual.models.dual_arm import DualArm

__all__ = ["JointVelocityLimits"]


ROUNDING_MARGIN = 1e-9
"""Relative amount by which the rows lie inside the limits (rounding never crosses them)."""


class JointVelocityLimits(Constraint):
    """Bound each joint speed by ``scale`` times the model's ``velocityLimit`` [rad/s].

    Args:
        arm: The robot.
        scale: Fraction of the model's limits to allow, in (0, 1].
        name: Name in the stack.

    Attributes:
        scale: The fraction of the model's limits.
        limits: Per joint with a finite limit, ``scale`` times its limit [rad/s].

    Raises:
        ArgumentTypeError: ``arm`` is not a :class:`DualArm`.
        OptionError: A bad scale.
        ModelError: A joint with a velocity limit of 0 (a URDF without limits).

    """

    unit = "rad/s"

    def __init__(self, arm: DualArm, scale: float = 1.0, name: str = "joint-velocity") -> None:
        self.arm = require_arm(arm)
        self.name = str(name)
        self.scale = finite_float(scale, "scale", lo=0.0, lo_open=True, hi=1.0)
        vmax = np.array(arm.model.velocityLimit, dtype=float)
        zero = np.flatnonzero(vmax <= 0.0)
        if zero.size:
            joints = [str(arm.model.names[j]) for j in range(1, arm.model.njoints)
                      if arm.model.joints[j].idx_v in zero]
            raise ModelError(f"joints {joints} have a velocity limit of 0; give the model "
                             "velocity limits before constraining them")
        self._idx = np.flatnonzero(np.isfinite(vmax))
        self.limits = self.scale * vmax[self._idx]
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

    def margin(self, q: NDArray[np.float64], qdot: NDArray[np.float64]) -> float:
        """Smallest ``scale v_j - |qdot_j|`` [rad/s] (< 0: too fast)."""
        v = vector(qdot, self._upper.shape[0], "qdot")
        if self._idx.size == 0:
            return float("inf")
        return float(np.min(self.limits - np.abs(v[self._idx])))
