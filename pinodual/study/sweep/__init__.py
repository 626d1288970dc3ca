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

One concept per module:

- :mod:`.spec`: the sweep as typed (:class:`Sweep`, :class:`Grid`,
  :class:`Parameter`, :class:`Objective`, :class:`Requirement`, :class:`RunSpec`);
- :mod:`.dotted_keys`: the dotted keys a sweep sets, their checks, setting a value;
- :mod:`.loading`: reading and checking a sweep file (:func:`load_sweep`,
  :func:`sweep_from_dict`);
- :mod:`.grid`: the expansion of one grid into its runs, each point validated;
- :mod:`.run_keys`: the digest of everything a run's row depends on;
- :mod:`.run`: one run and its row (:func:`run_point`);
- :mod:`.journal`: the journal of finished rows (:func:`read_journal`);
- :mod:`.resume`: the rows of an interrupted sweep taken back, each checked;
- :mod:`.outputs`: the results folder's files (``runs.csv``, :func:`row_columns`,
  the summary, ``config.json``);
- :mod:`.driver`: the sweep itself, on a Dask cluster or in this process
  (:func:`run_sweep`).
"""

from pinodual.study.sweep.dotted_keys import MAX_INDEX, MAX_KEY_CHARS, MAX_VALUE_CHARS
from pinodual.study.sweep.driver import run_sweep
from pinodual.study.sweep.journal import JOURNAL, JOURNAL_MAX_BYTES, JOURNAL_MAX_LINE, read_journal
from pinodual.study.sweep.loading import MAX_RUNS, MAX_VALUES, load_sweep, sweep_from_dict
from pinodual.study.sweep.outputs import OUTPUT_FILES, row_columns
from pinodual.study.sweep.run import run_point
from pinodual.study.sweep.spec import Grid, Objective, Parameter, Requirement, RunSpec, Sweep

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
    "Grid",
    "Objective",
    "Parameter",
    "Requirement",
    "RunSpec",
    "Sweep",
    "load_sweep",
    "read_journal",
    "row_columns",
    "run_point",
    "run_sweep",
    "sweep_from_dict",
]
