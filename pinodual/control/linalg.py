"""Pseudo-inverses and null-space projectors for the task-priority stack.

All pseudo-inverses come from one rank-revealing SVD ``J = U diag(s) V^T``:
singular values below ``rcond * s_max`` (or below ``1e-12`` absolute) count as
zero, so an exact (undamped) pseudo-inverse is finite at every configuration.
With damping ``lam > 0`` the damped least-squares inverse
``V diag(s / (s^2 + lam^2)) U^T`` is used instead; its norm is at most
``1 / (2 lam)``, which bounds the joint velocity of each level.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from pinodual._validate import finite_array, finite_float
from pinodual.exceptions import DimensionError

__all__ = ["ABS_TOL", "DEFAULT_RCOND", "PseudoInverse", "pseudo_inverse", "svd_pseudo_inverse"]

DEFAULT_RCOND = 1e-8
"""Relative singular-value threshold of the rank decision."""

ABS_TOL = 1e-12
"""Singular values at most this (absolute) count as zero, whatever rcond says."""


class PseudoInverse(NamedTuple):
    """Result of :func:`pseudo_inverse`.

    Attributes:
        pinv: The (damped) pseudo-inverse, shape (n, m) for J of shape (m, n).
        row_basis: Orthonormal basis of J's row space, shape (rank, n);
            ``I - row_basis.T @ row_basis`` is the exact null-space projector.
        rank: Numerical rank of J.

    """

    pinv: NDArray[np.float64]
    row_basis: NDArray[np.float64]
    rank: int


def pseudo_inverse(
    J: NDArray[np.float64], damping: float = 0.0, rcond: float = DEFAULT_RCOND
) -> PseudoInverse:
    """Rank-revealing (optionally damped) pseudo-inverse of ``J`` (m x n).

    Args:
        J: The matrix.
        damping: Damping lam >= 0 of damped least squares; 0 for the exact
            Moore-Penrose pseudo-inverse.
        rcond: Relative threshold below which singular values count as zero, in [0, 1].

    Raises:
        DimensionError: J is not a finite matrix.
        OptionError: A bad damping or rcond.

    """
    J = finite_array(J, "J")
    if J.ndim != 2:
        raise DimensionError(f"J must be a matrix, got shape {J.shape}")
    return svd_pseudo_inverse(J, finite_float(damping, "damping", lo=0.0),
                              finite_float(rcond, "rcond", lo=0.0, hi=1.0))


def svd_pseudo_inverse(J: NDArray[np.float64], damping: float, rcond: float) -> PseudoInverse:
    """:func:`pseudo_inverse` without its argument checks, for callers that made them."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    if s.size == 0:
        return PseudoInverse(np.zeros(J.shape[::-1]), np.zeros((0, J.shape[1])), 0)
    tol = max(rcond * s[0], ABS_TOL)
    keep = s > tol
    rank = int(np.count_nonzero(keep))
    if damping > 0.0:
        inv = s / (s * s + damping * damping)
    else:
        inv = np.zeros_like(s)
        inv[keep] = 1.0 / s[keep]
    pinv = (Vt.T * inv) @ U.T
    return PseudoInverse(pinv, Vt[:rank], rank)
