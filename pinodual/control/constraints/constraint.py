"""The constraint interface: linear rows ``lower <= A qdot <= upper`` on the joint velocity.

A :class:`Constraint` turns the kinematic state of one control step into rows
on qdot [rad/s] that the hierarchical solver (:mod:`pinodual.control.hierarchy`)
keeps above every task level. Every concrete constraint declares the frames it
reads from the :class:`~pinodual.kinematics.state.KinematicState` (``frames``; the
stack adds them to its state) and reports how far a configuration is from
violating it (:meth:`Constraint.margin`, for the run metrics).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from pinodual._validate import require_type, shown
from pinodual.exceptions import (
    ArgumentTypeError,
    DimensionError,
    DimensionTypeError,
    ModelError,
    OptionError,
)
from pinodual.kinematics.state import KinematicState
from pinodual.models.dual_arm import DualArm

__all__ = ["Constraint", "ConstraintRows", "check_step", "merged_joint_bounds", "vector"]


class ConstraintRows(NamedTuple):
    """Rows of one constraint at one step: ``lower <= A @ qdot <= upper``.

    Attributes:
        A: Shape (m, nv); m may be 0 (nothing to constrain at this step).
        lower: Shape (m,), ``-inf`` where unbounded below.
        upper: Shape (m,), ``inf`` where unbounded above.

    """

    A: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]


class Constraint(ABC):
    """A hard constraint on the joint velocity qdot [rad/s].

    Attributes:
        name: Unique name in a stack (used in logs and metrics).
        arm: The :class:`DualArm` it constrains.
        frames: Frames it reads from the kinematic state (may be empty).
        unit: Unit of :meth:`margin` (``"rad"``, ``"rad/s"``, ``"m"``).

    """

    name: str
    arm: DualArm
    frames: tuple[str, ...] = ()
    unit: str = ""

    @abstractmethod
    def rows(self, state: KinematicState, dt: float) -> ConstraintRows:
        """The rows at the state's configuration ``state.q`` for a step of ``dt`` [s]."""

    @abstractmethod
    def margin(self, q: NDArray[np.float64], qdot: NDArray[np.float64]) -> float:
        """How far (q, qdot) is from the constraint's limit, in :attr:`unit` (< 0: violated)."""

    def joint_bounds(self, state: KinematicState, dt: float
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The same constraint as bounds ``lower <= qdot <= upper`` per joint, if it is one.

        A declared fast path: a constraint whose rows are all bounds on single
        joints may return ``(lower, upper)``, each of shape (nv,) [rad/s], with
        ``-inf``/``inf`` for joints it does not bound, equal to what :meth:`rows`
        states. When every constraint of a stack returns bounds, the stack merges
        them and solves without forming rows
        (:func:`pinodual.control.hierarchy.solve_box_hierarchy`). The default,
        ``None``, means "use :meth:`rows`".
        """
        return None

    def active(self, state: KinematicState, qdot: NDArray[np.float64], dt: float,
               tol: float = 1e-9) -> NDArray[np.bool_]:
        """Per row of :meth:`rows`, whether ``qdot`` [rad/s] is on a bound (within ``tol``)."""
        A, lower, upper = self.rows(state, dt)
        Ax = A @ qdot
        return np.asarray((np.abs(Ax - lower) <= tol * (1.0 + np.abs(lower)))
                          | (np.abs(Ax - upper) <= tol * (1.0 + np.abs(upper))))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


def require_arm(arm: Any) -> DualArm:
    """``arm`` if it is a :class:`DualArm`; ArgumentTypeError otherwise."""
    require_type(arm, "arm", DualArm, "a DualArm")
    return arm


def check_step(constraint: Constraint, state: Any, dt: Any) -> None:
    """Raise unless ``state`` is a kinematic state of the constraint's model and dt > 0 [s].

    Raises:
        ArgumentTypeError: ``state`` is not a :class:`KinematicState`.
        ModelError: The state is of another model than the constraint's arm.
        OptionError: ``dt`` is not a finite number > 0.

    """
    if getattr(state, "model", None) is not constraint.arm.model:
        if not isinstance(state, KinematicState):
            raise ArgumentTypeError(f"constraint '{constraint.name}': state must be a "
                                    f"KinematicState, got {type(state).__name__}")
        raise ModelError(f"constraint '{constraint.name}': the state is of another model "
                         "than its arm's")
    try:
        ok = 0.0 < dt < math.inf
    except TypeError:
        ok = False
    if not ok:
        raise OptionError(f"constraint '{constraint.name}': dt must be a finite number > 0 [s], "
                          f"got {shown(dt)}")


def vector(values: Any, n: int, name: str) -> NDArray[np.float64]:
    """``values`` as a float array of shape (n,) (non-finite entries kept); DimensionError else."""
    if type(values) is np.ndarray and values.dtype == np.float64:
        v = values
    else:
        try:
            v = np.asarray(values, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise DimensionTypeError(f"{name} must be {n} numbers, got {shown(values)}"
                                     ) from None
    if v.shape != (n,):
        raise DimensionError(f"{name} must have shape ({n},), got {v.shape}")
    return v


def merged_joint_bounds(constraints: Sequence[Constraint], state: KinematicState, dt: float
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """The intersection of every constraint's :meth:`~Constraint.joint_bounds` [rad/s].

    ``None`` as soon as one constraint has no bounds form (its rows are needed).
    """
    lower: NDArray[np.float64] | None = None
    upper: NDArray[np.float64] | None = None
    for c in constraints:
        b = c.joint_bounds(state, dt)
        if b is None:
            return None
        if lower is None or upper is None:
            lower, upper = np.array(b[0], dtype=float), np.array(b[1], dtype=float)
        else:
            np.maximum(lower, b[0], out=lower)
            np.minimum(upper, b[1], out=upper)
    if lower is None or upper is None:
        return None
    return lower, upper
