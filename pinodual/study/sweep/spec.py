"""A sweep as typed: its grids, its objective and requirements, and every run.

Frozen dataclasses built by :func:`~pinodual.study.sweep.loading.sweep_from_dict`
once the sweep file is checked; nothing here reads a file. A :class:`RunSpec`
is all one run needs and is picklable, so Dask can ship it to other processes
and machines.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from pinodual.study.experiments import Experiment
from pinodual.study.sweep.dotted_keys import set_path

__all__ = ["Grid", "Objective", "Parameter", "Requirement", "RunSpec", "Sweep"]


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


class Parameter(NamedTuple):
    """One swept parameter of a grid (a tuple: ``label, keys, values = parameter``).

    Attributes:
        label: Its name: the row's column, the summary's and the figures' axis.
        keys: The dotted keys it sets, each to the same value.
        values: Its values, in file order.
    """

    label: str
    keys: tuple[str, ...]
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Grid:
    """One ``[[grid]]`` table, with its experiments loaded and its overrides applied.

    Attributes:
        name: The grid's name (rows, summary, figure names).
        experiments: The experiments, each after the ``[set]`` and ``[grid.set]`` overrides.
        gains: Gain providers.
        seeds: Seeds (None: the experiment file's seed).
        parameters: Its parameters, in file order.
    """

    name: str
    experiments: tuple[Experiment, ...]
    gains: tuple[str, ...]
    seeds: tuple[int | None, ...]
    parameters: tuple[Parameter, ...]


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: everything :func:`~pinodual.study.sweep.run.run_point` needs.

    Attributes:
        index: Position in the grid order (the row's ``run``).
        key: Digest of everything the row depends on (journal, resume; see
            :mod:`pinodual.study.sweep.run_keys`).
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
            set_path(data, key, value, self.experiment.source, key)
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
