"""The rotation error of eqs. (10)-(11), pointing from the actual to the desired orientation.

Sign convention (a documented deviation from the printed paper): every error
points from the actual value to the desired one, ``e_t = t* - t`` and
``e_r = 0.5 * sum_i (R e_i) x (R* e_i)``, so that the ``+ K e`` feedback of
eq. (4) converges. The paper prints ``e_23t = t_23 - t*_23``, which with
``+ K e`` would be positive feedback, while its rotation error (eq. 10)
already points from actual to desired. See docs/conventions.md. The pose
tasks (:class:`~pinodual.FrameTask`) compute the same formula in their
compiled kernel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pinodual._validate import finite_array
from pinodual.kinematics.kernels import orientation_error_into

__all__ = ["orientation_error"]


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

    Raises:
        DimensionError: A matrix is not 3x3 or not finite.

    """
    Ra = finite_array(R, "R", (3, 3))
    Rd = finite_array(R_desired, "R_desired", (3, 3))
    out = np.empty(3)
    orientation_error_into(Ra, Rd, out)
    return out
