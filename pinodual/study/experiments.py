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

Physical bounds (a value beyond them is refused as above):

- positions (base offsets, target translations, sinusoid amplitudes): each
  component within +-:data:`MAX_POSITION_M` (100 m);
- angles (base and target roll-pitch-yaw, sinusoid phase): within
  +-:data:`MAX_ANGLE_RAD` (2 pi);
- sinusoid frequency: at most :data:`MAX_FREQUENCY_HZ` (1 kHz) and at most the
  Nyquist frequency 1 / (2 dt) of the simulation step;
- gains, learning rates, ``u_max``, ``damping`` and initial weights: at most
  :data:`MAX_GAIN` (1e6);
- ``seed``: an integer in [0, 2**64);
- ``duration / dt``: at most :data:`pinodual.control.simulate.MAX_STEPS` (10 million) steps.

Integers too large for a float, and arrays or tables nested too deeply for the
TOML parser, are refused with the same one-line error.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pinodual._validate import shown
from pinodual.control.gains import NIPID, FixedGain, GainProvider
from pinodual.control.simulate import MAX_STEPS, Result, simulate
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
    "MAX_ANGLE_RAD",
    "MAX_FREQUENCY_HZ",
    "MAX_GAIN",
    "MAX_POSITION_M",
    "Experiment",
    "arm_from_model_section",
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
"""Largest experiment file read [bytes]."""
MAX_POSITION_M = 100.0
"""Largest magnitude of each component of a position, translation or amplitude [m]."""
MAX_ANGLE_RAD = 2 * math.pi
"""Largest magnitude of a roll-pitch-yaw angle or a sinusoid phase [rad]."""
MAX_FREQUENCY_HZ = 1000.0
"""Largest sinusoid frequency [Hz] (it must also stay below the Nyquist frequency 1/(2 dt))."""
MAX_GAIN = 1e6
"""Largest gain, learning rate, ``u_max``, damping or initial weight."""
_MAX_SEED = 2**64


# --- schema -------------------------------------------------------------------
def _num(value: Any, key: str, src: str, lo: float | None = None, lo_open: bool = False,
         integer: bool = False, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"must be a number, got {shown(value)}", src, key)
    if integer and not isinstance(value, int):
        raise ConfigError(f"must be an integer, got {shown(value)}", src, key)
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer too large for a float
        raise ConfigError(f"is too large, got {shown(value)}", src, key) from None
    if not finite:
        raise ConfigError(f"must be finite, got {shown(value)}", src, key)
    if lo is not None and (value < lo or (lo_open and value == lo)):
        bound = f"> {lo}" if lo_open else f">= {lo}"
        raise ConfigError(f"must be {bound}, got {shown(value)}", src, key)
    if hi is not None and value > hi:
        raise ConfigError(f"must be <= {hi:g}, got {shown(value)}", src, key)
    return value


def _vec(value: Any, key: str, src: str, sizes: tuple[int, ...] = (3,),
         bound: float | None = None) -> list[float]:
    if not isinstance(value, list) or len(value) not in sizes:
        want = " or ".join(str(s) for s in sizes)
        raise ConfigError(f"must be a list of {want} numbers, got {shown(value)}", src, key)
    out = [float(_num(v, f"{key}[{i}]", src)) for i, v in enumerate(value)]
    if bound is not None:
        for i, v in enumerate(out):
            if abs(v) > bound:
                raise ConfigError(f"must be within +-{bound:.6g}, got {shown(v)}", src,
                                  f"{key}[{i}]")
    return out


def _enum(value: Any, key: str, src: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"must be one of {', '.join(choices)}, got {shown(value)}", src, key)
    return value


def _bool(value: Any, key: str, src: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"must be true or false, got {shown(value)}", src, key)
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


def _target(data: Any, key: str, src: str, dt: float) -> dict[str, Any]:
    t = _table(data, key, src, ("translation", "rotation"), ("sinusoid",))
    out: dict[str, Any] = {"translation": _vec(t["translation"], f"{key}.translation", src,
                                               bound=MAX_POSITION_M)}
    rot = t["rotation"]
    if isinstance(rot, str):
        out["rotation"] = _enum(rot, f"{key}.rotation", src, ("initial",))
    else:
        out["rotation"] = _vec(rot, f"{key}.rotation", src, bound=MAX_ANGLE_RAD)
    if "sinusoid" in t:
        s = _table(t["sinusoid"], f"{key}.sinusoid", src, ("amplitude", "frequency"), ("phase",))
        f_key = f"{key}.sinusoid.frequency"
        frequency = float(_num(s["frequency"], f_key, src, lo=0.0, hi=MAX_FREQUENCY_HZ))
        if frequency > 0.5 / dt:
            raise ConfigError(f"must not exceed the Nyquist frequency 1/(2 dt) = {0.5 / dt:g} Hz"
                              f" of simulation.dt, got {frequency!r}", src, f_key)
        phase = float(_num(s.get("phase", 0.0), f"{key}.sinusoid.phase", src))
        if abs(phase) > MAX_ANGLE_RAD:
            raise ConfigError(f"must be within +-{MAX_ANGLE_RAD:.6g}, got {phase!r}", src,
                              f"{key}.sinusoid.phase")
        out["sinusoid"] = {
            "amplitude": _vec(s["amplitude"], f"{key}.sinusoid.amplitude", src,
                              bound=MAX_POSITION_M),
            "frequency": frequency,
            "phase": phase,
        }
    return out


_NIPID_KEYS = ("gain", "eta_i", "eta_p", "eta_d", "seed")
_NIPID_OPTIONAL = ("history", "u_max", "inputs", "initial_weights")


def _nipid(data: Any, key: str, src: str) -> dict[str, Any]:
    t = _table(data, key, src, _NIPID_KEYS, _NIPID_OPTIONAL)
    out: dict[str, Any] = {
        "gain": float(_num(t["gain"], f"{key}.gain", src, lo=0.0, lo_open=True, hi=MAX_GAIN)),
        "eta_i": float(_num(t["eta_i"], f"{key}.eta_i", src, lo=0.0, hi=MAX_GAIN)),
        "eta_p": float(_num(t["eta_p"], f"{key}.eta_p", src, lo=0.0, hi=MAX_GAIN)),
        "eta_d": float(_num(t["eta_d"], f"{key}.eta_d", src, lo=0.0, hi=MAX_GAIN)),
        "seed": _seed(t["seed"], f"{key}.seed", src),
        "history": _enum(t.get("history", "zero"), f"{key}.history", src, ("zero", "first")),
        "u_max": float(_num(t.get("u_max", 0.0), f"{key}.u_max", src, lo=0.0, hi=MAX_GAIN)),
        "inputs": _enum(t.get("inputs", "paper"), f"{key}.inputs", src, ("paper", "time-scaled")),
    }
    if "initial_weights" in t:
        w = _vec(t["initial_weights"], f"{key}.initial_weights", src, bound=MAX_GAIN)
        if min(w) < 0 or sum(w) <= 0:
            raise ConfigError("must be 3 numbers >= 0 with a positive sum", src,
                              f"{key}.initial_weights")
        out["initial_weights"] = w
    return out


def _seed(value: Any, key: str, src: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"must be an integer, got {shown(value)}", src, key)
    if not 0 <= value < _MAX_SEED:
        raise ConfigError(f"must be an integer in [0, 2**64), got {shown(value)}", src, key)
    return int(value)


def _check_steps(duration: float, dt: float, src: str | None, key: str) -> None:
    if duration / dt > MAX_STEPS:
        raise ConfigError(f"duration / dt = {duration / dt:.3g} exceeds {MAX_STEPS} steps", src,
                          key)


def _model_section(data: Any, src: str) -> dict[str, Any]:
    m = _table(data, "model", src, ("offset", "rpy", "a_offset", "a_rpy", "q0"))
    model = {k: _vec(m[k], f"model.{k}", src, bound=MAX_POSITION_M if "offset" in k
                     else MAX_ANGLE_RAD) for k in ("offset", "rpy", "a_offset", "a_rpy")}
    model["q0"] = _vec(m["q0"], "model.q0", src, sizes=(7, 14))
    return model


def _validate(data: Mapping[str, Any], src: str) -> dict[str, Any]:
    top = _table(data, "", src, ("name", "model", "simulation", "primary", "secondary", "fixed",
                                 "nipid"), ("description", "nipid_scaled"))
    if not isinstance(top["name"], str) or not top["name"]:
        raise ConfigError("must be a non-empty string", src, "name")
    desc = top.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError("must be a string", src, "description")
    model = _model_section(top["model"], src)
    s = _table(top["simulation"], "simulation", src,
               ("dt", "duration", "projection", "damping"), ("position_limits", "velocity_limits"))
    sim: dict[str, Any] = {
        "dt": float(_num(s["dt"], "simulation.dt", src, lo=0.0, lo_open=True)),
        "duration": float(_num(s["duration"], "simulation.duration", src, lo=0.0, lo_open=True)),
        "projection": _enum(s["projection"], "simulation.projection", src,
                            ("paper", "siciliano")),
        "damping": float(_num(s["damping"], "simulation.damping", src, lo=0.0, hi=MAX_GAIN)),
        "position_limits": _enum(s.get("position_limits", "clamp"), "simulation.position_limits",
                                 src, ("clamp", "none")),
        "velocity_limits": _bool(s.get("velocity_limits", False), "simulation.velocity_limits",
                                 src),
    }
    if sim["dt"] > sim["duration"]:
        raise ConfigError(f"must not exceed simulation.duration ({sim['duration']})", src,
                          "simulation.dt")
    _check_steps(sim["duration"], sim["dt"], src, "simulation.dt")
    f = _table(top["fixed"], "fixed", src, ("K1", "K2"))
    out: dict[str, Any] = {
        "name": top["name"],
        "description": desc,
        "model": model,
        "simulation": sim,
        "primary": _target(top["primary"], "primary", src, sim["dt"]),
        "secondary": _target(top["secondary"], "secondary", src, sim["dt"]),
        "fixed": {"K1": float(_num(f["K1"], "fixed.K1", src, lo=0.0, hi=MAX_GAIN)),
                  "K2": float(_num(f["K2"], "fixed.K2", src, lo=0.0, hi=MAX_GAIN))},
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

        The configuration is validated again (``data`` may have been changed
        since loading), so every bound of the file format holds for the run.

        Raises:
            ConfigError: Unknown ``gains``, ``nipid-scaled`` without a
                ``[nipid_scaled]`` section, a seed outside [0, 2**64), or a
                configuration that no longer validates.
        """
        if gains not in GAINS:
            raise ConfigError(f"--gains must be one of {', '.join(GAINS)}, got {shown(gains)}")
        section = _section(gains)
        if section is not None and section not in self.data:
            raise ConfigError(f"gains '{gains}' need a [{section}] section", self.source)
        cfg = _validate(self.data, self.source)
        run_seed = None
        if section is not None:
            if seed is not None:
                if (isinstance(seed, bool) or not isinstance(seed, int)
                        or not 0 <= seed < _MAX_SEED):
                    raise ConfigError(f"--seed must be an integer in [0, 2**64), "
                                      f"got {shown(seed)}")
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
        ConfigError: The file is missing, unreadable, not UTF-8, not TOML (or
            nested too deeply for the parser), or invalid; the message names
            the file and the key.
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
    except ValueError as exc:  # e.g. an integer beyond Python's digit limit
        raise ConfigError(f"invalid TOML ({str(exc).split(':')[0]})", src) from None
    except RecursionError:
        raise ConfigError("invalid TOML (arrays or tables nested too deeply)", src) from None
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


def arm_from_model_section(section: Any, source: str) -> DualArm:
    """The dual Baxter of an experiment's ``[model]`` section, validated as in a file.

    Raises:
        ConfigError: The section is invalid (the message names ``source`` and the key).
    """
    try:
        return make_arm({"model": _model_section(section, source)})
    except ConfigError as exc:
        raise ConfigError(exc.problem, source, exc.key) from None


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

    Raises:
        ConfigError: See :meth:`Experiment.resolved`; or ``duration`` is not a
            finite number > 0, or with ``dt`` gives more than :data:`MAX_STEPS`
            steps (checked before anything is allocated).
    """
    cfg = experiment.resolved(gains, seed)
    if duration is not None:
        value = _num(duration, "duration", experiment.source, lo=0.0, lo_open=True)
        if value < cfg["dt"]:
            raise ConfigError(f"must not be below simulation.dt ({cfg['dt']}), got {value!r}",
                              experiment.source, "duration")
        _check_steps(float(value), cfg["dt"], experiment.source, "duration")
        cfg["duration"] = cfg["simulation"]["duration"] = float(value)
    arm = make_arm(cfg)
    stack = build_stack(arm, cfg, gains)
    sim = cfg["simulation"]
    result = simulate(arm, stack, duration=cfg["duration"], dt=cfg["dt"],
                      position_limits=sim["position_limits"],
                      velocity_limits=sim["velocity_limits"], progress=progress)
    return result, cfg
