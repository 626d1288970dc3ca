"""One run of a sweep and its row of metrics.

:func:`run_point` is a plain top-level function of a
:class:`~pinodual.study.sweep.spec.RunSpec`, so Dask can ship it to other
processes and machines; its row holds JSON types only, as the journal gives
it back.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from pinodual.exceptions import ConfigError, PinodualError
from pinodual.study.experiments import input_files
from pinodual.study.sweep.spec import RunSpec

__all__ = ["FIXED_COLUMNS", "RUN_COLUMNS", "metric_columns", "run_point"]

FIXED_COLUMNS = ("run", "grid", "experiment", "gains", "seed")
"""The columns that say which run a row is (before the parameter labels)."""
RUN_COLUMNS = ("converged", "diverged", "error", "samples", "max_joint_speed",
               "velocity_scaled_samples", "position_limited_samples")
"""The columns of a run as a whole (after the parameter labels, before the metrics)."""


def _flat(prefix: str, metrics: Mapping[str, Any]) -> dict[str, Any]:
    return {f"{prefix}.{k}": v for k, v in metrics.items()
            if k != "threshold" and not isinstance(v, (dict, list))}


def metric_columns(m: Mapping[str, Any]) -> dict[str, Any]:
    """The metric columns of a run's metrics, in row order.

    ``primary.*`` and ``secondary.*`` (the paper's aliases, when the stack has
    them), then ``tasks.<name>.*`` of every task: each scalar metric of
    :mod:`pinodual.study.metrics` but the threshold.
    """
    flat: dict[str, Any] = {}
    for alias in ("primary", "secondary"):
        if alias in m:
            flat.update(_flat(alias, m[alias]))
    for name, tm in m["tasks"].items():
        flat.update(_flat(f"tasks.{name}", tm))
    return flat


def run_point(spec: RunSpec) -> dict[str, Any]:
    """Run one point of a sweep; its row.

    The row holds ``run`` (the index in grid order), ``grid``, ``experiment``
    (its name), ``gains``, ``seed`` (the one the provider drew its weights
    from; empty for providers without random weights), one column per
    parameter label, ``converged``, ``diverged``, ``samples``,
    ``error`` (empty; for a run that raised a :class:`~pinodual.PinodualError`,
    e.g. a robot that cannot be built with these parameters, its one-line
    message, and no metrics), ``max_joint_speed`` [rad/s], ``velocity_scaled_samples``,
    ``position_limited_samples``, and the metrics of
    :mod:`pinodual.study.metrics` (``final``, ``iae``, ``max``, ``rms`` of each
    error part, [m, rad, m s, rad s]) of the paper's aliases ``primary.*`` and
    ``secondary.*`` and of every task ``tasks.<name>.*`` (with
    ``tasks.<name>.converged``). Values are JSON types; metrics that cannot be
    computed (a diverged run) are None.

    Raises:
        ConfigError: A file or folder the experiment names (URDF, DH table,
            package folder, CSV target) cannot be read in this process (a
            worker that does not see it): not a row error, since
            :func:`~pinodual.study.sweep.load_sweep` read them all;
            :func:`~pinodual.study.sweep.run_sweep` stops.
    """
    from pinodual.study.experiments import run_experiment
    from pinodual.study.results import result_metrics

    exp = spec.experiment_with_overrides()
    for key, path, is_folder in input_files(exp.data, exp.source):
        if not ((path.is_dir() if is_folder else path.is_file()) and os.access(path, os.R_OK)):
            raise ConfigError(f"run {spec.index} cannot read {path} on its worker (every "
                              "worker must see the files an experiment names at the same "
                              "absolute path)", exp.source, key)
    row: dict[str, Any] = {"run": spec.index, "grid": spec.grid, "experiment": exp.name,
                           "gains": spec.gains, "seed": spec.seed}
    row.update(dict(spec.params))
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result, cfg = run_experiment(exp, spec.gains, seed=spec.seed)
            m = result_metrics(result, cfg)
    except PinodualError as exc:  # this run only: the row says why, the sweep goes on
        row.update({"converged": False, "error": " ".join(str(exc).split())[:300]})
        return row
    row["seed"] = cfg["seed"]
    for k in RUN_COLUMNS:
        row[k] = m.get(k)  # "error": None
    row.update(metric_columns(m))
    return json.loads(json.dumps(row))  # plain JSON types, as read back from the journal
