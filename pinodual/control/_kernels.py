"""Compiled (numba) kernels of the control step: the one implementation of each formula.

The public functions and classes of :mod:`pinodual.control` call these; the
tests compare them with independent plain-numpy re-statements written from the
paper and textbooks (``tests/reference.py``, ``tests/test_kernels.py``). They
exist to remove Python overhead from the step (see docs/performance.md).
Arrays are written in place into buffers the caller owns. Small dense products
are written as loops: for 3x3 to 14x14 matrices that is faster than a BLAS call
and needs no SciPy.

The frame kernels (:func:`frames_into`, :func:`frame_terms`, eq. (10)'s
:func:`orientation_error_into`, :func:`copy_finite`) belong to the kinematics layer
(:mod:`pinodual.kinematics.kernels`); they are imported here for the compiled step
and still importable from this module. numba does not see a change of that file in
the cache of this one: after editing it, delete both folders' ``__pycache__``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from pinodual.control.compiled import call_address
from pinodual.control.plan import (
    FRAME_SCRATCH,
    GAIN,
    HDR,
    HEADER,
    IT,
    ITEM_INTS,
    PHASE,
    STEP,
    TASK,
)
from pinodual.kinematics.kernels import as_f64_pointer as _as_f64_pointer
from pinodual.kinematics.kernels import as_i64_pointer as _as_i64_pointer
from pinodual.kinematics.kernels import (
    copy_finite,
    frame_terms,
    frames_into,
    orientation_error_into,
)
from pinodual.kinematics.kernels import frame_terms_with_scratch as _frame_terms
from pinodual.kinematics.kernels import rows_at as _rows_at

__all__ = [
    "COND_LIMIT",
    "NIPID_PARAMS",
    "all_finite",
    "copy_finite",
    "copy_target",
    "frame_terms",
    "frames_into",
    "gain_into",
    "joint_terms",
    "nipid_prepare",
    "nipid_step",
    "orientation_error_into",
    "planned_frames",
    "planned_step",
    "planned_terms",
    "solve_scratch_size",
    "solve_with_scratch",
    "stack_solve",
    "stack_step",
    "step_from_q",
]

COND_LIMIT = 1e6
"""Largest infinity-norm condition number the fast solver accepts; above it the
stack falls back to the rank-revealing SVD (pinodual.control.linalg)."""

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
# The rank-revealing path (only for levels the exact-arithmetic path cannot take) may
# reorder sums: its results are compared with the SVD's, not with earlier versions.
_jit_reassoc = njit(cache=True, nogil=True, fastmath={"reassoc", "contract"},
                    error_model="numpy")


@_jit
def all_finite(x: np.ndarray) -> bool:
    """Return True if every entry of the 1-D array ``x`` is finite."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@_jit
def gain_into(K: np.ndarray, e: np.ndarray, xd: np.ndarray, u: np.ndarray,
              r: np.ndarray) -> bool:
    """Write u = K * e (K a vector, one gain per component) and r = xd + u, in place.

    Returns False (nothing written) when the lengths differ.
    """
    m = e.shape[0]
    if K.shape[0] != m or xd.shape[0] != m or u.shape[0] != m or r.shape[0] != m:
        return False
    for i in range(m):
        ui = K[i] * e[i]
        u[i] = ui
        r[i] = xd[i] + ui
    return True


@_jit
def joint_terms(q: np.ndarray, idx: np.ndarray, target: np.ndarray, e: np.ndarray) -> bool:
    """e[i] = target[i] - q[idx[i]] (1-DoF joints: the configuration difference) [rad].

    Returns False (nothing written) when the lengths differ or an index is outside q.
    """
    m = idx.shape[0]
    if target.shape[0] != m or e.shape[0] != m:
        return False
    for i in range(m):
        if idx[i] < 0 or idx[i] >= q.shape[0]:
            return False
    for i in range(m):
        e[i] = target[i] - q[idx[i]]
    return True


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
def _orthonormalise(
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
        if rho <= DROP_TOL:  # a dependent row: see _orthonormalise_rr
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
def _dls(B: np.ndarray, b0: int, m: int, r: np.ndarray, lam: float, x: np.ndarray,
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
def _orthonormalise_rr(
    rows: np.ndarray, r0: int, m: int, Qa: np.ndarray, ka: int, Q: np.ndarray, C: np.ndarray,
    B: np.ndarray, cond_limit: float, Ci: np.ndarray, kept: np.ndarray, b_ready: bool,
) -> int:
    """Rank-revealing :func:`_orthonormalise`: dependent rows are dropped, not fatal.

    Writes B = rows projected off span(Qa[:ka]); Q[:kr] orthonormal rows spanning
    B's rows; C (m x m) with B = C[:, :kr] Q[:kr] up to residuals of at most
    DROP_TOL per dropped row; kept[p] the row of B that gave Q[p]. Returns kr, or
    -1 when the kept part is ill-conditioned (its infinity-norm condition number,
    counted with every row's coefficients, above ``cond_limit``; or its smallest
    singular value possibly below 1e-9), or when more than 100 rows make the
    dropped residuals' norm bound too loose. The caller then uses the SVD.
    ``b_ready``: B already holds the projected rows (a failed :func:`_orthonormalise`
    of the same rows wrote them). Rows and buffers as in :func:`_orthonormalise`.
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
def _span(J: np.ndarray, r0: int, m: int, Qa: np.ndarray, ka: int, Q: np.ndarray,
          C: np.ndarray, B: np.ndarray, cond_limit: float, Ci: np.ndarray, kept: np.ndarray,
          exact_first: bool) -> int:
    """Orthonormal rows Q spanning J projected off Qa[:ka]: how many, or -1.

    m (all rows) when :func:`_orthonormalise` succeeds (``exact_first``: worth
    trying, rank loss is not certain), else what :func:`_orthonormalise_rr`
    keeps; -1 when neither applies (the caller hands over to the SVD).
    """
    if exact_first and _orthonormalise(J, r0, m, Qa, ka, Q, C, B, cond_limit, Ci):
        return m
    kr = _orthonormalise_rr(J, r0, m, Qa, ka, Q, C, B, cond_limit, Ci, kept, exact_first)
    return -1 if kr == m else kr


@_jit
def _apply_pinv(Q: np.ndarray, C: np.ndarray, kq: int, m: int, r: np.ndarray, x: np.ndarray,
                z: np.ndarray, A: np.ndarray, b: np.ndarray, d: np.ndarray) -> bool:
    """Write B^+ r into x, for B = C[:m, :kq] Q[:kq] as :func:`_span` left it."""
    if kq == m:
        _min_norm_solution(Q, C, r, x, z, m)
        return True
    return _lstsq_solution(Q, C, kq, m, r, x, A, b, d)


@_jit
def _bare1(w: np.ndarray) -> np.ndarray:
    """The C-contiguous 1-D ``w`` as an array without reference counting (its views are free).

    Only for use while ``w`` itself is alive (inside the call that received it).
    """
    return carray(_as_f64_pointer(w.ctypes.data), (w.shape[0],))


@_jit
def _bare2(w: np.ndarray) -> np.ndarray:
    """:func:`_bare1` for a C-contiguous 2-D array."""
    return carray(_as_f64_pointer(w.ctypes.data), (w.shape[0], w.shape[1]))


@_jit
def _bare3(w: np.ndarray) -> np.ndarray:
    """:func:`_bare1` for a C-contiguous 3-D array."""
    return carray(_as_f64_pointer(w.ctypes.data), (w.shape[0], w.shape[1], w.shape[2]))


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
    J_all, r_all, qdot, Qa, ws = _bare2(J_all), _bare1(r_all), _bare1(qdot), _bare2(Qa), \
        _bare1(ws)
    mn = m_max * n
    mm = m_max * m_max
    x = ws[0:n]
    o = n
    # every scratch matrix once, at its largest size (views cost; levels use their corner)
    Qm = _rows_at(ws, o, m_max, n)
    Bm = _rows_at(ws, o + mn, m_max, n)
    Qjm = _rows_at(ws, o + 2 * mn, m_max, n)
    Bjm = _rows_at(ws, o + 3 * mn, m_max, n)
    o += 4 * mn
    Cm = _rows_at(ws, o, m_max, m_max)
    Cjm = _rows_at(ws, o + mm, m_max, m_max)
    Cim = _rows_at(ws, o + 2 * mm, m_max, m_max)
    Gm = _rows_at(ws, o + 3 * mm, m_max, m_max)
    Lm = _rows_at(ws, o + 4 * mm, m_max, m_max)
    o += 5 * mm
    z, wy, rhs = ws[o:o + m_max], ws[o + m_max:o + 2 * m_max], ws[o + 2 * m_max:o + 3 * m_max]
    o += 3 * m_max
    Am = _rows_at(ws, o, m_max, m_max)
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
                cnt = _span(J_all, o0, m, Qa, kb, Qx, Cx, Bx, cond_limit, Cim, wkept,
                            kb + m <= n)
            if phase == 1:
                if cnt < 0:
                    return k
                kq = cnt
                continue
            if damping > 0.0:
                if siciliano:
                    ok = _dls(Bx, 0, m, rhs, damping, x, Gm, Lm, z, wy)
                else:
                    ok = _dls(J_all, o0, m, rhs, damping, x, Gm, Lm, z, wy)
                if not ok:
                    return k
                if siciliano and cnt < 0 and not last:
                    return k
            elif cnt < 0 or not _apply_pinv(Qx, Cx, cnt, m, rhs, x, z, Am, wb, wd):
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


@_jit
def _nipid_core(S: np.ndarray, P: np.ndarray, e: np.ndarray, xd: np.ndarray,
                r: np.ndarray, u: np.ndarray) -> int:
    dim = e.shape[0]
    if (S.shape[0] != dim or P.shape[0] < 6
            or (xd.shape[0] != 0 and (xd.shape[0] != dim or r.shape[0] != dim))
            or (u.shape[0] != 0 and u.shape[0] != dim)):
        return -2
    for j in range(dim):
        if not (abs(S[j, 0]) + abs(S[j, 1]) + abs(S[j, 2]) > 0.0):
            return j
    u_max = P[3]
    for j in range(dim):
        ej = e[j]
        e1 = S[j, 3]
        y0 = P[4] * ej
        y1 = ej - e1
        y2 = P[5] * (ej - 2.0 * e1 + S[j, 4])
        w0, w1, w2 = S[j, 0], S[j, 1], S[j, 2]
        norm = abs(w0) + abs(w1) + abs(w2)
        uj = S[j, 5] + S[j, 6] * (w0 * y0 + w1 * y1 + w2 * y2) / norm
        if u_max > 0.0:
            if uj > u_max:
                uj = u_max
            elif uj < -u_max:
                uj = -u_max
        a = ej * uj
        S[j, 0] = w0 + P[0] * a * y0
        S[j, 1] = w1 + P[1] * a * y1
        S[j, 2] = w2 + P[2] * a * y2
        S[j, 4] = e1
        S[j, 3] = ej
        S[j, 5] = uj
        if xd.shape[0] == dim:
            r[j] = xd[j] + uj
        if u.shape[0] == dim:
            u[j] = uj
    return -1


@_jit
def nipid_step(S: np.ndarray, P: np.ndarray, e: np.ndarray, xd: np.ndarray,
               r: np.ndarray, u: np.ndarray) -> int:
    """One step of eqs. (5)-(8) in place (gains.nipid.NIPID), and r = xd + u(t).

    ``S`` (dim x 7) holds per component [w1, w2, w3, e(t-1), e(t-2), u(t-1), K_PID];
    ``P`` = [eta_i, eta_p, eta_d, u_max (0: none), s1, s3, ...], where ``s1`` and ``s3``
    scale the inputs y1 and y3 (1 and 1 for the paper's equations). Pass ``xd``
    of length 0 to skip ``r``, and ``u`` of length 0 not to copy u(t) out.
    Returns the first component whose weights sum to zero (nothing is changed
    then), -2 when the lengths do not match (nothing is changed), or -1.
    """
    return _nipid_core(S, P, e, xd, r, u)


NIPID_PARAMS = 9
"""Length of an NI-PID parameter array: [eta_i, eta_p, eta_d, u_max, s1, s3, started,
history "first" (1/0), time-scaled inputs (1/0)]."""


@_jit
def nipid_prepare(S: np.ndarray, P: np.ndarray, e: np.ndarray, dt: float) -> bool:
    """Start-of-step bookkeeping of an NI-PID provider (``NIPID_PARAMS`` entries in P).

    At the first step with history "first", e(t-1) = e(t-2) = e; with time-scaled
    inputs, s1 = dt. Returns False (nothing changed) when the shapes do not fit.
    """
    dim = e.shape[0]
    if S.shape[0] != dim or S.shape[1] != 7 or P.shape[0] != NIPID_PARAMS:
        return False
    if P[6] == 0.0:
        P[6] = 1.0
        if P[7] != 0.0:
            for j in range(dim):
                S[j, 3] = e[j]
                S[j, 4] = e[j]
    if P[8] != 0.0:
        P[4] = dt
    return True


# -- the whole step after the kinematics: one compiled call (stack.TaskStack) ---------------
# The plan (an int64 array) and the float64 workspace W are laid out as
# pinodual.control.plan declares (HDR, IT: each field's slot). Targets, joint targets,
# gains, NI-PID states and the parameters of user functions are read where their owners
# keep them, by address: the stack holds a reference to each of those arrays for as long
# as the plan exists.


@_jit
def _region_ok(W: np.ndarray, start: int, size: int) -> bool:
    return start >= 0 and size >= 0 and start + size <= W.shape[0]


@_jit
def _items_ok(plan: np.ndarray, o_it: int, n_items: int, m: int, k: int, nv: int,
              nq: int) -> bool:
    """Every item's rows, kinds and indices fit the plan, the state and the workspace."""
    for it in range(n_items):
        b = o_it + it * ITEM_INTS
        row = plan[b + IT.row]
        dim = plan[b + IT.dim]
        if row < 0 or dim < 1 or row + dim > m:
            return False
        kind = plan[b + IT.task]
        if kind == TASK.frame:
            f = plan[b + IT.frame]
            ref = plan[b + IT.reference]
            if f < 0 or f >= k or ref < -1 or ref >= k or plan[b + IT.r1] - plan[b + IT.r0] != dim:
                return False
        elif kind == TASK.joint:
            o = plan[b + IT.joints]
            if o < HEADER or o + dim > plan.shape[0]:
                return False
            for i in range(dim):
                if plan[o + i] < 0 or plan[o + i] >= nv or plan[o + i] >= nq:
                    return False
        elif kind == TASK.compiled:
            nf = plan[b + IT.n_frames]
            if plan[b + IT.function] == 0 or nf < 0 or plan[b + IT.n_params] < 0:
                return False
            frames = carray(_as_i64_pointer(plan[b + IT.frames]), (nf,))
            for i in range(nf):
                if frames[i] < 0 or frames[i] >= k:
                    return False
        elif kind != TASK.external:
            return False
        g = plan[b + IT.gain]
        if g == GAIN.compiled:
            if plan[b + IT.gain_function] == 0 or plan[b + IT.gain_size] < 0:
                return False
        elif g != GAIN.external and g != GAIN.fixed and g != GAIN.nipid:
            return False
    return True


@_jit
def stack_step(Hs: np.ndarray, Js: np.ndarray, q: np.ndarray, plan: np.ndarray,
               W: np.ndarray, t: float, dt: float, siciliano: bool, damping: float,
               cond_limit: float, phase: int = 0) -> int:
    """Terms, gains, weights and the strict-priority solution of a planned stack, in place.

    ``Hs`` (k x 4 x 4), ``Js`` (k x 6 x nv) and ``q`` are the kinematic state's
    placements, LOCAL_WORLD_ALIGNED Jacobians and configuration; ``t`` [s] the
    time, ``dt`` [s] the step. Task rows of kind ``TASK.frame`` are
    :func:`frame_terms`, ``TASK.joint`` :func:`joint_terms` with the selection
    Jacobian, ``TASK.compiled`` the user function whose address the item holds,
    ``TASK.external`` were written by the caller; gains of kind ``GAIN.fixed`` are
    :func:`gain_into`, ``GAIN.nipid`` :func:`nipid_prepare` then :func:`nipid_step`,
    ``GAIN.compiled`` the user function (then r = xd + u), ``GAIN.external`` were
    applied by the caller. Weighted rows of J and r are then scaled by
    sqrt(weight), and :func:`stack_solve` writes qdot. Returns its result (levels
    solved), ``STEP.gain_failed`` (the item and component are in the plan's
    header; the tasks before it have stepped), ``STEP.terms_failed`` (a user's
    terms function returned False; the item is in the header) or
    ``STEP.bad_plan`` (nothing done) when an array does not fit the plan.

    ``phase`` (:data:`~pinodual.control.plan.PHASE`): ``all``; ``terms``, only the
    terms of the compiled tasks (returns 0), for a caller that then computes the
    tasks and gains outside the compiled step; ``rest``, the gains, weights and
    solution with every term in place.
    """
    if plan.shape[0] < HEADER:
        return STEP.bad_plan
    n_items = plan[HDR.items]
    L = plan[HDR.levels]
    nv = plan[HDR.nv]
    m = plan[HDR.m]
    k = Hs.shape[0]
    o_off = plan[HDR.offsets]
    o_it = plan[HDR.item0]
    ssize = plan[HDR.ssize]
    if (W.shape[0] != plan[HDR.wsize] or n_items < 1 or L < 1 or m < 1 or nv < 1
            or o_off < HEADER or o_off + L + 1 > plan.shape[0] or o_it < HEADER
            or o_it + n_items * ITEM_INTS > plan.shape[0]
            or Hs.shape[1] != 4 or Hs.shape[2] != 4 or Js.shape[0] != k
            or Js.shape[1] != 6 or Js.shape[2] != nv
            or not _region_ok(W, plan[HDR.e], m) or not _region_ok(W, plan[HDR.J], m * nv)
            or not _region_ok(W, plan[HDR.xd], m) or not _region_ok(W, plan[HDR.r], m)
            or not _region_ok(W, plan[HDR.u], m) or not _region_ok(W, plan[HDR.qdot], nv)
            or not _region_ok(W, plan[HDR.Qa], nv * nv)
            or not _region_ok(W, plan[HDR.sw], n_items)
            or not _region_ok(W, plan[HDR.eye], 16)
            or not _region_ok(W, plan[HDR.fscr], FRAME_SCRATCH + 3 * nv)
            or not _region_ok(W, plan[HDR.sscr], ssize)
            or not (W.flags.c_contiguous and Hs.flags.c_contiguous and Js.flags.c_contiguous
                    and q.flags.c_contiguous)):
        return STEP.bad_plan
    if not _items_ok(plan, o_it, n_items, m, k, nv, q.shape[0]):
        return STEP.bad_plan
    W, Hs, Js, q = _bare1(W), _bare3(Hs), _bare3(Js), _bare1(q)  # cheap views below
    e = W[plan[HDR.e]:plan[HDR.e] + m]
    J = _rows_at(W, plan[HDR.J], m, nv)
    xd = W[plan[HDR.xd]:plan[HDR.xd] + m]
    r = W[plan[HDR.r]:plan[HDR.r] + m]
    u = W[plan[HDR.u]:plan[HDR.u] + m]
    qdot = W[plan[HDR.qdot]:plan[HDR.qdot] + nv]
    Qa = _rows_at(W, plan[HDR.Qa], nv, nv)
    sw = W[plan[HDR.sw]:plan[HDR.sw] + n_items]
    eye = _rows_at(W, plan[HDR.eye], 4, 4)
    fs = plan[HDR.fscr]
    T = _rows_at(W, fs, 4, 4)
    fscr = W[fs + 16:fs + FRAME_SCRATCH + 3 * nv]
    sscr = W[plan[HDR.sscr]:plan[HDR.sscr] + ssize]
    base = W.ctypes.data
    for it in range(n_items):
        b = o_it + it * ITEM_INTS
        row = plan[b + IT.row]
        dim = plan[b + IT.dim]
        e_i = e[row:row + dim]
        J_i = J[row:row + dim]
        xd_i = xd[row:row + dim]
        r_i = r[row:row + dim]
        u_i = u[row:row + dim]
        kind = plan[b + IT.task] if phase != PHASE.rest else TASK.external
        if kind == TASK.frame:
            Hd = carray(_as_f64_pointer(plan[b + IT.target]), (4, 4))
            vel = carray(_as_f64_pointer(plan[b + IT.velocity]), (6,))
            f = plan[b + IT.frame]
            ref = plan[b + IT.reference]
            if ref < 0:
                ok = _frame_terms(eye, Hs[f], Js[f], Js[f], False, Hd, vel, plan[b + IT.r0],
                                  plan[b + IT.r1], e_i, J_i, xd_i, T, fscr)
            else:
                moves = plan[b + IT.reference_moves] != 0
                ok = _frame_terms(Hs[ref], Hs[f], Js[ref], Js[f], moves, Hd, vel,
                                  plan[b + IT.r0], plan[b + IT.r1], e_i, J_i, xd_i, T, fscr)
            if not ok:
                return STEP.bad_plan
        elif kind == TASK.joint:
            o = plan[b + IT.joints]
            target = carray(_as_f64_pointer(plan[b + IT.target]), (dim,))
            for i in range(dim):
                e_i[i] = target[i] - q[plan[o + i]]
                xd_i[i] = 0.0
                for c in range(nv):
                    J_i[i, c] = 0.0
                J_i[i, plan[o + i]] = 1.0
        elif kind == TASK.compiled:
            done = call_address(plan[b + IT.function], (
                t, Hs.ctypes.data, Js.ctypes.data, q.ctypes.data, plan[b + IT.frames],
                plan[b + IT.params], base + 8 * (plan[HDR.e] + row),
                base + 8 * (plan[HDR.J] + row * nv), base + 8 * (plan[HDR.xd] + row), k, nv,
                q.shape[0], plan[b + IT.n_frames], plan[b + IT.n_params], dim))
            if done == 0:
                plan[HDR.err_item] = it
                return STEP.terms_failed
        if phase == PHASE.terms:
            continue
        g = plan[b + IT.gain]
        if g == GAIN.fixed:
            K = carray(_as_f64_pointer(plan[b + IT.gain_state]), (dim,))
            for i in range(dim):
                ui = K[i] * e_i[i]
                u_i[i] = ui
                r_i[i] = xd_i[i] + ui
        elif g == GAIN.nipid:
            S = carray(_as_f64_pointer(plan[b + IT.gain_state]), (dim, 7))
            P = carray(_as_f64_pointer(plan[b + IT.gain_params]), (NIPID_PARAMS,))
            nipid_prepare(S, P, e_i, dt)
            res = _nipid_core(S, P, e_i, xd_i, r_i, u_i)
            if res >= 0:
                plan[HDR.err_item] = it
                plan[HDR.err_comp] = res
                return STEP.gain_failed
            if res == -2:
                return STEP.bad_plan
        elif g == GAIN.compiled:
            res = call_address(plan[b + IT.gain_function], (
                dt, base + 8 * (plan[HDR.e] + row), plan[b + IT.gain_state],
                base + 8 * (plan[HDR.u] + row), dim, plan[b + IT.gain_size]))
            if res >= 0:
                plan[HDR.err_item] = it
                plan[HDR.err_comp] = res
                return STEP.gain_failed
            for i in range(dim):
                r_i[i] = xd_i[i] + u_i[i]
        if plan[b + IT.weighted] != 0:
            s = sw[it]
            for i in range(dim):
                for c in range(nv):
                    J_i[i, c] *= s
                r_i[i] *= s
    if cond_limit < 0.0 or phase == PHASE.terms:  # the caller solves (the SVD path)
        return 0
    return solve_with_scratch(J, r, plan[o_off:o_off + L + 1], siciliano, damping, qdot, Qa,
                              cond_limit, sscr)


@_jit
def copy_target(H: np.ndarray, v: np.ndarray, H_out: np.ndarray, v_out: np.ndarray) -> bool:
    """Copy a target sample (4x4 pose, 6-vector twist); False (nothing copied) on wrong shapes."""
    if (H.ndim != 2 or H.shape[0] != 4 or H.shape[1] != 4 or v.ndim != 1 or v.shape[0] != 6
            or H_out.shape != (4, 4) or v_out.shape[0] != 6):
        return False
    for i in range(4):
        for j in range(4):
            H_out[i, j] = H[i, j]
    for i in range(6):
        v_out[i] = v[i]
    return True


@_jit
def step_from_q(q_in: np.ndarray, q_state: np.ndarray, JwT: np.ndarray, oMi: np.ndarray,
                meta: np.ndarray, placement: np.ndarray, Hs: np.ndarray, Js: np.ndarray,
                plan: np.ndarray, W: np.ndarray, t: float, dt: float, siciliano: bool,
                damping: float, cond_limit: float) -> int:
    """A state's update after ``computeJointJacobians`` at ``q_in``, then :func:`stack_step`.

    Returns ``STEP.bad_q``, having changed nothing, when ``q_in`` has the wrong
    length or is not finite; else copies it into ``q_state``, forms the frames
    (:func:`frames_into`) and returns what :func:`stack_step` returns.
    """
    if q_in.shape[0] != q_state.shape[0] or not all_finite(q_in):
        return STEP.bad_q
    for i in range(q_in.shape[0]):
        q_state[i] = q_in[i]
    if not frames_into(JwT, oMi, meta, placement, Hs, Js):
        return STEP.bad_plan
    return stack_step(Hs, Js, q_state, plan, W, t, dt, siciliano, damping, cond_limit)


@_jit
def _plan_sizes_ok(plan: np.ndarray) -> bool:
    """The plan holds a state (``s_ready``) and sizes that :func:`planned_step` can use."""
    if plan.shape[0] < HEADER or plan[HDR.s_ready] != 1:
        return False
    return (plan[HDR.nv] >= 1 and plan[HDR.s_nq] >= 1 and plan[HDR.s_nj] >= 1
            and plan[HDR.s_k] >= 1 and 0 <= plan[HDR.s_cond] < plan[HDR.wsize])


@_jit
def planned_frames(q_in: np.ndarray, plan: np.ndarray, t: float) -> int:
    """The first half of :func:`planned_step`: the state's update, then the compiled terms.

    After ``computeJointJacobians``, for a stack with tasks or gains outside the
    compiled step, which run between this call and :func:`planned_terms`: forms
    the state's frames and the terms of the compiled tasks at time ``t`` [s]
    (:func:`stack_step`'s ``terms`` phase). Returns 0 when done; ``STEP.bad_q``
    (nothing changed) when ``q_in`` has the wrong length or is not finite;
    ``STEP.bad_plan`` when the plan holds no state or Pinocchio's arrays do not
    fit; what :func:`stack_step` returns when it fails.
    """
    if not _plan_sizes_ok(plan):
        return STEP.bad_plan
    nv, nq, nj, k = plan[HDR.nv], plan[HDR.s_nq], plan[HDR.s_nj], plan[HDR.s_k]
    q_state = carray(_as_f64_pointer(plan[HDR.s_q]), (nq,))
    if q_in.shape[0] != nq or not all_finite(q_in):
        return STEP.bad_q
    for i in range(nq):
        q_state[i] = q_in[i]
    Hs = carray(_as_f64_pointer(plan[HDR.s_h]), (k, 4, 4))
    Js = carray(_as_f64_pointer(plan[HDR.s_j]), (k, 6, nv))
    if not frames_into(carray(_as_f64_pointer(plan[HDR.s_jwt]), (nv, 6)),
                       carray(_as_f64_pointer(plan[HDR.s_omi]), (nj, 12)),
                       carray(_as_i64_pointer(plan[HDR.s_meta]), (k, 2 + nv)),
                       carray(_as_f64_pointer(plan[HDR.s_placement]), (k, 12)), Hs, Js):
        return STEP.bad_plan
    W = carray(_as_f64_pointer(plan[HDR.s_w]), (plan[HDR.wsize],))
    return stack_step(Hs, Js, q_state, plan, W, t, 0.0, False, 0.0, 0.0, PHASE.terms)


@_jit
def planned_terms(plan: np.ndarray, t: float, dt: float, damping: float) -> int:
    """The second half of :func:`planned_step`: gains, weights and the solution.

    :func:`stack_step`'s ``rest`` phase on the plan's state, every term in place.
    Returns what :func:`stack_step` returns; ``STEP.bad_plan`` when the plan holds
    no state.
    """
    if not _plan_sizes_ok(plan):
        return STEP.bad_plan
    nv, nq, k, wsize = plan[HDR.nv], plan[HDR.s_nq], plan[HDR.s_k], plan[HDR.wsize]
    W = carray(_as_f64_pointer(plan[HDR.s_w]), (wsize,))
    return stack_step(carray(_as_f64_pointer(plan[HDR.s_h]), (k, 4, 4)),
                      carray(_as_f64_pointer(plan[HDR.s_j]), (k, 6, nv)),
                      carray(_as_f64_pointer(plan[HDR.s_q]), (nq,)), plan, W, t, dt,
                      plan[HDR.s_siciliano] != 0, damping, W[plan[HDR.s_cond]], PHASE.rest)


@_jit
def planned_step(q_in: np.ndarray, plan: np.ndarray, t: float, dt: float,
                 damping: float) -> int:
    """:func:`step_from_q` on the state and workspace whose addresses the plan holds.

    The same step with five arguments instead of fifteen (each array argument
    costs the call from Python its own type check and unboxing). The plan's
    ``s_*`` header slots give the state's arrays (see :class:`~pinodual.control.plan.Header`)
    and the solver's projection and condition limit; whoever writes them keeps
    those arrays alive and of those shapes for as long as the plan is used.
    Returns what :func:`step_from_q` returns; ``STEP.bad_plan`` (nothing done) when
    the plan holds no state or its sizes do not fit.
    """
    if plan.shape[0] < HEADER or plan[HDR.s_ready] != 1:
        return STEP.bad_plan
    nv = plan[HDR.nv]
    nq = plan[HDR.s_nq]
    nj = plan[HDR.s_nj]
    k = plan[HDR.s_k]
    wsize = plan[HDR.wsize]
    ic = plan[HDR.s_cond]
    if nv < 1 or nq < 1 or nj < 1 or k < 1 or ic < 0 or ic >= wsize:
        return STEP.bad_plan
    W = carray(_as_f64_pointer(plan[HDR.s_w]), (wsize,))
    return step_from_q(
        q_in, carray(_as_f64_pointer(plan[HDR.s_q]), (nq,)),
        carray(_as_f64_pointer(plan[HDR.s_jwt]), (nv, 6)),
        carray(_as_f64_pointer(plan[HDR.s_omi]), (nj, 12)),
        carray(_as_i64_pointer(plan[HDR.s_meta]), (k, 2 + nv)),
        carray(_as_f64_pointer(plan[HDR.s_placement]), (k, 12)),
        carray(_as_f64_pointer(plan[HDR.s_h]), (k, 4, 4)),
        carray(_as_f64_pointer(plan[HDR.s_j]), (k, 6, nv)),
        plan, W, t, dt, plan[HDR.s_siciliano] != 0, damping, W[ic])
