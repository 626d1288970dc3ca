"""The experiment file format: robots, levels, tasks, targets, gains, messages."""

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from cli_util import cli

from pinodual import (
    ConfigError,
    FixedGain,
    FramePoseTask,
    RelativePoseTask,
    SinusoidalPose,
    TaskStack,
    simulate,
)
from pinodual.models.urdf import dual_arm_urdf
from pinodual.study.csv_target import CsvPose, read_pose_csv
from pinodual.study.experiments import (
    arm_from_model_section,
    experiment_from_dict,
    load_experiment,
    make_arm,
    run_experiment,
)
from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.results import result_metrics

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "experiments.md"
DATA = default_experiment_dir()
BLOCKS = re.findall(r"```toml\n(.*?)```", DOC.read_text(), re.S)

SIM = ('[simulation]\ndt = 0.01\nduration = 0.2\nprojection = "paper"\ndamping = 0.0\n'
       'velocity_limits = true\n')


def _files(folder: Path) -> Path:
    """The files the documentation's examples name, next to them."""
    shutil.copy(ROOT / "pinodual" / "models" / "data" / "panda_mdh.toml", folder)
    shutil.copy(DATA / "circle.csv", folder)
    (folder / "dual_baxter.urdf").write_bytes(dual_arm_urdf())
    return folder


def _write(folder: Path, text: str, name: str = "e.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


# --- the documentation's examples -----------------------------------------------------
def test_the_documentation_has_an_example_per_feature():
    text = "\n".join(BLOCKS)
    assert len(BLOCKS) >= 4
    for feature in ("preset =", "urdf =", "dh =", 'type = "joint"', 'type = "posture"',
                    "weight =", "[levels.tasks.target.sinusoid]", "csv =", "[nipid]",
                    "[nipid_scaled]", "K ="):
        assert feature in text, feature
    assert max(b.count("[[levels]]") for b in BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_documentation_examples_load_and_run(tmp_path, index):
    path = _write(_files(tmp_path), BLOCKS[index])
    exp = load_experiment(path)
    for gains in ("fixed", "nipid", "nipid-scaled"):
        if gains != "fixed" and gains.replace("-", "_") not in exp.data:
            continue
        result, cfg = run_experiment(exp, gains, duration=0.2)
        names = [t["name"] for level in cfg["levels"] for t in level["tasks"]]
        assert list(result.errors) == names
        assert result.t.size == 21 and not result.diverged
        metrics = result_metrics(result, cfg)
        assert set(metrics["tasks"]) == set(names)


def test_pinodual_run_on_an_example_writes_figures_and_rebuilds_the_model(tmp_path):
    path = _write(_files(tmp_path), BLOCKS[0])
    out = tmp_path / "run"
    code, stdout, err = cli("run", str(path), "--gains", "fixed", "--out", str(out),
                            "--duration", "0.1")
    assert code == 0, err
    assert "grip final" in stdout
    assert (out / "errors.png").stat().st_size > 1000
    assert not (out / "model.urdf").exists()  # a merged model: config.robot rebuilds it
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["robot"] == {"preset": "panda-pair"}
    arm = arm_from_model_section(metrics["config"]["model"], "metrics.json")
    assert arm.frames[2] == "a_panda_hand_tcp" and arm.nq == 14
    assert set(metrics["tasks"]) == {"grip", "lift", "posture"}


# --- unknown keys ------------------------------------------------------------------
GOOD = (DATA / "constant.toml").read_text()

SUGGESTIONS = [
    ("reference = 2", "refrence = 2", "unknown key 'levels[0].tasks[0].refrence'; "
     "did you mean 'reference'?"),
    ("translation = [0.7", "translaton = [0.7", "'levels[1].tasks[0].target.translaton'; "
     "did you mean 'translation'?"),
    ('preset = "baxter-dh"', 'preset = "baxter-dh"\nqo = [0.0]', "unknown key 'robot.qo'; "
     "did you mean 'q0'?"),
    ("dt = 0.01", "dtt = 0.01\ndt = 0.01", "unknown key 'simulation.dtt'; did you mean 'dt'?"),
    ("eta_i = 10.0", "eta_i = 10.0\neta_j = 1.0", "unknown key 'nipid.eta_j'; did you mean"),
    ("[simulation]", "[simulaton]\ndt = 1\n[simulation]", "unknown key 'simulaton'; "
     "did you mean 'simulation'?"),
    ("K = 2.0", "K = 2.0\nzzz = 1", "unknown key 'levels[0].tasks[0].zzz'; valid keys are"),
    ('preset = "baxter-dh"', 'preset = "baxter_dh"', "unknown preset 'baxter_dh'; did you mean "
     "'baxter-dh'?"),
]


@pytest.mark.parametrize(("old", "new", "message"), SUGGESTIONS,
                         ids=[s[2].split("'")[1] for s in SUGGESTIONS])
def test_unknown_keys_name_the_closest_valid_one(tmp_path, old, new, message):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_experiment(path)
    text = str(info.value)
    assert text.startswith(str(path)) and message in text and "\n" not in text


REFUSED = [
    ("no-robot-kind", ('preset = "baxter-dh"', "offset = [0, 0, 0]"),
     "'robot': give exactly one of preset, urdf or dh"),
    ("two-robot-kinds", ('preset = "baxter-dh"', 'preset = "baxter-dh"\ndh = "baxter"'),
     "give exactly one of preset, urdf or dh, got preset, dh"),
    ("frame-5", ("frame = 3", "frame = 5"), "'levels[0].tasks[0].frame': a frame number must be"),
    ("bad-type", ('type = "frame"', 'type = "frames"'), "'levels[0].tasks[0].type': must be one"),
    ("bad-mode", ('mode = "pose"', 'mode = "poses"'), "'levels[0].tasks[0].mode': must be one"),
    ("bad-error", ('error = "paper"', 'error = "exp"'), "'levels[0].tasks[0].error'"),
    ("same-name", ('name = "k"', 'name = "R"'), "'levels[1].tasks[0].name': task name 'R' is "
     "already used by levels[0].tasks[0]"),
    ("weight-0", ("K = 2.0", "K = 2.0\nweight = 0.0"), "'levels[0].tasks[0].weight': must be > 0"),
    ("q0-wrong-length", ("q0 = [0.0, 0.6,", "q0 = [0.6,"), "'robot.q0': must hold 14 values"),
    ("q0-outside-limits", ("q0 = [0.0, 0.6,", "q0 = [0.0, 3.0,"), "outside the joint limits"),
    ("missing-urdf", ('preset = "baxter-dh"', 'urdf = "none.urdf"'), "'robot.urdf'"),
    ("unknown-frame", ("frame = 3", 'frame = "a_hand"'), "'levels[0].tasks[0]': "),
    ("csv-missing", ('translation = [0.7, 0.0, 0.5]\nrotation = "initial"', 'csv = "no.csv"'),
     "'levels[1].tasks[0].target.csv': CSV target"),
    ("csv-with-translation", ('translation = [0.7, 0.0, 0.5]', 'csv = "no.csv"\ntranslation = 1'),
     "unknown key 'levels[1].tasks[0].target.translation'"),
]


@pytest.mark.parametrize(("change", "fragment"), [c[1:] for c in REFUSED],
                         ids=[c[0] for c in REFUSED])
def test_invalid_files_are_refused_with_the_key(tmp_path, change, fragment):
    assert change[0] in GOOD, change[0]
    path = _write(tmp_path, GOOD.replace(*change, 1))
    with pytest.raises(ConfigError) as info:
        run_experiment(load_experiment(path), "fixed", duration=0.02)
    text = str(info.value)
    # the message's own length, whatever the length of the temporary folder's path
    assert fragment in text and "\n" not in text and len(text.replace(str(path), "")) < 400, text


def test_fixed_gains_need_every_K(tmp_path):
    path = _write(tmp_path, GOOD.replace("K = 3.0", "", 1))
    exp = load_experiment(path)
    with pytest.raises(ConfigError, match=r"'levels\[1\].tasks\[0\].K': missing key"):
        exp.resolved("fixed")
    run_experiment(exp, "nipid", duration=0.02)  # the NI-PID needs no K


# --- CSV targets -----------------------------------------------------------------
def _sinusoid_csv(path: Path, h: float, a: float = 0.1, f: float = 0.3, t_end: float = 4.0,
                  rpy=(0.1, -0.2, 0.3)) -> None:
    t = np.arange(0.0, t_end + h / 2, h)
    rows = ["t,x,y,z,roll,pitch,yaw"]
    for ti in t:
        rows.append(f"{float(ti)!r},0.5,{0.1 + a * math.sin(2 * math.pi * f * ti)!r},0.2,"
                    f"{rpy[0]!r},{rpy[1]!r},{rpy[2]!r}")
    path.write_text("\n".join(rows) + "\n")


def test_csv_of_a_sinusoid_gives_its_feedforward(tmp_path):
    """Three-point differences, linearly interpolated: O(h^2) away from the ends.

    For a = 0.1 m, f = 0.3 Hz (omega = 1.885 rad/s), h = 10 ms the bound of the
    scheme is about a omega^3 h^2 (1/6 + 1/8) = 2e-5 m/s; asserted: 5e-5 m/s on
    the velocity, 2e-5 m on the position (linear interpolation, a omega^2 h^2 / 8).
    """
    path = tmp_path / "s.csv"
    _sinusoid_csv(path, 0.01)
    target = CsvPose(read_pose_csv(path))
    exact = SinusoidalPose(pin.SE3(np.eye(3), np.array([0.5, 0.1, 0.2])), [0.0, 0.1, 0.0], 0.3)
    worst_v = worst_p = 0.0
    for t in np.linspace(0.05, 3.95, 397) + 0.0037:  # between the samples too
        got, want = target(t), exact(t)
        worst_v = max(worst_v, float(np.abs(got.velocity[:3] - want.velocity[:3]).max()))
        worst_p = max(worst_p, float(np.abs(got.pose.translation - want.pose.translation).max()))
        assert np.abs(got.velocity[3:]).max() < 1e-12  # constant orientation
    assert worst_v < 5e-5 and worst_p < 2e-5, (worst_v, worst_p)
    # halving the step quarters the error (second order)
    _sinusoid_csv(path, 0.02)
    coarse = CsvPose(read_pose_csv(path))
    coarse_v = max(float(np.abs(coarse(t).velocity[:3] - exact(t).velocity[:3]).max())
                   for t in np.linspace(0.1, 3.9, 381) + 0.0037)
    assert 2.5 < coarse_v / worst_v < 6.0
    # the orientation of the file, held outside the samples
    R = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    assert np.allclose(target(2.0).pose.rotation, R, atol=1e-12)
    assert np.array_equal(target(-1.0).velocity, np.zeros(6))
    assert np.array_equal(target(99.0).velocity, np.zeros(6))


def test_csv_rotation_interpolates_along_the_geodesic_with_its_angular_velocity(tmp_path):
    path = tmp_path / "r.csv"
    w = 0.5  # [rad/s] about z
    rows = ["yaw,t,x,y,z,roll,pitch"] + [f"{w * t!r},{t!r},0,0,0,0,0"
                                         for t in np.arange(0.0, 2.01, 0.1).tolist()]
    path.write_text("\n".join(rows) + "\n")
    target = CsvPose(read_pose_csv(path))
    for t in (0.35, 1.0, 1.72):
        sample = target(t)
        assert np.allclose(sample.pose.rotation, pin.utils.rotate("z", w * t), atol=1e-12)
        assert np.allclose(sample.velocity, [0, 0, 0, 0, 0, w], atol=1e-12)


@pytest.mark.parametrize(("body", "fragment"), [
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n0,0,0,0,0,0,0\n", "line 3 has t = 0.0 after 0.0"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n0.5,0,0,0,0,0,0\n",
     "column t must strictly increase; line 4"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n1,nan,0,0,0,0,0\n", "line 3, column x: must be "
     "finite"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n1,0,0,inf,0,0,0\n", "column z: must be finite"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n1,0,0,0,0,0,abc\n", "column yaw: not a number"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n", "at least two rows"),
    ("t,x,y,z,roll,pitch\n0,0,0,0,0,0\n1,0,0,0,0,0\n", "the header must name the columns"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n1,0,0,0,0,0\n", "line 3 has 6 values"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0,0,0,0\n1,0,500,0,0,0,0\n", "must be within +-100"),
    ("", "empty file"),
])
def test_bad_csv_targets_are_refused_when_the_file_is_loaded(tmp_path, body, fragment):
    (tmp_path / "bad.csv").write_text(body)
    text = GOOD.replace('translation = [0.7, 0.0, 0.5]\nrotation = "initial"', 'csv = "bad.csv"')
    with pytest.raises(ConfigError) as info:
        load_experiment(_write(tmp_path, text))
    assert fragment in str(info.value) and "'levels[1].tasks[0].target.csv'" in str(info.value)


def test_csv_target_runs_and_is_tracked(tmp_path):
    _files(tmp_path)
    text = GOOD.replace('translation = [0.7, 0.0, 0.5]\nrotation = "initial"',
                        'csv = "circle.csv"').replace('projection = "paper"',
                                                      'projection = "siciliano"')
    result, cfg = run_experiment(load_experiment(_write(tmp_path, text)), "fixed", duration=8.0)
    assert cfg["levels"][1]["tasks"][0]["target"] == {"csv": str(tmp_path / "circle.csv")}
    # after the transient the hand follows the circle to within a few mm
    assert np.linalg.norm(result.errors["k"][-200:, :3], axis=1).max() < 5e-3


# --- task types -------------------------------------------------------------------
def _file(levels: str, robot: str = 'preset = "baxter-dh"') -> str:
    return f'name = "t"\n[robot]\n{robot}\n{SIM}\n{levels}'


def test_joint_task_reaches_its_angles(tmp_path):
    text = _file('[[levels]]\n[[levels.tasks]]\ntype = "joint"\njoints = ["a_joint1", 8]\n'
                 'target = [0.4, -0.3]\nK = 5.0\n')
    result, _ = run_experiment(load_experiment(_write(tmp_path, text)), "fixed", duration=3.0)
    assert list(result.errors) == ["joints"]
    assert np.allclose(result.q[-1, [0, 8]], [0.4, -0.3], atol=1e-5)


def test_posture_task_defaults_to_q0_and_takes_q_ref(tmp_path):
    q_ref = [0.1, 0.7, 0.0, 1.1, 0.0, 0.8, 0.0] * 2
    text = _file(f'[[levels]]\n[[levels.tasks]]\ntype = "posture"\nq_ref = {q_ref}\nK = 5.0\n'
                 '[[levels]]\n[[levels.tasks]]\ntype = "posture"\nname = "rest"\nK = 1.0\n')
    result, cfg = run_experiment(load_experiment(_write(tmp_path, text)), "fixed", duration=3.0)
    assert list(result.errors) == ["posture", "rest"]
    assert np.allclose(result.q[-1], q_ref, atol=1e-5)
    arm = make_arm(cfg)
    assert np.allclose(result.errors["rest"][0], 0.0)  # default q_ref: q0
    assert np.allclose(arm.q0, [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0] * 2)


def test_frame_task_in_the_world_by_name_with_the_log_error(tmp_path):
    text = _file('[[levels]]\n[[levels.tasks]]\ntype = "frame"\nframe = "b_ee"\n'
                 'error = "log"\nK = 3.0\n[levels.tasks.target]\ntranslation = "initial"\n'
                 'rotation = [3.0, 0.3, 3.0]\n')
    result, cfg = run_experiment(load_experiment(_write(tmp_path, text)), "fixed", duration=4.0)
    assert list(result.errors) == ["b_ee"]
    arm = make_arm(cfg)
    T = arm.placement(result.q[-1], "b_ee")
    assert np.allclose(T.rotation, pin.rpy.rpyToMatrix(3.0, 0.3, 3.0), atol=1e-4)
    assert np.allclose(T.translation, arm.placement(arm.q0, 3).translation, atol=1e-4)


def test_weights_inside_a_level_trade_the_tasks(tmp_path):
    def run(w_hand: float) -> float:
        levels = ('[[levels]]\n[[levels.tasks]]\ntype = "frame"\nframe = 2\nreference = 1\n'
                  f'mode = "position"\nweight = {w_hand}\nK = 2.0\n[levels.tasks.target]\n'
                  'translation = [0.7, 0.1, 0.3]\n'
                  '[[levels.tasks]]\ntype = "posture"\nweight = 1.0\nK = 2.0\n')
        path = _write(tmp_path, _file(levels), f"w{w_hand}.toml")
        result, _ = run_experiment(load_experiment(path), "fixed", duration=3.0)
        return float(np.linalg.norm(result.errors["2@1"][-1]))

    assert run(1000.0) < 0.2 * run(0.01)


# --- robots ------------------------------------------------------------------
@pytest.mark.parametrize("name", ["panda-pair", "baxter"])
def test_preset_robots_run(tmp_path, name):
    text = _file('[[levels]]\n[[levels.tasks]]\nname = "R"\ntype = "frame"\nframe = 3\n'
                 'reference = 2\nK = 2.0\n[levels.tasks.target]\ntranslation = "initial"\n'
                 '[[levels]]\n[[levels.tasks]]\nname = "k"\ntype = "frame"\nframe = 2\n'
                 'reference = 1\nmode = "position"\nK = 2.0\n[levels.tasks.target]\n'
                 'translation = "initial"\n[nipid]\ngain = 1.0\neta_i = 1.0\neta_p = 1.0\n'
                 'eta_d = 1.0\nseed = 0\n', robot=f'preset = "{name}"')
    exp = load_experiment(_write(tmp_path, text))
    for gains in ("fixed", "nipid"):
        result, cfg = run_experiment(exp, gains, duration=0.3)
        assert result.q.shape == (31, 14) and not result.diverged
        assert result.errors["k"].shape == (31, 3)
        if gains == "nipid":
            assert result.weights["k"].shape[1:] == (3, 3)
    arm = make_arm(cfg)
    assert arm.frames == DualArmFrames[name]
    assert np.allclose(result.errors["R"][-1], 0.0, atol=1e-6)


@pytest.mark.parametrize("name", ["panda-pair", "baxter"])
def test_run_and_animate_a_preset_robot(tmp_path, name):
    """`pinodual run` records the robot; `pinodual animate` draws it with its real meshes."""
    text = _file('[[levels]]\n[[levels.tasks]]\nname = "R"\ntype = "frame"\nframe = 3\n'
                 'reference = 2\nK = 2.0\n[levels.tasks.target]\ntranslation = "initial"\n',
                 robot=f'preset = "{name}"')
    path = _write(tmp_path, text)
    run_dir, html = tmp_path / "run", tmp_path / "run.html"
    code, _, err = cli("run", str(path), "--gains", "fixed", "--duration", "0.2",
                       "--out", str(run_dir))
    assert (code, err) == (0, "")
    config = json.loads((run_dir / "metrics.json").read_text())["config"]
    assert config["robot"]["preset"] == name
    code, _, err = cli("animate", str(run_dir), "--out", str(html))
    assert (code, err) == (0, ""), err
    assert html.stat().st_size > 500_000  # the meshes, embedded once each


DualArmFrames = {
    "panda-pair": {1: "a_panda_link0", 2: "a_panda_hand_tcp", 3: "b_panda_hand_tcp",
                   4: "b_panda_link0"},
    "baxter": {1: "left_arm_mount", 2: "left_gripper", 3: "right_gripper",
               4: "right_arm_mount"},
}


def test_q0_per_arm(tmp_path):
    text = _file('[[levels]]\n[[levels.tasks]]\ntype = "posture"\nK = 1.0\n',
                 robot='preset = "panda-pair"\nq0_a = [0.1, -0.7, 0.0, -2.3, 0.0, 1.5, 0.7]\n'
                       'q0_b = [-0.1, -0.7, 0.0, -2.3, 0.0, 1.5, 0.7]')
    exp = load_experiment(_write(tmp_path, text))
    arm = make_arm(exp.resolved("fixed"))
    assert np.allclose(arm.q0[arm.a_idx], [0.1, -0.7, 0.0, -2.3, 0.0, 1.5, 0.7])
    assert np.allclose(arm.q0[arm.b_idx], [-0.1, -0.7, 0.0, -2.3, 0.0, 1.5, 0.7])


# --- the paper's files --------------------------------------------------------------
def test_paper_files_build_the_papers_stack():
    """sinusoidal.toml is the stack of eq. (9) built by hand with the paper's numbers."""
    exp = load_experiment(DATA / "sinusoidal.toml")
    got, _ = run_experiment(exp, "fixed", duration=2.0)
    from pinodual import DualArm

    arm = DualArm.baxter(offset=(0.0, -0.5, 0.0))
    T23, T12 = arm.relative_placement(arm.q0), arm.absolute_placement(arm.q0)
    primary = RelativePoseTask(arm, SinusoidalPose(pin.SE3(T23.rotation, np.array(
        [0.0, -0.5, 0.2])), [0.0, 0.1, 0.0], 0.3), FixedGain(2.0))
    secondary = FramePoseTask(arm, SinusoidalPose(pin.SE3(T12.rotation, np.array(
        [0.7, 0.0, 0.5])), [0.0, 0.1, 0.0], 0.1), FixedGain(3.0))
    want = simulate(arm, TaskStack([primary, secondary], projection="paper"), duration=2.0,
                    dt=0.01, velocity_limits=True)
    assert np.array_equal(got.q, want.q)
    for name in ("R", "k"):
        assert np.array_equal(got.errors[name], want.errors[name])


def test_paper_files_draw_the_nipid_weights_as_before():
    """One seed, primary's (6, 3) weights drawn first, then the secondary's."""
    from pinodual import NIPID, DualArm

    got, _ = run_experiment(load_experiment(DATA / "constant.toml"), "nipid", duration=0.5)
    arm = DualArm.baxter(offset=(0.0, -0.5, 0.0))
    T23, T12 = arm.relative_placement(arm.q0), arm.absolute_placement(arm.q0)
    rng = np.random.default_rng(0)
    gains = [NIPID(6, 1.0, 10.0, 10.0, 10.0, weights=rng.uniform(0.0, 1.0, size=(6, 3)))
             for _ in range(2)]
    stack = TaskStack([
        RelativePoseTask(arm, pin.SE3(T23.rotation, np.array([0.0, -0.5, 0.2])), gains[0]),
        FramePoseTask(arm, pin.SE3(T12.rotation, np.array([0.7, 0.0, 0.5])), gains[1])])
    want = simulate(arm, stack, duration=0.5, dt=0.01, velocity_limits=True)
    for name in ("R", "k"):
        assert np.array_equal(got.weights[name], want.weights[name])
        assert np.array_equal(got.errors[name], want.errors[name])


def test_first_format_files_give_the_same_runs(tmp_path):
    old = ('name = "constant"\ndescription = ""\n[model]\noffset = [0.0, -0.5, 0.0]\n'
           'rpy = [0.0, 0.0, 0.0]\na_offset = [0.0, 0.0, 0.0]\na_rpy = [0.0, 0.0, 0.0]\n'
           'q0 = [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0]\n[simulation]\ndt = 0.01\n'
           'duration = 20.0\nprojection = "paper"\ndamping = 0.0\nposition_limits = "clamp"\n'
           'velocity_limits = true\n[primary]\ntranslation = [0.0, -0.5, 0.2]\n'
           'rotation = "initial"\n[secondary]\ntranslation = [0.7, 0.0, 0.5]\n'
           'rotation = "initial"\n[fixed]\nK1 = 2.0\nK2 = 3.0\n[nipid]\ngain = 1.0\n'
           'eta_i = 10.0\neta_p = 10.0\neta_d = 10.0\nseed = 0\n')
    a, cfg_a = run_experiment(load_experiment(_write(tmp_path, old)), "nipid", duration=1.0)
    b, _ = run_experiment(load_experiment(DATA / "constant.toml"), "nipid", duration=1.0)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.weights["k"], b.weights["k"])
    assert cfg_a["robot"]["dh"] == "baxter"
    with pytest.raises(ConfigError, match=r"unknown key 'fixed\.K22'; did you mean 'K2'"):
        load_experiment(_write(tmp_path, old.replace("K2 = 3.0", "K22 = 3.0")))


def test_experiment_from_dict_matches_the_file():
    import tomllib

    data = tomllib.loads((DATA / "constant.toml").read_text())
    assert experiment_from_dict(data).data == load_experiment(DATA / "constant.toml").data
