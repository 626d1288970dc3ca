"""Joint position limits as a discrete-time velocity damper on qdot.

For joint j with range [lower_j, upper_j] [rad] (or [m]), margin s_j [rad] and
rate g in (0, 1] (``rate``), at configuration q and step dt [s]::

    min(0, g (lower_j + s_j - q_j) / dt) <= qdot_j <= max(0, g (upper_j - s_j - q_j) / dt)

In one step of the kinematic integrator (``q + qdot dt``) the joint covers at
most the fraction g of its distance to the margin band, so it approaches
``lower_j + s_j`` geometrically (the distance shrinks by at least (1 - g) per
step) and never crosses it, hence never crosses ``lower_j``. The ``min(0, .)``
keeps qdot = 0 feasible when q starts inside the band: the joint may then stay
or leave the band, never go deeper. This is the velocity damper of Faverjon and
Tournassoud (ICRA 1987) in the discrete form of Kanoun et al. (T-RO 2011) with
the influence distance equal to the margin band and xi = g s / dt.

The margin is ``min(margin, 0.1 (upper_j - lower_j))`` per joint; joints with an
infinite range get no row.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pinodual._deprecation import deprecated, keyword_options
from pinodual._validate import finite_float
from pinodual.control.constraints.constraint import (
    Constraint,
    ConstraintRows,
    check_step,
    require_arm,
    vector,
)
from pinodual.kinematics.state import KinematicState
from pinodual.models.dual_arm import DualArm

__all__ = ["JointPositionLimits"]


@njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def _damper_bounds(q: NDArray[np.float64], idx: NDArray[np.int64], lower: NDArray[np.float64],
                   upper: NDArray[np.float64], margins: NDArray[np.float64], g: float
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per joint idx[k]: ``min(0, g (lower + margin - q))`` and ``max(0, g (upper - margin - q))``.

    The operations of NumPy's ``np.minimum(0.0, g * (lower + margins - q))`` in its
    order, joint by joint (one compiled call instead of eight array operations).
    """
    n = idx.shape[0]
    lo = np.empty(n)
    hi = np.empty(n)
    for k in range(n):
        i = idx[k]
        a = g * ((lower[i] + margins[k]) - q[i])
        b = g * ((upper[i] - margins[k]) - q[i])
        lo[k] = np.minimum(0.0, a)
        hi[k] = np.maximum(0.0, b)
    return lo, hi


@njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def _damper_joint_bounds(q: NDArray[np.float64], idx: NDArray[np.int64],
                         lower: NDArray[np.float64], upper: NDArray[np.float64],
                         margins: NDArray[np.float64], g: float, nv: int
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_damper_bounds` spread over all ``nv`` joints (``-inf``/``inf`` elsewhere)."""
    lo, hi = _damper_bounds(q, idx, lower, upper, margins, g)
    lb = np.full(nv, -np.inf)
    ub = np.full(nv, np.inf)
    for k in range(idx.shape[0]):
        lb[idx[k]] = lo[k]
        ub[idx[k]] = hi[k]
    return lb, ub


class JointPositionLimits(Constraint):
    """Keep every joint inside its position range with a margin (see the module docstring).

    Args:
        arm: The robot (its model's ``lowerPositionLimit``/``upperPositionLimit``).
        margin: Distance kept from each bound [rad], in [0, 0.5]; per joint at most
            a tenth of the joint's range. Default 0.05.
        rate: Fraction of the distance to the margin band one step may cover, in
            (0, 1] (the keyword used to be ``gain=``, which still works with a
            DeprecationWarning).
        name: Name in the stack.

    The options are keyword-only; the former positional calls (``margin, gain,
    name``) still bind as they did, with a DeprecationWarning.

    Attributes:
        lower, upper: The model's position limits, shape (nq,) [rad].
        margin_value: The margin asked for [rad].
        margins: Per joint with a finite range, the margin used [rad].
        rate: The damper's rate (``gain`` is its deprecated name).

    Raises:
        ArgumentTypeError: ``arm`` is not a :class:`DualArm`.
        OptionError: A bad margin or rate.

    """

    unit = "rad"

    @keyword_options("margin", "gain", "name", renamed={"gain": "rate"})
    def __init__(self, arm: DualArm, *, margin: float = 0.05, rate: float = 0.5,
                 name: str = "joint-position") -> None:
        self.arm = require_arm(arm)
        self.name = str(name)
        self.margin_value = finite_float(margin, "margin", lo=0.0, hi=0.5, unit="rad")
        self.rate = finite_float(rate, "rate", lo=0.0, lo_open=True, hi=1.0)
        model = arm.model
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        finite = np.isfinite(self.lower) & np.isfinite(self.upper) & (self.upper > self.lower)
        self._idx = np.flatnonzero(finite)
        span = self.upper[self._idx] - self.lower[self._idx]
        self.margins = np.minimum(self.margin_value, 0.1 * span)
        nv = int(model.nv)
        self._A = np.eye(nv)[self._idx]
        self._A.setflags(write=False)

    @property
    def gain(self) -> float:
        """Deprecated name of :attr:`rate`."""
        deprecated("JointPositionLimits.gain is deprecated; use JointPositionLimits.rate")
        return self.rate

    def rows(self, state: KinematicState, dt: float) -> ConstraintRows:
        """Box rows on the joints with a finite range at ``state.q``."""
        check_step(self, state, dt)
        lo, hi = _damper_bounds(state.q, self._idx, self.lower, self.upper, self.margins,
                                self.rate / dt)
        return ConstraintRows(self._A, lo, hi)

    def joint_bounds(self, state: KinematicState, dt: float
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`rows` as per-joint bounds [rad/s] (``-inf``/``inf`` without a finite range)."""
        check_step(self, state, dt)
        return _damper_joint_bounds(state.q, self._idx, self.lower, self.upper, self.margins,
                                    self.rate / dt, self._A.shape[1])

    def margin(self, q: NDArray[np.float64], qdot: NDArray[np.float64]) -> float:
        """Smallest distance of a joint to its position bound [rad] (< 0: outside its range)."""
        qi = vector(q, self.lower.shape[0], "q")[self._idx]
        if qi.size == 0:
            return float("inf")
        return float(min(np.min(qi - self.lower[self._idx]),
                         np.min(self.upper[self._idx] - qi)))
