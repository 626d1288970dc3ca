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

from pinodual.control._kernels import stack_solve
from pinodual.control.linalg import DEFAULT_RCOND, pseudo_inverse
from pinodual.control.tasks.task import Task
from pinodual.exceptions import DimensionError, GainError

__all__ = ["PROJECTIONS", "SOLVERS", "Projection", "Solver", "TaskStack"]

Projection = Literal["paper", "siciliano"]
PROJECTIONS: tuple[Projection, ...] = ("paper", "siciliano")
Solver = Literal["fast", "svd"]
SOLVERS: tuple[Solver, ...] = ("fast", "svd")


class TaskStack:
    """Tasks in strict priority order (first = highest).

    Args:
        tasks: The tasks, highest priority first; at least one. Names must be unique.
        projection: ``"paper"`` or ``"siciliano"`` (see the module docstring).
        damping: Damping of the pseudo-inverses (0: exact SVD pseudo-inverse).
        rcond: Relative singular-value threshold of the rank decision.
        solver: ``"fast"`` (default): compiled Gram-Schmidt solution of the same
            equations, falling back to the SVD whenever a (projected) Jacobian has
            an infinity-norm condition number above 1e6; ``"svd"``: always the
            rank-revealing SVD of :mod:`pinodual.control.linalg`. Both give the same qdot
            to rounding error (tested to 1e-12).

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
        solver: Solver = "fast",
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
        if solver not in SOLVERS:
            raise DimensionError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
        if not np.isfinite(damping) or damping < 0:
            raise GainError(f"damping must be finite and >= 0, got {damping!r}")
        self.tasks = list(tasks)
        self.projection = projection
        self.damping = float(damping)
        self.rcond = float(rcond)
        self.solver = solver
        self.errors: list[NDArray[np.float64]] = [np.zeros(t.dim) for t in self.tasks]
        self.commands: list[NDArray[np.float64]] = [np.zeros(t.dim) for t in self.tasks]
        self.fallbacks = 0
        self._offsets = np.cumsum([0] + [t.dim for t in self.tasks]).astype(np.int64)
        self._J: NDArray[np.float64] | None = None
        self._r = np.zeros(int(self._offsets[-1]))
        self._slices = [
            slice(int(a), int(b))
            for a, b in zip(self._offsets[:-1], self._offsets[1:], strict=True)
        ]
        self._levels: list[tuple[Task, slice, NDArray[np.float64], NDArray[np.float64],
                                 NDArray[np.float64], bool, bool]] = []
        self._siciliano = projection == "siciliano"

    def reset(self) -> None:
        """Reset every task (and its gain provider)."""
        for task in self.tasks:
            task.reset()

    def velocity(self, q: NDArray[np.float64], t: float, dt: float) -> NDArray[np.float64]:
        """Joint velocity qdot [rad/s] at configuration ``q`` and time ``t`` [s].

        Calls every task's gain provider once (stateful providers advance by one
        step of ``dt`` [s]). ``errors`` and ``commands`` then hold this step's
        values (buffers that the next call may overwrite).
        """
        J_all = self._J
        if J_all is None:
            J_all = self._allocate(q, t)
        errors, commands = self.errors, self.commands
        k = 0
        for task, sl, r, J_rows, e_buf, direct, fused in self._levels:
            xd = task.terms_into(q, t, J_rows, e_buf) if direct else None  # type: ignore[attr-defined]
            if xd is None:
                e, J, xd = task.terms(q, t)
                J_all[sl] = J
            else:
                e = e_buf
            if fused:
                u = task.gain.command_into(e, dt, xd, r)  # type: ignore[attr-defined]
            else:
                u = task.gain(e, dt)
                np.add(xd, u, out=r)
            errors[k] = e
            commands[k] = u
            k += 1
        r_all = self._r
        assert J_all is not None  # a stack has at least one task
        if self.solver == "fast":
            solved = stack_solve(J_all, r_all, self._offsets, self._siciliano,
                                 self.damping, self._qdot, self._Qa)
            if solved == len(self.tasks):
                return self._qdot.copy()
            self.fallbacks += 1
        return self._solve_svd(J_all, r_all)

    def _allocate(self, q: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """Size the work arrays from the first task's Jacobian."""
        nv = self.tasks[0].terms(q, t).jacobian.shape[1]
        J_all = self._J = np.zeros((self._r.shape[0], nv))
        self._Qa = np.zeros((nv, nv))
        self._qdot = np.zeros(nv)
        self._levels = [
            (task, sl, self._r[sl], J_all[sl], np.zeros(task.dim),
             hasattr(task, "terms_into"), hasattr(task.gain, "command_into"))
            for task, sl in zip(self.tasks, self._slices, strict=True)
        ]
        return J_all

    def _solve_svd(
        self, J_all: NDArray[np.float64], r_all: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The specification of :meth:`velocity`: rank-revealing SVD at every level."""
        n = J_all.shape[1]
        qdot = np.zeros(n)
        N: NDArray[np.float64] | None = None
        last = len(self.tasks) - 1
        for k, sl in enumerate(self._slices):
            J = J_all[sl]
            r = r_all[sl]
            if self.projection == "paper":
                pi = pseudo_inverse(J, self.damping, self.rcond)
                step = pi.pinv @ r
                qdot += step if N is None else N @ step
                if k < last:
                    if N is None:
                        N = np.eye(n) - pi.row_basis.T @ pi.row_basis
                    else:
                        basis = pseudo_inverse(J @ N, 0.0, self.rcond).row_basis
                        N = N - basis.T @ basis
            else:
                JN = J if N is None else J @ N
                pi = pseudo_inverse(JN, self.damping, self.rcond)
                qdot += pi.pinv @ (r - J @ qdot)
                if k < last:
                    base = np.eye(n) if N is None else N
                    N = base - pi.row_basis.T @ pi.row_basis
        return qdot

    def __repr__(self) -> str:
        return (
            f"TaskStack({[t.name for t in self.tasks]}, projection={self.projection!r}, "
            f"damping={self.damping})"
        )
