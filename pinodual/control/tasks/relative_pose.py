"""The primary coordination task: pose of frame {3} relative to frame {2}."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.control._kernels import relative_terms
from pinodual.control.gains.provider import GainProvider
from pinodual.control.tasks.pose_task import PoseTask
from pinodual.control.tasks.targets import TargetLike
from pinodual.control.tasks.task import Mode
from pinodual.models.dual_arm import DualArm

__all__ = ["RelativePoseTask"]


class RelativePoseTask(PoseTask):
    """Relative pose T_23 of arm B's end effector in arm A's end-effector frame.

    Error (in frame {2}): ``e_R = [t*_23 - t_23; orientation_error(R_23, R*_23)]``.
    Jacobian: the relative Jacobian J_R of eq. (2) (twist of {3} relative to {2},
    in {2}). Feed-forward: the target's velocity ``[d/dt t*_23; w*_23]`` in {2}.

    Args:
        arm: The dual-arm model.
        target: T*_23, a ``pin.SE3`` (constant) or a trajectory (see
            :mod:`pinodual.control.tasks.targets`), expressed in frame {2}.
        gain: Gain provider (:class:`~pinodual.FixedGain`, :class:`~pinodual.NIPID` ...).
        mode: ``"pose"`` (6 rows), ``"position"`` (3) or ``"orientation"`` (3).
        name: Name in results.
    """

    def __init__(
        self, arm: DualArm, target: TargetLike, gain: GainProvider, mode: Mode = "pose",
        name: str = "R",
    ) -> None:
        super().__init__(arm, target, gain, mode, name)

    def actual(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_23, frame {3} in frame {2}."""
        return self.arm.relative_placement(q)

    def full_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_R (eq. 2), 6 x nv, in {2}."""
        return self.arm.relative_jacobian(q)

    def _kernel(self, Hd: NDArray[np.float64], e: NDArray[np.float64],
                J: NDArray[np.float64]) -> None:
        arm = self.arm
        relative_terms(arm.H_w2, arm.H_w3, arm.J2, arm.J3, Hd, e, J)
