"""pinodual sweep and the Dask engine: grids, identical results on a real cluster, resume, retry.

A real Dask cluster (``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1) is started as subprocesses once for the module.
"""

from __future__ import annotations

import copy
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import psutil
import pytest
import sweep_helpers
from cli_util import assert_one_line, cli, run_cli

from pinodual.exceptions import ConfigError
from pinodual.study.experiments import load_experiment, run_experiment
from pinodual.study.parallel import Cluster, connect
from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.results import result_metrics
from pinodual.study.sweep import JOURNAL, load_sweep, run_sweep, sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent

SMALL = """
name = "small"
description = "two gains, two parameters, two experiments"

[set]
"simulation.duration" = 0.3

[[grid]]
name = "k"
experiments = ["constant", "sinusoidal"]
gains = ["fixed", "nipid"]
seeds = 2

[grid.parameters]
K2 = { keys = ["levels[1].tasks[0].K"], values = [1.0, 3.0] }
"nipid.eta_p" = [0.1, 1.0]
"""
SMALL_RUNS = 2 * 2 * 2 * 1 + 2 * 2 * 2 * 2  # fixed: no seeds; nipid: 2 seeds


def _env(marker: Path | None = None) -> dict[str, str]:
    paths = [str(ROOT), str(TESTS)] + [p for p in os.environ.get("PYTHONPATH", "").split(
        os.pathsep) if p]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
    if marker is not None:
        env[sweep_helpers.MARKER_ENV] = str(marker)
    return env


def _stop(proc: subprocess.Popen) -> None:
    """End a process group we started: SIGTERM, then SIGKILL after 10 s."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            return
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("dask")
    scheduler_file = tmp / "scheduler.json"
    marker = tmp / "worker-died"
    env = _env(marker)
    procs: list[subprocess.Popen] = []
    logs = [(tmp / f"{n}.log").open("w") for n in ("scheduler", "worker0", "worker1")]
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(scheduler_file), "--no-dashboard",
             # without it, the HTTP endpoints (health, metrics) listen on 0.0.0.0:8787
             "--dashboard-address", "127.0.0.1:0"],
            env=env, stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True))
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() or not scheduler_file.read_text().strip():
            assert time.monotonic() < deadline, "the scheduler did not start"
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        for log in logs[1:]:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                 "--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
                env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield SimpleNamespace(address=address, marker=marker, procs=procs)
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for log in logs:
            log.close()


def _write(folder: Path, text: str, name: str = "small.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _listening(pids: list[int]) -> list[tuple[str, int]]:
    """(ip, port) of every listening TCP socket of these processes and their children."""
    out = []
    procs = []
    for pid in pids:
        p = psutil.Process(pid)
        procs += [p, *p.children(recursive=True)]
    for p in procs:
        try:
            # psutil >= 6 names it net_connections
            conns = (p.net_connections if hasattr(p, "net_connections") else p.connections)(
                kind="inet")
        except psutil.NoSuchProcess:
            continue
        out += [(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]
    return out


# --- grid expansion ---------------------------------------------------------------------
def test_grid_expansion_order_overrides_and_seeds(tmp_path):
    sweep = load_sweep(_write(tmp_path, SMALL))
    assert len(sweep.runs) == SMALL_RUNS
    assert [r.index for r in sweep.runs] == list(range(SMALL_RUNS))
    # order: gains, then parameters (last fastest), then experiments, then seeds
    got = [(r.gains, dict(r.params)["K2"], dict(r.params)["nipid.eta_p"], r.experiment.name,
            r.seed) for r in sweep.runs]
    want = [(g, k, e, x, s) for g in ("fixed", "nipid") for k in (1.0, 3.0) for e in (0.1, 1.0)
            for x in ("constant", "sinusoidal") for s in ((None,) if g == "fixed" else (0, 1))]
    assert got == want
    for r in sweep.runs:
        data = r.experiment_with_overrides().data
        assert data["levels"][1]["tasks"][0]["K"] == dict(r.params)["K2"]
        assert data["nipid"]["eta_p"] == dict(r.params)["nipid.eta_p"]
        assert data["simulation"]["duration"] == 0.3  # [set]
        assert r.experiment.data["levels"][1]["tasks"][0]["K"] == 3.0  # the base is untouched
    assert len({r.key for r in sweep.runs}) == SMALL_RUNS


def test_tied_keys_and_both_index_syntaxes(tmp_path):
    base = {"grid": [{"experiments": ["constant"], "gains": ["nipid"], "parameters": {
        "eta": {"keys": ["nipid.eta_i", "nipid.eta_p", "nipid.eta_d"], "values": [0.5]},
        "levels.0.tasks.0.K": [7.0]}}]}
    sweep = sweep_from_dict(base)
    assert len(sweep.runs) == 1  # no seeds given: the file's seed
    assert sweep.runs[0].seed is None
    data = sweep.runs[0].experiment_with_overrides().data
    assert data["nipid"]["eta_i"] == data["nipid"]["eta_p"] == data["nipid"]["eta_d"] == 0.5
    assert data["levels"][0]["tasks"][0]["K"] == 7.0
    assert sweep.labels == ["eta", "levels.0.tasks.0.K"]


def test_a_value_may_be_a_whole_target_table():
    sweep = sweep_from_dict({"grid": [{"experiments": ["constant"], "gains": ["fixed"],
                                       "parameters": {"levels.1.tasks.0.target": [
                                           {"translation": [0.6, 0.1, 0.4]}]}}]})
    exp = sweep.runs[0].experiment_with_overrides()
    cfg = exp.resolved("fixed")
    assert cfg["levels"][1]["tasks"][0]["target"] == {"translation": [0.6, 0.1, 0.4],
                                                      "rotation": "initial"}


def test_shipped_sweep_files_expand_to_the_searches_they_replace():
    tune = load_sweep(ROOT / "experiments" / "tune.toml")
    # fixed 6 x 6 points, NI-PID 7 x 5 and 4 x 4 x 3 points with 5 seeds, two experiments
    assert len(tune.runs) == (36 + 35 * 5 + 48 * 5) * 2
    assert len(load_sweep(ROOT / "experiments" / "tune_baxter.toml").runs) == len(tune.runs)
    variants = load_sweep(ROOT / "experiments" / "variants.toml")
    assert len(variants.runs) == 2 * 2 * (1 + 20 + 20 + 1)


BAD = {
    "unknown top key": ('colour = 1\n' + SMALL, "unknown key 'colour'; valid keys are"),
    "unknown grid key": (SMALL.replace('seeds = 2', 'seed = 2'),
                         "unknown key 'grid[0].seed'; did you mean 'seeds'?"),
    "missing experiments": (SMALL.replace('experiments = ["constant", "sinusoidal"]', ''),
                            "'grid[0].experiments': missing key"),
    "unknown gains": (SMALL.replace('"fixed", "nipid"]', '"fixed", "pid"]'),
                      "'grid[0].gains[1]': must be one of fixed"),
    "bad seeds": (SMALL.replace("seeds = 2", "seeds = [0, -1]"),
                  "'grid[0].seeds[1]': must be an integer in [0, 2**64)"),
    "zero seeds": (SMALL.replace("seeds = 2", "seeds = 0"), "'grid[0].seeds'"),
    "no such key": (SMALL.replace('"nipid.eta_p"', '"nipid.etap"'),
                    "unknown key 'nipid.etap'; did you mean 'eta_p'?"),
    "no such table": (SMALL.replace('"nipid.eta_p"', '"nipd.eta_p"'),
                      "no key 'nipd' in the experiment; did you mean 'nipid'?"),
    "index past the end": (SMALL.replace("levels[1]", "levels[5]"),
                           "'levels' is an array of 2; '5' is not an index of it"),
    "value out of range": (SMALL.replace("[0.1, 1.0]", "[0.1, -1.0]"),
                           "nipid.eta_p = -1.0, experiment constant"),
    "value of the wrong type": (SMALL.replace("[0.1, 1.0]", '[0.1, "fast"]'),
                                "'nipid.eta_p': must be a number"),
    "bad set value": (SMALL.replace('"simulation.duration" = 0.3',
                                    '"simulation.projection" = "greedy"'),
                      "'simulation.projection': must be one of paper, siciliano"),
    "bad set key": (SMALL.replace('"simulation.duration"', '"simulaton.duration"'),
                    "'set.simulaton.duration': no key 'simulaton'"),
    "no shipped experiment": (SMALL.replace('"constant",', '"konstant",'),
                              "no shipped experiment 'konstant'; did you mean 'constant'?"),
    "missing experiment file": (SMALL.replace('"constant",', '"nothere.toml",'),
                                "file not found"),
    "empty values": (SMALL.replace("[0.1, 1.0]", "[]"), "must be a list of 1 to"),
    "label is a column": (SMALL.replace('"nipid.eta_p" =', 'converged ='),
                          "is the name of a results column"),
    "two labels, one key": (SMALL + 'eta = { keys = ["nipid.eta_p"], values = [3.0] }\n',
                            "labels 'nipid.eta_p' and 'eta' both set 'nipid.eta_p'"),
    "bad objective": (SMALL + '\n[objective]\nseeds = "mode"\n',
                      "'objective.seeds': must be one of median, mean, max"),
    "objective column": (SMALL + '\n[objective]\nmetric = "secondary.iae_translaton"\n',
                         "no column 'secondary.iae_translaton' in the rows of this sweep; "
                         "did you mean 'secondary.iae_translation'?"),
    "requirement experiment": (SMALL + '\n[[objective.require]]\nmetric = "diverged"\n'
                               'equals = false\nexperiments = ["konstant"]\n',
                               "no experiment named 'konstant' in the grids"),
    "not toml": ("[[[", "invalid TOML"),
    "no grid": ('name = "x"\n', "'grid': missing key"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweep_files_are_one_line_exit_2_and_write_nothing(tmp_path, case):
    text, fragment = BAD[case]
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    code, _, err = cli("sweep", str(path), "--out", str(out), "--workers", "0")
    assert code == 2, err
    assert_one_line(err, fragment=fragment)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]


@pytest.mark.parametrize(("flags", "fragment"), [
    (["--duration", "0.001"], "--duration 0.001 s is shorter than the experiment's step"),
    (["--scheduler", "127.0.0.1:8786"], "must be tcp://HOST:PORT"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "not allowed with argument"),
    (["--workers", "-1"], "must be >= 0"),
])
def test_bad_sweep_flags_are_one_line_exit_2_and_write_nothing(tmp_path, flags, fragment):
    path = _write(tmp_path, SMALL)
    code, _, err = cli("sweep", str(path), "--out", str(tmp_path / "out"), *flags)
    assert code == 2, err
    assert_one_line(err, fragment=fragment)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]


def test_an_unreachable_scheduler_is_one_config_error():
    with pytest.raises(ConfigError) as info, connect(Cluster(scheduler="tcp://127.0.0.1:9"),
                                                     timeout=1.0):
        pass
    assert str(info.value).startswith("cannot connect to tcp://127.0.0.1:9: ")
    assert "\n" not in str(info.value)


# --- results ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def serial_small(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("serial")
    path = _write(tmp, SMALL)
    out = tmp / "out"
    summary = run_sweep(load_sweep(path), out)
    return SimpleNamespace(path=path, out=out, summary=summary)


def _rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "runs.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_rows_are_the_runs_computed_independently(serial_small):
    rows = _rows(serial_small.out)
    assert [int(r["run"]) for r in rows] == list(range(SMALL_RUNS))
    exps = {n: load_experiment(default_experiment_dir() / f"{n}.toml")
            for n in ("constant", "sinusoidal")}
    for r in rows[::5]:
        exp = copy.deepcopy(exps[r["experiment"]])
        exp.data["levels"][1]["tasks"][0]["K"] = float(r["K2"])
        exp.data["nipid"]["eta_p"] = float(r["nipid.eta_p"])
        seed = int(r["seed"]) if r["seed"] else None
        with np.errstate(all="ignore"):
            result, cfg = run_experiment(exp, r["gains"], seed=seed, duration=0.3)
        m = result_metrics(result, cfg)
        assert r["converged"] == ("true" if m["converged"] else "false")
        for task in ("R", "k"):
            for key in ("final_translation", "iae_translation", "rms_translation",
                        "max_translation", "final_rotation"):
                assert float(r[f"tasks.{task}.{key}"]) == m["tasks"][task][key], (r["run"], key)
        assert float(r["secondary.iae_translation"]) == m["secondary"]["iae_translation"]
        assert int(r["samples"]) == 31


def test_summary_scores_and_best_points_match_the_csv(serial_small):
    rows = _rows(serial_small.out)
    summary = json.loads((serial_small.out / "summary.json").read_text())
    points: dict[tuple, dict[str, list[float]]] = {}
    for r in rows:
        key = (r["gains"], float(r["K2"]), float(r["nipid.eta_p"]))
        points.setdefault(key, {}).setdefault(r["seed"], []).append(
            float(r["secondary.iae_translation"]))
    scores = {k: float(np.median([sum(v) for v in seeds.values()]))
              for k, seeds in points.items()}
    assert len(summary["points"]) == len(scores) == 8
    for p in summary["points"]:
        key = (p["gains"], p["params"]["K2"], p["params"]["nipid.eta_p"])
        assert p["score"] == pytest.approx(scores[key], rel=1e-12)
        assert p["runs"] == (2 if p["gains"] == "fixed" else 4)
    for gains in ("fixed", "nipid"):
        best = min((s, k) for k, s in scores.items() if k[0] == gains)
        got = summary["best"]["k"][gains]
        assert (got["params"]["K2"], got["params"]["nipid.eta_p"]) == best[1][1:]
    files = sorted(p.name for p in serial_small.out.iterdir())
    assert files == sorted([".pinodual-manifest.json", "config.json", "k-fixed.png",
                            "k-nipid.png", "runs.csv", "summary.json", "summary.md",
                            "sweep.toml"])
    config = json.loads((serial_small.out / "config.json").read_text())
    assert config["grids"][0]["seeds"] == [0, 1]
    assert config["grids"][0]["experiments"]["constant"]["config"]["simulation"][
        "duration"] == 0.3
    assert "numpy" in config["versions"] and "pin" in config["versions"]
    assert (serial_small.out / "sweep.toml").read_text() == SMALL


def test_sweep_on_a_dask_cluster_is_identical_to_serial(serial_small, dask_cluster, tmp_path):
    out = tmp_path / "dask"
    proc = run_cli("sweep", str(serial_small.path), "--out", str(out), "--scheduler",
                   dask_cluster.address, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in ("runs.csv", "summary.json", "summary.md", "config.json", "sweep.toml"):
        assert (out / name).read_bytes() == (serial_small.out / name).read_bytes(), name


def test_reproduce_on_a_dask_cluster_is_identical_to_serial(dask_cluster, tmp_path):
    folder = tmp_path / "exps"
    folder.mkdir()
    for name in ("constant", "sinusoidal"):
        (folder / f"{name}.toml").write_bytes(
            (default_experiment_dir() / f"{name}.toml").read_bytes())
    outs = {}
    for mode, flags in (("serial", []), ("dask", ["--scheduler", dask_cluster.address])):
        outs[mode] = tmp_path / mode
        proc = run_cli("reproduce", "--out", str(outs[mode]), "--experiments", str(folder),
                       "--duration", "0.2", "--seeds", "3", "--no-animation", *flags,
                       timeout=180)
        assert proc.returncode == 0, proc.stderr
    seeds = json.loads((outs["dask"] / "seeds.json").read_text())
    assert [r["seed"] for r in seeds["constant-nipid"]] == [0, 1, 2]
    for name in ("seeds.json", "summary.json", "summary.md", "constant-nipid/metrics.json"):
        assert (outs["dask"] / name).read_bytes() == (outs["serial"] / name).read_bytes(), name


def test_every_socket_of_the_test_cluster_listens_on_loopback(dask_cluster):
    pids = [p.pid for p in dask_cluster.procs]
    sockets = _listening(pids)
    assert len(sockets) >= 3  # the scheduler, and each worker (and its nanny)
    assert {ip for ip, _ in sockets} == {"127.0.0.1"}, sockets


def test_local_cluster_listens_on_loopback_only_and_matches_serial(serial_small, tmp_path):
    seen: list[list[tuple[str, int]]] = []

    def progress(done: int, total: int) -> None:
        if done == 1:
            seen.append(_listening([os.getpid()]))

    out = tmp_path / "local"
    run_sweep(load_sweep(serial_small.path), out, Cluster(workers=2), progress=progress)
    assert seen and len(seen[0]) >= 3, seen  # scheduler, 2 workers, 2 nannies
    assert {ip for ip, _ in seen[0]} == {"127.0.0.1"}, seen
    assert (out / "runs.csv").read_bytes() == (serial_small.out / "runs.csv").read_bytes()


def test_a_worker_that_dies_loses_only_its_run(serial_small, dask_cluster, tmp_path):
    out = tmp_path / "retry"
    run_sweep(load_sweep(serial_small.path), out, Cluster(scheduler=dask_cluster.address),
              run=sweep_helpers.die_once)
    dead = int(dask_cluster.marker.read_text())  # the worker process that killed itself
    assert not psutil.pid_exists(dead) or psutil.Process(dead).status() == psutil.STATUS_ZOMBIE
    assert (out / "runs.csv").read_bytes() == (serial_small.out / "runs.csv").read_bytes()


def test_an_interrupted_sweep_resumes_where_it_stopped(serial_small, tmp_path):
    out = tmp_path / "resumed"
    script = ("import sys, sweep_helpers\n"
              "from pinodual.study.sweep import load_sweep, run_sweep\n"
              "run_sweep(load_sweep(sys.argv[1]), sys.argv[2],\n"
              "          run=sweep_helpers.interrupt_at_stop)\n")
    proc = subprocess.run([sys.executable, "-c", script, str(serial_small.path), str(out)],
                          env=_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "KeyboardInterrupt" in proc.stderr, proc.stderr
    assert not out.exists()
    partials = list(tmp_path.glob(".resumed.*.partial"))
    assert len(partials) == 1
    journal = (partials[0] / JOURNAL).read_text().splitlines()
    assert len(journal) == 1 + sweep_helpers.STOP_AT  # header + the finished runs
    proc = run_cli("sweep", str(serial_small.path), "--out", str(out), "--workers", "0",
                   timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"resuming {out}: {sweep_helpers.STOP_AT} of {SMALL_RUNS} runs already done" \
        in proc.stderr
    assert f"{SMALL_RUNS - sweep_helpers.STOP_AT} run now" in proc.stdout
    for name in ("runs.csv", "summary.json", "summary.md"):
        assert (out / name).read_bytes() == (serial_small.out / name).read_bytes(), name
    assert not list(tmp_path.glob(".resumed.*")), "the partial folder is gone"
    assert not (out / JOURNAL).exists()


@pytest.mark.parametrize(("params", "message"), [
    ({"a": {"keys": ["nipid.eta_p"], "values": [1.0, 2.0]}, "nipid.eta_p": [3.0]},
     "'grid[0].parameters.nipid.eta_p': labels 'a' and 'nipid.eta_p' both set 'nipid.eta_p'; "
     "a key is swept by one label only"),
    ({"K": {"keys": ["levels[1].tasks[0].K"], "values": [1.0]},
      "K2": {"keys": ["levels.1.tasks.0.K"], "values": [2.0]}},
     "'grid[0].parameters.K2': labels 'K' and 'K2' both set 'levels[1].tasks[0].K' and "
     "'levels.1.tasks.0.K', the same key;"),
    ({"goal": {"keys": ["levels.1.tasks.0.target"], "values": [{"translation": [0.6, 0, 0.5]}]},
      "x": {"keys": ["levels.1.tasks.0.target.translation"], "values": [[0.7, 0.0, 0.5]]}},
     "'grid[0].parameters.x': labels 'goal' and 'x' both set 'levels.1.tasks.0.target' and "
     "'levels.1.tasks.0.target.translation', one inside the other;"),
    ({"eta": {"keys": ["levels[0].tasks[0].K", "levels.0.tasks.0.K"], "values": [1.0]}},
     "'grid[0].parameters.eta.keys': sets 'levels[0].tasks[0].K' and 'levels.0.tasks.0.K', "
     "the same key"),
])
def test_two_labels_setting_one_key_are_refused(params, message):
    with pytest.raises(ConfigError) as info:
        sweep_from_dict({"grid": [{"experiments": ["constant"], "gains": ["nipid"],
                                   "parameters": params}]})
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_a_run_that_raises_is_a_row_with_its_error(tmp_path):
    text = """
[set]
"simulation.duration" = 0.05
[[grid]]
experiments = ["constant"]
gains = ["fixed"]
[grid.parameters]
"levels.0.tasks.0.frame" = [3, "no_such_frame"]
"""
    out = tmp_path / "out"
    code, _, err = cli("sweep", str(_write(tmp_path, text)), "--out", str(out),
                            "--workers", "0")
    assert code == 0, err
    assert "pinodual: note: 1 of 2 runs failed" in err
    first, second = _rows(out)
    assert first["error"] == "" and first["samples"] == "6"
    assert "no_such_frame" in second["error"] and second["samples"] == ""
    summary = json.loads((out / "summary.json").read_text())
    assert [p["errors"] for p in summary["points"]] == [0, 1]
    assert [p["feasible"] for p in summary["points"]] == [True, False]
