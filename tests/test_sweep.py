"""pinodual sweep and the Dask engine: grids, identical results on a real cluster, resume, retry.

A real Dask cluster (``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1) is started as subprocesses once for the module.
"""

from __future__ import annotations

import copy
import csv
import json
import os
import select
import shutil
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
from pinodual.study.sweep import (
    JOURNAL,
    JOURNAL_MAX_BYTES,
    JOURNAL_MAX_LINE,
    load_sweep,
    read_journal,
    run_sweep,
    sweep_from_dict,
)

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
SWEEP_CHILD = "import sweep_helpers; sweep_helpers.sweep_child()"
FULL_DISK_CHILD = "import sweep_helpers; sweep_helpers.full_disk_child()"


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
            proc.wait(120)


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
        deadline = time.monotonic() + 120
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

        with Client(address, timeout="120s") as client:
            client.wait_for_workers(2, timeout=120)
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
    # events, not time: the child prints READY when run STOP_AT starts (runs before it
    # journaled), the test checks the journal, sends SIGINT, and the child, which waits
    # for it, stops with a KeyboardInterrupt
    out = tmp_path / "resumed"
    with (tmp_path / "child.err").open("w+") as err:
        proc = subprocess.Popen([sys.executable, "-c", SWEEP_CHILD, str(serial_small.path),
                                 str(out), "wait_for_sigint"],
                                env=_env(), stdout=subprocess.PIPE, stderr=err, text=True,
                                start_new_session=True)
        try:
            ready, _, _ = select.select([proc.stdout], [], [], 300)  # a guard, not a clock
            line = proc.stdout.readline() if ready else ""
            assert line == sweep_helpers.READY + "\n", (line, err.seek(0), err.read())
            (partial,) = tmp_path.glob(".resumed.*.partial")
            journal = (partial / JOURNAL).read_text().splitlines()
            assert len(journal) == 1 + sweep_helpers.STOP_AT  # header + the finished runs
            assert [json.loads(x)["row"]["run"] for x in journal[1:]] == list(
                range(sweep_helpers.STOP_AT))
            proc.send_signal(signal.SIGINT)
            proc.wait(120)
        finally:
            _stop(proc)
        err.seek(0)
        stderr = err.read()
    assert proc.returncode != 0 and "KeyboardInterrupt" in stderr, stderr
    assert not out.exists()
    assert list(tmp_path.glob(".resumed.*.partial")) == [partial]
    assert (partial / JOURNAL).read_text().splitlines() == journal
    proc = run_cli("sweep", str(serial_small.path), "--out", str(out), "--workers", "0",
                   timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"resuming {out}: {sweep_helpers.STOP_AT} of {SMALL_RUNS} runs already done" \
        in proc.stderr
    assert "pinodual: note" not in proc.stderr
    assert f"{SMALL_RUNS - sweep_helpers.STOP_AT} run now" in proc.stdout
    for name in ("runs.csv", "summary.json", "summary.md"):
        assert (out / name).read_bytes() == (serial_small.out / name).read_bytes(), name
    assert not list(tmp_path.glob(".resumed.*")), "the partial folder is gone"
    assert not (out / JOURNAL).exists()


# --- resume: what the journal may hold ---------------------------------------------------
TINY = """
name = "tiny"
[set]
"simulation.duration" = 0.1
[[grid]]
name = "t"
experiments = ["constant"]
gains = ["fixed", "nipid"]
seeds = 2
[grid.parameters]
K2 = { keys = ["levels[1].tasks[0].K"], values = [1.0, 3.0] }
"""
TINY_RUNS = 2 + 2 * 2  # fixed: two points; nipid: two points x two seeds
TINY_STOP = 4
"""Runs 0..3 (both fixed rows, the nipid rows of K2 = 1.0) are journaled when it stops."""


def _interrupt(sweep_file: Path, out: Path, stop_at: int) -> Path:
    """Run the sweep in a child that stops itself (KeyboardInterrupt) at run ``stop_at``.

    Returns its partial folder: the child has ended, so the next sweep into
    ``out`` takes its journal.
    """
    proc = subprocess.run([sys.executable, "-c", SWEEP_CHILD, str(sweep_file), str(out),
                           "stop_at"], env={**_env(), sweep_helpers.STOP_ENV: str(stop_at)},
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "KeyboardInterrupt" in proc.stderr, proc.stderr
    (partial,) = out.parent.glob(f".{out.name}.*.partial")
    assert len((partial / JOURNAL).read_text().splitlines()) == 1 + stop_at
    return partial


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """TINY: its fresh results, and the partial folder of a sweep stopped at TINY_STOP."""
    tmp = tmp_path_factory.mktemp("tiny")
    path = _write(tmp, TINY, "tiny.toml")
    fresh = tmp / "fresh"
    run_sweep(load_sweep(path), fresh)
    partial = _interrupt(path, tmp / "stopped", TINY_STOP)
    return SimpleNamespace(path=path, fresh=fresh, partial=partial)


def _journal_copy(tiny, tmp_path: Path) -> tuple[Path, Path]:
    """(out, journal): the stopped sweep's partial folder, copied next to ``out``."""
    out = tmp_path / "out"
    partial = tmp_path / ".out.copy0001.partial"
    shutil.copytree(tiny.partial, partial)
    return out, partial / JOURNAL


def _same_results(out: Path, fresh: Path) -> None:
    for name in ("runs.csv", "summary.json", "summary.md"):
        assert (out / name).read_bytes() == (fresh / name).read_bytes(), name


def _edit_row(journal: Path, run: int, edit) -> None:
    """Apply ``edit`` to the row of ``run`` in the journal (a line, rewritten with NaN allowed)."""
    header, *lines = journal.read_text().splitlines()
    out = [header]
    for line in lines:
        entry = json.loads(line)
        if entry["row"]["run"] == run:
            edit(entry["row"])
            line = json.dumps(entry)  # NaN and Infinity as JavaScript writes them
        out.append(line)
    journal.write_text("\n".join(out) + "\n")


def _edit_line(journal: Path, run: int, replace) -> None:
    """Replace the journal line of ``run`` by ``replace(line)``."""
    header, *lines = journal.read_text().splitlines()
    lines = [replace(x) if json.loads(x)["row"]["run"] == run else x for x in lines]
    journal.write_bytes("\n".join([header, *lines]).encode("utf-8", "surrogateescape") + b"\n")


def _drop(key):
    return lambda row: row.pop(key)


def _put(**values):
    return lambda row: row.update({k.replace("__", "."): v for k, v in values.items()})


ROW_EDITS = {
    "converged is a string": _put(converged="maybe"),
    "converged is 1": _put(converged=1),
    "a metric is NaN": _put(secondary__iae_translation=float("nan")),
    "a metric is infinite": _put(primary__final_rotation=float("inf")),
    "a metric is negative": _put(tasks__R__rms_translation=-1e-3),
    "a metric is an integer": _put(secondary__iae_translation=1),
    "a metric is a string": _put(secondary__iae_translation="0.1"),
    "samples is a bool": _put(samples=True),
    "samples is a float": _put(samples=11.0),
    "a count is negative": _put(velocity_scaled_samples=-1),
    "a task flag is a number": _put(tasks__k__converged=0),
    "error is a number": _put(error=1),
    "an error beside metrics": _put(error="boom"),
    "a column is missing": _drop("samples"),
    "a task column is missing": _drop("tasks.R.converged"),
    "the label is missing": _drop("K2"),
    "an extra column": _put(colour=1),
    "the label says another value": _put(K2=2.0),
    "the label is an integer": _put(K2=1),
    "another seed": _put(seed=7),
    "no seed": _put(seed=None),
    "another experiment": _put(experiment="sinusoidal"),
    "another gains": _put(gains="fixed"),
    "run is negative": _put(run=-1),
}
LINE_EDITS = {
    "not JSON": lambda line: line[: len(line) // 2],
    "not UTF-8": lambda line: line.replace('"grid"', '"gr\udcffid"'),
    "no row": lambda line: json.dumps({"key": json.loads(line)["key"]}),
    "a row that is a list": lambda line: json.dumps({"key": json.loads(line)["key"],
                                                     "row": [1]}),
    "an extra field": lambda line: line[:-1] + ', "x": 1}',
    "too long": lambda line: line[:-1] + ', "x": "' + "x" * JOURNAL_MAX_LINE + '"}',
    "nested too deeply": lambda line: "[" * 100_000 + "]" * 100_000,
}


@pytest.mark.parametrize("case", sorted(ROW_EDITS) + sorted(LINE_EDITS))
def test_a_bad_journal_row_is_recomputed(tiny, tmp_path, case):
    out, journal = _journal_copy(tiny, tmp_path)
    if case in ROW_EDITS:
        _edit_row(journal, 2, ROW_EDITS[case])
    else:
        _edit_line(journal, 2, LINE_EDITS[case])
    notes: list[str] = []
    summary = run_sweep(load_sweep(tiny.path), out, note=notes.append)
    assert (summary["resumed"], summary["recomputed"]) == (TINY_STOP - 1, 1)
    assert notes == ["1 journal row was invalid and is recomputed"]
    _same_results(out, tiny.fresh)
    assert not journal.parent.exists()


def test_invalid_journal_rows_are_one_note_on_resume(tiny, tmp_path):
    out, journal = _journal_copy(tiny, tmp_path)
    _edit_row(journal, 0, ROW_EDITS["converged is a string"])
    _edit_row(journal, 2, ROW_EDITS["a metric is NaN"])
    _edit_row(journal, 3, ROW_EDITS["a column is missing"])
    with journal.open("a") as fh:
        fh.write("{not json\n")
        fh.write('{"key": "cut sho')  # a last line cut short: not counted
    proc = run_cli("sweep", str(tiny.path), "--out", str(out), "--workers", "0", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    said = [x for x in proc.stderr.splitlines() if x.startswith("pinodual: ")]
    assert said == [f"pinodual: resuming {out}: 1 of {TINY_RUNS} runs already done",
                    "pinodual: note: 4 journal rows were invalid and are recomputed"]
    _same_results(out, tiny.fresh)


@pytest.mark.parametrize("kind", ["fifo", "link_to_dev_zero", "sparse_20_GiB", "directory"])
def test_a_journal_that_is_no_small_regular_file_is_ignored(tiny, tmp_path, kind):
    out, journal = _journal_copy(tiny, tmp_path)
    journal.unlink()
    if kind == "fifo":
        os.mkfifo(journal)
        why = "is a FIFO, not a regular file"
    elif kind == "link_to_dev_zero":
        journal.symlink_to("/dev/zero")
        why = "is a symbolic link, not a regular file"
    elif kind == "directory":
        journal.mkdir()
        why = "is a directory, not a regular file"
    else:
        with journal.open("wb") as fh:
            fh.truncate(20 << 30)  # sparse: 20 GiB long, nothing on disk
        why = f"is larger than {JOURNAL_MAX_BYTES} bytes"
    # a journal that is read would hang (FIFO) or fill the memory: the timeout ends it
    proc = run_cli("sweep", str(tiny.path), "--out", str(out), "--workers", "0", timeout=120)
    assert proc.returncode == 0, proc.stderr
    said = [x for x in proc.stderr.splitlines() if x.startswith("pinodual: ")]
    assert said == [f"pinodual: note: journal {journal} {why}: not read, its runs are "
                    "recomputed"]
    assert f"{TINY_RUNS} run now" in proc.stdout
    _same_results(out, tiny.fresh)
    if kind == "sparse_20_GiB":  # a regular file where pinodual wrote its journal: removed
        assert not journal.parent.exists()
    else:  # something pinodual did not write took the journal's place: it is left alone
        assert sorted(os.listdir(journal.parent)) == [JOURNAL]
        assert os.path.lexists(journal)


@pytest.mark.parametrize("where", ["journal:2", "files"])
def test_a_full_disk_keeps_the_journal_with_its_finished_rows(tiny, tmp_path, where):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-c", FULL_DISK_CHILD, "sweep", str(tiny.path),
                           "--out", str(out), "--workers", "0"],
                          env={**_env(), sweep_helpers.FULL_ENV: where}, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    kept = 2 if where == "journal:2" else TINY_RUNS
    (partial,) = tmp_path.glob(".out.*.partial")
    said = [x for x in proc.stderr.splitlines() if x.startswith("pinodual: ")]
    assert len(said) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert said[0].startswith("pinodual: error: cannot write "), said
    assert said[0].endswith(f": No space left on device (ENOSPC); the {kept} finished runs "
                            f"stay in {partial / JOURNAL} for the next sweep into {out} to "
                            "resume"), said
    assert not out.exists()
    lines = (partial / JOURNAL).read_text().splitlines()
    assert [json.loads(x)["row"]["run"] for x in lines[1:]] == list(range(kept))
    summary = run_sweep(load_sweep(tiny.path), out)
    assert (summary["resumed"], summary["recomputed"]) == (kept, 0)
    _same_results(out, tiny.fresh)
    assert not partial.exists()


def test_a_resume_recomputes_the_runs_whose_csv_target_changed(tmp_path):
    base = (default_experiment_dir() / "constant.toml").read_text()
    target = base[base.index("[levels.tasks.target]  # T*_12"):base.index("[nipid]")]
    (tmp_path / "track.toml").write_text(
        base.replace('name = "constant"', 'name = "track"').replace(
            target, '[levels.tasks.target]\ncsv = "track.csv"\n\n'))
    csv_path = tmp_path / "track.csv"

    def track(y: float) -> str:
        return f"t,x,y,z,roll,pitch,yaw\n0,0.7,0,0.5,0,0,0\n1,0.7,{y},0.5,0,0,0\n"

    text = ('[set]\n"simulation.duration" = 0.1\n[[grid]]\nexperiments = ["constant", '
            '"track.toml"]\ngains = ["fixed"]\n[grid.parameters]\n'
            'K2 = { keys = ["levels[1].tasks[0].K"], values = [1.0, 3.0] }\n')
    path = _write(tmp_path, text, "csv.toml")
    csv_path.write_text(track(0.1))
    out = tmp_path / "out"
    partial = _interrupt(path, out, 3)  # runs 0 (constant), 1 (track), 2 (constant)
    old = {row["run"]: row for row in read_journal(partial / JOURNAL).values()}
    csv_path.write_text(track(0.2))  # the same path, other contents
    summary = run_sweep(load_sweep(path), out)
    fresh = tmp_path / "fresh"
    run_sweep(load_sweep(path), fresh)
    assert summary["resumed"] == 2  # the two runs of "constant"
    _same_results(out, fresh)
    rows = _rows(fresh)
    assert [r["experiment"] for r in rows] == ["constant", "track", "constant", "track"]
    # the stale row of run 1 would have been wrong
    assert float(rows[1]["secondary.iae_translation"]) != old[1]["secondary.iae_translation"]
    assert float(rows[0]["secondary.iae_translation"]) == old[0]["secondary.iae_translation"]


def test_run_keys_follow_the_contents_of_the_files_a_run_reads(tmp_path):
    base = (default_experiment_dir() / "constant.toml").read_text()
    robot = base[base.index("[robot]"):base.index("[simulation]")]
    target = base[base.index("[levels.tasks.target]  # T*_12"):base.index("[nipid]")]
    two = ('name = "two"\n[[joints]]\na = 0.3\nalpha = 0.0\nd = 0.1\n'
           '[[joints]]\na = 0.2\nalpha = 0.5\nd = 0.0\nlower = -1.0\nupper = 1.0\n')
    files = {"two.toml": two, "dual.urdf": (ROOT / "urdf" / "dual_baxter.urdf").read_text(),
             "track.csv": "t,x,y,z,roll,pitch,yaw\n0,0.7,0,0.5,0,0,0\n1,0.7,0.1,0.5,0,0,0\n"}
    exps = {"dh": base.replace(robot, '[robot]\ndh = "two.toml"\nq0 = [0.1, 0.2]\n\n'),
            "urdf": base.replace(robot, '[robot]\nurdf = "dual.urdf"\n'
                                 'q0 = [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0]\n\n'),
            "csv": base.replace(target, '[levels.tasks.target]\ncsv = "track.csv"\n\n'),
            "constant": base}
    for name, text in exps.items():
        (tmp_path / f"{name}.toml").write_text(text.replace('name = "constant"',
                                                            f'name = "{name}"'))
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    path = _write(tmp_path, '[[grid]]\nexperiments = ["dh.toml", "urdf.toml", "csv.toml", '
                  '"constant.toml"]\ngains = ["fixed"]\n', "keys.toml")

    def keys() -> dict[str, str]:
        return {r.experiment.name: r.key for r in load_sweep(path).runs}

    first = keys()
    assert keys() == first
    for name, exp in (("two.toml", "dh"), ("dual.urdf", "urdf"), ("track.csv", "csv")):
        before = keys()
        (tmp_path / name).write_text(files[name] + "\n")  # one byte more, the same numbers
        after = keys()
        assert after[exp] != before[exp], name
        assert {k: v for k, v in after.items() if k != exp} == \
            {k: v for k, v in before.items() if k != exp}, name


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
