"""Compiled (numba) kernels of the kinematics layer: frames from joint data, frame terms.

:class:`~pinodual.kinematics.state.KinematicState` forms its frame placements and
Jacobians with :func:`frames_into`; :func:`~pinodual.kinematics.frames.frame_relative_jacobian`
and the pose tasks of :mod:`pinodual.control` form the pose of one frame in another,
its Jacobian and eq. (10)'s rotation error with :func:`frame_terms`. The control
step's compiled plan (:mod:`pinodual.control._kernels`) calls the same functions,
so there is one implementation of each formula. Arrays are written in place into
buffers the caller owns and are not checked beyond their shapes: the public
functions of :mod:`pinodual.kinematics` check their arguments first.

Frames and units (docs/conventions.md): ``H_wf`` is the 4x4 placement of frame f in
the world [m], ``J_f`` its ``LOCAL_WORLD_ALIGNED`` Jacobian (6 x nv), ``J_f qdot =
[v; w]`` in world axes [m/s, rad/s].

The kernels are cached on disk beside this file (``cache=True``). numba checks a
cached function against its own file only: after editing this file, delete the
``__pycache__`` folders of ``pinodual/kinematics`` and ``pinodual/control`` (whose
kernels call these), or the control step may run the cached code of the old version.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

__all__ = [
    "as_f64_pointer",
    "as_i64_pointer",
    "copy_finite",
    "frame_terms",
    "frame_terms_with_scratch",
    "frames_into",
    "orientation_error_into",
    "pointer_intrinsic",
    "rows_at",
]

_jit = njit(cache=True, nogil=True, fastmath=False, error_model="numpy")


def pointer_intrinsic(element: Any) -> Any:
    """A compiled cast of an address (int) to a pointer to ``element`` (for ``numba.carray``)."""

    def impl(typingctx, address):  # type: ignore[no-untyped-def]
        if not isinstance(address, types.Integer):
            return None
        ptr = types.CPointer(element)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            return builder.inttoptr(args[0], context.get_value_type(ptr))

        return ptr(address), codegen

    return intrinsic(impl)


as_f64_pointer: Any = pointer_intrinsic(types.float64)
as_i64_pointer: Any = pointer_intrinsic(types.int64)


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
def _vee_skew_part(Rd: np.ndarray, R: np.ndarray, out: np.ndarray, o: int,
                   M: np.ndarray) -> None:
    # out[o:o+3] = 0.5 * vee(Rd R^T - R Rd^T), which equals eq. (10) (pose_error.py);
    # M is 3x3 scratch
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
    _vee_skew_part(Rd, R, out, 0, np.zeros((3, 3)))


@_jit
def frame_terms_with_scratch(
    H_wr: np.ndarray, H_wf: np.ndarray, J_r: np.ndarray, J_f: np.ndarray, ref_moves: bool,
    Hd: np.ndarray, vel: np.ndarray, r0: int, r1: int,
    e: np.ndarray, J: np.ndarray, xd: np.ndarray, T: np.ndarray, scratch: np.ndarray,
) -> bool:
    """:func:`frame_terms` with its scratch (>= 27 + 3 nv floats) from the caller."""
    nv = J_f.shape[1]
    m = r1 - r0
    rows_ok = (r0 == 0 and (r1 == 3 or r1 == 6)) or (r0 == 3 and r1 == 6)
    if (not rows_ok or J_f.shape[0] != 6 or J_r.shape[0] != 6 or J_r.shape[1] != nv
            or J.shape[0] != m or J.shape[1] != nv or e.shape[0] != m or xd.shape[0] != m
            or vel.shape[0] != 6 or H_wr.shape != (4, 4) or H_wf.shape != (4, 4)
            or Hd.shape != (4, 4) or T.shape != (4, 4) or scratch.shape[0] < 27 + 3 * nv):
        return False
    t = scratch[0:3]
    R = rows_at(scratch, 3, 3, 3)
    M = rows_at(scratch, 12, 3, 3)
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
    e6 = scratch[21:27]
    for i in range(3):
        e6[i] = Hd[i, 3] - t[i]
    _vee_skew_part(Hd[:3, :3], R, e6, 3, M)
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
        A = rows_at(scratch, 27, 3, nv)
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
    return frame_terms_with_scratch(H_wr, H_wf, J_r, J_f, ref_moves, Hd, vel, r0, r1, e, J, xd,
                                    T, np.empty(27 + 3 * J_f.shape[1]))


@_jit
def rows_at(w: np.ndarray, o: int, rows: int, cols: int) -> np.ndarray:
    """Entries o : o + rows * cols of the C-contiguous 1-D ``w`` as a (rows, cols) matrix.

    A view without reference counting, made without the general reshape (which
    costs a call per view): only while ``w`` is alive, and only where the caller
    has checked that the entries lie inside ``w``.
    """
    return carray(as_f64_pointer(w.ctypes.data + 8 * o), (rows, cols))


@_jit
def frames_into(JwT: np.ndarray, oMi: np.ndarray, meta: np.ndarray, placement: np.ndarray,
                H: np.ndarray, J: np.ndarray) -> bool:
    """Placements and LOCAL_WORLD_ALIGNED Jacobians of frames, from Pinocchio's joint data.

    After ``computeJointJacobians``: ``JwT`` is the transpose of ``data.J`` (nv x 6,
    each row a joint's world spatial twist [v; w] at the world origin), ``oMi``
    (njoints x 12) joint placements as [R (column-major), t]. Per frame i:
    ``meta[i]`` = [parent joint (-1: fixed to the world, left as it is), number of
    support columns c, the c velocity indices of the parent's support, ...] and
    ``placement[i]`` = [R (row-major), t] of the frame in its joint. Writes, for
    moving frames, H[i] = oMi[parent] * placement (4x4) and J[i] (6 x nv): on the
    support columns ``[v - t x w; w]`` with t the frame's world origin, zero
    elsewhere (the same arithmetic as Pinocchio's ``updateFramePlacement`` and
    ``getFrameJacobian(LOCAL_WORLD_ALIGNED)``). Returns False (nothing written)
    when the shapes do not fit.
    """
    k = meta.shape[0]
    nv = JwT.shape[0]
    nj = oMi.shape[0]
    if (JwT.shape[1] != 6 or oMi.shape[1] != 12 or meta.shape[1] != 2 + nv
            or placement.shape[0] != k or placement.shape[1] != 12 or H.shape[0] != k
            or H.shape[1] != 4 or H.shape[2] != 4 or J.shape[0] != k or J.shape[1] != 6
            or J.shape[2] != nv):
        return False
    for i in range(k):
        p = meta[i, 0]
        nc = meta[i, 1]
        if p >= nj or nc < 0 or nc > nv:
            return False
        for a in range(nc):
            c = meta[i, 2 + a]
            if c < 0 or c >= nv:
                return False
    for i in range(k):
        p = meta[i, 0]
        if p < 0:
            continue
        Mi = oMi[p]
        Fp = placement[i]
        for a in range(3):
            for b in range(3):
                s = Mi[a] * Fp[b]
                s += Mi[3 + a] * Fp[3 + b]
                s += Mi[6 + a] * Fp[6 + b]
                H[i, a, b] = s
            s = Mi[a] * Fp[9]
            s += Mi[3 + a] * Fp[10]
            s += Mi[6 + a] * Fp[11]
            H[i, a, 3] = Mi[9 + a] + s
            H[i, 3, a] = 0.0
        H[i, 3, 3] = 1.0
        t0, t1, t2 = H[i, 0, 3], H[i, 1, 3], H[i, 2, 3]
        Ji = J[i]
        for r in range(6):
            for c in range(nv):
                Ji[r, c] = 0.0
        for a in range(meta[i, 1]):
            c = meta[i, 2 + a]
            w0, w1, w2 = JwT[c, 3], JwT[c, 4], JwT[c, 5]
            Ji[0, c] = JwT[c, 0] - (t1 * w2 - t2 * w1)
            Ji[1, c] = JwT[c, 1] - (t2 * w0 - t0 * w2)
            Ji[2, c] = JwT[c, 2] - (t0 * w1 - t1 * w0)
            Ji[3, c] = w0
            Ji[4, c] = w1
            Ji[5, c] = w2
    return True
