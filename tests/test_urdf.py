"""The generated URDF, loaded in Pinocchio, against the DH table computed independently."""

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import BAXTER_ROWS, base, dh_frames, dh_geometric_jacobian

from pinodual import DHJoint, DHTable, baxter_table, dual_arm_urdf, single_arm_urdf
from pinodual.models.loading import load_model_from_string

PLACEMENTS = [
    ((0, 0, 0), (0, 0, 0), (0, 0.5, 0), (0, 0, 0)),
    ((0.1, -0.2, 0.3), (0.3, -0.4, 0.785), (0.05, 0.6, -0.1), (-0.5, 0.2, -0.785)),
]


def _model(**kw):
    model = load_model_from_string(dual_arm_urdf(**kw))
    return model, model.createData()


def test_q_order_is_a_then_b():
    model, _ = _model()
    names = list(model.names)[1:]
    assert names == [f"a_joint{i}" for i in range(1, 8)] + [f"b_joint{i}" for i in range(1, 8)]
    assert [model.joints[j].idx_q for j in range(1, model.njoints)] == list(range(14))


@pytest.mark.parametrize(("a_off", "a_rpy", "b_off", "b_rpy"), PLACEMENTS)
def test_fk_matches_dh_for_both_arms(rng, a_off, a_rpy, b_off, b_rpy):
    model, data = _model(offset=b_off, rpy=b_rpy, a_offset=a_off, a_rpy=a_rpy)
    TA, TB = base(a_off, a_rpy), base(b_off, b_rpy)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 14)
        pin.framesForwardKinematics(model, data, q)
        for prefix, Tb, qq in (("a_", TA, q[:7]), ("b_", TB, q[7:])):
            ref = dh_frames(BAXTER_ROWS, qq, Tb)
            np.testing.assert_allclose(
                data.oMf[model.getFrameId(f"{prefix}base")].homogeneous, ref[0], atol=1e-12
            )
            np.testing.assert_allclose(
                data.oMf[model.getFrameId(f"{prefix}ee")].homogeneous, ref[-1], atol=1e-10
            )
            # every joint sits at its DH frame i-1 and turns about its z axis
            for i in range(1, 8):
                oMi = data.oMi[model.getJointId(f"{prefix}joint{i}")]
                np.testing.assert_allclose(oMi.translation, ref[i - 1][:3, 3], atol=1e-10)
                np.testing.assert_allclose(oMi.rotation[:, 2], ref[i - 1][:3, 2], atol=1e-10)


@pytest.mark.parametrize(("a_off", "a_rpy", "b_off", "b_rpy"), PLACEMENTS)
def test_analytic_jacobian_equals_pinocchio(rng, a_off, a_rpy, b_off, b_rpy):
    """Unit test comparing analytic (DH, z_{i-1} x (p_n - p_{i-1}); z_{i-1}) and Pinocchio
    frame Jacobians (LOCAL_WORLD_ALIGNED) of a_ee and b_ee."""
    model, data = _model(offset=b_off, rpy=b_rpy, a_offset=a_off, a_rpy=a_rpy)
    TA, TB = base(a_off, a_rpy), base(b_off, b_rpy)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 14)
        for prefix, Tb, cols in (("a_", TA, slice(0, 7)), ("b_", TB, slice(7, 14))):
            J = pin.computeFrameJacobian(
                model, data, q, model.getFrameId(f"{prefix}ee"), pin.LOCAL_WORLD_ALIGNED
            )
            ref = dh_geometric_jacobian(BAXTER_ROWS, q[cols], Tb)
            np.testing.assert_allclose(J[:, cols], ref, atol=1e-9)
            other = slice(7, 14) if prefix == "a_" else slice(0, 7)
            assert np.all(J[:, other] == 0.0)


_joint = st.builds(
    lambda a, alpha, d, off: (a, alpha, d, off),
    st.floats(-1.0, 1.0),
    st.floats(-np.pi, np.pi),
    st.floats(-1.0, 1.0),
    st.floats(-np.pi, np.pi),
)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(rows=st.lists(_joint, min_size=1, max_size=10), seed=st.integers(0, 2**31))
def test_random_tables_round_trip(rows, seed):
    table = DHTable(tuple(DHJoint(a, al, d, off) for a, al, d, off in rows), name="rand")
    model = load_model_from_string(single_arm_urdf(table))
    data = model.createData()
    assert model.nq == len(rows)
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, len(rows))
    pin.framesForwardKinematics(model, data, q)
    ref = dh_frames(rows, q)
    np.testing.assert_allclose(data.oMf[model.getFrameId("a_ee")].homogeneous, ref[-1],
                               atol=1e-10)


def test_yourdfpy_reads_same_joints_and_limits(tmp_path):
    path = tmp_path / "m.urdf"
    path.write_bytes(dual_arm_urdf())
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    revolute = [j for j in robot.robot.joints if j.type == "revolute"]
    assert [j.name for j in revolute] == [f"{p}_joint{i}" for p in "ab" for i in range(1, 8)]
    table = baxter_table()
    for k, j in enumerate(revolute):
        dj = table.joints[k % 7]
        assert j.limit.lower == pytest.approx(dj.lower, abs=0)
        assert j.limit.upper == pytest.approx(dj.upper, abs=0)
        assert j.limit.velocity == dj.velocity
        np.testing.assert_array_equal(j.axis, [0, 0, 1])
    names = {link.name for link in robot.robot.links}
    assert {"world", "a_base", "a_ee", "b_ee", "b_base"} <= names


def test_pinocchio_limits_follow_table():
    model, _ = _model()
    t = baxter_table()
    np.testing.assert_array_equal(model.lowerPositionLimit, np.tile(t.lower, 2))
    np.testing.assert_array_equal(model.upperPositionLimit, np.tile(t.upper, 2))


def test_committed_urdf_matches_generator(root):
    committed = (root / "urdf" / "dual_baxter.urdf").read_bytes()
    assert committed == dual_arm_urdf(), "run `pinodual urdf` to regenerate the committed file"


def test_generation_is_deterministic():
    assert dual_arm_urdf() == dual_arm_urdf()
    assert b"<!DOCTYPE" not in dual_arm_urdf()
