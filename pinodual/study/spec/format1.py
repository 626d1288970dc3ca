"""The first experiment format (``[model]``, ``[primary]``, ``[secondary]``, ``[fixed]``).

Files of this format are still read: they are checked as they always were and
converted to the same experiment in format 2 (docs/experiments.md, "The first
format"): the paper's relative task {3} in {2} named ``R`` over arm A's hand
{2} in {1} named ``k``, with gains ``K1`` and ``K2``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pinodual.exceptions import ConfigError
from pinodual.study.spec.gains import read_adaptive, read_nipid
from pinodual.study.spec.robot import read_model_section, v1_robot
from pinodual.study.spec.sections import read_simulation
from pinodual.study.spec.targets import read_pose_target
from pinodual.study.spec.values import (
    CONVERGED_FIRST_LEVEL,
    CONVERGED_OTHER_LEVELS,
    MAX_GAIN,
    MAX_NAME_CHARS,
    at_most,
    check_table,
    number,
    text,
)

__all__ = ["is_first_format", "read_first_format"]


def is_first_format(data: Any) -> bool:
    """Whether parsed TOML is of the first format."""
    return isinstance(data, Mapping) and "levels" not in data and (
        "model" in data or "primary" in data or "fixed" in data)


def read_first_format(data: Mapping[str, Any], src: str) -> dict[str, Any]:
    """A file of the first format, checked, as the same experiment in format 2."""
    return _from_v1(_validate_v1(data, src))


def _validate_v1(data: Mapping[str, Any], src: str) -> dict[str, Any]:
    """Validate a file of the first format (``[model]``, ``[primary]``, ``[secondary]``)."""
    top = check_table(data, "", src, ("name", "model", "simulation", "primary", "secondary",
                                      "fixed", "nipid"),
                      ("description", "nipid_scaled", "adaptive"))
    if not isinstance(top["name"], str) or not top["name"]:
        raise ConfigError("must be a non-empty string", src, "name")
    at_most(top["name"], "name", src, MAX_NAME_CHARS)
    desc = text(top.get("description", ""), "description", src)
    model = read_model_section(top["model"], src)
    sim = read_simulation(top["simulation"], src)
    f = check_table(top["fixed"], "fixed", src, ("K1", "K2"))
    out: dict[str, Any] = {
        "name": top["name"],
        "description": desc,
        "model": model,
        "simulation": sim,
        "primary": read_pose_target(top["primary"], "primary", src, sim["dt"]),
        "secondary": read_pose_target(top["secondary"], "secondary", src, sim["dt"]),
        "fixed": {"K1": float(number(f["K1"], "fixed.K1", src, lo=0.0, hi=MAX_GAIN)),
                  "K2": float(number(f["K2"], "fixed.K2", src, lo=0.0, hi=MAX_GAIN))},
        "nipid": read_nipid(top["nipid"], "nipid", src),
    }
    if "nipid_scaled" in top:
        out["nipid_scaled"] = read_nipid(top["nipid_scaled"], "nipid_scaled", src)
    if "adaptive" in top:
        out["adaptive"] = read_adaptive(top["adaptive"], "adaptive", src)
    return out


def _from_v1(old: Mapping[str, Any]) -> dict[str, Any]:
    """A validated file of the first format as the same experiment in format 2."""
    robot = v1_robot(old["model"])
    fixed = old["fixed"]
    levels = [
        {"tasks": [{"type": "frame", "frame": 3, "reference": 2, "mode": "pose",
                    "error": "paper", "target": old["primary"], "name": "R", "weight": 1.0,
                    "K": fixed["K1"], "threshold": CONVERGED_FIRST_LEVEL}]},
        {"tasks": [{"type": "frame", "frame": 2, "reference": 1, "mode": "pose",
                    "error": "paper", "target": old["secondary"], "name": "k", "weight": 1.0,
                    "K": fixed["K2"], "threshold": CONVERGED_OTHER_LEVELS}]},
    ]
    out: dict[str, Any] = {"name": old["name"], "description": old["description"],
                           "robot": robot, "simulation": old["simulation"], "levels": levels}
    for section in ("nipid", "nipid_scaled", "adaptive"):
        if section in old:
            out[section] = old[section]
    return out
