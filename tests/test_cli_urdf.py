import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from cli_util import assert_usage_error, files_under, run_cli

from pinodual import dual_arm_urdf, single_arm_urdf


def test_help_lists_commands():
    proc = run_cli("--help")
    assert proc.returncode == 0
    for cmd in ("urdf", "run", "reproduce", "view", "animate"):
        assert cmd in proc.stdout


def test_console_script_is_same_program():
    bindir = str(Path(sys.executable).parent)
    exe = shutil.which("pinodual", path=bindir) or shutil.which("pinodual")
    if exe is None:
        pytest.skip("console script not on PATH (package not installed)")
    a = subprocess.run([exe, "--help"], capture_output=True, text=True)
    b = run_cli("--help")
    assert a.stdout.replace("pinodual", "X") == b.stdout.replace("pinodual", "X")


def test_default_output_is_byte_identical_anywhere(tmp_path):
    (tmp_path / "urdf").mkdir()
    proc = run_cli("urdf", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "urdf" / "dual_baxter.urdf").read_bytes() == dual_arm_urdf()
    other = tmp_path / "x" / "y.urdf"
    other.parent.mkdir()
    assert run_cli("urdf", "--out", str(other)).returncode == 0
    assert other.read_bytes() == dual_arm_urdf()


def test_flags_reach_the_model(tmp_path):
    out = tmp_path / "m.urdf"
    proc = run_cli("urdf", "--offset", "0", "-0.5", "0", "--rpy", "0", "0", "0.785",
                   "--a-offset", "0.1", "0", "0", "--a-rpy", "0", "0", "-0.785",
                   "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    expected = dual_arm_urdf(offset=(0, -0.5, 0), rpy=(0, 0, 0.785), a_offset=(0.1, 0, 0),
                             a_rpy=(0, 0, -0.785))
    assert out.read_bytes() == expected
    single = tmp_path / "s.urdf"
    assert run_cli("urdf", "--single", "--out", str(single)).returncode == 0
    assert single.read_bytes() == single_arm_urdf()


def test_dh_file_is_used(tmp_path):
    dh = tmp_path / "two.toml"
    dh.write_text('name = "two"\n[[joints]]\na = 0.3\nalpha = 0.0\nd = 0.1\n'
                  '[[joints]]\na = 0.2\nalpha = 0.5\nd = 0.0\nlower = -1.0\nupper = 1.0\n')
    out = tmp_path / "two.urdf"
    assert run_cli("urdf", "--dh", str(dh), "--out", str(out)).returncode == 0
    text = out.read_text()
    assert "a_joint2" in text and "b_joint2" in text and "a_joint3" not in text


BAD_TABLES = {
    "missing_key.toml": ("[[joints]]\na = 0.1\nalpha = 0.0\n", "joint 0: missing key 'd'"),
    "unknown_key.toml": ("[[joints]]\na = 0.1\nalpha = 0.0\nd = 0\nfoo = 1\n", "unknown key"),
    "not_number.toml": ('[[joints]]\na = "x"\nalpha = 0.0\nd = 0\n', "must be a number"),
    "nan.toml": ("[[joints]]\na = nan\nalpha = 0.0\nd = 0\n", "must be finite"),
    "inf.toml": ("[[joints]]\na = 0.1\nalpha = inf\nd = 0\n", "must be finite"),
    "empty.toml": ("joints = []\n", "no joints"),
    "too_many.toml": ("[[joints]]\na = 0.1\nalpha = 0.0\nd = 0\n" * 65, "at most 64"),
    "swapped.toml": ("[[joints]]\na = 0.1\nalpha = 0.0\nd = 0\nlower = 1\nupper = -1\n",
                     "below upper"),
    "syntax.toml": ("[[joints]\n", "invalid TOML"),
}


@pytest.mark.parametrize("name", sorted(BAD_TABLES))
def test_bad_dh_files_exit_2_and_write_nothing(tmp_path, name):
    text, fragment = BAD_TABLES[name]
    dh = tmp_path / name
    dh.write_text(text)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    proc = run_cli("urdf", "--dh", str(dh), "--out", str(out_dir / "m.urdf"))
    assert_usage_error(proc, fragment)
    assert name in proc.stderr
    assert files_under(out_dir) == []


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["urdf", "--dh", "does-not-exist.toml"], "file not found"),
        (["urdf", "--offset", "1", "x", "2"], "not a number"),
        (["urdf", "--offset", "1", "2"], "expected 3 arguments"),
        (["urdf", "--rpy", "nan", "0", "0"], "not a finite number"),
        (["urdf", "--single", "--offset", "0", "1", "0"], "--single"),
        (["urdf", "--bogus"], "unrecognized arguments"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_flags_exit_2(tmp_path, args, fragment):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    proc = run_cli(*args, "--out", str(out_dir / "m.urdf"), cwd=tmp_path) if args[0] == "urdf" \
        else run_cli(*args, cwd=tmp_path)
    assert_usage_error(proc, fragment)
    assert files_under(out_dir) == []


def test_unwritable_output(tmp_path):
    proc = run_cli("urdf", "--out", str(tmp_path / "no" / "such" / "dir" / "m.urdf"))
    assert_usage_error(proc, "does not exist")
    assert not (tmp_path / "no").exists()
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        proc = run_cli("urdf", "--out", str(locked / "m.urdf"))
        if proc.returncode == 0:  # running as root: permissions are not enforced
            (locked / "m.urdf").unlink()
            pytest.skip("permissions not enforced for this user")
        assert_usage_error(proc, "cannot write")
        assert files_under(locked) == []
    finally:
        locked.chmod(0o700)
    proc = run_cli("urdf", "--out", str(tmp_path))
    assert_usage_error(proc, "is a directory")
