"""Reading a sweep file: every table checked, the experiments loaded, every run expanded.

A sweep file (TOML, documented in ``docs/sweeps.md``) holds one or more
``[[grid]]`` tables, each a product of experiment files x gain providers x
parameter values x seeds, with fixed overrides (``[set]``, ``[grid.set]``) of
the experiments' configuration, and an optional ``[objective]``.
:func:`load_sweep` reads and checks the file, and every run of the grid (each
point's configuration is validated like an experiment file,
:mod:`pinodual.study.sweep.grid`), so that a bad key or value is one
:class:`~pinodual.ConfigError` before anything runs. The result is a
:class:`~pinodual.study.sweep.spec.Sweep`.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pinodual._validate import shown
from pinodual.exceptions import ConfigError
from pinodual.study.experiments import (
    GAINS,
    MAX_NAME_CHARS,
    MAX_PATH_CHARS,
    MAX_TEXT_CHARS,
    Experiment,
    absolute_path,
    check_table,
    load_experiment,
    read_toml_file,
)
from pinodual.study.sweep.dotted_keys import (
    MAX_KEY_CHARS,
    check_key,
    check_length,
    check_value,
    key_shown,
    path_parts,
    set_path,
)
from pinodual.study.sweep.grid import expand
from pinodual.study.sweep.run import FIXED_COLUMNS, RUN_COLUMNS
from pinodual.study.sweep.spec import Grid, Objective, Parameter, Requirement, RunSpec, Sweep

__all__ = ["MAX_RUNS", "MAX_VALUES", "load_sweep", "sweep_from_dict"]

MAX_RUNS = 1_000_000
"""Most runs a sweep may hold (a sweep file is read like an experiment file, at most 1 MiB);
the count is the product of the grid's sizes, checked before any run is expanded."""
MAX_VALUES = 10_000
"""Most values of one parameter."""
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_OBJECTIVE_EXPERIMENTS = ("sum", "mean", "max")
_OBJECTIVE_SEEDS = ("median", "mean", "max")


def _str_list(value: Any, key: str, src: str, most: int = MAX_NAME_CHARS) -> list[str]:
    if not isinstance(value, list) or not value or \
            not all(isinstance(v, str) and v for v in value):
        raise ConfigError(f"must be a non-empty list of strings, got {shown(value)}", src, key)
    for i, v in enumerate(value):
        check_length(v, f"{key}[{i}]", src, most)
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


def _assignments(data: Any, key: str, src: str) -> list[tuple[str, Any]]:
    """The ``set`` table: dotted key -> one value."""
    if data is None:
        return []
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table of dotted keys and values", src, key)
    out = []
    for k, v in data.items():
        where = f"{key}.{key_shown(str(k))}"
        check_key(str(k), src, where)
        if isinstance(v, Mapping):
            raise ConfigError("must be a value, not a table (quote the dotted key: "
                              "\"simulation.duration\" = 5.0)", src, f"{key}.{k}")
        check_value(v, src, where)
        out.append((str(k), v))
    return out


def _parameters(data: Any, key: str, src: str) -> tuple[Parameter, ...]:
    if data is None:
        return ()
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table: label = [values] or label = "
                          "{ keys = [...], values = [...] }", src, key)
    out = []
    for label, spec in data.items():
        if not isinstance(spec, Mapping):  # the label is the key
            check_key(str(label), src, f"{key}.{key_shown(str(label))}")
        check_length(str(label), f"{key}.{key_shown(str(label))}", src, MAX_NAME_CHARS)
        where = f"{key}.{label}"
        if label in FIXED_COLUMNS or label in RUN_COLUMNS or \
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
            check_key(k, src, f"{where}.keys[{i}]")
        if not isinstance(values, list) or not 1 <= len(values) <= MAX_VALUES:
            raise ConfigError(f"must be a list of 1 to {MAX_VALUES} values, "
                              f"got {shown(values)}", src, where)
        check_value(values, src, where)
        out.append(Parameter(str(label), keys, tuple(values)))
    _check_distinct_keys(out, key, src)
    return tuple(out)


def _check_distinct_keys(params: Sequence[Parameter], key: str, src: str) -> None:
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
            parts = tuple(path_parts(k))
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
    check_length(metric, f"{key}.metric", src, MAX_NAME_CHARS)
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
        check_length(equals, f"{key}.equals", src, MAX_NAME_CHARS)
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
    check_length(metric, "objective.metric", src, MAX_NAME_CHARS)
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
    check_length(name, "name", src, MAX_NAME_CHARS)
    desc = top.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("must be a string", src, "description")
    check_length(desc, "description", src, MAX_TEXT_CHARS)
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
                set_path(data_e, k, v, src, where)
            exps.append(Experiment(data_e, exp.source))
        grid = Grid(gname, tuple(exps), tuple(gains), seeds, params)
        grids.append(grid)
        runs += expand(grid, src, gkey, start=len(runs))
    _check_objective(objective, grids, src)
    return Sweep(name, desc, src, text, tuple(grids), objective, tuple(runs))


def _columns(grids: Sequence[Grid]) -> list[str]:
    """Every column a row of these grids may have (for checking the objective's names)."""
    metrics = [f"{m}_{part}" for m in ("final", "iae", "max", "rms")
               for part in ("translation", "rotation", "joint")]
    cols = list(FIXED_COLUMNS) + list(RUN_COLUMNS)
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
