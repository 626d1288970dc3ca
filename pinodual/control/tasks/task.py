"""The task interface: an error, its Jacobian, a feed-forward velocity and a gain.

A task of dimension m on a model with nv velocity coordinates supplies:

- ``error(q, t)``: e, shape (m,), pointing from the actual towards the desired value;
- ``jacobian(q)``: J, shape (m, nv), with ``J @ qdot`` the rate of the task
  quantity (so that ``d/dt e = xdot_d - J qdot``);
- ``feedforward(t)``: xdot_d, shape (m,), the desired rate;
- ``gain``: a :class:`~pinodual.control.gains.GainProvider` turning e into u.

The stack combines these as ``J^+ (xdot_d + u)`` (eqs. 4 and 9); a new task type
only implements these three methods.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from pinodual.control.gains.provider import GainProvider
from pinodual.exceptions import DimensionError

__all__ = ["MODES", "Mode", "Task", "TaskTerms", "mode_rows"]

Mode = Literal["pose", "position", "orientation"]
MODES: tuple[Mode, ...] = ("pose", "position", "orientation")


def mode_rows(mode: str) -> slice:
    """Rows of a [v; w] quantity a pose-task mode keeps."""
    if mode == "pose":
        return slice(0, 6)
    if mode == "position":
        return slice(0, 3)
    if mode == "orientation":
        return slice(3, 6)
    raise DimensionError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")


class TaskTerms(NamedTuple):
    """What the stack needs from a task at one step.

    Attributes:
        error: e, shape (dim,).
        jacobian: J, shape (dim, nv).
        feedforward: xdot_d, shape (dim,).

    """

    error: NDArray[np.float64]
    jacobian: NDArray[np.float64]
    feedforward: NDArray[np.float64]


class Task(ABC):
    """Base class of every task.

    Attributes:
        name: Short name used in results (column names ``e<name>0`` ...).
        dim: Number of task rows m.
        gain: The gain provider.

    """

    name: str
    dim: int
    gain: GainProvider

    def __init__(self, name: str, dim: int, gain: GainProvider) -> None:
        if not isinstance(gain, GainProvider):
            raise DimensionError(
                f"gain must be a gain provider (callable (error, dt) -> u with reset()), "
                f"got {type(gain).__name__}"
            )
        self.name = name
        self.dim = dim
        self.gain = gain
        self._zeros = np.zeros(dim)

    @abstractmethod
    def error(self, q: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """Task error at configuration ``q`` and time ``t`` [s], shape (dim,)."""

    @abstractmethod
    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Task Jacobian at ``q``, shape (dim, nv)."""

    def feedforward(self, t: float) -> NDArray[np.float64]:
        """Desired task rate xdot_d at time ``t`` [s]; zero unless a subclass says otherwise."""
        return self._zeros

    def terms(self, q: NDArray[np.float64], t: float) -> TaskTerms:
        """Error, Jacobian and feed-forward at ``q`` and ``t`` [s], for the stack.

        The default calls :meth:`error`, :meth:`jacobian` and :meth:`feedforward`.
        Built-in tasks override it to compute all three in one pass into buffers
        that the next call overwrites; copy them to keep them.
        """
        return TaskTerms(self.error(q, t), self.jacobian(q), self.feedforward(t))

    def reset(self) -> None:
        """Reset the task's state (its gain provider's by default)."""
        self.gain.reset()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim}, gain={self.gain!r})"
