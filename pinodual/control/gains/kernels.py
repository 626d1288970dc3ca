"""Compiled gain kernels: ``u = K e`` (:class:`~pinodual.FixedGain`) and NI-PID, eqs. (5)-(8).

:class:`~pinodual.NIPID` keeps its state packed in one array, which the stack's
compiled step (:func:`pinodual.control._kernels.stack_step`) steps in place as well.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["NIPID_PARAMS", "gain_into", "nipid_core", "nipid_prepare", "nipid_step"]

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")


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
def nipid_core(S: np.ndarray, P: np.ndarray, e: np.ndarray, xd: np.ndarray,
               r: np.ndarray, u: np.ndarray) -> int:
    """:func:`nipid_step` (the compiled step calls it directly)."""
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
    return nipid_core(S, P, e, xd, r, u)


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
