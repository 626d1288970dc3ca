"""The compiled kernels against independent plain-numpy statements of the same equations."""

import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from reference import NIPIDReference, eq10, priority_velocity, relative_jacobian_eq2

from pinodual import (
    NIPID,
    DimensionError,
    DualArm,
    FixedGain,
    FramePoseTask,
    JointTask,
    KinematicState,
    PostureTask,
    RelativePoseTask,
    SinusoidalPose,
    Task,
    TaskStack,
    orientation_error,
)


@pytest.fixture(scope="module")
def arm():
    return DualArm.baxter(offset=(0.1, -0.5, 0.05), rpy=(0.1, -0.2, 0.3), a_rpy=(0, 0.1, -0.4))


def _world(arm, q):
    data = arm.model.createData()
    pin.computeJointJacobians(arm.model, data, q)
    pin.updateFramePlacements(arm.model, data)
    H = {k: data.oMf[arm.model.getFrameId(n)].homogeneous for k, n in arm.frames.items()}
    J = {k: pin.getFrameJacobian(arm.model, data, arm.model.getFrameId(n),
                                 pin.LOCAL_WORLD_ALIGNED) for k, n in arm.frames.items()}
    return H, J


def _tasks(arm, q_star, levels, modes=("pose", "pose")):
    T23, T12 = arm.relative_placement(q_star), arm.absolute_placement(q_star)
    tasks = [RelativePoseTask(arm, T23, FixedGain(1.3), mode=modes[0]),
             FramePoseTask(arm, SinusoidalPose(T12, (0.05, 0.0, 0.02), 0.3), FixedGain(0.7),
                           mode=modes[1]),
             PostureTask(arm, q_star, FixedGain(0.2))]
    return tasks[:levels]


def test_pose_task_terms_match_eq2_and_eq10_from_pinocchio(arm, rng):
    """Errors from eq. (10) literally, J_R from eq. (2) literally, on Pinocchio's placements."""
    for _ in range(30):
        q = rng.uniform(-np.pi, np.pi, 14)
        q_star = q + rng.uniform(-0.4, 0.4, 14)
        H, Jw = _world(arm, q)
        J_R = relative_jacobian_eq2(H[1], H[2], H[3], H[4], Jw[2][:, arm.a_idx],
                                    Jw[3][:, arm.b_idx], arm.a_idx, arm.b_idx, 14)
        R_1w = H[1][:3, :3].T
        J_k = np.zeros((6, 14))
        J_k[:, arm.a_idx] = np.vstack([R_1w @ Jw[2][:3], R_1w @ Jw[2][3:]])[:, arm.a_idx]
        T = {"R": np.linalg.inv(H[2]) @ H[3], "k": np.linalg.inv(H[1]) @ H[2]}
        for mode in ("pose", "position", "orientation"):
            for task in _tasks(arm, q_star, 2, (mode, mode)):
                t = float(rng.uniform(0, 5))
                state = KinematicState(arm.model, task.frames, q)
                e, J, xd = task.terms(state, t)
                target = task.target(t)
                Td = target.pose.homogeneous
                e6 = np.concatenate([Td[:3, 3] - T[task.name][:3, 3],
                                     eq10(T[task.name][:3, :3], Td[:3, :3])])
                np.testing.assert_allclose(e, e6[task.rows], atol=1e-12)
                np.testing.assert_allclose(xd, target.velocity[task.rows], atol=1e-15)
                ref_J = J_R if task.name == "R" else J_k
                np.testing.assert_allclose(J, ref_J[task.rows], atol=1e-12)
                np.testing.assert_allclose(arm.relative_jacobian(q), J_R, atol=1e-12)


def test_orientation_error_is_eq10(rng):
    for _ in range(50):
        R = pin.exp3(rng.normal(size=3))
        Rd = pin.exp3(rng.normal(size=3))
        np.testing.assert_allclose(orientation_error(R, Rd), eq10(R, Rd), atol=1e-15)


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


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
def test_stack_matches_textbook_pseudo_inverses(arm, rng, projection):
    """Both solvers against numpy.linalg.pinv and explicit null-space projectors."""
    for _ in range(30):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        q_star = q + rng.uniform(-0.4, 0.4, 14)
        stack = TaskStack(_tasks(arm, q_star, 3), projection)
        v = stack.velocity(q, 0.2, 0.01)
        Js = [stack._J[sl].copy() for sl in stack._level_slices]
        rs = [stack._r[sl].copy() for sl in stack._level_slices]
        ref = priority_velocity(Js, rs, projection)
        np.testing.assert_allclose(v, ref, atol=1e-9 * (1 + np.abs(ref).max()))


def test_fast_solver_at_and_near_a_singularity():
    """At q = 0 J_R loses rank exactly: the fast solver drops the dependent direction and
    equals the SVD; just off it (a tiny but non-zero singular value) it hands over to the SVD."""
    arm = DualArm.baxter(offset=(0, -0.5, 0))
    T23, T12 = arm.relative_placement(np.zeros(14)), arm.absolute_placement(np.zeros(14))
    T23 = T23 * pin.SE3(np.eye(3), np.array([0.01, 0.02, -0.01]))
    for eps, fallbacks in ((0.0, 0), (1e-9, 1)):
        q = np.full(14, eps)
        stacks = [TaskStack([RelativePoseTask(arm, T23, FixedGain(1.0)),
                             FramePoseTask(arm, T12, FixedGain(1.0))], solver=solver)
                  for solver in ("fast", "svd")]
        v, v_ref = (stack.velocity(q, 0.0, 0.01) for stack in stacks)
        assert stacks[0].fallbacks == fallbacks
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-12 * np.abs(v_ref).max())


@pytest.mark.parametrize("projection, damping", [("paper", 0.0), ("siciliano", 0.0),
                                                 ("paper", 0.05)])
def test_rank_deficient_levels_stay_on_the_fast_path(arm, rng, projection, damping):
    """Six levels on 14 joints (a 14-row posture under 12 task rows, joints and a weighted
    level below it): dependent rows are dropped, and qdot equals the SVD path's."""
    T23, T12 = arm.relative_placement(arm.q0), arm.absolute_placement(arm.q0)
    fast_steps = 0
    for _ in range(15):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)

        def levels(q=q):
            return [RelativePoseTask(arm, T23, FixedGain(1.3)),
                    FramePoseTask(arm, T12, FixedGain(0.7), mode="position"),
                    FramePoseTask(arm, T12, FixedGain(0.7), mode="orientation", name="o"),
                    PostureTask(arm, arm.q0, FixedGain(0.2)),
                    JointTask(arm, [0, 8], [0.1, -0.2], FixedGain(0.5)),
                    [FramePoseTask(arm, T12, FixedGain(1.0), mode="position", name="w",
                                   weight=2.0),
                     PostureTask(arm, q, FixedGain(0.3), name="p2", weight=0.5)]]

        fast = TaskStack(levels(), projection, damping)
        ref = TaskStack(levels(), projection, damping, solver="svd")
        v, v_ref = fast.velocity(q, 0.0, 0.01), ref.velocity(q, 0.0, 0.01)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-12 * (1 + np.abs(v_ref).max()))
        fast_steps += fast.fallbacks == 0
    assert fast_steps >= 12


@pytest.mark.parametrize("u_max, history, inputs", [(None, "zero", "paper"),
                                                    (0.05, "first", "paper"),
                                                    (None, "first", "time-scaled")])
def test_nipid_kernel_matches_numpy_reference(rng, u_max, history, inputs):
    a = NIPID(6, 0.3, 0.2, 0.5, 0.1, seed=4, u_max=u_max, history=history, inputs=inputs)
    ref = NIPIDReference(a.weights, 0.3, (0.2, 0.5, 0.1), history, u_max, inputs)
    for _ in range(200):
        e = rng.normal(0, 0.2, 6)
        np.testing.assert_allclose(a(e, 0.01), ref.step(e, 0.01), rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(a.weights, ref.w, rtol=1e-13, atol=1e-15)


def test_nipid_fast_path_equals_call(rng):
    a = NIPID(6, 0.3, 0.2, 0.5, 0.1, seed=4)
    b = NIPID(6, 0.3, 0.2, 0.5, 0.1, seed=4)
    out, u = np.zeros(6), np.zeros(6)
    for _ in range(50):
        e, xd = rng.normal(0, 0.2, 6), rng.normal(0, 0.1, 6)
        a.command_into(e, 0.01, xd, out, u)
        np.testing.assert_array_equal(u, b(e, 0.01))
        np.testing.assert_array_equal(out, xd + u)


def _read_only_copy_of_the_package(tmp_path):
    """A copy of pinodual on a read-only file system (a tmpfs as root), or None."""
    import shutil
    import subprocess

    import pinodual

    src = Path(pinodual.__file__).parent
    root = tmp_path / "ro"
    root.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
    if os.geteuid() != 0:
        shutil.copytree(src, root / "pinodual", ignore=ignore)
        for path in [root, *root.rglob("*")]:
            path.chmod(path.stat().st_mode & ~0o222)
        return root, None
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(root)],
                             capture_output=True)
    if mounted.returncode != 0:
        return None, None
    shutil.copytree(src, root / "pinodual", ignore=ignore)
    subprocess.run(["mount", "-o", "remount,ro", str(root)], check=True)
    return root, lambda: subprocess.run(["umount", str(root)], check=False)


def test_kernel_cache_falls_back_to_the_user_cache_directory(tmp_path):
    """Installed read-only, the compiled kernels are cached in the user's cache directory
    (numba's fallback when the package folder is not writable), and reused from there."""
    import subprocess
    import sys

    root, cleanup = _read_only_copy_of_the_package(tmp_path)
    if root is None:
        pytest.skip("cannot make a read-only file system here")
    try:
        with pytest.raises(OSError):
            (root / "pinodual" / "probe").write_text("x")
        cache = tmp_path / "user-cache"
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env.update(PYTHONPATH=str(root), XDG_CACHE_HOME=str(cache))
        code = ("import numpy as np, pinodual.control._kernels as k; "
                "print(k.__file__); print(k.all_finite(np.zeros(3)))")
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                                 capture_output=True,
                                 text=True, check=True).stdout.split()
            assert out == [str(root / "pinodual" / "control" / "_kernels.py"), "True"]
        cached = sorted(p.name for p in cache.rglob("*.nbi"))
        assert any(name.startswith("_kernels.all_finite") for name in cached)
        assert not list((root / "pinodual").rglob("*.nbi"))
    finally:
        if cleanup is not None:
            cleanup()


def test_siciliano_level_inside_the_span_above_is_not_amplified(arm, rng):
    """12 + 2 rows fill the 14 joints, so the posture below adds nothing: its projected rows
    are rounding noise, which must be recognised as dependent rather than inverted."""
    T23, T12 = arm.relative_placement(arm.q0), arm.absolute_placement(arm.q0)
    for _ in range(5):
        q = arm.q0 + rng.uniform(-0.3, 0.3, 14)

        def levels():
            return [RelativePoseTask(arm, T23, FixedGain(1.0)),
                    FramePoseTask(arm, T12, FixedGain(1.0)),
                    JointTask(arm, [0, 8], [0.1, 0.2], FixedGain(1.0)),
                    PostureTask(arm, arm.q0 + 0.2, FixedGain(1.0))]

        fast = TaskStack(levels(), "siciliano")
        v, v_ref = fast.velocity(q, 0.0, 0.01), TaskStack(levels(), "siciliano",
                                                          solver="svd").velocity(q, 0.0, 0.01)
        assert fast.fallbacks == 0
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-12 * (1 + np.abs(v_ref).max()))


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
@pytest.mark.parametrize("damping", [0.0, 1e-3])
def test_levels_below_a_full_rank_stack_add_nothing(arm, projection, damping):
    """Once the levels above span all 14 joints (12 pose rows and a 2-joint task), N = 0:
    the levels below change nothing, in the compiled step as in the SVD path, and their
    errors and commands are still computed (their gains advance)."""
    T23, T12 = arm.relative_placement(arm.q0), arm.absolute_placement(arm.q0)
    rng = np.random.default_rng(7)

    def levels(extra):
        top = [RelativePoseTask(arm, T23, FixedGain(1.0)), FramePoseTask(arm, T12, FixedGain(1.0)),
               JointTask(arm, [0, 8], [0.1, 0.2], FixedGain(1.0))]
        below = [PostureTask(arm, arm.q0 + 0.2, FixedGain(1.0)),
                 [JointTask(arm, [3], [0.5], FixedGain(2.0), name="w1", weight=2.0),
                  PostureTask(arm, arm.q0, FixedGain(0.3), name="w2", weight=0.5)]]
        return top + (below if extra else [])

    for _ in range(5):
        q = arm.q0 + rng.uniform(-0.3, 0.3, 14)
        full = TaskStack(levels(True), projection, damping=damping)
        top = TaskStack(levels(False), projection, damping=damping)
        svd = TaskStack(levels(True), projection, damping=damping, solver="svd")
        v, v_top, v_svd = (s.velocity(q, 0.0, 0.01) for s in (full, top, svd))
        assert full.fallbacks == 0
        np.testing.assert_array_equal(v, v_top)
        if not (damping and projection == "siciliano"):
            # (damped Siciliano-Slotine: the two solvers' rank decisions on the 2-joint
            # level differ, as they did before levels below a full stack were skipped)
            np.testing.assert_allclose(v, v_svd, rtol=0,
                                       atol=1e-12 * (1 + np.abs(v_svd).max()))
        # the posture's error is computed although its level adds nothing
        np.testing.assert_allclose(full.errors[3], arm.q0 + 0.2 - q, rtol=0, atol=1e-15)


def _one_call_levels(arm, q_star):
    """NI-PID on the relative pose, fixed gains on a moving frame pose, a weighted level."""
    T23, T12 = arm.relative_placement(q_star), arm.absolute_placement(q_star)
    return [RelativePoseTask(arm, T23, NIPID(6, 5.0, 1.0, 1.0, 1.0, seed=0,
                                             inputs="time-scaled", u_max=0.5)),
            FramePoseTask(arm, SinusoidalPose(T12, (0.05, 0.0, 0.02), 0.3), FixedGain(0.7)),
            [JointTask(arm, [3], [0.5], NIPID(1, 2.0, 0.5, 0.5, 0.5, seed=2), name="j",
                       weight=2.0),
             PostureTask(arm, q_star, FixedGain(0.3), name="p", weight=0.5)]]


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
@pytest.mark.parametrize("damping", [0.0, 1e-3])
def test_one_call_step_equals_the_step_through_the_state(arm, rng, projection, damping):
    """velocity(q) in one compiled call (planned_step: the stack's own state and workspace
    read at the addresses in its plan) gives the bits of velocity_at on the state updated
    at q, step after step: qdot, errors, commands, placements, Jacobians, NI-PID states."""
    from pinodual.control.plan import HDR

    q_star = arm.q0 + rng.uniform(-0.3, 0.3, 14)
    one = TaskStack(_one_call_levels(arm, q_star), projection, damping)
    ref = TaskStack(_one_call_levels(arm, q_star), projection, damping)
    assert one._fused_state is one.state and one._plan[HDR.s_ready] == 1
    q, t, dt = arm.q0.copy(), 0.0, 0.01
    for _ in range(60):
        v = one.velocity(q, t, dt)
        v_ref = ref.velocity_at(ref.state.update(q), t, dt)
        np.testing.assert_array_equal(v, v_ref)
        for a, b in zip(one.errors + one.commands, ref.errors + ref.commands, strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(one.state.q, q)
        np.testing.assert_array_equal(one.state.H, ref.state.H)
        np.testing.assert_array_equal(one.state.J, ref.state.J)
        for ta, tb in zip(one.tasks, ref.tasks, strict=True):
            if isinstance(ta.gain, NIPID):
                np.testing.assert_array_equal(ta.gain._S, tb.gain._S)
                np.testing.assert_array_equal(ta.gain._P, tb.gain._P)
        q, t = q + v * dt, t + dt
    assert one.fallbacks == ref.fallbacks


def test_one_call_step_reads_the_current_damping_and_state(arm, rng):
    """The damping is read at every step, and a state put in place of the stack's own is
    updated at q (not the arrays whose addresses the plan holds)."""
    q_star = arm.q0 + rng.uniform(-0.3, 0.3, 14)
    stack = TaskStack(_tasks(arm, q_star, 3))
    damped = TaskStack(_tasks(arm, q_star, 3), damping=0.05)
    stack.damping = 0.05
    q = arm.q0 + rng.uniform(-0.2, 0.2, 14)
    np.testing.assert_array_equal(stack.velocity(q, 0.1, 0.01), damped.velocity(q, 0.1, 0.01))
    own = stack.state
    stack.state = KinematicState(arm.model, stack.frames)
    q2 = q + 0.01
    np.testing.assert_array_equal(stack.velocity(q2, 0.2, 0.01), damped.velocity(q2, 0.2, 0.01))
    np.testing.assert_array_equal(stack.state.q, q2)
    np.testing.assert_array_equal(own.q, q)  # the planned state was left alone


def test_planned_step_refuses_plans_without_a_state_and_bad_q(arm):
    from pinodual import Task
    from pinodual.control import _kernels as K
    from pinodual.control.plan import HDR, HEADER, STEP

    stack = TaskStack(_tasks(arm, arm.q0, 2))
    q = arm.q0 + 0.1
    pin.computeJointJacobians(arm.model, stack.state._data, q)
    plan = stack._plan.copy()
    plan[HDR.s_ready] = 0
    assert K.planned_step(q, plan, 0.0, 0.01, 0.0) == STEP.bad_plan
    assert K.planned_step(q, plan[:HEADER - 1], 0.0, 0.01, 0.0) == STEP.bad_plan
    state_q = stack.state.q.copy()
    assert K.planned_step(q[:7].copy(), stack._plan, 0.0, 0.01, 0.0) == STEP.bad_q
    q_nan = q.copy()
    q_nan[3] = np.nan
    assert K.planned_step(q_nan, stack._plan, 0.0, 0.01, 0.0) == STEP.bad_q
    np.testing.assert_array_equal(stack.state.q, state_q)  # nothing changed
    assert K.planned_step(q, stack._plan, 0.0, 0.01, 0.0) == 2
    np.testing.assert_array_equal(stack.state.q, q)

    class Plain(Task):  # a user task: the stack steps it through velocity_at
        def __init__(self, arm):
            super().__init__(arm, "plain", 3, FixedGain(1.0), frames=(arm.frames[2],))

        def error(self, state, t):
            return -state.homogeneous(arm.frames[2])[:3, 3]

        def jacobian(self, state, t):
            return state.jacobian(arm.frames[2])[:3]

    user = TaskStack([_tasks(arm, arm.q0, 1)[0], Plain(arm)])
    # a user task: two compiled calls (planned_frames, planned_terms) around its terms
    assert user._fused_state is None and user._split_state is user.state
    assert np.all(np.isfinite(user.velocity(q, 0.0, 0.01)))
    assert K.planned_frames(q_nan, user._plan, 0.0) == STEP.bad_q
    assert K.planned_terms(plan, 0.0, 0.01, 0.0) == STEP.bad_plan


class _UserPosition(Task):
    """World position of one frame in plain numpy on the public task interface."""

    def __init__(self, arm, frame, target, gain):
        super().__init__(arm, "user", 3, gain, frames=(frame,))
        self.frame, self.p = frame, np.asarray(target, dtype=float)

    def error(self, state, t):
        return self.p - state.homogeneous(self.frame)[:3, 3]

    def jacobian(self, state, t):
        return state.jacobian(self.frame)[:3]


@pytest.mark.parametrize("projection", ["paper", "siciliano"])
@pytest.mark.parametrize("damping", [0.0, 1e-3])
def test_two_call_step_equals_the_step_through_the_state(arm, rng, projection, damping):
    """With a user task, velocity(q) runs two compiled calls around its terms: the bits of
    velocity_at on the state updated at q, step after step."""
    q_star = arm.q0 + rng.uniform(-0.3, 0.3, 14)

    def levels():
        out = _one_call_levels(arm, q_star)
        target = arm.state(q_star, [arm.frames[3]]).homogeneous(arm.frames[3])[:3, 3]
        out.insert(1, _UserPosition(arm, arm.frames[3], target,
                                    NIPID(3, 2.0, 0.5, 0.5, 0.5, seed=4)))
        return out

    two = TaskStack(levels(), projection, damping)
    ref = TaskStack(levels(), projection, damping)
    assert two._split_state is two.state and two._fused_state is None
    q, t, dt = arm.q0.copy(), 0.0, 0.01
    for _ in range(60):
        v = two.velocity(q, t, dt)
        v_ref = ref.velocity_at(ref.state.update(q), t, dt)
        np.testing.assert_array_equal(v, v_ref)
        for a, b in zip(two.errors + two.commands, ref.errors + ref.commands, strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(two.state.H, ref.state.H)
        np.testing.assert_array_equal(two.state.J, ref.state.J)
        q, t = q + v * dt, t + dt
    with pytest.raises(DimensionError, match="finite"):
        two.velocity(np.full(14, np.nan), t, dt)
    np.testing.assert_array_equal(two.state.q, ref.state.q)  # left as it was
