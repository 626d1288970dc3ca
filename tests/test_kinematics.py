"""The kinematics layer: KinematicState's checks and buffers, frame poses and Jacobians, skew."""

import copy

import numpy as np
import pinocchio as pin
import pytest
from reference import so3_log

import pinodual as pd
from pinodual.kinematics.frames import frame_pose, frame_relative_jacobian
from pinodual.kinematics.kernels import frames_into
from pinodual.kinematics.spatial import skew, to_spatial
from pinodual.kinematics.state import KinematicState, StateBuffers

ARM = pd.DualArm.baxter(offset=(0, -0.5, 0))
FRAMES = ["a_base", "a_ee", "b_ee", "b_base", "a_link3"]


def _random_q(rng):
    return rng.uniform(ARM.model.lowerPositionLimit, ARM.model.upperPositionLimit)


@pytest.mark.parametrize(("make", "exc", "names"), [
    (lambda: KinematicState(None, ["a_ee"]), pd.ArgumentTypeError, "model"),
    (lambda: KinematicState("urdf/dual_baxter.urdf", ["a_ee"]), pd.ArgumentTypeError, "model"),
    (lambda: KinematicState(ARM.model, None), pd.ArgumentTypeError, "frames"),
    (lambda: KinematicState(ARM.model, 5), pd.ArgumentTypeError, "frames"),
    (lambda: KinematicState(ARM.model, b"a_ee"), pd.ArgumentTypeError, "frames"),
    (lambda: KinematicState(ARM.model, ["a_ee", 2]), pd.ArgumentTypeError, "frames[1]"),
    (lambda: KinematicState(ARM.model, ["no_such_frame"]), pd.FrameNotFound, "no_such_frame"),
    (lambda: KinematicState(ARM.model, ["a_ee"], "abc"), pd.DimensionError, "q"),
    (lambda: KinematicState(ARM.model, ["a_ee"], np.zeros(7)), pd.DimensionError, "q"),
    (lambda: KinematicState(ARM.model, ["a_ee"], np.full(14, np.nan)), pd.DimensionError, "q"),
    (lambda: KinematicState(ARM.model, ["a_ee"]).update(None), pd.DimensionError, "q"),
])
def test_bad_arguments_raise_one_line_errors_naming_the_argument(make, exc, names):
    with pytest.raises(exc) as info:
        make()
    assert isinstance(info.value, pd.PinodualError)
    message = str(info.value)
    assert "\n" not in message
    assert names in message


def test_a_single_name_and_duplicates_are_accepted():
    assert KinematicState(ARM.model, "a_ee").frames == ("a_ee",)
    assert KinematicState(ARM.model, iter(["b_ee", "a_ee", "b_ee"])).frames == ("b_ee", "a_ee")
    assert KinematicState(ARM.model, []).frames == ()


def test_buffers_are_the_states_own_arrays(rng):
    """The view holds this step's values, in place: what the accessors show, and the same
    objects after an update."""
    q = _random_q(rng)
    state = KinematicState(ARM.model, FRAMES, q)
    b = state.buffers
    assert isinstance(b, StateBuffers)
    assert state.buffers is b
    np.testing.assert_array_equal(b.q, state.q)
    np.testing.assert_array_equal(b.H, state.H)
    np.testing.assert_array_equal(b.J, state.J)
    H_view, J_view = state.frame_arrays("b_ee")
    i = state.index("b_ee")
    assert np.shares_memory(H_view, b.H) and np.shares_memory(J_view, b.J)
    assert b.data is not ARM.data
    assert b.moving
    # a_base hangs on the universe: fixed, marked -1 and never moved
    assert b.frame_meta[state.index("a_base"), 0] == -1
    assert b.frame_meta[i, 0] == ARM.model.frames[ARM.model.getFrameId("b_ee")].parentJoint
    q2 = _random_q(rng)
    state.update(q2)
    assert state.buffers is b
    np.testing.assert_array_equal(b.q, q2)
    np.testing.assert_array_equal(b.H[i], state.homogeneous("b_ee"))
    fixed = KinematicState(ARM.model, ["a_base"])
    assert not fixed.buffers.moving


def test_completing_an_update_through_the_buffers_equals_pinocchio(rng):
    """What a compiled step does with the view (the joint pass on its data, q copied in,
    frames_into) gives Pinocchio's own frame placements and Jacobians, bit for bit."""
    state = KinematicState(ARM.model, FRAMES, _random_q(rng))
    b = state.buffers
    assert b.joint_placements is not None  # Pinocchio's layout is the expected one here
    data = ARM.model.createData()
    for _ in range(5):
        q = _random_q(rng)
        pin.computeJointJacobians(ARM.model, b.data, q)
        b.q[:] = q
        assert frames_into(b.joint_jacobian_T, b.joint_placements, b.frame_meta,
                           b.frame_placements, b.H, b.J)
        pin.computeJointJacobians(ARM.model, data, q)
        for name in FRAMES:
            fid = ARM.model.getFrameId(name)
            H = pin.updateFramePlacement(ARM.model, data, fid).homogeneous
            J = pin.getFrameJacobian(ARM.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_array_equal(state.homogeneous(name), H)
            np.testing.assert_array_equal(state.jacobian(name), J)
        np.testing.assert_array_equal(state.q, q)


def test_homogeneous_and_jacobian_are_read_only_views_of_the_current_step(rng):
    """At two configurations, against Pinocchio's own pass on another Data
    (framesForwardKinematics, then computeJointJacobians and getFrameJacobian in
    LOCAL_WORLD_ALIGNED): the arrays are the same read-only objects at every call and
    after every update, and hold the current step's H_wf and J_f."""
    model, data = ARM.model, ARM.model.createData()
    state = KinematicState(model, FRAMES)
    first = {name: (state.homogeneous(name), state.jacobian(name)) for name in FRAMES}
    kept = {}
    for step in range(2):
        q = _random_q(rng)
        assert state.update(q) is state
        pin.framesForwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)
        for name in FRAMES:
            fid = model.getFrameId(name)
            H, J = state.homogeneous(name), state.jacobian(name)
            assert H is first[name][0] and J is first[name][1]
            H_pair, J_pair = state.frame_arrays(name)
            assert H_pair is H and J_pair is J
            assert H.shape == (4, 4) and J.shape == (6, model.nv)
            for arr in (H, J):
                assert not arr.flags.writeable
                with pytest.raises(ValueError, match="read-only"):
                    arr[0, 0] = 1.0
            np.testing.assert_allclose(H, data.oMf[fid].homogeneous, rtol=0, atol=1e-12)
            np.testing.assert_allclose(
                J, pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED),
                rtol=0, atol=1e-12)
            if step == 1 and state.moves(name):  # the view moved on; the copy did not
                assert not np.array_equal(kept[name], H)
            kept[name] = H.copy()
    with pytest.raises(pd.FrameNotFound, match="a_link5"):
        state.homogeneous("a_link5")
    with pytest.raises(pd.FrameNotFound, match="a_link5"):
        state.jacobian("a_link5")
    with pytest.raises(pd.FrameNotFound, match="a_link5"):
        state.frame_arrays("a_link5")
    twin = copy.deepcopy(state)  # a copy's views are of its own buffers
    np.testing.assert_array_equal(twin.homogeneous("b_ee"), state.homogeneous("b_ee"))
    assert not np.shares_memory(twin.homogeneous("b_ee"), state.buffers.H)
    assert np.shares_memory(twin.jacobian("b_ee"), twin.buffers.J)


@pytest.mark.parametrize(("frame", "reference"), [
    ("b_ee", "a_ee"), ("a_ee", "a_base"), ("a_ee", "a_link3"), ("a_link3", "a_ee"),
    ("b_ee", None), ("a_base", "b_ee"),
])
def test_pose_and_jacobian_of_any_frame_in_any_other(rng, frame, reference):
    """T_rf from Pinocchio's own placements; J_rf against central differences on the
    manifold: d/dt t_rf and w_rf (R_rf(q + h v) R_rf(q - h v)^T), both in r axes."""
    model, data = ARM.model, ARM.model.createData()
    h = 1e-6
    for _ in range(10):
        q = _random_q(rng)
        state = KinematicState(model, [frame] + ([reference] if reference else []), q)
        pin.framesForwardKinematics(model, data, q)
        T_wf = data.oMf[model.getFrameId(frame)]
        T_wr = data.oMf[model.getFrameId(reference)] if reference else pin.SE3.Identity()
        T_rf = frame_pose(state, frame, reference)
        np.testing.assert_allclose(T_rf.homogeneous, (T_wr.inverse() * T_wf).homogeneous,
                                   atol=1e-12)
        v = rng.standard_normal(model.nv)
        moved = [pin.integrate(model, q, s * h * v) for s in (1.0, -1.0)]
        poses = [frame_pose(KinematicState(model, state.frames, qs), frame, reference)
                 for qs in moved]
        twist = frame_relative_jacobian(state, frame, reference) @ v
        np.testing.assert_allclose(twist[:3], (poses[0].translation - poses[1].translation)
                                   / (2 * h), atol=1e-6)
        np.testing.assert_allclose(
            twist[3:], so3_log(poses[0].rotation @ poses[1].rotation.T) / (2 * h), atol=1e-6)


def test_frame_functions_check_the_state():
    with pytest.raises(pd.ArgumentTypeError, match="state must be a KinematicState"):
        frame_pose(ARM.q0, "a_ee")
    with pytest.raises(pd.ArgumentTypeError, match="state must be a KinematicState"):
        frame_relative_jacobian(None, "a_ee", "a_base")
    with pytest.raises(pd.FrameNotFound):
        frame_pose(ARM.state(ARM.q0), "a_link3")


def test_skew_and_the_change_to_a_spatial_twist(rng):
    for _ in range(20):
        v, x, t, w = (rng.standard_normal(3) for _ in range(4))
        np.testing.assert_allclose(skew(v) @ x, np.cross(v, x), atol=1e-15)
        np.testing.assert_array_equal(skew(v), -skew(v).T)
        # the spatial twist of a frame at t moving with [d/dt t; w]: [d/dt t - w x t; w]
        np.testing.assert_allclose(to_spatial(t) @ np.concatenate([x, w]),
                                   np.concatenate([x - np.cross(w, t), w]), atol=1e-14)


def test_old_import_paths_are_the_same_objects():
    import pinodual.control._kernels as control_kernels
    import pinodual.kinematics.kernels as kinematics_kernels
    from pinodual.control.state import KinematicState as OldState
    from pinodual.control.tasks.frame import frame_pose as old_pose
    from pinodual.control.tasks.frame import frame_relative_jacobian as old_jacobian

    assert OldState is KinematicState is pd.KinematicState
    assert old_pose is frame_pose and old_jacobian is frame_relative_jacobian
    for name in ("frame_terms", "frames_into", "copy_finite", "orientation_error_into"):
        assert getattr(control_kernels, name) is getattr(kinematics_kernels, name)
    assert pd.kinematics.state.KinematicState is KinematicState
