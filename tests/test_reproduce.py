"""The study pipeline: a short reproduce writes every artifact, consistently and reproducibly."""

import json

import numpy as np
import pytest
from cli_util import assert_usage_error, files_under, run_cli

from pinodual.study.experiments import load_experiment, run_experiment
from pinodual.study.reproduce import default_experiment_dir, metrics_from_timeseries, reproduce
from pinodual.study.results import read_timeseries

RUNS = ["constant-fixed", "constant-nipid", "sinusoidal-fixed", "sinusoidal-nipid"]


@pytest.fixture(scope="module")
def short_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "results"
    summary = reproduce(out, duration=0.5, seeds=3, animate=True)
    return out, summary


def test_short_reproduce_writes_every_artifact(short_study):
    out, summary = short_study
    for run in RUNS:
        for name in ("timeseries.csv", "metrics.json", "animation.html", "model.urdf",
                     ".pinodual-manifest.json"):
            assert (out / run / name).is_file(), f"{run}/{name}"
        assert (out / f"{run}.png").is_file()
        listed = json.loads((out / run / ".pinodual-manifest.json").read_text())["files"]
        assert listed == ["animation.html", "metrics.json", "model.urdf", "timeseries.csv"]
    for name in ("compare-constant.png", "compare-sinusoidal.png", "weights-constant-nipid.png",
                 "summary.md", "summary.json", "seeds.json", ".pinodual-manifest.json"):
        assert (out / name).is_file(), name
    assert set(RUNS) <= set(summary["runs"])
    assert summary["seed_study"]["constant-nipid"]["runs"] == 3
    assert "| constant-fixed |" in (out / "summary.md").read_text()
    assert not any(p.name.endswith(".partial") for p in out.parent.iterdir())


def test_timeseries_has_one_row_per_step_and_required_columns(short_study):
    out, _ = short_study
    header, table = read_timeseries(out / "constant-fixed")
    required = (["t"] + [f"eR{i}" for i in range(6)] + [f"ek{i}" for i in range(6)]
                + [f"q{i}" for i in range(14)])
    assert all(c in header for c in required)
    cfg = json.loads((out / "constant-fixed" / "metrics.json").read_text())["config"]
    assert table.shape[0] == round(cfg["duration"] / cfg["dt"]) + 1
    np.testing.assert_allclose(np.diff(table[:, header.index("t")]), cfg["dt"], atol=1e-12)


def test_metrics_json_matches_timeseries(short_study):
    out, _ = short_study
    for run in RUNS:
        metrics = json.loads((out / run / "metrics.json").read_text())
        recomputed = metrics_from_timeseries(out / run)
        cfg = metrics["config"]
        for key in ("dt", "duration", "seed", "projection"):
            assert key in cfg or key in cfg["simulation"]
        assert cfg["dt"] == cfg["simulation"]["dt"]
        assert "pin" in metrics["versions"] and "numpy" in metrics["versions"]
        for task in ("primary", "secondary"):
            for key, value in metrics[task].items():
                assert recomputed[task][key] == pytest.approx(value, rel=1e-12, abs=1e-15), \
                    (run, task, key)


def test_same_seed_is_bit_identical():
    exp = load_experiment(default_experiment_dir() / "constant.toml")
    a, _ = run_experiment(exp, "nipid", seed=7, duration=1.0)
    b, _ = run_experiment(exp, "nipid", seed=7, duration=1.0)
    c, _ = run_experiment(exp, "nipid", seed=8, duration=1.0)
    for name in ("R", "k"):
        assert np.array_equal(a.errors[name], b.errors[name])
        assert np.array_equal(a.weights[name], b.weights[name])
    assert not np.array_equal(a.weights["k"], c.weights["k"])


def test_cli_run_writes_a_run_folder(tmp_path):
    out = tmp_path / "run"
    proc = run_cli("run", str(default_experiment_dir() / "constant.toml"), "--gains", "nipid",
                   "--out", str(out), "--seed", "3", "--duration", "0.3")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["seed"] == 3
    assert metrics["config"]["duration"] == 0.3


GOOD = (default_experiment_dir() / "constant.toml").read_text()


def _bad(tmp_path, text, name="bad.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_EXPERIMENTS = {
    "missing_key": (GOOD.replace("K = 3.0", "", 1), "'levels[1].tasks[0].K': missing key"),
    "unknown_key": (GOOD.replace("K = 2.0", "K = 2.0\nK9 = 1.0", 1),
                    "unknown key 'levels[0].tasks[0].K9'; did you mean 'K'?"),
    "unknown_top": ("colour = 1\n" + GOOD, "unknown key 'colour'; valid keys are"),
    "wrong_type": (GOOD.replace("dt = 0.01", 'dt = "fast"'), "'simulation.dt': must be a number"),
    "negative_dt": (GOOD.replace("dt = 0.01", "dt = -0.01"), "'simulation.dt': must be > 0"),
    "negative_duration": (GOOD.replace("duration = 20.0", "duration = -1.0"),
                          "'simulation.duration': must be > 0"),
    "nan": (GOOD.replace("K = ", "K = nan #", 1), "'levels[0].tasks[0].K': must be finite"),
    "bad_projection": (GOOD.replace('projection = "paper"', 'projection = "greedy"'),
                       "must be one of paper, siciliano"),
    "short_vector": (GOOD.replace("translation = [0.7, 0.0, 0.5]", "translation = [0.7, 0.0]"),
                     "'levels[1].tasks[0].target.translation': must be a list of 3 numbers"),
    "not_toml": ("[[[", "invalid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_EXPERIMENTS))
def test_bad_experiment_files_exit_2_and_write_nothing(tmp_path, case):
    text, fragment = BAD_EXPERIMENTS[case]
    path = _bad(tmp_path, text)
    out = tmp_path / "out"
    proc = run_cli("run", str(path), "--gains", "fixed", "--out", str(out))
    assert_usage_error(proc, fragment)
    assert not out.exists()
    assert files_under(tmp_path) == [path]


def test_bad_run_flags(tmp_path):
    cfg = str(default_experiment_dir() / "constant.toml")
    out = tmp_path / "out"
    assert_usage_error(run_cli("run", cfg, "--gains", "pid", "--out", str(out)), "invalid choice")
    assert_usage_error(run_cli("run", cfg, "--gains", "nipid", "--out", str(out), "--seed", "x"),
                       "not an integer")
    assert_usage_error(run_cli("run", str(tmp_path / "none.toml"), "--gains", "fixed",
                               "--out", str(out)), "file not found")
    assert not out.exists()
