"""Resuming a sweep: the rows of interrupted sweeps into the same folder, each checked.

A sweep into a folder first reads the journals left in that folder's stale
partial folders (:func:`~pinodual.io.stale_partials`): the rows of runs still in
the grid under the same run key. Each such row is checked field by field
against its run before it is used; a row that differs in any way, and every
run of an unreadable journal, is run again, and the sweep says so in one line.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pinodual.exceptions import PinodualError
from pinodual.io import stale_partials
from pinodual.study.experiments import task_layout
from pinodual.study.metrics import stack_metrics
from pinodual.study.sweep.journal import JOURNAL, journal_entries
from pinodual.study.sweep.run import FIXED_COLUMNS, RUN_COLUMNS, metric_columns
from pinodual.study.sweep.run_keys import digest
from pinodual.study.sweep.spec import RunSpec

__all__ = ["Recovered", "recover", "recovery_note"]


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool)


def _is_count(value: Any) -> bool:
    return type(value) is int and value >= 0


def _is_count_or_none(value: Any) -> bool:
    return value is None or _is_count(value)


def _is_metric(value: Any) -> bool:
    """A norm, a time integral of a norm or a speed: None or a finite float >= 0."""
    return value is None or (type(value) is float and math.isfinite(value) and value >= 0.0)


_RUN_CHECKS: dict[str, Callable[[Any], bool]] = {
    "converged": _is_bool, "diverged": _is_bool, "error": lambda v: v is None,
    "samples": _is_count, "max_joint_speed": _is_metric,
    "velocity_scaled_samples": _is_count_or_none, "position_limited_samples": _is_count_or_none}


def _same_json(a: Any, b: Any) -> bool:
    """Equal as JSON values (1, 1.0 and true differ)."""
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True,
                                                                    default=str)


def _row_schema(spec: RunSpec) -> tuple[Any, tuple[tuple[str, bool], ...]] | None:
    """The seed a run without a seed of its own reports, and the metric columns of its row.

    The columns are (name, is a bool) in
    :func:`~pinodual.study.sweep.run.run_point`'s order: those of a run with no
    sample, whose values are None (metrics) or false (converged).
    None when the run's configuration no longer resolves.
    """
    try:
        cfg = spec.experiment_with_overrides().resolved(spec.gains)
    except PinodualError:
        return None
    layout = task_layout(cfg)
    m = stack_metrics({name: np.zeros((0, 6)) for name in layout}, layout, cfg["dt"], True)
    flat = metric_columns(m)
    return cfg["seed"], tuple((k, isinstance(v, bool)) for k, v in flat.items())


def _checked_row(spec: RunSpec, row: Mapping[str, Any],
                 schemas: dict[str, tuple[Any, tuple[tuple[str, bool], ...]] | None]
                 ) -> dict[str, Any] | None:
    """``row`` as :func:`~pinodual.study.sweep.run.run_point` gives it for ``spec``, or None.

    Every column must be there and no other, each of the type the run produces
    (``converged`` a bool, ``samples`` an int >= 0, metrics None or a finite
    float >= 0, ...), and the grid, experiment, gains, seed and parameter
    values those of ``spec``; None if any field differs. The row returned has
    run_point's column order and ``run`` = ``spec.index``.
    """
    cache = digest([spec.grid, spec.experiment.name, spec.gains,
                    [list(o) for o in spec.overrides]])
    if cache not in schemas:
        schemas[cache] = _row_schema(spec)
    schema = schemas[cache]
    if schema is None or not _is_count(row.get("run")):
        return None
    if any(type(row.get(k)) is not str or row.get(k) != v for k, v in (
            ("grid", spec.grid), ("experiment", spec.experiment.name), ("gains", spec.gains))):
        return None
    if any(label not in row or not _same_json(row[label], value) for label, value in spec.params):
        return None
    labels = [label for label, _ in spec.params]
    if row.get("error") is not None:  # a run that raised: its message, no metrics
        cols = [*FIXED_COLUMNS, *labels, "converged", "error"]
        error = row["error"]
        if set(row) != set(cols) or not _same_json(row["seed"], spec.seed) or \
                row["converged"] is not False or not isinstance(error, str) or \
                not error.strip() or len(error) > 300:
            return None
    else:
        file_seed, metrics = schema
        cols = [*FIXED_COLUMNS, *labels, *RUN_COLUMNS, *(c for c, _ in metrics)]
        seed = spec.seed if spec.seed is not None else file_seed
        if set(row) != set(cols) or not _same_json(row["seed"], seed):
            return None
        if not all(_RUN_CHECKS[c](row[c]) for c in RUN_COLUMNS):
            return None
        if not all((_is_bool if is_bool else _is_metric)(row[c]) for c, is_bool in metrics):
            return None
    return {c: spec.index if c == "run" else row[c] for c in cols}


class Recovered(NamedTuple):
    """Rows taken from interrupted sweeps, by run index, and what could not be used."""

    done: dict[int, dict[str, Any]]
    invalid: int
    ignored: list[str]


def recover(out: Path, runs: Sequence[RunSpec]) -> Recovered:
    """Rows of ``runs`` found in the journals of interrupted sweeps into ``out``.

    ``invalid`` counts the journal lines that are no entry and the runs whose
    rows in the journals were all refused by :func:`_checked_row` (they are
    run again); ``ignored`` names the journals not read, and why.
    """
    found: dict[str, list[dict[str, Any]]] = {}
    keys = {spec.key for spec in runs}
    invalid = 0
    ignored: list[str] = []
    for partial in stale_partials(out):
        entries = journal_entries(partial / JOURNAL, keys)
        invalid += entries.bad_lines
        if entries.problem is not None:
            ignored.append(f"{partial / JOURNAL} {entries.problem}")
        for key, rows in entries.rows.items():
            found.setdefault(key, []).extend(rows)
    done: dict[int, dict[str, Any]] = {}
    schemas: dict[str, Any] = {}
    for spec in runs:
        rows = found.get(spec.key, [])
        for row in rows:
            clean = _checked_row(spec, row, schemas)
            if clean is not None:
                done[spec.index] = clean
                break
        else:
            invalid += bool(rows)
    return Recovered(done, invalid, ignored)


def recovery_note(rec: Recovered) -> str | None:
    """The one line saying which journal rows a resumed sweep could not use, or None."""
    parts = []
    if rec.invalid:
        parts.append(f"{rec.invalid} journal row{' was' if rec.invalid == 1 else 's were'} "
                     f"invalid and {'is' if rec.invalid == 1 else 'are'} recomputed")
    if rec.ignored:
        more = f" (and {len(rec.ignored) - 1} more journals)" if len(rec.ignored) > 1 else ""
        parts.append(f"journal {rec.ignored[0]}{more}: not read, its runs are recomputed")
    return "; ".join(parts) or None
