"""The solver interface of a task stack: equality-only and constrained, by name or by instance.

A :class:`~pinodual.TaskStack` takes ``solver=`` (equality-only: strict priority
between its levels, least squares inside each) and ``constrained_solver=`` (the
same under hard constraints, used in the steps where the equality-only answer
violates one) either as a name or as an instance of a subclass of
:class:`PrioritySolver` / :class:`ConstrainedSolver`. A new solver is one class:

- equality-only: implement :meth:`PrioritySolver.solve` (the levels stacked,
  rows ``offsets[k]:offsets[k+1]``); :meth:`PrioritySolver.compiled_limit` tells
  the stack whether its compiled step solves first (the Gram-Schmidt core), the
  solver being asked only when that declines;
- constrained: implement :meth:`ConstrainedSolver.solve` (the levels and the
  rows ``lower <= C qdot <= upper``), and :meth:`ConstrainedSolver.solve_bounds`
  when it has a faster path for constraints that are all joint bounds.

Built in: ``"fast"`` (:class:`FastSolver`) and ``"svd"`` (:class:`SVDSolver`);
``"daqp-hierarchical"`` (:class:`DaqpHierarchical`) and ``"cascade"``
(:class:`Cascade`), both in :mod:`pinodual.control.hierarchy`.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from pinodual.control.hierarchy import (
    HierarchyMethod,
    HierarchyResult,
    solve_box_hierarchy,
    solve_hierarchy,
)
from pinodual.control.priority.gram_schmidt import stack_solve
from pinodual.control.priority.svd import svd_solve
from pinodual.exceptions import ArgumentTypeError, OptionError

__all__ = ["CONSTRAINED_SOLVERS", "EQUALITY_SOLVERS", "Cascade", "ConstrainedSolver",
           "DaqpHierarchical", "FastSolver", "PriorityProblem", "PrioritySolver", "SVDSolver",
           "constrained_solver", "priority_solver"]


class PriorityProblem(NamedTuple):
    """One equality-only solve: the levels stacked and how to solve them.

    Attributes:
        J: The levels' Jacobian rows, stacked, (m, nv), C-contiguous.
        r: Their right-hand sides ``xd + u`` (task units per second), (m,).
        offsets: Level k is rows ``offsets[k]:offsets[k+1]`` (int64, from 0 to m).
        siciliano: The Siciliano-Slotine projection (else the paper's).
        damping: Damping of the pseudo-inverses (0: exact).
        rcond: Relative singular-value threshold of the rank decision.
        cond_limit: The stack's condition limit of the fast solver (rcond made an
            infinity-norm condition number: docs/performance.md).

    """

    J: NDArray[np.float64]
    r: NDArray[np.float64]
    offsets: NDArray[np.int64]
    siciliano: bool
    damping: float
    rcond: float
    cond_limit: float


class PrioritySolver(ABC):
    """Equality-only strict priority: the joint velocity of stacked levels."""

    name: ClassVar[str] = "custom"

    def compiled_limit(self, cond_limit: float) -> float | None:
        """The condition limit of the stack's compiled Gram-Schmidt solve, or None.

        None (the default): the compiled step stops before the solve and the stack
        calls :meth:`solve` at every step. A number: the compiled step solves, and
        :meth:`solve` is called only when it declines a level above that limit.
        """
        return None

    @abstractmethod
    def solve(self, problem: PriorityProblem) -> tuple[NDArray[np.float64], bool]:
        """``(qdot, handed_over)``: the joint velocity and whether a fallback gave it.

        qdot [rad/s] is a new array; ``handed_over`` says that the solver left its
        first method for a fallback (counted in ``TaskStack.fallbacks``).
        """

    def fallback(self, problem: PriorityProblem) -> NDArray[np.float64]:
        """The joint velocity when the compiled step's solve declined a level.

        See :meth:`compiled_limit`; the default is :meth:`solve`'s answer.
        """
        return self.solve(problem)[0]

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), ())


class SVDSolver(PrioritySolver):
    """The rank-revealing SVD at every level (:func:`pinodual.control.priority.svd.svd_solve`)."""

    name: ClassVar[str] = "svd"

    def solve(self, problem: PriorityProblem) -> tuple[NDArray[np.float64], bool]:
        """The SVD solve; never hands over."""
        slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(problem.offsets)]
        return svd_solve(problem.J, problem.r, slices, problem.siciliano, problem.damping,
                         problem.rcond), False

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), ())


class FastSolver(SVDSolver):
    """Compiled Gram-Schmidt, handing a level above the condition limit to the SVD.

    Both give the same qdot to rounding error (1e-12 relative on the tests'
    configurations; a few 1e-10 close to the condition limit).
    """

    name: ClassVar[str] = "fast"

    def __init__(self) -> None:
        self._scratch: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def compiled_limit(self, cond_limit: float) -> float | None:
        """The stack's condition limit: the compiled step solves first."""
        return cond_limit

    def solve(self, problem: PriorityProblem) -> tuple[NDArray[np.float64], bool]:
        """The compiled Gram-Schmidt solve, or the SVD's when it declines a level."""
        n = problem.J.shape[1]
        if self._scratch is None or self._scratch[0].shape[0] != n:
            self._scratch = (np.zeros(n), np.zeros((n, n)))
        qdot, Qa = self._scratch
        levels = problem.offsets.shape[0] - 1
        solved = stack_solve(problem.J, problem.r, problem.offsets, problem.siciliano,
                             problem.damping, qdot, Qa, problem.cond_limit)
        if solved == levels:
            return qdot.copy(), False
        return self.fallback(problem), True

    def fallback(self, problem: PriorityProblem) -> NDArray[np.float64]:
        """The SVD's qdot (what the compiled Gram-Schmidt solve declined)."""
        return SVDSolver.solve(self, problem)[0]


class ConstrainedSolver(ABC):
    """The lexicographic optimum of the levels under hard constraints on qdot."""

    name: ClassVar[str] = "custom"

    @abstractmethod
    def solve(self, levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
              C: NDArray[np.float64], lower: NDArray[np.float64], upper: NDArray[np.float64],
              rcond: float, try_equalities: bool, guess: NDArray[np.int8] | None
              ) -> HierarchyResult:
        """The optimum under ``lower <= C qdot <= upper`` (see :func:`solve_hierarchy`)."""

    def solve_bounds(self, J: NDArray[np.float64], r: NDArray[np.float64],
                     offsets: NDArray[np.int64], lower: NDArray[np.float64],
                     upper: NDArray[np.float64], rcond: float, try_equalities: bool,
                     guess: NDArray[np.int8] | None) -> HierarchyResult | None:
        """The optimum under joint bounds ``lower <= qdot <= upper``, the levels stacked.

        None (the default): no such path; the stack then forms the constraints' rows
        and calls :meth:`solve`. Asked only when every constraint declares
        ``joint_bounds``.
        """
        return None

    @property
    def takes_bounds(self) -> bool:
        """Whether :meth:`solve_bounds` is implemented (the stack merges bounds then)."""
        return type(self).solve_bounds is not ConstrainedSolver.solve_bounds

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), ())


class _Hierarchy(ConstrainedSolver):
    method: ClassVar[HierarchyMethod]

    def solve(self, levels: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
              C: NDArray[np.float64], lower: NDArray[np.float64], upper: NDArray[np.float64],
              rcond: float, try_equalities: bool, guess: NDArray[np.int8] | None
              ) -> HierarchyResult:
        """:func:`~pinodual.control.hierarchy.solve_hierarchy` with this method."""
        return solve_hierarchy(levels, C, lower, upper, rcond, self.method,
                               try_equalities=try_equalities, guess=guess)


class DaqpHierarchical(_Hierarchy):
    """DAQP's hierarchical mode, then the exact re-solve on its active set (the default)."""

    name: ClassVar[str] = "daqp-hierarchical"
    method: ClassVar[HierarchyMethod] = "daqp-hierarchical"

    def solve_bounds(self, J: NDArray[np.float64], r: NDArray[np.float64],
                     offsets: NDArray[np.int64], lower: NDArray[np.float64],
                     upper: NDArray[np.float64], rcond: float, try_equalities: bool,
                     guess: NDArray[np.int8] | None) -> HierarchyResult | None:
        """:func:`~pinodual.control.hierarchy.solve_box_hierarchy`: no rows formed."""
        return solve_box_hierarchy(J, r, offsets, lower, upper, rcond, try_equalities, guess)


class Cascade(_Hierarchy):
    """A cascade of smaller QPs in null-space form (Escande, Mansard, Wieber)."""

    name: ClassVar[str] = "cascade"
    method: ClassVar[HierarchyMethod] = "cascade"


EQUALITY_SOLVERS: dict[str, type[PrioritySolver]] = {"fast": FastSolver, "svd": SVDSolver}
"""The equality-only solvers by name."""
CONSTRAINED_SOLVERS: dict[str, type[ConstrainedSolver]] = {
    "daqp-hierarchical": DaqpHierarchical, "cascade": Cascade}
"""The constrained solvers by name."""


def priority_solver(spec: object, what: str = "solver") -> PrioritySolver:
    """The equality-only solver ``spec`` names, or ``spec`` itself when it is one.

    Raises:
        OptionError: An unknown name (the message lists the names).
        ArgumentTypeError: Neither a name nor a :class:`PrioritySolver`.

    """
    return _solver(spec, what, EQUALITY_SOLVERS, PrioritySolver)


def constrained_solver(spec: object, what: str = "constrained_solver") -> ConstrainedSolver:
    """The constrained solver ``spec`` names, or ``spec`` itself when it is one.

    Raises:
        OptionError: An unknown name (the message lists the names).
        ArgumentTypeError: Neither a name nor a :class:`ConstrainedSolver`.

    """
    return _solver(spec, what, CONSTRAINED_SOLVERS, ConstrainedSolver)


def _solver(spec: object, what: str, table: dict[str, Any], base: type) -> Any:
    if isinstance(spec, base):
        return spec
    if isinstance(spec, str):
        if spec not in table:
            raise OptionError(f"{what} must be one of {list(table)} or a {base.__name__}, "
                              f"got {spec!r}")
        return table[spec]()
    raise ArgumentTypeError(f"{what} must be one of {list(table)} or a {base.__name__}, got "
                            f"{type(spec).__name__}")
