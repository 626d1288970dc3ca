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
:meth:`~pinodual.GainProvider.command_scaled` (:mod:`pinodual.control.speed_limits`,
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

Tasks and providers that describe themselves (:meth:`Task.kernel_terms`,
:meth:`GainProvider.kernel_gain`: the built-in ones, and user ones with compiled
functions) run in one compiled call per step
(:func:`pinodual.control._kernels.stack_step`: terms, gains, weights and the
solution), the others through :meth:`Task.terms_into` and
:meth:`GainProvider.command_into` around it, into the same buffers
(:mod:`pinodual.control.planner` says which runs where). The plan is rebuilt when
a task has advanced the stack's :class:`~pinodual.control.tasks.task.ChangeCounter`
(:meth:`Task.watch`, :meth:`Task.mark_changed`: a replaced gain or target). The
solve is the stack's solver's (:mod:`pinodual.control.priority.solvers`).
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
from pinodual.control._kernels import (
    copy_target,
    planned_frames,
    planned_step,
    planned_terms,
    stack_step,
)
from pinodual.control.constrained_pass import constrain
from pinodual.control.constraints.constraint import Constraint
from pinodual.control.constraints.velocity import split_speed_limits
from pinodual.control.hierarchy import HierarchyMethod
from pinodual.control.linalg import DEFAULT_RCOND
from pinodual.control.plan import HDR, HEADER, PHASE, STEP, workspace
from pinodual.control.planner import External, StackItem, plan_step
from pinodual.control.priority.gram_schmidt import COND_LIMIT, solve_scratch_size
from pinodual.control.priority.solvers import (
    ConstrainedSolver,
    PriorityProblem,
    PrioritySolver,
    priority_solver,
)
from pinodual.control.priority.solvers import constrained_solver as constrained_solver_for
from pinodual.control.speed_limits import limit_speed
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
            rank-revealing SVD (:mod:`pinodual.control.priority.svd`); or an
            instance of a :class:`~pinodual.control.priority.solvers.PrioritySolver`
            subclass. Both built-in solvers give the same qdot to rounding error
            (1e-12 relative on the tests' configurations; a few 1e-10 close to the
            condition limit). A larger ``rcond`` lowers the fast solver's condition
            limit, so both drop the same directions.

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
            (see :mod:`pinodual.control.hierarchy`; both exact to rounding), or an
            instance of a :class:`~pinodual.control.priority.solvers.ConstrainedSolver`
            subclass.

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
        OptionError: Unknown projection or solver name, bad damping or rcond, or
            more JointVelocityLimits with the same scaling method.

    """

    def __init__(
        self,
        levels: Iterable[Task | Sequence[Task]],
        projection: Projection = "paper",
        damping: float = 0.0,
        rcond: float = DEFAULT_RCOND,
        solver: Solver | PrioritySolver = "fast",
        constraints: Iterable[Constraint] = (),
        constrained_solver: HierarchyMethod | ConstrainedSolver = "daqp-hierarchical",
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
        self._solver = priority_solver(solver, "solver")
        self.solver = solver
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
        self._constrained = constrained_solver_for(constrained_solver, "constrained_solver")
        self.constrained_solver = constrained_solver
        self._takes_bounds = self._constrained.takes_bounds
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
        # the compiled step's condition limit; -1 leaves the solution to the solver
        limit = self._solver.compiled_limit(self._cond_limit)
        self._fast = limit is not None
        self._step_cond = -1.0 if limit is None else float(limit)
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
        self._items: list[StackItem] = []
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
        self._dynamic: list[tuple[str, Trajectory, NDArray[np.float64], NDArray[np.float64]]] = []
        self._external: list[External] = []  # per task not wholly in the compiled step
        self._build_plan(self.state)

    def _build_plan(self, state: KinematicState) -> None:
        """Describe the step to the compiled kernel, for states with ``state.frames``.

        :func:`~pinodual.control.planner.plan_step` writes the plan; the stack keeps
        what it needs to step it.
        """
        own = self.state
        planned = plan_step(self._items, self._offsets, self._ws, self._W, self._e, state, own,
                            self._siciliano)
        self._plan = planned.plan
        self._pinned = planned.pinned
        self._dynamic = planned.dynamic
        self._external = planned.external
        self._plan_frames = state.frames
        self._planned_changes = self._changes.value
        # after the solution: the level speed scaling (a speed limit's, or a provider's
        # deprecated request), then the constraints, then the scaling of the whole qdot
        self._limits_speed = self._speed_levels or any(task.gain.limits_joint_speed
                                                       for task in self.tasks)
        self._post = self._limits_speed or bool(self.constraints) or self._scale_all is not None
        # velocity(q) in one Pinocchio and one compiled call: every task compiled, on
        # the stack's own state, which reads Pinocchio's joint data in place
        fused = planned.with_state and not planned.external
        # the state velocity(q) steps in one call (None: none), and whether its qdot is
        # returned as computed (fast solver, nothing applied after it)
        self._fused_state = own if fused else None
        # the state velocity(q) steps in two compiled calls around the tasks outside them
        self._split_state = own if planned.with_state and not fused else None
        self._q_shape = own.q.shape
        # the Pinocchio data whose joint pass those two paths run (the state's own)
        self._joint_data = own.buffers.data
        self._plain = self._fast and not self._post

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
        if code != 0:
            if code == STEP.bad_q:
                raise DimensionError("q must be finite")  # the state is left as it was
            return self.velocity_at(state.update(q), t, dt)
        self._run_external(state, t, dt)
        code = planned_terms(self._plan, t, dt, self.damping)
        if code == self._n_levels and self._plain:
            return self._qdot.copy()
        return self._after(state, self._finish(code, state), dt)

    def _run_external(self, state: KinematicState, t: float, dt: float) -> None:
        """The terms and commands outside the compiled step, in task order."""
        for task, e, J, xd, r, u, write, command, python_terms, python_gain in self._external:
            if write is not None:  # the default terms_into, bound to the rows when planned
                write(state, t)
            elif python_terms:
                task.terms_into(state, t, e, J, xd)
            if command is not None:  # the default command_into, bound likewise
                command(dt)
            elif python_gain:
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
        """The level speed scaling, then the constraints, then the scaling of qdot."""
        if self._limits_speed:  # by priority (pinodual.control.speed_limits)
            qdot = limit_speed(qdot, self._speed_vmax, self._r, self._items, self._level_slices,
                               self._task_level,
                               lambda r, levels: self._solve(r, levels, count=False))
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
        """Joint velocity for the compiled step's result code (the solver's if it handed over)."""
        if code == self._n_levels and self._fast:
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
        problem = self._problem(self._r, self._n_levels)
        if self._fast:  # the compiled solve declined a level
            self.fallbacks += 1
            return self._solver.fallback(problem)
        return self._solver.solve(problem)[0]

    def _problem(self, r: NDArray[np.float64], levels: int) -> PriorityProblem:
        rows = int(self._offsets[levels])
        return PriorityProblem(self._J[:rows], r[:rows], self._offsets[:levels + 1],
                               self._siciliano, self.damping, self.rcond, self._cond_limit)

    def _solve(self, r: NDArray[np.float64], levels: int | None = None, count: bool = True
               ) -> NDArray[np.float64]:
        """Joint velocity of this step's Jacobians for the right-hand sides ``r`` (new array).

        With ``levels``, the solution of the stack cut after its first ``levels`` levels;
        ``count=False`` keeps a hand-over to a fallback out of :attr:`fallbacks`.
        """
        qdot, handed_over = self._solver.solve(
            self._problem(r, len(self.levels) if levels is None else levels))
        if handed_over and count:
            self.fallbacks += 1
        return qdot

    def _constrain(self, state: KinematicState, qdot: NDArray[np.float64], dt: float
                   ) -> NDArray[np.float64]:
        """The joint velocity held to the constraints (:func:`.constrained_pass.constrain`).

        Not trying the equality-only optimum first with the undamped
        Siciliano-Slotine projection: its qdot, just checked against the rows, is
        that optimum.
        """
        step = constrain(self._constrained, self._takes_bounds, self.constraints, state, qdot,
                         dt, self._J, self._r, self._offsets, self._level_slices, self.rcond,
                         not (self._siciliano and self.damping == 0.0), self._guess)
        if step is None:  # every row holds
            self._guess = None
            return qdot
        self.constrained_steps += 1
        self.relaxed_steps += int(step.relaxed)
        self._guess = step.active
        return step.qdot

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
                   rcond: float, solver: Solver | PrioritySolver, constraints: list[Constraint],
                   constrained_solver: HierarchyMethod | ConstrainedSolver,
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
