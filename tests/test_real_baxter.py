"""The paper's study on the real Baxter (``baxter`` preset) and Table 1 against its URDF."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from pinodual.study.experiments import load_experiment, make_arm, run_experiment
from pinodual.study.reproduce import REAL_EXPERIMENTS, default_experiment_dir, reproduce

ROOT = Path(__file__).resolve().parents[1]
REAL_FRAMES = {1: "left_arm_mount", 2: "left_gripper", 3: "right_gripper", 4: "right_arm_mount"}
DH_REAL = {"constant": "constant_baxter", "sinusoidal": "sinusoidal_baxter"}


def _dh_vs_urdf():
    path = ROOT / "experiments" / "dh_vs_urdf.py"
    spec = importlib.util.spec_from_file_location("dh_vs_urdf", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["dh_vs_urdf"] = module
    spec.loader.exec_module(module)
    return module


def _start_translations(exp):
    """t_23(q0) in {2} and t_12(q0) in {1} [m] of the experiment's robot."""
    arm = make_arm(exp.resolved("fixed"))
    q = arm.q0
    t23 = (arm.placement(q, 2).inverse() * arm.placement(q, 3)).translation
    t12 = (arm.placement(q, 1).inverse() * arm.placement(q, 2)).translation
    return arm, t23, t12


@pytest.mark.parametrize("name", REAL_EXPERIMENTS)
def test_real_files_load_with_the_documented_frames(name):
    exp = load_experiment(default_experiment_dir() / f"{name}.toml")
    assert exp.name == name
    assert exp.data["robot"]["preset"] == "baxter"
    arm = make_arm(exp.resolved("fixed"))
    assert dict(arm.frames) == REAL_FRAMES
    primary, secondary = exp.tasks()
    assert (primary["frame"], primary["reference"]) == ("right_gripper", "left_gripper")
    assert (secondary["frame"], secondary["reference"]) == ("left_gripper", "left_arm_mount")
    # the shipped file and the experiments/ link are the same file
    assert (ROOT / "experiments" / f"{name}.toml").resolve() == \
        (default_experiment_dir() / f"{name}.toml").resolve()


@pytest.mark.parametrize("dh_name", sorted(DH_REAL))
def test_real_targets_are_the_papers_displacements_from_the_start(dh_name):
    """t* - t(q0) is the DH file's t* - t(q0), to the file's 1 mm rounding; sinusoids alike."""
    dh = load_experiment(default_experiment_dir() / f"{dh_name}.toml")
    real = load_experiment(default_experiment_dir() / f"{DH_REAL[dh_name]}.toml")
    _, dh23, dh12 = _start_translations(dh)
    _, r23, r12 = _start_translations(real)
    (dp, ds), (rp, rs) = ([t["target"] for t in e.tasks()] for e in (dh, real))
    np.testing.assert_allclose(np.subtract(rp["translation"], r23),
                               np.subtract(dp["translation"], dh23), atol=1e-3)
    np.testing.assert_allclose(np.subtract(rs["translation"], r12),
                               np.subtract(ds["translation"], dh12), atol=1e-3)
    for d, r in ((dp, rp), (ds, rs)):
        assert r["rotation"] == d["rotation"] == "initial"
        assert r.get("sinusoid") == d.get("sinusoid")
    assert real.data["simulation"] == dh.data["simulation"]


@pytest.mark.parametrize("name", REAL_EXPERIMENTS)
@pytest.mark.parametrize("gains", ["fixed", "nipid", "nipid-scaled"])
def test_short_real_runs_are_finite(name, gains):
    exp = load_experiment(default_experiment_dir() / f"{name}.toml")
    result, cfg = run_experiment(exp, gains, duration=1.0)
    assert cfg["robot"]["preset"] == "baxter"
    assert result.q.shape == (101, 14)
    assert np.isfinite(result.q).all()
    for task in ("R", "k"):
        assert np.isfinite(result.errors[task]).all()
    if gains == "fixed":  # the primary error falls from its 0.2 m start within 1 s
        start, end = (np.linalg.norm(result.errors["R"][i, :3]) for i in (0, -1))
        assert start == pytest.approx(0.2, abs=1e-3)
        assert end < 0.5 * start


@pytest.fixture(scope="module")
def small_comparison():
    return _dh_vs_urdf().compare(samples=60, seed=1)


def test_dh_vs_urdf_raw_error_is_centimetres(small_comparison):
    """Raw: DH frame 0 at left_arm_mount, frame 7 at left_gripper.

    The fit puts DH frame 0 at the s0 joint, 5.7 cm from the mount, and the
    gripper 10.7 cm beyond DH frame 7 along its z axis; with the frames' axes
    aligned the raw error is at least 10.7 - 5.7 = 5 cm and at most their sum
    (16.4 cm) plus the sub-mm residual.
    """
    raw = small_comparison["tips"]["left_gripper"]["raw"]
    assert 45.0 < raw["position_mm"]["median"] < raw["position_mm"]["max"] < 166.0
    assert raw["rotation_deg"]["max"] < 1e-6  # Table 1's frames are the URDF's frames


def test_dh_vs_urdf_fitted_residual_is_the_rounding_of_d(small_comparison):
    """Fitted: below 2 mm (Table 1 rounds d3 by 0.42 mm and d5 by 0.29 mm; they add at
    most 0.71 mm and a fraction more through the fitted base); exact with the URDF's d."""
    for frame, r in small_comparison["tips"].items():
        assert r["fitted"]["position_mm"]["max"] < 2.0, frame
        assert r["fitted"]["position_mm"]["median"] > 0.1, frame  # the rounding shows
        assert r["fitted"]["rotation_deg"]["max"] < 0.01, frame
        assert r["fitted_urdf_d"]["position_mm"]["max"] < 1e-3, frame
    tool = small_comparison["tips"]["left_gripper"]["fitted"]["tool"]["translation_m"]
    assert tool[2] == pytest.approx(0.3872 - 0.28, abs=2e-3)  # d7 = 0.28 is not the gripper


def test_dh_vs_urdf_json_matches_the_script():
    report = json.loads((ROOT / "experiments" / "dh_vs_urdf.json").read_text())
    assert report["samples"] == 1000 and report["seed"] == 0
    fresh = _dh_vs_urdf().compare(samples=1000, seed=0, tips=("left_gripper",))
    for kind in ("raw", "fitted", "fitted_urdf_d"):
        shipped = report["tips"]["left_gripper"][kind]["position_mm"]
        for key in ("median", "max"):
            assert fresh["tips"]["left_gripper"][kind]["position_mm"][key] == \
                pytest.approx(shipped[key], rel=1e-6, abs=1e-9)


def test_reproduce_lists_the_real_baxter_runs(tmp_path):
    out = tmp_path / "results"
    summary = reproduce(out, duration=0.05, seeds=1, animate=False)
    for name in REAL_EXPERIMENTS:
        for gains in ("fixed", "nipid", "nipid-scaled"):
            run = f"{name}-{gains}"
            assert run in summary["runs"]
            metrics = json.loads((out / run / "metrics.json").read_text())
            assert metrics["config"]["robot"]["preset"] == "baxter"
            assert f"| {run} |" in (out / "summary.md").read_text()
        assert (out / f"compare-{name}.png").is_file()
        for gains in ("nipid", "nipid-scaled"):
            assert summary["seed_study"][f"{name}-{gains}"]["runs"] == 1
    for run in ("constant-fixed", "sinusoidal-nipid-scaled"):  # DH runs keep their names
        assert json.loads((out / run / "metrics.json").read_text()
                          )["config"]["robot"]["preset"] == "baxter-dh"


def test_reproduce_without_real_files_runs_the_dh_study_only(tmp_path):
    folder = tmp_path / "exp"
    folder.mkdir()
    for name in ("constant", "sinusoidal"):
        (folder / f"{name}.toml").write_text(
            (default_experiment_dir() / f"{name}.toml").read_text())
    summary = reproduce(tmp_path / "out", folder, duration=0.05, seeds=1, animate=False,
                        gains=("fixed",))
    assert sorted(summary["runs"]) == ["constant-fixed", "sinusoidal-fixed"]
