"""Library calls with bad arguments raise a PinodualError with one clear line."""

import time

import numpy as np
import pinocchio as pin
import pytest

import pinodual as pd

ARM = pd.DualArm.baxter(offset=(0, -0.5, 0))
OTHER = pd.DualArm.baxter(offset=(0, -0.5, 0))
T23 = ARM.relative_placement(ARM.q0)
BIG = 10**400
NAN = float("nan")


def _rel(**kw):
    return pd.RelativePoseTask(ARM, T23, pd.FixedGain(1.0), **kw)


def _stack(**kw):
    return pd.TaskStack([_rel()], **kw)


def _sim(**kw):
    args = dict(duration=0.05, dt=0.01)
    args.update(kw)
    return pd.simulate(ARM, _stack(), **args)


class WideTask(pd.Task):
    def __init__(self, arm, width):
        super().__init__(arm, "wide", 3, pd.FixedGain(1.0))
        self.width = width

    def error(self, state, t):
        return np.zeros(3)

    def jacobian(self, state, t):
        return np.zeros((3, self.width))


def _nan_target(t):
    return pin.SE3(np.eye(3), np.array([NAN, 0.0, 0.0]))


CASES = [
    # (id, call, exception, fragment of the message)
    ("tasks on two arms", lambda: pd.TaskStack(
        [_rel(), pd.FramePoseTask(OTHER, OTHER.absolute_placement(OTHER.q0), pd.FixedGain(1))]),
     pd.ModelError, "another DualArm"),
    ("simulate another arm", lambda: pd.simulate(OTHER, _stack(), duration=0.1),
     pd.ModelError, "another DualArm"),
    ("negative rcond", lambda: _stack(rcond=-1e-3), pd.OptionError, "rcond"),
    ("nan rcond", lambda: _stack(rcond=NAN), pd.OptionError, "rcond"),
    ("rcond 1", lambda: _stack(rcond=2.0), pd.OptionError, "rcond"),
    ("negative damping", lambda: _stack(damping=-0.1), pd.OptionError, "damping"),
    ("nan damping", lambda: _stack(damping=NAN), pd.OptionError, "damping"),
    ("string damping", lambda: _stack(damping="0.1"), pd.OptionError, "damping"),
    ("unknown projection", lambda: _stack(projection="greedy"), pd.OptionError, "projection"),
    ("unknown solver", lambda: _stack(solver="qp"), pd.OptionError, "solver"),
    ("no tasks", lambda: pd.TaskStack([]), pd.DimensionError, "at least one task"),
    ("empty level", lambda: pd.TaskStack([_rel(), []]), pd.DimensionError, "level 1"),
    ("a number as a level", lambda: pd.TaskStack([_rel(), 3]), pd.ArgumentTypeError,
     "level 1"),
    ("a task as levels", lambda: pd.TaskStack(_rel()), pd.ArgumentTypeError, "levels"),
    ("a string as a task", lambda: pd.TaskStack(["R"]), pd.ArgumentTypeError, "list of tasks"),
    ("repeated names", lambda: pd.TaskStack([_rel(), _rel()]), pd.DimensionError, "unique"),
    ("nan posture", lambda: pd.PostureTask(ARM, [NAN] * 14, pd.FixedGain(1.0)),
     pd.DimensionError, "q_ref must be finite"),
    ("short posture", lambda: pd.PostureTask(ARM, [0.0] * 13, pd.FixedGain(1.0)),
     pd.DimensionError, "q_ref must have shape"),
    ("nan joint target", lambda: pd.JointTask(ARM, ["a_joint1"], [NAN], pd.FixedGain(1.0)),
     pd.DimensionError, "finite"),
    ("unknown joint", lambda: pd.JointTask(ARM, ["elbow"], [0.0], pd.FixedGain(1.0)),
     pd.ModelError, "joints are"),
    ("repeated joint", lambda: pd.JointTask(ARM, [1, 1], [0.0, 0.0], pd.FixedGain(1.0)),
     pd.DimensionError, "distinct"),
    ("joint index out of range", lambda: pd.JointTask(ARM, [14], [0.0], pd.FixedGain(1.0)),
     pd.DimensionError, "outside"),
    ("nan sinusoid phase", lambda: pd.SinusoidalPose(T23, (0, 0.1, 0), 0.3, NAN),
     pd.DimensionError, "phase"),
    ("nan sinusoid frequency", lambda: pd.SinusoidalPose(T23, (0, 0.1, 0), NAN),
     pd.DimensionError, "frequency"),
    ("negative frequency", lambda: pd.SinusoidalPose(T23, (0, 0.1, 0), -1.0),
     pd.DimensionError, "frequency"),
    ("big-int frequency", lambda: pd.SinusoidalPose(T23, (0, 0.1, 0), BIG),
     pd.DimensionError, "frequency"),
    ("nan amplitude", lambda: pd.SinusoidalPose(T23, (0, NAN, 0), 0.3),
     pd.DimensionError, "amplitude"),
    ("nan constant target", lambda: pd.ConstantPose(
        pin.SE3(np.eye(3), np.array([NAN, 0, 0]))), pd.DimensionError, "finite"),
    ("target of the wrong type", lambda: pd.RelativePoseTask(ARM, "up", pd.FixedGain(1.0)),
     pd.ArgumentTypeError, "target"),
    ("dt True", lambda: _sim(dt=True), pd.OptionError, "dt"),
    ("dt nan", lambda: _sim(dt=NAN), pd.OptionError, "dt"),
    ("dt > duration", lambda: _sim(dt=1.0), pd.OptionError, "dt"),
    ("duration big int", lambda: _sim(duration=BIG), pd.OptionError, "duration"),
    ("duration string", lambda: _sim(duration="1"), pd.OptionError, "duration"),
    ("velocity_limits 1", lambda: _sim(velocity_limits=1), pd.OptionError, "velocity_limits"),
    ("unknown position_limits", lambda: _sim(position_limits="bounce"), pd.OptionError,
     "position_limits"),
    ("bad q0", lambda: _sim(q0=[0.0] * 3), pd.DimensionError, "q must have shape"),
    ("nan q0", lambda: _sim(q0=[NAN] * 14), pd.DimensionError, "finite"),
    ("FixedGain 4 on 6 rows", lambda: pd.RelativePoseTask(ARM, T23, pd.FixedGain(np.ones(4))),
     pd.GainError, "task 'R' has 6 rows"),
    ("NIPID 3 on 6 rows", lambda: pd.RelativePoseTask(ARM, T23, pd.NIPID(3, 1.0, 0, 0, 0)),
     pd.GainError, "dimension 3"),
    ("FixedGain string", lambda: pd.FixedGain("abc"), pd.GainError, "numbers"),
    ("FixedGain bool", lambda: pd.FixedGain(True), pd.GainError, "numbers"),
    ("FixedGain big int", lambda: pd.FixedGain(BIG), pd.GainError, "finite"),
    ("FixedGain negative", lambda: pd.FixedGain(-1.0), pd.GainError, "non-negative"),
    ("FixedGain 3-D", lambda: pd.FixedGain(np.ones((2, 2, 2))), pd.GainError, "square"),
    ("NIPID seed -1", lambda: pd.NIPID(6, 1.0, 0, 0, 0, seed=-1), pd.GainError, "seed"),
    ("NIPID seed float", lambda: pd.NIPID(6, 1.0, 0, 0, 0, seed=1.5), pd.GainError, "seed"),
    ("NIPID big-int gain", lambda: pd.NIPID(6, BIG, 0, 0, 0), pd.GainError, "gain"),
    ("NIPID nan eta", lambda: pd.NIPID(6, 1.0, NAN, 0, 0), pd.GainError, "eta_i"),
    ("NIPID zero dim", lambda: pd.NIPID(0, 1.0, 0, 0, 0), pd.GainError, "dim"),
    ("NIPID bad weights", lambda: pd.NIPID(6, 1.0, 0, 0, 0, weights=np.ones((6, 2))),
     pd.GainError, "weights must have shape"),
    ("gain not a provider", lambda: pd.PostureTask(ARM, ARM.q0, lambda e, dt: e),
     pd.ArgumentTypeError, "GainProvider"),
    ("task weight 0", lambda: _rel(weight=0.0), pd.OptionError, "weight"),
    ("task weight nan", lambda: _rel(weight=NAN), pd.OptionError, "weight"),
    ("unknown mode", lambda: _rel(mode="twist"), pd.OptionError, "mode"),
    ("unknown error type", lambda: _rel(error="quaternion"), pd.OptionError, "error"),
    ("unknown frame", lambda: pd.FrameTask(ARM, "hand", T23, pd.FixedGain(1.0)),
     pd.FrameNotFound, "frames are"),
    ("unknown reference", lambda: pd.FrameTask(ARM, "a_ee", T23, pd.FixedGain(1.0),
                                               reference="torso"), pd.FrameNotFound, "torso"),
    ("wrong-width user Jacobian", lambda: pd.TaskStack([WideTask(ARM, 7)]).velocity(
        ARM.q0, 0.0, 0.01), pd.DimensionError, "task 'wide': jacobian has shape (3, 7)"),
    ("nan target in simulate", lambda: pd.simulate(ARM, pd.TaskStack(
        [pd.RelativePoseTask(ARM, _nan_target, pd.FixedGain(1.0))]), duration=0.1),
     pd.DimensionError, "not finite"),
    ("velocity at a bad q", lambda: _stack().velocity(np.zeros(3), 0.0, 0.01),
     pd.DimensionError, "q must have shape"),
    ("state of a bad q", lambda: ARM.state([NAN] * 14), pd.DimensionError, "finite"),
    ("placement of frame 5", lambda: ARM.placement(ARM.q0, 5), pd.ModelError, "1, 2, 3 or 4"),
    ("orientation_error of a vector", lambda: pd.orientation_error(np.eye(3), np.ones(3)),
     pd.DimensionError, "R_desired"),
]


@pytest.mark.parametrize("call, exc, fragment", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_argument_raises_one_clear_line(call, exc, fragment):
    with pytest.raises(exc) as info:
        call()
    assert isinstance(info.value, pd.PinodualError)
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message


def test_too_long_a_simulation_is_refused_before_allocating():
    t0 = time.perf_counter()
    with pytest.raises(pd.OptionError, match="steps"):
        pd.simulate(ARM, _stack(), duration=1e9, dt=0.01)
    big = pd.TaskStack([_rel(), pd.PostureTask(ARM, ARM.q0, pd.FixedGain(1.0)),
                        pd.JointTask(ARM, range(14), ARM.q0, pd.FixedGain(1.0))])
    with pytest.raises(pd.OptionError, match="GiB"):
        pd.simulate(ARM, big, duration=9e4, dt=0.01)  # 9 M steps of 778 bytes: 6.5 GiB
    assert time.perf_counter() - t0 < 1.0


def test_a_stack_accepts_any_iterable_of_levels():
    levels = (task for task in [_rel()])
    a = pd.TaskStack(levels).velocity(ARM.q0 + 0.05, 0.0, 0.01)
    b = _stack().velocity(ARM.q0 + 0.05, 0.0, 0.01)
    np.testing.assert_array_equal(a, b)


def test_fast_paths_refuse_wrong_buffers_and_foreign_states():
    """The compiled kernels check shapes, so a wrong buffer never writes out of bounds."""
    task = pd.FrameTask(ARM, "b_ee", T23, pd.FixedGain(1.0), reference="a_ee")
    state = ARM.state(ARM.q0)
    e, xd = np.zeros(6), np.zeros(6)
    with pytest.raises(pd.DimensionError, match="jacobian buffer has shape"):
        task.terms_into(state, 0.0, e, np.zeros((6, 7)), xd)
    with pytest.raises(pd.DimensionError, match="error buffer has shape"):
        task.terms_into(state, 0.0, np.zeros(3), np.zeros((6, 14)), xd)
    log = pd.FrameTask(ARM, "b_ee", T23, pd.FixedGain(1.0), reference="a_ee", error="log")
    with pytest.raises(pd.DimensionError, match="jacobian buffer"):
        log.terms_into(state, 0.0, e, np.zeros((6, 20)), xd)
    other = pd.DualArm.baxter(offset=(0, -0.5, 0))
    with pytest.raises(pd.ModelError, match="another model"):
        task.terms(other.state(other.q0), 0.0)
    with pytest.raises(pd.ModelError, match="another model"):
        pd.TaskStack([task]).velocity_at(other.state(other.q0), 0.0, 0.01)
    joint = pd.JointTask(ARM, ["a_joint1", "b_joint2"], [0.0, 0.0], pd.FixedGain(1.0))
    with pytest.raises(pd.DimensionError, match="error buffer"):
        joint.terms_into(state, 0.0, np.zeros(5), np.zeros((2, 14)), np.zeros(2))
    with pytest.raises(pd.GainError, match="must have shape"):
        pd.FixedGain([1.0, 2.0]).command_into(np.zeros(2), 0.01, np.zeros(3), np.zeros(2))
