"""The strict-priority solve by Gram-Schmidt, compiled: the stack's fast solver.

For levels k = 1..L (rows ``offsets[k]:offsets[k+1]`` of the stacked Jacobian
``J_all`` and right-hand side ``r_all``), :func:`solve_with_scratch` writes the joint
velocity of either projection (:mod:`pinodual.control.stack`, eqs. (4)/(9) and
Siciliano-Slotine), damped or not. Each level is solved once by the same few
helpers:

- :func:`span`: orthonormal rows Q spanning the level's rows projected off the rows
  above (``Qa``), as ``B = C Q`` with C lower triangular: two-pass Gram-Schmidt
  (:func:`orthonormalise`), or its rank-revealing form (:func:`orthonormalise_rr`)
  when rank loss is possible; -1 when the level is too ill-conditioned (infinity-norm
  condition number above ``cond_limit``), and the caller hands over to the SVD
  (:mod:`pinodual.control.priority.svd`);
- :func:`apply_pinv`: ``B^+ r`` from that factorisation (triangular solve, or
  Householder least squares on the kept rows);
- :func:`damped_solve`: ``B^T (B B^T + lambda^2 I)^{-1} r`` by Cholesky.

The constrained solver re-solves a held active set with :func:`solve_with_scratch`
(:func:`pinodual.control.active_set.held_solve`). Small dense products are loops:
for 3x3 to 14x14 matrices that is faster than a BLAS call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pinodual.control.views import bare1, bare2
from pinodual.kinematics.kernels import rows_at

__all__ = ["COND_LIMIT", "DROP_TOL", "apply_pinv", "damped_solve", "orthonormalise",
           "orthonormalise_rr", "solve_scratch_size", "solve_with_scratch", "span",
           "stack_solve"]

COND_LIMIT = 1e6
"""Largest infinity-norm condition number the fast solver accepts; above it the
stack falls back to the rank-revealing SVD (pinodual.control.priority.svd)."""

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
# The rank-revealing path (only for levels the exact-arithmetic path cannot take) may
# reorder sums: its results are compared with the SVD's, not with earlier versions.
_jit_reassoc = njit(cache=True, nogil=True, fastmath={"reassoc", "contract"},
                    error_model="numpy")


DROP_TOL = 1e-13
"""A row whose residual after Gram-Schmidt is at most this (absolute) depends on the
rows above it: the rank-revealing path drops it (the SVD path drops such directions
too: their singular values are below its absolute threshold 1e-12)."""


@_jit
def _selection_rows(rows: np.ndarray, r0: int, m: int, mark: np.ndarray) -> bool:
    """Whether rows r0:r0+m are distinct rows of the identity (mark[:, 0]: scratch)."""
    n = rows.shape[1]
    for i in range(m):
        col = -1
        for c in range(n):
            v = rows[r0 + i, c]
            if v == 1.0 and col < 0:
                col = c
            elif v != 0.0:
                return False
        if col < 0:
            return False
        for j in range(i):
            if mark[j, 0] == col:
                return False
        mark[i, 0] = col
    return True


@_jit
def orthonormalise(
    rows: np.ndarray, r0: int, m: int, Qa: np.ndarray, ka: int, Q: np.ndarray, C: np.ndarray,
    B: np.ndarray, cond_limit: float, Ci: np.ndarray,
) -> bool:
    """Gram-Schmidt (two passes) of ``rows`` against Qa[:ka], then among themselves.

    Writes B = rows projected off span(Qa[:ka]) (i.e. rows @ N), and B = C Q with
    C lower triangular (m x m) and Q (m x n) orthonormal rows. Returns False when
    C's infinity-norm condition number exceeds ``cond_limit`` (near rank loss).
    ``rows`` are rows r0:r0+m of the first argument; Q, C, B and the scratch ``Ci``
    may be larger than m rows (only their first m rows and columns are used).
    """
    n = rows.shape[1]
    if ka == 0 and _selection_rows(rows, r0, m, C):
        # distinct rows of the identity (joint and posture tasks): the passes below
        # subtract exact zeros, so B = Q = rows and C = I, with cond(C) = 1
        for i in range(m):
            for c in range(n):
                B[i, c] = rows[r0 + i, c]
                Q[i, c] = rows[r0 + i, c]
            for j in range(m):
                C[i, j] = 0.0
            C[i, i] = 1.0
        return 1.0 <= cond_limit
    for i in range(m):
        for c in range(n):
            B[i, c] = rows[r0 + i, c]
        for _ in range(2):
            for j in range(ka):
                s = 0.0
                for c in range(n):
                    s += B[i, c] * Qa[j, c]
                for c in range(n):
                    B[i, c] -= s * Qa[j, c]
    for i in range(m):
        for j in range(m):
            C[i, j] = 0.0
        for c in range(n):
            Q[i, c] = B[i, c]
        for _ in range(2):
            for j in range(i):
                s = 0.0
                for c in range(n):
                    s += Q[i, c] * Q[j, c]
                C[i, j] += s
                for c in range(n):
                    Q[i, c] -= s * Q[j, c]
        rho = 0.0
        for c in range(n):
            rho += Q[i, c] * Q[i, c]
        rho = math.sqrt(rho)
        C[i, i] = rho
        if rho <= DROP_TOL:  # a dependent row: see orthonormalise_rr
            return False
        for c in range(n):
            Q[i, c] /= rho
    # infinity-norm condition number of C (lower triangular), via its inverse
    for i in range(m):
        Ci[i, i] = 1.0 / C[i, i]
        for j in range(i):
            s = 0.0
            for k in range(j, i):
                s += C[i, k] * Ci[k, j]
            Ci[i, j] = -s / C[i, i]
    nC = 0.0
    nCi = 0.0
    for i in range(m):
        a = 0.0
        b = 0.0
        for j in range(i + 1):
            a += abs(C[i, j])
            b += abs(Ci[i, j])
        nC = max(nC, a)
        nCi = max(nCi, b)
    return nC * nCi <= cond_limit


@_jit
def _lower_solve(C: np.ndarray, r: np.ndarray, z: np.ndarray, m: int) -> None:
    for i in range(m):
        s = r[i]
        for j in range(i):
            s -= C[i, j] * z[j]
        z[i] = s / C[i, i]


@_jit
def _min_norm_solution(Q: np.ndarray, C: np.ndarray, r: np.ndarray, x: np.ndarray,
                       z: np.ndarray, m: int) -> None:
    """Write B^+ r into x, for B = C Q (C lower triangular m x m, Q m orthonormal rows)."""
    n = Q.shape[1]
    _lower_solve(C, r, z, m)
    for c in range(n):
        s = 0.0
        for i in range(m):
            s += Q[i, c] * z[i]
        x[c] = s


@_jit
def damped_solve(B: np.ndarray, b0: int, m: int, r: np.ndarray, lam: float, x: np.ndarray,
         G: np.ndarray, L: np.ndarray, z: np.ndarray, y: np.ndarray) -> bool:
    """X = B^T (B B^T + lam^2 I)^{-1} r by Cholesky, B rows b0:b0+m; False if not definite.

    G, L (>= m x m), z, y (>= m) are scratch.
    """
    n = B.shape[1]
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for c in range(n):
                s += B[b0 + i, c] * B[b0 + j, c]
            G[i, j] = s
        G[i, i] += lam * lam
    for i in range(m):
        for j in range(i + 1):
            s = G[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if s <= 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    _lower_solve(L, r, z, m)
    for i in range(m - 1, -1, -1):
        s = z[i]
        for k in range(i + 1, m):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]
    for c in range(n):
        s = 0.0
        for i in range(m):
            s += B[b0 + i, c] * y[i]
        x[c] = s
    return True


@_jit_reassoc
def orthonormalise_rr(
    rows: np.ndarray, r0: int, m: int, Qa: np.ndarray, ka: int, Q: np.ndarray, C: np.ndarray,
    B: np.ndarray, cond_limit: float, Ci: np.ndarray, kept: np.ndarray, b_ready: bool,
) -> int:
    """Rank-revealing :func:`orthonormalise`: dependent rows are dropped, not fatal.

    Writes B = rows projected off span(Qa[:ka]); Q[:kr] orthonormal rows spanning
    B's rows; C (m x m) with B = C[:, :kr] Q[:kr] up to residuals of at most
    DROP_TOL per dropped row; kept[p] the row of B that gave Q[p]. Returns kr, or
    -1 when the kept part is ill-conditioned (its infinity-norm condition number,
    counted with every row's coefficients, above ``cond_limit``; or its smallest
    singular value possibly below 1e-9), or when more than 100 rows make the
    dropped residuals' norm bound too loose. The caller then uses the SVD.
    ``b_ready``: B already holds the projected rows (a failed :func:`orthonormalise`
    of the same rows wrote them). Rows and buffers as in :func:`orthonormalise`.
    """
    n = rows.shape[1]
    for i in range(0 if b_ready else m):
        for c in range(n):
            B[i, c] = rows[r0 + i, c]
        for _ in range(2):
            for j in range(ka):
                s = 0.0
                for c in range(n):
                    s += B[i, c] * Qa[j, c]
                for c in range(n):
                    B[i, c] -= s * Qa[j, c]
    if m > 100:
        return -1
    kr = 0
    for i in range(m):
        for j in range(m):
            C[i, j] = 0.0
        for c in range(n):
            Q[kr, c] = B[i, c]
        for _ in range(2):
            for j in range(kr):
                s = 0.0
                for c in range(n):
                    s += Q[kr, c] * Q[j, c]
                C[i, j] += s
                for c in range(n):
                    Q[kr, c] -= s * Q[j, c]
        rho = 0.0
        for c in range(n):
            rho += Q[kr, c] * Q[kr, c]
        rho = math.sqrt(rho)
        if rho <= DROP_TOL:
            continue
        C[i, kr] = rho
        for c in range(n):
            Q[kr, c] /= rho
        kept[kr] = i
        kr += 1
        if ka + kr == n and i < m - 1:
            # with Qa[:ka], the space is full: every later row is dependent
            for i2 in range(i + 1, m):
                for j in range(m):
                    C[i2, j] = 0.0
                for j in range(kr):
                    s = 0.0
                    for c in range(n):
                        s += B[i2, c] * Q[j, c]
                    C[i2, j] = s
            break
    if kr == 0:
        return 0
    # T[p, q] = C[kept[p], q] is lower triangular: its inverse into Ci
    for p in range(kr):
        ip = int(kept[p])
        Ci[p, p] = 1.0 / C[ip, p]
        for q in range(p):
            s = 0.0
            for k in range(q, p):
                s += C[ip, k] * Ci[k, q]
            Ci[p, q] = -s / C[ip, p]
    nC = 0.0
    for i in range(m):
        a = 0.0
        for j in range(kr):
            a += abs(C[i, j])
        nC = max(nC, a)
    nCi = 0.0
    for p in range(kr):
        b = 0.0
        for q in range(p + 1):
            b += abs(Ci[p, q])
        nCi = max(nCi, b)
    if nC * nCi > cond_limit or 1.0 / (math.sqrt(kr) * nCi) < 1e-9:
        return -1
    return kr


@_jit_reassoc
def _lstsq_solution(Q: np.ndarray, C: np.ndarray, kr: int, m: int, r: np.ndarray,
                    x: np.ndarray, A: np.ndarray, b: np.ndarray, d: np.ndarray) -> bool:
    """X = Q[:kr]^T z, z = argmin |C[:, :kr] z - r| (Householder QR), i.e. x = B^+ r.

    A (>= m x m), b, d (>= m) are scratch. False when C[:m, :kr] is rank-deficient.
    """
    n = Q.shape[1]
    for i in range(m):
        b[i] = r[i]
        for j in range(kr):
            A[i, j] = C[i, j]
    for j in range(kr):
        s = 0.0
        for i in range(j, m):
            s += A[i, j] * A[i, j]
        norm = math.sqrt(s)
        if norm == 0.0:
            return False
        alpha = -norm if A[j, j] > 0.0 else norm
        A[j, j] -= alpha
        vn = 0.0
        for i in range(j, m):
            vn += A[i, j] * A[i, j]
        d[j] = alpha
        if vn > 0.0:
            for c in range(j + 1, kr):
                s = 0.0
                for i in range(j, m):
                    s += A[i, j] * A[i, c]
                f = 2.0 * s / vn
                for i in range(j, m):
                    A[i, c] -= f * A[i, j]
            s = 0.0
            for i in range(j, m):
                s += A[i, j] * b[i]
            f = 2.0 * s / vn
            for i in range(j, m):
                b[i] -= f * A[i, j]
    for j in range(kr - 1, -1, -1):
        s = b[j]
        for c in range(j + 1, kr):
            s -= A[j, c] * b[c]
        b[j] = s / d[j]
    for c in range(n):
        s = 0.0
        for p in range(kr):
            s += Q[p, c] * b[p]
        x[c] = s
    return True


@_jit
def span(J: np.ndarray, r0: int, m: int, Qa: np.ndarray, ka: int, Q: np.ndarray,
          C: np.ndarray, B: np.ndarray, cond_limit: float, Ci: np.ndarray, kept: np.ndarray,
          exact_first: bool) -> int:
    """Orthonormal rows Q spanning J projected off Qa[:ka]: how many, or -1.

    m (all rows) when :func:`orthonormalise` succeeds (``exact_first``: worth
    trying, rank loss is not certain), else what :func:`orthonormalise_rr`
    keeps; -1 when neither applies (the caller hands over to the SVD).
    """
    if exact_first and orthonormalise(J, r0, m, Qa, ka, Q, C, B, cond_limit, Ci):
        return m
    kr = orthonormalise_rr(J, r0, m, Qa, ka, Q, C, B, cond_limit, Ci, kept, exact_first)
    return -1 if kr == m else kr


@_jit
def apply_pinv(Q: np.ndarray, C: np.ndarray, kq: int, m: int, r: np.ndarray, x: np.ndarray,
                z: np.ndarray, A: np.ndarray, b: np.ndarray, d: np.ndarray) -> bool:
    """Write B^+ r into x, for B = C[:m, :kq] Q[:kq] as :func:`span` left it."""
    if kq == m:
        _min_norm_solution(Q, C, r, x, z, m)
        return True
    return _lstsq_solution(Q, C, kq, m, r, x, A, b, d)


@_jit
def solve_scratch_size(n: int, m_max: int) -> int:
    """Length of the scratch array :func:`stack_solve` needs for nv = n, levels <= m_max rows."""
    return n + 4 * m_max * n + 6 * m_max * m_max + 6 * m_max


@_jit
def solve_with_scratch(
    J_all: np.ndarray, r_all: np.ndarray, offsets: np.ndarray, siciliano: bool,
    damping: float, qdot: np.ndarray, Qa: np.ndarray, cond_limit: float, ws: np.ndarray,
) -> int:
    """:func:`stack_solve` with its scratch ``ws`` from the caller; -1: wrong shapes."""
    n = J_all.shape[1]
    L = offsets.shape[0] - 1
    m_max = 0
    for k in range(L):
        if offsets[k + 1] <= offsets[k]:
            return -1
        m_max = max(m_max, offsets[k + 1] - offsets[k])
    if (L < 1 or offsets[0] != 0 or offsets[L] != J_all.shape[0]
            or r_all.shape[0] != J_all.shape[0] or qdot.shape[0] != n or Qa.shape[0] != n
            or Qa.shape[1] != n or ws.shape[0] < solve_scratch_size(n, m_max)
            or not (J_all.flags.c_contiguous and r_all.flags.c_contiguous
                    and qdot.flags.c_contiguous and Qa.flags.c_contiguous
                    and ws.flags.c_contiguous)):
        return -1
    # views of bare (not reference-counted) arrays cost nothing; the checks above keep
    # every view below inside its array
    J_all, r_all, qdot, Qa, ws = bare2(J_all), bare1(r_all), bare1(qdot), bare2(Qa), \
        bare1(ws)
    mn = m_max * n
    mm = m_max * m_max
    x = ws[0:n]
    o = n
    # every scratch matrix once, at its largest size (views cost; levels use their corner)
    Qm = rows_at(ws, o, m_max, n)
    Bm = rows_at(ws, o + mn, m_max, n)
    Qjm = rows_at(ws, o + 2 * mn, m_max, n)
    Bjm = rows_at(ws, o + 3 * mn, m_max, n)
    o += 4 * mn
    Cm = rows_at(ws, o, m_max, m_max)
    Cjm = rows_at(ws, o + mm, m_max, m_max)
    Cim = rows_at(ws, o + 2 * mm, m_max, m_max)
    Gm = rows_at(ws, o + 3 * mm, m_max, m_max)
    Lm = rows_at(ws, o + 4 * mm, m_max, m_max)
    o += 5 * mm
    z, wy, rhs = ws[o:o + m_max], ws[o + m_max:o + 2 * m_max], ws[o + 2 * m_max:o + 3 * m_max]
    o += 3 * m_max
    Am = rows_at(ws, o, m_max, m_max)
    o += mm
    wb, wd, wkept = ws[o:o + m_max], ws[o + m_max:o + 2 * m_max], ws[o + 2 * m_max:o + 3 * m_max]
    for c in range(n):
        qdot[c] = 0.0
    ka = 0
    for k in range(L):
        if ka == n:
            # the levels above span every joint: N_k = 0, so this level and every level
            # below add exactly nothing (N J^+ r = 0, (J N)^+ = 0, damped or not)
            break
        o0 = offsets[k]
        m = offsets[k + 1] - o0
        last = k == L - 1
        if siciliano:
            for i in range(m):
                s = r_all[o0 + i]
                for c in range(n):
                    s -= J_all[o0 + i, c] * qdot[c]
                rhs[i] = s
        else:
            for i in range(m):
                rhs[i] = r_all[o0 + i]
        kq = m  # rows of Q spanning this level's projected rows
        reuse = False
        Q = Qm
        # Phase 0: this level's step x (siciliano: of J N, paper: of J); phase 1 (paper,
        # above the last level): the rows spanning J N. One call site per helper.
        for phase in range(2):
            if phase == 1 and (siciliano or last or reuse):
                break
            basis = siciliano or phase == 1
            kb = ka if basis else 0
            Qx = Qm if basis else Qjm
            Cx = Cm if basis else Cjm
            Bx = Bm if basis else Bjm
            cnt = m
            if phase == 1 or siciliano or damping == 0.0:
                cnt = span(J_all, o0, m, Qa, kb, Qx, Cx, Bx, cond_limit, Cim, wkept,
                            kb + m <= n)
            if phase == 1:
                if cnt < 0:
                    return k
                kq = cnt
                continue
            if damping > 0.0:
                if siciliano:
                    ok = damped_solve(Bx, 0, m, rhs, damping, x, Gm, Lm, z, wy)
                else:
                    ok = damped_solve(J_all, o0, m, rhs, damping, x, Gm, Lm, z, wy)
                if not ok:
                    return k
                if siciliano and cnt < 0 and not last:
                    return k
            elif cnt < 0 or not apply_pinv(Qx, Cx, cnt, m, rhs, x, z, Am, wb, wd):
                return k
            if siciliano:
                kq = cnt
            else:
                # project onto the null space of the levels above: x -= Qa^T Qa x
                for j in range(ka):
                    s = 0.0
                    for c in range(n):
                        s += Qa[j, c] * x[c]
                    for c in range(n):
                        x[c] -= s * Qa[j, c]
                # against an empty basis the row basis is this very computation
                reuse = ka == 0 and damping == 0.0
                if reuse:
                    kq = cnt
        if reuse:
            Q = Qjm
        if not last and ka + kq > n:
            return k
        for c in range(n):
            qdot[c] += x[c]
        if not last:
            for i in range(kq):
                for c in range(n):
                    Qa[ka + i, c] = Q[i, c]
            ka += kq
    return L


@_jit
def stack_solve(
    J_all: np.ndarray, r_all: np.ndarray, offsets: np.ndarray, siciliano: bool,
    damping: float, qdot: np.ndarray, Qa: np.ndarray, cond_limit: float,
) -> int:
    """Strict-priority joint velocity (stack.TaskStack; its SVD path is the robust fallback).

    Levels are rows offsets[k]:offsets[k+1] of J_all / r_all. Returns the number
    of levels solved: fewer than the number of levels means a (projected)
    Jacobian was too ill-conditioned here and the caller must use the SVD path;
    -1 means the arrays do not fit together (nothing solved).
    """
    n = J_all.shape[1]
    m_max = 1
    for k in range(offsets.shape[0] - 1):
        m_max = max(m_max, offsets[k + 1] - offsets[k])
    return solve_with_scratch(J_all, r_all, offsets, siciliano, damping, qdot, Qa, cond_limit,
                  np.empty(solve_scratch_size(n, m_max)))


