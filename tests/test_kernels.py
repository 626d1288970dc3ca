"""The compiled fast path gives the same numbers as the numpy/SVD specification."""

import numpy as np
import pinocchio as pin
import pytest

from pinodual import (
    NIPID,
    DualArm,
    FixedGain,
    FramePoseTask,
    PostureTask,
    RelativePoseTask,
    SinusoidalPose,
    TaskStack,
)
from pinodual.control.tasks.task import Task, TaskTerms


@pytest.fixture(scope="module")
def arm():
    return DualArm.baxter(offset=(0.1, -0.5, 0.05), rpy=(0.1, -0.2, 0.3), a_rpy=(0, 0.1, -0.4))


def _tasks(arm, q_star, levels, modes=("pose", "pose")):
    T23, T12 = arm.relative_placement(q_star), arm.absolute_placement(q_star)
    tasks = [RelativePoseTask(arm, T23, FixedGain(1.3), mode=modes[0]),
             FramePoseTask(arm, SinusoidalPose(T12, (0.05, 0.0, 0.02), 0.3), FixedGain(0.7),
                           mode=modes[1]),
             PostureTask(arm, q_star, FixedGain(0.2))]
    return tasks[:levels]


def test_task_terms_equal_error_jacobian_feedforward(arm, rng):
    for _ in range(30):
        q = rng.uniform(-np.pi, np.pi, 14)
        q_star = q + rng.uniform(-0.4, 0.4, 14)
        for mode in ("pose", "position", "orientation"):
            for task in _tasks(arm, q_star, 2, (mode, mode)):
                t = float(rng.uniform(0, 5))
                e, J, xd = task.terms(q, t)
                np.testing.assert_allclose(e, task.error(q, t), atol=1e-13)
                np.testing.assert_allclose(xd, task.feedforward(t), atol=1e-15)
                ref_J = (arm.relative_jacobian(q) if isinstance(task, RelativePoseTask)
                         else arm.absolute_jacobian(q))[task.rows]
                np.testing.assert_allclose(J, ref_J, atol=1e-12)


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
@pytest.mark.parametrize("damping", [0.0, 0.05])
@pytest.mark.parametrize("levels", [1, 2, 3])
def test_fast_solver_matches_svd(arm, rng, projection, damping, levels):
    checked = 0
    for _ in range(40):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        q_star = q + rng.uniform(-0.4, 0.4, 14)
        fast = TaskStack(_tasks(arm, q_star, levels), projection, damping, solver="fast")
        ref = TaskStack(_tasks(arm, q_star, levels), projection, damping, solver="svd")
        v_fast = fast.velocity(q, 0.3, 0.01)
        v_ref = ref.velocity(q, 0.3, 0.01)
        np.testing.assert_allclose(v_fast, v_ref, atol=1e-12 * (1 + np.abs(v_ref).max()))
        checked += fast.fallbacks == 0
    if not (levels == 3 and projection == "siciliano"):
        assert checked > 30  # the fast path, not only the fallback, was exercised


def test_fast_solver_falls_back_at_singularity():
    arm = DualArm.baxter(offset=(0, -0.5, 0))
    q = np.zeros(14)  # both arms stretched: J_R loses rank
    T23, T12 = arm.relative_placement(q), arm.absolute_placement(q)
    stack = TaskStack([RelativePoseTask(arm, T23, FixedGain(1.0)),
                       FramePoseTask(arm, T12, FixedGain(1.0))])
    v = stack.velocity(q, 0.0, 0.01)
    assert stack.fallbacks == 1
    assert np.all(np.isfinite(v))


def test_nipid_kernel_matches_numpy_reference(rng):
    for u_max, history in ((None, "zero"), (0.05, "first")):
        a = NIPID(6, 0.3, 0.2, 0.5, 0.1, seed=4, u_max=u_max, history=history)
        b = NIPID(6, 0.3, 0.2, 0.5, 0.1, seed=4, u_max=u_max, history=history)
        for _ in range(200):
            e = rng.normal(0, 0.2, 6)
            np.testing.assert_allclose(a(e, 0.01), b.reference_step(e), rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(a.weights, b.weights, rtol=1e-13, atol=1e-15)


class _GenericTask(Task):
    """A task with only error/jacobian (the default terms path)."""

    def __init__(self, arm, target):
        super().__init__("g", 3, FixedGain(1.0))
        self.arm, self.target = arm, target

    def error(self, q, t):
        return self.target - self.arm.placement(q, "b_ee").translation

    def jacobian(self, q):
        fid = self.arm.model.getFrameId("b_ee")
        return pin.computeFrameJacobian(self.arm.model, self.arm.model.createData(), q, fid,
                                        pin.LOCAL_WORLD_ALIGNED)[:3]


def test_default_terms_path(arm):
    task = _GenericTask(arm, np.array([0.5, -0.4, 0.3]))
    terms = task.terms(arm.q0, 0.0)
    assert isinstance(terms, TaskTerms)
    stack = TaskStack([task])
    v = stack.velocity(arm.q0, 0.0, 0.01)
    J = task.jacobian(arm.q0)
    np.testing.assert_allclose(J @ v, task.error(arm.q0, 0.0), atol=1e-12)
