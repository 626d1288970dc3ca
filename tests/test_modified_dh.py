"""Modified (Craig) DH: the table, the generated URDF, a Franka Panda against example-robot-data.

References are the textbook products in ``reference.py`` (``mdh_frames``) and
example-robot-data's ``panda.urdf`` loaded by Pinocchio directly.
"""

import math
import re

import numpy as np
import pinocchio as pin
import pytest
from cli_util import cli
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import (
    PANDA_FLANGE,
    PANDA_MDH_ROWS,
    base,
    dh_frames,
    mdh_frames,
    mdh_geometric_jacobian,
    rot_x,
    rot_z,
    trans,
)

from pinodual import DHJoint, DHTable, DHTableError, dual_arm_urdf, single_arm_urdf
from pinodual.models.dh import (
    CONVENTIONS,
    Flange,
    ModifiedDHJoint,
    dh_transform,
    mdh_transform,
    panda_table,
)
from pinodual.models.loading import load_model_from_string, package_dirs

TOL_POSITION = 1e-6  # [m]
TOL_ROTATION = 1e-6  # [rad]
PANDA_CONFIGURATIONS = 200


# --- the two link transforms -------------------------------------------------------
def test_link_transforms_are_the_textbook_products(rng):
    for _ in range(50):
        a, d = rng.uniform(-1, 1, 2)
        alpha, theta = rng.uniform(-np.pi, np.pi, 2)
        craig = rot_x(alpha) @ trans(a, 0, 0) @ rot_z(theta) @ trans(0, 0, d)
        spong = rot_z(theta) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)
        np.testing.assert_allclose(mdh_transform(a, alpha, d, theta), craig, atol=1e-15)
        np.testing.assert_allclose(dh_transform(a, alpha, d, theta), spong, atol=1e-15)
        np.testing.assert_allclose(ModifiedDHJoint(a, alpha, d, 0.3).transform(theta),
                                   mdh_transform(a, alpha, d, theta + 0.3), atol=0)


def test_conventions_are_distinct_classes():
    std, mod = DHJoint(0.1, 0.5, 0.2), ModifiedDHJoint(0.1, 0.5, 0.2)
    assert (std.convention, mod.convention) == ("standard", "modified")
    assert std != mod
    assert not np.allclose(std.transform(0.7), mod.transform(0.7))
    assert DHTable((std,)) != DHTable((mod,))
    assert DHTable((mod,)).convention == "modified"
    assert DHTable((std,)).convention == "standard"


def test_modified_forward_matches_reference(rng):
    t = panda_table()
    for _ in range(20):
        q = rng.uniform(t.lower, t.upper)
        ref = mdh_frames(PANDA_MDH_ROWS, q, flange=PANDA_FLANGE)
        for A, B in zip(t.forward(q), ref[:-1], strict=True):
            np.testing.assert_allclose(A, B, atol=1e-14)
        np.testing.assert_allclose(t.end_effector(q), ref[-1], atol=1e-14)


# --- the Panda against example-robot-data ------------------------------------------
@pytest.fixture(scope="module")
def panda_models():
    """(example-robot-data's Panda without fingers, the generated Panda, the table)."""
    path = next(
        d / "example-robot-data" / "robots" / "panda_description" / "urdf" / "panda.urdf"
        for d in package_dirs()
        if (d / "example-robot-data" / "robots" / "panda_description").is_dir()
    )
    full = pin.buildModelFromUrdf(str(path))
    fingers = [full.getJointId(f"panda_finger_joint{k}") for k in (1, 2)]
    erd = pin.buildReducedModel(full, fingers, pin.neutral(full))
    table = panda_table()
    gen = load_model_from_string(single_arm_urdf(table), source="<panda>")
    return erd, gen, table


def _pose_in_base(model, data, base_frame, frame):
    return data.oMf[model.getFrameId(base_frame)].actInv(data.oMf[model.getFrameId(frame)])


def _panda_differences(panda_models, q):
    """Worst position [m] and rotation [rad] difference over link1..7 and the flange."""
    erd, gen, _ = panda_models
    de, dg = erd.createData(), gen.createData()
    pin.framesForwardKinematics(erd, de, q)
    pin.framesForwardKinematics(gen, dg, q)
    worst_p = worst_r = 0.0
    pairs = [(f"panda_link{i}", f"a_link{i}") for i in range(1, 8)] + [("panda_link8", "a_ee")]
    for erd_frame, gen_frame in pairs:
        A = _pose_in_base(erd, de, "panda_link0", erd_frame)
        B = _pose_in_base(gen, dg, "a_base", gen_frame)
        diff = A.actInv(B)
        worst_p = max(worst_p, float(np.linalg.norm(diff.translation)))
        worst_r = max(worst_r, float(np.linalg.norm(pin.log3(diff.rotation))))
    return worst_p, worst_r


def test_panda_table_is_franka_table_as_printed():
    t = panda_table()
    assert (t.name, t.convention, t.n) == ("panda", "modified", 7)
    for j, (a, alpha, d, off) in zip(t.joints, PANDA_MDH_ROWS, strict=True):
        assert isinstance(j, ModifiedDHJoint)
        assert (j.a, j.alpha, j.d, j.theta_offset) == (a, alpha, d, off)
    f = t.flange
    assert f is not None and (f.a, f.alpha, f.d, f.theta) == PANDA_FLANGE


def test_panda_joints_and_limits_match_example_robot_data(panda_models):
    erd, gen, table = panda_models
    assert list(erd.names)[1:] == [f"panda_joint{i}" for i in range(1, 8)]
    assert list(gen.names)[1:] == [f"a_joint{i}" for i in range(1, 8)]
    np.testing.assert_array_equal(gen.lowerPositionLimit, erd.lowerPositionLimit)
    np.testing.assert_array_equal(gen.upperPositionLimit, erd.upperPositionLimit)
    np.testing.assert_array_equal(gen.velocityLimit, erd.velocityLimit)
    np.testing.assert_array_equal(gen.effortLimit, erd.effortLimit)
    np.testing.assert_array_equal(table.lower, erd.lowerPositionLimit)


def test_panda_flange_matches_example_robot_data(panda_models, rng):
    """>= 50 random configurations within limits: same q, same pose, every link and the flange."""
    _, _, table = panda_models
    worst_p = worst_r = 0.0
    for _ in range(PANDA_CONFIGURATIONS):
        q = rng.uniform(table.lower, table.upper)
        p, r = _panda_differences(panda_models, q)
        worst_p, worst_r = max(worst_p, p), max(worst_r, r)
    assert worst_p < TOL_POSITION, worst_p
    assert worst_r < TOL_ROTATION, worst_r


def test_panda_zero_configuration_and_joint_axes_agree(panda_models):
    """q = 0 and each joint alone at its limits give the same pose: no sign or offset error."""
    erd, gen, table = panda_models
    configurations = [np.zeros(7)]
    for i in range(7):
        for value in (table.lower[i], table.upper[i], 1.0):
            q = np.zeros(7)
            q[i] = value
            configurations.append(q)
    de, dg = erd.createData(), gen.createData()
    for q in configurations:
        p, r = _panda_differences(panda_models, q)
        assert p < TOL_POSITION and r < TOL_ROTATION, (q, p, r)
        pin.forwardKinematics(erd, de, q)
        pin.forwardKinematics(gen, dg, q)
        for i in range(1, 8):
            ze = de.oMi[erd.getJointId(f"panda_joint{i}")]
            zg = dg.oMi[gen.getJointId(f"a_joint{i}")]
            np.testing.assert_allclose(zg.rotation[:, 2], ze.rotation[:, 2], atol=1e-12)
            np.testing.assert_allclose(zg.translation, ze.translation, atol=1e-12)
    # the flange at q = 0, from Franka's table by hand: 0.088 m forward, 0.926 m up, z down
    dg = gen.createData()
    pin.framesForwardKinematics(gen, dg, np.zeros(7))
    ee = _pose_in_base(gen, dg, "a_base", "a_ee")
    np.testing.assert_allclose(ee.translation, [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107],
                               atol=1e-12)
    np.testing.assert_allclose(ee.rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


# --- generated URDF against the textbook formula -----------------------------------
_joint = st.tuples(
    st.floats(-1.0, 1.0), st.floats(-np.pi, np.pi), st.floats(-1.0, 1.0), st.floats(-np.pi, np.pi)
)
_flange = st.none() | _joint


@settings(max_examples=60, deadline=None, derandomize=True)
@given(rows=st.lists(_joint, min_size=1, max_size=10), flange=_flange,
       seed=st.integers(0, 2**31))
def test_random_modified_tables_in_pinocchio_match_reference(rows, flange, seed):
    table = DHTable(
        tuple(ModifiedDHJoint(a, al, d, off) for a, al, d, off in rows),
        name="rand",
        flange=None if flange is None else Flange(*flange),
    )
    model = load_model_from_string(single_arm_urdf(table))
    data = model.createData()
    assert model.nq == len(rows)
    rng = np.random.default_rng(seed)
    for q in (np.zeros(len(rows)), rng.uniform(-np.pi, np.pi, len(rows))):
        pin.framesForwardKinematics(model, data, q)
        ref = mdh_frames(rows, q, flange=flange)
        ee = ref[-1]
        np.testing.assert_allclose(data.oMf[model.getFrameId("a_ee")].homogeneous, ee,
                                   atol=1e-10)
        # link i is DH frame i; joint i sits there and turns about its z axis
        for i in range(1, len(rows) + 1):
            np.testing.assert_allclose(
                data.oMf[model.getFrameId(f"a_link{i}")].homogeneous, ref[i], atol=1e-10
            )
            oMi = data.oMi[model.getJointId(f"a_joint{i}")]
            np.testing.assert_allclose(oMi.homogeneous, ref[i], atol=1e-10)


@pytest.mark.parametrize(
    ("a_off", "a_rpy", "b_off", "b_rpy"),
    [((0, 0, 0), (0, 0, 0), (0, 0.5, 0), (0, 0, 0)),
     ((0.1, -0.2, 0.3), (0.3, -0.4, 0.785), (0.05, 0.6, -0.1), (-0.5, 0.2, -0.785))],
)
def test_dual_panda_fk_and_jacobian_match_reference(rng, a_off, a_rpy, b_off, b_rpy):
    table = panda_table()
    model = load_model_from_string(
        dual_arm_urdf(table, offset=b_off, rpy=b_rpy, a_offset=a_off, a_rpy=a_rpy))
    data = model.createData()
    TA, TB = base(a_off, a_rpy), base(b_off, b_rpy)
    for _ in range(30):
        q = np.concatenate([rng.uniform(table.lower, table.upper) for _ in range(2)])
        for prefix, Tb, cols in (("a_", TA, slice(0, 7)), ("b_", TB, slice(7, 14))):
            fid = model.getFrameId(f"{prefix}ee")
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            pin.framesForwardKinematics(model, data, q)
            ref = mdh_frames(PANDA_MDH_ROWS, q[cols], Tb, PANDA_FLANGE)
            np.testing.assert_allclose(data.oMf[fid].homogeneous, ref[-1], atol=1e-10)
            np.testing.assert_allclose(
                J[:, cols], mdh_geometric_jacobian(PANDA_MDH_ROWS, q[cols], Tb, PANDA_FLANGE),
                atol=1e-9,
            )


def test_standard_table_with_flange(rng):
    rows = [(0.1, 0.4, 0.2, 0.1), (0.3, -1.0, 0.0, 0.0), (0.0, 0.7, -0.2, 0.5)]
    flange = (0.05, 0.3, 0.12, -0.4)
    table = DHTable(tuple(DHJoint(*r) for r in rows), flange=Flange(*flange))
    model = load_model_from_string(single_arm_urdf(table))
    data = model.createData()
    a, alpha, d, th = flange
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 3)
        pin.framesForwardKinematics(model, data, q)
        ref = dh_frames(rows, q)[-1] @ rot_z(th) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)
        np.testing.assert_allclose(data.oMf[model.getFrameId("a_ee")].homogeneous, ref,
                                   atol=1e-12)
        np.testing.assert_allclose(table.end_effector(q), ref, atol=1e-14)


# --- TOML ---------------------------------------------------------------------------
def test_convention_round_trips_through_toml(tmp_path):
    t = panda_table()
    text = t.to_toml()
    assert 'convention = "modified"' in text and "[flange]" in text
    path = tmp_path / "p.toml"
    path.write_text(text)
    back = DHTable.from_toml(path)
    assert back == t and back.convention == "modified"
    assert all(isinstance(j, ModifiedDHJoint) for j in back.joints)
    assert DHTable.from_toml_string(back.to_toml()) == t


def test_standard_is_the_default_and_written_as_before():
    rows = "[[joints]]\na = 0.1\nalpha = 0.0\nd = 0.2\n"
    implicit = DHTable.from_toml_string(rows)
    explicit = DHTable.from_toml_string('convention = "standard"\n' + rows)
    assert implicit == explicit and implicit.convention == "standard"
    assert isinstance(implicit.joints[0], DHJoint)
    assert "convention" not in implicit.to_toml()
    modified = DHTable.from_toml_string('convention = "modified"\n' + rows)
    assert modified != implicit and isinstance(modified.joints[0], ModifiedDHJoint)


def test_flange_keys_default_to_zero():
    t = DHTable.from_toml_string("[flange]\nd = 0.1\n[[joints]]\na = 0.0\nalpha = 0.0\nd = 0.2\n")
    assert t.flange == Flange(0.0, 0.0, 0.1, 0.0)
    assert DHTable.from_toml_string(t.to_toml()) == t


_ROWS = [{"a": 0.1, "alpha": 0.0, "d": 0.2}]


@pytest.mark.parametrize("convention",
                         ["craig", "Modified", "proximal", "", 3, True, ["modified"]])
def test_unknown_convention_is_refused_naming_the_valid_ones(convention):
    with pytest.raises(DHTableError) as info:
        DHTable.from_dict({"convention": convention, "joints": _ROWS}, source="arm.toml")
    msg = str(info.value)
    assert msg.startswith("arm.toml: unknown convention ")
    assert "valid conventions are 'standard', 'modified'" in msg
    assert info.value.joint is None and "\n" not in msg
    assert CONVENTIONS == ("standard", "modified")


@pytest.mark.parametrize(
    ("flange", "fragment"),
    [
        ({"b": 1.0}, "flange: unknown key(s) 'b'; valid keys are a, alpha, d, theta"),
        ({"d": "x"}, "flange: 'd' must be a number"),
        ({"d": True}, "flange: 'd' must be a number"),
        ({"alpha": float("nan")}, "flange: 'alpha' must be finite"),
        (0.107, "'flange' must be a table"),
    ],
)
def test_bad_flange_is_refused(flange, fragment):
    with pytest.raises(DHTableError) as info:
        DHTable.from_dict({"convention": "modified", "flange": flange, "joints": _ROWS},
                          source="arm.toml")
    assert str(info.value).startswith("arm.toml: ") and fragment in str(info.value)


def test_modified_joint_errors_name_file_and_joint():
    rows = [*_ROWS, {"a": 0.1, "alpha": 0.0, "d": math.inf}]
    with pytest.raises(DHTableError) as info:
        DHTable.from_dict({"convention": "modified", "joints": rows}, source="arm.toml")
    assert str(info.value) == "arm.toml: joint 1: 'd' must be finite, got inf"


def test_one_convention_per_table():
    with pytest.raises(DHTableError, match=r"joint 1: joint is standard DH but joint 0 is "
                                           r"modified DH; a table has one convention"):
        DHTable((ModifiedDHJoint(0.0, 0.0, 0.1), DHJoint(0.0, 0.0, 0.1)))
    with pytest.raises(DHTableError, match="joint 0: expected a DHJoint or ModifiedDHJoint"):
        DHTable(((0.0, 0.0, 0.1),))  # type: ignore[arg-type]
    with pytest.raises(DHTableError, match="'flange' must be a Flange"):
        DHTable((DHJoint(0.0, 0.0, 0.1),), flange=(0.0, 0.0, 0.1, 0.0))  # type: ignore[arg-type]


# --- the command line and the documentation -----------------------------------------
def test_pinodual_urdf_reads_a_modified_table(tmp_path):
    dh = tmp_path / "panda.toml"
    dh.write_text(panda_table().to_toml())
    out = tmp_path / "panda.urdf"
    status, _, err = cli("urdf", "--dh", str(dh), "--single", "--out", str(out))
    assert status == 0, err
    assert out.read_bytes() == single_arm_urdf(panda_table())


def test_dh_md_python_blocks_run(root, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", (root / "docs" / "dh.md").read_text(), re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "docs/dh.md", "exec"), {"__name__": "__doc_example__"})
