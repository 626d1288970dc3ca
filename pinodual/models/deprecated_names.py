"""The former names of :class:`~pinodual.DualArm`'s methods: forwards that warn.

Each raises a :class:`DeprecationWarning` naming its replacement, then returns
what the replacement returns (the next release removes them; CHANGELOG.md):

- ``absolute_placement(q)``: :meth:`~pinodual.DualArm.hand_a_placement`, T_12,
  arm A's hand {2} in its base {1} [m, rad];
- ``absolute_jacobian(q)``: :meth:`~pinodual.DualArm.hand_a_jacobian`,
  J_k = [J_A, 0], the twist [v; w] of {2} in {1} axes [m/s, rad/s].

("Absolute" means the mid-frame of the two hands in the dual-arm literature,
which these are not.) :class:`DeprecatedNames` is a base class of ``DualArm``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._deprecation import deprecated

__all__ = ["DeprecatedNames"]


class _HandA(Protocol):
    """What the forwards call: the methods of ``DualArm`` they forward to."""

    def hand_a_placement(self, q: NDArray[np.float64]) -> pin.SE3: ...

    def hand_a_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]: ...


class DeprecatedNames:
    """The deprecated method names of :class:`~pinodual.DualArm` (a base class of it)."""

    def absolute_placement(self: _HandA, q: NDArray[np.float64]) -> pin.SE3:
        """Deprecated name of :meth:`hand_a_placement` (T_12, arm A's hand in its base)."""
        deprecated("DualArm.absolute_placement is deprecated; use DualArm.hand_a_placement "
                   "(T_12, arm A's hand in its base)")
        return self.hand_a_placement(q)

    def absolute_jacobian(self: _HandA, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Deprecated name of :meth:`hand_a_jacobian` (J_k = [J_A, 0])."""
        deprecated("DualArm.absolute_jacobian is deprecated; use DualArm.hand_a_jacobian "
                   "(J_k = [J_A, 0], arm A's hand in its base)")
        return self.hand_a_jacobian(q)
