"""Compiled (numba) steps of the constrained solver in :mod:`pinodual.control.hierarchy`.

The same mathematics as the NumPy code there, without NumPy's per-call cost on
the small matrices of one control step (14 joints, 6-row levels): the rows and
bounds DAQP takes, the exact re-solve on an active set (:func:`on_active_set`,
each level by :func:`pinodual.control.priority.svd.lstsq_step`) and the checks of
rows and bounds. Guessed active sets of joint bounds are certified in
:mod:`pinodual.control.active_set`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pinodual.control.priority.svd import lstsq_step

__all__ = [
    "BOX_CROSSED",
    "BOX_GUESS",
    "BOX_OK",
    "BOX_SHAPES",
    "FEAS_TOL",
    "bound_pattern",
    "bounds_hold",
    "box_inputs",
    "daqp_inputs",
    "equal_rows",
    "feasible",
    "on_active_set",
    "prepare_rows",
    "rows_hold",
    "split_bounds",
]

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")

FEAS_TOL = 1e-10
"""Feasibility tolerance of a row: 1e-10 (1 + |bound|)."""


@_jit
def feasible(Cx: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
             ) -> bool:
    """Every ``lo_i - tol <= Cx_i <= hi_i + tol``, tol = 1e-10 (1 + |bound|)."""
    for i in range(Cx.shape[0]):
        if Cx[i] < lo[i] - FEAS_TOL * (1.0 + abs(lo[i])):
            return False
        if Cx[i] > hi[i] + FEAS_TOL * (1.0 + abs(hi[i])):
            return False
    return True


@_jit
def equal_rows(J: NDArray[np.float64], r: NDArray[np.float64], H: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(H [U^T J; 0], H [U^T r; 0])`` with J J^T = U S^2 U^T (see hierarchy._equal_rows)."""
    m, n = J.shape
    mp = H.shape[0]
    _, U = np.linalg.eigh(J @ J.T)  # J J^T = U S^2 U^T: the rows of U^T J are orthogonal
    B = np.zeros((mp, n))
    c = np.zeros(mp)
    Ut = np.ascontiguousarray(U.T)
    B[:m] = Ut @ J
    c[:m] = Ut @ r
    return H @ B, H @ c


@_jit
def on_active_set(J: NDArray[np.float64], r: NDArray[np.float64],
                  offsets: NDArray[np.int64], G: NDArray[np.float64],
                  glo: NDArray[np.float64], ghi: NDArray[np.float64],
                  lb: NDArray[np.float64], ub: NDArray[np.float64],
                  x: NDArray[np.float64], rcond: float
                  ) -> tuple[NDArray[np.float64], bool]:
    """The lexicographic optimum with the bounds and rows active at x held.

    Levels are the row blocks ``J[offsets[k]:offsets[k+1]]``; a minimum-norm
    level ends the cascade. A bound active at x fixes its variable; the active
    rows of G are held as equalities in the remaining variables. Returns
    ``(y, ok)``: ok is False when the active rows are inconsistent or y violates
    a bound or a row.
    """
    nv = lb.shape[0]
    y = np.zeros(nv)
    free = np.ones(nv, dtype=np.bool_)
    nfree = nv
    for j in range(nv):
        if abs(x[j] - lb[j]) <= 1e-9 * (1.0 + abs(lb[j])):
            y[j] = lb[j]
        elif abs(x[j] - ub[j]) <= 1e-9 * (1.0 + abs(ub[j])):
            y[j] = ub[j]
        else:
            continue
        free[j] = False
        nfree -= 1
    Z = np.zeros((nv, nfree))
    k = 0
    for j in range(nv):
        if free[j]:
            Z[j, k] = 1.0
            k += 1
    mg = G.shape[0]
    if mg:
        Gx = G @ x
        act = np.zeros(mg, dtype=np.bool_)
        e_all = np.zeros(mg)
        na = 0
        for i in range(mg):
            if abs(Gx[i] - glo[i]) <= 1e-9 * (1.0 + abs(glo[i])):
                act[i] = True
                e_all[i] = glo[i]
                na += 1
            elif abs(Gx[i] - ghi[i]) <= 1e-9 * (1.0 + abs(ghi[i])):
                act[i] = True
                e_all[i] = ghi[i]
                na += 1
        if na and nfree:
            E = np.empty((na, nv))
            e = np.empty(na)
            k = 0
            for i in range(mg):
                if act[i]:
                    E[k] = G[i]
                    e[k] = e_all[i]
                    k += 1
            b = e - E @ y
            w, N = lstsq_step(E @ Z, b, rcond)
            y = y + Z @ w
            res = E @ y - e
            for i in range(na):
                if abs(res[i]) > 1e-9 * (1.0 + abs(e[i])):
                    return y, False
            Z = np.ascontiguousarray(Z @ N)
    for lv in range(offsets.shape[0] - 1):
        if Z.shape[1] == 0:
            break
        Jk = np.ascontiguousarray(J[offsets[lv]:offsets[lv + 1]])
        b = np.ascontiguousarray(r[offsets[lv]:offsets[lv + 1]]) - Jk @ y
        z, V0 = lstsq_step(Jk @ Z, b, rcond)
        y = y + Z @ z
        Z = np.ascontiguousarray(Z @ V0)
    if Z.shape[1]:  # minimum norm: Z has orthonormal columns
        y = y - Z @ (np.ascontiguousarray(Z.T) @ y)
    ok = feasible(y, lb, ub)
    if ok and mg:
        ok = feasible(G @ y, glo, ghi)
    return y, ok


@_jit
def bound_pattern(x: NDArray[np.float64], lb: NDArray[np.float64], ub: NDArray[np.float64]
                  ) -> NDArray[np.int8]:
    """Per entry -1 where x is at lb, +1 at ub (within 1e-9 (1 + |bound|)), else 0."""
    out = np.zeros(x.shape[0], dtype=np.int8)
    for j in range(x.shape[0]):
        if abs(x[j] - lb[j]) <= 1e-9 * (1.0 + abs(lb[j])):
            out[j] = -1
        elif abs(x[j] - ub[j]) <= 1e-9 * (1.0 + abs(ub[j])):
            out[j] = 1
    return out


BOX_OK, BOX_SHAPES, BOX_GUESS, BOX_CROSSED = 0, 1, 2, 3
"""Codes of :func:`box_inputs`: fine, shapes or offsets wrong, a bad guess, lower > upper."""


@_jit
def box_inputs(J: NDArray[np.float64], r: NDArray[np.float64], offsets: NDArray[np.int64],
               lower: NDArray[np.float64], upper: NDArray[np.float64],
               guess: NDArray[np.int8], big: float
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """The bounds clipped to +-big and a check of the bounds-only solver's inputs.

    Returns ``(lb, ub, code)`` with code ``BOX_OK``, ``BOX_SHAPES`` (J, r, offsets
    or the bounds do not fit), ``BOX_GUESS`` (guess not -1, 0, +1 per joint; a
    guess of length 0 means none) or ``BOX_CROSSED`` (a lower bound above its
    upper bound; lb and ub are then moved to contain 0).
    """
    m, nv = J.shape
    lb = np.empty(nv)
    ub = np.empty(nv)
    L = offsets.shape[0]
    if (r.shape[0] != m or L < 2 or offsets[0] != 0 or offsets[L - 1] != m
            or lower.shape[0] != nv or upper.shape[0] != nv
            or not (J.flags.c_contiguous and r.flags.c_contiguous)):
        return lb, ub, BOX_SHAPES
    for k in range(L - 1):
        if offsets[k + 1] <= offsets[k]:
            return lb, ub, BOX_SHAPES
    if guess.shape[0] != 0:
        if guess.shape[0] != nv:
            return lb, ub, BOX_GUESS
        for j in range(nv):
            if guess[j] < -1 or guess[j] > 1:
                return lb, ub, BOX_GUESS
    crossed = False
    for j in range(nv):
        lb[j] = min(max(lower[j], -big), big)
        ub[j] = min(max(upper[j], -big), big)
        if not lb[j] <= ub[j]:
            crossed = True
    if crossed:
        for j in range(nv):
            lb[j] = min(lb[j], 0.0)
            ub[j] = max(ub[j], 0.0)
        return lb, ub, BOX_CROSSED
    return lb, ub, BOX_OK


@_jit
def bounds_hold(lower: NDArray[np.float64], upper: NDArray[np.float64],
                qdot: NDArray[np.float64]) -> bool:
    """``lower <= qdot <= upper`` up to 1e-12 (1 + |qdot|), entry by entry (as :func:`rows_hold`).

    False when the shapes differ.
    """
    n = qdot.shape[0]
    if lower.shape[0] != n or upper.shape[0] != n:
        return False
    for j in range(n):
        v = qdot[j]
        tol = 1e-12 * (1.0 + abs(v))
        if v < lower[j] - tol or v > upper[j] + tol:
            return False
    return True


@_jit
def rows_hold(A: NDArray[np.float64], lower: NDArray[np.float64], upper: NDArray[np.float64],
              qdot: NDArray[np.float64]) -> bool:
    """``lower <= A qdot <= upper`` up to 1e-12 (1 + |A qdot|), row by row."""
    m, n = A.shape
    for i in range(m):
        v = 0.0
        for j in range(n):
            v += A[i, j] * qdot[j]
        tol = 1e-12 * (1.0 + abs(v))
        if v < lower[i] - tol or v > upper[i] + tol:
            return False
    return True


@_jit
def split_bounds(C: NDArray[np.float64], lower: NDArray[np.float64],
                 upper: NDArray[np.float64], big: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Rows with one entry +-1 merged into bounds ``lb <= x <= ub`` (others: ``keep``)."""
    m, n = C.shape
    lb = np.full(n, -big)
    ub = np.full(n, big)
    keep = np.ones(m, dtype=np.bool_)
    for i in range(m):
        col = -1
        count = 0
        for j in range(n):
            if C[i, j] != 0.0:
                count += 1
                col = j
        if count != 1 or abs(C[i, col]) != 1.0:
            continue
        keep[i] = False
        if C[i, col] > 0.0:
            lo, hi = lower[i], upper[i]
        else:
            lo, hi = -upper[i], -lower[i]
        lb[col] = max(lb[col], lo)
        ub[col] = min(ub[col], hi)
    return lb, ub, keep


@_jit
def daqp_inputs(J: NDArray[np.float64], r: NDArray[np.float64], offsets: NDArray[np.int64],
                G: NDArray[np.float64], glo: NDArray[np.float64], ghi: NDArray[np.float64],
                lb: NDArray[np.float64], ub: NDArray[np.float64], H: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                           NDArray[np.int32]]:
    """The rows, bounds and break points of DAQP's hierarchical mode.

    Bounds ``lb <= x <= ub`` and the rows G are the first (hard) level; each task
    level follows as ``H [U^T J_k; 0] x = H [U^T r_k; 0]`` (equal-norm rows, see
    :func:`equal_rows`; every level padded to H's size), then ``x = 0``.
    """
    nv = lb.shape[0]
    mg = G.shape[0]
    nl = offsets.shape[0] - 1
    mp = H.shape[0]
    m = mg + nl * mp + nv
    A = np.zeros((m, nv))
    lo = np.empty(nv + m)
    hi = np.empty(nv + m)
    lo[:nv] = lb
    hi[:nv] = ub
    A[:mg] = G
    lo[nv:nv + mg] = glo
    hi[nv:nv + mg] = ghi
    breaks = np.empty(nl + 2, dtype=np.int32)
    breaks[0] = nv + mg
    row = mg
    for k in range(nl):
        Jk = np.ascontiguousarray(J[offsets[k]:offsets[k + 1]])
        rk = r[offsets[k]:offsets[k + 1]]
        B, c = equal_rows(Jk, np.ascontiguousarray(rk), H)
        A[row:row + mp] = B
        lo[nv + row:nv + row + mp] = c
        hi[nv + row:nv + row + mp] = c
        row += mp
        breaks[k + 1] = nv + row
    for j in range(nv):
        A[row + j, j] = 1.0
    lo[nv + row:] = 0.0
    hi[nv + row:] = 0.0
    breaks[nl + 1] = nv + m
    return A, lo, hi, breaks


@_jit
def prepare_rows(C: NDArray[np.float64], lower: NDArray[np.float64],
                 upper: NDArray[np.float64], big: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_],
                            NDArray[np.float64], NDArray[np.float64], bool]:
    """Bounds clipped to +-big; rows with one entry +-1 merged into ``lb <= x <= ub``.

    Returns ``(lb, ub, keep, lo, hi, ordered)``: ``keep`` marks the other rows
    that bound anything (lo, hi their clipped bounds, all rows), ``ordered`` is
    False when a lower bound is above its upper bound.
    """
    m = C.shape[0]
    lo = np.empty(m)
    hi = np.empty(m)
    ordered = True
    for i in range(m):
        if lower[i] > upper[i]:
            ordered = False
        lo[i] = min(max(lower[i], -big), big)
        hi[i] = min(max(upper[i], -big), big)
    lb, ub, keep = split_bounds(C, lo, hi, big)
    for i in range(m):
        if keep[i] and lo[i] <= -big and hi[i] >= big:
            keep[i] = False
    return lb, ub, keep, lo, hi, ordered
