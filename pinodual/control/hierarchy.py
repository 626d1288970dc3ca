"""Lexicographic least squares under linear inequalities: task levels below hard constraints.

Given constraint rows ``lower <= C qdot <= upper`` (C of shape (mc, nv), qdot
[rad/s]) and task levels k = 1..n with Jacobian rows ``J_k`` and references
``r_k``, :func:`solve_hierarchy` returns the lexicographic optimum

    minimise |J_1 qdot - r_1|^2
    then, among the minimisers, |J_2 qdot - r_2|^2, ... then |qdot|^2,
    all subject to lower <= C qdot <= upper:

the constraints hold above every level and each level is solved as well as the
constraints and the levels above allow (the hierarchical QP of Kanoun,
Lamiraux, Wieber, "Kinematic control of redundant manipulators: generalizing
the task-priority framework to inequality task", IEEE T-RO 27(4), 2011). The
last level (minimum norm) makes the answer unique; without active constraints
it is the Siciliano-Slotine solution of the levels. Rows with a single entry
+-1 (joint position and velocity limits) are merged into bounds on qdot.

Two methods, both exact to rounding error (docs/performance.md, "Constrained
solver", compares them):

``"daqp-hierarchical"`` (default): DAQP's hierarchical mode (Arnstrom, Bemporad,
Axehill, "A dual active-set solver for embedded quadratic programming using
recursive LDL^T updates", IEEE TAC 67(8), 2022; ``daqp.solve(..., break_points=)``)
finds the active set in one call: the constraints are its first (hard) level,
each task level and the minimum norm a soft level. DAQP normalises the rows of a
soft level, which weights each row's residual by 1/|a_i|; every level is
therefore first rotated by an orthogonal matrix into rows of equal norm (its
left singular vectors, then a normalised Hadamard matrix), which leaves
|J_k qdot - r_k| unchanged. The answer is then recomputed exactly on that
active set: the active bounds fix their joints, the other active rows are held
as equalities, and the levels are solved in the remaining null space by SVD
(the equality-only cascade). If that solution violates a row the cascade below
is used instead.

``"cascade"``: a cascade of strictly smaller quadratic programs in the
null-space form of Escande, Mansard, Wieber, "Hierarchical quadratic
programming", IJRR 33(7), 2014. Level k is solved over ``qdot = x_k + Z_k z``
where ``Z_k`` is an orthonormal basis of the null space of the levels above
(each level's Jacobian restricted to ``Z_k`` through a rank-revealing SVD with
threshold ``rcond``), so ``J_i qdot`` of every level i < k stays exactly (to
rounding) at its optimum: the minimisers of a convex least squares over a
convex set share one ``J_i qdot``. Each QP is first tried without the
inequalities (the minimum-norm least-squares step); when that step violates a
row the QP is solved by DAQP with its proximal-point iterations for the
singular Hessian, and its active set is polished: the equality-constrained
least squares on that active set is solved by SVD and kept if it is feasible.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field
from typing import Literal

import daqp
import numpy as np
from numpy.typing import NDArray

from pinodual.control import _hierarchy_kernels as kernels
from pinodual.control.active_set import box_certified
from pinodual.control.priority.svd import level_step, min_norm, svd_rank
from pinodual.exceptions import DimensionError

__all__ = ["HIERARCHY_METHODS", "HierarchyMethod", "HierarchyResult", "solve_box_hierarchy",
           "solve_hierarchy"]

HierarchyMethod = Literal["daqp-hierarchical", "cascade"]
HIERARCHY_METHODS: tuple[HierarchyMethod, ...] = ("daqp-hierarchical", "cascade")

_BIG = 1e20  # stands for an infinite bound in DAQP
_NO_GUESS = np.zeros(0, dtype=np.int8)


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
        active: Per joint, -1 when qdot is at its lower bound, +1 at its upper
            bound, 0 otherwise (bounds merged from the rows with one entry +-1,
            to 1e-9 relative); pass it as the next step's ``guess``.
        certified: True when the answer came from the guessed active set,
            certified optimal by its multipliers (no QP solved).

    """

    qdot: NDArray[np.float64]
    qp_solves: int
    relaxed: bool
    status: list[int]
    active: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    certified: bool = False


def _feasible(Cx: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
              ) -> bool:
    """Every row within 1e-10 (1 + |bound|) of its bounds."""
    return bool(kernels.feasible(Cx, lo, hi))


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
        U, s, Vt, rank = svd_rank(E, rcond)
        r0 = e - E @ z
        dz0 = min_norm(U, s, Vt, rank, r0)
        N = Vt[rank:].T
    else:
        dz0 = np.zeros(z.size)
        N = np.eye(z.size)
    if N.shape[1]:
        MN = M @ N
        U2, s2, Vt2, rank2 = svd_rank(MN, rcond)
        res = b - M @ (z + dz0)
        w = min_norm(U2, s2, Vt2, rank2, res)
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
        step = level_step(J, r, Z, x, rcond)
        rank, b, z = step.rank, step.b, step.z
        if rank == 0:
            continue
        # the level's Jacobian without the dropped directions
        Mr = (step.U[:, :rank] * step.s[:rank]) @ step.Vt[:rank]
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
        Z = step.free(Z)
    return HierarchyResult(x, len(status), False, status)


@functools.lru_cache(maxsize=16)
def _hadamard(m: int) -> NDArray[np.float64]:
    """The normalised Sylvester-Hadamard matrix of the smallest power of 2 >= m (a constant)."""
    H = np.ones((1, 1))
    while H.shape[0] < m:
        H = np.vstack([np.hstack([H, H]), np.hstack([H, -H])])
    H = H / np.sqrt(H.shape[0])
    H.setflags(write=False)
    return H


def _equal_rows(J: NDArray[np.float64], r: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rows (W J, W r) with W orthogonal (|W (J x - r)| = |J x - r|) of equal norms.

    DAQP's hierarchical mode normalises every row of a soft level, so it minimises
    sum_i ((a_i x - r_i) / |a_i|)^2; with rows of equal norm that is the plain least
    squares. ``U^T J`` (J J^T = U S^2 U^T) has orthogonal rows of norms s_i; a normalised
    Hadamard matrix H (rows padded with zeros to a power of 2) mixes them into rows
    of norm ``sqrt(sum s_i^2 / m')`` each.
    """
    return kernels.equal_rows(np.ascontiguousarray(J), np.ascontiguousarray(r),
                              _hadamard(J.shape[0]))


_Stacked = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]
"""The levels stacked: all rows J, all references r, and the level offsets into them."""


def _stacked(levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]], nv: int
             ) -> _Stacked:
    J = np.ascontiguousarray(np.vstack([Jk for Jk, _ in levels])) if levels else np.zeros((0, nv))
    r = np.ascontiguousarray(np.concatenate([rk for _, rk in levels])) if levels else np.zeros(0)
    offsets = np.cumsum([0, *(Jk.shape[0] for Jk, _ in levels)]).astype(np.int64)
    return J, r, offsets


def _daqp_hierarchical(stacked: _Stacked, G: NDArray[np.float64], glo: NDArray[np.float64],
                       ghi: NDArray[np.float64], lb: NDArray[np.float64],
                       ub: NDArray[np.float64]) -> tuple[NDArray[np.float64], int]:
    """DAQP's hierarchical mode: bounds and general rows hard, then each level, then |x|.

    Each level is rotated into rows of equal norm (:func:`_equal_rows`), all padded
    to one normalised Hadamard size (built in
    :func:`pinodual.control._hierarchy_kernels.daqp_inputs`).
    """
    J, r, offsets = stacked
    most = int(np.max(np.diff(offsets))) if offsets.shape[0] > 1 else 1
    A, lo, hi, breaks = kernels.daqp_inputs(J, r, offsets, np.ascontiguousarray(G), glo, ghi,
                                            lb, ub, _hadamard(most))
    sense = np.zeros(lo.shape[0], dtype=np.int32)
    x, _, flag, _ = daqp.solve(None, None, A, hi, lo, sense, break_points=breaks,
                               primal_tol=1e-12, dual_tol=1e-12)
    return np.asarray(x, dtype=float), int(flag)


def _on_active_set(stacked: _Stacked, G: NDArray[np.float64], glo: NDArray[np.float64],
                   ghi: NDArray[np.float64], lb: NDArray[np.float64], ub: NDArray[np.float64],
                   x: NDArray[np.float64], rcond: float) -> NDArray[np.float64] | None:
    """The exact lexicographic optimum with the bounds and rows active at ``x`` held.

    Bounds and rows within 1e-9 (relative) of their bound at x are held there,
    the levels, then the minimum norm, are solved in the remaining null space by
    SVD (compiled: :func:`pinodual.control._hierarchy_kernels.on_active_set`).
    None when the result violates a row (the active set was not the optimum's).
    """
    J, r, offsets = stacked
    y, ok = kernels.on_active_set(J, r, offsets, np.ascontiguousarray(G), glo, ghi, lb, ub,
                                  x, float(rcond))
    return y if ok else None


def _as_rows(lb: NDArray[np.float64], ub: NDArray[np.float64], G: NDArray[np.float64],
             glo: NDArray[np.float64], ghi: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    bounded = np.flatnonzero((lb > -_BIG) | (ub < _BIG))
    rows = np.eye(lb.shape[0])[bounded]
    return (np.vstack([rows, G]), np.concatenate([lb[bounded], glo]),
            np.concatenate([ub[bounded], ghi]))


GUESS_TRIES = 8
"""Active sets tried from a guess before DAQP is asked (see :func:`_solve_box`)."""


def _solve_box(J: NDArray[np.float64], r: NDArray[np.float64], offsets: NDArray[np.int64],
               lb: NDArray[np.float64], ub: NDArray[np.float64], rcond: float,
               try_equalities: bool, guess: NDArray[np.int8] | None) -> HierarchyResult:
    """``"daqp-hierarchical"`` when every row is a bound on one joint (levels stacked).

    With a ``guess`` of the active bounds, first that active set and up to
    ``GUESS_TRIES - 1`` corrections of it (a crossed bound held, a bound whose
    multiplier has the wrong sign released), each accepted only when its KKT
    conditions certify it optimal
    (:func:`pinodual.control.active_set.box_certified`). Otherwise the
    same steps as :func:`_solve` (equality-only try, DAQP's hierarchical mode,
    exact re-solve on its active set, the cascade when that leaves the box), with
    no general rows to carry.
    """
    nv = lb.shape[0]
    if guess is not None:
        pattern = np.array(guess, dtype=np.int8)
        x, ok, _ = box_certified(J, r, offsets, lb, ub, pattern, rcond, GUESS_TRIES)
        if ok:
            return HierarchyResult(x, 0, False, [], pattern, True)
    G = np.zeros((0, nv))
    g = np.zeros(0)
    if try_equalities:
        free, ok = kernels.on_active_set(J, r, offsets, G, g, g, lb, ub, np.full(nv, np.nan),
                                         rcond)
        if ok:
            return HierarchyResult(free, 0, False, [])
    sizes = np.diff(offsets)
    A, lo, hi, breaks = kernels.daqp_inputs(J, r, offsets, G, g, g, lb, ub,
                                            _hadamard(int(sizes.max())))
    x, _, flag, _ = daqp.solve(None, None, A, hi, lo, np.zeros(lo.shape[0], dtype=np.int32),
                               break_points=breaks, primal_tol=1e-12, dual_tol=1e-12)
    flag = int(flag)
    if flag >= 1:
        x = np.asarray(x, dtype=float)
        exact, ok = kernels.on_active_set(J, r, offsets, G, g, g, lb, ub, x, rcond)
        if ok:
            return HierarchyResult(exact, 1, False, [flag])
    levels = [(J[a:b], r[a:b]) for a, b in itertools.pairwise(offsets)]
    return _after_daqp(levels, lb, ub, G, g, g, rcond, nv, flag)


def _after_daqp(levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
                lb: NDArray[np.float64], ub: NDArray[np.float64], G: NDArray[np.float64],
                glo: NDArray[np.float64], ghi: NDArray[np.float64], rcond: float, nv: int,
                flag: int) -> HierarchyResult:
    """The cascade's answer when DAQP's active set gave none (its call counted, its flag kept)."""
    C, lo, hi = _as_rows(lb, ub, G, glo, ghi)
    fallback = _cascade(levels, C, lo, hi, rcond, nv)
    fallback.qp_solves += 1
    fallback.status.insert(0, flag)
    return fallback


def _solve(levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
           lb: NDArray[np.float64], ub: NDArray[np.float64], G: NDArray[np.float64],
           glo: NDArray[np.float64], ghi: NDArray[np.float64], rcond: float,
           method: HierarchyMethod, try_equalities: bool, guess: NDArray[np.int8] | None
           ) -> HierarchyResult:
    nv = lb.shape[0]
    if method == "daqp-hierarchical" and G.shape[0] == 0 and levels and np.all(lb <= ub):
        J, r, offsets = _stacked(levels, nv)
        return _solve_box(J, r, offsets, lb, ub, float(rcond), try_equalities, guess)
    if method == "daqp-hierarchical" and np.all(lb <= ub):
        stacked = _stacked(levels, nv)
        if try_equalities:
            free = _on_active_set(stacked, G, glo, ghi, lb, ub, np.full(nv, np.nan), rcond)
            if free is not None:  # the equality-only optimum violates nothing
                return HierarchyResult(free, 0, False, [])
        x, flag = _daqp_hierarchical(stacked, G, glo, ghi, lb, ub)
        if flag >= 1:
            exact = _on_active_set(stacked, G, glo, ghi, lb, ub, x, rcond)
            if exact is not None:
                return HierarchyResult(exact, 1, False, [flag])
        return _after_daqp(levels, lb, ub, G, glo, ghi, rcond, nv, flag)
    C, lo, hi = _as_rows(lb, ub, G, glo, ghi)
    return _cascade(levels, C, lo, hi, rcond, nv)


def solve_hierarchy(
    levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    C: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    rcond: float = 1e-8,
    method: HierarchyMethod = "daqp-hierarchical",
    try_equalities: bool = True,
    guess: NDArray[np.int8] | None = None,
) -> HierarchyResult:
    """The lexicographic optimum of ``levels`` under ``lower <= C qdot <= upper``.

    Args:
        levels: Per level, highest first, ``(J_k, r_k)``: rows (m_k, nv) and
            reference (m_k,) (task-space units per second).
        C: Constraint rows, (mc, nv) (mc may be 0).
        lower: Lower bounds of ``C qdot``, (mc,); ``-inf`` for none.
        upper: Upper bounds, (mc,); ``inf`` for none.
        rcond: Relative singular-value threshold of each level's rank decision.
        method: ``"daqp-hierarchical"`` or ``"cascade"`` (module docstring).
        try_equalities: With ``"daqp-hierarchical"``, first try the equality-only
            optimum (the Siciliano-Slotine qdot) and return it if it violates no
            row; False skips that try (the caller knows it violates one).
        guess: With ``"daqp-hierarchical"`` and bounds only, a guess of the
            active bounds (the ``active`` of an earlier result: -1 at the lower,
            +1 at the upper bound, 0 free, per joint). The active set it leads to
            is returned when its multipliers certify it optimal (``certified``);
            otherwise DAQP finds the active set. A guess changes how fast the
            answer comes, not the answer (to rounding).

    Returns:
        The :class:`HierarchyResult`. When the rows have no common solution
        (a distance bound that asks the arms to move apart faster than the
        velocity limits allow), every bound is relaxed to contain 0 (lower <= 0
        <= upper) and the problem solved again; ``relaxed`` is then True.

    Raises:
        DimensionError: Inconsistent shapes, a lower bound above its upper bound,
            or a ``guess`` that is not -1, 0 or +1 per joint.

    """
    nv = C.shape[1]
    for k, (J, r) in enumerate(levels):
        if J.ndim != 2 or J.shape[1] != nv or r.shape != (J.shape[0],):
            raise DimensionError(f"level {k}: J must be (m, {nv}) and r (m,), got "
                                 f"{J.shape} and {r.shape}")
    if lower.shape != (C.shape[0],) or upper.shape != (C.shape[0],):
        raise DimensionError(f"lower and upper must have shape ({C.shape[0]},)")
    lb, ub, keep, lo, hi, ordered = kernels.prepare_rows(
        np.ascontiguousarray(C, dtype=float), np.asarray(lower, dtype=float),
        np.asarray(upper, dtype=float), _BIG)
    if not ordered:
        raise DimensionError("a lower bound is above its upper bound")
    if keep.any():
        G, glo, ghi = C[keep], lo[keep], hi[keep]
    else:  # bounds only
        G, glo, ghi = np.zeros((0, nv)), lo[:0], hi[:0]
    guess = _check_guess(guess, nv)
    result = _solve(levels, lb, ub, G, glo, ghi, rcond, method, try_equalities, guess)
    x = result.qdot
    if not (_feasible(x, lb, ub) and (G.shape[0] == 0 or _feasible(G @ x, glo, ghi))):
        lb0, ub0 = np.minimum(lb, 0.0), np.maximum(ub, 0.0)
        again = _solve(levels, lb0, ub0, G, np.minimum(glo, 0.0), np.maximum(ghi, 0.0), rcond,
                       method, True, None)
        again.relaxed = True
        again.qp_solves += result.qp_solves
        again.status = result.status + again.status
        again.active = kernels.bound_pattern(again.qdot, lb0, ub0)
        return again
    if not result.certified:
        result.active = kernels.bound_pattern(x, lb, ub)
    return result


def _check_guess(guess: NDArray[np.int8] | None, nv: int) -> NDArray[np.int8] | None:
    if guess is None:
        return None
    g = np.asarray(guess)
    if (g.shape != (nv,) or g.dtype.kind not in "iu"
            or (nv and (int(g.min()) < -1 or int(g.max()) > 1))):
        raise DimensionError(f"guess must hold -1, 0 or +1 per joint, shape ({nv},); "
                             f"got {g.dtype} of shape {g.shape}")
    return g.astype(np.int8, copy=False)


def solve_box_hierarchy(
    J: NDArray[np.float64],
    r: NDArray[np.float64],
    offsets: NDArray[np.int64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    rcond: float = 1e-8,
    try_equalities: bool = True,
    guess: NDArray[np.int8] | None = None,
) -> HierarchyResult:
    """:func:`solve_hierarchy` when every constraint is a bound on one joint's velocity.

    The same lexicographic optimum under ``lower <= qdot <= upper`` (method
    ``"daqp-hierarchical"``), on the levels stacked as one matrix: level k is rows
    ``offsets[k]:offsets[k+1]`` of ``J`` (m, nv) and ``r`` (m,). No rows are formed
    and nothing is copied: the path of :class:`~pinodual.TaskStack` when every
    constraint declares :meth:`~pinodual.Constraint.joint_bounds`.

    Args:
        J: The levels' rows, stacked, shape (m, nv), C-contiguous float64.
        r: Their references, shape (m,) (task-space units per second).
        offsets: Level boundaries, int64, ``0 = offsets[0] < ... < offsets[-1] = m``.
        lower: Lower bounds of qdot [rad/s], shape (nv,); ``-inf`` for none.
        upper: Upper bounds [rad/s], shape (nv,); ``inf`` for none.
        rcond: Relative singular-value threshold of each level's rank decision.
        try_equalities: First try the equality-only optimum (see :func:`solve_hierarchy`).
        guess: A guess of the active bounds (see :func:`solve_hierarchy`).

    Returns:
        The :class:`HierarchyResult`; ``relaxed`` when a lower bound is above its
        upper bound (both are then moved to contain 0, as in :func:`solve_hierarchy`).

    Raises:
        DimensionError: Shapes or offsets that do not fit, or a bad ``guess``.

    """
    J = np.ascontiguousarray(J, dtype=float)
    r = np.ascontiguousarray(r, dtype=float)
    offsets = np.ascontiguousarray(offsets, dtype=np.int64)
    lower = np.ascontiguousarray(lower, dtype=float)
    upper = np.ascontiguousarray(upper, dtype=float)
    given = _NO_GUESS if guess is None else np.asarray(guess)
    if given.ndim != 1 or given.dtype.kind not in "iu":
        raise DimensionError(f"guess must hold -1, 0 or +1 per joint; got {given.dtype} of "
                             f"shape {given.shape}")
    given = given.astype(np.int8, copy=False)
    if J.ndim != 2 or r.ndim != 1 or offsets.ndim != 1 or lower.ndim != 1 or upper.ndim != 1:
        code = kernels.BOX_SHAPES
    else:
        lb, ub, code = kernels.box_inputs(J, r, offsets, lower, upper, given, _BIG)
    if code == kernels.BOX_SHAPES:
        raise DimensionError("J must be (m, nv), r (m,), offsets increase from 0 to m, lower "
                             f"and upper (nv,); got {np.shape(J)}, {np.shape(r)}, "
                             f"{np.asarray(offsets).tolist()}, {np.shape(lower)} and "
                             f"{np.shape(upper)}")
    if code == kernels.BOX_GUESS:
        raise DimensionError(f"guess must hold -1, 0 or +1 per joint, shape ({J.shape[1]},)")
    relaxed = code == kernels.BOX_CROSSED
    pattern = None if relaxed or guess is None else given
    result = _solve_box(J, r, offsets, lb, ub, float(rcond), try_equalities or relaxed, pattern)
    if not relaxed and not _feasible(result.qdot, lb, ub):
        lb, ub = np.minimum(lb, 0.0), np.maximum(ub, 0.0)
        again = _solve_box(J, r, offsets, lb, ub, float(rcond), True, None)
        again.qp_solves += result.qp_solves
        again.status = result.status + again.status
        result, relaxed = again, True
    result.relaxed = relaxed
    if not result.certified:
        result.active = kernels.bound_pattern(result.qdot, lb, ub)
    return result
