"""What Pinocchio's URDF parser prints never reaches the terminal: one line, exit 2.

Each case damages the generated dual Baxter in one place that urdfdom
complains about on standard error, then runs the CLI in a subprocess (the
parser writes to file descriptor 2 itself, so only a child shows it).
"""

import pytest
from cli_util import assert_usage_error, run_cli

from pinodual import ModelError
from pinodual.models.loading import load_model_from_string
from pinodual.models.native_stderr import parse_quietly

EXPERIMENT = """
name = "noise"
[robot]
urdf = "robot.urdf"
q0_a = [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0]
q0_b = [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0]
[simulation]
dt = 0.01
duration = 0.05
projection = "siciliano"
damping = 0.0
[[levels]]
[[levels.tasks]]
name = "R"
type = "frame"
frame = 3
reference = 2
K = 2.0
[levels.tasks.target]
translation = "initial"
rotation = "initial"
"""

DAMAGE = {
    "negative_infinite_limit": (
        ('lower="-1.70167993878"', 'lower="-inf"', 1), "a_joint1"),
    "nan_in_a_joint_origin": (
        ('<origin xyz="0.069 0.0 0.27"', '<origin xyz="nan 0.0 0.27"', 1), "a_joint2"),
    "two_root_links": (('<link name="world"/>', '<link name="world"/><link name="other"/>', 1),
                       "root link"),
    "nan_in_a_visual_origin": (
        ('<origin xyz="0.0 0.0 -0.01"', '<origin xyz="nan 0.0 -0.01"', 1), "visual"),
}


@pytest.fixture(scope="module")
def baxter_text(tmp_path_factory):
    out = tmp_path_factory.mktemp("urdf") / "dual_baxter.urdf"
    proc = run_cli("urdf", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out.read_text()


def _damaged(text, case):
    (old, new, count), _ = DAMAGE[case]
    assert text.count(old) >= count
    return text.replace(old, new, count)


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_urdf_is_one_line_in_run(tmp_path, baxter_text, case):
    (tmp_path / "robot.urdf").write_text(_damaged(baxter_text, case))
    (tmp_path / "e.toml").write_text(EXPERIMENT)
    proc = run_cli("run", str(tmp_path / "e.toml"), "--gains", "fixed", "--out",
                   str(tmp_path / "out"), timeout=120)
    assert_usage_error(proc, "robot.urdf")
    assert "Error:" not in proc.stderr.split("pinodual: error: ", 1)[0]
    assert "urdf_parser" not in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_urdf_is_a_model_error_naming_what_the_parser_said(baxter_text, case):
    with pytest.raises(ModelError) as info:
        load_model_from_string(_damaged(baxter_text, case), "robot.urdf")
    message = str(info.value)
    assert message.startswith("robot.urdf: ") and "\n" not in message
    assert DAMAGE[case][1] in message


def test_parse_quietly_passes_results_and_silence_through():
    assert parse_quietly(lambda: 42, "x") == 42


def test_parse_quietly_turns_printed_errors_into_one_model_error(capfd):
    import os

    def noisy():
        os.write(2, b"Error:   something [j] is wrong\n         at line 1 in x.cpp\n")
        return 1

    with pytest.raises(ModelError, match=r"^f\.urdf: the URDF parser refused it: something "
                                         r"\[j\] is wrong$"):
        parse_quietly(noisy, "f.urdf")
    assert capfd.readouterr().err == ""
