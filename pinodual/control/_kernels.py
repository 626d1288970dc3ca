"""The compiled control step (numba): terms, gains, weights and the solve of a planned stack.

:class:`~pinodual.TaskStack` describes its step once as a plan (laid out as
:mod:`pinodual.control.plan` declares) and calls :func:`planned_step` (or
:func:`planned_frames` and :func:`planned_terms` around the tasks outside the
compiled step, or :func:`stack_step` on a state of the caller's) at every step.
The formulas are each written once elsewhere and called from here: the frame
terms in :mod:`pinodual.kinematics.kernels`, the fixed gain and NI-PID
steps in :mod:`pinodual.control.gains.kernels`, the strict-priority solve in
:mod:`pinodual.control.priority.gram_schmidt`; a user's compiled functions
(:mod:`pinodual.control.compiled`) are called through their addresses. This
module also holds the joint tasks' small kernel. The
tests compare them with independent plain-numpy re-statements written from the
paper and textbooks (``tests/reference.py``, ``tests/test_kernels.py``).

The names the step uses from other modules are still importable from here. numba
checks a cached function against its own file only: after editing any of those
modules (or the plan's layout), delete the ``__pycache__`` folders under
``pinodual/``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from pinodual.control.compiled import call_address
from pinodual.control.gains.kernels import (
    NIPID_PARAMS,
    gain_into,
    nipid_core,
    nipid_prepare,
    nipid_step,
)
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
from pinodual.control.priority.gram_schmidt import (
    COND_LIMIT,
    solve_scratch_size,
    solve_with_scratch,
    stack_solve,
)
from pinodual.control.views import bare1, bare3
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
    W, Hs, Js, q = bare1(W), bare3(Hs), bare3(Js), bare1(q)  # cheap views below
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
            res = nipid_core(S, P, e_i, xd_i, r_i, u_i)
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
