"""The gain-provider protocol: how a task turns its error into a command."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["GainProvider"]


@runtime_checkable
class GainProvider(Protocol):
    """Maps a task error to the task-space command ``u`` that eq. (4)/(9) adds to xdot_d.

    A provider is called once per control step, in time order::

        u = provider(error, dt)

    with ``error`` the task error at this step (shape (dim,), the task's units:
    metres and radians for pose tasks) and ``dt`` the step [s]. ``u`` has the
    shape of ``error`` and the units of a task velocity (m/s, rad/s).
    ``reset()`` returns a stateful provider to its initial state.
    """

    def __call__(self, error: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
        """Command for this step."""
        ...

    def reset(self) -> None:
        """Forget all state (error history, integrators, learnt weights)."""
        ...
