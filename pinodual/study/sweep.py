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
import functools
import hashlib
import io
import itertools
import json
import math
import os
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ParamSpec

import numpy as np

from pinodual._validate import shown
from pinodual.exceptions import ConfigError, PinodualError
from pinodual.io import (
    atomic_dir,
    atomic_write_bytes,
    atomic_write_text,
    check_output_dir,
    stale_partials,
)
from pinodual.study.experiments import (
    GAINS,
    Experiment,
    absolute_path,
    build_stack,
    check_table,
    input_files,
    load_experiment,
    make_arm,
    read_toml_file,
)
from pinodual.study.parallel import Cluster, connect, run_tasks

__all__ = [
    "JOURNAL",
    "MAX_RUNS",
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
"""Most runs a sweep may hold (a sweep file is read like an experiment file, at most 1 MiB)."""
_MAX_VALUES = 10_000
"""Most values of one parameter."""
JOURNAL = "journal.jsonl"
"""The file of finished rows kept in a sweep's partial folder (removed once it is complete)."""
OUTPUT_FILES = ("runs.csv", "summary.json", "summary.md", "config.json", "sweep.toml")
"""What a sweep folder holds, besides one figure per grid and gain provider
(``<grid>-<gains>.png``) and the manifest."""
_JOURNAL_FORMAT = 1
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_INDEX = re.compile(r"\[(\d+)\]")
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


def _str_list(value: Any, key: str, src: str) -> list[str]:
    if not isinstance(value, list) or not value or \
            not all(isinstance(v, str) and v for v in value):
        raise ConfigError(f"must be a non-empty list of strings, got {shown(value)}", src, key)
    if len(set(value)) != len(value):
        raise ConfigError(f"lists an entry twice: {shown(value)}", src, key)
    return list(value)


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
            if not part.isdigit() or int(part) >= len(node):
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
        if isinstance(v, Mapping):
            raise ConfigError("must be a value, not a table (quote the dotted key: "
                              "\"simulation.duration\" = 5.0)", src, f"{key}.{k}")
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
        where = f"{key}.{label}"
        if label in _FIXED_COLUMNS or label in _RUN_COLUMNS or \
                label.startswith(("primary.", "secondary.", "tasks.")):
            raise ConfigError("is the name of a results column; choose another label", src,
                              where)
        if isinstance(spec, Mapping):
            t = check_table(spec, where, src, ("keys", "values"))
            keys = tuple(_str_list(t["keys"], f"{where}.keys", src))
            values = t["values"]
        else:
            keys, values = (str(label),), spec
        if not isinstance(values, list) or not 1 <= len(values) <= _MAX_VALUES:
            raise ConfigError(f"must be a list of 1 to {_MAX_VALUES} values, "
                              f"got {shown(values)}", src, where)
        out.append((str(label), keys, tuple(values)))
    return tuple(out)


def _requirement(data: Any, key: str, src: str) -> Requirement:
    t = check_table(data, key, src, ("metric",), ("max", "min", "equals", "experiments"))
    metric = t["metric"]
    if not isinstance(metric, str) or not metric:
        raise ConfigError(f"must be a column name, got {shown(metric)}", src, f"{key}.metric")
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
    desc = top.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("must be a string", src, "description")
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
        exps: list[Experiment] = []
        names: dict[str, str] = {}
        for ei, entry in enumerate(_str_list(g["experiments"], f"{gkey}.experiments", src)):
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
        total += len(combos) * len(exps) * len(gains) * len(seeds)
        if total > MAX_RUNS:
            raise ConfigError(f"the sweep would have more than {MAX_RUNS} runs", src, gkey)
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
    robots: set[str] = set()
    built: set[tuple[str, str]] = set()
    for gains in grid.gains:
        for combo in combos:
            overrides: list[tuple[str, Any]] = []
            shown_params = []
            for (label, keys, _), value in zip(grid.parameters, combo, strict=True):
                overrides += [(k, value) for k in keys]
                shown_params.append(f"{label} = {json.dumps(value)}")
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
                for seed in seeds:
                    key = _digest([base_digest[exp.name], grid.name, gains, seed,
                                   [list(p) for p in spec.params], [list(o) for o in overrides]])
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


def read_journal(path: str | Path) -> dict[str, dict[str, Any]]:
    """The rows of a journal by run key; {} for a journal of another pinodual version.

    A last line cut short by an interruption, and any line that is not a
    journal entry, are skipped.
    """
    out: dict[str, dict[str, Any]] = {}
    try:
        lines = Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return out
    if not lines or lines[0] != _journal_header():
        return out
    for line in lines[1:]:
        try:
            entry = json.loads(line)
        except ValueError:
            continue
        if isinstance(entry, dict) and isinstance(entry.get("key"), str) \
                and isinstance(entry.get("row"), dict):
            out[entry["key"]] = entry["row"]
    return out


def _recover(out: Path, runs: Sequence[RunSpec]) -> dict[int, dict[str, Any]]:
    """Rows of ``runs`` found in the journals of interrupted sweeps into ``out``."""
    found: dict[str, dict[str, Any]] = {}
    for partial in stale_partials(out):
        found.update(read_journal(partial / JOURNAL))
    done = {}
    for spec in runs:
        row = found.get(spec.key)
        if row is not None:
            done[spec.index] = {**row, "run": spec.index}
    return done


class _Journal:
    """Append-only file of finished rows (one JSON line each, flushed at once)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fh = path.open("w", encoding="utf-8")
        self.fh.write(_journal_header() + "\n")
        self.fh.flush()

    def add(self, key: str, row: Mapping[str, Any]) -> None:
        self.fh.write(json.dumps({"key": key, "row": row}, allow_nan=False) + "\n")
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


# --- the sweep ----------------------------------------------------------------------
_P = ParamSpec("_P")


class _KeepJournal(BaseException):
    """A run's :class:`ConfigError`, carried through :func:`~pinodual.io.atomic_dir`.

    Like Ctrl-C or SIGTERM (a ``BaseException``), it leaves the partial folder
    and its journal in place for the next sweep into the same folder to resume;
    :func:`_journal_kept` turns it back into a one-line ``ConfigError``.
    """

    def __init__(self, error: ConfigError, source: str, done: int, total: int) -> None:
        super().__init__(str(error))
        self.error = ConfigError(f"{error}; the sweep stopped with {done} of {total} runs "
                                 "done, kept for the same command to resume", source)


def _journal_kept(fn: Callable[_P, dict[str, Any]]) -> Callable[_P, dict[str, Any]]:
    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> dict[str, Any]:
        try:
            return fn(*args, **kwargs)
        except _KeepJournal as stop:
            raise stop.error from None

    return wrapper


@_journal_kept
def run_sweep(
    sweep: Sweep,
    out: str | Path,
    cluster: Cluster | None = None,
    progress: Callable[[int, int], None] | None = None,
    run: Callable[[RunSpec], dict[str, Any]] = run_point,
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
    an interruption takes the rows of runs that are still in the grid from
    there and runs only the others (see ``docs/sweeps.md``).

    Args:
        sweep: The sweep (:func:`load_sweep`).
        out: The results folder.
        cluster: Where the runs go (default: serially in this process).
        progress: Called as ``progress(done, total)`` after each run (and once
            before the first, with the resumed count).
        run: The run function (a top-level function of a :class:`RunSpec`).

    Returns:
        The summary (also in ``summary.json``) with ``"resumed"``: the number of
        rows taken from an interrupted sweep.

    Raises:
        ConfigError: The cluster cannot be reached, or a run raised one (a file
            a worker cannot see, see :func:`run_point`): the sweep stops, and
            its partial folder keeps the journal of the finished runs, which
            the next sweep into ``out`` resumes from.
        ResultsError: ``out`` is refused or cannot be written.
    """
    from pinodual.study.results import json_text, versions
    from pinodual.study.sweep_summary import plot_grids, summarise, summary_markdown

    cluster = cluster or Cluster()
    target = check_output_dir(out, flag="results folder")
    runs = list(sweep.runs)
    with connect(cluster) as client:
        done = _recover(target, runs)
        total = len(runs)
        with atomic_dir(target) as tmp:
            journal = _Journal(tmp / JOURNAL)
            try:
                for i, row in sorted(done.items()):
                    journal.add(runs[i].key, row)
                count = {"n": len(done)}
                if progress is not None:
                    progress(count["n"], total)

                def finished(i: int, row: dict[str, Any]) -> None:
                    journal.add(runs[i].key, row)
                    count["n"] += 1
                    if progress is not None:
                        progress(count["n"], total)

                try:
                    rows = run_tasks(run, runs, client, done=done, on_result=finished)
                except ConfigError as exc:  # e.g. a file a worker cannot see: stop, keep
                    raise _KeepJournal(exc, sweep.source, count["n"], total) from None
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
            (tmp / JOURNAL).unlink()
    return {**summary, "resumed": len(done)}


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
