"""The top-level sections both file formats share: ``name``, ``description``, ``[simulation]``.

Times in seconds (docs/experiments.md, "[simulation]").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from pinodual.exceptions import ConfigError
from pinodual.study.spec.values import (
    MAX_GAIN,
    MAX_NAME_CHARS,
    at_most,
    boolean,
    check_steps,
    check_table,
    number,
    one_of,
    text,
)

__all__ = ["SimulationSpec", "read_header", "read_simulation"]


@dataclass(frozen=True)
class SimulationSpec:
    """The ``[simulation]`` section, typed.

    Attributes:
        dt: The control and integration step [s].
        duration: The simulated time [s].
        projection: ``"paper"`` (eq. 4) or ``"siciliano"``.
        damping: The damping of the pseudo-inverses (0: none).
        position_limits: ``"clamp"`` (q kept in the joint ranges) or ``"none"``.
        velocity_limits: Whether the whole qdot is scaled into the velocity limits.

    """

    dt: float
    duration: float
    projection: Literal["paper", "siciliano"]
    damping: float
    position_limits: Literal["clamp", "none"]
    velocity_limits: bool

    @classmethod
    def from_config(cls, section: Mapping[str, Any]) -> SimulationSpec:
        """The spec of a checked ``simulation`` table."""
        return cls(**{k: section[k] for k in cls.__dataclass_fields__})


def read_header(top: Mapping[str, Any], src: str) -> tuple[str, str]:
    """The file's ``name`` and ``description`` (default empty), checked."""
    if not isinstance(top["name"], str) or not top["name"]:
        raise ConfigError("must be a non-empty string", src, "name")
    at_most(top["name"], "name", src, MAX_NAME_CHARS)
    desc = text(top.get("description", ""), "description", src)
    return top["name"], desc


def read_simulation(data: Any, src: str) -> dict[str, Any]:
    """The ``[simulation]`` section, checked, optional keys filled in."""
    s = check_table(data, "simulation", src,
                    ("dt", "duration", "projection", "damping"),
                    ("position_limits", "velocity_limits"))
    sim: dict[str, Any] = {
        "dt": float(number(s["dt"], "simulation.dt", src, lo=0.0, lo_open=True)),
        "duration": float(number(s["duration"], "simulation.duration", src, lo=0.0, lo_open=True)),
        "projection": one_of(s["projection"], "simulation.projection", src,
                            ("paper", "siciliano")),
        "damping": float(number(s["damping"], "simulation.damping", src, lo=0.0, hi=MAX_GAIN)),
        "position_limits": one_of(s.get("position_limits", "clamp"), "simulation.position_limits",
                                 src, ("clamp", "none")),
        "velocity_limits": boolean(s.get("velocity_limits", False), "simulation.velocity_limits",
                                 src),
    }
    if sim["dt"] > sim["duration"]:
        raise ConfigError(f"must not exceed simulation.duration ({sim['duration']})", src,
                          "simulation.dt")
    check_steps(sim["duration"], sim["dt"], src, "simulation.dt")
    return sim
