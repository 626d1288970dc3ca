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

The check reads the Jacobian the stack uses (:meth:`Task.terms_into`) and
also verifies that :meth:`Task.error` and :meth:`Task.jacobian` agree with it,
so a subclass that overrides one path but not the other is caught; any
non-finite number fails it. The built-in tasks pass it in pinodual's own tests
in every mode and error type.

Limits: finite differences need a smooth error. The log map is not smooth
across its branch at pi, so a log-error task within about 0.03 rad of a half
turn from its target can fail with a correct Jacobian; move q away from there.
The feed-forward is not checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import finite_float, integer, require_type
from pinodual.control.tasks.task import Task
from pinodual.exceptions import DimensionError, DimensionTypeError, OptionError, PinodualError
from pinodual.kinematics.state import KinematicState

__all__ = ["MAX_DIRECTIONS", "JacobianCheck", "check_task_jacobian"]

MAX_DIRECTIONS = 10_000
"""Most random directions :func:`check_task_jacobian` tries (checked before allocating)."""


@dataclass(frozen=True)
class JacobianCheck:
    """Outcome of :func:`check_task_jacobian`.

    Attributes:
        task: The task's name.
        max_error: Largest ``|J v - fd|`` over the directions tried [task units]
            (infinite when a number was not finite).
        scale: Largest ``|J v|`` over those directions (for a relative reading).
        tolerance: The absolute bound the check used.
        directions: How many directions were tried.
        consistent: Whether ``error()``/``jacobian()`` equal what ``terms_into``
            writes (the stack's path), to 1e-12 relative.

    """

    task: str
    max_error: float
    scale: float
    tolerance: float
    directions: int
    consistent: bool = True

    @property
    def ok(self) -> bool:
        """True when the paths agree and ``max_error <= tolerance`` (all finite)."""
        return self.consistent and math.isfinite(self.max_error) and (
            self.max_error <= self.tolerance)

    def __str__(self) -> str:
        verdict = "ok" if self.ok else "MISMATCH"
        paths = "" if self.consistent else (
            "; error()/jacobian() differ from terms_into(), the stack's path")
        return (f"task '{self.task}': Jacobian vs finite differences {verdict}: max error "
                f"{self.max_error:.3g} (|J v| up to {self.scale:.3g}, tolerance "
                f"{self.tolerance:.3g}, {self.directions} directions){paths}")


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
            axes, 0 to :data:`MAX_DIRECTIONS`; default nv.
        seed: Seed of the random directions.

    Raises:
        ArgumentTypeError: ``task`` is not a :class:`Task`.
        OptionError: A bad option (``directions`` above :data:`MAX_DIRECTIONS` included).
        DimensionError: ``q`` is not nq finite numbers, or a term of the task
            (error, Jacobian, displacement) is not an array of numbers of its
            shape. Errors the task raises itself propagate as it raises them.

    Returns:
        A :class:`JacobianCheck`; its ``ok`` is the verdict.

    """
    require_type(task, "task", Task, "a pinodual Task")
    eps = finite_float(eps, "eps", lo=0.0, lo_open=True)
    rtol = finite_float(rtol, "rtol", lo=0.0)
    atol = finite_float(atol, "atol", lo=0.0)
    t = finite_float(t, "t", unit="s")
    seed = integer(seed, "seed", lo=0)
    model = task.arm.model
    nv = model.nv
    n_extra = nv if directions is None else integer(directions, "directions", lo=0)
    if n_extra > MAX_DIRECTIONS:
        raise OptionError(f"directions must be at most {MAX_DIRECTIONS} (MAX_DIRECTIONS), "
                          f"got {n_extra}")
    frames = task.frames
    state = KinematicState(model, frames, task.arm.check_q(q))
    e = np.empty(task.dim)
    J = np.empty((task.dim, nv))
    xd = np.empty(task.dim)
    try:
        task.terms_into(state, t, e, J, xd)
    except PinodualError:
        raise
    except (TypeError, ValueError) as exc:  # the default terms_into copying non-numbers
        raise DimensionTypeError(f"task '{task.name}': terms_into could not write its terms "
                                 f"as numbers ({type(exc).__name__})") from exc
    consistent = _close(_numbers(task.jacobian(state, t), task, "jacobian()"), J) and _close(
        _numbers(task.error(state, t), task, "error()"), e)
    rng = np.random.default_rng(seed)
    extra = rng.normal(size=(n_extra, nv))
    dirs = np.vstack([np.eye(nv), extra / np.linalg.norm(extra, axis=1, keepdims=True)])
    minus = KinematicState(model, frames)
    plus = KinematicState(model, frames)
    worst, scale = 0.0, 0.0
    q0 = state.q.copy()
    if not np.isfinite(J).all():  # one non-finite entry: nothing to compare
        return JacobianCheck(task.name, math.inf, math.inf, math.inf, 0, consistent)
    for v in dirs:
        minus.update(pin.integrate(model, q0, -eps * v))
        plus.update(pin.integrate(model, q0, eps * v))
        fd = _numbers(task.displacement(minus, plus, t), task, "displacement()") / (2.0 * eps)
        if fd.shape != (task.dim,):
            raise DimensionError(f"task '{task.name}': displacement() has shape {fd.shape}, "
                                 f"expected ({task.dim},)")
        Jv = J @ v
        gap = np.abs(Jv - fd)
        worst = max(worst, float(np.max(gap)) if np.isfinite(gap).all() else math.inf)
        scale = max(scale, float(np.max(np.abs(Jv))) if np.isfinite(Jv).all() else math.inf)
    return JacobianCheck(task.name, worst, scale, atol + rtol * scale, len(dirs), consistent)


def _numbers(value: Any, task: Task, what: str) -> NDArray[np.float64]:
    """A task's returned term as a float array; DimensionTypeError naming the task if not."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise DimensionTypeError(f"task '{task.name}': {what} did not return numbers "
                                 f"(got {type(value).__name__})") from None


def _close(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    return a.shape == b.shape and bool(np.isfinite(a).all()) and bool(
        np.allclose(a, b, rtol=1e-12, atol=1e-12 * (1.0 + float(np.abs(b).max(initial=0.0)))))
