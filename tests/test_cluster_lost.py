"""A Dask cluster that goes away in the middle of a sweep or a seed study: one line, exit 3.

Each test starts its own real cluster (``dask scheduler`` and two ``dask worker``
processes on 127.0.0.1, as ``test_sweep.py`` does) and kills part of it once the
first results are in: the sweep's journal rows are read from the file (polled,
never waited for by a fixed sleep), the seed study's from its progress lines.
The runs still running then are 2 000 s simulations (about a minute each), so
none of them can finish between the check and the kill.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

import pytest

from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.sweep import JOURNAL, load_sweep, run_point

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
SHORT = [0.05, 0.06]
"""Durations of the runs that finish [s]."""
LONG = [2000.0, 2001.0]
"""Durations of the runs still running when the cluster is killed [s]."""
GUARD_S = 300.0
"""Longest wait for any event (a guard against hanging, not a clock the test races)."""


def _sweep_file(folder: Path, durations: list[float], name: str = "lost.toml") -> Path:
    path = folder / name
    path.write_text(f'name = "lost"\n[[grid]]\nname = "g"\nexperiments = ["constant"]\n'
                    f'gains = ["fixed"]\n[grid.parameters]\n"simulation.duration" = '
                    f"{json.dumps(durations)}\n")
    return path


def _env() -> dict[str, str]:
    paths = [str(ROOT), str(TESTS)] + [p for p in os.environ.get("PYTHONPATH", "").split(
        os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


def _stop(proc: subprocess.Popen) -> None:
    """End a process group this test started: SIGTERM, then SIGKILL after 10 s."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            return
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(GUARD_S)


@contextmanager
def _cluster(tmp: Path) -> Iterator[SimpleNamespace]:
    """A scheduler and two single-threaded workers, each in a process group of its own."""
    scheduler_file = tmp / "scheduler.json"
    procs: list[subprocess.Popen] = []
    logs = [(tmp / f"{n}.log").open("w") for n in ("scheduler", "worker0", "worker1")]
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--scheduler-file", str(scheduler_file), "--no-dashboard",
             "--dashboard-address", "127.0.0.1:0"],
            env=_env(), stdout=logs[0], stderr=subprocess.STDOUT, start_new_session=True))
        deadline = time.monotonic() + GUARD_S
        while not scheduler_file.is_file() or not scheduler_file.read_text().strip():
            assert time.monotonic() < deadline, "the scheduler did not start"
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        for log in logs[1:]:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                 "--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
                env=_env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        from distributed import Client

        with Client(address, timeout=f"{GUARD_S:.0f}s") as client:
            client.wait_for_workers(2, timeout=GUARD_S)
        yield SimpleNamespace(address=address, scheduler=procs[0], workers=procs[1:])
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for log in logs:
            log.close()


def _kill(proc: subprocess.Popen) -> None:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(GUARD_S)


def _journal_rows(tmp: Path, out: Path, count: int, child: subprocess.Popen) -> Path:
    """Poll the partial folder's journal until it holds ``count`` rows; the journal."""
    deadline = time.monotonic() + GUARD_S
    while True:
        journals = list(tmp.glob(f".{out.name}.*.partial/{JOURNAL}"))
        if journals and len(journals[0].read_text().splitlines()) >= 1 + count:
            return journals[0]
        assert child.poll() is None, child.communicate()
        assert time.monotonic() < deadline, "no journal rows"
        time.sleep(0.05)


def _error_line(stderr: str) -> str:
    """The one error line of a command whose other stderr lines are progress."""
    assert "Traceback" not in stderr and "Warning" not in stderr, stderr
    errors = [line for line in stderr.splitlines() if line.startswith("pinodual: error: ")]
    others = [line for line in stderr.splitlines()
              if line and not line.startswith(("pinodual: error: ", "sweep ", "["))]
    assert len(errors) == 1 and not others, stderr
    assert stderr.rstrip().splitlines()[-1] == errors[0]
    return errors[0]


SWEEP_CLI = ("import sys; import pinodual.study.parallel as p; "
             "p.NO_WORKERS_TIMEOUT_S = float(sys.argv[1]); from pinodual.cli import main; "
             "sys.exit(main(sys.argv[2:]))")


@pytest.mark.parametrize("victim", ["scheduler", "workers"])
def test_a_cluster_lost_mid_sweep_keeps_the_journal_and_exits_3(tmp_path, victim):
    sweep = _sweep_file(tmp_path, SHORT + LONG)
    out = tmp_path / "out"
    with _cluster(tmp_path) as cluster:
        # without workers the sweep stops after 2 s; a lost scheduler is seen before that
        timeout = "2" if victim == "workers" else "600"
        child = subprocess.Popen(
            [sys.executable, "-c", SWEEP_CLI, timeout, "sweep", str(sweep), "--out", str(out),
             "--scheduler", cluster.address],
            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True)
        try:
            journal = _journal_rows(tmp_path, out, len(SHORT), child)
            for proc in [cluster.scheduler] if victim == "scheduler" else cluster.workers:
                _kill(proc)
            stdout, stderr = child.communicate(timeout=GUARD_S)
        finally:
            _stop(child)
    assert child.returncode == 3, stderr
    line = _error_line(stderr)
    reason = ("the connection to its scheduler closed" if victim == "scheduler"
              else "no worker was connected for 2 s")
    assert line == (f"pinodual: error: the Dask cluster at {cluster.address} was lost "
                    f"({reason}) after 2 of 4 runs; the 2 finished runs stay in {journal} "
                    "for the same command to resume"), line
    assert stdout == "" and not out.exists()
    # the journal holds the two finished rows, those of the runs computed alone
    specs = load_sweep(sweep).runs
    rows = [json.loads(x)["row"] for x in journal.read_text().splitlines()[1:]]
    assert sorted(rows, key=lambda r: r["run"]) == [run_point(specs[i]) for i in (0, 1)]
    # the same sweep without the long runs resumes from it and equals a fresh sweep
    short = _sweep_file(tmp_path, SHORT)
    resumed = subprocess.run([sys.executable, "-m", "pinodual", "sweep", str(short), "--out",
                              str(out), "--workers", "0"], capture_output=True, text=True,
                             timeout=GUARD_S, env=_env())
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming {out}: 2 of 2 runs already done" in resumed.stderr
    fresh = tmp_path / "fresh"
    subprocess.run([sys.executable, "-m", "pinodual", "sweep", str(short), "--out", str(fresh),
                    "--workers", "0"], capture_output=True, text=True, timeout=GUARD_S,
                   env=_env(), check=True)
    for name in ("runs.csv", "summary.json", "summary.md"):
        assert (out / name).read_bytes() == (fresh / name).read_bytes(), name


def test_a_scheduler_lost_mid_seed_study_is_one_line_and_exit_3(tmp_path):
    out = tmp_path / "results"
    experiments = tmp_path / "experiments"  # the paper's two: 6 main runs, 240 seed runs
    experiments.mkdir()
    for name in ("constant", "sinusoidal"):
        shutil.copy(default_experiment_dir() / f"{name}.toml", experiments)
    with _cluster(tmp_path) as cluster:
        child = subprocess.Popen(
            [sys.executable, "-m", "pinodual", "reproduce", "--out", str(out), "--experiments",
             str(experiments), "--scheduler", cluster.address, "--duration", "1.0", "--seeds",
             "60", "--no-animation"],
            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True)
        seen: list[str] = []
        try:
            deadline = time.monotonic() + GUARD_S
            while not any("seed study" in line for line in seen):
                ready, _, _ = select.select([child.stderr], [], [], 5.0)
                assert time.monotonic() < deadline and child.poll() is None, seen
                if ready:
                    seen.append(child.stderr.readline())
            _kill(cluster.scheduler)  # after the first seed-study run finished
            stdout, stderr = child.communicate(timeout=GUARD_S)
        finally:
            _stop(child)
    assert child.returncode == 3, stderr
    assert stdout == ""
    line = _error_line("".join(seen) + stderr)
    assert line.startswith(f"pinodual: error: the Dask cluster at {cluster.address} was lost "
                           "(the connection to its scheduler closed) after "), line
    assert line.endswith(f"; {out} was not written (a previous folder there is untouched)")
    assert not out.exists() and not list(tmp_path.glob(".results.*")), "nothing written"
