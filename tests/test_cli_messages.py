"""Exit statuses and messages: negative numbers, flag limits, divergence, strict JSON, --host.

Exit status: 0 success, 2 usage or input error (one line ``pinodual: error: ...``),
3 a run that diverged (its folder is written and says so).
"""

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
from cli_util import assert_one_line, cli, snapshot

from pinodual import ResultsError, dual_arm_urdf
from pinodual.cli import _build_parser
from pinodual.control.simulate import Result
from pinodual.io import MANIFEST
from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.results import result_metrics, write_run

DATA = default_experiment_dir()
CFG = str(DATA / "constant.toml")

# --- negative numbers in every numeric option ---------------------------------------
NEGATIVE_FORMS = {"-1e-3": -1e-3, "-1E-3": -1e-3, "-.25": -0.25, "-0.001": -0.001,
                  "-2e+0": -2.0, "-3": -3.0, "-0": -0.0}
PLACEMENT = {"--offset": "offset", "--rpy": "rpy", "--a-offset": "a_offset", "--a-rpy": "a_rpy"}


@pytest.mark.parametrize("form", sorted(NEGATIVE_FORMS))
@pytest.mark.parametrize("flag", sorted(PLACEMENT))
def test_negative_numbers_reach_the_model(tmp_path, flag, form):
    out = tmp_path / "m.urdf"
    code, stdout, err = cli("urdf", flag, "0.1", "0.2", form, "--out", str(out))
    assert (code, stdout, err) == (0, f"wrote {out}\n", "")
    value = (0.1, 0.2, NEGATIVE_FORMS[form])
    assert out.read_bytes() == dual_arm_urdf(**{PLACEMENT[flag]: value})


@pytest.mark.parametrize("args", [
    ["--offset", "-1e-3", "-2e-3", "-3e-3"],
    ["--off", "0", "0", "-1e-3"],
    ["--rpy", "-1e-1", "0", "0", "--offset", "0", "-5e-1", "0"],
])
def test_negative_numbers_in_several_and_abbreviated_flags(tmp_path, args):
    out = tmp_path / "m.urdf"
    code, _, err = cli("urdf", *args, "--out", str(out))
    assert (code, err) == (0, "")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.urdf"]


def _run(*flags):
    return ("run", CFG, "--gains", "nipid", "--out", "out", *flags)


NEGATIVE_REFUSED = {
    "seed": (_run("--seed", "-1"), "argument --seed: must be >= 0, got -1"),
    "seed_exponent": (_run("--seed", "-1e3"), "argument --seed: not an integer: '-1e3'"),
    "seed_abbreviated": (_run("--se", "-2"), "argument --seed: must be >= 0, got -2"),
    "duration": (_run("--duration", "-1e-3"),
                 "argument --duration: must be a finite number > 0, got '-1e-3'"),
    "duration_equals": (_run("--duration=-1e-3"), "argument --duration: must be a finite"),
    "duration_minus_inf": (_run("--duration", "-inf"), "got '-inf'"),
    "duration_minus_nan": (_run("--duration", "-nan"), "got '-nan'"),
    "duration_abbreviated": (_run("--dur", "-5"), "argument --duration: must be a finite"),
    "seeds": (("reproduce", "--out", "out", "--seeds", "-2"),
              "argument --seeds: must be >= 1, got -2"),
    "reproduce_duration": (("reproduce", "--out", "out", "--duration", "-1e-3"),
                           "argument --duration: must be a finite number > 0"),
    "port": (("view", "--port", "-5"),
             "argument --port: port must be between 1024 and 65535, got -5"),
    "port_exponent": (("view", "--port", "-1e3"), "argument --port: not an integer: '-1e3'"),
    "fps": (("animate", "run", "--out", "a.html", "--fps", "-1e-3"),
            "argument --fps: must be a finite number > 0, got '-1e-3'"),
    "offset_minus_inf": (("urdf", "--offset", "0", "0", "-inf", "--out", "m.urdf"),
                         "argument --offset: not a finite number: '-inf'"),
    "rpy_minus_nan": (("urdf", "--rpy", "-nan", "0", "0", "--out", "m.urdf"),
                      "argument --rpy: not a finite number: '-nan'"),
    "offset_not_a_number": (("urdf", "--offset", "0", "0", "-1e-3x", "--out", "m.urdf"),
                            "argument --offset: expected 3 arguments"),
    "offset_too_few": (("urdf", "--offset", "-1", "-2", "--out", "m.urdf"),
                       "argument --offset: expected 3 arguments"),
}


@pytest.mark.parametrize("case", sorted(NEGATIVE_REFUSED))
def test_negative_numbers_get_the_option_s_own_message(tmp_path, monkeypatch, case):
    monkeypatch.chdir(tmp_path)
    args, fragment = NEGATIVE_REFUSED[case]
    code, stdout, err = cli(*args)
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment=fragment)
    assert snapshot(tmp_path) == {}


# --- flag limits: named, checked before anything is written -------------------------
def _big_dt_dir(tmp_path):
    exp = tmp_path / "exp"
    exp.mkdir()
    for name in ("constant.toml", "sinusoidal.toml"):
        (exp / name).write_text((DATA / name).read_text().replace("dt = 0.01", "dt = 0.001"))
    return str(exp)


def _without_scaled(tmp_path):
    path = tmp_path / "e.toml"
    path.write_text((DATA / "constant.toml").read_text().split("[nipid_scaled]")[0])
    return str(path)


FLAG_ERRORS = {
    "duration_below_dt": (lambda t: _run("--duration", "1e-9"),
                          "--duration 1e-09 s is shorter than the experiment's step dt = 0.01 s"),
    "duration_over_the_cap": (
        lambda t: _run("--duration", "1e6"),
        "--duration 1e+06 s at dt = 0.01 s is 1e+08 steps; the limit is 10000000 steps"),
    "duration_just_over_the_cap": (lambda t: _run("--duration", "100000.02"),
                                   "the limit is 10000000 steps"),
    "duration_inf": (lambda t: _run("--duration", "inf"), "argument --duration: must be a finite"),
    "duration_zero": (lambda t: _run("--duration", "0"), "argument --duration: must be a finite"),
    "duration_text": (lambda t: _run("--duration", "long"),
                      "argument --duration: not a number: 'long'"),
    "seed_fraction": (lambda t: _run("--seed", "1.5"), "argument --seed: not an integer: '1.5'"),
    "reproduce_duration_below_dt": (
        lambda t: ("reproduce", "--out", "out", "--duration", "1e-9"),
        "--duration 1e-09 s is shorter than the experiment's step dt = 0.01 s"),
    "reproduce_duration_over_the_cap": (
        lambda t: ("reproduce", "--out", "out", "--duration", "1e6"),
        "--duration 1e+06 s at dt = 0.01 s is 1e+08 steps; the limit is 10000000"),
    "reproduce_cap_with_a_finer_dt": (
        lambda t: ("reproduce", "--experiments", _big_dt_dir(t), "--out", "out",
                   "--duration", "20000"),
        "--duration 20000 s at dt = 0.001 s is 2e+07 steps"),
    "seeds_zero": (lambda t: ("reproduce", "--out", "out", "--seeds", "0"),
                   "argument --seeds: must be >= 1, got 0"),
    "seeds_text": (lambda t: ("reproduce", "--out", "out", "--seeds", "x"),
                   "argument --seeds: not an integer: 'x'"),
    "seeds_fraction": (lambda t: ("reproduce", "--out", "out", "--seeds", "2.5"),
                       "argument --seeds: not an integer: '2.5'"),
    "experiments_missing": (lambda t: ("reproduce", "--experiments", "none", "--out", "out"),
                            "none/constant.toml: file not found"),
    "experiments_empty": (lambda t: ("reproduce", "--experiments", "", "--out", "out"),
                          "argument --experiments: empty path"),
    "config_empty": (lambda t: ("run", "", "--gains", "fixed", "--out", "out"),
                     "argument CONFIG.toml: empty path"),
    "dh_empty": (lambda t: ("urdf", "--dh", "", "--out", "m.urdf"), "argument --dh: empty path"),
    "run_dir_empty": (lambda t: ("animate", "", "--out", "a.html"),
                      "argument RUN_DIR: empty path"),
    "run_dir_missing": (lambda t: ("animate", "none", "--out", "a.html"), "none: not a folder"),
    "nipid_scaled_missing": (
        lambda t: ("run", _without_scaled(t), "--gains", "nipid-scaled", "--out", "out"),
        "gains 'nipid-scaled' need a [nipid_scaled] section"),
}


@pytest.mark.parametrize("case", sorted(FLAG_ERRORS))
def test_flag_errors_name_the_flag_and_write_nothing(tmp_path, monkeypatch, case):
    monkeypatch.chdir(tmp_path)
    make, fragment = FLAG_ERRORS[case]
    args = make(tmp_path)
    before = snapshot(tmp_path)
    code, stdout, err = cli(*args)
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment=fragment)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(("gains", "note"), [
    ("fixed", "pinodual: note: --seed 3 has no effect with --gains fixed "
              "(fixed gains draw no random weights)"),
    ("nipid", None),
])
def test_seed_with_fixed_gains_is_a_one_line_note(tmp_path, gains, note):
    out = tmp_path / "out"
    code, stdout, err = cli("run", CFG, "--gains", gains, "--seed", "3", "--duration", "0.05",
                            "--out", str(out))
    assert code == 0
    assert stdout.startswith(f"wrote {out}: primary final")
    if note is None:
        assert err == ""
    else:
        assert assert_one_line(err, prefix="pinodual: note: ") == note
    cfg = json.loads((out / "metrics.json").read_text())["config"]
    assert cfg["seed"] == (None if gains == "fixed" else 3)


# --- --host for the viewer ---------------------------------------------------------
BAD_HOSTS = ["bad host", "", "-a.com", "a-.com", "a..b", "300.1.1.1", "a" * 64, "exa_mple.com",
             "http://x", "1.2.3.4:80", ".", "x." * 127 + "y", "1.2.3", "::g", "localhost",
             "my-host.example.org", "example.com."]
GOOD_HOSTS = ["127.0.0.1", "::1", "0.0.0.0", "fe80::1", "192.168.1.10", "10.0.0.1", "::"]


@pytest.mark.parametrize(("host", "form"), [(h, f) for h in BAD_HOSTS
                                            for f in ("separate", "equals")
                                            if f == "equals" or not h.startswith("-")])
def test_bad_host_is_refused_before_a_viewer_starts(host, form):
    # a value with a leading '-' is a flag to argparse; --host=VALUE passes it
    args = ["--host", host] if form == "separate" else [f"--host={host}"]
    code, stdout, err = cli("view", *args)
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment=f"argument --host: not an IP address: {host!r}")


@pytest.mark.parametrize("host", GOOD_HOSTS)
def test_good_host_parses(host):
    args = _build_parser().parse_args(["view", "--host", host])
    assert args.host == host
    assert _build_parser().parse_args(["view"]).host == "127.0.0.1"


# --- divergence: exit 3, the folder says so, no warnings --------------------------------
# Experiment files bound gains to MAX_GAIN (1e6), and with bounded gains the kinematic loop
# stays finite (errors are bounded, q grows at most linearly). The tests lift the bound to
# drive a run into overflow, as a hand-built stack can.
@pytest.fixture
def unbounded_gains(monkeypatch):
    import pinodual.study.spec.gains as gains
    import pinodual.study.spec.tasks as tasks

    monkeypatch.setattr(tasks, "MAX_GAIN", math.inf)  # K
    monkeypatch.setattr(gains, "MAX_GAIN", math.inf)  # the NI-PID's gain


def _diverging(tmp_path, section="fixed"):
    text = (DATA / "constant.toml").read_text().replace("velocity_limits = true",
                                                        "velocity_limits = false")
    if section == "fixed":
        text = text.replace("K = ", "K = 1e308 #", 1)
    else:
        text = text.replace("gain = 1.0", "gain = 1e308", 1)
    path = tmp_path / "diverge.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("gains", ["fixed", "nipid"])
def test_diverged_run_exits_3_and_says_when(tmp_path, gains, unbounded_gains):
    cfg = _diverging(tmp_path, gains)
    out = tmp_path / "out"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, stdout, err = cli("run", str(cfg), "--gains", gains, "--duration", "0.05",
                                "--out", str(out))
    assert [str(w.message) for w in caught] == []
    assert code == 3
    assert stdout == f"wrote {out}: the run diverged at t = 0.01 s\n"
    assert assert_one_line(err) == (f"pinodual: error: the run diverged at t = 0.01 s "
                                    f"(non-finite joint velocity); {out} holds the samples "
                                    "before it")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["diverged"] is True and metrics["diverged_at"] == 0.01
    assert metrics["notes"][0].startswith("the run diverged at t = 0.01 s")
    assert {p.name for p in out.iterdir()} == {MANIFEST, "errors.png", "metrics.json",
                                               "model.urdf", "timeseries.csv"}


def test_diverged_run_prints_no_runtime_warning_in_a_real_process(tmp_path):
    cfg = _diverging(tmp_path)
    code = ("import math, sys; import pinodual.study.spec.tasks as t; t.MAX_GAIN = math.inf; "
            "from pinodual.cli import main; sys.exit(main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", code, "run", str(cfg), "--gains", "fixed",
                           "--duration", "0.05", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3
    assert_one_line(proc.stderr, fragment="the run diverged at t = 0.01 s")


def test_reproduce_with_diverging_runs_exits_3(tmp_path, unbounded_gains):
    exp = tmp_path / "exp"
    exp.mkdir()
    for name in ("constant.toml", "sinusoidal.toml"):
        text = (DATA / name).read_text().replace("velocity_limits = true",
                                                 "velocity_limits = false")
        (exp / name).write_text(text.replace("K = ", "K = 1e308 #", 1))
    out = tmp_path / "res"
    code, stdout, err = cli("reproduce", "--experiments", str(exp), "--out", str(out),
                            "--duration", "0.05", "--seeds", "1", "--no-animation")
    assert code == 3
    assert f"wrote {out}/summary.md" in stdout
    ours = [line for line in err.splitlines() if not line.startswith("[")]
    assert ours == [f"pinodual: error: runs diverged: constant-fixed at t = 0.01 s, "
                    f"sinusoidal-fixed at t = 0.01 s (non-finite joint velocity); their "
                    f"folders in {out} hold the samples before it"]
    assert "Traceback" not in err and "Warning" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["diverged"] == {"constant-fixed": 0.01, "sinusoidal-fixed": 0.01}


def _empty_result(diverged=True):
    z = np.zeros((0, 6))
    return Result(t=np.zeros(0), q=np.zeros((0, 14)), qdot=np.zeros((0, 14)),
                  errors={"R": z, "k": z}, commands={"R": z, "k": z}, gain_state={},
                  position_limited=np.zeros(0, bool), velocity_scaled=np.zeros(0, bool),
                  dt=0.01, diverged=diverged)


def test_run_diverged_at_its_first_sample_is_written_strictly(tmp_path):
    metrics = write_run(tmp_path / "r", _empty_result(), {"dt": 0.01}, urdf="<robot/>")
    assert metrics["diverged_at"] == 0.0 and metrics["samples"] == 0
    assert metrics["primary"]["final_translation"] is None
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["converged"] is False
    assert (tmp_path / "r" / "model.urdf").read_text() == "<robot/>"


# --- strict JSON: NaN in the configuration writes nothing -------------------------------
NON_FINITE = {
    "nan": ({"fixed": {"K1": math.nan}}, None, "'config.fixed.K1' is not a finite number"),
    "inf": ({"dt": math.inf}, None, "'config.dt' is not a finite number"),
    "minus_inf": ({"a": {"b": {"c": -math.inf}}}, None, "'config.a.b.c'"),
    "in_a_list": ({"model": {"offset": [0.0, math.nan, 0.0]}}, None, "'config.model.offset[1]'"),
    "numpy_nan": ({"x": np.float64("nan")}, None, "'config.x'"),
    "numpy_array": ({"x": np.array([1.0, np.inf])}, None, "'config.x[1]'"),
    "extra": ({}, {"note": math.nan}, "'note' is not a finite number"),
}


@pytest.mark.parametrize("case", sorted(NON_FINITE))
def test_non_finite_configuration_raises_and_writes_nothing(tmp_path, case):
    config, extra, fragment = NON_FINITE[case]
    result = _empty_result(diverged=False)
    result.t = np.zeros(1)
    result.errors = {"R": np.ones((1, 6)), "k": np.ones((1, 6))}
    result.commands = dict(result.errors)
    result.q, result.qdot = np.zeros((1, 14)), np.zeros((1, 14))
    result.position_limited = result.velocity_scaled = np.zeros(1, bool)
    with pytest.raises(ResultsError) as info:
        write_run(tmp_path / "r", result, config, extra)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"cannot write {tmp_path / 'r' / 'metrics.json'}: ")
    assert fragment in message
    assert snapshot(tmp_path) == {}


def test_result_metrics_of_a_finite_run_are_unchanged():
    result = _empty_result(diverged=False)
    result.t = np.array([0.0, 0.01])
    result.errors = {"R": np.full((2, 6), 0.5), "k": np.full((2, 6), 0.25)}
    result.qdot = np.ones((2, 14))
    result.position_limited = result.velocity_scaled = np.zeros(2, bool)
    m = result_metrics(result)
    assert "diverged_at" not in m and m["diverged"] is False
    assert m["primary"]["final_translation"] == pytest.approx(math.sqrt(3 * 0.25))
