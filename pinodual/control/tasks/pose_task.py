"""Shared machinery of the two pose tasks (relative and arm-A): modes, targets, buffers."""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.control.gains.provider import GainProvider
from pinodual.control.pose_error import orientation_error
from pinodual.control.tasks.targets import TargetLike, as_trajectory
from pinodual.control.tasks.task import Mode, Task, TaskTerms, mode_rows
from pinodual.models.dual_arm import DualArm

__all__ = ["PoseTask"]


class PoseTask(Task):
    """A task on one pose of the dual arm, [translation; rotation] rows.

    Subclasses say which pose (:meth:`actual`), which Jacobian
    (:meth:`full_jacobian`) and which compiled kernel computes both at once
    (:meth:`_kernel`); this class handles the target, the mode rows and buffers.

    Args:
        arm: The dual-arm model.
        target: The desired pose, ``pin.SE3`` or a trajectory, in the task frame.
        gain: Gain provider.
        mode: ``"pose"``, ``"position"`` or ``"orientation"``.
        name: Name in results.
    """

    def __init__(
        self, arm: DualArm, target: TargetLike, gain: GainProvider, mode: Mode, name: str
    ) -> None:
        rows = mode_rows(mode)
        super().__init__(name, rows.stop - rows.start, gain)
        self.arm = arm
        self.mode = mode
        self.rows = rows
        self.target = as_trajectory(target)
        self._e6 = np.empty(6)
        self._J6 = np.zeros((6, arm.nv))
        self._full = mode == "pose"
        self._fast = hasattr(self.target, "sample_arrays")

    @abstractmethod
    def actual(self, q: NDArray[np.float64]) -> pin.SE3:
        """The current pose, in the task frame."""

    @abstractmethod
    def full_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """The 6 x nv Jacobian of the pose, [v; w] in the task frame."""

    @abstractmethod
    def _kernel(self, Hd: NDArray[np.float64], e: NDArray[np.float64],
                J: NDArray[np.float64]) -> None:
        """Write the 6-row error and Jacobian at the arm's current state."""

    def error(self, q: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """``[t* - t; orientation_error(R, R*)]`` rows for this mode [m, rad]."""
        T = self.actual(q)
        Td = self.target(t).pose
        e = np.empty(6)
        e[:3] = Td.translation - T.translation
        e[3:] = orientation_error(T.rotation, Td.rotation)
        return e[self.rows]

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Jacobian rows for this mode, shape (dim, nv)."""
        return self.full_jacobian(q)[self.rows]

    def feedforward(self, t: float) -> NDArray[np.float64]:
        """Target twist in the task frame, rows for this mode."""
        return np.asarray(self.target(t).velocity, dtype=float)[self.rows].copy()

    def _sample(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        target = self.target
        if self._fast:
            return target.sample_arrays(t)  # type: ignore[attr-defined]
        sample = target(t)
        return sample.pose.homogeneous, np.asarray(sample.velocity, dtype=float)

    def terms(self, q: NDArray[np.float64], t: float) -> TaskTerms:
        """Error, Jacobian and feed-forward in one compiled pass (buffers reused)."""
        self.arm.forward(q)
        Hd, velocity = self._sample(t)
        self._kernel(Hd, self._e6, self._J6)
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
        self.arm.forward(q)
        Hd, velocity = self._sample(t)
        self._kernel(Hd, e_out, J_out)
        return velocity
