"""Joint speed limits on a task stack's solution, by priority (docs/adaptive.md).

A provider that sets :attr:`~pinodual.GainProvider.limits_joint_speed` asks its
stack to keep every joint speed within the model's velocity limits;
:func:`limit_speed` does so by scaling the levels' feed-forward and commands,
highest priority first, and tells the providers through
:meth:`~pinodual.GainProvider.command_scaled`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from pinodual.control.planner import StackItem

__all__ = ["limit_speed"]


def limit_speed(qdot: NDArray[np.float64], velocity_limit: NDArray[np.float64],
                r: NDArray[np.float64], items: Sequence[StackItem],
                level_slices: Sequence[slice], task_level: Sequence[int],
                solve: Callable[[NDArray[np.float64], int], NDArray[np.float64]]
                ) -> NDArray[np.float64]:
    """Scale the levels' right-hand sides ``r``, by priority, into the joint speed limits.

    ``qdot`` [rad/s] is the stack's solution for ``r``, ``velocity_limit`` the model's
    (rad/s; non-finite or non-positive: none), ``items`` the stack's tasks with their
    rows, ``level_slices`` each level's rows, ``task_level`` each task's level and
    ``solve(r, levels)`` the solution of the stack cut after its first ``levels``
    levels for the right-hand sides ``r`` (a new array).

    The solution is linear in the right-hand sides, so qdot is a sum of parts,
    in priority order: for each level k, its feed-forward's and its commands'
    own motion (the stack cut after level k, with only level k's rows), then
    what the levels below k do to hold their tasks against that motion (the
    whole stack with only level k's rows, minus the own motion; zero with the
    paper's projection). When qdot exceeds the model's velocity limits, each
    part in this order is scaled by the largest factor in [0, 1] that keeps
    every joint within them given the parts before it, so a lower level is
    slowed down before a higher one. Every part of level k lies in the null
    space of the levels above k, so the priorities hold: J_1 qdot is level
    1's scaled right-hand side. The tasks' commands are scaled by their
    level's command factor and their providers told through
    ``command_scaled``.

    Returns qdot itself when it is within the limits, else the scaled solution.
    """
    lim = np.where(np.isfinite(velocity_limit) & (velocity_limit > 0.0), velocity_limit,
                   np.inf) * (1.0 - 1e-9)
    if np.all(np.abs(qdot) <= lim):
        return qdot
    r_ff = np.empty_like(r)
    row = 0
    for _task, _e, _J, xd, _rows, sw, _u in items:
        r_ff[row:row + xd.size] = xd * sw if sw else xd
        row += xd.size
    r_fb = r - r_ff
    base = np.zeros_like(qdot)

    def fit(part: NDArray[np.float64]) -> float:
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(part > 0.0, (lim - base) / part,
                            np.where(part < 0.0, (-lim - base) / part, np.inf))
        return float(min(1.0, max(0.0, float(np.min(room)))))

    scales = []
    levels = len(level_slices)
    last = levels - 1
    for k, sl in enumerate(level_slices):
        factors = []
        hold = np.zeros_like(qdot)
        for src in (r_ff, r_fb):
            r_sel = np.zeros_like(r)
            r_sel[sl] = src[sl]
            own = solve(r_sel, k + 1)
            s = fit(own)
            base = base + s * own
            factors.append(s)
            if k < last:
                hold += s * (solve(r_sel, levels) - own)
        if k < last:
            base = base + fit(hold) * hold
        scales.append(factors[1])
    for (task, _e, _J, _xd, _r, _sw, u), k in zip(items, task_level, strict=True):
        if scales[k] < 1.0:
            u *= scales[k]
            task.gain.command_scaled(scales[k])
    return base
