"""The primary coordination task: pose of frame {3} relative to frame {2}."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pinodual.gains.provider import GainProvider
from pinodual.model import DualArm
from pinodual.pose_error import orientation_error
from pinodual.tasks.targets import TargetLike, as_trajectory
from pinodual.tasks.task import Mode, Task, mode_rows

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
