"""The grid expansion: every run of one grid, each point's configuration validated.

Order (the order of the rows): in a grid, gain providers, then the parameters
(in file order, the last varying fastest), then experiments, then seeds. A
provider without random weights (fixed gains) runs once, whatever the seeds.
"""

from __future__ import annotations

import itertools
import json
from typing import Any

from pinodual.exceptions import ConfigError
from pinodual.study.experiments import build_stack, make_arm
from pinodual.study.sweep.run_keys import digest, file_digest, run_input_files, run_key
from pinodual.study.sweep.spec import Grid, RunSpec

__all__ = ["expand"]


def _shown_value(value: Any) -> str:
    """A parameter value as JSON, shortened to about 40 characters for a message."""
    text = json.dumps(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def expand(grid: Grid, src: str, gkey: str, start: int) -> list[RunSpec]:
    """Every run of ``grid``, each point's configuration validated.

    Args:
        grid: The grid.
        src: The sweep file, for messages.
        gkey: The grid's key in the file (``grid[0]``), for messages.
        start: The index of its first run in the sweep.

    Raises:
        ConfigError: A point the experiment format refuses, or whose robot or
            stack cannot be built: one line naming the grid, the provider, the
            parameter values and the experiment.
    """
    out: list[RunSpec] = []
    combos = list(itertools.product(*(values for _, _, values in grid.parameters)))
    base_digest = {e.name: digest(e.data) for e in grid.experiments}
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
                    robot_key = digest(cfg["robot"])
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
                inputs = [[k, file_digest(path, contents)] for k, path in run_input_files(cfg)]
                for seed in seeds:
                    key = run_key(base_digest[exp.name], grid.name, gains, seed, spec.params,
                                  overrides, inputs)
                    out.append(RunSpec(start + len(out), key, grid.name, exp, gains, seed,
                                       spec.params, spec.overrides))
    return out
