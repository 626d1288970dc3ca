"""Experiments as data: TOML files that hold every parameter of a run.

An experiment file (see ``experiments/constant.toml``) has the sections
``[model]``, ``[simulation]``, ``[primary]``, ``[secondary]``, ``[fixed]``,
``[nipid]`` and optionally ``[nipid_scaled]``. Every key is checked: a missing
or unknown key, a wrong type, NaN or infinity, or an out-of-range value raises
:class:`~pinodual.ConfigError` naming the file and the key. Units: metres,
radians, seconds, hertz.

Targets: the primary target T*_23 is expressed in frame {2}, the secondary
T*_12 in frame {1}; ``rotation = "initial"`` keeps the orientation of the start
configuration, or give roll-pitch-yaw angles [rad]. A ``sinusoid`` sub-table
adds ``amplitude * sin(2 pi frequency t + phase)`` to the translation.
"""

from __future__ import annotations

import copy
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pinodual.control.gains import NIPID, FixedGain, GainProvider
from pinodual.control.simulate import Result, simulate
from pinodual.control.stack import TaskStack
from pinodual.control.tasks import FramePoseTask, RelativePoseTask, SinusoidalPose
from pinodual.control.tasks.targets import TargetLike
from pinodual.exceptions import ConfigError
from pinodual.io import read_input_file
from pinodual.models.dual_arm import DualArm
from pinodual.models.urdf import rpy_matrix

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "GAINS",
    "Experiment",
    "build_stack",
    "experiment_from_dict",
    "load_experiment",
    "make_arm",
    "run_experiment",
]

GAINS = ("fixed", "nipid", "nipid-scaled")
"""Controllers a run can use: the classic fixed K, the paper's NI-PID, and the
NI-PID with the documented changes of ``[nipid_scaled]``."""

_MAX_BYTES = 1 << 20
_MAX_STEPS = 10_000_000


# --- schema -------------------------------------------------------------------
def _num(value: Any, key: str, src: str, lo: float | None = None, lo_open: bool = False,
         integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"must be a number, got {value!r}", src, key)
    if integer and not isinstance(value, int):
        raise ConfigError(f"must be an integer, got {value!r}", src, key)
    if not math.isfinite(value):
        raise ConfigError(f"must be finite, got {value!r}", src, key)
    if lo is not None and (value < lo or (lo_open and value == lo)):
        bound = f"> {lo}" if lo_open else f">= {lo}"
        raise ConfigError(f"must be {bound}, got {value!r}", src, key)
    return value


def _vec(value: Any, key: str, src: str, sizes: tuple[int, ...] = (3,)) -> list[float]:
    if not isinstance(value, list) or len(value) not in sizes:
        want = " or ".join(str(s) for s in sizes)
        raise ConfigError(f"must be a list of {want} numbers, got {value!r}", src, key)
    return [float(_num(v, f"{key}[{i}]", src)) for i, v in enumerate(value)]


def _enum(value: Any, key: str, src: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"must be one of {', '.join(choices)}, got {value!r}", src, key)
    return value


def _bool(value: Any, key: str, src: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"must be true or false, got {value!r}", src, key)
    return value


def _table(data: Any, key: str, src: str, required: tuple[str, ...],
           optional: tuple[str, ...] = ()) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table", src, key or None)
    unknown = sorted(set(data) - set(required) - set(optional))
    if unknown:
        prefix = f"{key}." if key else ""
        valid = ", ".join(required + optional)
        raise ConfigError(f"unknown key(s) {', '.join(prefix + u for u in unknown)}; "
                          f"valid keys are {valid}", src, key or None)
    for name in required:
        if name not in data:
            raise ConfigError("missing key", src, f"{key}.{name}" if key else name)
    return dict(data)


def _target(data: Any, key: str, src: str) -> dict[str, Any]:
    t = _table(data, key, src, ("translation", "rotation"), ("sinusoid",))
    out: dict[str, Any] = {"translation": _vec(t["translation"], f"{key}.translation", src)}
    rot = t["rotation"]
    if isinstance(rot, str):
        out["rotation"] = _enum(rot, f"{key}.rotation", src, ("initial",))
    else:
        out["rotation"] = _vec(rot, f"{key}.rotation", src)
    if "sinusoid" in t:
        s = _table(t["sinusoid"], f"{key}.sinusoid", src, ("amplitude", "frequency"), ("phase",))
        out["sinusoid"] = {
            "amplitude": _vec(s["amplitude"], f"{key}.sinusoid.amplitude", src),
            "frequency": float(_num(s["frequency"], f"{key}.sinusoid.frequency", src, lo=0.0)),
            "phase": float(_num(s.get("phase", 0.0), f"{key}.sinusoid.phase", src)),
        }
    return out


_NIPID_KEYS = ("gain", "eta_i", "eta_p", "eta_d", "seed")
_NIPID_OPTIONAL = ("history", "u_max", "inputs", "initial_weights")


def _nipid(data: Any, key: str, src: str) -> dict[str, Any]:
    t = _table(data, key, src, _NIPID_KEYS, _NIPID_OPTIONAL)
    out: dict[str, Any] = {
        "gain": float(_num(t["gain"], f"{key}.gain", src, lo=0.0, lo_open=True)),
        "eta_i": float(_num(t["eta_i"], f"{key}.eta_i", src, lo=0.0)),
        "eta_p": float(_num(t["eta_p"], f"{key}.eta_p", src, lo=0.0)),
        "eta_d": float(_num(t["eta_d"], f"{key}.eta_d", src, lo=0.0)),
        "seed": int(_num(t["seed"], f"{key}.seed", src, lo=0, integer=True)),
        "history": _enum(t.get("history", "zero"), f"{key}.history", src, ("zero", "first")),
        "u_max": float(_num(t.get("u_max", 0.0), f"{key}.u_max", src, lo=0.0)),
        "inputs": _enum(t.get("inputs", "paper"), f"{key}.inputs", src, ("paper", "time-scaled")),
    }
    if "initial_weights" in t:
        w = _vec(t["initial_weights"], f"{key}.initial_weights", src)
        if min(w) < 0 or sum(w) <= 0:
            raise ConfigError("must be 3 numbers >= 0 with a positive sum", src,
                              f"{key}.initial_weights")
        out["initial_weights"] = w
    return out


def _validate(data: Mapping[str, Any], src: str) -> dict[str, Any]:
    top = _table(data, "", src, ("name", "model", "simulation", "primary", "secondary", "fixed",
                                 "nipid"), ("description", "nipid_scaled"))
    if not isinstance(top["name"], str) or not top["name"]:
        raise ConfigError("must be a non-empty string", src, "name")
    desc = top.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("must be a string", src, "description")
    m = _table(top["model"], "model", src, ("offset", "rpy", "a_offset", "a_rpy", "q0"))
    model = {k: _vec(m[k], f"model.{k}", src) for k in ("offset", "rpy", "a_offset", "a_rpy")}
    model["q0"] = _vec(m["q0"], "model.q0", src, sizes=(7, 14))
    s = _table(top["simulation"], "simulation", src,
               ("dt", "duration", "projection", "damping"), ("position_limits", "velocity_limits"))
    sim: dict[str, Any] = {
        "dt": float(_num(s["dt"], "simulation.dt", src, lo=0.0, lo_open=True)),
        "duration": float(_num(s["duration"], "simulation.duration", src, lo=0.0, lo_open=True)),
        "projection": _enum(s["projection"], "simulation.projection", src,
                            ("paper", "siciliano")),
        "damping": float(_num(s["damping"], "simulation.damping", src, lo=0.0)),
        "position_limits": _enum(s.get("position_limits", "clamp"), "simulation.position_limits",
                                 src, ("clamp", "none")),
        "velocity_limits": _bool(s.get("velocity_limits", False), "simulation.velocity_limits",
                                 src),
    }
    if sim["dt"] > sim["duration"]:
        raise ConfigError(f"must not exceed simulation.duration ({sim['duration']})", src,
                          "simulation.dt")
    if sim["duration"] / sim["dt"] > _MAX_STEPS:
        raise ConfigError(f"duration / dt exceeds {_MAX_STEPS} steps", src, "simulation.dt")
    f = _table(top["fixed"], "fixed", src, ("K1", "K2"))
    out: dict[str, Any] = {
        "name": top["name"],
        "description": desc,
        "model": model,
        "simulation": sim,
        "primary": _target(top["primary"], "primary", src),
        "secondary": _target(top["secondary"], "secondary", src),
        "fixed": {"K1": float(_num(f["K1"], "fixed.K1", src, lo=0.0)),
                  "K2": float(_num(f["K2"], "fixed.K2", src, lo=0.0))},
        "nipid": _nipid(top["nipid"], "nipid", src),
    }
    if "nipid_scaled" in top:
        out["nipid_scaled"] = _nipid(top["nipid_scaled"], "nipid_scaled", src)
    return out


@dataclass(frozen=True)
class Experiment:
    """A validated experiment.

    Attributes:
        data: The validated configuration, every optional key filled in.
        source: The file it came from.
    """

    data: dict[str, Any]
    source: str

    @property
    def name(self) -> str:
        """The experiment's name."""
        return str(self.data["name"])

    def resolved(self, gains: str, seed: int | None = None) -> dict[str, Any]:
        """The full configuration of one run, with ``dt``, ``duration`` and ``seed`` on top.

        Raises:
            ConfigError: Unknown ``gains``, or ``nipid-scaled`` without a
                ``[nipid_scaled]`` section.
        """
        if gains not in GAINS:
            raise ConfigError(f"--gains must be one of {', '.join(GAINS)}, got {gains!r}")
        section = _section(gains)
        if section is not None and section not in self.data:
            raise ConfigError(f"gains '{gains}' need a [{section}] section", self.source)
        cfg = copy.deepcopy(self.data)
        run_seed = None
        if section is not None:
            if seed is not None:
                if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                    raise ConfigError(f"--seed must be an integer >= 0, got {seed!r}")
                cfg[section]["seed"] = seed
            run_seed = cfg[section]["seed"]
        return {
            "experiment": cfg["name"],
            "source": self.source,
            "gains": gains,
            "dt": cfg["simulation"]["dt"],
            "duration": cfg["simulation"]["duration"],
            "seed": run_seed,
            "projection": cfg["simulation"]["projection"],
            **cfg,
        }


def _section(gains: str) -> str | None:
    return {"fixed": None, "nipid": "nipid", "nipid-scaled": "nipid_scaled"}[gains]


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment TOML file.

    Raises:
        ConfigError: The file is missing, unreadable, not TOML, or invalid.
    """
    src = str(path)
    try:
        raw = read_input_file(path, _MAX_BYTES)
    except OSError as exc:
        raise ConfigError(str(exc.strerror), src) from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError("file is not UTF-8 text", src) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"invalid TOML ({exc})", src) from None
    return Experiment(_validate(data, src), src)


def experiment_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Experiment:
    """Validate an experiment given as a mapping (the parsed TOML)."""
    return Experiment(_validate(data, source), source)


# --- building a run -----------------------------------------------------------------
def make_arm(cfg: Mapping[str, Any]) -> DualArm:
    """The dual Baxter placed as in ``cfg["model"]``, with its q0."""
    m = cfg["model"]
    arm = DualArm.baxter(offset=m["offset"], rpy=m["rpy"], a_offset=m["a_offset"],
                         a_rpy=m["a_rpy"])
    q0 = list(m["q0"]) * 2 if len(m["q0"]) == 7 else list(m["q0"])
    q = np.array(q0)
    lo, up = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    if np.any(q < lo) or np.any(q > up):
        bad = [i for i in range(q.size) if not lo[i] <= q[i] <= up[i]]
        raise ConfigError(f"q0 entries {bad} are outside the joint limits", None, "model.q0")
    return DualArm(arm.model, q0=q.tolist(), urdf=arm.urdf)


def _target_of(spec: Mapping[str, Any], initial: pin.SE3) -> TargetLike:
    rot = initial.rotation if spec["rotation"] == "initial" else rpy_matrix(*spec["rotation"])
    pose = pin.SE3(np.array(rot), np.array(spec["translation"], dtype=float))
    if "sinusoid" in spec:
        s = spec["sinusoid"]
        return SinusoidalPose(pose, s["amplitude"], s["frequency"], s["phase"])
    return pose


def _gain_pair(cfg: Mapping[str, Any], gains: str) -> tuple[GainProvider, GainProvider]:
    if gains == "fixed":
        return FixedGain(cfg["fixed"]["K1"]), FixedGain(cfg["fixed"]["K2"])
    p = cfg[_section(gains) or "nipid"]
    # One seed draws both initial weight sets: primary first, then secondary;
    # ``initial_weights`` replaces the draws by the same [w1, w2, w3] everywhere.
    rng = np.random.default_rng(p["seed"])
    w1 = rng.uniform(0.0, 1.0, size=(6, 3))
    w2 = rng.uniform(0.0, 1.0, size=(6, 3))
    if "initial_weights" in p:
        w1 = w2 = np.tile(p["initial_weights"], (6, 1))
    u_max = p["u_max"] if p["u_max"] > 0 else None
    kw: dict[str, Any] = dict(history=p["history"], u_max=u_max, inputs=p["inputs"])
    return (
        NIPID(6, p["gain"], p["eta_i"], p["eta_p"], p["eta_d"], weights=w1, **kw),
        NIPID(6, p["gain"], p["eta_i"], p["eta_p"], p["eta_d"], weights=w2, **kw),
    )


def build_stack(arm: DualArm, cfg: Mapping[str, Any], gains: str) -> TaskStack:
    """Primary relative-pose task over the secondary arm-A pose task, as eq. (9)."""
    T23 = arm.relative_placement(arm.q0)
    T12 = arm.absolute_placement(arm.q0)
    g1, g2 = _gain_pair(cfg, gains)
    primary = RelativePoseTask(arm, _target_of(cfg["primary"], T23), g1, name="R")
    secondary = FramePoseTask(arm, _target_of(cfg["secondary"], T12), g2, name="k")
    sim = cfg["simulation"]
    return TaskStack([primary, secondary], projection=sim["projection"], damping=sim["damping"])


def run_experiment(
    experiment: Experiment, gains: str, seed: int | None = None, duration: float | None = None,
    progress: bool | None = None,
) -> tuple[Result, dict[str, Any]]:
    """Run one experiment with one controller.

    Args:
        experiment: The validated experiment.
        gains: ``"fixed"``, ``"nipid"`` or ``"nipid-scaled"``.
        seed: Overrides the NI-PID seed of the file.
        duration: Overrides the simulated time [s] (for short test runs).
        progress: Progress bar (see :func:`pinodual.control.simulate`).

    Returns:
        The result and the resolved configuration (what was actually run).
    """
    cfg = experiment.resolved(gains, seed)
    if duration is not None:
        cfg["duration"] = cfg["simulation"]["duration"] = float(duration)
    arm = make_arm(cfg)
    stack = build_stack(arm, cfg, gains)
    sim = cfg["simulation"]
    result = simulate(arm, stack, duration=cfg["duration"], dt=cfg["dt"],
                      position_limits=sim["position_limits"],
                      velocity_limits=sim["velocity_limits"], progress=progress)
    return result, cfg
