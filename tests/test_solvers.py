"""The solver interface (pinodual.control.priority.solvers): by name or instance, one class."""

import copy
import itertools
import pickle

import numpy as np
import pytest
from reference import priority_velocity

import pinodual as pd
from pinodual import errors
from pinodual.control.hierarchy import solve_hierarchy
from pinodual.control.priority.solvers import (
    Cascade,
    ConstrainedSolver,
    DaqpHierarchical,
    FastSolver,
    PrioritySolver,
    SVDSolver,
    constrained_solver,
    priority_solver,
)
from pinodual.control.priority.svd import svd_solve


@pytest.fixture(scope="module")
def arm():
    return pd.DualArm.baxter(offset=(0.0, -0.5, 0.0))


def _levels(arm, q_star):
    T23, T12 = arm.relative_placement(q_star), arm.hand_a_placement(q_star)
    return [pd.RelativePoseTask(arm, T23, pd.FixedGain(1.3)),
            pd.FramePoseTask(arm, T12, pd.FixedGain(0.7), mode="position"),
            pd.PostureTask(arm, q_star, pd.FixedGain(0.2))]


class TextbookSolver(PrioritySolver):
    """A new equality-only solver in one class: numpy.linalg.pinv and explicit projectors."""

    name = "textbook"

    def __init__(self):
        self.calls = 0

    def solve(self, problem):
        self.calls += 1
        o = problem.offsets
        Js = [problem.J[a:b] for a, b in itertools.pairwise(o)]
        rs = [problem.r[a:b] for a, b in itertools.pairwise(o)]
        return priority_velocity(Js, rs, "siciliano" if problem.siciliano else "paper"), False


class CountingCascade(ConstrainedSolver):
    """A new constrained solver in one class: the cascade, counting its calls (rows only)."""

    def __init__(self):
        self.calls = 0

    def solve(self, levels, C, lower, upper, rcond, try_equalities, guess):
        self.calls += 1
        return solve_hierarchy(levels, C, lower, upper, rcond, "cascade",
                               try_equalities=try_equalities, guess=guess)


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_solvers_by_name_and_by_instance_agree_bit_for_bit(arm, rng, projection):
    for _ in range(5):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        q_star = q + rng.uniform(-0.3, 0.3, 14)
        for name, instance in (("fast", FastSolver()), ("svd", SVDSolver())):
            a = pd.TaskStack(_levels(arm, q_star), projection, solver=name)
            b = pd.TaskStack(_levels(arm, q_star), projection, solver=instance)
            np.testing.assert_array_equal(a.velocity(q, 0.0, 0.01), b.velocity(q, 0.0, 0.01))
            assert b._solver is instance and a.solver == name


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_a_new_equality_solver_is_one_class(arm, rng, projection):
    """A PrioritySolver subclass is asked at every step (the compiled step stops before its
    solve), and its answer is the stack's; here it equals the SVD solver's."""
    solver = TextbookSolver()
    for k in range(5):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        q_star = q + rng.uniform(-0.3, 0.3, 14)
        stack = pd.TaskStack(_levels(arm, q_star), projection, solver=solver)
        ref = pd.TaskStack(_levels(arm, q_star), projection, solver="svd")
        v, v_ref = stack.velocity(q, 0.0, 0.01), ref.velocity(q, 0.0, 0.01)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-9 * (1 + np.abs(v_ref).max()))
        assert solver.calls == k + 1 and stack.fallbacks == 0


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
@pytest.mark.parametrize("damping", [0.0, 0.05])
def test_the_svd_solve_is_the_textbook_one(arm, rng, projection, damping):
    """svd_solve (null-space bases carried down) against explicit projectors, damped and not."""
    for _ in range(10):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        stack = pd.TaskStack(_levels(arm, q + rng.uniform(-0.3, 0.3, 14)), projection, damping)
        stack.velocity(q, 0.0, 0.01)
        Js = [stack._J[sl].copy() for sl in stack._level_slices]
        rs = [stack._r[sl].copy() for sl in stack._level_slices]
        v = svd_solve(stack._J, stack._r, stack._level_slices, projection == "siciliano",
                      damping, 1e-8)
        n = 14
        ref, N, stacked = np.zeros(n), np.eye(n), np.zeros((0, n))
        for J, r in zip(Js, rs, strict=True):
            M = J if projection == "paper" else J @ N
            inv = M.T @ np.linalg.inv(M @ M.T + damping**2 * np.eye(M.shape[0])) if damping \
                else np.linalg.pinv(M, rcond=1e-10)
            ref = ref + (N @ inv @ r if projection == "paper" else inv @ (r - J @ ref))
            stacked = np.vstack([stacked, J])
            N = np.eye(n) - np.linalg.pinv(stacked, rcond=1e-10) @ stacked
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-9 * (1 + np.abs(ref).max()))


def test_a_new_constrained_solver_is_one_class(arm):
    """A ConstrainedSolver without solve_bounds gets the constraints' rows; its answer equals
    the built-in cascade's, by name and by instance, bit for bit."""
    T12 = arm.hand_a_placement(arm.q0)
    far = type(T12)(T12.rotation, T12.translation + np.array([0.6, 0.0, 0.4]))
    counting = CountingCascade()
    stacks = [pd.TaskStack([pd.FramePoseTask(arm, far, pd.FixedGain(2.0))],
                           constraints=[pd.JointPositionLimits(arm), pd.JointVelocityLimits(arm)],
                           constrained_solver=spec) for spec in ("cascade", Cascade(), counting)]
    assert not counting.takes_bounds and DaqpHierarchical().takes_bounds
    q = arm.q0.copy()
    for k in range(60):
        vs = [s.velocity(q, k * 0.01, 0.01) for s in stacks]
        np.testing.assert_array_equal(vs[0], vs[1])
        np.testing.assert_array_equal(vs[0], vs[2])
        q = q + vs[0] * 0.01
    assert counting.calls == stacks[2].constrained_steps > 0


def test_solver_names_and_types_are_checked(arm):
    with pytest.raises(errors.OptionError, match=r"solver must be one of \['fast', 'svd'\]"):
        priority_solver("qp")
    with pytest.raises(errors.ArgumentTypeError, match="solver must be one of"):
        priority_solver(3)
    with pytest.raises(errors.OptionError, match="constrained_solver must be one of"):
        constrained_solver("osqp")
    with pytest.raises(errors.ArgumentTypeError, match="a ConstrainedSolver"):
        pd.TaskStack([pd.PostureTask(arm, arm.q0, pd.FixedGain(1.0))],
                     constrained_solver=SVDSolver())
    assert isinstance(constrained_solver("cascade"), Cascade)


def test_stacks_with_solver_instances_copy_and_pickle(arm, rng):
    q = arm.q0 + rng.uniform(-0.2, 0.2, 14)
    stack = pd.TaskStack(_levels(arm, arm.q0), "siciliano", solver=SVDSolver(),
                         constraints=[pd.JointVelocityLimits(arm)], constrained_solver=Cascade())
    v = stack.velocity(q, 0.0, 0.01)
    for twin in (copy.deepcopy(stack), pickle.loads(pickle.dumps(stack))):
        assert isinstance(twin._solver, SVDSolver) and isinstance(twin._constrained, Cascade)
        np.testing.assert_array_equal(twin.velocity(q, 0.0, 0.01), v)
