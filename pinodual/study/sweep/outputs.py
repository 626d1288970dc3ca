"""The files of a sweep's results folder, written from its rows.

``runs.csv`` (one row per run, in grid order), ``summary.json`` and
``summary.md`` (:mod:`pinodual.study.sweep_summary`: the points scored, the
best ones), one figure per grid and gain provider (heat maps or bars),
``config.json`` (each grid's experiments as run, its gains, parameters and
seeds, the objective, the package versions) and ``sweep.toml`` (the sweep file
as given). The folder itself, its manifest and its journal are the driver's
(:mod:`pinodual.study.sweep.driver`).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pinodual.io import atomic_write_bytes, atomic_write_text
from pinodual.study.sweep.run import FIXED_COLUMNS, RUN_COLUMNS
from pinodual.study.sweep.spec import Grid, Objective, Sweep

__all__ = ["OUTPUT_FILES", "csv_text", "row_columns", "write_results"]

OUTPUT_FILES = ("runs.csv", "summary.json", "summary.md", "config.json", "sweep.toml")
"""What a sweep folder holds, besides one figure per grid and gain provider
(``<grid>-<gains>.png``) and the manifest."""


def row_columns(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> list[str]:
    """The CSV columns: the fixed ones, the labels, then every other one in order of appearance."""
    cols = list(FIXED_COLUMNS) + [c for c in labels] + list(RUN_COLUMNS)
    seen = set(cols)
    for row in rows:
        for k in row:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)


def csv_text(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> str:
    """``runs.csv``: a header of :func:`row_columns`, then one line per row.

    Empty for None, ``true`` / ``false``, floats as ``repr`` (every digit), lists
    and tables as JSON.
    """
    cols = row_columns(rows, labels)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in cols])
    return buf.getvalue()


def _objective_dict(o: Objective) -> dict[str, Any]:
    return {"metric": o.metric, "experiments": o.experiments, "seeds": o.seeds,
            "require": [{k: v for k, v in (("metric", r.metric), ("max", r.max), ("min", r.min),
                                           ("equals", r.equals),
                                           ("experiments", list(r.experiments)))
                         if v not in (None, [])} for r in o.require]}


def _grid_config(g: Grid) -> dict[str, Any]:
    return {"name": g.name, "gains": list(g.gains),
            "seeds": [s for s in g.seeds],
            "parameters": [{"label": label, "keys": list(keys), "values": list(values)}
                           for label, keys, values in g.parameters],
            "experiments": {e.name: {"source": e.source, "config": e.data}
                            for e in g.experiments}}


def write_results(folder: Path, sweep: Sweep, rows: Sequence[Mapping[str, Any]]
                  ) -> dict[str, Any]:
    """Write :data:`OUTPUT_FILES` and the figures of ``rows`` (every row, in grid order).

    Returns:
        The summary (:func:`pinodual.study.sweep_summary.summarise`), as in
        ``summary.json``.
    """
    from pinodual.study.results import json_text, versions
    from pinodual.study.sweep_summary import plot_grids, summarise, summary_markdown

    labels = sweep.labels
    summary = summarise(sweep, rows)
    config = {"sweep": sweep.name, "source": sweep.source,
              "grids": [_grid_config(g) for g in sweep.grids],
              "objective": _objective_dict(sweep.objective), "versions": versions()}
    atomic_write_text(folder / "runs.csv", csv_text(rows, labels))
    atomic_write_text(folder / "summary.json", json_text(summary, folder / "summary.json"))
    atomic_write_text(folder / "summary.md", summary_markdown(sweep, summary))
    atomic_write_text(folder / "config.json", json_text(config, folder / "config.json"))
    atomic_write_bytes(folder / "sweep.toml", sweep.text.encode("utf-8"))
    plot_grids(sweep, summary, folder)
    return summary
