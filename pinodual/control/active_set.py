"""A guessed active set of joint bounds, solved and certified optimal by its multipliers.

The constrained stack starts each constrained step from the previous step's
active bounds (:func:`pinodual.control.hierarchy.solve_box_hierarchy`):
:func:`box_certified` solves the levels with those joints held at their bounds
and keeps the answer when the Karush-Kuhn-Tucker multipliers of every level
certify it, correcting the guess a few times otherwise. The held solve reuses
the stack's strict-priority core (:func:`held_solve`, the compiled Gram-Schmidt
of :mod:`pinodual.control.priority.gram_schmidt`), the re-solve on an active set
its SVD (:func:`pinodual.control._hierarchy_kernels.on_active_set`).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pinodual.control._hierarchy_kernels import FEAS_TOL, on_active_set
from pinodual.control.priority.gram_schmidt import (
    COND_LIMIT,
    solve_scratch_size,
    solve_with_scratch,
)

__all__ = ["CERTIFICATE_TOL", "box_certified", "held_solve"]

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")


@_jit
def _project_out(Q: NDArray[np.float64], k: int, v: NDArray[np.float64]) -> None:
    """``v <- (I - Q[:k]^T Q[:k]) v`` in place, twice (rows of Q orthonormal)."""
    n = v.shape[0]
    for _ in range(2):
        for a in range(k):
            c = 0.0
            for j in range(n):
                c += Q[a, j] * v[j]
            for j in range(n):
                v[j] -= c * Q[a, j]


@_jit
def _gram_schmidt_rows(J: NDArray[np.float64], Q: NDArray[np.float64], k: int, rcond: float,
                       scale: float) -> int:
    """Append to the orthonormal rows ``Q[:k]`` the directions J's rows add; returns the new k.

    Modified Gram-Schmidt with one re-orthogonalisation; a row whose remainder
    is at most ``rcond * scale`` adds nothing.
    """
    n = J.shape[1]
    v = np.empty(n)
    for i in range(J.shape[0]):
        v[:] = J[i]
        _project_out(Q, k, v)
        nrm = np.sqrt(np.sum(v * v))
        if nrm > rcond * scale and nrm > 1e-12 and k < n:
            Q[k] = v / nrm
            k += 1
    return k


@_jit
def _ls_columns(E: NDArray[np.float64], use: NDArray[np.bool_], f: NDArray[np.float64]
                ) -> NDArray[np.float64]:
    """Least-squares coefficients of the columns ``use`` of E for f (0 elsewhere).

    Modified Gram-Schmidt QR of those columns (one re-orthogonalisation) and a
    back substitution; a column inside the span of the earlier ones gets 0.
    """
    d, n = E.shape
    Qc = np.zeros((d, n))
    R = np.zeros((n, n))
    keep = np.zeros(n, dtype=np.bool_)
    order = np.empty(n, dtype=np.int64)
    p = 0
    for j in range(n):
        if not use[j]:
            continue
        v = E[:, j].copy()
        for _ in range(2):
            for a in range(p):
                c = 0.0
                for i in range(d):
                    c += Qc[i, a] * v[i]
                R[a, p] += c
                for i in range(d):
                    v[i] -= c * Qc[i, a]
        nrm = np.sqrt(np.sum(v * v))
        col = np.sqrt(np.sum(E[:, j] * E[:, j]))
        if nrm <= 1e-12 * (1.0 + col):
            for a in range(p):
                R[a, p] = 0.0
            continue
        R[p, p] = nrm
        Qc[:, p] = v / nrm
        keep[j] = True
        order[p] = j
        p += 1
    qf = np.zeros(p)
    for a in range(p):
        s = 0.0
        for i in range(d):
            s += Qc[i, a] * f[i]
        qf[a] = s
    z = np.zeros(p)
    for a in range(p - 1, -1, -1):
        s = qf[a]
        for b in range(a + 1, p):
            s -= R[a, b] * z[b]
        z[a] = s / R[a, a]
    out = np.zeros(n)
    for a in range(p):
        out[order[a]] = z[a]
    return out


@_jit
def _gradient(E: NDArray[np.float64], f: NDArray[np.float64], x: NDArray[np.float64],
              rest: NDArray[np.float64], w: NDArray[np.float64]) -> float:
    """``rest = f - E x`` and ``w = E^T rest`` into the given arrays; returns |rest|."""
    d, n = E.shape
    total = 0.0
    for i in range(d):
        v = f[i]
        for j in range(n):
            v -= E[i, j] * x[j]
        rest[i] = v
        total += v * v
    for j in range(n):
        v = 0.0
        for i in range(d):
            v += E[i, j] * rest[i]
        w[j] = v
    return np.sqrt(total)


@_jit
def _nnls(E: NDArray[np.float64], f: NDArray[np.float64]) -> NDArray[np.float64]:
    """``argmin |E x - f|`` over x >= 0 (Lawson and Hanson's active-set NNLS).

    The loop adds the column of largest positive gradient ``E^T (f - E x)``,
    solves the least squares on the chosen columns (:func:`_ls_columns`) and
    steps back to the boundary when that solution has a non-positive entry.
    """
    d, n = E.shape
    x = np.zeros(n)
    passive = np.zeros(n, dtype=np.bool_)
    tol = 1e-14 * (1.0 + np.sqrt(np.sum(f * f)))
    w = np.empty(n)
    rest = np.empty(d)
    for _ in range(3 * n + 1):
        _gradient(E, f, x, rest, w)
        best = -1
        wmax = tol
        for j in range(n):
            if not passive[j] and w[j] > wmax:
                wmax = w[j]
                best = j
        if best < 0:
            break
        passive[best] = True
        for _inner in range(3 * n + 1):
            z = _ls_columns(E, passive, f)
            positive = True
            for j in range(n):
                if passive[j] and z[j] <= 0.0:
                    positive = False
            if positive:
                x = z
                break
            alpha = 1.0
            for j in range(n):
                if passive[j] and z[j] <= 0.0:
                    a = x[j] / (x[j] - z[j])
                    if a < alpha:
                        alpha = a
            x = x + alpha * (z - x)
            for j in range(n):
                if passive[j] and x[j] <= 0.0:
                    passive[j] = False
                    x[j] = 0.0
            x[~passive] = 0.0
    return x


CERTIFICATE_TOL = 1e-11
"""Relative residual of the multiplier equations below which an active set is optimal."""


@_jit
def _held_values(pattern: NDArray[np.int8], lb: NDArray[np.float64], ub: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    """The bound each held joint sits on, NaN for a free joint (:func:`on_active_set`'s x)."""
    x = np.full(pattern.shape[0], np.nan)
    for j in range(pattern.shape[0]):
        if pattern[j] < 0:
            x[j] = lb[j]
        elif pattern[j] > 0:
            x[j] = ub[j]
    return x


@_jit
def held_solve(J: NDArray[np.float64], r: NDArray[np.float64], offsets: NDArray[np.int64],
               lb: NDArray[np.float64], ub: NDArray[np.float64], pattern: NDArray[np.int8],
               rcond: float) -> NDArray[np.float64]:
    """:func:`on_active_set` for held bounds ``pattern`` (no general rows), without LAPACK.

    The held joints are set to their bounds and the levels' references moved by
    their motion; the free joints then take the Siciliano-Slotine solution of the
    levels with the held columns removed, which is their lexicographic
    minimum-norm least-squares optimum, through the stack's compiled solver
    (rank-revealing Gram-Schmidt, :func:`pinodual.control._kernels.stack_solve`).
    When that solver declines (a projected Jacobian above its condition limit)
    the SVD cascade of :func:`on_active_set` answers.
    """
    nv = lb.shape[0]
    m = J.shape[0]
    nl = offsets.shape[0] - 1
    xs = np.zeros(nv)
    Jf = np.empty((m, nv))
    rf = np.empty(m)
    for j in range(nv):
        if pattern[j] < 0:
            xs[j] = lb[j]
        elif pattern[j] > 0:
            xs[j] = ub[j]
    for i in range(m):
        v = r[i]
        for j in range(nv):
            if pattern[j] != 0:
                v -= J[i, j] * xs[j]
                Jf[i, j] = 0.0
            else:
                Jf[i, j] = J[i, j]
        rf[i] = v
    m_max = 1
    for k in range(nl):
        m_max = max(m_max, offsets[k + 1] - offsets[k])
    qdot = np.zeros(nv)
    Qa = np.zeros((nv, nv))
    cond = COND_LIMIT if rcond == 0.0 else min(COND_LIMIT, 1.0 / (rcond * m_max))
    solved = solve_with_scratch(Jf, rf, offsets, True, 0.0, qdot, Qa, cond,
                                np.empty(solve_scratch_size(nv, m_max)))
    if solved != nl:
        empty = np.zeros(0)
        y, _ = on_active_set(J, r, offsets, np.zeros((0, nv)), empty, empty, lb, ub,
                             _held_values(pattern, lb, ub), rcond)
        return y
    for j in range(nv):
        if pattern[j] != 0:
            qdot[j] = xs[j]
    return qdot


@_jit
def box_certified(J: NDArray[np.float64], r: NDArray[np.float64], offsets: NDArray[np.int64],
                  lb: NDArray[np.float64], ub: NDArray[np.float64],
                  pattern: NDArray[np.int8], rcond: float, tries: int
                  ) -> tuple[NDArray[np.float64], bool, int]:
    """The lexicographic optimum under ``lb <= x <= ub`` from a guess of its active bounds.

    ``pattern[j]`` is -1 (x_j held at lb_j), +1 (at ub_j) or 0 (free); it is
    updated in place. For a pattern, x is the equality-only lexicographic
    optimum of the free joints with the held ones at their bounds
    (:func:`on_active_set`). It is the optimum when it is certified: every free
    joint within its bounds and, for every level k and the minimum norm after
    them, multipliers ``lambda >= 0`` of the held bounds with

        P_k (g_k + sum_j pattern_j lambda_j e_j) = 0,   g_k = J_k^T (J_k x - r_k)

    (g = x for the minimum norm; P_k the projector onto the null space of the
    levels above k), to ``CERTIFICATE_TOL`` relative to the level's scale: the
    KKT conditions of level k's problem (its cost over the box and the optimal
    sets of the levels above), necessary and sufficient for these convex
    problems. Otherwise a free joint outside its bounds is held at the bound it
    crossed, or a held bound whose release lowers the first uncertified level's
    cost (the most negative NNLS gradient) is released, and the check repeated,
    ``tries`` patterns in all. The first pattern is solved as the re-solve on an
    active set is (:func:`on_active_set`, SVD); a corrected one by :func:`held_solve`
    and, once certified, again by :func:`on_active_set`, so a certified answer is
    the re-solve on its active set to the last bit. Returns
    ``(x, certified, patterns_tried)``.
    """
    nv = lb.shape[0]
    nl = offsets.shape[0] - 1
    x = np.zeros(nv)
    # row-space bases of the levels above each level (the certificate's projectors)
    Qrow = np.zeros((nv, nv))
    ranks = np.zeros(nl + 1, dtype=np.int64)
    scales = np.zeros(nl)
    k = 0
    for lv in range(nl):
        ranks[lv] = k
        Jk = J[offsets[lv]:offsets[lv + 1]]
        sc = np.sqrt(np.sum(Jk * Jk))
        scales[lv] = sc
        k = _gram_schmidt_rows(Jk, Qrow, k, rcond, sc)
    ranks[nl] = k
    g = np.empty(nv)
    f = np.empty(nv)
    empty_g = np.zeros((0, nv))
    empty = np.zeros(0)
    for attempt in range(tries):
        if attempt == 0:  # the answer the re-solve on this active set gives, to the last bit
            x, _ = on_active_set(J, r, offsets, empty_g, empty, empty, lb, ub,
                                 _held_values(pattern, lb, ub), rcond)
        else:  # a corrected guess: the cheaper solve, redone by SVD once certified
            x = held_solve(J, r, offsets, lb, ub, pattern, rcond)
        crossed = False
        for j in range(nv):
            if pattern[j] == 0:
                if x[j] < lb[j] - FEAS_TOL * (1.0 + abs(lb[j])):
                    pattern[j] = -1
                    crossed = True
                elif x[j] > ub[j] + FEAS_TOL * (1.0 + abs(ub[j])):
                    pattern[j] = 1
                    crossed = True
        if crossed:
            continue
        held = 0
        for j in range(nv):
            if pattern[j] != 0:
                held += 1
        idx = np.empty(held, dtype=np.int64)
        k = 0
        for j in range(nv):
            if pattern[j] != 0:
                idx[k] = j
                k += 1
        xn = np.sqrt(np.sum(x * x))
        certified = True
        for lv in range(nl + 1):
            kq = ranks[lv]
            if kq == nv:
                break  # the levels above fix every joint: nothing left to certify
            gg = 0.0
            if lv < nl:
                rr = 0.0
                for j in range(nv):
                    g[j] = 0.0
                for i in range(offsets[lv], offsets[lv + 1]):
                    v = -r[i]
                    for j in range(nv):
                        v += J[i, j] * x[j]
                    for j in range(nv):
                        g[j] += J[i, j] * v
                    rr += r[i] * r[i]
                scale = scales[lv] * (scales[lv] * xn + np.sqrt(rr))
            else:
                g[:] = x
                scale = xn
            for j in range(nv):
                f[j] = -g[j]
                gg += g[j] * g[j]
            _project_out(Qrow, kq, f)
            tol = CERTIFICATE_TOL * (scale + np.sqrt(gg))
            if np.sqrt(np.sum(f * f)) <= tol:
                continue
            E = np.zeros((nv, held))
            for i in range(held):
                j0 = idx[i]
                for j in range(nv):
                    v = 0.0
                    for a in range(kq):
                        v += Qrow[a, j0] * Qrow[a, j]
                    E[j, i] = -pattern[j0] * v
                E[j0, i] += pattern[j0]
            rest = np.empty(nv)
            w = np.empty(held)
            lam = _ls_columns(E, np.ones(held, dtype=np.bool_), f)
            if np.all(lam >= 0.0) and _gradient(E, f, lam, rest, w) <= tol:
                continue  # unique multipliers of the right sign (the common case)
            lam = _nnls(E, f)
            if _gradient(E, f, lam, rest, w) <= tol:
                continue
            certified = False
            for i in range(held):  # releasing these lowers the level's cost
                if lam[i] == 0.0 and w[i] < -tol:
                    pattern[idx[i]] = 0
            break
        if certified:
            if attempt > 0:
                x, certified = on_active_set(J, r, offsets, empty_g, empty, empty, lb, ub,
                                             _held_values(pattern, lb, ub), rcond)
            return x, certified, attempt + 1
    return x, False, tries
