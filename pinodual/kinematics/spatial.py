"""Skew matrices and the change from a frame's ``[d/dt t; w]`` to its spatial twist.

Vectors are 3-vectors in one frame's axes; the matrices act in those axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["skew", "to_spatial"]


def skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """S(v), 3x3, with ``S(v) @ x == cross(v, x)`` (``v`` a 3-vector, not checked)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def to_spatial(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """P(t) = [[I, S(t)], [0, I]], 6x6: ``[d/dt t; w]`` -> spatial twist ``[d/dt t - w x t; w]``.

    ``t`` [m] is the position of a frame's origin in a reference frame r; the
    twist on the left is the rate of that origin and the frame's angular velocity,
    the one on the right the same motion as a spatial twist at r's origin, both
    in r axes [m/s, rad/s].
    """
    P = np.eye(6)
    P[:3, 3:] = skew(t)
    return P
