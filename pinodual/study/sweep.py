"""Parameter sweeps: a grid of runs from a sweep file, one row of metrics per run.

A sweep file (TOML, documented in ``docs/sweeps.md``) holds one or more
``[[grid]]`` tables, each a product of experiment files x gain providers x
parameter values x seeds, with fixed overrides (``[set]``, ``[grid.set]``) of
the experiments' configuration. Every key of an experiment can be swept with
its dotted path in the validated configuration (format 2 of
``docs/experiments.md``): ``"nipid.eta_p"``, ``"simulation.projection"``,
``"levels.0.tasks.0.K"`` (``levels[0].tasks[0].K`` is the same key).

:func:`load_sweep` reads and checks the file, and every run of the grid
(each point's configuration is validated like an experiment file), so that a
bad key or value is one :class:`~pinodual.ConfigError` before anything runs.
:func:`run_point` runs one :class:`RunSpec` and returns its row; it is a plain
top-level function, so Dask can ship it to other processes and machines.
:func:`run_sweep` runs the grid through :mod:`pinodual.study.parallel` and
writes the results folder (see :data:`OUTPUT_FILES`), resuming an
interrupted sweep from the journal kept in its partial folder.

Grid order (the order of the rows): grids in file order; in each, gain
providers, then the parameters (in file order, the last varying fastest), then
experiments, then seeds.
"""

from __future__ import annotations

import copy
import csv
import difflib
import hashlib
import io
import itertools
import json
import math
import os
import re
import stat
import warnings
from collections.abc import Callable, Container, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pinodual._validate import shown
from pinodual.exceptions import ConfigError, PinodualError, ResultsError
from pinodual.io import (
    atomic_dir,
    atomic_write_bytes,
    atomic_write_text,
    check_output_dir,
    create_stream,
    os_reason,
    read_input_file,
    remove_written,
    stale_partials,
)
from pinodual.models.loading import MAX_URDF_BYTES
from pinodual.study.csv_target import MAX_CSV_BYTES
from pinodual.study.experiments import (
    GAINS,
    MAX_NAME_CHARS,
    MAX_PATH_CHARS,
    MAX_TEXT_CHARS,
    Experiment,
    absolute_path,
    build_stack,
    check_table,
    input_files,
    load_experiment,
    make_arm,
    read_toml_file,
    task_layout,
)
from pinodual.study.metrics import stack_metrics
from pinodual.study.parallel import Cluster, ClusterLost, connect, run_tasks

__all__ = [
    "JOURNAL",
    "JOURNAL_MAX_BYTES",
    "JOURNAL_MAX_LINE",
    "MAX_INDEX",
    "MAX_KEY_CHARS",
    "MAX_RUNS",
    "MAX_VALUES",
    "MAX_VALUE_CHARS",
    "OUTPUT_FILES",
    "RunSpec",
    "Sweep",
    "load_sweep",
    "read_journal",
    "row_columns",
    "run_point",
    "run_sweep",
    "sweep_from_dict",
]

MAX_RUNS = 1_000_000
"""Most runs a sweep may hold (a sweep file is read like an experiment file, at most 1 MiB);
the count is the product of the grid's sizes, checked before any run is expanded."""
MAX_VALUES = 10_000
"""Most values of one parameter."""
MAX_KEY_CHARS = 200
"""Longest dotted key of ``[set]``, ``[grid.set]`` or a parameter [characters]."""
MAX_INDEX = 10_000
"""Largest array index in a dotted key (``levels[3]``); an index is at most 5 ASCII digits."""
MAX_VALUE_CHARS = MAX_PATH_CHARS
"""Longest string anywhere in a value that a sweep sets (a path's length) [characters]."""
JOURNAL = "journal.jsonl"
"""The file of finished rows kept in a sweep's partial folder (removed once it is complete)."""
OUTPUT_FILES = ("runs.csv", "summary.json", "summary.md", "config.json", "sweep.toml")
"""What a sweep folder holds, besides one figure per grid and gain provider
(``<grid>-<gains>.png``) and the manifest."""
JOURNAL_MAX_BYTES = 4 << 30
"""Largest journal read on resume [bytes]; a larger one is ignored (its runs are run again)."""
JOURNAL_MAX_LINE = 1 << 20
"""Longest journal line read [bytes]; a longer line is an invalid row."""
_JOURNAL_FORMAT = 2  # 2: run keys cover the contents of the files a run reads
_MAX_INPUT_BYTES = max(MAX_CSV_BYTES, MAX_URDF_BYTES)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_INDEX = re.compile(r"\[([0-9]+)\]")
_FIXED_COLUMNS = ("run", "grid", "experiment", "gains", "seed")
_RUN_COLUMNS = ("converged", "diverged", "error", "samples", "max_joint_speed",
                "velocity_scaled_samples", "position_limited_samples")
_OBJECTIVE_EXPERIMENTS = ("sum", "mean", "max")
_OBJECTIVE_SEEDS = ("median", "mean", "max")


# --- the sweep file -----------------------------------------------------------------
@dataclass(frozen=True)
class Requirement:
    """A constraint every run of a point must meet for the point to be feasible.

    Attributes:
        metric: A row column (``"velocity_scaled_samples"``, ``"tasks.R.converged"``).
        max: Largest allowed value, or None.
        min: Smallest allowed value, or None.
        equals: Required value (true / false / a number), or None.
        experiments: Experiment names it applies to (empty: every experiment).
    """

    metric: str
    max: float | None = None
    min: float | None = None
    equals: Any = None
    experiments: tuple[str, ...] = ()

    def holds(self, row: Mapping[str, Any]) -> bool:
        """Whether ``row`` meets it (a missing or null value never does)."""
        if self.experiments and row.get("experiment") not in self.experiments:
            return True
        value = row.get(self.metric)
        if value is None:
            return False
        if self.equals is not None:
            return bool(value == self.equals)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        return ((self.max is None or value <= self.max)
                and (self.min is None or value >= self.min))


@dataclass(frozen=True)
class Objective:
    """How a point (grid, gains, parameter values) is scored; lower is better.

    Attributes:
        metric: The row column scored (default ``"secondary.iae_translation"``).
        experiments: How a seed's experiments are combined: sum, mean or max.
        seeds: How the seeds' values are combined: median, mean or max.
        require: Constraints for a feasible point.
    """

    metric: str = "secondary.iae_translation"
    experiments: str = "sum"
    seeds: str = "median"
    require: tuple[Requirement, ...] = ()


@dataclass(frozen=True)
class Grid:
    """One ``[[grid]]`` table, with its experiments loaded and its overrides applied.

    Attributes:
        name: The grid's name (rows, summary, figure names).
        experiments: The experiments, each after the ``[set]`` and ``[grid.set]`` overrides.
        gains: Gain providers.
        seeds: Seeds (None: the experiment file's seed).
        parameters: Label -> (the keys it sets, its values).
    """

    name: str
    experiments: tuple[Experiment, ...]
    gains: tuple[str, ...]
    seeds: tuple[int | None, ...]
    parameters: tuple[tuple[str, tuple[str, ...], tuple[Any, ...]], ...]


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: everything :func:`run_point` needs (picklable).

    Attributes:
        index: Position in the grid order (the row's ``run``).
        key: Digest of everything the row depends on (journal, resume).
        grid: The grid's name.
        experiment: The experiment, after the fixed overrides.
        gains: Gain provider.
        seed: Seed of the provider's random weights (None: the file's).
        params: (label, value) of each parameter, in file order.
        overrides: (dotted key, value) pairs the parameters set.
    """

    index: int
    key: str
    grid: str
    experiment: Experiment
    gains: str
    seed: int | None
    params: tuple[tuple[str, Any], ...]
    overrides: tuple[tuple[str, Any], ...]

    def experiment_with_overrides(self) -> Experiment:
        """The experiment this run uses (its data copied, the overrides applied)."""
        data = copy.deepcopy(self.experiment.data)
        for key, value in self.overrides:
            _set_path(data, key, value, self.experiment.source, key)
        return Experiment(data, self.experiment.source)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file.

    Attributes:
        name: The sweep's name.
        description: Free text.
        source: The file it came from.
        text: The file's text (saved with the results).
        grids: Its grids.
        objective: How points are scored.
        runs: Every run, in grid order.
    """

    name: str
    description: str
    source: str
    text: str
    grids: tuple[Grid, ...]
    objective: Objective
    runs: tuple[RunSpec, ...] = field(repr=False)

    @property
    def labels(self) -> list[str]:
        """Every parameter label, in order of first appearance."""
        out: list[str] = []
        for g in self.grids:
            out += [label for label, _, _ in g.parameters if label not in out]
        return out


def _str_list(value: Any, key: str, src: str, most: int = MAX_NAME_CHARS) -> list[str]:
    if not isinstance(value, list) or not value or \
            not all(isinstance(v, str) and v for v in value):
        raise ConfigError(f"must be a non-empty list of strings, got {shown(value)}", src, key)
    for i, v in enumerate(value):
        _short(v, f"{key}[{i}]", src, most)
    if len(set(value)) != len(value):
        raise ConfigError(f"lists an entry twice: {shown(value)}", src, key)
    return list(value)


def _short(text: str, key: str, src: str, most: int) -> str:
    """``text`` if it has at most ``most`` characters."""
    if len(text) > most:
        raise ConfigError(f"must be at most {most} characters, got {len(text)}", src, key)
    return text


def _check_key(path: str, src: str, where: str) -> None:
    """Refuse a dotted key that is too long or holds an index beyond :data:`MAX_INDEX`.

    Checked on the text, before any part is converted to an integer (a
    5 000-digit index is refused as such).
    """
    for part in _path_parts(path):
        if part.isascii() and part.isdigit() and (len(part) > 5 or int(part) > MAX_INDEX):
            raise ConfigError(f"index {shown(part)} of {shown(path)} is beyond {MAX_INDEX}",
                              src, where)
    _short(path, where, src, MAX_KEY_CHARS)


def _check_value(value: Any, src: str, where: str, depth: int = 0) -> None:
    """Refuse a string longer than :data:`MAX_VALUE_CHARS` anywhere in a value."""
    if isinstance(value, str):
        _short(value, where, src, MAX_VALUE_CHARS)
    elif isinstance(value, list):
        for v in value:
            _check_value(v, src, where, depth + 1)
    elif isinstance(value, Mapping):
        for k, v in value.items():
            _short(str(k), where, src, MAX_NAME_CHARS)
            _check_value(v, src, where, depth + 1)


def _key_shown(key: str) -> str:
    """A key of the file for a message, shortened to about 40 characters."""
    return key if len(key) <= 40 else f"{key[:20]}...({len(key)} characters)"


def _shown_value(value: Any) -> str:
    """A parameter value as JSON, shortened to about 40 characters for a message."""
    text = json.dumps(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def _seeds(value: Any, key: str, src: str) -> tuple[int | None, ...]:
    if value is None:
        return (None,)
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= MAX_RUNS:
            raise ConfigError(f"a number of seeds must be in 1..{MAX_RUNS}, got {shown(value)}",
                              src, key)
        return tuple(range(value))
    if not isinstance(value, list) or not value:
        raise ConfigError(f"must be a number of seeds (0..n-1) or a non-empty list of seeds, "
                          f"got {shown(value)}", src, key)
    for i, s in enumerate(value):
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**64:
            raise ConfigError(f"must be an integer in [0, 2**64), got {shown(s)}", src,
                              f"{key}[{i}]")
    if len(set(value)) != len(value):
        raise ConfigError("lists a seed twice", src, key)
    return tuple(value)


def _path_parts(key: str) -> list[str]:
    return _INDEX.sub(r".\1", key).split(".")


def _set_path(data: Any, path: str, value: Any, src: str, where: str) -> None:
    """Set the dotted ``path`` of ``data`` to ``value`` (a missing last table key is added).

    Raises:
        ConfigError: A part of the path does not exist (names ``where`` and the
            closest existing key), or indexes past the end of an array.
    """
    parts = _path_parts(path)
    if not path or any(p == "" for p in parts):
        raise ConfigError(f"not a dotted key: {shown(path)}", src, where)
    node = data
    walked: list[str] = []
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = ".".join(walked) or "the experiment"
        if isinstance(node, list):
            if not (part.isascii() and part.isdigit()) or len(part) > 5 or \
                    int(part) >= len(node):
                raise ConfigError(f"'{here}' is an array of {len(node)}; "
                                  f"{shown(part)} is not an index of it", src, where)
            if last:
                node[int(part)] = copy.deepcopy(value)
                return
            node = node[int(part)]
        elif isinstance(node, dict):
            if part not in node and not last:
                close = difflib.get_close_matches(part, [str(k) for k in node], n=1, cutoff=0.5)
                hint = f"; did you mean '{close[0]}'?" if close else \
                    f"; it has {', '.join(str(k) for k in node)}"
                raise ConfigError(f"no key {shown(part)} in {here}{hint}", src, where)
            if last:
                node[part] = copy.deepcopy(value)
                return
            node = node[part]
        else:
            raise ConfigError(f"'{here}' is a value, not a table or an array", src, where)
        walked.append(part)


def _assignments(data: Any, key: str, src: str) -> list[tuple[str, Any]]:
    """The ``set`` table: dotted key -> one value."""
    if data is None:
        return []
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table of dotted keys and values", src, key)
    out = []
    for k, v in data.items():
        where = f"{key}.{_key_shown(str(k))}"
        _check_key(str(k), src, where)
        if isinstance(v, Mapping):
            raise ConfigError("must be a value, not a table (quote the dotted key: "
                              "\"simulation.duration\" = 5.0)", src, f"{key}.{k}")
        _check_value(v, src, where)
        out.append((str(k), v))
    return out


def _parameters(data: Any, key: str, src: str
                ) -> tuple[tuple[str, tuple[str, ...], tuple[Any, ...]], ...]:
    if data is None:
        return ()
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table: label = [values] or label = "
                          "{ keys = [...], values = [...] }", src, key)
    out = []
    for label, spec in data.items():
        if not isinstance(spec, Mapping):  # the label is the key
            _check_key(str(label), src, f"{key}.{_key_shown(str(label))}")
        _short(str(label), f"{key}.{_key_shown(str(label))}", src, MAX_NAME_CHARS)
        where = f"{key}.{label}"
        if label in _FIXED_COLUMNS or label in _RUN_COLUMNS or \
                label.startswith(("primary.", "secondary.", "tasks.")):
            raise ConfigError("is the name of a results column; choose another label", src,
                              where)
        if isinstance(spec, Mapping):
            t = check_table(spec, where, src, ("keys", "values"))
            keys = tuple(_str_list(t["keys"], f"{where}.keys", src, MAX_KEY_CHARS))
            values = t["values"]
        else:
            keys, values = (str(label),), spec
        for i, k in enumerate(keys):
            _check_key(k, src, f"{where}.keys[{i}]")
        if not isinstance(values, list) or not 1 <= len(values) <= MAX_VALUES:
            raise ConfigError(f"must be a list of 1 to {MAX_VALUES} values, "
                              f"got {shown(values)}", src, where)
        _check_value(values, src, where)
        out.append((str(label), keys, tuple(values)))
    _check_distinct_keys(out, key, src)
    return tuple(out)


def _check_distinct_keys(params: Sequence[tuple[str, tuple[str, ...], tuple[Any, ...]]],
                         key: str, src: str) -> None:
    """Refuse two labels that set the same key, or a key and a key inside it.

    Labels do not compose: each label's column must be the value its runs used,
    so a key (in either spelling, ``levels[0]`` or ``levels.0``) and every key
    below it belong to one label.

    Raises:
        ConfigError: Naming both labels (or the one label) and both keys.
    """
    seen: list[tuple[tuple[str, ...], str, str]] = []
    for label, keys, _ in params:
        for k in keys:
            parts = tuple(_path_parts(k))
            for other_parts, other_label, other_key in seen:
                n = min(len(parts), len(other_parts))
                if parts[:n] != other_parts[:n]:
                    continue
                if len(parts) != len(other_parts):
                    what = f"{shown(other_key)} and {shown(k)}, one inside the other"
                elif k != other_key:
                    what = f"{shown(other_key)} and {shown(k)}, the same key"
                else:
                    what = shown(k)
                if other_label == label:
                    raise ConfigError(f"sets {what} twice" if what == shown(k) else
                                      f"sets {what}", src, f"{key}.{label}.keys")
                raise ConfigError(f"labels {shown(other_label)} and {shown(label)} both set "
                                  f"{what}; a key is swept by one label only (keys that take "
                                  f"the same values go in one label's keys)", src,
                                  f"{key}.{label}")
            seen.append((parts, label, k))


def _requirement(data: Any, key: str, src: str) -> Requirement:
    t = check_table(data, key, src, ("metric",), ("max", "min", "equals", "experiments"))
    metric = t["metric"]
    if not isinstance(metric, str) or not metric:
        raise ConfigError(f"must be a column name, got {shown(metric)}", src, f"{key}.metric")
    _short(metric, f"{key}.metric", src, MAX_NAME_CHARS)
    bounds = [k for k in ("max", "min", "equals") if k in t]
    if not bounds or ("equals" in t and len(bounds) > 1):
        raise ConfigError("give max and/or min, or equals", src, key)
    for k in ("max", "min"):
        v = t.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                              or not math.isfinite(v)):
            raise ConfigError(f"must be a finite number, got {shown(v)}", src, f"{key}.{k}")
    equals = t.get("equals")
    if equals is not None and (isinstance(equals, (list, Mapping)) or (
            isinstance(equals, float) and not math.isfinite(equals))):
        raise ConfigError(f"must be true, false, a finite number or a string, got {shown(equals)}",
                          src, f"{key}.equals")
    if isinstance(equals, str):
        _short(equals, f"{key}.equals", src, MAX_NAME_CHARS)
    exps = tuple(_str_list(t["experiments"], f"{key}.experiments", src)) \
        if "experiments" in t else ()
    return Requirement(metric, t.get("max"), t.get("min"), equals, exps)


def _objective(data: Any, src: str) -> Objective:
    if data is None:
        return Objective()
    t = check_table(data, "objective", src, (), ("metric", "experiments", "seeds", "require"))
    metric = t.get("metric", Objective.metric)
    if not isinstance(metric, str) or not metric:
        raise ConfigError(f"must be a column name, got {shown(metric)}", src, "objective.metric")
    _short(metric, "objective.metric", src, MAX_NAME_CHARS)
    combos = {}
    for k, choices in (("experiments", _OBJECTIVE_EXPERIMENTS), ("seeds", _OBJECTIVE_SEEDS)):
        v = t.get(k, getattr(Objective, k))
        if v not in choices:
            raise ConfigError(f"must be one of {', '.join(choices)}, got {shown(v)}", src,
                              f"objective.{k}")
        combos[k] = v
    req = t.get("require", [])
    if not isinstance(req, list):
        raise ConfigError("must be an array of tables [[objective.require]]", src,
                          "objective.require")
    return Objective(metric, combos["experiments"], combos["seeds"],
                     tuple(_requirement(r, f"objective.require[{i}]", src)
                           for i, r in enumerate(req)))


def _experiment_file(entry: str, folder: Path, key: str, src: str) -> Path:
    """A grid's experiment: ``*.toml`` from the sweep's folder (absolute), else a shipped name."""
    from pinodual.study.reproduce import default_experiment_dir

    if entry.endswith(".toml"):
        return absolute_path(entry, folder)
    shipped = default_experiment_dir()
    names = sorted(p.stem for p in shipped.glob("*.toml"))
    if entry not in names:
        close = difflib.get_close_matches(entry, names, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise ConfigError(f"no shipped experiment {shown(entry)}; {hint}shipped ones are "
                          f"{', '.join(names)} (a file name ends in .toml)", src, key)
    return shipped / f"{entry}.toml"


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _input_files(cfg: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(key, absolute path) of every file a run reads: its URDF or DH table, its CSV targets.

    Meshes and package folders are not listed: they do not change a run's numbers.
    """
    robot = cfg["robot"]
    out = [(f"robot.{k}", str(robot[k])) for k in ("urdf", "dh")
           if k in robot and robot[k] != "baxter"]
    for i, level in enumerate(cfg["levels"]):
        for j, task in enumerate(level["tasks"]):
            target = task.get("target")
            if isinstance(target, Mapping) and "csv" in target:
                out.append((f"levels[{i}].tasks[{j}].target.csv", str(target["csv"])))
    return out


def _file_digest(path: str, cache: dict[str, str]) -> str:
    """SHA-256 of a file's bytes (at most :data:`_MAX_INPUT_BYTES` read), cached by path.

    A file that cannot be read gets the reason instead: its run fails with that
    reason, and its row is recomputed once the file can be read.
    """
    if path not in cache:
        try:
            cache[path] = hashlib.sha256(read_input_file(path, _MAX_INPUT_BYTES)).hexdigest()
        except OSError as exc:
            cache[path] = f"unreadable: {exc.strerror}"
    return cache[path]


def sweep_from_dict(data: Mapping[str, Any], source: str = "<dict>",
                    folder: str | Path | None = None, text: str = "",
                    duration: float | None = None) -> Sweep:
    """Validate a parsed sweep file and expand its grid (see :func:`load_sweep`).

    Args:
        data: The parsed TOML.
        source: Name used in messages.
        folder: Folder that relative experiment paths start from (default: the
            current folder).
        text: The file's text, saved with the results.
        duration: Overrides every run's ``simulation.duration`` [s] after the
            file's overrides (checked against each experiment's ``dt`` as
            ``--duration``).
    """
    from pinodual.study.reproduce import check_duration

    src = source
    base = Path(folder) if folder is not None else Path(".")
    top = check_table(data, "", src, ("grid",), ("name", "description", "set", "objective"))
    name = top.get("name", Path(source).stem if source != "<dict>" else "sweep")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"must be a non-empty string, got {shown(name)}", src, "name")
    _short(name, "name", src, MAX_NAME_CHARS)
    desc = top.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("must be a string", src, "description")
    _short(desc, "description", src, MAX_TEXT_CHARS)
    common = _assignments(top.get("set"), "set", src)
    objective = _objective(top.get("objective"), src)
    grids_in = top["grid"]
    if not isinstance(grids_in, list) or not grids_in:
        raise ConfigError("must be an array of tables [[grid]] (at least one)", src, "grid")
    loaded: dict[Path, Experiment] = {}
    grids: list[Grid] = []
    runs: list[RunSpec] = []
    total = 0
    for gi, g_in in enumerate(grids_in):
        gkey = f"grid[{gi}]"
        g = check_table(g_in, gkey, src, ("experiments", "gains"),
                        ("name", "seeds", "set", "parameters"))
        gname = g.get("name", f"grid{gi}")
        if not isinstance(gname, str) or not _NAME.match(gname):
            raise ConfigError(f"must be a name of letters, digits, '_', '-' and '.' "
                              f"(at most 64), got {shown(gname)}", src, f"{gkey}.name")
        if any(other.name == gname for other in grids):
            raise ConfigError(f"grid name {gname!r} is used twice", src, f"{gkey}.name")
        gains = _str_list(g["gains"], f"{gkey}.gains", src)
        for i, gn in enumerate(gains):
            if gn not in GAINS:
                raise ConfigError(f"must be one of {', '.join(GAINS)}, got {shown(gn)}", src,
                                  f"{gkey}.gains[{i}]")
        seeds = _seeds(g.get("seeds"), f"{gkey}.seeds", src)
        sets = ([(k, v, f"set.{k}") for k, v in common]
                + [(k, v, f"{gkey}.set.{k}") for k, v in _assignments(g.get("set"),
                                                                       f"{gkey}.set", src)]
                + ([] if duration is None else
                   [("simulation.duration", duration, "--duration")]))
        params = _parameters(g.get("parameters"), f"{gkey}.parameters", src)
        entries = _str_list(g["experiments"], f"{gkey}.experiments", src, MAX_PATH_CHARS)
        # the run count is a product of sizes: checked before anything is built
        total += math.prod(len(vals) for _, _, vals in params) * len(entries) * len(gains) \
            * len(seeds)
        if total > MAX_RUNS:
            raise ConfigError(f"the sweep would have more than {MAX_RUNS} runs", src, gkey)
        exps: list[Experiment] = []
        names: dict[str, str] = {}
        for ei, entry in enumerate(entries):
            path = _experiment_file(entry, base, f"{gkey}.experiments[{ei}]", src)
            if path not in loaded:
                try:
                    loaded[path] = load_experiment(path)
                except ConfigError as exc:
                    raise ConfigError(f"{gkey}.experiments[{ei}]: {exc}", src) from None
            exp = loaded[path]
            if exp.name in names:
                raise ConfigError(f"experiments {names[exp.name]!r} and {entry!r} are both "
                                  f"named {exp.name!r}", src, f"{gkey}.experiments")
            names[exp.name] = entry
            if duration is not None:
                check_duration(duration, exp.data["simulation"]["dt"], flag="--duration",
                               source=exp.source)
            data_e = copy.deepcopy(exp.data)
            for k, v, where in sets:
                _set_path(data_e, k, v, src, where)
            exps.append(Experiment(data_e, exp.source))
        grid = Grid(gname, tuple(exps), tuple(gains), seeds, params)
        grids.append(grid)
        combos = list(itertools.product(*(vals for _, _, vals in params)))
        runs += _expand(grid, combos, src, gkey, start=len(runs))
    _check_objective(objective, grids, src)
    return Sweep(name, desc, src, text, tuple(grids), objective, tuple(runs))


def _columns(grids: Sequence[Grid]) -> list[str]:
    """Every column a row of these grids may have (for checking the objective's names)."""
    metrics = [f"{m}_{part}" for m in ("final", "iae", "max", "rms")
               for part in ("translation", "rotation", "joint")]
    cols = list(_FIXED_COLUMNS) + list(_RUN_COLUMNS)
    cols += [f"{alias}.{m}" for alias in ("primary", "secondary") for m in metrics]
    for g in grids:
        cols += [label for label, _, _ in g.parameters]
        for e in g.experiments:
            for task in e.tasks():
                cols += [f"tasks.{task['name']}.{m}" for m in (*metrics, "converged")]
    return list(dict.fromkeys(cols))


def _check_objective(objective: Objective, grids: Sequence[Grid], src: str) -> None:
    cols = _columns(grids)
    names = {e.name for g in grids for e in g.experiments}
    checks = [(objective.metric, "objective.metric")]
    checks += [(r.metric, f"objective.require[{i}].metric")
               for i, r in enumerate(objective.require)]
    for metric, key in checks:
        if metric not in cols:
            close = difflib.get_close_matches(metric, cols, n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"no column {shown(metric)} in the rows of this sweep{hint}", src,
                              key)
    for i, r in enumerate(objective.require):
        for name in r.experiments:
            if name not in names:
                raise ConfigError(f"no experiment named {shown(name)} in the grids (they are "
                                  f"{', '.join(sorted(names))})", src,
                                  f"objective.require[{i}].experiments")


def _expand(grid: Grid, combos: list[tuple[Any, ...]], src: str, gkey: str, start: int
            ) -> list[RunSpec]:
    """Every run of ``grid``, each point's configuration validated."""
    out: list[RunSpec] = []
    base_digest = {e.name: _digest(e.data) for e in grid.experiments}
    contents: dict[str, str] = {}
    robots: set[str] = set()
    built: set[tuple[str, str]] = set()
    for gains in grid.gains:
        for combo in combos:
            overrides: list[tuple[str, Any]] = []
            shown_params = []
            for (label, keys, _), value in zip(grid.parameters, combo, strict=True):
                overrides += [(k, value) for k in keys]
                shown_params.append(f"{label} = {_shown_value(value)}")
            where = f"{gkey} ('{grid.name}'), gains {gains}" + \
                (", " + ", ".join(shown_params) if shown_params else "")
            for exp in grid.experiments:
                spec = RunSpec(0, "", grid.name, exp, gains, None,
                               tuple((label, v) for (label, _, _), v in
                                     zip(grid.parameters, combo, strict=True)),
                               tuple(overrides))
                try:
                    run_exp = spec.experiment_with_overrides()
                    cfg = run_exp.resolved(gains, grid.seeds[0])
                    # build the robot (each one once) and the stack (each grid's first
                    # point of each provider and experiment) before anything runs
                    robot_key = _digest(cfg["robot"])
                    if robot_key not in robots or (gains, exp.name) not in built:
                        robots.add(robot_key)
                        arm = make_arm(cfg)
                        if (gains, exp.name) not in built:
                            built.add((gains, exp.name))
                            build_stack(arm, cfg, gains)
                except ConfigError as exc:
                    raise ConfigError(f"{where}, experiment {exp.name}: {exc}", src) from None
                # a provider without random weights (fixed gains) runs once
                seeds = [None] if cfg["seed"] is None else list(grid.seeds)
                inputs = [[k, _file_digest(path, contents)] for k, path in _input_files(cfg)]
                for seed in seeds:
                    key = _digest([base_digest[exp.name], grid.name, gains, seed,
                                   [list(p) for p in spec.params], [list(o) for o in overrides],
                                   inputs])
                    out.append(RunSpec(start + len(out), key, grid.name, exp, gains, seed,
                                       spec.params, spec.overrides))
    return out


def load_sweep(path: str | Path, duration: float | None = None) -> Sweep:
    """Read a sweep file, load its experiments and expand and check every run.

    Raises:
        ConfigError: The file is missing, unreadable, not TOML, or invalid: an
            unknown or missing key, an experiment that does not exist, a
            parameter key the experiment lacks, a value the experiment format
            refuses at any point of the grid (each point is validated as an
            experiment file), a robot that cannot be built. One line naming
            the sweep file, the key or the point, and the problem.
    """
    src = str(path)
    data, raw = read_toml_file(path)
    return sweep_from_dict(data, src, Path(path).parent, raw.decode("utf-8"), duration)


# --- one run ------------------------------------------------------------------------
def _flat(prefix: str, metrics: Mapping[str, Any]) -> dict[str, Any]:
    return {f"{prefix}.{k}": v for k, v in metrics.items()
            if k != "threshold" and not isinstance(v, (dict, list))}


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
            :func:`load_sweep` read them all; :func:`run_sweep` stops.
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
    for k in _RUN_COLUMNS:
        row[k] = m.get(k)  # "error": None
    for alias in ("primary", "secondary"):
        if alias in m:
            row.update(_flat(alias, m[alias]))
    for name, tm in m["tasks"].items():
        row.update(_flat(f"tasks.{name}", tm))
    return json.loads(json.dumps(row))  # plain JSON types, as read back from the journal


def row_columns(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> list[str]:
    """The CSV columns: the fixed ones, the labels, then every other one in order of appearance."""
    cols = list(_FIXED_COLUMNS) + [c for c in labels] + list(_RUN_COLUMNS)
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


def _csv_text(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> str:
    cols = row_columns(rows, labels)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in cols])
    return buf.getvalue()


# --- journal ------------------------------------------------------------------------
def _journal_header() -> str:
    from pinodual import __version__

    return json.dumps({"pinodual_sweep_journal": _JOURNAL_FORMAT, "pinodual": __version__})


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "a special file"


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a journal value")


class _Entries(NamedTuple):
    """What a journal holds: rows by run key, lines that are no entry, why it was not read."""

    rows: dict[str, list[dict[str, Any]]]
    bad_lines: int
    problem: str | None


def _journal_entries(path: Path, keys: Container[str] | None = None) -> _Entries:
    """The entries of the journal ``path`` (only those of ``keys``, if given).

    The file is read line by line, never more than :data:`JOURNAL_MAX_BYTES`
    in all nor :data:`JOURNAL_MAX_LINE` per line; it is opened only if it is a
    regular file (not a link, FIFO or device), and checked again once open. A
    line that is not JSON (``NaN`` and ``Infinity`` included), not an entry
    ``{"key": ..., "row": {...}}`` or too long is counted in ``bad_lines``; a
    last line without its newline (cut short by an interruption) is skipped.
    ``problem`` says why nothing was read: not a regular file, too large,
    unreadable, or a journal of another pinodual version (a missing journal
    is no problem: the sweep stopped before it was opened).
    """
    rows: dict[str, list[dict[str, Any]]] = {}
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return _Entries(rows, 0, None)
    except OSError as exc:
        return _Entries(rows, 0, f"cannot be read ({os_reason(exc)})")
    if not stat.S_ISREG(st.st_mode):
        return _Entries(rows, 0, f"is {_kind(st.st_mode)}, not a regular file")
    if st.st_size > JOURNAL_MAX_BYTES:
        return _Entries(rows, 0, f"is larger than {JOURNAL_MAX_BYTES} bytes")
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0)
             | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        return _Entries(rows, 0, f"cannot be read ({os_reason(exc)})")
    bad = 0
    limit = JOURNAL_MAX_LINE + 1
    try:
        with os.fdopen(fd, "rb") as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if not stat.S_ISREG(mode):  # replaced between lstat and open
                return _Entries(rows, 0, f"is {_kind(mode)}, not a regular file")
            header = fh.readline(limit)
            if header.rstrip(b"\n") != _journal_header().encode("utf-8"):
                return _Entries(rows, 0, "was not written by this pinodual version")
            total = len(header)
            while True:
                line = fh.readline(limit)
                total += len(line)
                if not line:
                    break
                if total > JOURNAL_MAX_BYTES:
                    return _Entries(rows, bad, f"is larger than {JOURNAL_MAX_BYTES} bytes")
                if not line.endswith(b"\n"):
                    if len(line) < limit:
                        break  # the last line, cut short
                    bad += 1  # too long: skip the rest of it
                    while line and not line.endswith(b"\n") and total <= JOURNAL_MAX_BYTES:
                        line = fh.readline(limit)
                        total += len(line)
                    continue
                try:
                    entry = json.loads(line.decode("utf-8"), parse_constant=_no_constant)
                except (ValueError, RecursionError):
                    bad += 1
                    continue
                if not isinstance(entry, dict) or set(entry) != {"key", "row"} or \
                        not isinstance(entry["key"], str) or not isinstance(entry["row"], dict):
                    bad += 1
                    continue
                if keys is None or entry["key"] in keys:
                    rows.setdefault(entry["key"], []).append(entry["row"])
    except OSError as exc:
        return _Entries(rows, bad, f"cannot be read ({os_reason(exc)})")
    return _Entries(rows, bad, None)


def read_journal(path: str | Path) -> dict[str, dict[str, Any]]:
    """The entries of a journal by run key (the first one of each key).

    {} for a journal of another pinodual version, one that is not a regular
    file or is larger than :data:`JOURNAL_MAX_BYTES`. Lines that are no journal
    entry and a last line cut short by an interruption are skipped. The rows
    are as stored: a resumed sweep also checks each row against its run (see
    :func:`run_sweep`).
    """
    return {k: v[0] for k, v in _journal_entries(Path(path)).rows.items()}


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

    The columns are (name, is a bool) in :func:`run_point`'s order: those of a
    run with no sample, whose values are None (metrics) or false (converged).
    None when the run's configuration no longer resolves.
    """
    try:
        cfg = spec.experiment_with_overrides().resolved(spec.gains)
    except PinodualError:
        return None
    layout = task_layout(cfg)
    m = stack_metrics({name: np.zeros((0, 6)) for name in layout}, layout, cfg["dt"], True)
    flat: dict[str, Any] = {}
    for alias in ("primary", "secondary"):
        if alias in m:
            flat.update(_flat(alias, m[alias]))
    for name, tm in m["tasks"].items():
        flat.update(_flat(f"tasks.{name}", tm))
    return cfg["seed"], tuple((k, isinstance(v, bool)) for k, v in flat.items())


def _checked_row(spec: RunSpec, row: Mapping[str, Any],
                 schemas: dict[str, tuple[Any, tuple[tuple[str, bool], ...]] | None]
                 ) -> dict[str, Any] | None:
    """``row`` as :func:`run_point` gives it for ``spec``, or None if any field differs.

    Every column must be there and no other, each of the type the run produces
    (``converged`` a bool, ``samples`` an int >= 0, metrics None or a finite
    float >= 0, ...), and the grid, experiment, gains, seed and parameter
    values those of ``spec``. The row returned has run_point's column order and
    ``run`` = ``spec.index``.
    """
    cache = _digest([spec.grid, spec.experiment.name, spec.gains,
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
        cols = [*_FIXED_COLUMNS, *labels, "converged", "error"]
        error = row["error"]
        if set(row) != set(cols) or not _same_json(row["seed"], spec.seed) or \
                row["converged"] is not False or not isinstance(error, str) or \
                not error.strip() or len(error) > 300:
            return None
    else:
        file_seed, metrics = schema
        cols = [*_FIXED_COLUMNS, *labels, *_RUN_COLUMNS, *(c for c, _ in metrics)]
        seed = spec.seed if spec.seed is not None else file_seed
        if set(row) != set(cols) or not _same_json(row["seed"], seed):
            return None
        if not all(_RUN_CHECKS[c](row[c]) for c in _RUN_COLUMNS):
            return None
        if not all((_is_bool if is_bool else _is_metric)(row[c]) for c, is_bool in metrics):
            return None
    return {c: spec.index if c == "run" else row[c] for c in cols}


class _Recovered(NamedTuple):
    """Rows taken from interrupted sweeps, by run index, and what could not be used."""

    done: dict[int, dict[str, Any]]
    invalid: int
    ignored: list[str]


def _recover(out: Path, runs: Sequence[RunSpec]) -> _Recovered:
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
        entries = _journal_entries(partial / JOURNAL, keys)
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
    return _Recovered(done, invalid, ignored)


def _recovery_note(rec: _Recovered) -> str | None:
    """The one line saying which journal rows a resumed sweep could not use, or None."""
    parts = []
    if rec.invalid:
        parts.append(f"{rec.invalid} journal row{' was' if rec.invalid == 1 else 's were'} "
                     f"invalid and {'is' if rec.invalid == 1 else 'are'} recomputed")
    if rec.ignored:
        more = f" (and {len(rec.ignored) - 1} more journals)" if len(rec.ignored) > 1 else ""
        parts.append(f"journal {rec.ignored[0]}{more}: not read, its runs are recomputed")
    return "; ".join(parts) or None


class _Journal:
    """Append-only file of finished rows (one JSON line each, flushed at once)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows = 0
        self.fh = create_stream(path)
        try:
            self._write(_journal_header() + "\n")
        except BaseException:
            self.close()
            raise

    def _write(self, text: str) -> None:
        self.fh.write(text)
        self.fh.flush()

    def add(self, key: str, row: Mapping[str, Any]) -> None:
        self._write(json.dumps({"key": key, "row": row}, allow_nan=False) + "\n")
        self.rows += 1

    def close(self) -> None:
        with suppress(OSError):  # a full disk: what was flushed stays
            self.fh.close()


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


# --- the sweep ----------------------------------------------------------------------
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
    :func:`run_point`), ``summary.json`` and ``summary.md`` (see
    :func:`pinodual.study.sweep_summary.summarise`), one figure per grid and
    gain provider, ``config.json`` (each grid's experiments as run, after the
    fixed overrides, its gains, parameters and seeds, and the package
    versions), ``sweep.toml`` (the sweep file as given) and the manifest. The
    folder is written like every pinodual results folder (built under a
    hidden partial name, renamed into place at the end, an existing folder
    replaced only if pinodual wrote it). While it runs, the partial folder
    keeps a journal of the finished rows; a sweep into the same ``out`` after
    an interruption or an error takes the rows of runs that are still in the
    grid, unchanged, from there, checks each one field by field, and runs only
    the others (see ``docs/sweeps.md``).

    Args:
        sweep: The sweep (:func:`load_sweep`).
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
            a worker cannot see, see :func:`run_point`): the sweep stops.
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
        recovered = _recover(target, runs)
        try:
            with atomic_dir(target) as tmp:
                journal: _Journal | None = None
                try:
                    journal = _Journal(tmp / JOURNAL)
                    summary = _sweep_into(tmp, sweep, runs, client, journal, recovered,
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


def _sweep_into(tmp: Path, sweep: Sweep, runs: Sequence[RunSpec], client: Any,
                journal: _Journal, recovered: _Recovered,
                progress: Callable[[int, int], None] | None,
                run: Callable[[RunSpec], dict[str, Any]],
                note: Callable[[str], None] | None) -> dict[str, Any]:
    """Run the sweep into the partial folder ``tmp``, journal each row, write the files."""
    from pinodual.study.results import json_text, versions
    from pinodual.study.sweep_summary import plot_grids, summarise, summary_markdown

    done = recovered.done
    total = len(runs)
    try:
        for i, row in sorted(done.items()):
            journal.add(runs[i].key, row)
        count = {"n": len(done)}
        if progress is not None:
            progress(count["n"], total)
        message = _recovery_note(recovered)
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
    labels = sweep.labels
    summary = summarise(sweep, rows)
    config = {"sweep": sweep.name, "source": sweep.source,
              "grids": [_grid_config(g) for g in sweep.grids],
              "objective": _objective_dict(sweep.objective), "versions": versions()}
    atomic_write_text(tmp / "runs.csv", _csv_text(rows, labels))
    atomic_write_text(tmp / "summary.json", json_text(summary, tmp / "summary.json"))
    atomic_write_text(tmp / "summary.md", summary_markdown(sweep, summary))
    atomic_write_text(tmp / "config.json", json_text(config, tmp / "config.json"))
    atomic_write_bytes(tmp / "sweep.toml", sweep.text.encode("utf-8"))
    plot_grids(sweep, summary, tmp)
    remove_written(tmp / JOURNAL)
    return summary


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
