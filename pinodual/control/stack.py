"""Strict-priority task stack: eqs. (4) and (9), generalised to any number of levels.

For levels k = 1..n with Jacobian J_k, feed-forward xdot_k, command
u_k = gain_k(e_k, dt) and r_k = xdot_k + u_k, and N_k the exact projector onto
the null space of the stacked Jacobians [J_1; ...; J_k] (N_0 = I):

``projection="paper"`` (eq. 4/9, applied recursively)::

    qdot = J_1^+ r_1 + N_1 J_2^+ r_2 + N_2 J_3^+ r_3 + ...

``projection="siciliano"`` (Siciliano-Slotine)::

    qdot_1 = J_1^+ r_1
    qdot_k = qdot_{k-1} + (J_k N_{k-1})^+ (r_k - J_k qdot_{k-1})

Both keep strict priority: with damping 0, a lower level never changes
``J_i qdot`` of a level i above it. The Siciliano-Slotine form subtracts what the
higher levels already do to task k, so a lower task compatible with the
higher ones is achieved exactly; the paper's form does not.

Joint speed limits: a :class:`~pinodual.JointVelocityLimits` among the
constraints is held as rows (``method="constraint"``), or kept by scaling:
``method="scale-levels"`` scales each level's feed-forward and commands, highest
priority first, and tells the providers through
:meth:`~pinodual.GainProvider.command_scaled` (see ``TaskStack._limit_speed`` and
docs/adaptive.md; the priorities still hold); ``method="scale-all"`` divides the
whole qdot by its largest ratio to the limits. A gain provider that sets the
deprecated :attr:`~pinodual.GainProvider.limits_joint_speed` still gets the
level scaling at the model's limits, with a DeprecationWarning.

Constraints (``constraints=[...]``) hold above every level: when the solution
above meets every constraint row it is returned unchanged, otherwise the
lexicographic optimum under the constraints (docs/constraints.md).

A level may hold several tasks: their rows are stacked, each scaled by the
square root of its task's ``weight``, so the level is solved in the weighted
least-squares sense (``min sum_i w_i |J_i qdot - r_i|^2``, soft priority inside
the level, strict priority between levels). A level of one task is unweighted.

At each step the stack computes one :class:`~pinodual.kinematics.state.KinematicState`
(the frames its tasks ask for) and hands it to every task.

Built-in tasks with built-in gains (:meth:`Task.kernel_terms`,
:meth:`GainProvider.kernel_gain`) run in one compiled call per step
(:func:`pinodual.control._kernels.stack_step`: terms, gains, weights and the
solution); other tasks and providers are called through :meth:`Task.terms_into`
and :meth:`GainProvider.command_into` first, writing into the same buffers. A
provider shared by several tasks keeps them all on that path when one of them is
on it, so that it steps in task order. The plan is rebuilt when a task's gain or
target object is replaced: every task advances the stack's
:class:`~pinodual.control.tasks.task.ChangeCounter` (:meth:`Task.watch`,
:meth:`Task.mark_changed`), which the stack compares with the value it planned at.
A provider that cannot step a component in the compiled step (NI-PID weights that
sum to zero) names the error the stack raises, through
:meth:`GainProvider.kernel_error`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import choice, finite_float, require_type
from pinodual.control import _kernels as K
from pinodual.control._hierarchy_kernels import bounds_hold, rows_hold
from pinodual.control._kernels import (
    COND_LIMIT,
    copy_target,
    planned_frames,
    planned_step,
    planned_terms,
    stack_solve,
    stack_step,
)
from pinodual.control.constraints.constraint import Constraint, merged_joint_bounds
from pinodual.control.constraints.velocity import split_speed_limits
from pinodual.control.hierarchy import (
    HIERARCHY_METHODS,
    HierarchyMethod,
    solve_box_hierarchy,
    solve_hierarchy,
)
from pinodual.control.linalg import DEFAULT_RCOND, svd_pseudo_inverse
from pinodual.control.tasks.targets import Trajectory
from pinodual.control.tasks.task import ChangeCounter, Task
from pinodual.exceptions import ArgumentTypeError, DimensionError, ModelError, OptionError
from pinodual.kinematics.state import KinematicState

__all__ = ["PROJECTIONS", "SOLVERS", "Projection", "Solver", "TaskStack"]

_F64 = np.dtype(np.float64)
_INF = math.inf

Projection = Literal["paper", "siciliano"]
PROJECTIONS: tuple[Projection, ...] = ("paper", "siciliano")
Solver = Literal["fast", "svd"]
SOLVERS: tuple[Solver, ...] = ("fast", "svd")


def _levels(levels: Iterable[Task | Sequence[Task]]) -> list[tuple[Task, ...]]:
    if isinstance(levels, (Task, str, bytes)) or not isinstance(levels, Iterable):
        raise ArgumentTypeError(
            f"levels must be a sequence of tasks or of lists of tasks, got {type(levels).__name__}"
        )
    out: list[tuple[Task, ...]] = []
    for k, level in enumerate(levels):
        group = (level,) if isinstance(level, Task) else level
        if isinstance(group, (str, bytes)) or not isinstance(group, Iterable):
            raise ArgumentTypeError(
                f"level {k} must be a task or a list of tasks, got {type(level).__name__}")
        tasks = tuple(group)
        if not tasks:
            raise DimensionError(f"level {k} holds no task")
        for task in tasks:
            require_type(task, f"level {k}", Task, "a pinodual Task")
        out.append(tasks)
    if not out:
        raise DimensionError("a task stack needs at least one task")
    return out


def _constraints(constraints: Iterable[Constraint], arm: object) -> tuple[Constraint, ...]:
    if isinstance(constraints, (Constraint, str, bytes)) or not isinstance(constraints, Iterable):
        raise ArgumentTypeError(f"constraints must be a sequence of Constraint objects, got "
                                f"{type(constraints).__name__}")
    out = tuple(constraints)
    for k, c in enumerate(out):
        require_type(c, f"constraints[{k}]", Constraint, "a pinodual Constraint")
        if c.arm is not arm:
            raise ModelError(f"constraint '{c.name}' is built on another DualArm than the tasks")
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise DimensionError(f"constraint names must be unique, got {names}")
    return out


class TaskStack:
    """Tasks in strict priority order (first level = highest).

    Args:
        levels: The priority levels, highest first: each a task, or a list of
            tasks solved together with their weights. Names must be unique and
            every task must act on the same arm.
        projection: ``"paper"`` or ``"siciliano"`` (see the module docstring).
        damping: Damping of the pseudo-inverses (0: exact pseudo-inverse), >= 0.
        rcond: Relative singular-value threshold of the rank decision, in [0, 1].
        solver: ``"fast"`` (default): compiled Gram-Schmidt solution of the same
            equations, falling back to the SVD whenever a (projected) Jacobian has
            an infinity-norm condition number above 1e6; ``"svd"``: always the
            rank-revealing SVD of :mod:`pinodual.control.linalg`. Both give the
            same qdot to rounding error (1e-12 relative on the tests'
            configurations; a few 1e-10 close to the condition limit). A larger
            ``rcond`` lowers the fast solver's condition limit, so both drop the
            same directions.

        constraints: Hard constraints on qdot held above every level
            (:mod:`pinodual.control.constraints`). When the equality-only
            solution above satisfies all their rows it is returned unchanged;
            otherwise qdot is the lexicographic optimum of the levels under the
            constraints (:mod:`pinodual.control.hierarchy`; with either
            projection this is the constrained Siciliano-Slotine solution,
            undamped). A :class:`~pinodual.JointVelocityLimits` with
            ``method="scale-levels"`` or ``"scale-all"`` (at most one of each) is
            kept by scaling instead (see the module docstring).
        constrained_solver: ``"daqp-hierarchical"`` (default) or ``"cascade"``
            (see :mod:`pinodual.control.hierarchy`; both exact to rounding).

    Attributes:
        arm: The arm every task acts on.
        levels: The levels, as tuples of tasks.
        tasks: All tasks, in priority order.
        frames: The frames the tasks read (the stack's state holds these).
        state: The stack's kinematic state, updated by :meth:`velocity`.
        errors: Per task, the error of the last step (buffers reused by the next step).
        commands: Per task, the command u of the last step.
        fallbacks: How many steps the fast solver handed to the SVD.
        constraints: The constraints held as rows, as a tuple.
        speed_limits: The :class:`~pinodual.JointVelocityLimits` kept by scaling
            (at most one per method), as a tuple.
        scaled_steps: How many steps ``method="scale-all"`` scaled qdot down.
        constrained_steps: How many steps needed the constrained solver.
        relaxed_steps: How many of those had to relax infeasible rows to contain 0.

    Raises:
        ArgumentTypeError: A level is not a task or a list of tasks.
        DimensionError: No tasks, an empty level or repeated names (of tasks or
            of constraints).
        ModelError: Tasks or constraints built on different arms.
        OptionError: Unknown projection or solver, bad damping or rcond, or more
            JointVelocityLimits with the same scaling method.

    """

    def __init__(
        self,
        levels: Iterable[Task | Sequence[Task]],
        projection: Projection = "paper",
        damping: float = 0.0,
        rcond: float = DEFAULT_RCOND,
        solver: Solver = "fast",
        constraints: Iterable[Constraint] = (),
        constrained_solver: HierarchyMethod = "daqp-hierarchical",
    ) -> None:
        self.levels = _levels(levels)
        self.tasks = [task for level in self.levels for task in level]
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise DimensionError(f"task names must be unique, got {names}")
        arm = self.tasks[0].arm
        for task in self.tasks[1:]:
            if task.arm is not arm:
                raise ModelError(
                    f"task '{task.name}' acts on another DualArm than task "
                    f"'{self.tasks[0].name}': build every task of a stack on one arm"
                )
        self.projection = choice(projection, "projection", PROJECTIONS)
        self.solver = choice(solver, "solver", SOLVERS)
        self.damping = finite_float(damping, "damping", lo=0.0)
        self.rcond = finite_float(rcond, "rcond", lo=0.0, hi=1.0)
        # The fast solver keeps a level only while its infinity-norm condition number
        # cond_inf <= limit; cond_2 <= m cond_inf for m rows, so with limit <= 1 / (m rcond)
        # no singular value it keeps lies below rcond * s_max (what the SVD path drops).
        self.arm = arm
        split = split_speed_limits(_constraints(constraints, arm))
        self.constraints = split.rows
        self.speed_limits = tuple(c for c in (split.levels, split.whole) if c is not None)
        # per-level scaling: asked by a speed limit or (deprecated) by a gain provider
        self._speed_levels = split.levels is not None
        self._scale_all = split.whole
        vmax = np.asarray(arm.model.velocityLimit, dtype=float)
        self._speed_vmax = split.levels.speed_limits if split.levels is not None \
            else np.where(np.isfinite(vmax) & (vmax > 0.0), vmax, np.inf)
        self.scaled_steps = 0
        asking = [t.name for t in self.tasks if t.gain.limits_joint_speed]
        if asking and not self._speed_levels:
            warnings.warn(
                f"the gain providers of tasks {asking} ask the stack to limit the joint speeds "
                "(GainProvider.limits_joint_speed, AdaptiveGain's default), which is "
                "deprecated: give the stack JointVelocityLimits(arm, method='scale-levels') "
                "among its constraints; the next release removes it", DeprecationWarning,
                stacklevel=2)
        choice(constrained_solver, "constrained_solver", HIERARCHY_METHODS)
        self.constrained_solver: HierarchyMethod = constrained_solver
        self.constrained_steps = 0
        self.relaxed_steps = 0
        self._guess: NDArray[np.int8] | None = None
        self.frames = tuple(dict.fromkeys([*(f for task in self.tasks for f in task.frames),
                                           *(f for c in self.constraints for f in c.frames)]))
        self.state = KinematicState(arm.model, self.frames)
        nv = int(arm.nv)
        self.fallbacks = 0
        self._siciliano = self.projection == "siciliano"
        sizes = [sum(t.dim for t in level) for level in self.levels]
        self._offsets = np.cumsum([0, *sizes]).astype(np.int64)
        self._cond_limit = COND_LIMIT if self.rcond == 0.0 else min(
            COND_LIMIT, 1.0 / (self.rcond * max(sizes)))
        self._fast = self.solver == "fast"
        # the compiled step's condition limit; -1 leaves the solution to the SVD path
        self._step_cond = self._cond_limit if self._fast else -1.0
        m = int(self._offsets[-1])
        n_items = len(self.tasks)
        m_max = max(sizes)
        # One float workspace for the compiled step; the stack's buffers are views of it.
        regions = [("e", m), ("J", m * nv), ("xd", m), ("r", m), ("u", m), ("qdot", nv),
                   ("Qa", nv * nv), ("sw", n_items), ("eye", 16),
                   ("fscr", K.FRAME_SCRATCH + 3 * nv), ("cond", 1),
                   ("sscr", int(K.solve_scratch_size(nv, m_max)))]
        starts: dict[str, int] = {}
        size = 0
        for name, n in regions:
            starts[name], size = size, size + n
        self._W = np.zeros(size)
        self._wstart = starts
        W = self._W
        self._e = W[starts["e"]:starts["e"] + m]
        self._J = W[starts["J"]:starts["J"] + m * nv].reshape(m, nv)
        self._xd = W[starts["xd"]:starts["xd"] + m]
        self._r = W[starts["r"]:starts["r"] + m]
        self._u = W[starts["u"]:starts["u"] + m]
        self._qdot = W[starts["qdot"]:starts["qdot"] + nv]
        self._Qa = W[starts["Qa"]:starts["Qa"] + nv * nv].reshape(nv, nv)
        W[starts["eye"]:starts["eye"] + 16] = np.eye(4).reshape(16)
        W[starts["cond"]] = self._step_cond
        self._level_slices = [slice(int(a), int(b)) for a, b in
                              zip(self._offsets[:-1], self._offsets[1:], strict=True)]
        # Per task: (task, e, J rows, xd, r rows, sqrt(weight) or 0 for an unweighted
        # level, u): the stack owns every buffer, so providers shared between tasks or
        # returning their own buffers never mix up the logged commands.
        self._items: list[tuple[Task, NDArray[np.float64], NDArray[np.float64],
                                NDArray[np.float64], NDArray[np.float64], float,
                                NDArray[np.float64]]] = []
        row = 0
        self._task_level = [k for k, level in enumerate(self.levels) for _ in level]
        for level in self.levels:
            for task in level:
                sl = slice(row, row + task.dim)
                sw = float(np.sqrt(task.weight)) if len(level) > 1 else 0.0
                self._items.append((task, self._e[sl], self._J[sl], self._xd[sl],
                                    self._r[sl], sw, self._u[sl]))
                row += task.dim
        W[starts["sw"]:starts["sw"] + n_items] = [item[5] for item in self._items]
        self.errors: list[NDArray[np.float64]] = [item[1] for item in self._items]
        self.commands: list[NDArray[np.float64]] = [item[6] for item in self._items]
        self._n_levels = len(self.levels)
        self._plan_frames: tuple[str, ...] | None = None
        self._changes = ChangeCounter()
        for task in self.tasks:
            task.watch(self._changes)
        self._planned_changes = -1
        self._joint_data: pin.Data | None = None
        self._plan = np.zeros(K.HEADER, dtype=np.int64)
        self._pinned: list[object] = []
        self._dynamic: list[tuple[str, Trajectory, NDArray[np.float64],
                                  NDArray[np.float64]]] = []
        self._external: list[tuple[Task, NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64]]] = []
        self._build_plan(self.state)

    def _build_plan(self, state: KinematicState) -> None:
        """Describe the step to the compiled kernel, for states with ``state.frames``."""
        nv = int(self.arm.nv)
        L = self._n_levels
        n_items = len(self._items)
        m = int(self._offsets[-1])
        specs = []
        for task, *_ in self._items:
            ts = task.kernel_terms(state)
            gs = task.gain.kernel_gain(task.dim) if ts is not None else None
            specs.append((ts, gs))
        # A provider shared with a task on the Python path keeps all its tasks there.
        by_gain: dict[int, list[int]] = {}
        for i, (task, *_) in enumerate(self._items):
            by_gain.setdefault(id(task.gain), []).append(i)
        for group in by_gain.values():
            if any(specs[i][1] is None for i in group):
                for i in group:
                    specs[i] = (None, None)
        header = np.zeros(K.HEADER, dtype=np.int64)
        ints: list[int] = []
        extra: list[int] = []
        pinned: list[object] = []
        dynamic: list[tuple[str, Trajectory, NDArray[np.float64], NDArray[np.float64]]] = []
        external = []
        item0 = K.HEADER + L + 1
        extra0 = item0 + n_items * K.ITEM_INTS

        def address(arr: NDArray[np.float64], shape: tuple[int, ...]) -> int:
            if (arr.dtype != np.float64 or arr.shape != shape
                    or not arr.flags.c_contiguous or not arr.flags.aligned):
                raise DimensionError(f"compiled step: an array of shape {arr.shape} "
                                     f"({arr.dtype}) where ({shape}, float64) was expected")
            pinned.append(arr)
            return int(arr.ctypes.data)

        for (ts, gs), (task, e, J, xd, r, sw, u) in zip(specs, self._items, strict=True):
            row = int(e.ctypes.data - self._e.ctypes.data) // 8
            it = [0] * K.ITEM_INTS
            it[K.IT_ROW], it[K.IT_DIM], it[K.IT_WEIGHTED] = row, task.dim, int(sw != 0.0)
            if ts is None or gs is None:
                external.append((task, e, J, xd, r, u))
                ints += it
                continue
            if ts.kind == "frame":
                assert ts.target is not None
                it[K.IT_TASK] = K.TASK_FRAME
                it[K.IT_F], it[K.IT_REF] = ts.frame, ts.reference
                it[K.IT_MOVES] = int(ts.reference_moves)
                it[K.IT_R0], it[K.IT_R1] = ts.rows
                if ts.target.is_constant:
                    Hd, vel = ts.target.sample_arrays(0.0)
                else:
                    Hd, vel = np.zeros((4, 4)), np.zeros(6)
                    dynamic.append((task.name, ts.target, Hd, vel))
                it[K.IT_A], it[K.IT_B] = address(Hd, (4, 4)), address(vel, (6,))
            else:
                assert ts.indices is not None and ts.joint_target is not None
                it[K.IT_TASK] = K.TASK_JOINT
                it[K.IT_A] = extra0 + len(extra)
                extra += [int(j) for j in ts.indices]
                it[K.IT_B] = address(ts.joint_target, (task.dim,))
            if gs.kind == "fixed":
                it[K.IT_GAIN] = K.GAIN_FIXED
                it[K.IT_GA] = address(gs.arrays[0], (task.dim,))
            else:
                it[K.IT_GAIN] = K.GAIN_NIPID
                it[K.IT_GA] = address(gs.arrays[0], (task.dim, 7))
                it[K.IT_GB] = address(gs.arrays[1], (K.NIPID_PARAMS,))
            ints += it
        st = self._wstart
        header[K.HDR_ITEMS], header[K.HDR_LEVELS], header[K.HDR_NV] = n_items, L, nv
        header[K.HDR_M], header[K.HDR_OFFSETS], header[K.HDR_ITEM0] = m, K.HEADER, item0
        header[K.HDR_WSIZE] = self._W.shape[0]
        for key, name in ((K.HDR_E, "e"), (K.HDR_J, "J"), (K.HDR_XD, "xd"), (K.HDR_R, "r"),
                          (K.HDR_U, "u"), (K.HDR_QDOT, "qdot"), (K.HDR_QA, "Qa"),
                          (K.HDR_SW, "sw"), (K.HDR_EYE, "eye"), (K.HDR_FSCR, "fscr"),
                          (K.HDR_SSCR, "sscr")):
            header[key] = st[name]
        header[K.HDR_SSIZE] = self._W.shape[0] - st["sscr"]
        # velocity(q) in one Pinocchio and one compiled call: every task compiled, on
        # the stack's own state, which reads Pinocchio's joint data in place
        own = self.state
        addressed = (own.buffers.moving and state.frames is own.frames
                     and self._state_into_plan(header, own))
        fused = addressed and not external
        self._plan = np.concatenate([header, self._offsets, np.array(ints, dtype=np.int64),
                                     np.array(extra, dtype=np.int64)]).astype(np.int64)
        self._pinned = pinned
        self._dynamic = dynamic
        self._external = external
        self._plan_frames = state.frames
        self._planned_changes = self._changes.value
        # after the solution: the level speed scaling (a speed limit's, or a provider's
        # deprecated request), then the constraints, then the scaling of the whole qdot
        self._limits_speed = self._speed_levels or any(task.gain.limits_joint_speed
                                                       for task in self.tasks)
        self._post = self._limits_speed or bool(self.constraints) or self._scale_all is not None
        # the state velocity(q) steps in one call (None: none), and whether its qdot is
        # returned as computed (fast solver, nothing applied after it)
        self._fused_state = own if fused else None
        # the state velocity(q) steps in two compiled calls around the tasks outside them
        self._split_state = own if addressed and not fused else None
        self._q_shape = own.q.shape
        # the Pinocchio data whose joint pass those two paths run (the state's own)
        self._joint_data = own.buffers.data
        self._plain = self._fast and not self._post

    def _state_into_plan(self, header: NDArray[np.int64], own: KinematicState) -> bool:
        """Write the addresses of ``own``'s arrays and of the workspace into the header.

        For :func:`~pinodual.control._kernels.planned_step`, which reads them as
        arrays of the shapes checked here: the state's arrays are made once, at its
        construction, and live as long as it does (the stack holds it); the
        workspace lives as long as the stack. False, with nothing written, when
        the state cannot be stepped that way.
        """
        b = own.buffers
        oMi = b.joint_placements
        if oMi is None:
            return False
        nv, k = int(self.arm.nv), len(own.frames)
        arrays = ((K.HDR_S_Q, b.q, (int(b.q.shape[0]),), _F64),
                  (K.HDR_S_JWT, b.joint_jacobian_T, (nv, 6), _F64),
                  (K.HDR_S_OMI, oMi, (oMi.shape[0], 12), _F64),
                  (K.HDR_S_META, b.frame_meta, (k, 2 + nv), np.dtype(np.int64)),
                  (K.HDR_S_PLACEMENT, b.frame_placements, (k, 12), _F64),
                  (K.HDR_S_H, b.H, (k, 4, 4), _F64),
                  (K.HDR_S_J, b.J, (k, 6, nv), _F64),
                  (K.HDR_S_W, self._W, (int(self._W.shape[0]),), _F64))
        for _key, arr, shape, dtype in arrays:
            if (arr.dtype != dtype or arr.shape != shape or not arr.flags.c_contiguous
                    or not arr.flags.aligned):
                return False
        for key, arr, _shape, _dtype in arrays:
            header[key] = int(arr.ctypes.data)
        header[K.HDR_S_NQ], header[K.HDR_S_NJ], header[K.HDR_S_K] = (
            b.q.shape[0], oMi.shape[0], k)
        header[K.HDR_S_SICILIANO] = int(self._siciliano)
        header[K.HDR_S_COND] = self._wstart["cond"]
        header[K.HDR_S_READY] = 1
        return True

    @property
    def compiled(self) -> list[bool]:
        """Per task, whether the compiled step computes it (else :meth:`Task.terms_into`)."""
        ext = {id(item[0]) for item in self._external}
        return [id(task) not in ext for task in self.tasks]

    def reset(self) -> None:
        """Reset every task (and its gain provider) and forget the last active set."""
        for task in self.tasks:
            task.reset()
        self._guess = None

    def velocity(self, q: NDArray[np.float64], t: float, dt: float) -> NDArray[np.float64]:
        """Joint velocity qdot [rad/s] at configuration ``q`` [rad] and time ``t`` [s].

        Updates :attr:`state` at q, then :meth:`velocity_at` it. Calls every
        task's gain provider once (stateful providers advance by one step of
        ``dt`` [s]).

        Raises:
            DimensionError: q has the wrong shape or is not finite, or a task
                returns terms of the wrong shape.

        """
        state = self.state
        # One Pinocchio call and one compiled call when every task is compiled and q is
        # a contiguous float64 array of the right shape (planned_step checks it finite);
        # two compiled calls around the other tasks' terms_into / command_into; the
        # same steps one by one otherwise, and for every error message.
        if (self._planned_changes != self._changes.value or type(q) is not np.ndarray
                or q.dtype is not _F64 or q.shape != self._q_shape
                or not q.flags.c_contiguous
                or not (0.0 < dt < _INF and -_INF < t < _INF)):
            return self.velocity_at(state.update(q), t, dt)
        if state is self._split_state:
            return self._split_velocity(state, q, t, dt)
        if state is not self._fused_state:
            return self.velocity_at(state.update(q), t, dt)
        pin.computeJointJacobians(self.arm.model, self._joint_data, q)
        if self._dynamic:
            self._sample_targets(t)
        code = planned_step(q, self._plan, dt, self.damping)
        if code == self._n_levels and self._plain:
            return self._qdot.copy()
        if code == K.STEP_BAD_Q:
            raise DimensionError("q must be finite")  # the state is left as it was
        return self._after(state, self._finish(code, state), dt)

    def _split_velocity(self, state: KinematicState, q: NDArray[np.float64], t: float,
                        dt: float) -> NDArray[np.float64]:
        """:meth:`velocity_at` of ``state.update(q)`` in two compiled calls.

        The update and the compiled step read the state's arrays at the plan's
        addresses (the same arithmetic, bit for bit); the tasks outside the
        compiled step run between them.
        """
        pin.computeJointJacobians(self.arm.model, self._joint_data, q)
        code = planned_frames(q, self._plan)
        if code == K.STEP_BAD_Q:
            raise DimensionError("q must be finite")  # the state is left as it was
        if code != 0:
            return self.velocity_at(state.update(q), t, dt)
        self._sample_targets(t)
        for task, e, J, xd, r, u in self._external:
            task.terms_into(state, t, e, J, xd)
            task.gain.command_into(e, dt, xd, r, u)
        code = planned_terms(self._plan, dt, self.damping)
        return self._after(state, self._finish(code, state), dt)

    def velocity_at(self, state: KinematicState, t: float, dt: float) -> NDArray[np.float64]:
        """Joint velocity qdot [rad/s] from a kinematic state computed by the caller.

        ``state`` must hold the frames in :attr:`frames` (``arm.state(q,
        stack.frames)`` or the stack's own :attr:`state`). ``errors`` and
        ``commands`` then hold this step's values. Returns a new array.
        """
        if state.model is not self.arm.model:
            raise ModelError("the state is of another model than the stack's arm")
        if not (math.isfinite(t) and math.isfinite(dt) and dt > 0.0):
            raise OptionError(f"t must be finite and dt finite and > 0 [s], got t={t!r}, "
                              f"dt={dt!r}")
        if (state.frames is not self._plan_frames and state.frames != self._plan_frames) \
                or self._planned_changes != self._changes.value:
            self._build_plan(state)
        self._sample_targets(t)
        for task, e, J, xd, r, u in self._external:
            task.terms_into(state, t, e, J, xd)
            task.gain.command_into(e, dt, xd, r, u)
        b = state.buffers
        code = stack_step(b.H, b.J, b.q, self._plan, self._W, dt,
                          self._siciliano, self.damping, self._step_cond)
        return self._after(state, self._finish(code, state), dt)

    def _after(self, state: KinematicState, qdot: NDArray[np.float64], dt: float
               ) -> NDArray[np.float64]:
        """The level speed scaling, then the constraints, then the scaling of qdot."""
        if self._limits_speed:
            qdot = self._limit_speed(qdot)
        if self.constraints:
            qdot = self._constrain(state, qdot, dt)
        if self._scale_all is not None:
            qdot, scaled = self._scale_all.scaled(qdot)
            self.scaled_steps += scaled
        return qdot

    def _sample_targets(self, t: float) -> None:
        for name, trajectory, Hd, vel in self._dynamic:
            H, v = trajectory.sample_arrays(t)
            if not copy_target(H, v, Hd, vel):
                raise DimensionError(f"task '{name}': target arrays have the wrong shape")

    def _finish(self, code: int, state: KinematicState) -> NDArray[np.float64]:
        """Joint velocity for the compiled step's result code (SVD path if it handed over)."""
        if code == self._n_levels and self.solver == "fast":
            return self._qdot.copy()
        if code == K.STEP_GAIN_FAILED:
            task = self._items[int(self._plan[K.HDR_ERR_ITEM])][0]
            raise task.gain.kernel_error(int(self._plan[K.HDR_ERR_COMP]))
        if code < 0:
            raise DimensionError("the stack's compiled step does not fit its buffers "
                                 f"(state frames {state.frames})")
        if self.solver == "fast":
            self.fallbacks += 1
        return self._solve_svd(self._J, self._r)

    def _solve(self, r: NDArray[np.float64], levels: int | None = None, count: bool = True
               ) -> NDArray[np.float64]:
        """Joint velocity of this step's Jacobians for the right-hand sides ``r`` (new array).

        With ``levels``, the solution of the stack cut after its first ``levels`` levels;
        ``count=False`` keeps a hand-over to the SVD out of :attr:`fallbacks`.
        """
        n_levels = len(self.levels) if levels is None else levels
        rows = int(self._offsets[n_levels])
        if self.solver == "fast":
            solved = stack_solve(self._J[:rows], r[:rows], self._offsets[:n_levels + 1],
                                 self._siciliano, self.damping, self._qdot, self._Qa,
                                 self._cond_limit)
            if solved == n_levels:
                return self._qdot.copy()
            if count:
                self.fallbacks += 1
        return self._solve_svd(self._J[:rows], r[:rows], n_levels)

    def _limit_speed(self, qdot: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scale the levels' right-hand sides, by priority, into the joint speed limits.

        The solution is linear in the right-hand sides, so qdot is a sum of parts,
        in priority order: for each level k, its feed-forward's and its commands'
        own motion (the stack cut after level k, with only level k's rows), then
        what the levels below k do to hold their tasks against that motion (the
        whole stack with only level k's rows, minus the own motion; zero with the
        paper's projection). When qdot exceeds the model's velocity limits, each
        part in this order is scaled by the largest factor in [0, 1] that keeps
        every joint within them given the parts before it, so a lower level is
        slowed down before a higher one. Every part of level k lies in the null
        space of the levels above k, so the priorities hold: J_1 qdot is level
        1's scaled right-hand side. The tasks' commands are scaled by their
        level's command factor and their providers told through
        ``command_scaled``.
        """
        lim = self._speed_vmax * (1.0 - 1e-9)
        if np.all(np.abs(qdot) <= lim):
            return qdot
        r_ff = np.empty_like(self._r)
        row = 0
        for _task, _e, _J, xd, _rows, sw, _u in self._items:
            r_ff[row:row + xd.size] = xd * sw if sw else xd
            row += xd.size
        r_fb = self._r - r_ff
        base = np.zeros_like(qdot)

        def fit(part: NDArray[np.float64]) -> float:
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(part > 0.0, (lim - base) / part,
                                np.where(part < 0.0, (-lim - base) / part, np.inf))
            return float(min(1.0, max(0.0, float(np.min(room)))))

        scales = []
        last = len(self.levels) - 1
        for k, sl in enumerate(self._level_slices):
            factors = []
            hold = np.zeros_like(qdot)
            for src in (r_ff, r_fb):
                r_sel = np.zeros_like(self._r)
                r_sel[sl] = src[sl]
                own = self._solve(r_sel, k + 1, count=False)
                s = fit(own)
                base = base + s * own
                factors.append(s)
                if k < last:
                    hold += s * (self._solve(r_sel, count=False) - own)
            if k < last:
                base = base + fit(hold) * hold
            scales.append(factors[1])
        for (task, _e, _J, _xd, _r, _sw, u), k in zip(self._items, self._task_level,
                                                      strict=True):
            if scales[k] < 1.0:
                u *= scales[k]
                task.gain.command_scaled(scales[k])
        return base

    def _constrain(self, state: KinematicState, qdot: NDArray[np.float64], dt: float
                   ) -> NDArray[np.float64]:
        """The equality-only qdot if it meets every constraint row, else the constrained one.

        When every constraint declares :meth:`~pinodual.Constraint.joint_bounds`
        their bounds are merged and the stacked levels solved in place
        (:func:`~pinodual.control.hierarchy.solve_box_hierarchy`); otherwise the
        rows go to :func:`~pinodual.control.hierarchy.solve_hierarchy`. Both give
        the same answer. The previous step's active bounds are the solver's first
        guess: that changes how fast the answer comes, not the answer (the solver
        certifies the active set it returns).
        """
        bounds = (merged_joint_bounds(self.constraints, state, dt)
                  if self.constrained_solver == "daqp-hierarchical" else None)
        if bounds is not None:
            lb, ub = bounds
            if bounds_hold(lb, ub, qdot):  # to 1e-12 relative, as rows_hold
                self._guess = None
                return qdot
            self.constrained_steps += 1
            result = solve_box_hierarchy(self._J, self._r, self._offsets, lb, ub, self.rcond,
                                         self._try_equalities(), self._first_guess(qdot))
        else:
            rows = [c.rows(state, dt) for c in self.constraints]
            if all(rows_hold(r.A, r.lower, r.upper, qdot) for r in rows):  # to 1e-12 relative
                self._guess = None
                return qdot
            self.constrained_steps += 1
            C = np.vstack([r.A for r in rows])
            lower = np.concatenate([r.lower for r in rows])
            upper = np.concatenate([r.upper for r in rows])
            levels = [(self._J[sl], self._r[sl]) for sl in self._level_slices]
            result = solve_hierarchy(levels, C, lower, upper, self.rcond,
                                     self.constrained_solver,
                                     try_equalities=self._try_equalities(),
                                     guess=self._first_guess(qdot))
        self.relaxed_steps += int(result.relaxed)
        self._guess = result.active if result.active.shape == qdot.shape else None
        return result.qdot

    def _try_equalities(self) -> bool:
        """Whether the solver should try the equality-only optimum first.

        Not with the undamped Siciliano-Slotine projection: its qdot, just checked
        against the rows, is that optimum.
        """
        return not (self._siciliano and self.damping == 0.0)

    def _first_guess(self, qdot: NDArray[np.float64]) -> NDArray[np.int8]:
        """The previous step's active bounds, or none held."""
        return self._guess if self._guess is not None else np.zeros(qdot.shape[0], np.int8)

    def check_terms_finite(self, t: float) -> None:
        """Check the error, Jacobian and feed-forward of every task at the last step.

        Raises:
            DimensionError: Naming the first task and term that is not finite (at a
                finite q that is the task's or its target's fault, not divergence).

        """
        for task, e, J, xd, *_ in self._items:
            for what, arr in (("error", e), ("Jacobian", J), ("feed-forward", xd)):
                if not np.all(np.isfinite(arr)):
                    raise DimensionError(f"task '{task.name}': {what} is not finite at "
                                         f"t = {t:g} s (is its target a finite pose?)")

    def _solve_svd(
        self, J_all: NDArray[np.float64], r_all: NDArray[np.float64],
        levels: int | None = None,
    ) -> NDArray[np.float64]:
        """The same equations through the rank-revealing SVD at every level (robust path).

        With ``levels``, only the first ``levels`` levels (the rows they hold).
        """
        n = J_all.shape[1]
        qdot = np.zeros(n)
        N: NDArray[np.float64] | None = None
        n_levels = len(self.levels) if levels is None else levels
        last = n_levels - 1
        for k, sl in enumerate(self._level_slices[:n_levels]):
            J = J_all[sl]
            r = r_all[sl]
            if self.projection == "paper":
                pi = svd_pseudo_inverse(J, self.damping, self.rcond)
                step = pi.pinv @ r
                qdot += step if N is None else N @ step
                if k < last:
                    if N is None:
                        N = np.eye(n) - pi.row_basis.T @ pi.row_basis
                    else:
                        basis = svd_pseudo_inverse(J @ N, 0.0, self.rcond).row_basis
                        N = N - basis.T @ basis
            else:
                JN = J if N is None else J @ N
                pi = svd_pseudo_inverse(JN, self.damping, self.rcond)
                qdot += pi.pinv @ (r - J @ qdot)
                if k < last:
                    base = np.eye(n) if N is None else N
                    N = base - pi.row_basis.T @ pi.row_basis
        return qdot

    def __reduce__(self) -> tuple[Any, ...]:
        """Copies and pickles rebuild the stack from its levels, options and constraints.

        The stack's buffers are views of one workspace and its compiled plan holds
        the addresses of its own arrays and of its providers' states, none of
        which a field-by-field copy would keep: ``copy.deepcopy`` and ``pickle``
        therefore build a new stack (its tasks, providers and constraints copied
        as they are, mid-run state included) and carry over the counters and the
        last active set. The copy's next ``velocity(q, t, dt)`` equals the
        original's to the last bit.
        """
        counters = (self.fallbacks, self.constrained_steps, self.relaxed_steps, self._guess,
                    self.scaled_steps)
        constraints = [*self.constraints, *self.speed_limits]
        return (_rebuilt_stack, ([list(level) for level in self.levels], self.projection,
                                 self.damping, self.rcond, self.solver, constraints,
                                 self.constrained_solver, counters))

    def __repr__(self) -> str:
        return (
            f"TaskStack({[[t.name for t in level] for level in self.levels]}, "
            f"projection={self.projection!r}, "
            f"damping={self.damping})"
        )


def _rebuilt_stack(levels: list[list[Task]], projection: Projection, damping: float,
                   rcond: float, solver: Solver, constraints: list[Constraint],
                   constrained_solver: HierarchyMethod,
                   counters: tuple[int, int, int, NDArray[np.int8] | None, int]) -> TaskStack:
    """A :class:`TaskStack` rebuilt from its parts (:meth:`TaskStack.__reduce__`)."""
    with warnings.catch_warnings():  # the original warned about its providers already
        warnings.simplefilter("ignore", DeprecationWarning)
        stack = TaskStack(levels, projection=projection, damping=damping, rcond=rcond,
                          solver=solver, constraints=constraints,
                          constrained_solver=constrained_solver)
    (stack.fallbacks, stack.constrained_steps, stack.relaxed_steps, stack._guess,
     stack.scaled_steps) = counters
    return stack
