"""The secondary task: pose of arm A's end effector {2} in its base frame {1}."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pinodual._kernels import frame_terms
from pinodual.gains.provider import GainProvider
from pinodual.model import DualArm
from pinodual.pose_error import orientation_error
from pinodual.tasks.targets import TargetLike, as_trajectory
from pinodual.tasks.task import Mode, Task, TaskTerms, mode_rows

__all__ = ["FramePoseTask"]


class FramePoseTask(Task):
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
        self,
        arm: DualArm,
        target: TargetLike,
        gain: GainProvider,
        mode: Mode = "pose",
        name: str = "k",
    ) -> None:
        rows = mode_rows(mode)
        super().__init__(name, rows.stop - rows.start, gain)
        self.arm = arm
        self.mode = mode
        self.rows = rows
        self.target = as_trajectory(target)
        self._e = np.empty(6)
        self._e6 = np.empty(6)
        self._J6 = np.zeros((6, arm.nv))
        self._full = mode == "pose"
        self._fast = hasattr(self.target, "sample_arrays")

    def error(self, q: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """e_k in frame {1} [m, rad]."""
        T = self.arm.absolute_placement(q)
        Td = self.target(t).pose
        e = self._e
        e[:3] = Td.translation - T.translation
        e[3:] = orientation_error(T.rotation, Td.rotation)
        return e[self.rows].copy()

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """[J_A, 0] rows for this mode, shape (dim, nv)."""
        return self.arm.absolute_jacobian(q)[self.rows]

    def feedforward(self, t: float) -> NDArray[np.float64]:
        """Target twist in {1} for this mode."""
        return np.asarray(self.target(t).velocity, dtype=float)[self.rows].copy()

    def terms(self, q: NDArray[np.float64], t: float) -> TaskTerms:
        """Error, Jacobian and feed-forward in one compiled pass (buffers reused)."""
        arm = self.arm
        arm.forward(q)
        target = self.target
        if self._fast:
            Hd, velocity = target.sample_arrays(t)  # type: ignore[attr-defined]
        else:
            sample = target(t)
            Hd, velocity = sample.pose.homogeneous, np.asarray(sample.velocity, dtype=float)
        frame_terms(
            arm.H_w1, arm.H_w2, arm.J2, Hd, self._e6, self._J6
        )
        if self._full:
            return TaskTerms(self._e6, self._J6, velocity)
        rows = self.rows
        return TaskTerms(self._e6[rows], self._J6[rows], velocity[rows])

    def terms_into(
        self, q: NDArray[np.float64], t: float, J_out: NDArray[np.float64],
        e_out: NDArray[np.float64]
    ) -> NDArray[np.float64] | None:
        """Write J into ``J_out`` (6 x nv) and e into ``e_out`` (6,); return xdot_d.

        Only for ``mode="pose"``; returns ``None`` (nothing written) otherwise.
        The stack uses it to avoid copies.
        """
        if not self._full:
            return None
        arm = self.arm
        arm.forward(q)
        target = self.target
        if self._fast:
            Hd, velocity = target.sample_arrays(t)  # type: ignore[attr-defined]
        else:
            sample = target(t)
            Hd, velocity = sample.pose.homogeneous, np.asarray(sample.velocity, dtype=float)
        frame_terms(arm.H_w1, arm.H_w2, arm.J2, Hd, e_out, J_out)
        return velocity
