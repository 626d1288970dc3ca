"""The constraints above every level of a task stack (docs/constraints.md).

A stack's solution qdot [rad/s] is returned unchanged when it meets every
constraint row (to 1e-12 relative); otherwise its levels are solved again under
the rows by the stack's :class:`~pinodual.control.priority.solvers.ConstrainedSolver`.
When every constraint declares :meth:`~pinodual.Constraint.joint_bounds`, their
bounds are merged and the solver's box form is tried first
(:func:`~pinodual.control.hierarchy.solve_box_hierarchy`); otherwise, or when
it declines, the rows go to its general form
(:func:`~pinodual.control.hierarchy.solve_hierarchy`). Both give the same
answer. The previous step's active bounds are the solver's first guess: that
changes how fast the answer comes, not the answer (the solver certifies the
active set it returns).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from pinodual.control._hierarchy_kernels import bounds_hold, rows_hold
from pinodual.control.constraints.constraint import Constraint, merged_joint_bounds
from pinodual.control.priority.solvers import ConstrainedSolver
from pinodual.kinematics.state import KinematicState

__all__ = ["ConstrainedStep", "constrain"]


class ConstrainedStep(NamedTuple):
    """What :func:`constrain` did to a step's qdot when the rows bound.

    Attributes:
        qdot: The joint velocity [rad/s] meeting every constraint row.
        active: The active bounds to guess first at the next step (None: none).
        relaxed: Whether the solver had to relax rows it could not meet together.

    """

    qdot: NDArray[np.float64]
    active: NDArray[np.int8] | None
    relaxed: bool


def constrain(solver: ConstrainedSolver, takes_bounds: bool,
              constraints: Sequence[Constraint], state: KinematicState,
              qdot: NDArray[np.float64], dt: float, J: NDArray[np.float64],
              r: NDArray[np.float64], offsets: NDArray[np.int64],
              level_slices: Sequence[slice], rcond: float, try_equalities: bool,
              guess: NDArray[np.int8] | None) -> ConstrainedStep | None:
    """None when the equality-only ``qdot`` [rad/s] meets every row, else the constrained one.

    ``J`` and ``r`` are the stack's stacked Jacobians (in world axes, per
    docs/conventions.md) and right-hand sides, ``offsets`` and ``level_slices``
    its levels' rows, ``dt`` [s] the step the rows are computed for,
    ``try_equalities`` whether the solver should try the equality-only optimum
    first and ``guess`` the previous step's active bounds.
    """
    bounds = merged_joint_bounds(constraints, state, dt) if takes_bounds else None
    result = None
    if bounds is not None:
        lb, ub = bounds
        if bounds_hold(lb, ub, qdot):
            return None
        result = solver.solve_bounds(J, r, offsets, lb, ub, rcond, try_equalities,
                                     _first_guess(guess, qdot))
    if result is None:
        rows = [c.rows(state, dt) for c in constraints]
        if bounds is None and all(rows_hold(x.A, x.lower, x.upper, qdot) for x in rows):
            return None
        C = np.vstack([x.A for x in rows])
        lower = np.concatenate([x.lower for x in rows])
        upper = np.concatenate([x.upper for x in rows])
        levels = [(J[sl], r[sl]) for sl in level_slices]
        result = solver.solve(levels, C, lower, upper, rcond, try_equalities,
                              _first_guess(guess, qdot))
    active = result.active if result.active.shape == qdot.shape else None
    return ConstrainedStep(result.qdot, active, bool(result.relaxed))


def _first_guess(guess: NDArray[np.int8] | None, qdot: NDArray[np.float64]) -> NDArray[np.int8]:
    """The previous step's active bounds, or none held (formed only when a row binds)."""
    return guess if guess is not None else np.zeros(qdot.shape[0], np.int8)
