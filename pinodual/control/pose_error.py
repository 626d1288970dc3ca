"""Task errors of eqs. (10)-(11): orientation and pose errors, actual towards desired.

Sign convention (a documented deviation from the printed paper): every error
points from the actual value to the desired one, ``e_t = t* - t`` and
``e_r = 0.5 * sum_i (R e_i) x (R* e_i)``, so that the ``+ K e`` feedback of
eq. (4) converges. The paper prints ``e_23t = t_23 - t*_23``, which with
``+ K e`` would be positive feedback, while its rotation error (eq. 10)
already points from actual to desired. See docs/conventions.md.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.exceptions import DimensionError

__all__ = ["orientation_error", "pose_error"]


def _rotation(R: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    Ra = np.asarray(R, dtype=float)
    if Ra.shape != (3, 3):
        raise DimensionError(f"{what} must be a 3x3 rotation matrix, got shape {Ra.shape}")
    return Ra


def orientation_error(
    R: NDArray[np.float64], R_desired: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Eq. (10)/(11): ``0.5 * sum_i (R e_i) x (R_desired e_i)`` [rad-like, 3-vector].

    Both rotations are expressed in the same frame F (for the relative task,
    F = {2}; for arm A's task, F = {1}); so is the returned vector. For
    ``R_desired = Rot(k, theta) @ R`` with unit ``k`` in F, the result is
    ``sin(theta) * k``: it points from the actual towards the desired
    orientation. Computed as ``vee(R* R^T - R R*^T) / 2``, which equals the sum
    of cross products column by column.
    """
    Ra = _rotation(R, "R")
    Rd = _rotation(R_desired, "R_desired")
    M = Rd @ Ra.T
    return 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])


def pose_error(actual: pin.SE3, desired: pin.SE3) -> NDArray[np.float64]:
    """6-vector ``[t* - t; orientation_error(R, R*)]``, both poses in the same frame."""
    e = np.empty(6)
    e[:3] = desired.translation - actual.translation
    e[3:] = orientation_error(actual.rotation, desired.rotation)
    return e
