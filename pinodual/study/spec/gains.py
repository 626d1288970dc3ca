"""Gain providers of ``--gains`` (docs/experiments.md, "Gains"; docs/adaptive.md).

Each provider is one entry of :data:`GAIN_PROVIDERS`: the file section holding
its parameters (applied to every task), how the section is checked, and the
providers it builds for a run's tasks, level by level in file order.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pinodual.control.constraints import Constraint, JointVelocityLimits
from pinodual.control.gains import NIPID, AdaptiveGain, FixedGain, GainProvider
from pinodual.exceptions import ConfigError
from pinodual.models.dual_arm import DualArm
from pinodual.study.spec.registry import Kind, Registry
from pinodual.study.spec.tasks import TaskSpec
from pinodual.study.spec.values import (
    MAX_GAIN,
    MAX_POSITION_M,
    boolean,
    check_table,
    number,
    one_of,
    seed_value,
    vector,
)

__all__ = ["ADAPTIVE_DEFAULTS", "GAIN_PROVIDERS", "GainKind", "read_adaptive", "read_nipid"]


@dataclass(frozen=True)
class GainKind(Kind):
    """A gain provider of ``--gains``: its section, and the providers it builds.

    Attributes:
        providers: ``providers(arm, section, tasks)``: one provider per task (its
            section's checked parameters, None for a provider without one).
        section: The file section of its parameters (None: none).
        read_section: ``read(table, key, src)``: the section checked.
        section_optional: Whether a file may leave the section out (every
            parameter then takes its default).
        task_key: A key every task must then hold (``K`` for fixed gains).
        constraints: Constraints the provider adds to the stack, from its section.

    """

    providers: Callable[[DualArm, Mapping[str, Any] | None, Sequence[TaskSpec]],
                        list[GainProvider]]
    section: str | None = None
    read_section: Callable[[Any, str, str], dict[str, Any]] | None = None
    section_optional: bool = False
    task_key: str | None = None
    constraints: Callable[[DualArm, Mapping[str, Any]], list[Constraint]] = field(
        default=lambda arm, section: [])


GAIN_PROVIDERS: Registry[GainKind] = Registry("gain provider")
"""The gain providers of ``--gains``, in the order the docs and ``--help`` list them."""

ADAPTIVE_DEFAULTS: dict[str, Any] = {
    "gain_max": 60.0,
    "rate": 1e5,
    "tolerance": 1e-4,
    "integral_time": 0.3,
    "integral_max": 0.2,
    "seed": 0,
    "limit_joint_speed": True,
}
"""The ``[adaptive]`` parameters of every experiment, a key the file leaves out takes
this value (docs/adaptive.md)."""

_NIPID_KEYS = ("gain", "eta_i", "eta_p", "eta_d", "seed")
_NIPID_OPTIONAL = ("history", "u_max", "inputs", "initial_weights")


def read_nipid(data: Any, key: str, src: str) -> dict[str, Any]:
    """An ``[nipid]`` or ``[nipid_scaled]`` section, checked, optional keys filled in."""
    t = check_table(data, key, src, _NIPID_KEYS, _NIPID_OPTIONAL)
    out: dict[str, Any] = {
        "gain": float(number(t["gain"], f"{key}.gain", src, lo=0.0, lo_open=True, hi=MAX_GAIN)),
        "eta_i": float(number(t["eta_i"], f"{key}.eta_i", src, lo=0.0, hi=MAX_GAIN)),
        "eta_p": float(number(t["eta_p"], f"{key}.eta_p", src, lo=0.0, hi=MAX_GAIN)),
        "eta_d": float(number(t["eta_d"], f"{key}.eta_d", src, lo=0.0, hi=MAX_GAIN)),
        "seed": seed_value(t["seed"], f"{key}.seed", src),
        "history": one_of(t.get("history", "zero"), f"{key}.history", src, ("zero", "first")),
        "u_max": float(number(t.get("u_max", 0.0), f"{key}.u_max", src, lo=0.0, hi=MAX_GAIN)),
        "inputs": one_of(t.get("inputs", "paper"), f"{key}.inputs", src,
                         ("paper", "time-scaled")),
    }
    if "initial_weights" in t:
        w = vector(t["initial_weights"], f"{key}.initial_weights", src, bound=MAX_GAIN)
        if min(w) < 0 or sum(w) <= 0:
            raise ConfigError("must be 3 numbers >= 0 with a positive sum", src,
                              f"{key}.initial_weights")
        out["initial_weights"] = w
    return out


def read_adaptive(data: Any, key: str, src: str) -> dict[str, Any]:
    """The ``[adaptive]`` section, every key optional (:data:`ADAPTIVE_DEFAULTS`)."""
    t = {**ADAPTIVE_DEFAULTS, **check_table(data, key, src, (), tuple(ADAPTIVE_DEFAULTS))}
    return {
        "gain_max": float(number(t["gain_max"], f"{key}.gain_max", src, lo=0.0, lo_open=True,
                                 hi=MAX_GAIN)),
        "rate": float(number(t["rate"], f"{key}.rate", src, lo=0.0, hi=MAX_GAIN)),
        "tolerance": float(number(t["tolerance"], f"{key}.tolerance", src, lo=0.0,
                                  hi=MAX_POSITION_M)),
        "integral_time": float(number(t["integral_time"], f"{key}.integral_time", src, lo=0.0,
                                      hi=MAX_GAIN)),
        "integral_max": float(number(t["integral_max"], f"{key}.integral_max", src, lo=0.0,
                                     hi=MAX_GAIN)),
        "seed": seed_value(t["seed"], f"{key}.seed", src),
        "limit_joint_speed": boolean(t["limit_joint_speed"], f"{key}.limit_joint_speed", src),
    }


def _nipid_providers(arm: DualArm, p: Mapping[str, Any] | None, tasks: Sequence[TaskSpec]
                     ) -> list[GainProvider]:
    """One NI-PID per task; one seed draws every task's initial weights, in task order.

    ``initial_weights`` replaces the draws by the same [w1, w2, w3] everywhere
    (the draws are still made, so the other parameters' runs are unchanged).
    """
    assert p is not None
    rng = np.random.default_rng(p["seed"])
    u_max = p["u_max"] if p["u_max"] > 0 else None
    kw: dict[str, Any] = dict(history=p["history"], u_max=u_max, inputs=p["inputs"])
    out: list[GainProvider] = []
    for t in tasks:
        dim = t.kind.dim(arm, t)
        w = rng.uniform(0.0, 1.0, size=(dim, 3))
        if "initial_weights" in p:
            w = np.tile(p["initial_weights"], (dim, 1))
        out.append(NIPID(dim, p["gain"], p["eta_i"], p["eta_p"], p["eta_d"], weights=w, **kw))
    return out


def _adaptive_providers(arm: DualArm, p: Mapping[str, Any] | None, tasks: Sequence[TaskSpec]
                        ) -> list[GainProvider]:
    """One :class:`AdaptiveGain` per task; one seed draws every task's initial gains."""
    assert p is not None
    rng = np.random.default_rng(p["seed"])
    out: list[GainProvider] = []
    for t in tasks:
        dim = t.kind.dim(arm, t)
        blocks = t.kind.gain_blocks(dim)
        k0 = rng.uniform(0.0, p["gain_max"], size=len(blocks))
        gain = AdaptiveGain(dim, blocks, gain_max=p["gain_max"], rate=p["rate"],
                            tolerance=p["tolerance"], integral_time=p["integral_time"],
                            integral_max=p["integral_max"], gains=k0)
        # the speed limits are the stack's (GainKind.constraints: limit_joint_speed), not
        # the provider's own request (AdaptiveGain's deprecated default)
        gain.limits_joint_speed = False
        out.append(gain)
    return out


def _fixed_providers(arm: DualArm, p: Mapping[str, Any] | None, tasks: Sequence[TaskSpec]
                     ) -> list[GainProvider]:
    out: list[GainProvider] = []
    for t in tasks:
        assert t.K is not None
        out.append(FixedGain(t.K))
    return out


GAIN_PROVIDERS.add(GainKind(
    "fixed", "the fixed gain K of each task (u = K e)", _fixed_providers, task_key="K"))
GAIN_PROVIDERS.add(GainKind(
    "nipid", "the paper's neural incremental PID (eqs. 5-8), parameters of [nipid]",
    _nipid_providers, section="nipid", read_section=read_nipid))
GAIN_PROVIDERS.add(GainKind(
    "nipid-scaled", "the NI-PID with the documented changes of [nipid_scaled]",
    _nipid_providers, section="nipid_scaled", read_section=read_nipid))
GAIN_PROVIDERS.add(GainKind(
    "adaptive", "the adaptive gain of [adaptive] (AdaptiveGain; the section is optional)",
    _adaptive_providers, section="adaptive", read_section=read_adaptive, section_optional=True,
    constraints=lambda arm, p: ([JointVelocityLimits(arm, method="scale-levels")]
                                if p["limit_joint_speed"] else [])))
