"""Strict-priority task stack: eqs. (4) and (9), generalised to any number of levels.

For levels k = 1..n with Jacobian J_k, feed-forward xdot_k, command
u_k = gain_k(e_k, dt) and r_k = xdot_k + u_k, and N_k the exact projector onto
the null space of the stacked Jacobians [J_1; ...; J_k] (N_0 = I):

``projection="paper"`` (eq. 4/9, applied recursively)::

    qdot = J_1^+ r_1 + N_1 J_2^+ r_2 + N_2 J_3^+ r_3 + ...

``projection="siciliano"`` (Siciliano-Slotine)::

    qdot_1 = J_1^+ r_1
    qdot_k = qdot_{k-1} + (J_k N_{k-1})^+ (r_k - J_k qdot_{k-1})

Both keep strict priority: with damping 0, a lower level never changes
``J_i qdot`` of a level i above it. The Siciliano-Slotine form subtracts what the
higher levels already do to task k, so a lower task compatible with the
higher ones is achieved exactly; the paper's form does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import DimensionError, GainError
from pinodual.linalg import DEFAULT_RCOND, pseudo_inverse
from pinodual.tasks.task import Task

__all__ = ["PROJECTIONS", "Projection", "TaskStack"]

Projection = Literal["paper", "siciliano"]
PROJECTIONS: tuple[Projection, ...] = ("paper", "siciliano")


class TaskStack:
    """Tasks in strict priority order (first = highest).

    Args:
        tasks: The tasks, highest priority first; at least one. Names must be unique.
        projection: ``"paper"`` or ``"siciliano"`` (see the module docstring).
        damping: Damping of the pseudo-inverses (0: exact SVD pseudo-inverse).
        rcond: Relative singular-value threshold of the rank decision.

    Attributes:
        errors: Per level, the error of the last :meth:`velocity` call.
        commands: Per level, the command u of the last call.

    Raises:
        DimensionError: No tasks, repeated names, or an unknown projection.
        GainError: Negative or non-finite damping.

    """

    def __init__(
        self,
        tasks: Sequence[Task],
        projection: Projection = "paper",
        damping: float = 0.0,
        rcond: float = DEFAULT_RCOND,
    ) -> None:
        if len(tasks) == 0:
            raise DimensionError("a task stack needs at least one task")
        names = [t.name for t in tasks]
        if len(set(names)) != len(names):
            raise DimensionError(f"task names must be unique, got {names}")
        if projection not in PROJECTIONS:
            raise DimensionError(
                f"projection must be one of {', '.join(PROJECTIONS)}, got {projection!r}"
            )
        if not np.isfinite(damping) or damping < 0:
            raise GainError(f"damping must be finite and >= 0, got {damping!r}")
        self.tasks = list(tasks)
        self.projection = projection
        self.damping = float(damping)
        self.rcond = float(rcond)
        self.errors: list[NDArray[np.float64]] = [np.zeros(t.dim) for t in self.tasks]
        self.commands: list[NDArray[np.float64]] = [np.zeros(t.dim) for t in self.tasks]

    def reset(self) -> None:
        """Reset every task (and its gain provider)."""
        for task in self.tasks:
            task.reset()

    def velocity(self, q: NDArray[np.float64], t: float, dt: float) -> NDArray[np.float64]:
        """Joint velocity qdot [rad/s] at configuration ``q`` and time ``t`` [s].

        Calls every task's gain provider once (stateful providers advance by one
        step of ``dt`` [s]).
        """
        qdot: NDArray[np.float64] | None = None
        N: NDArray[np.float64] | None = None
        last = len(self.tasks) - 1
        for k, task in enumerate(self.tasks):
            e = task.error(q, t)
            J = task.jacobian(q)
            if qdot is None:
                qdot = np.zeros(J.shape[1])
            r = task.feedforward(t) + task.gain(e, dt)
            self.errors[k] = e
            self.commands[k] = r - task.feedforward(t)
            if self.projection == "paper":
                pi = pseudo_inverse(J, self.damping, self.rcond)
                step = pi.pinv @ r
                qdot += step if N is None else N @ step
                if k < last:
                    if N is None:
                        N = np.eye(J.shape[1]) - pi.row_basis.T @ pi.row_basis
                    else:
                        basis = pseudo_inverse(J @ N, 0.0, self.rcond).row_basis
                        N = N - basis.T @ basis
            else:
                JN = J if N is None else J @ N
                pi = pseudo_inverse(JN, self.damping, self.rcond)
                qdot += pi.pinv @ (r - J @ qdot)
                if k < last:
                    base = np.eye(J.shape[1]) if N is None else N
                    N = base - pi.row_basis.T @ pi.row_basis
        assert qdot is not None
        return qdot

    def __repr__(self) -> str:
        return (
            f"TaskStack({[t.name for t in self.tasks]}, projection={self.projection!r}, "
            f"damping={self.damping})"
        )
