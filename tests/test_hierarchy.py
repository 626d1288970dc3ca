"""The constrained hierarchy: lexicographic optimality, strict priority, the unconstrained case."""


import numpy as np
import pytest
from reference import constrained_lsq_brute_force as _brute_force

from pinodual import (
    ArgumentTypeError,
    DimensionError,
    DualArm,
    FixedGain,
    FramePoseTask,
    JointPositionLimits,
    JointVelocityLimits,
    ModelError,
    PostureTask,
    RelativePoseTask,
    TaskStack,
)
from pinodual.control.hierarchy import solve_hierarchy


@pytest.fixture(scope="module")
def arm():
    return DualArm.baxter(offset=(0, -0.5, 0))


@pytest.mark.parametrize("method", ["daqp-hierarchical", "cascade"])
def test_lexicographic_optimum_of_small_problems(rng, method):
    """Each level's cost is the exact optimum (enumerated active sets) given the levels above."""
    n = 5
    solved = 0
    for _ in range(12):
        J1, r1 = rng.standard_normal((2, n)), 2 * rng.standard_normal(2)
        J2, r2 = rng.standard_normal((2, n)), 2 * rng.standard_normal(2)
        C = rng.standard_normal((4, n))
        lo, hi = -0.5 * np.ones(4), 0.7 * np.ones(4)
        res = solve_hierarchy([(J1, r1), (J2, r2)], C, lo, hi, method=method)
        x = res.qdot
        solved += res.qp_solves > 0
        assert np.all(C @ x >= lo - 1e-10) and np.all(C @ x <= hi + 1e-10)
        c1 = _brute_force(J1, r1, C, lo, hi)
        assert abs(np.sum((J1 @ x - r1) ** 2) - c1) <= 1e-9 * (1.0 + c1)
        # level 2 among the minimisers of level 1: J1 x fixed at its optimum
        C2 = np.vstack([C, J1])
        c2 = _brute_force(J2, r2, C2, np.r_[lo, J1 @ x], np.r_[hi, J1 @ x])
        assert abs(np.sum((J2 @ x - r2) ** 2) - c2) <= 1e-9 * (1.0 + c2)
        # last level: qdot has the least norm among the minimisers of both levels
        C3 = np.vstack([C, J1, J2])
        c3 = _brute_force(np.eye(n), np.zeros(n), C3, np.r_[lo, J1 @ x, J2 @ x],
                          np.r_[hi, J1 @ x, J2 @ x])
        assert abs(np.sum(x ** 2) - c3) <= 1e-9 * (1.0 + c3)
    assert solved > 6  # most problems had active constraints


def test_without_active_rows_it_is_siciliano_slotine(arm, rng):
    """No row active: the minimum-norm lexicographic optimum is the Siciliano-Slotine qdot."""
    for _ in range(10):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        stack = _stack(arm, q + rng.uniform(-0.5, 0.5, 14), 3, "siciliano")
        qdot = stack.velocity(q, 0.0, 0.01)
        levels = [(stack._J[sl].copy(), stack._r[sl].copy()) for sl in stack._level_slices]
        C = np.eye(14)
        big = 1e6 * np.ones(14)
        res = solve_hierarchy(levels, C, -big, big)
        np.testing.assert_allclose(res.qdot, qdot, rtol=0, atol=1e-9 * (1 + np.abs(qdot).max()))
        assert res.qp_solves == 0


def _stack(arm, q_star, levels, projection, constraints=()):
    tasks = [RelativePoseTask(arm, arm.relative_placement(q_star), FixedGain(1.0)),
             FramePoseTask(arm, arm.absolute_placement(q_star), FixedGain(1.0)),
             PostureTask(arm, q_star + 0.3, FixedGain(0.5))]
    return TaskStack(tasks[:levels], projection=projection, constraints=constraints)


def _residual(stack, k, qdot):
    sl = stack._level_slices[k]
    return float(np.linalg.norm(stack._J[sl] @ qdot - stack._r[sl]))


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_strict_priority_with_active_constraints(arm, rng, projection):
    """A level's residual never gets worse because of a lower level: the full stack against the
    stack truncated at that level, same constraints, to 1e-9 relative."""
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    active = 0
    for _ in range(20):
        q = rng.uniform(lo + 0.06, hi - 0.06)
        # half the joints within 0.1 rad of a bound
        near = rng.random(14) < 0.5
        q[near] = np.where(rng.random(near.sum()) < 0.5, lo[near] + 0.06, hi[near] - 0.06)
        q_star = q + rng.uniform(-1.0, 1.0, 14)

        def cons():
            return [JointPositionLimits(arm), JointVelocityLimits(arm, scale=0.2)]

        full = _stack(arm, q_star, 3, projection, cons())
        qdot = full.velocity(q, 0.0, 0.01)
        active += full.constrained_steps
        rows = [c.rows(full.state, 0.01) for c in full.constraints]
        for A, low, up in rows:
            assert np.all(A @ qdot >= low - 1e-10) and np.all(A @ qdot <= up + 1e-10)
        for k in (1, 2):
            trunc = _stack(arm, q_star, k, projection, cons())
            qk = trunc.velocity(q, 0.0, 0.01)
            r_full = _residual(full, k - 1, qdot)
            r_trunc = _residual(trunc, k - 1, qk)
            assert r_full <= r_trunc + 1e-9 * max(1.0, r_trunc)
            assert r_full == pytest.approx(r_trunc, rel=1e-9, abs=1e-12)
    assert active >= 15


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_inactive_constraints_return_the_equality_only_stack(arm, rng, projection):
    """Joints far from their bounds and slow targets: the same qdot as without constraints."""
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    for _ in range(20):
        q = mid + rng.uniform(-0.5, 0.5, 14) * half
        q_star = q + rng.uniform(-0.05, 0.05, 14)
        plain = _stack(arm, q_star, 3, projection)
        con = _stack(arm, q_star, 3, projection,
                     [JointPositionLimits(arm), JointVelocityLimits(arm)])
        v0 = plain.velocity(q, 0.0, 0.01)
        v1 = con.velocity(q, 0.0, 0.01)
        np.testing.assert_allclose(v1, v0, rtol=0, atol=1e-9 * (1 + np.abs(v0).max()))
        assert con.constrained_steps == 0


def test_level_one_kkt_conditions(arm, rng):
    """The first level satisfies its KKT conditions at the constrained solution."""
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    for _ in range(10):
        q = rng.uniform(lo + 0.06, hi - 0.06)
        stack = _stack(arm, q + rng.uniform(-1.5, 1.5, 14), 1, "siciliano",
                       [JointVelocityLimits(arm, scale=0.05)])
        x = stack.velocity(q, 0.0, 0.01)
        J, r = stack._J, stack._r
        vmax = 0.05 * arm.model.velocityLimit
        g = J.T @ (J @ x - r)  # gradient of the level's cost / 2
        at_hi = np.abs(x - vmax) < 1e-9
        at_lo = np.abs(x + vmax) < 1e-9
        free = ~(at_hi | at_lo)
        # stationarity in the free directions (within the row space of J)
        assert np.abs(g[free]).max() <= 1e-8 * (1 + np.abs(g).max())
        # a bound pushes the right way: at the upper bound the cost must decrease with x
        assert np.all(g[at_hi] <= 1e-8) and np.all(g[at_lo] >= -1e-8)


def test_infeasible_rows_are_relaxed_to_contain_zero():
    C = np.array([[1.0, 0.0], [1.0, 0.0]])
    lo, hi = np.array([1.0, -np.inf]), np.array([np.inf, -1.0])  # x0 >= 1 and x0 <= -1
    res = solve_hierarchy([(np.eye(2), np.array([0.5, 0.5]))], C, lo, hi)
    assert res.relaxed
    np.testing.assert_allclose(res.qdot, [0.0, 0.5], atol=1e-12)


def test_both_methods_give_the_same_qdot(arm, rng):
    """DAQP's hierarchical mode (then exact on its active set) against the cascade of QPs."""
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    for _ in range(20):
        q = rng.uniform(lo + 0.06, hi - 0.06)
        q_star = q + rng.uniform(-1.0, 1.0, 14)
        out = []
        for method in ("daqp-hierarchical", "cascade"):
            stack = _stack(arm, q_star, 3, "siciliano",
                           [JointPositionLimits(arm), JointVelocityLimits(arm, scale=0.1)])
            stack.constrained_solver = method
            out.append(stack.velocity(q, 0.0, 0.01))
            assert stack.constrained_steps == 1
        np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-9 * np.abs(out[1]).max())


def test_solver_and_stack_input_errors(arm):
    with pytest.raises(DimensionError, match="lower bound"):
        solve_hierarchy([], np.eye(2), np.ones(2), np.zeros(2))
    with pytest.raises(DimensionError, match="level 0"):
        solve_hierarchy([(np.eye(3), np.zeros(3))], np.eye(2), -np.ones(2), np.ones(2))
    task = RelativePoseTask(arm, arm.relative_placement(arm.q0), FixedGain(1.0))
    with pytest.raises(ArgumentTypeError, match="constraints"):
        TaskStack([task], constraints=JointVelocityLimits(arm))
    with pytest.raises(ArgumentTypeError, match=r"constraints\[0\]"):
        TaskStack([task], constraints=["joint-velocity"])
    with pytest.raises(DimensionError, match="unique"):
        TaskStack([task], constraints=[JointVelocityLimits(arm), JointVelocityLimits(arm)])
    other = DualArm.baxter(offset=(0, -0.5, 0))
    with pytest.raises(ModelError, match="another DualArm"):
        TaskStack([task], constraints=[JointVelocityLimits(other)])
