"""Experiments as data: TOML files that hold every parameter of a run.

The format is documented in ``docs/experiments.md``. An experiment file has
``name`` (and optionally ``description``), ``[robot]`` (a preset, a URDF with
the mapping of :meth:`~pinodual.DualArm.from_urdf`, or a DH table with base
placements; and ``q0``), ``[simulation]``, any number of ``[[levels]]``
(highest priority first) each holding ``[[levels.tasks]]`` (``frame``,
``joint`` or ``posture`` tasks with weights, fixed gains ``K`` and targets),
and optionally ``[nipid]`` and ``[nipid_scaled]``, whose parameters apply to
every task. Files of the first format (``[model]``, ``[primary]``,
``[secondary]``, ``[fixed]``) are still read: they are validated as before and
converted to this one.

Every key is checked: a missing or unknown key (the message suggests the
closest valid one), a wrong type, NaN or infinity, or an out-of-range value
raises :class:`~pinodual.ConfigError` naming the file and the dotted key
(``levels[1].tasks[0].target.translation[2]``). Units: metres, radians,
seconds, hertz. Relative paths (URDF, DH table, CSV targets, package folders)
are relative to the experiment file's folder. They are resolved once, when the
file is read (:func:`absolute_path`): the validated configuration, what runs
and what a run folder records, holds absolute paths, so neither the current
folder nor a worker's changes which file is read.

Physical bounds (a value beyond them is refused as above):

- positions (base offsets, target translations, sinusoid amplitudes, CSV
  positions): each component within +-:data:`MAX_POSITION_M` (100 m);
- angles (base and target roll-pitch-yaw, sinusoid phase, CSV angles, joint
  targets and q0): within +-:data:`MAX_ANGLE_RAD` (2 pi);
- sinusoid frequency: at most :data:`MAX_FREQUENCY_HZ` (1 kHz) and at most the
  Nyquist frequency 1 / (2 dt) of the simulation step;
- gains, learning rates, ``u_max``, ``damping``, task weights and initial
  weights: at most :data:`MAX_GAIN` (1e6);
- ``seed``: an integer in [0, 2**64);
- ``duration / dt``: at most :data:`pinodual.control.simulate.MAX_STEPS` (10 million) steps;
- at most :data:`MAX_TASKS` tasks in all.

Integers too large for a float, and arrays or tables nested too deeply for the
TOML parser, are refused with the same one-line error.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pinodual._validate import shown
from pinodual.control.constraints import (
    ArmDistance,
    Constraint,
    JointPositionLimits,
    JointVelocityLimits,
)
from pinodual.control.gains import NIPID, AdaptiveGain, FixedGain, GainProvider
from pinodual.control.simulate import MAX_STEPS, Result, simulate
from pinodual.control.stack import TaskStack
from pinodual.control.tasks import FrameTask, JointTask, PostureTask, SinusoidalPose, Task
from pinodual.control.tasks.frame import frame_pose
from pinodual.control.tasks.targets import TargetLike
from pinodual.exceptions import ConfigError, PinodualError
from pinodual.io import parse_toml, read_input_file
from pinodual.models.dual_arm import DualArm
from pinodual.models.loading import package_folder
from pinodual.models.urdf import PAPER_B_OFFSET, rpy_matrix
from pinodual.study.csv_target import CsvPose, read_pose_csv

__all__ = [
    "ADAPTIVE_DEFAULTS",
    "GAINS",
    "MAX_ANGLE_RAD",
    "MAX_FREQUENCY_HZ",
    "MAX_GAIN",
    "MAX_NAME_CHARS",
    "MAX_PATH_CHARS",
    "MAX_POSITION_M",
    "MAX_TASKS",
    "MAX_TEXT_CHARS",
    "TASK_TYPES",
    "Experiment",
    "absolute_path",
    "arm_from_model_section",
    "build_stack",
    "experiment_from_dict",
    "input_files",
    "load_experiment",
    "make_arm",
    "run_experiment",
    "run_urdf",
    "task_layout",
]

GAINS = ("fixed", "nipid", "nipid-scaled", "adaptive")
"""Controllers a run can use: the fixed K of each task, the paper's NI-PID, the
NI-PID with the documented changes of ``[nipid_scaled]``, and the adaptive gain of
``[adaptive]`` (:class:`~pinodual.AdaptiveGain`; the section is optional)."""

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

TASK_TYPES = ("frame", "joint", "posture")
"""Task types of ``[[levels.tasks]]``."""

_MAX_BYTES = 1 << 20
"""Largest experiment file read [bytes]."""
MAX_POSITION_M = 100.0
"""Largest magnitude of each component of a position, translation or amplitude [m]."""
MAX_ANGLE_RAD = 2 * math.pi
"""Largest magnitude of a roll-pitch-yaw angle, a sinusoid phase or a joint angle [rad]."""
MAX_FREQUENCY_HZ = 1000.0
"""Largest sinusoid frequency [Hz] (it must also stay below the Nyquist frequency 1/(2 dt))."""
MAX_GAIN = 1e6
"""Largest gain, learning rate, ``u_max``, damping, task weight or initial weight."""
MAX_TASKS = 64
"""Most tasks an experiment may hold (over all levels)."""
_MAX_SEED = 2**64
_MAX_JOINTS = 256
"""Most entries of a joint list or a q0."""
MAX_NAME_CHARS = 200
"""Longest name [characters]: the experiment's ``name``, task and constraint names, frame,
joint, locked-joint and geometry-object names, a preset's name."""
MAX_TEXT_CHARS = 10_000
"""Longest ``description`` [characters]."""
MAX_PATH_CHARS = 4096
"""Longest file or folder path (URDF, DH table, package folder, CSV target) [characters]."""

CONVERGED_FIRST_LEVEL = 1e-3
"""Default convergence threshold of a task in the first level [m or rad]."""
CONVERGED_OTHER_LEVELS = 1e-2
"""Default convergence threshold of a task in a lower level [m or rad]."""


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


def check_table(data: Any, key: str, src: str, required: tuple[str, ...],
                optional: tuple[str, ...] = ()) -> dict[str, Any]:
    """``data`` as a dict, after checking it is a table with no unknown and no missing key.

    Args:
        data: The parsed TOML value.
        key: Its dotted key in the file (``""`` for the top level), for messages.
        src: The file, for messages.
        required: Keys that must be present.
        optional: Keys that may be present.

    Raises:
        ConfigError: Not a table, an unknown key (with the closest valid one) or a
            missing key, naming the file and the key.

    """
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table", src, key or None)
    valid = required + optional
    for name in data:
        if name not in valid:
            _unknown(str(name), key, src, valid)
    for name in required:
        if name not in data:
            raise ConfigError("missing key", src, f"{key}.{name}" if key else name)
    return dict(data)



def _unknown(name: str, key: str, src: str, valid: tuple[str, ...]) -> None:
    """Raise the one-line error for the unknown key ``name`` of table ``key``."""
    full = f"{key}.{name}" if key else name
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.5)
    hint = f"did you mean '{close[0]}'?" if close else f"valid keys are {', '.join(valid)}"
    err = ConfigError(f"unknown key '{shown(full)[1:-1]}'; {hint}", src)
    err.key = full
    raise err


def _target(data: Any, key: str, src: str, dt: float) -> dict[str, Any]:
    """A v1 ``[primary]``/``[secondary]`` target (kept for old files)."""
    t = check_table(data, key, src, ("translation", "rotation"), ("sinusoid",))
    out: dict[str, Any] = {"translation": _vec(t["translation"], f"{key}.translation", src,
                                               bound=MAX_POSITION_M)}
    rot = t["rotation"]
    if isinstance(rot, str):
        out["rotation"] = _enum(rot, f"{key}.rotation", src, ("initial",))
    else:
        out["rotation"] = _vec(rot, f"{key}.rotation", src, bound=MAX_ANGLE_RAD)
    if "sinusoid" in t:
        s = check_table(t["sinusoid"], f"{key}.sinusoid", src, ("amplitude", "frequency"),
                        ("phase",))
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
    t = check_table(data, key, src, _NIPID_KEYS, _NIPID_OPTIONAL)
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


def _adaptive(data: Any, key: str, src: str) -> dict[str, Any]:
    """The ``[adaptive]`` section, every key optional (:data:`ADAPTIVE_DEFAULTS`)."""
    t = {**ADAPTIVE_DEFAULTS, **check_table(data, key, src, (), tuple(ADAPTIVE_DEFAULTS))}
    out: dict[str, Any] = {
        "gain_max": float(_num(t["gain_max"], f"{key}.gain_max", src, lo=0.0, lo_open=True,
                               hi=MAX_GAIN)),
        "rate": float(_num(t["rate"], f"{key}.rate", src, lo=0.0, hi=MAX_GAIN)),
        "tolerance": float(_num(t["tolerance"], f"{key}.tolerance", src, lo=0.0,
                                hi=MAX_POSITION_M)),
        "integral_time": float(_num(t["integral_time"], f"{key}.integral_time", src, lo=0.0,
                                    hi=MAX_GAIN)),
        "integral_max": float(_num(t["integral_max"], f"{key}.integral_max", src, lo=0.0,
                                   hi=MAX_GAIN)),
        "seed": _seed(t["seed"], f"{key}.seed", src),
        "limit_joint_speed": _bool(t["limit_joint_speed"], f"{key}.limit_joint_speed", src),
    }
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
    m = check_table(data, "model", src, ("offset", "rpy", "a_offset", "a_rpy", "q0"))
    model = {k: _vec(m[k], f"model.{k}", src, bound=MAX_POSITION_M if "offset" in k
                     else MAX_ANGLE_RAD) for k in ("offset", "rpy", "a_offset", "a_rpy")}
    model["q0"] = _vec(m["q0"], "model.q0", src, sizes=(7, 14))
    return model


def _validate_v1(data: Mapping[str, Any], src: str) -> dict[str, Any]:
    """Validate a file of the first format (``[model]``, ``[primary]``, ``[secondary]``)."""
    top = check_table(data, "", src, ("name", "model", "simulation", "primary", "secondary",
                                      "fixed", "nipid"),
                      ("description", "nipid_scaled", "adaptive"))
    if not isinstance(top["name"], str) or not top["name"]:
        raise ConfigError("must be a non-empty string", src, "name")
    _short(top["name"], "name", src, MAX_NAME_CHARS)
    desc = _text(top.get("description", ""), "description", src)
    model = _model_section(top["model"], src)
    sim = _simulation(top["simulation"], src)
    f = check_table(top["fixed"], "fixed", src, ("K1", "K2"))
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
    if "adaptive" in top:
        out["adaptive"] = _adaptive(top["adaptive"], "adaptive", src)
    return out


# --- format 2: robot, levels, tasks ---------------------------------------------------
_ROBOT_COMMON = ("q0", "q0_a", "q0_b")
_ROBOT_KEYS = {
    "preset": ("preset",),
    "urdf": ("urdf", "a_joints", "b_joints", "a_ee", "b_ee", "a_base", "b_base", "locked",
             "package_dirs"),
    "dh": ("dh", "offset", "rpy", "a_offset", "a_rpy"),
}
_TASK_COMMON = ("type", "name", "weight", "K", "threshold")
_TASK_KEYS = {
    "frame": ("frame", "reference", "mode", "error", "target"),
    "joint": ("joints", "target"),
    "posture": ("q_ref",),
}


def _str(value: Any, key: str, src: str, most: int = MAX_NAME_CHARS) -> str:
    """A non-empty string of at most ``most`` characters (a name, by default)."""
    if not isinstance(value, str) or not value:
        raise ConfigError(f"must be a non-empty string, got {shown(value)}", src, key)
    return _short(value, key, src, most)


_TASK_NAME = re.compile(r"[!#-&(-+\--~]{1,64}")  # printable ASCII but for , " ' and space


def _task_name(value: Any, key: str, src: str) -> str:
    """A task name: it becomes part of time-series column names (``e<name><i>``)."""
    name = _str(value, key, src)
    if not _TASK_NAME.fullmatch(name):
        raise ConfigError("a task name is 1 to 64 printable ASCII characters without spaces, "
                          f"commas or quotes (it names time-series columns), got {shown(name)}",
                          src, key)
    return name


def _distinct_columns(stack: TaskStack, cfg: Mapping[str, Any], src: str) -> None:
    """Refuse task names whose time-series columns ``e<name><i>`` would coincide (p, p1)."""
    keys = {t["name"]: f"levels[{i}].tasks[{j}].name"
            for i, level in enumerate(cfg.get("levels", ())) for j, t in enumerate(level["tasks"])}
    owner: dict[str, str] = {}
    for task in stack.tasks:
        for i in range(task.dim):
            column = f"e{task.name}{i}"
            if column in owner:
                raise ConfigError(f"tasks '{owner[column]}' and '{task.name}' both give the "
                                  f"time-series column {column}; rename one of them", src,
                                  keys.get(task.name, "levels"))
            owner[column] = task.name


def _short(value: str, key: str, src: str, most: int) -> str:
    if len(value) > most:
        raise ConfigError(f"must be at most {most} characters, got {len(value)}", src, key)
    return value


def _text(value: Any, key: str, src: str) -> str:
    """A free text (``description``) of at most :data:`MAX_TEXT_CHARS` characters."""
    if not isinstance(value, str):
        raise ConfigError("must be a string", src, key)
    return _short(value, key, src, MAX_TEXT_CHARS)


def absolute_path(path: str | Path, base: str | Path = ".") -> Path:
    """``path`` as an absolute, normalised path; a relative one is taken from folder ``base``.

    The join happens here, once: the result does not depend on the current
    folder any more (a relative ``base`` is taken from the current folder
    now). The folders on the way are resolved as the operating system follows
    them when it opens the file (``..``, symbolic links); the last part is kept
    as named, so a linked URDF keeps its own folder for relative meshes.
    """
    joined = Path(base) / path  # an absolute ``path`` ignores ``base``
    try:
        if joined.name in ("", ".."):
            return joined.resolve()
        return joined.parent.resolve() / joined.name
    except (OSError, RuntimeError):  # a symbolic-link loop: the path as written
        return Path(os.path.abspath(joined))


def _path(value: Any, key: str, src: str, base: Path) -> str:
    """A file path, absolute; relative paths taken from ``base`` (the experiment file's folder)."""
    text = _str(value, key, src, MAX_PATH_CHARS)
    if "\0" in text:
        raise ConfigError(f"not a valid path: {shown(text)}", src, key)
    return str(absolute_path(text, base))


def _numbers(value: Any, key: str, src: str, bound: float, most: int = _MAX_JOINTS
             ) -> list[float]:
    if not isinstance(value, list) or not 1 <= len(value) <= most:
        raise ConfigError(f"must be a list of 1 to {most} numbers, got {shown(value)}", src, key)
    return _vec(value, key, src, sizes=(len(value),), bound=bound)


def _frame_ref(value: Any, key: str, src: str) -> str | int:
    """A frame: a name, or the paper's number 1..4 (mapped through ``arm.frames``)."""
    if isinstance(value, int) and not isinstance(value, bool):
        if value not in (1, 2, 3, 4):
            raise ConfigError(f"a frame number must be 1, 2, 3 or 4, got {shown(value)}", src,
                              key)
        return value
    if isinstance(value, str) and value:
        return _short(value, key, src, MAX_NAME_CHARS)
    raise ConfigError(f"must be a frame name or a number 1..4, got {shown(value)}", src, key)


def _robot(data: Any, src: str, base: Path) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table", src, "robot")
    kinds = [k for k in _ROBOT_KEYS if k in data]
    if len(kinds) != 1:
        raise ConfigError("give exactly one of preset, urdf or dh"
                          + (f", got {', '.join(kinds)}" if kinds else ""), src, "robot")
    kind = kinds[0]
    r = check_table(data, "robot", src, (kind,), _ROBOT_KEYS[kind][1:] + _ROBOT_COMMON)
    out: dict[str, Any] = {}
    if kind == "preset":
        from pinodual.models.presets import PRESETS

        name = _str(r["preset"], "robot.preset", src)
        if name not in PRESETS:
            close = difflib.get_close_matches(name, list(PRESETS), n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ConfigError(f"unknown preset {shown(name)}; {hint}presets are: "
                              f"{', '.join(PRESETS)}", src, "robot.preset")
        out["preset"] = name
    elif kind == "urdf":
        out["urdf"] = _path(r["urdf"], "robot.urdf", src, base)
        for arm in ("a_joints", "b_joints"):
            if arm in r:
                v = r[arm]
                if isinstance(v, list):
                    if not v or len(v) > _MAX_JOINTS:
                        raise ConfigError(f"must list 1 to {_MAX_JOINTS} joint names", src,
                                          f"robot.{arm}")
                    out[arm] = [_str(x, f"robot.{arm}[{i}]", src) for i, x in enumerate(v)]
                else:
                    out[arm] = _str(v, f"robot.{arm}", src)
        for frame in ("a_ee", "b_ee", "a_base", "b_base"):
            if frame in r:
                out[frame] = _str(r[frame], f"robot.{frame}", src)
        if "locked" in r:
            locked = r["locked"]
            if not isinstance(locked, Mapping):
                raise ConfigError("must be a table joint = value", src, "robot.locked")
            for k in locked:
                _short(str(k), "robot.locked", src, MAX_NAME_CHARS)
            out["locked"] = {str(k): float(_num(v, f"robot.locked.{k}", src))
                             for k, v in locked.items()}
        if "package_dirs" in r:
            dirs = r["package_dirs"]
            if not isinstance(dirs, list):
                raise ConfigError("must be a list of folders", src, "robot.package_dirs")
            out["package_dirs"] = [_path(d, f"robot.package_dirs[{i}]", src, base)
                                   for i, d in enumerate(dirs)]
            for i, d in enumerate(out["package_dirs"]):
                try:
                    package_folder(d)
                except PinodualError as exc:
                    raise ConfigError(str(exc), src, f"robot.package_dirs[{i}]") from None
    else:
        dh = _str(r["dh"], "robot.dh", src, MAX_PATH_CHARS)
        out["dh"] = dh if dh == "baxter" else _path(dh, "robot.dh", src, base)
        for k in ("offset", "rpy", "a_offset", "a_rpy"):
            if k in r:
                out[k] = _vec(r[k], f"robot.{k}", src,
                              bound=MAX_POSITION_M if "offset" in k else MAX_ANGLE_RAD)
    if "q0" in r and ("q0_a" in r or "q0_b" in r):
        raise ConfigError("give q0, or q0_a and q0_b, not both", src, "robot.q0")
    if ("q0_a" in r) != ("q0_b" in r):
        raise ConfigError("give both q0_a and q0_b", src,
                          "robot.q0_b" if "q0_a" in r else "robot.q0_a")
    for k in _ROBOT_COMMON:
        if k in r:
            out[k] = _numbers(r[k], f"robot.{k}", src, MAX_ANGLE_RAD)
    return out


def _target_v2(data: Any, key: str, src: str, dt: float, base: Path) -> dict[str, Any]:
    if isinstance(data, Mapping) and "csv" in data:
        t = check_table(data, key, src, ("csv",))
        path = _path(t["csv"], f"{key}.csv", src, base)
        read_pose_csv(path, f"{key}.csv", MAX_POSITION_M, MAX_ANGLE_RAD)  # refuse early
        return {"csv": path}
    if isinstance(data, Mapping) and "rotation" not in data:
        data = {**data, "rotation": "initial"}
    if isinstance(data, Mapping) and data.get("translation") == "initial":
        out = _target({**data, "translation": [0.0, 0.0, 0.0]}, key, src, dt)
        out["translation"] = "initial"
        return out
    return _target(data, key, src, dt)


def _task(data: Any, key: str, src: str, dt: float, base: Path, level: int) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table", src, key)
    if "type" not in data:
        raise ConfigError("missing key (one of frame, joint, posture)", src, f"{key}.type")
    kind = _enum(data["type"], f"{key}.type", src, TASK_TYPES)
    required = {"frame": ("frame", "target"), "joint": ("joints", "target"), "posture": ()}[kind]
    optional = tuple(k for k in _TASK_KEYS[kind] if k not in required)
    t = check_table(data, key, src, ("type", *required), _TASK_COMMON[1:] + optional)
    out: dict[str, Any] = {"type": kind}
    if kind == "frame":
        out["frame"] = _frame_ref(t["frame"], f"{key}.frame", src)
        if "reference" in t:
            out["reference"] = _frame_ref(t["reference"], f"{key}.reference", src)
        out["mode"] = _enum(t.get("mode", "pose"), f"{key}.mode", src,
                            ("pose", "position", "orientation"))
        out["error"] = _enum(t.get("error", "paper"), f"{key}.error", src, ("paper", "log"))
        out["target"] = _target_v2(t["target"], f"{key}.target", src, dt, base)
        default = (str(out["frame"]) if "reference" not in out
                   else f"{out['frame']}@{out['reference']}")
    elif kind == "joint":
        joints = t["joints"]
        if not isinstance(joints, list) or not 1 <= len(joints) <= _MAX_JOINTS:
            raise ConfigError(f"must be a list of 1 to {_MAX_JOINTS} joint names or indices, "
                              f"got {shown(joints)}", src, f"{key}.joints")
        for i, j in enumerate(joints):
            if isinstance(j, bool) or not isinstance(j, (str, int)) or j == "":
                raise ConfigError(f"must be a joint name or index, got {shown(j)}", src,
                                  f"{key}.joints[{i}]")
            if isinstance(j, str):
                _short(j, f"{key}.joints[{i}]", src, MAX_NAME_CHARS)
        out["joints"] = list(joints)
        out["target"] = _vec(t["target"], f"{key}.target", src, sizes=(len(joints),),
                             bound=MAX_ANGLE_RAD)
        default = "joints"
    else:
        if "q_ref" in t:
            out["q_ref"] = _numbers(t["q_ref"], f"{key}.q_ref", src, MAX_ANGLE_RAD)
        default = "posture"
    out["name"] = _task_name(t["name"], f"{key}.name", src) if "name" in t else default
    out["weight"] = float(_num(t.get("weight", 1.0), f"{key}.weight", src, lo=0.0, lo_open=True,
                               hi=MAX_GAIN))
    if "K" in t:
        out["K"] = float(_num(t["K"], f"{key}.K", src, lo=0.0, hi=MAX_GAIN))
    default_threshold = CONVERGED_FIRST_LEVEL if level == 0 else CONVERGED_OTHER_LEVELS
    out["threshold"] = float(_num(t.get("threshold", default_threshold), f"{key}.threshold",
                                  src, lo=0.0, lo_open=True, hi=MAX_POSITION_M))
    return out


def _simulation(data: Any, src: str) -> dict[str, Any]:
    s = check_table(data, "simulation", src,
                    ("dt", "duration", "projection", "damping"),
                    ("position_limits", "velocity_limits"))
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
    return sim


CONSTRAINT_TYPES = ("joint-position", "joint-velocity", "arm-distance")
"""The ``type`` of a ``[[constraints]]`` entry."""
MAX_CONSTRAINTS = 16
"""Most ``[[constraints]]`` entries of an experiment."""
_CONSTRAINT_KEYS: dict[str, tuple[str, ...]] = {
    "joint-position": ("margin", "gain"),
    "joint-velocity": ("scale",),
    "arm-distance": ("min_distance", "influence_distance", "gain", "pairs"),
}


def _constraint(data: Any, key: str, src: str) -> dict[str, Any]:
    """One ``[[constraints]]`` entry, every parameter filled in (defaults of the classes)."""
    if not isinstance(data, Mapping):
        raise ConfigError("must be a table", src, key)
    if "type" not in data:
        raise ConfigError(f"missing key (one of {', '.join(CONSTRAINT_TYPES)})", src,
                          f"{key}.type")
    kind = _enum(data["type"], f"{key}.type", src, CONSTRAINT_TYPES)
    t = check_table(data, key, src, ("type",), ("name", *_CONSTRAINT_KEYS[kind]))
    out: dict[str, Any] = {"type": kind, "name": _str(t.get("name", kind), f"{key}.name", src)}
    if kind == "joint-position":
        out["margin"] = float(_num(t.get("margin", 0.05), f"{key}.margin", src, lo=0.0, hi=0.5))
        out["gain"] = float(_num(t.get("gain", 0.5), f"{key}.gain", src, lo=0.0, lo_open=True,
                                 hi=1.0))
    elif kind == "joint-velocity":
        out["scale"] = float(_num(t.get("scale", 1.0), f"{key}.scale", src, lo=0.0,
                                  lo_open=True, hi=1.0))
    else:
        out["min_distance"] = float(_num(t.get("min_distance", 0.05), f"{key}.min_distance",
                                         src, lo=0.0, hi=MAX_POSITION_M))
        out["influence_distance"] = float(_num(t.get("influence_distance", 0.2),
                                               f"{key}.influence_distance", src,
                                               lo=out["min_distance"], lo_open=True,
                                               hi=MAX_POSITION_M))
        out["gain"] = float(_num(t.get("gain", 0.5), f"{key}.gain", src, lo=0.0, lo_open=True,
                                 hi=MAX_GAIN))
        if "pairs" in t:
            pairs = t["pairs"]
            if not isinstance(pairs, list) or not 1 <= len(pairs) <= 4096:
                raise ConfigError(f"must be a list of 1 to 4096 [arm A object, arm B object] "
                                  f"name pairs, got {shown(pairs)}", src, f"{key}.pairs")
            for i, pair in enumerate(pairs):
                if (not isinstance(pair, list) or len(pair) != 2
                        or not all(isinstance(n, str) and n for n in pair)):
                    raise ConfigError(f"must be two geometry object names, got {shown(pair)}",
                                      src, f"{key}.pairs[{i}]")
                for n in pair:
                    _short(n, f"{key}.pairs[{i}]", src, MAX_NAME_CHARS)
            out["pairs"] = [list(p) for p in pairs]
    return out


def _constraints(data: Any, src: str) -> list[dict[str, Any]]:
    if not isinstance(data, list) or len(data) > MAX_CONSTRAINTS:
        raise ConfigError(f"must be an array of at most {MAX_CONSTRAINTS} tables "
                          "[[constraints]]", src, "constraints")
    out = [_constraint(c, f"constraints[{i}]", src) for i, c in enumerate(data)]
    seen: dict[str, int] = {}
    for i, c in enumerate(out):
        if c["name"] in seen:
            raise ConfigError(f"constraint name {c['name']!r} is already used by "
                              f"constraints[{seen[c['name']]}] (give one with name = ...)",
                              src, f"constraints[{i}].name")
        seen[c["name"]] = i
    return out


def _header(top: Mapping[str, Any], src: str) -> tuple[str, str]:
    if not isinstance(top["name"], str) or not top["name"]:
        raise ConfigError("must be a non-empty string", src, "name")
    _short(top["name"], "name", src, MAX_NAME_CHARS)
    desc = _text(top.get("description", ""), "description", src)
    return top["name"], desc


def _validate_v2(data: Mapping[str, Any], src: str, base: Path) -> dict[str, Any]:
    top = check_table(data, "", src, ("name", "robot", "simulation", "levels"),
                      ("description", "nipid", "nipid_scaled", "adaptive",
                  "constraints"))
    name, desc = _header(top, src)
    robot = _robot(top["robot"], src, base)
    sim = _simulation(top["simulation"], src)
    levels_in = top["levels"]
    if not isinstance(levels_in, list) or not levels_in:
        raise ConfigError("must be an array of tables [[levels]], highest priority first",
                          src, "levels")
    levels: list[dict[str, Any]] = []
    names: dict[str, str] = {}
    count = 0
    for i, level in enumerate(levels_in):
        lv = check_table(level, f"levels[{i}]", src, ("tasks",))
        tasks_in = lv["tasks"]
        if not isinstance(tasks_in, list) or not tasks_in:
            raise ConfigError("must be an array of tables [[levels.tasks]] (at least one)",
                              src, f"levels[{i}].tasks")
        tasks = []
        for j, task in enumerate(tasks_in):
            key = f"levels[{i}].tasks[{j}]"
            count += 1
            if count > MAX_TASKS:
                raise ConfigError(f"more than {MAX_TASKS} tasks", src, key)
            t = _task(task, key, src, sim["dt"], base, i)
            if t["name"] in names:
                raise ConfigError(f"task name {t['name']!r} is already used by {names[t['name']]}"
                                  " (names must be unique; give one with name = ...)", src,
                                  f"{key}.name")
            names[t["name"]] = key
            tasks.append(t)
        levels.append({"tasks": tasks})
    out: dict[str, Any] = {"name": name, "description": desc, "robot": robot,
                           "simulation": sim, "levels": levels}
    for section in ("nipid", "nipid_scaled"):
        if section in top:
            out[section] = _nipid(top[section], section, src)
    if "adaptive" in top:
        out["adaptive"] = _adaptive(top["adaptive"], "adaptive", src)
    if "constraints" in top:
        out["constraints"] = _constraints(top["constraints"], src)
    return out


def _v1_robot(m: Mapping[str, Any]) -> dict[str, Any]:
    """A first-format ``[model]`` section (two Table 1 arms) as a ``robot`` section."""
    return {"dh": "baxter", "offset": m["offset"], "rpy": m["rpy"], "a_offset": m["a_offset"],
            "a_rpy": m["a_rpy"], "q0": m["q0"]}


def _from_v1(old: Mapping[str, Any]) -> dict[str, Any]:
    """A validated file of the first format as the same experiment in format 2."""
    robot = _v1_robot(old["model"])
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


def _validate(data: Mapping[str, Any], src: str, base: Path | None = None) -> dict[str, Any]:
    """Validate either format; returns format 2 with every optional key filled in.

    Every path comes out absolute: a relative one is taken from ``base``
    (default: the folder of ``src``); an absolute one, as already validated
    data holds, is kept, so validating again joins nothing twice.
    """
    folder = Path(src).parent if base is None else base
    if isinstance(data, Mapping) and "levels" not in data and (
            "model" in data or "primary" in data or "fixed" in data):
        return _from_v1(_validate_v1(data, src))
    return _validate_v2(data, src, folder)


@dataclass(frozen=True)
class Experiment:
    """A validated experiment.

    Attributes:
        data: The validated configuration in format 2 (``robot``, ``simulation``,
            ``levels``, ...), every optional key filled in and every path absolute.
        source: The file it came from.
    """

    data: dict[str, Any]
    source: str

    @property
    def name(self) -> str:
        """The experiment's name."""
        return str(self.data["name"])

    def tasks(self) -> list[dict[str, Any]]:
        """Every task's configuration, level by level, in file order."""
        return [t for level in self.data["levels"] for t in level["tasks"]]

    def resolved(self, gains: str, seed: int | None = None) -> dict[str, Any]:
        """The full configuration of one run, with ``dt``, ``duration`` and ``seed`` on top.

        The configuration is validated again (``data`` may have been changed
        since loading), so every bound of the file format holds for the run.
        Its paths are the absolute ones of ``data``; a relative path set since
        loading is taken from the folder of ``source``.
        ``"model"`` repeats ``"robot"`` (the key readers of older run folders
        look for).

        Raises:
            ConfigError: Unknown ``gains``, ``nipid-scaled`` without a
                ``[nipid_scaled]`` section, fixed gains with a task without
                ``K``, a seed outside [0, 2**64), or a configuration that no
                longer validates.
        """
        if gains not in GAINS:
            raise ConfigError(f"--gains must be one of {', '.join(GAINS)}, got {shown(gains)}")
        section = _section(gains)
        if section is not None and section != "adaptive" and section not in self.data:
            raise ConfigError(f"gains '{gains}' need a [{section}] section", self.source)
        data = self.data
        if section == "adaptive" and section not in data:
            data = {**data, "adaptive": {}}  # every parameter at its default
        cfg = _validate(data, self.source)
        if section is None:
            for i, level in enumerate(cfg["levels"]):
                for j, task in enumerate(level["tasks"]):
                    if "K" not in task:
                        raise ConfigError("missing key: gains 'fixed' need a gain K for every "
                                          "task", self.source, f"levels[{i}].tasks[{j}].K")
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
            "model": cfg["robot"],
        }


def _section(gains: str) -> str | None:
    return {"fixed": None, "nipid": "nipid", "nipid-scaled": "nipid_scaled",
            "adaptive": "adaptive"}[gains]


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment TOML file (either format).

    Raises:
        ConfigError: The file is missing, unreadable, not UTF-8, not TOML (or
            nested too deeply for the parser), or invalid; the message names
            the file and the key.
    """
    src = str(path)
    data, _ = read_toml_file(path)
    return Experiment(_validate(data, src), src)


def read_toml_file(path: str | Path) -> tuple[dict[str, Any], bytes]:
    """The parsed TOML of an input file (experiment or sweep file) and its bytes.

    Raises:
        ConfigError: The file is missing, unreadable, not a regular file, larger
            than 1 MiB, not UTF-8 or not TOML (or nested too deeply for the
            parser); the message names the file.
    """
    src = str(path)
    try:
        raw = read_input_file(path, _MAX_BYTES)
    except OSError as exc:
        raise ConfigError(str(exc.strerror), src) from None
    try:
        return parse_toml(raw), raw
    except ValueError as exc:
        raise ConfigError(str(exc), src) from None


def experiment_from_dict(data: Mapping[str, Any], source: str = "<dict>",
                         base: str | Path | None = None) -> Experiment:
    """Validate an experiment given as a mapping (the parsed TOML).

    Relative paths are taken from ``base`` (default: the current folder), once:
    the experiment's ``data`` holds absolute paths.
    """
    return Experiment(_validate(data, source, Path(base) if base is not None else Path(".")),
                      source)


# --- building a run -----------------------------------------------------------------
def _robot_arm(robot: Mapping[str, Any]) -> DualArm:
    """The robot of a validated ``robot`` section, before its q0 is applied."""
    from pinodual.models.dh import DHTable

    if "preset" in robot:
        return DualArm.preset(robot["preset"])
    if "urdf" in robot:
        return DualArm.from_urdf(
            robot["urdf"], a_joints=robot.get("a_joints"), b_joints=robot.get("b_joints"),
            a_ee=robot.get("a_ee"), b_ee=robot.get("b_ee"), a_base=robot.get("a_base"),
            b_base=robot.get("b_base"), locked=robot.get("locked"),
            package_dirs=robot.get("package_dirs"))
    table = None if robot["dh"] == "baxter" else DHTable.from_toml(robot["dh"])
    # the file format's default for arm B's base is (0, 0.5, 0) m (docs/experiments.md),
    # not DualArm.baxter()'s (the paper's set-up, (0, -0.5, 0) m)
    offset = robot.get("offset", PAPER_B_OFFSET)
    return DualArm.baxter(offset=offset, rpy=robot.get("rpy", (0.0, 0.0, 0.0)),
                          a_offset=robot.get("a_offset", (0.0, 0.0, 0.0)),
                          a_rpy=robot.get("a_rpy", (0.0, 0.0, 0.0)), table=table)


def _robot_key(robot: Mapping[str, Any]) -> str:
    return "robot." + next(k for k in ("preset", "urdf", "dh") if k in robot)


def make_arm(cfg: Mapping[str, Any]) -> DualArm:
    """The robot of ``cfg["robot"]`` (validated), with the q0 of the file.

    ``q0`` is the whole configuration (nq values, in model order) or one arm's
    values for both arms (when both have as many joints); ``q0_a`` and ``q0_b``
    give each arm's joints (in the order of ``arm.a_joints``, ``arm.b_joints``).
    Without them the robot keeps its own q0.

    Raises:
        ConfigError: The robot cannot be built (missing file, joint or frame:
            the model's message), or q0 has the wrong length or lies outside
            the joint limits.
    """
    robot = cfg["robot"] if "robot" in cfg else _v1_robot(cfg["model"])
    try:
        arm = _robot_arm(robot)
    except PinodualError as exc:
        raise ConfigError(" ".join(str(exc).split()), None, _robot_key(robot)) from None
    if not any(k in robot for k in _ROBOT_COMMON):
        return arm
    q = np.array(arm.q0, dtype=float)
    key = "robot.q0"
    if "q0" in robot:
        q0 = np.asarray(robot["q0"], dtype=float)
        na, nb = len(arm.a_idx), len(arm.b_idx)
        if q0.size == arm.nq:
            q = q0.copy()
        elif na == nb and q0.size == na:
            q[arm.a_idx] = q0
            q[arm.b_idx] = q0
        else:
            each = f" or {na} (each arm)" if na == nb else ""
            raise ConfigError(f"must hold {arm.nq} values (every joint){each}, got {q0.size}",
                              None, key)
    else:
        for side, idx in (("a", arm.a_idx), ("b", arm.b_idx)):
            values = np.asarray(robot[f"q0_{side}"], dtype=float)
            if values.size != idx.size:
                raise ConfigError(f"must hold {idx.size} values (arm {side.upper()}'s joints), "
                                  f"got {values.size}", None, f"robot.q0_{side}")
            q[idx] = values
    lo, up = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    if np.any(q < lo) or np.any(q > up):
        bad = [i for i in range(q.size) if not lo[i] <= q[i] <= up[i]]
        raise ConfigError(f"q0 entries {bad} are outside the joint limits", None, key)
    if arm.urdf_path is None and not arm.locked and not arm.package_dirs and \
            dict(arm.frames) == {1: "a_base", 2: "a_ee", 3: "b_ee", 4: "b_base"}:
        return DualArm(arm.model, q0=q.tolist(), urdf=arm.urdf)
    return DualArm(arm.model, q0=q.tolist(), urdf=arm.urdf, frames=arm.frames,
                   a_joints=list(arm.a_joints), b_joints=list(arm.b_joints), locked=arm.locked,
                   urdf_path=arm.urdf_path, package_dirs=arm.package_dirs)


def run_urdf(arm: DualArm, cfg: Mapping[str, Any]) -> bytes | None:
    """The ``model.urdf`` to write into a run folder, or None.

    It is written when ``DualArm.from_urdf(model.urdf)`` rebuilds the run's
    model: robots from a DH table (``dh``, the ``baxter-dh`` preset), whose
    generated URDF has the default names. For other robots the folder's
    ``metrics.json`` holds ``config.robot`` (and ``config.model``), from which
    :func:`arm_from_model_section` rebuilds the model.
    """
    robot = cfg.get("robot", {})
    if "dh" in robot or robot.get("preset") == "baxter-dh":
        return arm.urdf
    return None


def arm_from_model_section(section: Any, source: str) -> DualArm:
    """The robot of a ``[robot]`` section (or of a first-format ``[model]`` section).

    Used to rebuild the model of a run folder from its ``metrics.json``
    (``config.robot``, repeated as ``config.model``), which records absolute
    paths; a relative one (a folder written by an older pinodual) is taken
    from the current folder.

    Raises:
        ConfigError: The section is invalid (the message names ``source`` and the key).
    """
    try:
        if isinstance(section, Mapping) and any(k in section for k in _ROBOT_KEYS):
            return make_arm({"robot": _robot(section, source, Path("."))})
        return make_arm({"model": _model_section(section, source)})
    except ConfigError as exc:
        raise ConfigError(exc.problem, source, exc.key) from None


def task_layout(cfg: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Per task name: its level, type, mode (frame tasks) and convergence threshold."""
    out: dict[str, dict[str, Any]] = {}
    for i, level in enumerate(cfg["levels"]):
        for task in level["tasks"]:
            out[task["name"]] = {"level": i, "type": task["type"],
                                 "mode": task.get("mode", "joint"),
                                 "threshold": task["threshold"]}
    return out


def input_files(data: Mapping[str, Any], source: str) -> list[tuple[str, Path, bool]]:
    """The files and folders an experiment's configuration reads, before anything runs.

    Each is ``(dotted key, absolute path, is a folder)``: ``robot.urdf``,
    ``robot.dh`` (a table file), ``robot.package_dirs[i]`` and every
    ``levels[i].tasks[j].target.csv``. ``data`` is a validated configuration
    (format 2), possibly with keys changed since (a sweep's overrides): a
    relative path among them is taken from the folder of ``source``, as
    :meth:`Experiment.resolved` takes it.
    """
    folder = Path(source).parent
    out: list[tuple[str, Path, bool]] = []

    def add(key: str, value: Any, is_folder: bool = False) -> None:
        if isinstance(value, str) and value and "\0" not in value:
            out.append((key, absolute_path(value, folder), is_folder))

    robot = data.get("robot")
    if isinstance(robot, Mapping):
        add("robot.urdf", robot.get("urdf"))
        if robot.get("dh") != "baxter":
            add("robot.dh", robot.get("dh"))
        dirs = robot.get("package_dirs")
        for i, d in enumerate(dirs if isinstance(dirs, list) else []):
            add(f"robot.package_dirs[{i}]", d, True)
    levels = data.get("levels")
    for i, level in enumerate(levels if isinstance(levels, list) else []):
        tasks = level.get("tasks") if isinstance(level, Mapping) else None
        for j, task in enumerate(tasks if isinstance(tasks, list) else []):
            target = task.get("target") if isinstance(task, Mapping) else None
            if isinstance(target, Mapping):
                add(f"levels[{i}].tasks[{j}].target.csv", target.get("csv"))
    return out


def _frame_name(arm: DualArm, frame: str | int) -> str:
    return arm.frames[frame] if isinstance(frame, int) else frame


def _frame_target(spec: Mapping[str, Any], initial: pin.SE3) -> TargetLike:
    if "csv" in spec:
        return CsvPose(read_pose_csv(spec["csv"], None, MAX_POSITION_M, MAX_ANGLE_RAD))
    rot = initial.rotation if spec["rotation"] == "initial" else rpy_matrix(*spec["rotation"])
    trans = initial.translation if spec["translation"] == "initial" else spec["translation"]
    pose = pin.SE3(np.array(rot), np.array(trans, dtype=float))
    if "sinusoid" in spec:
        s = spec["sinusoid"]
        return SinusoidalPose(pose, s["amplitude"], s["frequency"], s["phase"])
    return pose


def _dim(arm: DualArm, task: Mapping[str, Any]) -> int:
    if task["type"] == "frame":
        return 6 if task["mode"] == "pose" else 3
    if task["type"] == "joint":
        return len(task["joints"])
    return arm.nv


def _gains(arm: DualArm, cfg: Mapping[str, Any], gains: str) -> list[GainProvider]:
    """One gain provider per task, level by level, in file order."""
    tasks = [t for level in cfg["levels"] for t in level["tasks"]]
    if gains == "fixed":
        return [FixedGain(t["K"]) for t in tasks]
    if gains == "adaptive":
        return _adaptive_gains(arm, cfg["adaptive"], tasks)
    p = cfg[_section(gains) or "nipid"]
    # One seed draws every task's initial weights, in task order (level by level);
    # ``initial_weights`` replaces the draws by the same [w1, w2, w3] everywhere.
    rng = np.random.default_rng(p["seed"])
    u_max = p["u_max"] if p["u_max"] > 0 else None
    kw: dict[str, Any] = dict(history=p["history"], u_max=u_max, inputs=p["inputs"])
    out: list[GainProvider] = []
    for t in tasks:
        dim = _dim(arm, t)
        w = rng.uniform(0.0, 1.0, size=(dim, 3))
        if "initial_weights" in p:
            w = np.tile(p["initial_weights"], (dim, 1))
        out.append(NIPID(dim, p["gain"], p["eta_i"], p["eta_p"], p["eta_d"], weights=w, **kw))
    return out


def _adaptive_gains(arm: DualArm, p: Mapping[str, Any], tasks: list[dict[str, Any]]
                    ) -> list[GainProvider]:
    """One :class:`AdaptiveGain` per task; one seed draws every task's initial gains."""
    rng = np.random.default_rng(p["seed"])
    out: list[GainProvider] = []
    for t in tasks:
        dim = _dim(arm, t)
        blocks = (3, 3) if dim == 6 and t["type"] == "frame" else (dim,)
        k0 = rng.uniform(0.0, p["gain_max"], size=len(blocks))
        gain = AdaptiveGain(dim, blocks, gain_max=p["gain_max"], rate=p["rate"],
                            tolerance=p["tolerance"], integral_time=p["integral_time"],
                            integral_max=p["integral_max"], gains=k0)
        # the speed limits are the stack's (build_stack: limit_joint_speed), not the
        # provider's own request (AdaptiveGain's deprecated default)
        gain.limits_joint_speed = False
        out.append(gain)
    return out


def _build_task(arm: DualArm, task: Mapping[str, Any], gain: GainProvider) -> Task:
    if task["type"] == "frame":
        frame = _frame_name(arm, task["frame"])
        reference = _frame_name(arm, task["reference"]) if "reference" in task else None
        target: TargetLike
        if "csv" in task["target"]:
            target = _frame_target(task["target"], pin.SE3.Identity())
        else:
            frames = [frame] if reference is None else [frame, reference]
            initial = frame_pose(arm.state(arm.q0, frames), frame, reference)
            target = _frame_target(task["target"], initial)
        return FrameTask(arm, frame, target, gain, reference=reference, mode=task["mode"],
                         error=task["error"], name=task["name"], weight=task["weight"])
    if task["type"] == "joint":
        return JointTask(arm, task["joints"], task["target"], gain, name=task["name"],
                         weight=task["weight"])
    q_ref = task.get("q_ref", arm.q0)
    return PostureTask(arm, q_ref, gain, name=task["name"], weight=task["weight"])


def build_stack(arm: DualArm, cfg: Mapping[str, Any], gains: str) -> TaskStack:
    """The task stack of ``cfg["levels"]`` on ``arm``, highest priority first.

    Constant targets with ``"initial"`` parts take them from the frame's pose
    in its reference at ``arm.q0``.

    Raises:
        ConfigError: A task names a frame or joint the robot lacks, or its
            sizes do not match the robot (the message names the task's key).
    """
    providers = iter(_gains(arm, cfg, gains))
    levels: list[list[Task]] = []
    for i, level in enumerate(cfg["levels"]):
        tasks = []
        for j, task in enumerate(level["tasks"]):
            try:
                tasks.append(_build_task(arm, task, next(providers)))
            except PinodualError as exc:
                if isinstance(exc, ConfigError) and exc.key is not None:
                    raise
                raise ConfigError(" ".join(str(exc).split())[:300], cfg.get("source"),
                                  f"levels[{i}].tasks[{j}]") from None
        levels.append(tasks)
    sim = cfg["simulation"]
    constraints = build_constraints(arm, cfg)
    if gains == "adaptive" and cfg["adaptive"]["limit_joint_speed"]:
        constraints.append(JointVelocityLimits(arm, method="scale-levels"))
    if sim["velocity_limits"]:
        constraints.append(JointVelocityLimits(arm, method="scale-all"))
    return TaskStack(levels, projection=sim["projection"], damping=sim["damping"],
                     constraints=constraints)


def build_constraints(arm: DualArm, cfg: Mapping[str, Any]) -> list[Constraint]:
    """The constraints of ``cfg["constraints"]`` on ``arm`` (none without the section).

    Raises:
        ConfigError: A constraint cannot be built on this robot (an unknown
            geometry object in ``pairs``, a model without velocity limits ...),
            naming the entry's key.
    """
    out: list[Constraint] = []
    for i, c in enumerate(cfg.get("constraints", [])):
        try:
            if c["type"] == "joint-position":
                out.append(JointPositionLimits(arm, margin=c["margin"], rate=c["gain"],
                                               name=c["name"]))
            elif c["type"] == "joint-velocity":
                out.append(JointVelocityLimits(arm, scale=c["scale"], name=c["name"]))
            else:
                pairs = [(str(a), str(b)) for a, b in c["pairs"]] if "pairs" in c else None
                out.append(ArmDistance(arm, min_distance=c["min_distance"],
                                       influence_distance=c["influence_distance"],
                                       rate=c["gain"], pairs=pairs, name=c["name"]))
        except PinodualError as exc:
            raise ConfigError(" ".join(str(exc).split())[:300], cfg.get("source"),
                              f"constraints[{i}]") from None
    return out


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
        ConfigError: See :meth:`Experiment.resolved`, :func:`make_arm` and
            :func:`build_stack`; or ``duration`` is not a finite number > 0, or
            with ``dt`` gives more than :data:`MAX_STEPS` steps (checked before
            anything is allocated).
    """
    cfg = experiment.resolved(gains, seed)
    if duration is not None:
        value = _num(duration, "duration", experiment.source, lo=0.0, lo_open=True)
        if value < cfg["dt"]:
            raise ConfigError(f"must not be below simulation.dt ({cfg['dt']}), got {value!r}",
                              experiment.source, "duration")
        _check_steps(float(value), cfg["dt"], experiment.source, "duration")
        cfg["duration"] = cfg["simulation"]["duration"] = float(value)
    try:
        arm = make_arm(cfg)
    except ConfigError as exc:
        raise ConfigError(exc.problem, experiment.source, exc.key) from None
    stack = build_stack(arm, cfg, gains)
    _distinct_columns(stack, cfg, experiment.source)
    sim = cfg["simulation"]
    result = simulate(stack, duration=cfg["duration"], dt=cfg["dt"],
                      position_limits=sim["position_limits"], progress=progress)
    return result, cfg
