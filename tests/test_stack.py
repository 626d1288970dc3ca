"""Task-priority stack: strict priority, the two projections, and the integrator."""

import numpy as np
import pinocchio as pin
import pytest

from pinodual import (
    DualArm,
    FixedGain,
    FramePoseTask,
    PostureTask,
    RelativePoseTask,
    SinusoidalPose,
    TaskStack,
    simulate,
)
from pinodual.control import pseudo_inverse
from pinodual.control.gains import GainProvider
from pinodual.errors import ArgumentTypeError, DimensionError, OptionError


@pytest.fixture(scope="module")
def arm():
    return DualArm.baxter(offset=(0, -0.5, 0))


def _targets(arm, q):
    return arm.relative_placement(q), arm.hand_a_placement(q)


def _stack(arm, q_star, levels, projection, damping=0.0):
    T23, T12 = _targets(arm, q_star)
    tasks = [RelativePoseTask(arm, T23, FixedGain(1.0)), FramePoseTask(arm, T12, FixedGain(1.0))]
    tasks.append(PostureTask(arm, q_star + 0.3, FixedGain(0.5)))
    return TaskStack(tasks[:levels], projection=projection, damping=damping)


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_strict_priority_at_random_configurations(arm, rng, projection):
    for _ in range(50):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        q_star = q + rng.uniform(-0.5, 0.5, 14)
        v1 = _stack(arm, q_star, 1, projection).velocity(q, 0.0, 0.01)
        v2 = _stack(arm, q_star, 2, projection).velocity(q, 0.0, 0.01)
        v3 = _stack(arm, q_star, 3, projection).velocity(q, 0.0, 0.01)
        J1 = arm.relative_jacobian(q)
        J2 = arm.hand_a_jacobian(q)
        scale = 1.0 + np.abs(J1 @ v1).max()
        np.testing.assert_allclose(J1 @ v2, J1 @ v1, atol=1e-10 * scale)
        np.testing.assert_allclose(J1 @ v3, J1 @ v1, atol=1e-10 * scale)
        # three levels: the posture level must not change level 2 either
        np.testing.assert_allclose(J2 @ v3, J2 @ v2, atol=1e-9 * (1 + np.abs(J2 @ v2).max()))
        # and the lower levels do act
        assert np.linalg.norm(v3 - v2) > 1e-6


def _run(arm, q_star, projection, duration=15.0):
    stack = _stack(arm, q_star, 2, projection)
    return simulate(stack, q0=arm.q0, duration=duration, dt=0.01)


def test_siciliano_reaches_primary_and_compatible_secondary_exactly(arm, rng):
    q_star = arm.q0 + rng.uniform(-0.25, 0.25, 14)
    res = _run(arm, q_star, "siciliano")
    assert np.linalg.norm(res.errors["R"][-1]) < 1e-6
    assert np.linalg.norm(res.errors["k"][-1]) < 1e-6


def test_paper_projection_on_the_same_case(arm, rng):
    """The paper's form keeps the primary task exact; its secondary task, which ignores what
    the primary level already does to it, is recorded here (docs/api.md reports it)."""
    q_star = arm.q0 + rng.uniform(-0.25, 0.25, 14)
    res = _run(arm, q_star, "paper")
    assert np.linalg.norm(res.errors["R"][-1]) < 1e-6
    final_k = np.linalg.norm(res.errors["k"][-1])
    assert np.isfinite(final_k)
    print(f"paper projection, compatible secondary target: final |e_k| = {final_k:.3e}")


def test_simulate_fixed_gain_converges_on_reachable_relative_target(arm):
    T23 = arm.relative_placement(arm.q0)
    target = pin.SE3(T23.rotation, T23.translation + np.array([0.0, 0.0, 0.2]))
    stack = TaskStack([RelativePoseTask(arm, target, FixedGain(2.0))])
    res = simulate(stack, duration=10.0, dt=0.01)
    assert np.linalg.norm(res.errors["R"][-1, :3]) < 1e-4
    assert res.t[-1] == pytest.approx(10.0)
    assert res.q.shape == (1001, 14)
    # the recorded error is the error at the recorded q
    T = arm.relative_placement(res.q[-1])
    np.testing.assert_allclose(res.errors["R"][-1, :3], target.translation - T.translation,
                               atol=1e-15)


def test_feedforward_tracks_a_sinusoid(arm):
    T12 = arm.hand_a_placement(arm.q0)
    traj = SinusoidalPose(T12, amplitude=(0, 0.1, 0), frequency=0.2)
    stack = TaskStack([FramePoseTask(arm, traj, FixedGain(5.0), mode="position")])
    res = simulate(stack, duration=10.0, dt=0.005)
    # with the exact feed-forward the tracking error decays to the discretisation floor
    assert np.abs(res.errors["k"][-500:]).max() < 1e-3


def test_modes_select_rows(arm):
    T23 = arm.relative_placement(arm.q0)
    full = arm.relative_jacobian(arm.q0)
    for mode, dim, rows in (("pose", 6, slice(0, 6)), ("position", 3, slice(0, 3)),
                            ("orientation", 3, slice(3, 6))):
        task = RelativePoseTask(arm, T23, FixedGain(1.0), mode=mode)
        assert task.dim == dim
        J = task.jacobian(arm.state(arm.q0))
        np.testing.assert_array_equal(J, full[rows])
    with pytest.raises(OptionError, match="mode must be one of"):
        RelativePoseTask(arm, T23, FixedGain(1.0), mode="twist")


def test_stack_validation(arm):
    T23 = arm.relative_placement(arm.q0)
    task = RelativePoseTask(arm, T23, FixedGain(1.0))
    with pytest.raises(DimensionError):
        TaskStack([])
    with pytest.raises(DimensionError):
        TaskStack([task, RelativePoseTask(arm, T23, FixedGain(1.0))])
    with pytest.raises(OptionError, match="projection must be one of"):
        TaskStack([task], projection="greedy")
    with pytest.raises(ArgumentTypeError, match="gain must be a pinodual GainProvider"):
        RelativePoseTask(arm, T23, gain=1.0)
    with pytest.raises(OptionError, match="duration"):
        simulate(TaskStack([task]), duration=-1.0)
    with pytest.raises(OptionError, match="dt"):
        simulate(TaskStack([task]), duration=1.0, dt=0.0)


def test_pseudo_inverse_matches_numpy_and_is_finite_at_rank_loss(rng):
    J = rng.normal(size=(6, 14))
    np.testing.assert_allclose(pseudo_inverse(J).pinv, np.linalg.pinv(J), atol=1e-12)
    J[5] = J[4]  # rank 5
    pi = pseudo_inverse(J)
    assert pi.rank == 5
    assert np.all(np.isfinite(pi.pinv))
    np.testing.assert_allclose(J @ pi.pinv @ J, J, atol=1e-12)
    lam = 0.1
    dls = pseudo_inverse(J, damping=lam).pinv
    np.testing.assert_allclose(dls, J.T @ np.linalg.inv(J @ J.T + lam**2 * np.eye(6)), atol=1e-10)
    assert np.linalg.norm(dls, 2) <= 1 / (2 * lam) + 1e-12


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_stack_steps_like_the_original(how):
    """A copy made mid-run (NI-PID state, constraints binding) continues bit for bit, even
    after the original is gone: its buffers and compiled plan are its own."""
    import copy
    import gc
    import pickle

    import pinodual as pd

    arm = pd.DualArm.baxter(offset=(0, -0.5, 0))
    q_star = arm.q0 + np.linspace(-0.6, 0.6, 14)

    def make():
        return pd.TaskStack(
            [pd.RelativePoseTask(arm, arm.relative_placement(q_star),
                                 pd.NIPID(6, 2.0, 0.1, 0.1, 0.1, seed=3)),
             pd.FramePoseTask(arm, arm.hand_a_placement(q_star), pd.FixedGain(2.0))],
            projection="siciliano",
            constraints=[pd.JointPositionLimits(arm), pd.JointVelocityLimits(arm, scale=0.2)])

    def run(stack, q, k0, steps):
        out = []
        for k in range(k0, k0 + steps):
            qdot = stack.velocity(q, 0.01 * k, 0.01)
            out.append(qdot)
            q = pin.integrate(arm.model, q, qdot * 0.01)
        return q, out

    original, twin = make(), make()
    q, _ = run(original, arm.q0.copy(), 0, 40)
    run(twin, arm.q0.copy(), 0, 40)
    assert original.constrained_steps > 0
    copied = copy.deepcopy(original) if how == "deepcopy" else pickle.loads(pickle.dumps(original))
    assert copied.constrained_steps == original.constrained_steps
    del original
    gc.collect()
    run(make(), arm.q0.copy(), 0, 5)  # reuse the freed memory
    _, a = run(copied, q, 40, 40)
    _, b = run(twin, q, 40, 40)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    state = copy.deepcopy(twin.state)
    np.testing.assert_array_equal(state.q, twin.state.q)
    frame = arm.frames[2]
    np.testing.assert_array_equal(state.jacobian(frame), twin.state.jacobian(frame))


def _twin_stacks(arm, gains):
    """Two stacks of the same relative and absolute tasks with the given gain factories."""
    T23, T12 = _targets(arm, arm.q0)
    return [TaskStack([RelativePoseTask(arm, T23, gains[0]()),
                       FramePoseTask(arm, T12, gains[1]())]) for _ in range(2)]


def test_replacing_a_gain_or_target_is_seen_at_the_next_step(arm, rng):
    """A replaced target or gain changes the next qdot exactly as a stack built with it;
    the task's revision counts the replacements."""

    stack, fresh_source = _twin_stacks(arm, (lambda: FixedGain(1.0), lambda: FixedGain(1.0)))
    q = arm.q0 + rng.uniform(-0.2, 0.2, 14)
    stack.velocity(q, 0.0, 0.01)
    relative = stack.tasks[0]
    assert relative.revision == 0
    new_target = arm.relative_placement(arm.q0 + 0.1)
    relative.target = new_target
    assert relative.revision == 1
    relative.gain = FixedGain(2.0)
    assert relative.revision == 2
    T12 = arm.hand_a_placement(arm.q0)
    fresh = TaskStack([RelativePoseTask(arm, new_target, FixedGain(2.0)),
                       FramePoseTask(arm, T12, FixedGain(1.0))])
    np.testing.assert_array_equal(stack.velocity(q, 0.01, 0.01), fresh.velocity(q, 0.01, 0.01))
    assert stack.compiled == [True, True]

    class Halving(GainProvider):  # a user provider: the stack calls it, not the kernel
        def __call__(self, error, dt):
            return 0.5 * np.asarray(error)

    relative.gain = Halving()
    qdot = stack.velocity(q, 0.02, 0.01)
    assert stack.compiled == [False, True]
    same = TaskStack([RelativePoseTask(arm, new_target, FixedGain(0.5)),
                      FramePoseTask(arm, T12, FixedGain(1.0))])
    np.testing.assert_allclose(qdot, same.velocity(q, 0.02, 0.01), rtol=1e-12, atol=1e-12)
    # the other stack's tasks were not touched
    assert [t.revision for t in fresh_source.tasks] == [0, 0]


def test_a_failed_compiled_gain_raises_its_providers_error(arm):
    """NI-PID weights that sum to zero stop the compiled step; the stack raises the error
    of the provider of that task (GainProvider.kernel_error), naming the component."""
    import pinodual as pd

    def zero_in(component):
        weights = np.full((6, 3), 0.5)
        weights[component] = 0.0
        return weights

    class Named(pd.NIPID):
        def kernel_error(self, component):
            return pd.errors.GainError(f"the second task's provider, component {component}")

    for gain, message in (
            (lambda: pd.NIPID(6, 1.0, 0.1, 0.1, 0.1, weights=zero_in(4)),
             r"NI-PID weights sum to zero for component\(s\) \[4\]"),
            (lambda: Named(6, 1.0, 0.1, 0.1, 0.1, weights=zero_in(2)),
             "the second task's provider, component 2")):
        stack, _ = _twin_stacks(arm, (lambda: FixedGain(1.0), gain))
        assert stack.compiled == [True, True]
        with pytest.raises(pd.errors.GainError, match=message):
            stack.velocity(arm.q0 + 0.05, 0.0, 0.01)
