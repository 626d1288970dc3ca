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

Joint speed limits: when a task's gain provider sets
:attr:`~pinodual.GainProvider.limits_joint_speed`, the stack keeps every joint
speed within the model's velocity limits by scaling each level's feed-forward
and commands, highest priority first, and tells the providers through
:meth:`~pinodual.GainProvider.command_scaled` (see ``TaskStack._limit_speed``
and docs/adaptive.md); the priorities still hold.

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
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import choice, finite_float, require_type
from pinodual.control._hierarchy_kernels import bounds_hold, rows_hold
from pinodual.control._kernels import (
    COND_LIMIT,
    NIPID_PARAMS,
    copy_target,
    planned_frames,
    planned_step,
    planned_terms,
    solve_scratch_size,
    stack_solve,
    stack_step,
)
from pinodual.control.constraints.constraint import Constraint, merged_joint_bounds
from pinodual.control.hierarchy import (
    HIERARCHY_METHODS,
    HierarchyMethod,
    solve_box_hierarchy,
    solve_hierarchy,
)
from pinodual.control.linalg import DEFAULT_RCOND, svd_pseudo_inverse
from pinodual.control.plan import (
    GAIN,
    HDR,
    HEADER,
    PHASE,
    STEP,
    TASK,
    Header,
    Item,
    PlanWriter,
    workspace,
)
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
            undamped).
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
        constraints: The constraints, as a tuple.
        constrained_steps: How many steps needed the constrained solver.
        relaxed_steps: How many of those had to relax infeasible rows to contain 0.

    Raises:
        ArgumentTypeError: A level is not a task or a list of tasks.
        DimensionError: No tasks, an empty level or repeated names (of tasks or
            of constraints).
        ModelError: Tasks or constraints built on different arms.
        OptionError: Unknown projection or solver, bad damping or rcond.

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
        self.constraints = _constraints(constraints, arm)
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
        # One float workspace for the compiled step (its regions declared in
        # pinodual.control.plan); the stack's buffers are views of it.
        ws = workspace(m, nv, n_items, int(solve_scratch_size(nv, m_max)))
        self._W = np.zeros(ws.size)
        self._ws = ws
        W = self._W
        self._e = ws.view(W, "e")
        self._J = ws.view(W, "J").reshape(m, nv)
        self._xd = ws.view(W, "xd")
        self._r = ws.view(W, "r")
        self._u = ws.view(W, "u")
        self._qdot = ws.view(W, "qdot")
        self._Qa = ws.view(W, "Qa").reshape(nv, nv)
        ws.view(W, "eye")[:] = np.eye(4).reshape(16)
        ws.view(W, "cond")[0] = self._step_cond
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
        ws.view(W, "sw")[:] = [item[5] for item in self._items]
        self.errors: list[NDArray[np.float64]] = [item[1] for item in self._items]
        self.commands: list[NDArray[np.float64]] = [item[6] for item in self._items]
        self._n_levels = len(self.levels)
        self._plan_frames: tuple[str, ...] | None = None
        self._changes = ChangeCounter()
        for task in self.tasks:
            task.watch(self._changes)
        self._planned_changes = -1
        self._joint_data: pin.Data | None = None
        self._plan = np.zeros(HEADER, dtype=np.int64)
        self._pinned: list[object] = []
        self._dynamic: list[tuple[str, Trajectory, NDArray[np.float64],
                                  NDArray[np.float64]]] = []
        # per task not wholly in the compiled step: (task, e, J, xd, r, u, whether its
        # terms are computed in Python, whether its command is)
        self._external: list[tuple[Task, NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64], bool, bool]] = []
        self._build_plan(self.state)

    def _build_plan(self, state: KinematicState) -> None:
        """Describe the step to the compiled kernel, for states with ``state.frames``.

        The plan's layout is :mod:`pinodual.control.plan`'s. A task's terms are
        computed in the compiled step when it describes them (:meth:`Task.kernel_terms`),
        else by :meth:`Task.terms_into` before the compiled gains; its command is
        computed there when its provider describes itself
        (:meth:`GainProvider.kernel_gain`), else by :meth:`GainProvider.command_into`
        after the compiled terms. A provider applied in Python for one task is so for
        all its tasks, so that it steps in task order.
        """
        nv = int(self.arm.nv)
        specs = []
        for task, *_ in self._items:
            specs.append((task.kernel_terms(state), task.gain.kernel_gain(task.dim)))
        # A provider applied in Python for one of its tasks is applied so for all of them.
        by_gain: dict[int, list[int]] = {}
        for i, (task, *_) in enumerate(self._items):
            by_gain.setdefault(id(task.gain), []).append(i)
        for group in by_gain.values():
            if any(specs[i][1] is None for i in group):
                for i in group:
                    specs[i] = (specs[i][0], None)
        writer = PlanWriter(self._offsets, len(self._items))
        pinned: list[object] = []
        dynamic: list[tuple[str, Trajectory, NDArray[np.float64], NDArray[np.float64]]] = []
        external = []

        def address(arr: NDArray[Any], shape: tuple[int, ...], dtype: np.dtype[Any] = _F64
                    ) -> int:
            if (arr.dtype != dtype or arr.shape != shape
                    or not arr.flags.c_contiguous or not arr.flags.aligned):
                raise DimensionError(f"compiled step: an array of shape {arr.shape} "
                                     f"({arr.dtype}) where ({shape}, {dtype}) was expected")
            pinned.append(arr)
            return int(arr.ctypes.data)

        for (ts, gs), (task, e, J, xd, r, sw, u) in zip(specs, self._items, strict=True):
            item = Item(row=int(e.ctypes.data - self._e.ctypes.data) // 8, dim=task.dim,
                        weighted=int(sw != 0.0))
            if ts is None or gs is None:
                external.append((task, e, J, xd, r, u, ts is None, gs is None))
            if ts is None:
                pass
            elif ts.kind == "frame":
                assert ts.target is not None
                if ts.target.is_constant:
                    Hd, vel = ts.target.sample_arrays(0.0)
                else:
                    Hd, vel = np.zeros((4, 4)), np.zeros(6)
                    dynamic.append((task.name, ts.target, Hd, vel))
                item = item._replace(task=TASK.frame, frame=ts.frame, reference=ts.reference,
                                     reference_moves=int(ts.reference_moves), r0=ts.rows[0],
                                     r1=ts.rows[1], target=address(Hd, (4, 4)),
                                     velocity=address(vel, (6,)))
            elif ts.kind == "joint":
                assert ts.indices is not None and ts.joint_target is not None
                item = item._replace(task=TASK.joint, joints=writer.add_joints(ts.indices),
                                     target=address(ts.joint_target, (task.dim,)))
            else:
                assert ts.function is not None and ts.params is not None
                frames = np.array([state.index(f) for f in task.frames], dtype=np.int64)
                item = item._replace(
                    task=TASK.compiled, function=ts.function.address,
                    frames=address(frames, frames.shape, np.dtype(np.int64)),
                    n_frames=frames.shape[0], params=address(ts.params, ts.params.shape),
                    n_params=ts.params.shape[0])
                pinned.append(ts.function)
            if gs is None:
                pass
            elif gs.kind == "fixed":
                item = item._replace(gain=GAIN.fixed,
                                     gain_state=address(gs.arrays[0], (task.dim,)))
            elif gs.kind == "nipid":
                item = item._replace(gain=GAIN.nipid,
                                     gain_state=address(gs.arrays[0], (task.dim, 7)),
                                     gain_params=address(gs.arrays[1], (NIPID_PARAMS,)))
            else:
                assert gs.function is not None
                state_arr = gs.arrays[0]
                item = item._replace(gain=GAIN.compiled, gain_function=gs.function.address,
                                     gain_state=address(state_arr, state_arr.shape),
                                     gain_size=state_arr.shape[0])
                pinned.append(gs.function)
            writer.items.append(item)
        ws = self._ws
        header = Header(items=len(self._items), levels=self._n_levels, nv=nv,
                        m=int(self._offsets[-1]), wsize=ws.size, e=ws.e[0], J=ws.J[0],
                        xd=ws.xd[0], r=ws.r[0], u=ws.u[0], qdot=ws.qdot[0], Qa=ws.Qa[0],
                        sw=ws.sw[0], eye=ws.eye[0], fscr=ws.fscr[0], sscr=ws.sscr[0],
                        ssize=ws.sscr[1])
        # velocity(q) in one Pinocchio and one compiled call: every task compiled, on
        # the stack's own state, which reads Pinocchio's joint data in place
        own = self.state
        with_state = (self._state_into_plan(header, own)
                      if own.buffers.moving and state.frames is own.frames else None)
        addressed = with_state is not None
        fused = addressed and not external
        self._plan = writer.array(with_state or header)
        self._pinned = pinned
        self._dynamic = dynamic
        self._external = external
        self._plan_frames = state.frames
        self._planned_changes = self._changes.value
        # after the solution: the speed limits some providers ask for, then the constraints
        self._limits_speed = any(task.gain.limits_joint_speed for task in self.tasks)
        self._post = self._limits_speed or bool(self.constraints)
        # the state velocity(q) steps in one call (None: none), and whether its qdot is
        # returned as computed (fast solver, nothing applied after it)
        self._fused_state = own if fused else None
        # the state velocity(q) steps in two compiled calls around the tasks outside them
        self._split_state = own if addressed and not fused else None
        self._q_shape = own.q.shape
        # the Pinocchio data whose joint pass those two paths run (the state's own)
        self._joint_data = own.buffers.data
        self._plain = self._fast and not self._post

    def _state_into_plan(self, header: Header, own: KinematicState) -> Header | None:
        """``header`` with the addresses of ``own``'s arrays and of the workspace.

        For :func:`~pinodual.control._kernels.planned_step`, which reads them as
        arrays of the shapes checked here: the state's arrays are made once, at its
        construction, and live as long as it does (the stack holds it); the
        workspace lives as long as the stack. None when the state cannot be
        stepped that way.
        """
        b = own.buffers
        oMi = b.joint_placements
        if oMi is None:
            return None
        nv, k = int(self.arm.nv), len(own.frames)
        arrays = (("s_q", b.q, (int(b.q.shape[0]),), _F64),
                  ("s_jwt", b.joint_jacobian_T, (nv, 6), _F64),
                  ("s_omi", oMi, (oMi.shape[0], 12), _F64),
                  ("s_meta", b.frame_meta, (k, 2 + nv), np.dtype(np.int64)),
                  ("s_placement", b.frame_placements, (k, 12), _F64),
                  ("s_h", b.H, (k, 4, 4), _F64),
                  ("s_j", b.J, (k, 6, nv), _F64),
                  ("s_w", self._W, (int(self._W.shape[0]),), _F64))
        for _key, arr, shape, dtype in arrays:
            if (arr.dtype != dtype or arr.shape != shape or not arr.flags.c_contiguous
                    or not arr.flags.aligned):
                return None
        return header._replace(
            **{key: int(arr.ctypes.data) for key, arr, _shape, _dtype in arrays},
            s_nq=b.q.shape[0], s_nj=oMi.shape[0], s_k=k, s_siciliano=int(self._siciliano),
            s_cond=self._ws.cond[0], s_ready=1)

    @property
    def compiled(self) -> list[bool]:
        """Per task, whether the compiled step computes it wholly: its terms and its command.

        False when :meth:`Task.terms_into` computes its terms or
        :meth:`GainProvider.command_into` its command.
        """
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
        code = planned_step(q, self._plan, t, dt, self.damping)
        if code == self._n_levels and self._plain:
            return self._qdot.copy()
        if code == STEP.bad_q:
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
        if self._dynamic:
            self._sample_targets(t)
        code = planned_frames(q, self._plan, t)
        if code == STEP.bad_q:
            raise DimensionError("q must be finite")  # the state is left as it was
        if code != 0:
            return self.velocity_at(state.update(q), t, dt)
        self._run_external(state, t, dt)
        code = planned_terms(self._plan, t, dt, self.damping)
        if code == self._n_levels and self._plain:
            return self._qdot.copy()
        return self._after(state, self._finish(code, state), dt)

    def _run_external(self, state: KinematicState, t: float, dt: float) -> None:
        """The terms and commands outside the compiled step, in task order."""
        for task, e, J, xd, r, u, python_terms, python_gain in self._external:
            if python_terms:
                task.terms_into(state, t, e, J, xd)
            if python_gain:
                task.gain.command_into(e, dt, xd, r, u)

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
        b = state.buffers
        if self._external:
            # the compiled terms, the others' terms and commands, then the compiled rest
            code = stack_step(b.H, b.J, b.q, self._plan, self._W, t, dt, self._siciliano,
                              self.damping, self._step_cond, PHASE.terms)
            if code < 0:
                return self._finish(code, state)
            self._run_external(state, t, dt)
            phase = PHASE.rest
        else:
            phase = PHASE.all
        code = stack_step(b.H, b.J, b.q, self._plan, self._W, t, dt,
                          self._siciliano, self.damping, self._step_cond, phase)
        return self._after(state, self._finish(code, state), dt)

    def _after(self, state: KinematicState, qdot: NDArray[np.float64], dt: float
               ) -> NDArray[np.float64]:
        """The speed limits some providers ask for, then the constraints."""
        if self._limits_speed:
            qdot = self._limit_speed(qdot)
        if self.constraints:
            qdot = self._constrain(state, qdot, dt)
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
        if code == STEP.gain_failed:
            task = self._items[int(self._plan[HDR.err_item])][0]
            raise task.gain.kernel_error(int(self._plan[HDR.err_comp]))
        if code == STEP.terms_failed:
            task = self._items[int(self._plan[HDR.err_item])][0]
            raise DimensionError(f"task '{task.name}': its compiled terms function returned "
                                 "False")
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
        vmax = self.arm.model.velocityLimit
        lim = np.where(np.isfinite(vmax) & (vmax > 0.0), vmax, np.inf) * (1.0 - 1e-9)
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
        counters = (self.fallbacks, self.constrained_steps, self.relaxed_steps, self._guess)
        return (_rebuilt_stack, ([list(level) for level in self.levels], self.projection,
                                 self.damping, self.rcond, self.solver, list(self.constraints),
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
                   counters: tuple[int, int, int, NDArray[np.int8] | None]) -> TaskStack:
    """A :class:`TaskStack` rebuilt from its parts (:meth:`TaskStack.__reduce__`)."""
    stack = TaskStack(levels, projection=projection, damping=damping, rcond=rcond,
                      solver=solver, constraints=constraints,
                      constrained_solver=constrained_solver)
    stack.fallbacks, stack.constrained_steps, stack.relaxed_steps, stack._guess = counters
    return stack
