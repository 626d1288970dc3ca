"""The secondary task: pose of arm A's end effector {2} in its base frame {1}."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.control._kernels import frame_terms
from pinodual.control.gains.provider import GainProvider
from pinodual.control.tasks.pose_task import PoseTask
from pinodual.control.tasks.targets import TargetLike
from pinodual.control.tasks.task import Mode
from pinodual.models.dual_arm import DualArm

__all__ = ["FramePoseTask"]


class FramePoseTask(PoseTask):
    """Pose T_12 of arm A's end effector in arm A's base.

    Error (in frame {1}): ``e_k = [t* - t_12; orientation_error(R_12, R*)]``.
    Jacobian: ``J_k = [J_A, 0]`` (twist of {2}'s origin, in {1} axes).
    Feed-forward: the target's velocity in {1}.

    Args:
        arm: The dual-arm model.
        target: T*_12 as ``pin.SE3`` or a trajectory, expressed in frame {1}.
        gain: Gain provider.
        mode: ``"pose"``, ``"position"`` or ``"orientation"``.
        name: Name in results.
    """

    def __init__(
        self, arm: DualArm, target: TargetLike, gain: GainProvider, mode: Mode = "pose",
        name: str = "k",
    ) -> None:
        super().__init__(arm, target, gain, mode, name)

    def actual(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_12, frame {2} in frame {1}."""
        return self.arm.absolute_placement(q)

    def full_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """[J_A, 0], 6 x nv, in {1}."""
        return self.arm.absolute_jacobian(q)

    def _kernel(self, Hd: NDArray[np.float64], e: NDArray[np.float64],
                J: NDArray[np.float64]) -> None:
        arm = self.arm
        frame_terms(arm.H_w1, arm.H_w2, arm.J2, Hd, e, J)
