"""Lexicographic least squares under linear inequalities: task levels below hard constraints.

Given constraint rows ``lower <= C qdot <= upper`` (C of shape (mc, nv), qdot
[rad/s]) and task levels k = 1..n with Jacobian rows ``J_k`` and references
``r_k``, :func:`solve_hierarchy` returns the lexicographic optimum

    minimise |J_1 qdot - r_1|^2
    then, among the minimisers, |J_2 qdot - r_2|^2, ... then |qdot|^2,
    all subject to lower <= C qdot <= upper:

the constraints hold above every level and each level is solved as well as the
constraints and the levels above allow. The last level (minimum norm) makes
the answer unique; without active constraints it is the Siciliano-Slotine
solution of the levels.

Two methods:

``"cascade"`` (default): a cascade of strictly smaller quadratic programs (the
hierarchical QP of Kanoun, Lamiraux, Wieber, "Kinematic control of redundant
manipulators: generalizing the task-priority framework to inequality task",
IEEE T-RO 27(4), 2011, in the null-space form of Escande, Mansard, Wieber,
"Hierarchical quadratic programming", IJRR 33(7), 2014). Level k is solved over
``qdot = x_k + Z_k z`` where ``Z_k`` is an orthonormal basis of the null space
of the levels above (each level's Jacobian restricted to ``Z_k`` through a
rank-revealing SVD with threshold ``rcond``), so ``J_i qdot`` of every level
i < k is fixed exactly (to rounding) at its optimum: the minimisers of a convex
least squares over a convex set share one ``J_i qdot``. Each QP is first tried
without the inequalities (the minimum-norm least-squares step); when that step
violates a row, the QP is solved by DAQP (Arnstrom, Bemporad, Axehill, "A dual
active-set solver for embedded quadratic programming using recursive LDL^T
updates", IEEE TAC 67(8), 2022) with its proximal-point iterations for the
singular Hessian, and its active set is then polished: the equality-constrained
least squares of that active set is solved exactly by SVD and kept if it is
feasible, so each level is optimal to rounding error, not to the QP
tolerance.

``"daqp-hierarchical"``: DAQP's own hierarchical mode (one call, every level a
soft equality level, the constraints the first, hard, level; Arnstrom, Axehill,
"A unifying complexity certification framework ... / Lexicographic" mode of
DAQP 0.5+). Its answer is optimal to DAQP's tolerances (about 1e-8); see
docs/performance.md, "Constrained solver", for the comparison.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import daqp
import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import DimensionError

__all__ = ["HIERARCHY_METHODS", "HierarchyMethod", "HierarchyResult", "solve_hierarchy"]

HierarchyMethod = Literal["cascade", "daqp-hierarchical"]
HIERARCHY_METHODS: tuple[HierarchyMethod, ...] = ("cascade", "daqp-hierarchical")

_BIG = 1e20  # stands for an infinite bound in DAQP
_FEAS_TOL = 1e-10  # a row counts as satisfied within this (relative to 1 + |bound|)


@dataclass
class HierarchyResult:
    """What :func:`solve_hierarchy` found.

    Attributes:
        qdot: The lexicographic optimum [rad/s], shape (nv,).
        qp_solves: How many QPs went to DAQP (0: every level's least-squares step
            was feasible).
        relaxed: True when the constraints had no common solution and the rows
            were relaxed to contain qdot = 0 (see :func:`solve_hierarchy`).
        status: DAQP's exit flags of the QPs it solved, in order.

    """

    qdot: NDArray[np.float64]
    qp_solves: int
    relaxed: bool
    status: list[int]


def _feasible(Cx: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
              ) -> bool:
    return bool(np.all(Cx >= lo - _FEAS_TOL * (1.0 + np.abs(lo)))
                and np.all(Cx <= hi + _FEAS_TOL * (1.0 + np.abs(hi))))


def _svd(M: NDArray[np.float64], rcond: float
         ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]:
    U, s, Vt = np.linalg.svd(M, full_matrices=True)
    if s.size == 0 or s[0] <= 1e-12:
        return U, s, Vt, 0
    rank = int(np.sum(s > max(rcond * s[0], 1e-12)))
    return U, s, Vt, rank


def _polish(M: NDArray[np.float64], b: NDArray[np.float64], A: NDArray[np.float64],
            lo: NDArray[np.float64], hi: NDArray[np.float64], z: NDArray[np.float64],
            rcond: float) -> NDArray[np.float64]:
    """The exact minimiser of |M z - b| on the active set of ``z``, if it is feasible."""
    Az = A @ z
    scale = 1e-7 * (1.0 + np.abs(Az))
    at_lo = np.abs(Az - lo) <= scale
    at_hi = np.abs(Az - hi) <= scale
    act = at_lo | at_hi
    if not np.any(act):
        E = np.zeros((0, z.size))
        e = np.zeros(0)
    else:
        E = A[act]
        e = np.where(at_lo[act], lo[act], hi[act])
    if E.shape[0]:
        U, s, Vt, rank = _svd(E, rcond)
        r0 = e - E @ z
        dz0 = Vt[:rank].T @ ((U[:, :rank].T @ r0) / s[:rank])
        N = Vt[rank:].T
    else:
        dz0 = np.zeros(z.size)
        N = np.eye(z.size)
    if N.shape[1]:
        MN = M @ N
        U2, s2, Vt2, rank2 = _svd(MN, rcond)
        res = b - M @ (z + dz0)
        w = Vt2[:rank2].T @ ((U2[:, :rank2].T @ res) / s2[:rank2])
        cand = z + dz0 + N @ w
    else:
        cand = z + dz0
    if _feasible(A @ cand, lo, hi) and (np.sum((M @ cand - b) ** 2)
                                          <= np.sum((M @ z - b) ** 2) + 1e-12):
        return cand
    return z


def _qp(H: NDArray[np.float64], f: NDArray[np.float64], A: NDArray[np.float64],
        lo: NDArray[np.float64], hi: NDArray[np.float64], singular: bool
        ) -> tuple[NDArray[np.float64], int]:
    sense = np.zeros(A.shape[0], dtype=np.int32)
    kwargs: dict[str, float] = {"primal_tol": 1e-10, "dual_tol": 1e-10}
    if singular:
        kwargs["eps_prox"] = 1e-4
    x, _, flag, _ = daqp.solve(H, f, A, hi, lo, sense, **kwargs)
    return np.asarray(x, dtype=float), int(flag)


def _cascade(levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
             C: NDArray[np.float64], lower: NDArray[np.float64],
             upper: NDArray[np.float64], rcond: float, nv: int) -> HierarchyResult:
    x = np.zeros(nv)
    Z = np.eye(nv)
    status: list[int] = []
    for J, r in [*levels, (np.eye(nv), np.zeros(nv))]:
        p = Z.shape[1]
        if p == 0:
            break
        M = J @ Z
        b = r - J @ x
        U, s, Vt, rank = _svd(M, rcond)
        if rank == 0:
            continue
        Ur, sr, Vr = U[:, :rank], s[:rank], Vt[:rank]
        Mr = (Ur * sr) @ Vr  # the level's Jacobian without the dropped directions
        z = Vr.T @ ((Ur.T @ b) / sr)
        A = C @ Z
        lo = lower - C @ x
        hi = upper - C @ x
        if A.shape[0] and not _feasible(A @ z, lo, hi):
            H = Mr.T @ Mr
            zq, flag = _qp(H, -Mr.T @ b, A, lo, hi, singular=rank < p)
            status.append(flag)
            if flag >= 1:
                z = _polish(Mr, b, A, lo, hi, zq, rcond)
            else:  # infeasible or failed: keep what holds (z = 0 is feasible, see below)
                z = np.zeros(p) if _feasible(np.zeros(A.shape[0]), lo, hi) else zq
        x = x + Z @ z
        Z = Z @ Vt[rank:].T
    return HierarchyResult(x, len(status), False, status)


def _daqp_hierarchical(levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                       C: NDArray[np.float64], lower: NDArray[np.float64],
                       upper: NDArray[np.float64], nv: int) -> HierarchyResult:
    blocks = [C, *(J for J, _ in levels), np.eye(nv)]
    A = np.vstack(blocks)
    lo = np.concatenate([lower, *(r for _, r in levels), np.zeros(nv)])
    hi = np.concatenate([upper, *(r for _, r in levels), np.zeros(nv)])
    breaks = np.cumsum([b.shape[0] for b in blocks]).astype(np.int32)
    sense = np.zeros(A.shape[0], dtype=np.int32)
    x, _, flag, _ = daqp.solve(None, None, A, hi, lo, sense, break_points=breaks,
                               primal_tol=1e-10, dual_tol=1e-10)
    return HierarchyResult(np.asarray(x, dtype=float), 1, False, [int(flag)])


def solve_hierarchy(
    levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    C: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    rcond: float = 1e-8,
    method: HierarchyMethod = "cascade",
) -> HierarchyResult:
    """The lexicographic optimum of ``levels`` under ``lower <= C qdot <= upper``.

    Args:
        levels: Per level, highest first, ``(J_k, r_k)``: rows (m_k, nv) and
            reference (m_k,) (task-space units per second).
        C: Constraint rows, (mc, nv) (mc may be 0).
        lower: Lower bounds of ``C qdot``, (mc,); ``-inf`` for none.
        upper: Upper bounds, (mc,); ``inf`` for none.
        rcond: Relative singular-value threshold of each level's rank decision.
        method: ``"cascade"`` or ``"daqp-hierarchical"`` (module docstring).

    Returns:
        The :class:`HierarchyResult`. When the rows have no common solution
        (a distance bound that asks the arms to move apart faster than the
        velocity limits allow), every bound is relaxed to contain 0 (lower <= 0
        <= upper) and the problem solved again; ``relaxed`` is then True.

    Raises:
        DimensionError: Inconsistent shapes, or a lower bound above its upper bound.

    """
    nv = C.shape[1]
    for k, (J, r) in enumerate(levels):
        if J.ndim != 2 or J.shape[1] != nv or r.shape != (J.shape[0],):
            raise DimensionError(f"level {k}: J must be (m, {nv}) and r (m,), got "
                                 f"{J.shape} and {r.shape}")
    if lower.shape != (C.shape[0],) or upper.shape != (C.shape[0],):
        raise DimensionError(f"lower and upper must have shape ({C.shape[0]},)")
    if np.any(lower > upper):
        raise DimensionError("a lower bound is above its upper bound")
    lo = np.clip(lower, -_BIG, _BIG)
    hi = np.clip(upper, -_BIG, _BIG)
    keep = (lo > -_BIG) | (hi < _BIG)
    C, lo, hi = C[keep], lo[keep], hi[keep]
    if method == "daqp-hierarchical":
        result = _daqp_hierarchical(levels, C, lo, hi, nv)
    else:
        result = _cascade(levels, C, lo, hi, rcond, nv)
    if C.shape[0] and not _feasible(C @ result.qdot, lo, hi):
        lo0, hi0 = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
        again = (_daqp_hierarchical(levels, C, lo0, hi0, nv) if method == "daqp-hierarchical"
                 else _cascade(levels, C, lo0, hi0, rcond, nv))
        again.relaxed = True
        again.qp_solves += result.qp_solves
        again.status = result.status + again.status
        return again
    return result
