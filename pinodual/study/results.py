"""Results folders: timeseries, metrics, resolved configuration and versions.

A run folder holds ``timeseries.csv`` (one row per sample, see
:meth:`pinodual.Result.columns`; the columns ``eR0..eR5`` and ``ek0..ek5`` are
the primary and secondary errors), ``metrics.json`` (metrics, the full resolved
configuration under ``"config"`` and the package versions under
``"versions"``) and, when written by ``pinodual reproduce``, ``animation.html``.
Folders are built under a temporary name and renamed into place; an
interrupted write leaves a hidden ``.<name>.*.partial`` folder with an
``INCOMPLETE`` marker and never a truncated file under the final name.
"""

from __future__ import annotations

import csv
import json
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinodual.control.simulate import Result
from pinodual.exceptions import ResultsError
from pinodual.io import atomic_dir, atomic_write_text
from pinodual.study.metrics import run_metrics

__all__ = ["read_timeseries", "versions", "write_json", "write_run"]


def versions() -> dict[str, str]:
    """Versions of Python, the platform and the packages a result depends on."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("pinodual", "pin", "numpy", "numba", "yourdfpy", "meshcat", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(data, indent=2, default=_json_default, allow_nan=False)
                      + "\n")


def result_metrics(result: Result) -> dict[str, Any]:
    """Metrics of a two-task (``R``, ``k``) result."""
    return run_metrics(result.errors["R"], result.errors["k"], result.dt, result.diverged,
                       result.position_limited, result.velocity_scaled, result.qdot)


def write_run(folder: str | Path, result: Result, config: dict[str, Any],
              extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write one run's folder atomically; returns the metrics written.

    Raises:
        ResultsError: The folder cannot be written.
    """
    metrics = result_metrics(result)
    metrics["config"] = config
    metrics["versions"] = versions()
    if extra:
        metrics.update(extra)
    with atomic_dir(folder) as tmp:
        result.to_csv(tmp / "timeseries.csv")
        write_json(tmp / "metrics.json", metrics)
    return metrics


def read_timeseries(folder: str | Path) -> tuple[list[str], NDArray[np.float64]]:
    """Column names and the numeric table of ``folder/timeseries.csv``.

    Raises:
        ResultsError: The file is missing, empty or malformed.
    """
    path = Path(folder) / "timeseries.csv"
    if not path.is_file():
        raise ResultsError(f"{folder}: no timeseries.csv in this folder")
    try:
        with path.open(newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if not header:
                raise ResultsError(f"{path}: empty file")
            rows = [[float(x) for x in row] for row in reader]
    except (ValueError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{path}: malformed CSV ({exc})") from None
    if not rows or any(len(r) != len(header) for r in rows):
        raise ResultsError(f"{path}: no data rows, or rows of the wrong length")
    return header, np.array(rows)
