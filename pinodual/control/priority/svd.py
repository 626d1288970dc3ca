"""The strict-priority solve by rank-revealing SVD: the fallback, and the cascade's level step.

One rank rule for every SVD of the package: singular values above
``max(rcond * s_max, 1e-12)`` count, none when ``s_max <= 1e-12``
(:func:`svd_rank`, and :func:`rank_of` in compiled code). On it:

- :func:`level_step`: the level solve in null-space form. For a level (J, r) below
  levels whose optimal set is ``x + span(Z)`` (Z orthonormal columns), the
  minimum-norm least-squares step ``z = (J Z)^+ (r - J x)`` and the basis of what
  the level leaves free, ``Z V_0`` (V_0 the null space of ``J Z``). The constrained
  cascade (:mod:`pinodual.control.hierarchy`) solves every level with it, adding
  its inequalities when the step violates them;
- :func:`lstsq_step`: the same step in compiled code, for the exact re-solve on an
  active set (:func:`pinodual.control._hierarchy_kernels.on_active_set`);
- :func:`svd_solve`: the stack's equations (both projections, damped or not) level
  by level, in projector form, what the ``"svd"`` solver computes and the ``"fast"``
  one falls back to when the compiled Gram-Schmidt solve (:mod:`.gram_schmidt`)
  declines a level.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pinodual.control.linalg import ABS_TOL, svd_pseudo_inverse

__all__ = ["LevelStep", "level_step", "lstsq_step", "min_norm", "rank_of", "svd_rank",
           "svd_solve"]

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")


def svd_rank(M: NDArray[np.float64], rcond: float
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
    """``U, s, Vt`` of the full SVD of ``M`` and its rank under the package's rank rule."""
    U, s, Vt = np.linalg.svd(M, full_matrices=True)
    if s.size == 0 or s[0] <= ABS_TOL:
        return U, s, Vt, 0
    rank = int(np.sum(s > max(rcond * s[0], ABS_TOL)))
    return U, s, Vt, rank


def min_norm(U: NDArray[np.float64], s: NDArray[np.float64], Vt: NDArray[np.float64],
             rank: int, b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``M^+ b`` from the SVD of M (``svd_rank``): the directions it keeps only."""
    return Vt[:rank].T @ ((U[:, :rank].T @ b) / s[:rank])


class LevelStep(NamedTuple):
    """One level solved in null-space form (:func:`level_step`).

    Attributes:
        M: ``J Z``, the level restricted to what the levels above leave free.
        b: ``r - J x``, what remains of its reference.
        U, s, Vt: The full SVD of M.
        rank: M's rank under the rank rule.
        z: The step in Z's coordinates: ``M^+ b`` (zeros when the rank is 0), or
            the damped ``sum_i v_i s_i / (s_i^2 + damping^2) u_i^T b``.

    """

    M: NDArray[np.float64]
    b: NDArray[np.float64]
    U: NDArray[np.float64]
    s: NDArray[np.float64]
    Vt: NDArray[np.float64]
    rank: int
    z: NDArray[np.float64]

    def free(self, Z: NDArray[np.float64]) -> NDArray[np.float64]:
        """``Z V_0``: an orthonormal basis of what this level leaves free (V_0: M's null space)."""
        return Z @ self.Vt[self.rank:].T


def level_step(J: NDArray[np.float64], r: NDArray[np.float64], Z: NDArray[np.float64],
               x: NDArray[np.float64], rcond: float, damping: float = 0.0) -> LevelStep:
    """Level (J, r) below levels whose optimal set is ``x + span(Z)`` (Z orthonormal columns).

    The minimum-norm least-squares step is ``x + Z z``; the levels below it are solved
    over ``Z V_0`` (:meth:`LevelStep.free`). ``damping > 0``: the damped
    least-squares step instead of ``M^+ b``.
    """
    M = J @ Z
    b = r - J @ x
    U, s, Vt, rank = svd_rank(M, rcond)
    if damping > 0.0:
        k = s.shape[0]
        z = Vt[:k].T @ ((U[:, :k].T @ b) * (s / (s * s + damping * damping)))
    elif rank == 0:
        z = np.zeros(Z.shape[1])
    else:
        z = min_norm(U, s, Vt, rank, b)
    return LevelStep(M, b, U, s, Vt, rank, z)


@_jit
def rank_of(s: NDArray[np.float64], rcond: float) -> int:
    """The rank rule of :func:`svd_rank` on singular values ``s`` (decreasing), compiled."""
    if s.shape[0] == 0 or s[0] <= 1e-12:
        return 0
    tol = max(rcond * s[0], 1e-12)
    k = 0
    for v in s:
        if v > tol:
            k += 1
    return k


@_jit
def lstsq_step(M: NDArray[np.float64], b: NDArray[np.float64], rcond: float
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Minimum-norm least-squares solution of M z = b and a basis of M's null space (compiled)."""
    U, s, Vt = np.linalg.svd(np.ascontiguousarray(M), full_matrices=True)
    k = rank_of(s, rcond)
    w = np.ascontiguousarray(U[:, :k].T) @ b
    for i in range(k):
        w[i] /= s[i]
    z = np.ascontiguousarray(Vt[:k].T) @ w
    return z, np.ascontiguousarray(Vt[k:].T)


def svd_solve(J_all: NDArray[np.float64], r_all: NDArray[np.float64],
              slices: list[slice], siciliano: bool, damping: float, rcond: float
              ) -> NDArray[np.float64]:
    """The strict-priority joint velocity of the levels ``J_all[sl], r_all[sl]`` by SVD.

    ``siciliano``: ``qdot_k = qdot_{k-1} + (J_k N_{k-1})^+ (r_k - J_k qdot_{k-1})``;
    else the paper's ``qdot = sum_k N_{k-1} J_k^+ r_k``; N_k the exact projector onto
    the null space of the levels 1..k (pinodual.control.stack), formed as
    ``N_{k-1} - B^T B`` with B the row basis the level's SVD reveals (the same
    arithmetic as every earlier release, so runs that hand a level to this solve
    keep their results to the last bit). ``damping > 0`` replaces each
    pseudo-inverse by the damped least-squares inverse (the rank decision, which N
    follows, stays undamped). Returns a new array [rad/s].
    """
    n = J_all.shape[1]
    qdot = np.zeros(n)
    N: NDArray[np.float64] | None = None
    last = len(slices) - 1
    for k, sl in enumerate(slices):
        J, r = J_all[sl], r_all[sl]
        if not siciliano:
            pi = svd_pseudo_inverse(J, damping, rcond)
            step = pi.pinv @ r
            qdot += step if N is None else N @ step
            if k < last:
                if N is None:
                    N = np.eye(n) - pi.row_basis.T @ pi.row_basis
                else:
                    basis = svd_pseudo_inverse(J @ N, 0.0, rcond).row_basis
                    N = N - basis.T @ basis
        else:
            JN = J if N is None else J @ N
            pi = svd_pseudo_inverse(JN, damping, rcond)
            qdot += pi.pinv @ (r - J @ qdot)
            if k < last:
                base = np.eye(n) if N is None else N
                N = base - pi.row_basis.T @ pi.row_basis
    return qdot
