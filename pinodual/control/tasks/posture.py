"""Joint-space posture task, typically the lowest priority level."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from pinodual.control.gains.provider import GainProvider
from pinodual.control.tasks.task import Task
from pinodual.exceptions import DimensionError
from pinodual.models.dual_arm import DualArm

__all__ = ["PostureTask"]


class PostureTask(Task):
    """Pull every joint towards a reference configuration.

    Error: ``pin.difference(model, q, q_ref)`` (q_ref - q for revolute joints) [rad].
    Jacobian: the identity (nv x nv). Feed-forward: zero.

    Args:
        arm: The dual-arm model.
        q_ref: Reference configuration, shape (nq,) [rad].
        gain: Gain provider.
        name: Name in results.

    """

    def __init__(
        self, arm: DualArm, q_ref: ArrayLike, gain: GainProvider, name: str = "posture"
    ) -> None:
        super().__init__(name, arm.nv, gain)
        qr = np.asarray(q_ref, dtype=float)
        if qr.shape != (arm.nq,):
            raise DimensionError(f"q_ref must have shape ({arm.nq},), got {qr.shape}")
        self.arm = arm
        self.q_ref = qr.copy()
        self._J = np.eye(arm.nv)
        self._J.setflags(write=False)

    def error(self, q: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """q_ref - q on the configuration manifold [rad]."""
        return np.asarray(pin.difference(self.arm.model, q, self.q_ref))

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """The nv x nv identity."""
        return self._J
