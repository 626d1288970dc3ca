"""The primary coordination task: pose of frame {3} relative to frame {2}."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pinodual._kernels import relative_terms
from pinodual.gains.provider import GainProvider
from pinodual.model import DualArm
from pinodual.pose_error import orientation_error
from pinodual.tasks.targets import TargetLike, as_trajectory
from pinodual.tasks.task import Mode, Task, TaskTerms, mode_rows

__all__ = ["RelativePoseTask"]


class RelativePoseTask(Task):
    """Relative pose T_23 of arm B's end effector in arm A's end-effector frame.

    Error (in frame {2}): ``e_R = [t*_23 - t_23; orientation_error(R_23, R*_23)]``.
    Jacobian: the relative Jacobian J_R of eq. (2) (twist of {3} relative to {2},
    in {2}). Feed-forward: the target's velocity ``[d/dt t*_23; w*_23]`` in {2}.

    Args:
        arm: The dual-arm model.
        target: T*_23, a ``pin.SE3`` (constant) or a trajectory (see
            :mod:`pinodual.tasks.targets`), expressed in frame {2}.
        gain: Gain provider (:class:`~pinodual.FixedGain`, :class:`~pinodual.NIPID` ...).
        mode: ``"pose"`` (6 rows), ``"position"`` (3) or ``"orientation"`` (3).
        name: Name in results.

    """

    def __init__(
        self,
        arm: DualArm,
        target: TargetLike,
        gain: GainProvider,
        mode: Mode = "pose",
        name: str = "R",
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
        """e_R in frame {2} [m, rad]."""
        T = self.arm.relative_placement(q)
        Td = self.target(t).pose
        e = self._e
        e[:3] = Td.translation - T.translation
        e[3:] = orientation_error(T.rotation, Td.rotation)
        return e[self.rows].copy()

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_R rows for this mode, shape (dim, nv)."""
        return self.arm.relative_jacobian(q)[self.rows]

    def feedforward(self, t: float) -> NDArray[np.float64]:
        """Target twist [d/dt t*_23; w*_23] in {2} for this mode."""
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
        relative_terms(
            arm.H_w2, arm.H_w3, arm.J2, arm.J3, Hd, self._e6, self._J6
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
        relative_terms(arm.H_w2, arm.H_w3, arm.J2, arm.J3, Hd, e_out, J_out)
        return velocity
