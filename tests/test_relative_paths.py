"""Relative paths are joined once, against the naming file (run, sweep, reproduce, animate).

Every test starts pinodual in the folder ``top``, above the experiments' folder ``work/exp``,
and names files relatively at two levels (``work/exp/csv.toml`` names ``target.csv``). A second
join would read ``work/exp/work/exp/target.csv``: with ``decoy`` that file exists and holds a
different target (a different robot for URDFs), without it it does not. Either way the result
must be the one computed from an experiment that names the same files by absolute path, and
what the results folder records must be that absolute path.
"""

from __future__ import annotations

import base64
import csv
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import umsgpack
from cli_util import cli, run_cli

from pinodual.models.urdf import dual_arm_urdf
from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.results import read_timeseries
from pinodual.study.sweep import JOURNAL

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
DATA = default_experiment_dir()
CONSTANT = (DATA / "constant.toml").read_text()
SECONDARY = 'translation = [0.7, 0.0, 0.5]\nrotation = "initial"'
DURATION = "0.2"
CIRCLE = (DATA / "circle.csv").read_text()
ROBOT = dual_arm_urdf()
DECOY_ROBOT = dual_arm_urdf(offset=(0.0, -0.8, 0.1))  # arm B's base elsewhere


def _moved_circle() -> str:
    """circle.csv with every sample moved by -5 cm along x of {1} (another target)."""
    lines = CIRCLE.strip().splitlines()
    out = [lines[0]]
    for line in lines[1:]:
        cells = line.split(",")
        cells[1] = repr(float(cells[1]) - 0.05)
        out.append(",".join(cells))
    return "\n".join(out) + "\n"


DECOY_CIRCLE = _moved_circle()


def _csv_experiment(name: str, csv_path: str) -> str:
    assert SECONDARY in CONSTANT
    return CONSTANT.replace('name = "constant"', f'name = "{name}"').replace(
        SECONDARY, f"csv = {json.dumps(csv_path)}")


def _urdf_experiment(name: str, urdf_path: str) -> str:
    return CONSTANT.replace('name = "constant"', f'name = "{name}"').replace(
        'preset = "baxter-dh"', f"urdf = {json.dumps(urdf_path)}")


def _tree(top: Path, decoy: bool) -> SimpleNamespace:
    """``top/work/exp``: experiments naming ``target.csv`` and ``robot.urdf`` relatively."""
    exp = top / "work" / "exp"
    exp.mkdir(parents=True)
    (exp / "target.csv").write_text(CIRCLE)
    (exp / "robot.urdf").write_bytes(ROBOT)
    (exp / "csv.toml").write_text(_csv_experiment("csv", "target.csv"))
    (exp / "urdf.toml").write_text(_urdf_experiment("urdf", "robot.urdf"))
    (exp / "constant.toml").write_text(_csv_experiment("constant", "target.csv"))
    (exp / "sinusoidal.toml").write_text((DATA / "sinusoidal.toml").read_text())
    twice = exp / "work" / "exp"  # top / "work/exp" / "work/exp/target.csv"
    if decoy:
        twice.mkdir(parents=True)
        (twice / "target.csv").write_text(DECOY_CIRCLE)
        (twice / "robot.urdf").write_bytes(DECOY_ROBOT)
    # what the reference experiments name by absolute path
    ref = top / "ref"
    ref.mkdir()
    (ref / "decoy.csv").write_text(DECOY_CIRCLE)
    (ref / "decoy.urdf").write_bytes(DECOY_ROBOT)
    return SimpleNamespace(top=top, exp=exp, twice=twice, ref=ref,
                           csv=(exp / "target.csv").resolve(),
                           urdf=(exp / "robot.urdf").resolve())


def _absolute(tree: SimpleNamespace, kind: str, decoy: bool = False) -> Path:
    """An experiment naming the real file (or the decoy's content) by absolute path."""
    if kind == "csv":
        target = tree.ref / "decoy.csv" if decoy else tree.csv
        text = _csv_experiment("csv", str(target))
    else:
        target = tree.ref / "decoy.urdf" if decoy else tree.urdf
        text = _urdf_experiment("urdf", str(target))
    path = tree.ref / f"{kind}{'-decoy' if decoy else ''}.toml"
    path.write_text(text)
    return path


def _run_in_process(config: Path, out: Path, gains: str = "fixed") -> Path:
    code, _, err = cli("run", str(config), "--gains", gains, "--out", str(out),
                       "--duration", DURATION)
    assert code == 0, err
    return out


def _assert_same_series(a: Path, b: Path) -> None:
    ha, ta = read_timeseries(a)
    hb, tb = read_timeseries(b)
    assert ha == hb
    np.testing.assert_array_equal(ta, tb)


def _assert_other_series(a: Path, b: Path) -> None:
    ha, ta = read_timeseries(a)
    hb, tb = read_timeseries(b)
    assert ha == hb and ta.shape == tb.shape
    assert not np.array_equal(ta, tb)


def _assert_recorded(recorded: str, expected: Path) -> None:
    """An absolute, normalised path: the file that was meant."""
    assert os.path.isabs(recorded) and os.path.normpath(recorded) == recorded, recorded
    assert Path(recorded) == expected


def _recorded(cfg: dict, kind: str) -> list[str]:
    if kind == "csv":
        return [cfg["levels"][1]["tasks"][0]["target"]["csv"]]
    return [cfg["robot"]["urdf"], cfg["model"]["urdf"]]


# --- pinodual run -----------------------------------------------------------------------
@pytest.mark.parametrize("decoy", [True, False], ids=["decoy", "no-decoy"])
@pytest.mark.parametrize("kind", ["csv", "urdf"])
def test_run_from_another_folder_reads_the_file_next_to_the_experiment(tmp_path, kind, decoy):
    tree = _tree(tmp_path, decoy)
    proc = run_cli("run", f"work/exp/{kind}.toml", "--gains", "fixed", "--out", "out",
                   "--duration", DURATION, cwd=tree.top)
    assert proc.returncode == 0, proc.stderr
    reference = _run_in_process(_absolute(tree, kind), tmp_path / "reference")
    _assert_same_series(tree.top / "out", reference)
    cfg = json.loads((tree.top / "out" / "metrics.json").read_text())["config"]
    for recorded in _recorded(cfg, kind):
        _assert_recorded(recorded, tree.csv if kind == "csv" else tree.urdf)
    if decoy:  # the decoy would have changed the result
        other = _run_in_process(_absolute(tree, kind, decoy=True), tmp_path / "decoy")
        _assert_other_series(tree.top / "out", other)


# --- pinodual animate -------------------------------------------------------------------
_UUID = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")


def _scene(html: Path) -> list:
    """The page's recorded meshcat commands, each random object id replaced by its rank."""
    body = html.read_text().split("var pinodualCommands = [", 1)[1].split("\n];", 1)[0]
    ids: dict[str, int] = {}

    def plain(node):
        if isinstance(node, dict):
            return {k: plain(v) for k, v in node.items()}
        if isinstance(node, list):
            return [plain(v) for v in node]
        if isinstance(node, str) and _UUID.match(node):
            return ids.setdefault(node, len(ids))
        return node

    out = []
    for line in body.split(",\n"):
        line = line.strip()
        if line.startswith('"'):
            out.append(plain(umsgpack.unpackb(base64.b64decode(json.loads(line)))))
        elif line:
            out.append(json.loads(line))
    assert len(out) > 10
    return out


def test_animate_from_any_folder_draws_the_robot_the_run_used(tmp_path):
    tree = _tree(tmp_path, decoy=True)
    proc = run_cli("run", "work/exp/urdf.toml", "--gains", "fixed", "--out", "run",
                   "--duration", DURATION, cwd=tree.top)
    assert proc.returncode == 0, proc.stderr
    assert not (tree.top / "run" / "model.urdf").exists()  # metrics.json rebuilds the robot
    # another folder holding other robots where a relative record would lead
    other = tree.top / "other"
    for folder in (other / "work" / "exp", other / "work" / "exp" / "work" / "exp"):
        folder.mkdir(parents=True)
        (folder / "robot.urdf").write_bytes(DECOY_ROBOT)
    for cwd, run_dir, page in ((tree.top, "run", "here.html"),
                               (other, "../run", "../there.html")):
        proc = run_cli("animate", run_dir, "--out", page, cwd=cwd)
        assert proc.returncode == 0, proc.stderr
    # the reference: the same run from an experiment with an absolute URDF path
    for name, decoy in (("reference", False), ("decoy", True)):
        run = _run_in_process(_absolute(tree, "urdf", decoy), tmp_path / name / "run")
        code, _, err = cli("animate", str(run), "--out", str(tmp_path / f"{name}.html"))
        assert code == 0, err
    here = _scene(tree.top / "here.html")
    assert _scene(tree.top / "there.html") == here
    assert _scene(tmp_path / "reference.html") == here
    assert _scene(tmp_path / "decoy.html") != here


# --- pinodual sweep ---------------------------------------------------------------------
SWEEP = """
name = "paths"
[[grid]]
experiments = [{csv}, {urdf}]
gains = ["fixed", "nipid"]
seeds = [0]
[grid.parameters]
K2 = {{ keys = ["levels[1].tasks[0].K"], values = [2.0, 3.0] }}

[[grid]]                    # a path set by the sweep: relative to the experiment's folder
name = "set"
experiments = [{csv}]
gains = ["fixed"]
[grid.parameters]
target = {{ keys = ["levels[1].tasks[0].target.csv"], values = [{target}] }}
"""
SWEEP_RUNS = 9
# the figure of grid "set" has one tick, an absolute path in the reference: too long to lay out
LONG_TICK = pytest.mark.filterwarnings("ignore:Tight layout not applied:UserWarning")


def _sweep_file(path: Path, csv_toml: str, urdf_toml: str, target: str = "target.csv") -> Path:
    path.write_text(SWEEP.format(csv=json.dumps(csv_toml), urdf=json.dumps(urdf_toml),
                                 target=json.dumps(target)))
    return path


def _rows(folder: Path) -> list[dict[str, str]]:
    """The rows of runs.csv, without the column of the swept path (as the file names it)."""
    with (folder / "runs.csv").open(newline="") as fh:
        return [{k: v for k, v in row.items() if k != "target"} for row in csv.DictReader(fh)]


def _reference_sweep(tree: SimpleNamespace, decoy: bool, out: Path) -> list[dict[str, str]]:
    path = _sweep_file(tree.ref / f"sweep{'-decoy' if decoy else ''}.toml",
                       str(_absolute(tree, "csv", decoy)), str(_absolute(tree, "urdf", decoy)),
                       str(tree.ref / "decoy.csv" if decoy else tree.csv))
    code, _, err = cli("sweep", str(path), "--out", str(out), "--workers", "0",
                       "--duration", DURATION)
    assert code == 0, err
    return _rows(out)


def _assert_sweep_records_absolute_paths(tree: SimpleNamespace, out: Path) -> None:
    config = json.loads((out / "config.json").read_text())
    exps = config["grids"][0]["experiments"]
    _assert_recorded(exps["csv"]["source"], (tree.exp / "csv.toml").resolve())
    _assert_recorded(exps["urdf"]["source"], (tree.exp / "urdf.toml").resolve())
    _assert_recorded(exps["csv"]["config"]["levels"][1]["tasks"][0]["target"]["csv"], tree.csv)
    _assert_recorded(exps["urdf"]["config"]["robot"]["urdf"], tree.urdf)


@LONG_TICK
@pytest.mark.parametrize("decoy", [True, False], ids=["decoy", "no-decoy"])
def test_sweep_from_another_folder_reads_the_files_next_to_the_experiments(tmp_path, decoy):
    tree = _tree(tmp_path, decoy)
    sweep = _sweep_file(tree.top / "work" / "sweep.toml", "exp/csv.toml", "exp/urdf.toml")
    proc = run_cli("sweep", "work/sweep.toml", "--out", "out", "--workers", "0",
                   "--duration", DURATION, cwd=tree.top)
    assert proc.returncode == 0, proc.stderr
    assert "failed" not in proc.stderr
    rows = _rows(tree.top / "out")
    assert len(rows) == SWEEP_RUNS and all(r["error"] == "" for r in rows)
    assert rows == _reference_sweep(tree, False, tmp_path / "reference")
    _assert_sweep_records_absolute_paths(tree, tree.top / "out")
    assert (tree.top / "out" / "sweep.toml").read_text() == sweep.read_text()  # as given
    if decoy:
        other = _reference_sweep(tree, True, tmp_path / "decoy")
        assert [r["tasks.k.final_translation"] for r in other] != \
            [r["tasks.k.final_translation"] for r in rows]


# --- pinodual reproduce --experiments DIR -----------------------------------------------
@pytest.mark.parametrize("decoy", [True, False], ids=["decoy", "no-decoy"])
def test_reproduce_from_another_folder_reads_the_files_next_to_the_experiments(tmp_path, decoy):
    tree = _tree(tmp_path, decoy)
    proc = run_cli("reproduce", "--experiments", "work/exp", "--out", "out", "--duration",
                   DURATION, "--seeds", "1", "--no-animation", cwd=tree.top)
    assert proc.returncode == 0, proc.stderr
    absolute = tree.ref / "constant.toml"
    absolute.write_text(_csv_experiment("constant", str(tree.csv)))
    for gains in ("fixed", "nipid"):
        run = tree.top / "out" / f"constant-{gains}"
        _assert_same_series(run, _run_in_process(absolute, tmp_path / f"ref-{gains}", gains))
        cfg = json.loads((run / "metrics.json").read_text())["config"]
        _assert_recorded(_recorded(cfg, "csv")[0], tree.csv)
    if decoy:
        other = _run_in_process(_absolute(tree, "csv", decoy=True), tmp_path / "decoy")
        _assert_other_series(tree.top / "out" / "constant-fixed", other)


# --- a Dask worker in another folder ----------------------------------------------------
def _env() -> dict[str, str]:
    paths = [str(ROOT), str(TESTS)] + [p for p in os.environ.get("PYTHONPATH", "").split(
        os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


def _stop(proc: subprocess.Popen) -> None:
    """End a process group this module started: SIGTERM, then SIGKILL after 10 s."""
    import signal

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
def worker_elsewhere(tmp_path_factory):
    """A Dask scheduler and one worker whose current folder holds other files at the
    relative paths (``work/exp/target.csv``, ``work/exp/work/exp/target.csv``, ...)."""
    tmp = tmp_path_factory.mktemp("dask")
    elsewhere = tmp / "elsewhere"
    for folder in (elsewhere / "work" / "exp", elsewhere / "work" / "exp" / "work" / "exp"):
        folder.mkdir(parents=True)
        (folder / "target.csv").write_text(DECOY_CIRCLE)
        (folder / "robot.urdf").write_bytes(DECOY_ROBOT)
    scheduler_file = tmp / "scheduler.json"
    procs: list[subprocess.Popen] = []
    logs = [(tmp / f"{n}.log").open("w") for n in ("scheduler", "worker")]
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(scheduler_file), "--no-dashboard",
             "--dashboard-address", "127.0.0.1:0"],
            env=_env(), stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True))
        deadline = time.monotonic() + 120
        while not scheduler_file.is_file() or not scheduler_file.read_text().strip():
            assert time.monotonic() < deadline, "the scheduler did not start"
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
             "--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
            cwd=elsewhere, env=_env(), stdout=logs[1], stderr=subprocess.STDOUT,
            start_new_session=True))
        from distributed import Client

        with Client(address, timeout="120s") as client:
            client.wait_for_workers(1, timeout=120)
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for log in logs:
            log.close()


@LONG_TICK
def test_sweep_on_a_worker_in_another_folder_reads_the_same_files(tmp_path, worker_elsewhere):
    tree = _tree(tmp_path, decoy=True)
    _sweep_file(tree.top / "work" / "sweep.toml", "exp/csv.toml", "exp/urdf.toml")
    proc = run_cli("sweep", "work/sweep.toml", "--out", "out", "--scheduler", worker_elsewhere,
                   "--duration", DURATION, cwd=tree.top)
    assert proc.returncode == 0, proc.stderr
    rows = _rows(tree.top / "out")
    assert len(rows) == SWEEP_RUNS and all(r["error"] == "" for r in rows)
    assert rows == _reference_sweep(tree, False, tmp_path / "reference")
    _assert_sweep_records_absolute_paths(tree, tree.top / "out")


# --- a file a worker cannot see: the sweep stops, the journal is kept ------------------
HIDE_AFTER_LOADING = """
import os, sys
import pinodual.study.sweep as sweep
from pinodual.cli import main

checked = sweep.load_sweep

def load_then_hide(*args, **kwargs):
    loaded = checked(*args, **kwargs)  # every file read and checked here
    os.remove(sys.argv[1])             # ... and gone for the runs
    return loaded

sweep.load_sweep = load_then_hide
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("where", ["serial", "dask"])
def test_a_file_a_worker_cannot_see_stops_the_sweep_and_keeps_the_journal(tmp_path, where,
                                                                          request):
    tree = _tree(tmp_path, decoy=False)
    # runs 0 and 2 (constant) name no file; runs 1 and 3 read the CSV target
    (tree.top / "work" / "sweep.toml").write_text(
        '[[grid]]\nexperiments = ["constant", "exp/csv.toml"]\ngains = ["fixed", "nipid"]\n'
        'seeds = [0]\n')
    flags = ["--workers", "0"] if where == "serial" else \
        ["--scheduler", request.getfixturevalue("worker_elsewhere")]
    args = ["sweep", "work/sweep.toml", "--out", "out", "--duration", DURATION]
    proc = subprocess.run([sys.executable, "-c", HIDE_AFTER_LOADING, str(tree.csv), *args,
                           *flags], cwd=tree.top, env=_env(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and errors[0] == proc.stderr.splitlines()[-1], proc.stderr
    assert errors[0].startswith("pinodual: error: work/sweep.toml: ")
    assert f"cannot read {tree.csv}" in errors[0]
    assert "'levels[1].tasks[0].target.csv'" in errors[0]
    done = "1 of 4" if where == "serial" else "of 4"
    assert f"{done} runs done, kept for the same command to resume" in errors[0]
    assert not (tree.top / "out").exists()
    partials = list(tree.top.glob(".out.*.partial"))
    assert len(partials) == 1
    journal = (partials[0] / JOURNAL).read_text().splitlines()
    assert "pinodual_sweep_journal" in json.loads(journal[0])
    if where == "serial":  # runs 0 (constant, fixed) and 1 (csv, fixed) in order: 0 is done
        assert len(journal) == 2 and json.loads(journal[1])["row"]["experiment"] == "constant"
    # the file is back: the same command resumes and gives the sweep that never stopped
    tree.csv.write_text(CIRCLE)
    proc = run_cli(*args, *flags, cwd=tree.top)
    assert proc.returncode == 0, proc.stderr
    if where == "serial":
        assert "1 of 4 runs already done" in proc.stderr
    code, _, err = cli("sweep", str(tree.top / "work" / "sweep.toml"), "--out",
                       str(tmp_path / "reference"), "--workers", "0", "--duration", DURATION)
    assert code == 0, err
    assert _rows(tree.top / "out") == _rows(tmp_path / "reference")
    assert not list(tree.top.glob(".out.*"))
