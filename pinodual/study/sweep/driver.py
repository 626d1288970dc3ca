"""Running a sweep: every run through the Dask engine or in this process, into its folder.

:func:`run_sweep` connects to the cluster (:mod:`pinodual.study.parallel`),
takes the rows an interrupted sweep left in the journal of its partial folder
(:mod:`pinodual.study.sweep.resume`), runs the others with
:func:`~pinodual.study.sweep.run.run_point`, journals each row as it comes,
and writes the results folder (:mod:`pinodual.study.sweep.outputs`) like every
pinodual results folder: built under a hidden partial name and renamed into
place at the end. An error after the journal is opened keeps the partial
folder, and its journal, for the next sweep into the same folder.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pinodual.exceptions import ConfigError, ResultsError
from pinodual.io import atomic_dir, check_output_dir, os_reason, remove_written
from pinodual.study.parallel import Cluster, ClusterLost, connect, run_tasks
from pinodual.study.sweep.journal import JOURNAL, Journal
from pinodual.study.sweep.outputs import write_results
from pinodual.study.sweep.resume import Recovered, recover, recovery_note
from pinodual.study.sweep.run import run_point
from pinodual.study.sweep.spec import RunSpec, Sweep

__all__ = ["run_sweep"]


class _Kept(BaseException):
    """An error raised by a started sweep, carried out of :func:`~pinodual.io.atomic_dir`.

    ``atomic_dir`` removes its partial folder when its body raises an
    ``Exception`` but keeps it, marked, when the body is interrupted (any
    other ``BaseException``); a sweep's partial folder holds its journal, so
    an error after the first run keeps it like an interruption does.
    """

    def __init__(self, error: Exception, journal: Path, rows: int) -> None:
        super().__init__(error)
        self.error = error
        self.journal = journal
        self.rows = rows


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    cluster: Cluster | None = None,
    progress: Callable[[int, int], None] | None = None,
    run: Callable[[RunSpec], dict[str, Any]] = run_point,
    note: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every run of ``sweep`` and write the results folder ``out``.

    ``out`` gets ``runs.csv`` (one row per run, in grid order; see
    :func:`~pinodual.study.sweep.run.run_point`), ``summary.json`` and
    ``summary.md`` (see :func:`pinodual.study.sweep_summary.summarise`), one
    figure per grid and gain provider, ``config.json`` (each grid's experiments
    as run, after the fixed overrides, its gains, parameters and seeds, and the
    package versions), ``sweep.toml`` (the sweep file as given) and the manifest. The
    folder is written like every pinodual results folder (built under a
    hidden partial name, renamed into place at the end, an existing folder
    replaced only if pinodual wrote it). While it runs, the partial folder
    keeps a journal of the finished rows; a sweep into the same ``out`` after
    an interruption or an error takes the rows of runs that are still in the
    grid, unchanged, from there, checks each one field by field, and runs only
    the others (see ``docs/sweeps.md``).

    Args:
        sweep: The sweep (:func:`~pinodual.study.sweep.loading.load_sweep`).
        out: The results folder.
        cluster: Where the runs go (default: serially in this process).
        progress: Called as ``progress(done, total)`` after each run (and once
            before the first, with the resumed count).
        run: The run function (a top-level function of a :class:`RunSpec`).
        note: Called once, after the first ``progress``, with one line when
            journal rows were invalid or a journal could not be read
            ("2 journal rows were invalid and are recomputed").

    Returns:
        The summary (also in ``summary.json``) with ``"resumed"``: the number of
        rows taken from an interrupted sweep, and ``"recomputed"``: the number
        of invalid journal rows.

    Raises:
        ConfigError: The cluster cannot be reached, or a run raised one (a file
            a worker cannot see, see :func:`~pinodual.study.sweep.run.run_point`): the
            sweep stops.
        ClusterLost: The Dask cluster went away in the middle of the sweep (its
            scheduler, or every worker, see :func:`~pinodual.study.parallel.run_tasks`):
            the message names the journal that keeps the finished rows.
        ResultsError: ``out`` is refused or cannot be written (a full disk:
            the message names the journal that keeps the finished rows).
        Any error after the journal is opened leaves the partial folder and
        its journal in place for the next sweep into ``out`` to resume.
    """
    cluster = cluster or Cluster()
    target = check_output_dir(out, flag="results folder")
    runs = list(sweep.runs)
    with connect(cluster) as client:
        recovered = recover(target, runs)
        try:
            with atomic_dir(target) as tmp:
                journal: Journal | None = None
                try:
                    journal = Journal(tmp / JOURNAL)
                    summary = _run_into(tmp, sweep, runs, client, journal, recovered,
                                        progress, run, note)
                except Exception as exc:
                    raise _Kept(exc, tmp / JOURNAL, journal.rows if journal else 0) from exc
        except _Kept as kept:
            error = kept.error
            if isinstance(error, ClusterLost):  # the scheduler or every worker went away
                rows = f"the {kept.rows} finished run{'' if kept.rows == 1 else 's'}"
                raise ClusterLost(f"{error}; {rows} stay in {kept.journal} for the same "
                                  "command to resume", error.done, error.total) from None
            if isinstance(error, OSError):  # a full disk, a folder that went away
                text = str(error) if isinstance(error, ResultsError) else \
                    f"cannot write {target}: {os_reason(error)}"
                if kept.rows:
                    rows = f"the {kept.rows} finished run{'' if kept.rows == 1 else 's'}"
                    text += (f"; {rows} stay in {kept.journal} for the next sweep into "
                             f"{target} to resume")
                raise ResultsError(text) from None
            if isinstance(error, ConfigError) and kept.rows < len(runs):
                raise ConfigError(f"{error}; the sweep stopped with {kept.rows} of {len(runs)} "
                                  "runs done, kept for the same command to resume",
                                  sweep.source) from None
            raise error from None
    return {**summary, "resumed": len(recovered.done), "recomputed": recovered.invalid}


def _run_into(tmp: Path, sweep: Sweep, runs: Sequence[RunSpec], client: Any,
              journal: Journal, recovered: Recovered,
              progress: Callable[[int, int], None] | None,
              run: Callable[[RunSpec], dict[str, Any]],
              note: Callable[[str], None] | None) -> dict[str, Any]:
    """Run the sweep into the partial folder ``tmp``, journal each row, write the files."""
    done = recovered.done
    total = len(runs)
    try:
        for i, row in sorted(done.items()):
            journal.add(runs[i].key, row)
        count = {"n": len(done)}
        if progress is not None:
            progress(count["n"], total)
        message = recovery_note(recovered)
        if note is not None and message is not None:
            note(message)

        def finished(i: int, row: dict[str, Any]) -> None:
            journal.add(runs[i].key, row)
            count["n"] += 1
            if progress is not None:
                progress(count["n"], total)

        rows = run_tasks(run, runs, client, done=done, on_result=finished)
    finally:
        journal.close()
    summary = write_results(tmp, sweep, rows)
    remove_written(tmp / JOURNAL)
    return summary
