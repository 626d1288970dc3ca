"""Checks for users' own tasks: is a task's Jacobian the derivative it claims to be.

:func:`check_task_jacobian` compares ``J @ v`` with a central finite
difference of :meth:`Task.displacement` along configuration-space directions
v, taken on the manifold (``pin.integrate``), at a configuration q::

    fd = displacement(state(q - eps v), state(q + eps v)) / (2 eps)

For a task whose error is a difference on its task quantity,
``displacement`` is the change of minus the error, so the check says
``d/dt e = -J qdot`` (at a fixed target). Run it on a new task at a few random
configurations before handing the task to a stack::

    report = pinodual.testing.check_task_jacobian(task, q)
    assert report.ok, report

The built-in tasks pass it in pinodual's own tests in every mode and error type.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import finite_float
from pinodual.control.state import KinematicState
from pinodual.control.tasks.task import Task

__all__ = ["JacobianCheck", "check_task_jacobian"]


@dataclass(frozen=True)
class JacobianCheck:
    """Outcome of :func:`check_task_jacobian`.

    Attributes:
        task: The task's name.
        max_error: Largest ``|J v - fd|`` over the directions tried [task units].
        scale: Largest ``|J v|`` over those directions (for a relative reading).
        tolerance: The absolute bound the check used.
        directions: How many directions were tried.

    """

    task: str
    max_error: float
    scale: float
    tolerance: float
    directions: int

    @property
    def ok(self) -> bool:
        """True when ``max_error <= tolerance``."""
        return self.max_error <= self.tolerance

    def __str__(self) -> str:
        verdict = "ok" if self.ok else "MISMATCH"
        return (f"task '{self.task}': Jacobian vs finite differences {verdict}: max error "
                f"{self.max_error:.3g} (|J v| up to {self.scale:.3g}, tolerance "
                f"{self.tolerance:.3g}, {self.directions} directions)")


def check_task_jacobian(
    task: Task,
    q: NDArray[np.float64],
    *,
    t: float = 0.0,
    eps: float = 1e-6,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    directions: int | None = None,
    seed: int = 0,
) -> JacobianCheck:
    """Compare a task's Jacobian at ``q`` with finite differences on the manifold.

    Args:
        task: The task (built-in or a user's).
        q: Configuration [rad], shape (nq,).
        t: Time [s] at which the target is sampled (fixed during the check).
        eps: Half step of the central difference, along unit directions.
        rtol: Relative tolerance, applied to the largest ``|J v|``.
        atol: Absolute tolerance [task units].
        directions: Random unit directions to try besides the nv coordinate
            axes; default nv.
        seed: Seed of the random directions.

    Returns:
        A :class:`JacobianCheck`; its ``ok`` is the verdict.

    """
    eps = finite_float(eps, "eps", lo=0.0, lo_open=True)
    model = task.arm.model
    frames = task.frames
    state = KinematicState(model, frames, q)
    J = np.asarray(task.jacobian(state, t), dtype=float)
    rng = np.random.default_rng(seed)
    nv = model.nv
    extra = rng.normal(size=(nv if directions is None else directions, nv))
    dirs = np.vstack([np.eye(nv), extra / np.linalg.norm(extra, axis=1, keepdims=True)])
    minus = KinematicState(model, frames)
    plus = KinematicState(model, frames)
    worst, scale = 0.0, 0.0
    q0 = state.q.copy()
    for v in dirs:
        minus.update(pin.integrate(model, q0, -eps * v))
        plus.update(pin.integrate(model, q0, eps * v))
        fd = np.asarray(task.displacement(minus, plus, t), dtype=float) / (2.0 * eps)
        Jv = J @ v
        worst = max(worst, float(np.max(np.abs(Jv - fd))))
        scale = max(scale, float(np.max(np.abs(Jv))))
    return JacobianCheck(task.name, worst, scale, atol + rtol * scale, len(dirs))
