"""User tasks and gain providers on the compiled step (pinodual.control.compiled)."""

import copy
import pickle

import numpy as np
import pinocchio as pin
import pytest

import pinodual as pd
from pinodual import errors
from pinodual.control.compiled import compiled_gain, compiled_terms
from pinodual.control.gains import GainProvider
from pinodual.control.gains.provider import KernelGain, default_command_writer
from pinodual.control.tasks import Task
from pinodual.control.tasks.task import KernelTerms
from pinodual.errors import GainError
from pinodual.testing import check_task_jacobian


@compiled_terms
def position_terms(t, H, J, q, frames, params, e, J_task, xd):
    """World position of frames[0]: e = p* - p, the linear rows of J_f, no feed-forward."""
    f = frames[0]
    for i in range(3):
        e[i] = params[i] - H[f, i, 3]
        xd[i] = 0.0
        for c in range(J.shape[2]):
            J_task[i, c] = J[f, i, c]
    return True


@compiled_terms
def refuses(t, H, J, q, frames, params, e, J_task, xd):
    return False


@compiled_gain
def proportional(dt, e, state, u):
    """u = K e with K = state[0]; refuses a component whose error is not finite."""
    for i in range(e.shape[0]):
        if not np.isfinite(e[i]):
            return i
        u[i] = state[0] * e[i]
    return -1


@compiled_gain
def masked(dt, e, state, u):
    """u = state[0] e, refusing component i where state[1 + i] is not 0."""
    for i in range(e.shape[0]):
        if state[1 + i] != 0.0:
            return i
        u[i] = state[0] * e[i]
    return -1


class CompiledPosition(Task):
    """The world position of one frame, its terms compiled (docs/api.md's example)."""

    def __init__(self, arm, frame, target, gain, terms=position_terms):
        super().__init__(arm, "user", 3, gain, frames=(frame,))
        self.p = np.array(target, dtype=float)
        self.terms_function = terms

    def error(self, state, t):
        return self.p - state.homogeneous(self.frames[0])[:3, 3]

    def jacobian(self, state, t):
        return state.jacobian(self.frames[0])[:3]

    def kernel_terms(self, state):
        return KernelTerms.compiled(self.terms_function, self.p)


class Proportional(GainProvider):
    """u = K e, compiled (a user provider's compiled hook)."""

    def __init__(self, K):
        self.state = np.array([float(K)])

    def __call__(self, error, dt):
        return self.state[0] * np.asarray(error)

    def kernel_gain(self, dim):
        return KernelGain.compiled(proportional, self.state)


class PlainProportional(GainProvider):
    def __init__(self, K):
        self.K = K

    def __call__(self, error, dt):
        return self.K * error


@pytest.fixture(scope="module")
def arm():
    return pd.DualArm.baxter(offset=(0.0, -0.5, 0.0))


def _stacks(arm, user_task, user_gain=None):
    T23 = arm.relative_placement(arm.q0)
    frame = arm.frames[2]
    p = arm.state(arm.q0, [frame]).homogeneous(frame)[:3, 3] + [0.05, -0.02, 0.03]
    gain = user_gain if user_gain is not None else pd.FixedGain(2.0)
    user = pd.TaskStack([pd.RelativePoseTask(arm, T23, pd.FixedGain(1.0)),
                         user_task(arm, frame, p, gain)])
    builtin = pd.TaskStack([pd.RelativePoseTask(arm, T23, pd.FixedGain(1.0)),
                            pd.FrameTask(arm, frame, pin.SE3(np.eye(3), p), pd.FixedGain(2.0),
                                         mode="position", name="user")])
    return user, builtin, p


def _run(stack, arm, steps=40):
    q, out = arm.q0.copy(), []
    for k in range(steps):
        v = stack.velocity(q, k * 0.01, 0.01)
        out.append(v)
        q = q + v * 0.01
    return np.array(out)


def test_a_compiled_user_task_runs_in_the_compiled_step_as_the_built_in_one(arm):
    """Its rows come from the user's function inside the one compiled call; qdot, errors and
    commands equal those of the same built-in task (FrameTask, world position)."""
    user, builtin, _ = _stacks(arm, CompiledPosition)
    assert user.compiled == [True, True]
    assert user._fused_state is user.state  # one compiled call per step
    np.testing.assert_allclose(_run(user, arm), _run(builtin, arm), rtol=0, atol=1e-13)
    for a, b in zip(user.errors + user.commands, builtin.errors + builtin.commands, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)


def test_a_compiled_user_task_passes_the_jacobian_check_and_reads_its_params_in_place(arm):
    user, _, _ = _stacks(arm, CompiledPosition)
    task = user.tasks[1]
    report = check_task_jacobian(task, arm.q0 + 0.1)  # terms_into runs the compiled function
    assert report.ok, report
    state = arm.state(arm.q0 + 0.1, task.frames)
    e, J, xd = (np.zeros(3), np.zeros((3, 14)), np.ones(3))
    task.terms_into(state, 0.0, e, J, xd)
    np.testing.assert_array_equal(e, task.error(state, 0.0))
    np.testing.assert_array_equal(J, task.jacobian(state, 0.0))
    np.testing.assert_array_equal(xd, np.zeros(3))
    q = arm.q0 + 0.05
    user.velocity(q, 0.0, 0.01)
    before = user.errors[1].copy()
    task.p[2] += 0.1  # written in place: read at the next step, no re-plan needed
    user.velocity(q, 0.0, 0.01)
    np.testing.assert_allclose(user.errors[1] - before, [0.0, 0.0, 0.1], atol=1e-15)


def test_a_compiled_terms_function_that_refuses_names_its_task(arm):
    user, _, _ = _stacks(arm, lambda *a: CompiledPosition(*a, terms=refuses))
    with pytest.raises(errors.DimensionError, match="task 'user': its compiled terms function"):
        user.velocity(arm.q0, 0.0, 0.01)
    with pytest.raises(errors.DimensionError, match="task 'user': its compiled terms function"):
        user.velocity_at(arm.state(arm.q0, user.frames), 0.0, 0.01)
    state = arm.state(arm.q0, user.tasks[1].frames)
    with pytest.raises(errors.DimensionError, match="task 'user'"):
        user.tasks[1].terms_into(state, 0.0, np.zeros(3), np.zeros((3, 14)), np.zeros(3))


def test_a_compiled_user_gain_runs_in_the_compiled_step_as_fixed_gain(arm):
    """A provider with a compiled gain function keeps the built-in task compiled; qdot and
    commands are FixedGain's bit for bit (u = K e, then r = xd + u, the same arithmetic)."""
    T23 = arm.relative_placement(arm.q0 + 0.1)
    user = pd.TaskStack([pd.RelativePoseTask(arm, T23, Proportional(2.0))])
    builtin = pd.TaskStack([pd.RelativePoseTask(arm, T23, pd.FixedGain(2.0))])
    assert user.compiled == [True]
    np.testing.assert_array_equal(_run(user, arm), _run(builtin, arm))
    np.testing.assert_array_equal(user.commands[0], builtin.commands[0])
    # the Python path (command_into) runs the same compiled function
    e, xd = np.linspace(-1.0, 1.0, 6), np.full(6, 0.5)
    out, u = np.zeros(6), np.zeros(6)
    user.tasks[0].gain.command_into(e, 0.01, xd, out, u)
    np.testing.assert_array_equal(u, 2.0 * e)
    np.testing.assert_array_equal(out, xd + 2.0 * e)


class Masked(Proportional):
    def __init__(self, K, dim):
        self.state = np.zeros(1 + dim)
        self.state[0] = K

    def kernel_gain(self, dim):
        return KernelGain.compiled(masked, self.state)

    def kernel_error(self, component):
        return GainError(f"refused component {component}")


def test_a_compiled_gain_that_refuses_a_component_raises_its_providers_error(arm):
    gain = Proportional(1.0)
    stack = pd.TaskStack([pd.RelativePoseTask(arm, arm.relative_placement(arm.q0), gain)])
    gain.kernel_error = lambda component: GainError(f"refused component {component}")
    e = np.zeros(6)
    e[3] = np.nan
    with pytest.raises(GainError, match="refused component 3"):
        gain.command_into(e, 0.01, np.zeros(6), np.zeros(6), np.zeros(6))
    assert np.all(np.isfinite(stack.velocity(arm.q0, 0.0, 0.01)))
    # in the compiled step, one call (velocity) and through a state (velocity_at)
    masked_gain = Masked(1.0, 6)
    stack = pd.TaskStack([pd.RelativePoseTask(arm, arm.relative_placement(arm.q0), masked_gain)])
    assert stack.compiled == [True]
    stack.velocity(arm.q0, 0.0, 0.01)
    masked_gain.state[1 + 4] = 1.0  # read in place: no re-plan
    with pytest.raises(GainError, match="refused component 4"):
        stack.velocity(arm.q0, 0.01, 0.01)
    with pytest.raises(GainError, match="refused component 4"):
        stack.velocity_at(arm.state(arm.q0, stack.frames), 0.02, 0.01)


def test_a_plain_user_task_keeps_a_built_in_gain_in_the_compiled_step(arm):
    """A task without compiled terms is computed in Python, its FixedGain in the kernel: the
    same qdot as the built-in task; a plain user provider keeps its task in Python."""
    class Plain(CompiledPosition):
        def kernel_terms(self, state):
            return None

    user, builtin, _ = _stacks(arm, Plain)
    assert user.compiled == [True, False]
    assert [flags for *_, t, g in user._external for flags in [(t, g)]] == [(True, False)]
    np.testing.assert_allclose(_run(user, arm), _run(builtin, arm), rtol=0, atol=1e-13)
    plain, _, _ = _stacks(arm, CompiledPosition, PlainProportional(2.0))
    assert plain.compiled == [True, False]
    # compiled terms, the provider in Python between the compiled terms and the solve
    assert [flags for *_, t, g in plain._external for flags in [(t, g)]] == [(False, True)]
    np.testing.assert_allclose(_run(plain, arm), _run(builtin, arm), rtol=0, atol=1e-13)
    # a built-in task with a plain provider: its terms in the compiled step as well
    T23 = arm.relative_placement(arm.q0 + 0.1)
    mixed = pd.TaskStack([pd.RelativePoseTask(arm, T23, PlainProportional(2.0))])
    ref = pd.TaskStack([pd.RelativePoseTask(arm, T23, pd.FixedGain(2.0))])
    assert mixed.compiled == [False] and mixed._external[0][-2:] == (False, True)
    np.testing.assert_array_equal(_run(mixed, arm), _run(ref, arm))
    state = arm.state(arm.q0 + 0.2, mixed.frames)
    np.testing.assert_array_equal(mixed.velocity_at(state, 0.0, 0.01),
                                  ref.velocity_at(state, 0.0, 0.01))


def test_stacks_with_compiled_user_functions_copy_and_pickle(arm):
    user, _, _ = _stacks(arm, CompiledPosition, Proportional(2.0))
    q = arm.q0 + 0.02
    user.velocity(q, 0.0, 0.01)
    for twin in (copy.deepcopy(user), pickle.loads(pickle.dumps(user))):
        np.testing.assert_array_equal(twin.velocity(q, 0.01, 0.01), user.velocity(q, 0.01, 0.01))
        assert twin.compiled == [True, True]


def test_descriptions_check_their_arguments():
    with pytest.raises(errors.ArgumentTypeError, match="function must be"):
        KernelTerms.compiled(lambda *a: True, np.zeros(3))
    with pytest.raises(errors.DimensionError, match="params must be a 1-D"):
        KernelTerms.compiled(position_terms, np.zeros((3, 1)))
    with pytest.raises(errors.DimensionError, match="params must be a 1-D"):
        KernelTerms.compiled(position_terms, [1.0, 2.0])
    assert KernelTerms.compiled(position_terms).params.shape == (0,)
    with pytest.raises(errors.ArgumentTypeError, match="function must be"):
        KernelGain.compiled(position_terms, np.zeros(1))
    with pytest.raises(GainError, match="state must be a 1-D"):
        KernelGain.compiled(proportional, np.zeros(2, dtype=np.float32))
    with pytest.raises(errors.ArgumentTypeError, match="must be a function"):
        compiled_terms(3)


class Returns(GainProvider):
    """Returns whatever it is told to (a command of any type and shape)."""

    def __init__(self, command):
        self.command = command

    def __call__(self, error, dt):
        return self.command(error) if callable(self.command) else self.command


class Raises(GainProvider):
    def __init__(self, exc):
        self.exc = exc

    def __call__(self, error, dt):
        raise self.exc


class _Sub(np.ndarray):
    """An ndarray subclass (a command of another type than ndarray)."""


def _rows(n=6, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=n), rng.normal(size=n)


def test_the_bound_command_writer_is_command_into_bit_for_bit():
    """default_command_writer: the same u and out = xd + u as command_into, for arrays of
    float64 and of other types (a list, ints, float32, a 0-stride view, a subclass)."""
    e, xd = _rows()
    commands = [lambda err: 3.0 * err, lambda err: list(0.7 * err), lambda err: np.arange(6),
                lambda err: (1.3 * err).astype(np.float32), lambda err: err,
                lambda err: np.broadcast_to(np.float64(0.1), (6,)),
                lambda err: err.view(_Sub) * 2.0]
    for command in commands:
        gain = Returns(command)
        out, u = np.full(6, np.nan), np.full(6, np.nan)
        write = default_command_writer(gain, e, xd, out, u)
        assert write is not None
        write(0.01)
        out_ref, u_ref = np.full(6, np.nan), np.full(6, np.nan)
        gain.command_into(e, 0.01, xd, out_ref, u_ref)
        assert out.tobytes() == out_ref.tobytes() and u.tobytes() == u_ref.tobytes()


def test_the_bound_command_writer_raises_command_intos_errors():
    e, xd = _rows()
    bad = [Returns(np.zeros(5)), Returns(np.zeros((6, 1))), Returns(1.0), Returns("abc"),
           Returns(["a"] * 6), Returns([np.zeros(2), 1.0]), Returns(None),
           Raises(TypeError("inside")), Raises(ValueError("inside"))]
    for gain in bad:
        with pytest.raises(GainError) as expected:
            gain.command_into(e, 0.01, xd, np.zeros(6), np.zeros(6))
        write = default_command_writer(gain, e, xd, np.zeros(6), np.zeros(6))
        assert write is not None
        with pytest.raises(GainError) as raised:
            write(0.01)
        assert str(raised.value) == str(expected.value)
        assert raised.value.__cause__ is None and raised.value.__suppress_context__ \
            == expected.value.__suppress_context__
    # other errors of the provider pass through, as from command_into
    with pytest.raises(KeyError, match="inside"):
        default_command_writer(Raises(KeyError("inside")), e, xd, np.zeros(6), np.zeros(6))(0.1)
    # the rows are checked once, at binding
    gain = PlainProportional(2.0)
    for args in ((np.zeros(5), xd, np.zeros(6), np.zeros(6)),
                 (e, xd, np.zeros(6, dtype=np.float32), np.zeros(6)),
                 (e, xd, np.zeros(6), [0.0] * 6), (e.reshape(2, 3), xd.reshape(2, 3),
                                                   np.zeros((2, 3)), np.zeros((2, 3)))):
        with pytest.raises(GainError, match=r"PlainProportional: .* has shape"):
            default_command_writer(gain, *args)


def test_providers_that_override_command_into_or_kernel_gain_are_not_bound(arm):
    e, xd = _rows()
    rows = (e, xd, np.zeros(6), np.zeros(6))

    class OwnCommand(PlainProportional):
        def command_into(self, error, dt, feedforward, out, u):
            super().command_into(error, dt, feedforward, out, u)

    class OwnKernel(PlainProportional):
        def kernel_gain(self, dim):
            return None

    assert default_command_writer(PlainProportional(2.0), *rows) is not None
    for gain in (OwnCommand(2.0), OwnKernel(2.0), Proportional(2.0)):
        assert default_command_writer(gain, *rows) is None
    for name in ("command_into", "kernel_gain"):
        gain = PlainProportional(2.0)
        setattr(gain, name, getattr(gain, name))  # replaced on the instance
        assert default_command_writer(gain, *rows) is None
    T23 = arm.relative_placement(arm.q0 + 0.1)
    for gain, bound in ((PlainProportional(2.0), True), (OwnCommand(2.0), False),
                        (OwnKernel(2.0), False)):
        stack = pd.TaskStack([pd.RelativePoseTask(arm, T23, gain)])
        assert stack.compiled == [False]
        assert (stack._external[0][7] is not None) is bound
        assert stack._external[0][-1] is True  # its command is computed in Python


def test_a_plain_provider_in_a_stack_is_fixed_gain_bit_for_bit_over_20_steps(arm):
    """qdot, errors and commands of 20 steps, through velocity and velocity_at; a provider
    shared by two tasks steps in task order, as command_into did."""
    T23, T12 = arm.relative_placement(arm.q0 + 0.1), arm.hand_a_placement(arm.q0 + 0.2)
    shared = PlainProportional(1.5)
    for g1, g2, r1, r2 in ((pd.FixedGain(2.0), PlainProportional(3.0), pd.FixedGain(2.0),
                            pd.FixedGain(3.0)),
                           (shared, shared, pd.FixedGain(1.5), pd.FixedGain(1.5))):
        user = pd.TaskStack([pd.RelativePoseTask(arm, T23, g1), pd.FramePoseTask(arm, T12, g2)])
        ref = pd.TaskStack([pd.RelativePoseTask(arm, T23, r1), pd.FramePoseTask(arm, T12, r2)])
        assert user._external[-1][7] is not None
        q = arm.q0.copy()
        for k in range(20):
            v, v_ref = user.velocity(q, k * 0.01, 0.01), ref.velocity(q, k * 0.01, 0.01)
            assert v.tobytes() == v_ref.tobytes()
            for a, b in zip(user.commands, ref.commands, strict=True):
                assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
            state = arm.state(q, user.frames)
            assert user.velocity_at(state, k * 0.01, 0.01).tobytes() == \
                ref.velocity_at(state, k * 0.01, 0.01).tobytes()
            q = q + v * 0.01
