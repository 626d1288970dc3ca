"""The relative Jacobian (eqs. 2-3) and task errors (eqs. 10-11), checked independently."""

import numpy as np
import pinocchio as pin
import pytest
from reference import BAXTER_ROWS, axis_angle, base, dh_geometric_jacobian, so3_log

from pinodual import DualArm
from pinodual.control import orientation_error

BASES = {
    "paper": dict(offset=(0, 0.5, 0), rpy=(0, 0, 0), a_offset=(0, 0, 0), a_rpy=(0, 0, 0)),
    "rotated": dict(offset=(0.2, -0.6, 0.15), rpy=(0.4, -0.7, 2.3),
                    a_offset=(-0.1, 0.3, 0.05), a_rpy=(-0.9, 0.5, -0.785)),
    "baxter45": dict(offset=(0.0, -0.26, 0.0), rpy=(0, 0, -0.785398),
                     a_offset=(0, 0.26, 0), a_rpy=(0, 0, 0.785398)),
}


@pytest.fixture(scope="module", params=sorted(BASES))
def arm(request):
    return DualArm.baxter(**BASES[request.param]), BASES[request.param]


def _T23(arm, q):
    return arm.relative_placement(q)


def test_relative_jacobian_matches_finite_differences(arm, rng):
    arm, _ = arm
    h = 1e-6
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 14)
        qd = rng.standard_normal(14)
        qp = pin.integrate(arm.model, q, h * qd)
        qm = pin.integrate(arm.model, q, -h * qd)
        Tp, Tm = _T23(arm, qp), _T23(arm, qm)
        v_fd = (Tp.translation - Tm.translation) / (2 * h)
        w_fd = so3_log(Tp.rotation @ Tm.rotation.T) / (2 * h)
        twist = arm.relative_jacobian(q) @ qd
        np.testing.assert_allclose(twist[:3], v_fd, atol=1e-6)
        np.testing.assert_allclose(twist[3:], w_fd, atol=1e-6)


def test_relative_jacobian_equals_local_jacobian_construction(arm, rng):
    """Second construction from Pinocchio alone: body twist of T_23 from the LOCAL Jacobians,
    V_23 = J_3 - Ad(T_32) J_2 (in {3}), then rotated into {2} by R_23."""
    arm, _ = arm
    model = arm.model
    data = model.createData()
    f2, f3 = model.getFrameId("a_ee"), model.getFrameId("b_ee")
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 14)
        J2 = pin.computeFrameJacobian(model, data, q, f2, pin.LOCAL)
        J3 = pin.computeFrameJacobian(model, data, q, f3, pin.LOCAL)
        pin.framesForwardKinematics(model, data, q)
        T23 = data.oMf[f2].actInv(data.oMf[f3])
        body = J3 - T23.inverse().toActionMatrix() @ J2
        R = T23.rotation
        ref = np.vstack((R @ body[:3], R @ body[3:]))
        np.testing.assert_allclose(arm.relative_jacobian(q), ref, atol=1e-9)


def test_arm_jacobians_match_dh_analytic(arm, rng):
    arm, b = arm
    TA = base(b["a_offset"], b["a_rpy"])
    TB = base(b["offset"], b["rpy"])
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 14)
        for J, T, qq in ((arm.jacobian_a(q), TA, q[:7]), (arm.jacobian_b(q), TB, q[7:])):
            ref_world = dh_geometric_jacobian(BAXTER_ROWS, qq, T)
            R = T[:3, :3].T  # world -> base axes
            ref = np.vstack((R @ ref_world[:3], R @ ref_world[3:]))
            np.testing.assert_allclose(J, ref, atol=1e-9)


def test_placements_are_consistent(arm, rng):
    arm, _ = arm
    q = rng.uniform(-np.pi, np.pi, 14)
    T1, T2, T3 = (arm.placement(q, k) for k in (1, 2, 3))
    np.testing.assert_allclose(arm.relative_placement(q).homogeneous,
                               np.linalg.inv(T2.homogeneous) @ T3.homogeneous, atol=1e-12)
    np.testing.assert_allclose(arm.hand_a_placement(q).homogeneous,
                               np.linalg.inv(T1.homogeneous) @ T2.homogeneous, atol=1e-12)
    assert arm.placement(q, "b_base") == arm.placement(q, 4)


def _literal_eq10(R, Rd):
    return 0.5 * sum(np.cross(R[:, i], Rd[:, i]) for i in range(3))


def test_orientation_error_is_sin_theta_k(rng):
    for _ in range(200):
        R = pin.exp3(rng.standard_normal(3))
        k = rng.standard_normal(3)
        k /= np.linalg.norm(k)
        th = rng.uniform(-np.pi, np.pi)
        Rd = axis_angle(k, th) @ R
        e = orientation_error(R, Rd)
        np.testing.assert_allclose(e, np.sin(th) * k, atol=1e-12)
        np.testing.assert_allclose(e, _literal_eq10(R, Rd), atol=1e-12)
        np.testing.assert_allclose(orientation_error(R, R), np.zeros(3), atol=1e-15)


def test_small_step_along_pseudo_inverse_reduces_relative_error(rng):
    arm = DualArm.baxter(offset=(0, 0.5, 0))
    for _ in range(20):
        q = arm.q0 + rng.uniform(-0.3, 0.3, 14)
        T = arm.relative_placement(q)
        target = pin.SE3(pin.exp3(rng.uniform(-0.2, 0.2, 3)) @ T.rotation,
                         T.translation + rng.uniform(-0.05, 0.05, 3))

        def err(qq, target=target):
            Tq = arm.relative_placement(qq)
            return np.concatenate([target.translation - Tq.translation,
                                   orientation_error(Tq.rotation, target.rotation)])

        e0 = err(q)
        qd = np.linalg.pinv(arm.relative_jacobian(q)) @ e0
        q1 = pin.integrate(arm.model, q, 0.05 * qd)
        assert np.linalg.norm(err(q1)) < np.linalg.norm(e0)


def test_q0_is_away_from_singularities_and_inside_limits():
    arm = DualArm.baxter(offset=(0, 0.5, 0))
    s = np.linalg.svd(arm.relative_jacobian(arm.q0), compute_uv=False)
    assert s.min() > 0.3
    sa = np.linalg.svd(arm.jacobian_a(arm.q0), compute_uv=False)
    assert sa.min() > 0.1
    assert np.all(arm.q0 > arm.model.lowerPositionLimit)
    assert np.all(arm.q0 < arm.model.upperPositionLimit)
    np.testing.assert_array_equal(arm.q0[:7], arm.q0[7:])


def test_from_urdf_loads_committed_model(root):
    arm = DualArm.from_urdf(root / "urdf" / "dual_baxter.urdf")
    ref = DualArm.baxter(offset=(0, 0.5, 0))  # urdf/dual_baxter.urdf's placement
    q = np.linspace(-1, 1, 14)
    np.testing.assert_allclose(arm.relative_jacobian(q), ref.relative_jacobian(q), atol=1e-14)
    assert arm.nq == 14
