import math

import numpy as np
import pytest
from reference import BAXTER_ROWS, dh_frames

from pinodual import DHJoint, DHTable, DHTableError, PinodualError, baxter_table
from pinodual.models.dh import MAX_JOINTS


def test_baxter_table_is_table1_as_printed():
    t = baxter_table()
    assert t.n == 7
    for j, (a, alpha, d, off) in zip(t.joints, BAXTER_ROWS, strict=True):
        assert (j.a, j.alpha, j.d, j.theta_offset) == (a, alpha, d, off)


def test_forward_matches_reference(rng):
    t = baxter_table()
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 7)
        for A, B in zip(t.forward(q), dh_frames(BAXTER_ROWS, q), strict=True):
            np.testing.assert_allclose(A, B, atol=1e-14)


def test_toml_round_trip(tmp_path):
    t = baxter_table()
    p = tmp_path / "b.toml"
    p.write_text(t.to_toml())
    assert DHTable.from_toml(p) == t


def test_joint_without_limits_gets_minus_pi_pi():
    t = DHTable.from_toml_string("[[joints]]\na = 0.1\nalpha = 0.0\nd = 0.2\n")
    assert t.joints[0].lower == -math.pi and t.joints[0].upper == math.pi
    assert t.name == "arm"


def _row(**kw):
    base = {"a": 0.1, "alpha": 0.0, "d": 0.2}
    base.update(kw)
    return base


@pytest.mark.parametrize(
    ("data", "fragment", "joint"),
    [
        ({}, "missing key 'joints'", None),
        ({"joints": []}, "no joints", None),
        ({"joints": [_row() for _ in range(MAX_JOINTS + 1)]}, "at most 64", None),
        ({"joints": [_row(), {"a": 0.1, "alpha": 0.0}]}, "missing key 'd'", 1),
        ({"joints": [_row(b=1.0)]}, "unknown key(s) 'b'", 0),
        ({"joints": [_row()], "extra": 1}, "unknown key(s) 'extra'", None),
        ({"joints": [_row(a="x")]}, "'a' must be a number", 0),
        ({"joints": [_row(a=True)]}, "'a' must be a number", 0),
        ({"joints": [_row(d=float("nan"))]}, "'d' must be finite", 0),
        ({"joints": [_row(alpha=float("inf"))]}, "'alpha' must be finite", 0),
        ({"joints": [_row(lower=1.0, upper=0.5)]}, "must be below upper", 0),
        ({"joints": [_row(lower=1.0, upper=1.0)]}, "must be below upper", 0),
        ({"joints": [_row(lower=1.0)]}, "both 'lower' and 'upper'", 0),
        ({"joints": [_row(), _row(velocity=-1.0)]}, "'velocity' must be finite and positive", 1),
        ({"joints": 3}, "array of tables", None),
        ({"name": 3, "joints": [_row()]}, "'name' must be", None),
    ],
)
def test_validation_names_file_joint_and_problem(data, fragment, joint):
    with pytest.raises(DHTableError) as info:
        DHTable.from_dict(data, source="table.toml")
    err = info.value
    assert isinstance(err, PinodualError)
    assert fragment in str(err)
    assert str(err).startswith("table.toml")
    assert err.joint == joint
    if joint is not None:
        assert f"joint {joint}" in str(err)


def test_file_errors(tmp_path):
    with pytest.raises(DHTableError, match="file not found"):
        DHTable.from_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[joints]\na=")
    with pytest.raises(DHTableError, match="invalid TOML"):
        DHTable.from_toml(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(DHTableError, match="not UTF-8"):
        DHTable.from_toml(binary)
    with pytest.raises(DHTableError, match="directory"):
        DHTable.from_toml(tmp_path)


def test_joint_constructor_validates():
    with pytest.raises(DHTableError):
        DHJoint(0.1, 0.0, float("nan"))
    with pytest.raises(DHTableError):
        DHTable(())
