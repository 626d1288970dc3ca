"""The bounds-only constrained solver: certified guesses of the active set; the fast path."""

import itertools

import numpy as np
import pinocchio as pin
import pytest
from reference import constrained_lsq_brute_force

from pinodual import (
    Constraint,
    DimensionError,
    DualArm,
    FixedGain,
    FramePoseTask,
    JointPositionLimits,
    JointVelocityLimits,
    RelativePoseTask,
    TaskStack,
)
from pinodual.control.active_set import box_certified
from pinodual.control.hierarchy import solve_box_hierarchy, solve_hierarchy


@pytest.fixture(scope="module")
def arm():
    return DualArm.baxter(offset=(0, -0.5, 0))


def _problem(rng, n=5, sizes=(2, 2)):
    J = rng.standard_normal((sum(sizes), n))
    r = 2.0 * rng.standard_normal(sum(sizes))
    offsets = np.cumsum([0, *sizes]).astype(np.int64)
    lb = -rng.uniform(0.05, 0.6, n)
    ub = rng.uniform(0.05, 0.6, n)
    return J, r, offsets, lb, ub


def _assert_lexicographic_optimum(J, r, offsets, lb, ub, x):
    """Each level's cost, then |x|, against enumerated active sets given the levels above."""
    n = J.shape[1]
    C, lo, hi = np.eye(n), lb.copy(), ub.copy()
    assert np.all(x >= lb - 1e-10) and np.all(x <= ub + 1e-10)
    levels = [(J[a:b], r[a:b]) for a, b in itertools.pairwise(offsets)]
    for Jk, rk in [*levels, (np.eye(n), np.zeros(n))]:
        best = constrained_lsq_brute_force(Jk, rk, C, lo, hi)
        cost = float(np.sum((Jk @ x - rk) ** 2))
        assert abs(cost - best) <= 1e-9 * (1.0 + best)
        C, lo, hi = np.vstack([C, Jk]), np.r_[lo, Jk @ x], np.r_[hi, Jk @ x]


def test_any_guess_gives_the_lexicographic_optimum(rng):
    """Right, wrong and empty guesses of the active bounds: the answer is the optimum."""
    certified = 0
    for _ in range(10):
        J, r, offsets, lb, ub = _problem(rng)
        truth = solve_box_hierarchy(J, r, offsets, lb, ub)
        _assert_lexicographic_optimum(J, r, offsets, lb, ub, truth.qdot)
        guesses = [None, np.zeros(5, np.int8), truth.active,
                   *(rng.integers(-1, 2, 5).astype(np.int8) for _ in range(4))]
        for guess in guesses:
            res = solve_box_hierarchy(J, r, offsets, lb, ub, guess=guess)
            certified += res.certified
            # truth is the enumerated optimum (checked above)
            np.testing.assert_allclose(res.qdot, truth.qdot, rtol=0, atol=1e-9)
    assert certified > 45  # most guesses are corrected into a certified active set (of 60)


def test_a_feasible_but_wrong_active_set_is_not_certified(rng):
    """Holding a bound the optimum leaves: primal feasible, refused by its multipliers."""
    refused = 0
    for _ in range(30):
        J, r, offsets, lb, ub = _problem(rng)
        truth = solve_box_hierarchy(J, r, offsets, lb, ub)
        for j in np.flatnonzero(truth.active == 0):
            for side in (-1, 1):
                pattern = truth.active.copy()
                pattern[j] = side
                x, ok, _ = box_certified(J, r, offsets, lb, ub, pattern.copy(), 1e-8, 1)
                if not np.all((x >= lb - 1e-10) & (x <= ub + 1e-10)):
                    continue  # infeasible: refused for that reason already
                # a held bound the optimum does not need lowers no cost: only refused
                # when x differs from the optimum
                if np.abs(x - truth.qdot).max() > 1e-9:
                    assert not ok
                    refused += 1
    assert refused > 5


def test_the_true_active_set_is_certified_at_once(rng):
    """The optimum's own active set passes the check on the first pattern."""
    for _ in range(20):
        J, r, offsets, lb, ub = _problem(rng, n=7, sizes=(3, 2))
        truth = solve_box_hierarchy(J, r, offsets, lb, ub)
        x, ok, tries = box_certified(J, r, offsets, lb, ub, truth.active.copy(),
                                             1e-8, 1)
        assert ok and tries == 1
        np.testing.assert_allclose(x, truth.qdot, rtol=0, atol=1e-12 * (1 + np.abs(x).max()))


def test_bounds_only_solver_equals_the_rows_solver(rng):
    """solve_box_hierarchy on stacked levels = solve_hierarchy on the bounds written as rows."""
    for _ in range(20):
        J, r, offsets, lb, ub = _problem(rng, n=6, sizes=(2, 3))
        lb[rng.random(6) < 0.3] = -np.inf
        levels = [(J[a:b], r[a:b]) for a, b in itertools.pairwise(offsets)]
        rows = solve_hierarchy(levels, np.eye(6), lb, ub)
        box = solve_box_hierarchy(J, r, offsets, lb, ub, guess=np.zeros(6, np.int8))
        np.testing.assert_allclose(box.qdot, rows.qdot, rtol=0,
                                   atol=1e-12 * (1 + np.abs(rows.qdot).max()))
        np.testing.assert_array_equal(box.active, rows.active)


def test_crossed_bounds_are_relaxed_to_contain_zero(rng):
    J, r, offsets, lb, ub = _problem(rng)
    lb[2], ub[2] = 0.3, 0.1  # a damper asking for more than a speed limit allows
    res = solve_box_hierarchy(J, r, offsets, lb, ub, guess=np.zeros(5, np.int8))
    assert res.relaxed
    assert 0.0 <= res.qdot[2] <= 0.1 + 1e-10
    # the same as two rows on joint 2, each ordered, that cross once merged
    C = np.vstack([np.eye(5), np.eye(5)[2]])
    lower, upper = np.r_[lb[:2], 0.3, lb[3:], -1.0], np.r_[ub[:2], 1.0, ub[3:], 0.1]
    rows = solve_hierarchy([(J[:2], r[:2]), (J[2:], r[2:])], C, lower, upper)
    assert rows.relaxed
    np.testing.assert_allclose(res.qdot, rows.qdot, rtol=0, atol=1e-10)


@pytest.mark.parametrize("bad, match", [
    (dict(guess=np.array([0, 2, 0, 0, 0])), "guess must hold -1, 0 or \\+1"),
    (dict(guess=np.zeros(4, np.int8)), "guess must hold"),
    (dict(guess=np.zeros(5)), "guess must hold"),
    (dict(offsets=np.array([0, 3, 3, 4])), "offsets increase"),
    (dict(offsets=np.array([0, 2, 5])), "offsets increase"),
    (dict(r=np.zeros(3)), "r \\(m,\\)"),
    (dict(lower=np.zeros(4)), "lower"),
])
def test_bad_inputs_are_one_line_errors(rng, bad, match):
    J, r, offsets, lb, ub = _problem(rng)
    args = dict(J=J, r=r, offsets=offsets, lower=lb, upper=ub) | bad
    with pytest.raises(DimensionError, match=match) as info:
        solve_box_hierarchy(**args)
    assert "\n" not in str(info.value)


def _bounds_from_rows(rows, nv):
    lo, hi = np.full(nv, -np.inf), np.full(nv, np.inf)
    for a, low, up in zip(rows.A, rows.lower, rows.upper, strict=True):
        (j,) = np.flatnonzero(a)
        assert a[j] == 1.0
        lo[j], hi[j] = max(lo[j], low), min(hi[j], up)
    return lo, hi


def test_joint_bounds_state_what_the_rows_state(arm, rng):
    """The declared fast path of the joint limits equals their rows, bit for bit."""
    constraints = [JointPositionLimits(arm), JointPositionLimits(arm, margin=0.2, gain=0.3),
                   JointVelocityLimits(arm), JointVelocityLimits(arm, scale=0.5)]
    stack = TaskStack([RelativePoseTask(arm, pin.SE3.Identity(), FixedGain(1.0))])
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    for _ in range(10):
        state = stack.state
        state.update(rng.uniform(lo - 0.1, hi + 0.1))
        for c in constraints:
            for dt in (0.01, 0.002):
                lower, upper = c.joint_bounds(state, dt)
                ref_lo, ref_hi = _bounds_from_rows(c.rows(state, dt), arm.nv)
                np.testing.assert_array_equal(lower, ref_lo)
                np.testing.assert_array_equal(upper, ref_hi)


class _RowsOnly(Constraint):
    """A joint limit that hides its bounds form, so the stack takes the rows path."""

    def __init__(self, inner):
        self.inner = inner
        self.arm, self.name, self.unit = inner.arm, inner.name, inner.unit

    def rows(self, state, dt):
        return self.inner.rows(state, dt)

    def margin(self, q, qdot):
        return self.inner.margin(q, qdot)


def test_stack_bounds_path_equals_its_rows_path(arm):
    """A closed loop that keeps hitting the limits: both paths give the same qdot each step."""
    q_star = np.array([1.171, -0.011, 0.237, 1.046, -0.645, -0.143, -0.795,
                       -0.34, -0.389, -0.838, 0.107, 0.295, 0.883, -0.615])

    def make(wrap):
        limits = [JointPositionLimits(arm), JointVelocityLimits(arm)]
        return TaskStack([RelativePoseTask(arm, arm.relative_placement(q_star), FixedGain(2.0)),
                          FramePoseTask(arm, arm.absolute_placement(q_star), FixedGain(2.0))],
                         projection="siciliano",
                         constraints=[_RowsOnly(c) for c in limits] if wrap else limits)

    fast, rows = make(False), make(True)
    q = arm.q0.copy()
    for k in range(300):
        a = fast.velocity(q, 0.01 * k, 0.01)
        b = rows.velocity(q, 0.01 * k, 0.01)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * (1 + np.abs(b).max()))
        q = pin.integrate(arm.model, q, b * 0.01)
    assert fast.constrained_steps == rows.constrained_steps > 50
    fast.reset()
    assert fast._guess is None
