"""Compiled (numba) kernels of the control step: the one implementation of each formula.

The public functions and classes of :mod:`pinodual.control` call these; the
tests compare them with independent plain-numpy re-statements written from the
paper and textbooks (``tests/reference.py``, ``tests/test_kernels.py``). They
exist to remove Python overhead from the step (see docs/performance.md).
Arrays are written in place into buffers the caller owns. Small dense products
are written as loops: for 3x3 to 14x14 matrices that is faster than a BLAS call
and needs no SciPy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "COND_LIMIT",
    "all_finite",
    "copy_finite",
    "frame_terms",
    "gain_into",
    "joint_terms",
    "nipid_step",
    "orientation_error_into",
    "stack_solve",
]

COND_LIMIT = 1e6
"""Largest infinity-norm condition number the fast solver accepts; above it the
stack falls back to the rank-revealing SVD (pinodual.control.linalg)."""

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")


@_jit
def all_finite(x: np.ndarray) -> bool:
    """Return True if every entry of the 1-D array ``x`` is finite."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return True


@_jit
def copy_finite(src: np.ndarray, dst: np.ndarray) -> bool:
    """Copy the 1-D array ``src`` into ``dst`` if every entry is finite; return whether it was."""
    for i in range(src.shape[0]):
        if not math.isfinite(src[i]):
            return False
    for i in range(src.shape[0]):
        dst[i] = src[i]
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
def _vee_skew_part(Rd: np.ndarray, R: np.ndarray, out: np.ndarray, o: int) -> None:
    # out[o:o+3] = 0.5 * vee(Rd R^T - R Rd^T), which equals eq. (10) (pose_error.py)
    M = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += Rd[i, k] * R[j, k]
            M[i, j] = s
    out[o + 0] = 0.5 * (M[2, 1] - M[1, 2])
    out[o + 1] = 0.5 * (M[0, 2] - M[2, 0])
    out[o + 2] = 0.5 * (M[1, 0] - M[0, 1])


@_jit
def orientation_error_into(R: np.ndarray, Rd: np.ndarray, out: np.ndarray) -> None:
    """out[0:3] = eq. (10)/(11) for rotations R (actual) and Rd (desired), both 3x3."""
    _vee_skew_part(Rd, R, out, 0)


@_jit
def frame_terms(
    H_wr: np.ndarray, H_wf: np.ndarray, J_r: np.ndarray, J_f: np.ndarray, ref_moves: bool,
    Hd: np.ndarray, vel: np.ndarray, r0: int, r1: int,
    e: np.ndarray, J: np.ndarray, xd: np.ndarray, T: np.ndarray,
) -> bool:
    """Rows r0:r1 (0:6, 0:3 or 3:6) of the paper-error terms of frame f's pose in frame r.

    Inputs: world placements H_wr, H_wf (4x4), LOCAL_WORLD_ALIGNED Jacobians
    J_r, J_f (6 x nv; J_r is ignored unless ``ref_moves``), the desired pose
    Hd = T*_rf (4x4) and its twist ``vel`` = [d/dt t*_rf; w*_rf] in r axes.
    Writes, for the rows i in [r0, r1) of the 6-vector ordering [t; r]:

    - e[i - r0]: [t*_rf - t_rf; eq. 10 (R_rf, R*_rf)] [m, rad];
    - J[i - r0]: rows of J_rf, with J_rf qdot = [d/dt t_rf; w_rf] in r axes:
      J_rf = blkdiag(R_rw, R_rw) (J_f - J_r) + [S(t_rf) R_rw J_r,w; 0], which is
      eq. (2) for f = {3}, r = {2} (docs/conventions.md);
    - xd[i - r0]: vel[i];
    - T: the 4x4 placement T_rf.

    Returns False, having written nothing, when an array has the wrong shape.
    """
    nv = J_f.shape[1]
    m = r1 - r0
    rows_ok = (r0 == 0 and (r1 == 3 or r1 == 6)) or (r0 == 3 and r1 == 6)
    if (not rows_ok or J_f.shape[0] != 6 or J_r.shape[0] != 6 or J_r.shape[1] != nv
            or J.shape[0] != m or J.shape[1] != nv or e.shape[0] != m or xd.shape[0] != m
            or vel.shape[0] != 6 or H_wr.shape != (4, 4) or H_wf.shape != (4, 4)
            or Hd.shape != (4, 4) or T.shape != (4, 4)):
        return False
    t = np.zeros(3)
    R = np.zeros((3, 3))
    for i in range(3):
        s = 0.0
        for k in range(3):
            s += H_wr[k, i] * (H_wf[k, 3] - H_wr[k, 3])
        t[i] = s
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += H_wr[k, i] * H_wf[k, j]
            R[i, j] = s
    e6 = np.zeros(6)
    for i in range(3):
        e6[i] = Hd[i, 3] - t[i]
    _vee_skew_part(Hd[:3, :3], R, e6, 3)
    for i in range(r0, r1):
        e[i - r0] = e6[i]
        xd[i - r0] = vel[i]
    for i in range(3):
        for j in range(3):
            T[i, j] = R[i, j]
        T[i, 3] = t[i]
        T[3, i] = 0.0
    T[3, 3] = 1.0
    lin = r0 < 3
    ang = r1 > 3
    if ref_moves:
        A = np.zeros((3, nv))
        for i in range(3):
            for c in range(nv):
                s_lin = 0.0
                s_ang = 0.0
                s_a = 0.0
                for k in range(3):
                    r = H_wr[k, i]
                    s_lin += r * (J_f[k, c] - J_r[k, c])
                    s_ang += r * (J_f[k + 3, c] - J_r[k + 3, c])
                    s_a += r * J_r[k + 3, c]
                if lin:
                    J[i - r0, c] = s_lin
                if ang:
                    J[i + 3 - r0, c] = s_ang
                A[i, c] = s_a
        if lin:  # += S(t_rf) A
            for c in range(nv):
                J[0, c] += -t[2] * A[1, c] + t[1] * A[2, c]
                J[1, c] += t[2] * A[0, c] - t[0] * A[2, c]
                J[2, c] += -t[1] * A[0, c] + t[0] * A[1, c]
    else:
        for i in range(3):
            for c in range(nv):
                s_lin = 0.0
                s_ang = 0.0
                for k in range(3):
                    r = H_wr[k, i]
                    s_lin += r * J_f[k, c]
                    s_ang += r * J_f[k + 3, c]
                if lin:
                    J[i - r0, c] = s_lin
                if ang:
                    J[i + 3 - r0, c] = s_ang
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


@_jit
def nipid_step(S: np.ndarray, P: np.ndarray, e: np.ndarray, xd: np.ndarray,
               r: np.ndarray, u: np.ndarray) -> int:
    """One step of eqs. (5)-(8) in place (gains.nipid.NIPID), and r = xd + u(t).

    ``S`` (dim x 7) holds per component [w1, w2, w3, e(t-1), e(t-2), u(t-1), K_PID];
    ``P`` = [eta_i, eta_p, eta_d, u_max (0: none), s1, s3], where ``s1`` and ``s3``
    scale the inputs y1 and y3 (1 and 1 for the paper's equations). Pass ``xd``
    of length 0 to skip ``r``, and ``u`` of length 0 not to copy u(t) out.
    Returns the first component whose weights sum to zero (nothing is changed
    then), -2 when the lengths do not match (nothing is changed), or -1.
    """
    dim = e.shape[0]
    if (S.shape[0] != dim or (xd.shape[0] != 0 and (xd.shape[0] != dim or r.shape[0] != dim))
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
def _orthonormalise(
    rows: np.ndarray, Qa: np.ndarray, ka: int, Q: np.ndarray, C: np.ndarray, B: np.ndarray,
    cond_limit: float,
) -> bool:
    """Gram-Schmidt (two passes) of ``rows`` against Qa[:ka], then among themselves.

    Writes B = rows projected off span(Qa[:ka]) (i.e. rows @ N), and B = C Q with
    C lower triangular (m x m) and Q (m x n) orthonormal rows. Returns False when
    C's infinity-norm condition number exceeds ``cond_limit`` (near rank loss).
    """
    m, n = rows.shape
    for i in range(m):
        for c in range(n):
            B[i, c] = rows[i, c]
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
        if rho == 0.0:
            return False
        for c in range(n):
            Q[i, c] /= rho
    # infinity-norm condition number of C (lower triangular), via its inverse
    Ci = np.zeros((m, m))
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
def _lower_solve(C: np.ndarray, r: np.ndarray, z: np.ndarray) -> None:
    m = r.shape[0]
    for i in range(m):
        s = r[i]
        for j in range(i):
            s -= C[i, j] * z[j]
        z[i] = s / C[i, i]


@_jit
def _min_norm_solution(Q: np.ndarray, C: np.ndarray, r: np.ndarray, x: np.ndarray) -> None:
    """Write B^+ r into x, for B = C Q (C lower triangular, Q orthonormal rows)."""
    m, n = Q.shape
    z = np.zeros(m)
    _lower_solve(C, r, z)
    for c in range(n):
        s = 0.0
        for i in range(m):
            s += Q[i, c] * z[i]
        x[c] = s


@_jit
def _dls(B: np.ndarray, r: np.ndarray, lam: float, x: np.ndarray) -> bool:
    """X = B^T (B B^T + lam^2 I)^{-1} r by Cholesky; False if not positive definite."""
    m, n = B.shape
    G = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for c in range(n):
                s += B[i, c] * B[j, c]
            G[i, j] = s
        G[i, i] += lam * lam
    L = np.zeros((m, m))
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
    z = np.zeros(m)
    _lower_solve(L, r, z)
    y = np.zeros(m)
    for i in range(m - 1, -1, -1):
        s = z[i]
        for k in range(i + 1, m):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]
    for c in range(n):
        s = 0.0
        for i in range(m):
            s += B[i, c] * y[i]
        x[c] = s
    return True


@_jit
def stack_solve(
    J_all: np.ndarray, r_all: np.ndarray, offsets: np.ndarray, siciliano: bool,
    damping: float, qdot: np.ndarray, Qa: np.ndarray, cond_limit: float,
) -> int:
    """Strict-priority joint velocity (stack.TaskStack; its SVD path is the robust fallback).

    Levels are rows offsets[k]:offsets[k+1] of J_all / r_all. Returns the number
    of levels solved: fewer than the number of levels means a (projected)
    Jacobian was too ill-conditioned here and the caller must use the SVD path.
    """
    n = J_all.shape[1]
    L = offsets.shape[0] - 1
    for c in range(n):
        qdot[c] = 0.0
    ka = 0
    x = np.zeros(n)
    for k in range(L):
        o0 = offsets[k]
        o1 = offsets[k + 1]
        m = o1 - o0
        J = J_all[o0:o1]
        r = r_all[o0:o1]
        last = k == L - 1
        Q = np.zeros((m, n))
        C = np.zeros((m, m))
        B = np.zeros((m, n))
        if ka + m > n and not last:
            return k
        if siciliano:
            rhs = np.zeros(m)
            for i in range(m):
                s = r[i]
                for c in range(n):
                    s -= J[i, c] * qdot[c]
                rhs[i] = s
            ok = _orthonormalise(J, Qa, ka, Q, C, B, cond_limit)
            if damping > 0.0:
                if not _dls(B, rhs, damping, x):
                    return k
                if not ok and not last:
                    return k
            else:
                if not ok:
                    return k
                _min_norm_solution(Q, C, rhs, x)
        else:
            if damping > 0.0:
                if not _dls(J, r, damping, x):
                    return k
            else:
                Qj = np.zeros((m, n))
                Cj = np.zeros((m, m))
                Bj = np.zeros((m, n))
                if not _orthonormalise(J, Qa, 0, Qj, Cj, Bj, cond_limit):
                    return k
                _min_norm_solution(Qj, Cj, r, x)
            # project onto the null space of the levels above: x -= Qa^T Qa x
            for j in range(ka):
                s = 0.0
                for c in range(n):
                    s += Qa[j, c] * x[c]
                for c in range(n):
                    x[c] -= s * Qa[j, c]
            if not last:
                if not _orthonormalise(J, Qa, ka, Q, C, B, cond_limit):
                    return k
        for c in range(n):
            qdot[c] += x[c]
        if not last:
            for i in range(m):
                for c in range(n):
                    Qa[ka + i, c] = Q[i, c]
            ka += m
    return L
