"""Adversarial inputs to pinodual's newer surfaces, through the command line, in this process.

Surfaces: experiment files (robots, levels and tasks, targets, constraints, gain
providers), CSV targets, DH tables (``pinodual urdf --dh``), sweep files, the journals
of interrupted sweeps, run folders read by ``pinodual animate``, ``reproduce
--experiments``, the flags of every command (numbers and paths), the mesh cache and
``--scheduler``. The cases are generated from tables: for every key of an experiment
file the same kinds of wrong value (a wrong type, NaN, infinities, huge numbers, empty
and very long strings), then the key's own bounds, unknown and missing keys and tables
nested wrongly; each case is one distinct input.

Every case runs ``pinodual.cli.main`` in this process (``cli_util.cli``) and checks:

- the exit status: 0 with the right result (the run folder's metrics exist, every
  final error is finite, ``timeseries.csv`` reads back with one row per sample), or 2;
- for exit 2, stderr is exactly one line ``pinodual: error: ...`` naming the key, the
  file or the flag, no traceback, no warning (warnings are recorded with Python's
  default filters, as a user's terminal would show them), and the files under the
  case's folder are those before (``cli_util.snapshot``): nothing written, nothing lost;
- no bound on the time a case takes (a loaded machine may take any time): what such a
  bound stood for is checked as work done, one ``timeseries.csv`` row per sample of a run,
  the runs a resumed sweep runs again counted in its summary line, and a refused input
  within the memory bound below (it is refused before it is built or read whole);
- a memory bound of 1 GiB: for refused inputs the ``tracemalloc`` peak (numpy's
  arrays are traced); for every case the process's peak resident size above its size
  before the case, from the kernel's high-water mark reset before each case
  (``/proc/self/clear_refs``), which also counts memory that C and C++ code take.
  ``tracemalloc`` makes a simulation four to five times slower, so the runs that must
  succeed are bounded by the resident size alone.

Huge sparse files live outside the snapshotted folder (a snapshot reads every file);
their size and modification time are compared instead.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import tracemalloc
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_util import cli, snapshot
from conftest import ROOT

from pinodual.io import INCOMPLETE_MARKER, MANIFEST
from pinodual.study.results import read_timeseries
from pinodual.study.sweep import JOURNAL, load_sweep, run_point, run_sweep

GiB = 1 << 30
DURATION = "0.05"
"""--duration of every run: five steps of dt = 0.01 s."""
NAN, INF = float("nan"), float("inf")
DATA = ROOT / "pinodual" / "study" / "data"
DUAL_BAXTER = ROOT / "urdf" / "dual_baxter.urdf"


# --- measuring one call --------------------------------------------------------------------
def _status_kib(field: str) -> int:
    with open("/proc/self/status") as fh:
        match = re.search(rf"^{field}:\s+(\d+) kB", fh.read(), re.MULTILINE)
    assert match is not None, field
    return int(match.group(1))


def _reset_peak() -> bool:
    """Reset the kernel's peak resident size of this process (VmHWM); False where it cannot."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


_PEAK_RESETS = _reset_peak()


@dataclass
class Outcome:
    code: int
    out: str
    err: str
    warned: list[str]
    traced_peak: int | None
    rss_rise: int | None


def measure(args: list[str], traced: bool, env: dict[str, str] | None = None) -> Outcome:
    """Run ``pinodual ARGS`` in this process; the exit status, output and costs."""
    saved = {k: os.environ.get(k) for k in (env or {})}
    os.environ.update(env or {})
    reset = _reset_peak()
    rss_before = _status_kib("VmRSS")
    if traced:
        tracemalloc.start()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")
            for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                             ResourceWarning):
                warnings.filterwarnings("ignore", category=category)
            try:
                code, out, err = cli(*args)
            except BaseException as exc:  # what a real process would print as a traceback
                pytest.fail(f"pinodual {' '.join(args)[:300]} raised {type(exc).__name__}: "
                            f"{str(exc)[:300]}")
        traced_peak = tracemalloc.get_traced_memory()[1] if traced else None
    finally:
        if traced:
            tracemalloc.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    rss_rise = (_status_kib("VmHWM") - rss_before) * 1024 if reset else None
    return Outcome(code, out, err, [f"{w.category.__name__}: {w.message}" for w in caught],
                   traced_peak, rss_rise)


def _bounded(o: Outcome) -> None:
    """Within the memory bounds, no warning, no traceback (the time taken is not bounded)."""
    if o.traced_peak is not None:
        assert o.traced_peak < GiB, f"traced peak {o.traced_peak / 2**20:.0f} MiB"
    if o.rss_rise is not None:
        assert o.rss_rise < GiB, f"resident size rose by {o.rss_rise / 2**20:.0f} MiB"
    assert not o.warned, o.warned
    assert "Traceback" not in o.err, o.err


def refused(root: Path, args: list[str], fragment: str = "", *, env: dict[str, str] | None = None,
            big: list[Path] = ()) -> str:
    """``pinodual ARGS`` exits 2, one line holding ``fragment``; nothing under ``root`` changed."""
    before = snapshot(root)
    big_before = [_stat(p) for p in big]
    o = measure(args, traced=True, env=env)
    _bounded(o)
    assert o.code == 2, (o.code, o.out[-500:], o.err[-2000:])
    lines = o.err.splitlines()
    assert len(lines) == 1, o.err[-3000:]
    assert lines[0].startswith("pinodual: error: "), lines[0]
    assert fragment in lines[0], (fragment, lines[0][:2000])
    assert snapshot(root) == before, "files changed on a refusal"
    assert [_stat(p) for p in big] == big_before
    return lines[0]


def succeeded(args: list[str], env: dict[str, str] | None = None,
              notes: tuple[str, ...] = ()) -> Outcome:
    """``pinodual ARGS`` exits 0 in bounds; stderr holds only the expected note lines."""
    o = measure(args, traced=not _PEAK_RESETS, env=env)
    _bounded(o)
    assert o.code == 0, (o.code, o.err[-3000:])
    said = [line for line in o.err.splitlines() if line.startswith("pinodual: ")]
    assert said == list(notes), said
    return o


def _stat(path: Path) -> tuple:
    st = os.lstat(path)
    return (st.st_mode, st.st_size, st.st_mtime_ns)


# --- writing TOML ---------------------------------------------------------------------------
def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml(data: dict[str, Any]) -> str:
    """``data`` as TOML text, every value inline (arrays of tables as arrays of inline tables)."""
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in data.items())


def _parts(path: str) -> list[str | int]:
    return [int(p) if p.isdigit() else p for p in re.sub(r"\[(\d+)\]", r".\1", path).split(".")]


def set_key(data: Any, path: str, value: Any) -> None:
    *head, last = _parts(path)
    for p in head:
        data = data[p]
    data[last] = value


def del_key(data: Any, path: str) -> None:
    *head, last = _parts(path)
    for p in head:
        data = data[p]
    del data[last]


def get_key(data: Any, path: str) -> Any:
    for p in _parts(path):
        data = data[p]
    return data


# --- experiment files -----------------------------------------------------------------------
Q0 = [0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0]
NIPID = {"gain": 1.0, "eta_i": 1.0, "eta_p": 1.0, "eta_d": 1.0, "seed": 0, "history": "zero",
         "u_max": 0.0, "inputs": "paper", "initial_weights": [0.2, 0.5, 0.3]}
FULL: dict[str, Any] = {
    "name": "adversarial",
    "description": "every section of the format",
    "robot": {"preset": "baxter-dh", "q0": Q0},
    "simulation": {"dt": 0.01, "duration": 1.0, "projection": "paper", "damping": 0.0,
                   "position_limits": "none", "velocity_limits": False},
    "levels": [
        {"tasks": [{"name": "R", "type": "frame", "frame": 3, "reference": 2, "mode": "pose",
                    "error": "paper", "K": 2.0, "weight": 1.0, "threshold": 1e-3,
                    "target": {"translation": [0.0, -0.5, 0.2], "rotation": [0.0, 0.0, 0.0]}}]},
        {"tasks": [{"name": "k", "type": "frame", "frame": 2, "reference": 1, "K": 3.0,
                    "target": {"translation": "initial", "rotation": "initial",
                               "sinusoid": {"amplitude": [0.05, 0.0, 0.0], "frequency": 0.2,
                                            "phase": 0.0}}},
                   {"name": "sh", "type": "joint", "joints": ["a_joint1", "b_joint1"],
                    "target": [0.3, -0.3], "K": 1.0},
                   {"type": "posture", "K": 0.5, "weight": 0.01, "threshold": 1.0,
                    "q_ref": Q0 + Q0}]},
    ],
    "nipid": dict(NIPID),
    "nipid_scaled": {**NIPID, "gain": 5.0, "history": "first", "u_max": 0.5,
                     "inputs": "time-scaled"},
    "adaptive": {"gain_max": 60.0, "rate": 1e5, "tolerance": 1e-4, "integral_time": 0.3,
                 "integral_max": 0.2, "seed": 0, "limit_joint_speed": True},
    "constraints": [{"type": "joint-position", "margin": 0.05, "gain": 0.5},
                    {"type": "joint-velocity", "scale": 0.8},
                    {"type": "arm-distance", "name": "hands", "min_distance": 0.05,
                     "influence_distance": 0.2, "gain": 0.5,
                     "pairs": [["a_link7_0", "b_link7_0"], ["a_ee_0", "b_ee_0"]]}],
}


def gains_for(key: str) -> str:
    """The provider whose section a key belongs to (fixed for the others)."""
    for prefix, gains in (("nipid_scaled", "nipid-scaled"), ("nipid", "nipid"),
                          ("adaptive", "adaptive")):
        if key.startswith(prefix):
            return gains
    return "fixed"


@dataclass(frozen=True)
class Num:
    """A numeric key of FULL: its own out-of-range values and valid edge values (id, value)."""

    key: str
    bad: tuple[tuple[str, Any], ...] = ()
    ok: tuple[tuple[str, Any], ...] = ()
    fragment: str | None = None  # what the message names when a bound of the key is broken


NUMBERS = (
    Num("simulation.dt", (("zero", 0.0), ("negative", -0.01), ("above the duration", 2.0),
                          ("1e9 steps", 1e-9)), (("the --duration itself", 0.05),)),
    # a duration below dt or of too many steps is refused at dt, the other key of the ratio
    Num("simulation.duration", (("zero", 0.0), ("negative", -1.0), ("below dt", 0.005),
                                ("1e8 steps", 1e6)), (("exactly 1e7 steps", 1e5),),
        fragment="'simulation.d"),
    Num("simulation.damping", (("negative", -1e-9), ("above 1e6", 1000000.1)),
        (("1e6", 1e6),)),
    Num("levels[0].tasks[0].K", (("negative", -1e-9), ("above 1e6", 1000000.1)),
        (("zero", 0.0), ("1e6", 1e6))),
    Num("levels[0].tasks[0].weight", (("zero", 0.0), ("negative", -1.0),
                                      ("above 1e6", 1000000.1)),
        (("1e6", 1e6), ("the smallest subnormal", 5e-324))),
    Num("levels[0].tasks[0].threshold", (("zero", 0.0), ("negative", -1e-3),
                                         ("above 100", 100.00000001)), (("100", 100.0),)),
    Num("levels[1].tasks[0].target.sinusoid.frequency",
        (("negative", -0.1), ("just above Nyquist", 50.000001), ("above 1 kHz", 1000.5)),
        (("the Nyquist frequency", 50.0), ("zero", 0.0))),
    Num("levels[1].tasks[0].target.sinusoid.phase", (("above 2 pi", 6.2832),
                                                     ("below -2 pi", -6.2832)),
        (("-2 pi", -math.tau),)),
    Num("nipid.gain", (("zero", 0.0), ("negative", -1.0), ("above 1e6", 1000000.1)),
        (("1e6", 1e6),)),
    Num("nipid.eta_i", (("negative", -1e-300),), (("zero", 0.0),)),
    Num("nipid.eta_p", (("above 1e6", 1e6 + 1),), (("1e6", 1e6),)),
    Num("nipid.eta_d", (("negative", -0.5),)),
    Num("nipid.u_max", (("negative", -1.0), ("above 1e6", 1e7))),
    Num("nipid_scaled.gain", (("zero", 0.0),)),
    Num("adaptive.gain_max", (("zero", 0.0), ("negative", -1.0), ("above 1e6", 1e7)),
        (("1e6 (kept below 0.75 / dt)", 1e6),)),
    Num("adaptive.rate", (("negative", -1.0),), (("zero", 0.0),)),
    Num("adaptive.tolerance", (("negative", -1e-4), ("above 100", 100.5)), (("100", 100.0),)),
    Num("adaptive.integral_time", (("negative", -0.3),), (("zero", 0.0),)),
    Num("adaptive.integral_max", (("negative", -0.2), ("above 1e6", 1e7)), (("zero", 0.0),)),
    Num("constraints[0].margin", (("negative", -0.1), ("above 0.5", 0.5000001)),
        (("zero", 0.0), ("0.5", 0.5))),
    Num("constraints[0].gain", (("zero", 0.0), ("above 1", 1.0000001))),
    Num("constraints[1].scale", (("zero", 0.0), ("above 1", 1.5)),
        (("1e-6", 1e-6),)),
    Num("constraints[2].min_distance", (("negative", -0.01), ("above 100", 100.1)),
        (("zero", 0.0),)),
    Num("constraints[2].influence_distance", (("equal to min_distance", 0.05),
                                              ("below min_distance", 0.01), ("above 100", 101.0)),
        (("just above min_distance", 0.0500001),)),
    Num("constraints[2].gain", (("zero", 0.0), ("above 1e6", 1e7)), (("1e6", 1e6),)),
    Num("nipid.seed", (("negative", -1), ("2**64", 2**64), ("a float", 1.0)),
        (("2**64 - 1", 2**64 - 1),)),
    Num("adaptive.seed", (("negative", -5), ("2**64 + 1", 2**64 + 1)),
        (("2**64 - 1", 2**64 - 1),)),
    Num("robot.q0[3]", (("below the joint's lower limit", -0.06), ("above 2 pi", 6.3)),
        (("on the lower limit", -0.05), ("on the upper limit", 2.618)),
        fragment="'robot.q0"),
    Num("levels[0].tasks[0].target.translation[1]", (("above 100 m", 100.000001),
                                                     ("below -100 m", -1000.0)),
        (("-100 m", -100.0),)),
    Num("levels[0].tasks[0].target.rotation[2]", (("above 2 pi", 7.0), ("below -2 pi", -6.3)),
        (("2 pi", math.tau),)),
    Num("levels[1].tasks[0].target.sinusoid.amplitude[2]", (("above 100 m", 100.5),),
        (("100 m", 100.0),)),
    Num("levels[1].tasks[1].target[1]", (("above 2 pi", 6.3), ("below -2 pi", -7.0)),
        (("-2 pi", -math.tau),)),
    Num("levels[1].tasks[2].q_ref[13]", (("above 2 pi", 6.3),), (("2 pi", math.tau),)),
    Num("nipid.initial_weights[1]", (("negative", -0.1), ("above 1e6", 1e7)),
        (("zero", 0.0),), fragment="'nipid.initial_weights"),
)

GENERIC_NUMBER_VALUES = (
    ("the text '1.0'", "1.0"), ("an empty string", ""),
    ("a 10 000-character string", "7" * 10_000),
    ("a table", {"value": 1.0}), ("nan", NAN), ("1e300", 1e300),
    ("a 400-digit integer", 10**400),
)


def _exp_case(id_: str, edit: Callable[[dict], None], fragment: str, gains: str = "fixed",
              marks: Any = ()) -> Any:
    return pytest.param(edit, fragment, gains, id=id_, marks=marks)


def _setter(key: str, value: Any) -> Callable[[dict], None]:
    return lambda d: set_key(d, key, copy.deepcopy(value))


def _deleter(key: str) -> Callable[[dict], None]:
    return lambda d: del_key(d, key)


def _number_refusals() -> list[Any]:
    out = []
    for num in NUMBERS:
        for what, value in GENERIC_NUMBER_VALUES:
            # a number of the wrong kind names the element itself
            fragment = num.fragment if num.key == "simulation.duration" else f"'{num.key}'"
            out.append(_exp_case(f"{num.key} = {what}", _setter(num.key, value), fragment,
                                 gains_for(num.key)))
        for what, value in num.bad:
            out.append(_exp_case(f"{num.key} {what}", _setter(num.key, value),
                                 num.fragment or f"'{num.key}'", gains_for(num.key)))
    return out


BOOLS = ("simulation.velocity_limits", "adaptive.limit_joint_speed")
GENERIC_BOOL_VALUES = (("1", 1), ("the text 'true'", "true"), ("an empty string", ""),
                       ("a table", {"v": True}))
ENUMS = ("simulation.projection", "simulation.position_limits", "levels[0].tasks[0].mode",
         "levels[0].tasks[0].error", "levels[0].tasks[0].type", "nipid.history", "nipid.inputs",
         "nipid_scaled.inputs", "constraints[0].type", "robot.preset")


def _enum_values(value: str) -> tuple[tuple[str, Any], ...]:
    return (("an integer", 5), ("an empty string", ""),
            ("a 10 000-character string", "p" * 10_000),
            ("upper case", value.upper()), ("a trailing blank", value + " "),
            ("a table", {"v": value}))


def _choice_refusals() -> list[Any]:
    out = []
    for key in BOOLS:
        for what, value in GENERIC_BOOL_VALUES:
            out.append(_exp_case(f"{key} = {what}", _setter(key, value), f"'{key}'",
                                 gains_for(key)))
    for key in ENUMS:
        for what, value in _enum_values(get_key(FULL, key)):
            fragment = "'robot.preset'" if key == "robot.preset" else f"'{key}'"
            out.append(_exp_case(f"{key} = {what}", _setter(key, value), fragment,
                                 gains_for(key)))
    return out


TASK0 = "levels[0].tasks[0]"
SINE = "levels[1].tasks[0].target.sinusoid"
JOINT_TASK = "levels[1].tasks[1]"


def _many_tasks(n: int) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d["levels"] = [{"tasks": [{"name": f"p{i}", "type": "posture", "K": 0.5}
                                  for i in range(n)]}]
    return edit


def _two(edit_a: Callable[[dict], None], edit_b: Callable[[dict], None]) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        edit_a(d)
        edit_b(d)
    return edit


STRUCTURE_REFUSALS = [
    # tables nested wrongly
    _exp_case("robot is a string", _setter("robot", "baxter-dh"), "'robot'"),
    _exp_case("simulation is a number", _setter("simulation", 5), "'simulation'"),
    _exp_case("levels is a table", _setter("levels", {"tasks": []}), "'levels'"),
    _exp_case("levels is empty", _setter("levels", []), "'levels'"),
    _exp_case("a level is a string", _setter("levels[0]", "x"), "'levels[0]'"),
    _exp_case("a level's tasks are empty", _setter("levels[0].tasks", []), "'levels[0].tasks'"),
    _exp_case("a level's tasks are a table", _setter("levels[0].tasks", {"type": "posture"}),
              "'levels[0].tasks'"),
    _exp_case("a task is a number", _setter(TASK0, 5), f"'{TASK0}'"),
    _exp_case("a target is a string", _setter(f"{TASK0}.target", "initial"), f"'{TASK0}.target'"),
    _exp_case("a target is an array", _setter(f"{TASK0}.target", [0.0, 0.0, 0.0]),
              f"'{TASK0}.target'"),
    _exp_case("a sinusoid is an array", _setter(SINE, [1.0]), f"'{SINE}'"),
    _exp_case("nipid is a number", _setter("nipid", 5), "'nipid'"),
    _exp_case("adaptive is an array", _setter("adaptive", []), "'adaptive'", "adaptive"),
    _exp_case("constraints is a table", _setter("constraints", {"type": "joint-velocity"}),
              "'constraints'"),
    _exp_case("a constraint is a string", _setter("constraints[0]", "joint-position"),
              "'constraints[0]'"),
    _exp_case("17 constraints", _setter("constraints", [{"type": "joint-velocity",
                                                         "name": f"v{i}"} for i in range(17)]),
              "'constraints'"),
    _exp_case("robot with preset and dh", _setter("robot.dh", "baxter"), "'robot'"),
    _exp_case("robot with no kind", _setter("robot", {"q0": Q0}), "'robot'"),
    _exp_case("robot.q0 and robot.q0_a", _setter("robot.q0_a", Q0), "'robot.q0'"),
    _exp_case("robot.q0_a without q0_b", _two(_deleter("robot.q0"), _setter("robot.q0_a", Q0)),
              "'robot.q0_b'"),
    _exp_case("robot.q0 empty", _setter("robot.q0", []), "'robot.q0'"),
    _exp_case("robot.q0 of 5 values", _setter("robot.q0", Q0[:5]), "'robot.q0'"),
    _exp_case("robot.q0 of 257 values", _setter("robot.q0", [0.0] * 257), "'robot.q0'"),
    _exp_case("65 tasks", _many_tasks(65), "more than 64 tasks"),
    _exp_case("a csv target with a translation",
              _setter(f"{TASK0}.target", {"csv": "c.csv", "translation": [0.0, 0.0, 0.0]}),
              f"'{TASK0}.target"),
    _exp_case("translation 'final'", _setter(f"{TASK0}.target.translation", "final"),
              f"'{TASK0}.target.translation'"),
    _exp_case("translation of 2 numbers", _setter(f"{TASK0}.target.translation", [0.0, 0.0]),
              f"'{TASK0}.target.translation'"),
    _exp_case("translation of 4 numbers", _setter(f"{TASK0}.target.translation", [0.0] * 4),
              f"'{TASK0}.target.translation'"),
    _exp_case("rotation 'Initial'", _setter(f"{TASK0}.target.rotation", "Initial"),
              f"'{TASK0}.target.rotation'"),
    _exp_case("a 2-joint task with 3 targets", _setter(f"{JOINT_TASK}.target", [0.1] * 3),
              f"'{JOINT_TASK}.target'"),
    _exp_case("a joint task with no joints", _setter(f"{JOINT_TASK}.joints", []),
              f"'{JOINT_TASK}.joints'"),
    _exp_case("a joint task with 257 joints", _setter(f"{JOINT_TASK}.joints", ["a_joint1"] * 257),
              f"'{JOINT_TASK}.joints'"),
    _exp_case("initial_weights all zero", _setter("nipid.initial_weights", [0.0, 0.0, 0.0]),
              "'nipid.initial_weights'", "nipid"),
    _exp_case("initial_weights of 2", _setter("nipid.initial_weights", [0.5, 0.5]),
              "'nipid.initial_weights'", "nipid"),
    # frames, joints, names and pairs
    _exp_case("frame number 0", _setter(f"{TASK0}.frame", 0), f"'{TASK0}.frame'"),
    _exp_case("frame number 5", _setter(f"{TASK0}.frame", 5), f"'{TASK0}.frame'"),
    _exp_case("frame number -1", _setter(f"{TASK0}.frame", -1), f"'{TASK0}.frame'"),
    _exp_case("frame 3.0", _setter(f"{TASK0}.frame", 3.0), f"'{TASK0}.frame'"),
    _exp_case("frame true", _setter(f"{TASK0}.frame", True), f"'{TASK0}.frame'"),
    _exp_case("frame an empty name", _setter(f"{TASK0}.frame", ""), f"'{TASK0}.frame'"),
    _exp_case("frame an array", _setter(f"{TASK0}.frame", [3]), f"'{TASK0}.frame'"),
    _exp_case("frame a name the robot lacks", _setter(f"{TASK0}.frame", "nosuch_frame"),
              f"'{TASK0}'"),
    _exp_case("reference a name the robot lacks", _setter(f"{TASK0}.reference", "a_ee "),
              f"'{TASK0}'"),
    _exp_case("reference number 9", _setter(f"{TASK0}.reference", 9), f"'{TASK0}.reference'"),
    _exp_case("a joint the robot lacks", _setter(f"{JOINT_TASK}.joints[0]", "a_joint8"),
              f"'{JOINT_TASK}'"),
    _exp_case("a joint index past the end", _setter(f"{JOINT_TASK}.joints[0]", 14),
              f"'{JOINT_TASK}"),
    _exp_case("a negative joint index", _setter(f"{JOINT_TASK}.joints[0]", -1), f"'{JOINT_TASK}"),
    _exp_case("a 30-digit joint index", _setter(f"{JOINT_TASK}.joints[0]", 10**30),
              f"'{JOINT_TASK}"),
    _exp_case("a joint named by a float", _setter(f"{JOINT_TASK}.joints[0]", 1.5),
              f"'{JOINT_TASK}.joints[0]'"),
    _exp_case("a joint named by an empty string", _setter(f"{JOINT_TASK}.joints[0]", ""),
              f"'{JOINT_TASK}.joints[0]'"),
    _exp_case("the same joint twice", _setter(f"{JOINT_TASK}.joints[1]", "a_joint1"),
              f"'{JOINT_TASK}"),
    _exp_case("a task name used twice", _setter("levels[1].tasks[0].name", "R"),
              "'levels[1].tasks[0].name'"),
    _exp_case("a task name that is empty", _setter("levels[1].tasks[0].name", ""),
              "'levels[1].tasks[0].name'"),
    _exp_case("a task name that is a number", _setter("levels[1].tasks[0].name", 5),
              "'levels[1].tasks[0].name'"),
    _exp_case("a task name with a comma", _setter("levels[1].tasks[0].name", "a,b"),
              "'levels[1].tasks[0].name'"),
    _exp_case("a task name with a line break", _setter("levels[1].tasks[0].name", "a\nb"),
              "'levels[1].tasks[0].name'"),
    _exp_case("task names whose columns collide (p, p1)",
              _two(_setter("levels[1].tasks[2].name", "p"), _setter("levels[1].tasks[0].name",
                                                                    "p1")),
              "'levels[1].tasks"),
    _exp_case("the experiment's name empty", _setter("name", ""), "'name'"),
    _exp_case("the experiment's name a table", _setter("name", {"a": 1}), "'name'"),
    _exp_case("the description a number", _setter("description", 5), "'description'"),
    _exp_case("a constraint name used twice", _setter("constraints[1].name", "joint-position"),
              "'constraints[1].name'"),
    _exp_case("pairs empty", _setter("constraints[2].pairs", []), "'constraints[2].pairs'"),
    _exp_case("a pair of one name", _setter("constraints[2].pairs[0]", ["a_link7_0"]),
              "'constraints[2].pairs[0]'"),
    _exp_case("a pair of three names", _setter("constraints[2].pairs[0]", ["a", "b", "c"]),
              "'constraints[2].pairs[0]'"),
    _exp_case("a pair of numbers", _setter("constraints[2].pairs[0]", [1, 2]),
              "'constraints[2].pairs[0]'"),
    _exp_case("pairs a string", _setter("constraints[2].pairs", "a_link7_0"),
              "'constraints[2].pairs'"),
    _exp_case("4097 pairs", _setter("constraints[2].pairs", [["a_link7_0", "b_link7_0"]] * 4097),
              "'constraints[2].pairs'"),
    _exp_case("a geometry object the robot lacks",
              _setter("constraints[2].pairs[0]", ["nosuch", "b_link7_0"]), "'constraints[2]'"),
    _exp_case("a pair given twice", _setter("constraints[2].pairs[1]", ["a_link7_0", "b_link7_0"]),
              "'constraints[2]'"),
    # missing keys
    *[_exp_case(f"missing {key}", _deleter(key), f"'{key}'") for key in (
        "name", "robot", "simulation", "levels", "simulation.dt", "simulation.duration",
        "simulation.projection", "simulation.damping", "levels[0].tasks", f"{TASK0}.type",
        f"{TASK0}.frame", f"{TASK0}.target", f"{JOINT_TASK}.joints", f"{JOINT_TASK}.target",
        f"{SINE}.amplitude", f"{SINE}.frequency", "constraints[0].type")],
    *[_exp_case(f"missing {key}", _deleter(key), f"'{key}'", "nipid") for key in (
        "nipid.gain", "nipid.eta_i", "nipid.eta_p", "nipid.eta_d", "nipid.seed")],
    _exp_case("missing robot.preset", _deleter("robot.preset"), "'robot'"),
    _exp_case("missing K with fixed gains", _deleter(f"{TASK0}.K"), f"'{TASK0}.K'"),
    _exp_case("nipid-scaled without its section", _deleter("nipid_scaled"), "[nipid_scaled]",
              "nipid-scaled"),
    _exp_case("nipid without its section", _deleter("nipid"), "[nipid]", "nipid"),
    # unknown keys, with and without a close valid one
    *[_exp_case(f"unknown key {key}", _setter(key, 1.0), "unknown key", gains_for(key))
      for key in ("colour", "robot.presett", "simulation.dtt", "levels[0].priority",
                  f"{TASK0}.refrence", f"{TASK0}.target.translate", f"{SINE}.freq",
                  "nipid.etap", "nipid_scaled.gains", "adaptive.gainmax",
                  "constraints[0].margins", "constraints[1].margin", "constraints[2].pair",
                  f"{JOINT_TASK}.joint")],
    _exp_case("a section [fixed] in format 2", _setter("fixed", {"K1": 1.0}), "unknown key"),
    _exp_case("a key with a NUL", _setter("simulation.d\u0000t", 0.01), "unknown key"),
]


def _edge_successes() -> list[Any]:
    out = []
    for num in NUMBERS:
        for what, value in num.ok:
            out.append(pytest.param(num.key, value, gains_for(num.key), id=f"{num.key} {what}"))
    for key in BOOLS:
        out.append(pytest.param(key, not get_key(FULL, key), gains_for(key), id=f"{key} flipped"))
    for key, value in (("simulation.projection", "siciliano"),
                       ("simulation.position_limits", "clamp"), (f"{TASK0}.mode", "position"),
                       (f"{TASK0}.error", "log"),
                       ("nipid.history", "first"), ("nipid.inputs", "time-scaled"),
                       ("name", "n" * 200), ("description", "line\nbreak " * 909),  # at the caps
                       (f"{TASK0}.reference", "world"), (f"{TASK0}.frame", "b_ee"),
                       (f"{JOINT_TASK}.joints", [0, 13])):
        out.append(pytest.param(key, value, gains_for(key), id=f"{key} = {str(value)[:40]!r}"))
    return out


@pytest.fixture(scope="module")
def module_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("adversarial")


_COUNTER = iter(range(10**9))


@pytest.fixture
def case_dir(module_dir: Path) -> Iterator[Path]:
    """The case's own folder, snapshotted around each refusal; removed after the case."""
    folder = module_dir / f"case{next(_COUNTER)}"
    folder.mkdir()
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def write_experiment(folder: Path, data: dict[str, Any], name: str = "e.toml") -> Path:
    path = folder / name
    path.write_text(toml(data), encoding="utf-8")
    return path


def check_run_folder(out: Path, config_key: str | None = None, value: Any = None) -> dict:
    """The run folder's results are there and sane; its metrics."""
    metrics = json.loads((out / "metrics.json").read_text())
    header, table = read_timeseries(out)
    assert len(set(header)) == len(header), "timeseries.csv has duplicate columns"
    assert metrics["samples"] == table.shape[0] >= 1
    assert not metrics["diverged"]
    assert np.all(np.isfinite(table))
    finals = [v for m in metrics["tasks"].values() for k, v in m.items() if k.startswith("final_")]
    assert finals and all(isinstance(v, float) and math.isfinite(v) for v in finals), finals
    assert (out / "errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if config_key is not None:  # the run used the edge value as given
        assert get_key(metrics["config"], config_key) == value
    return metrics


@pytest.mark.parametrize("edit, fragment, gains",
                         _number_refusals() + _choice_refusals() + STRUCTURE_REFUSALS)
def test_experiment_file_refused(case_dir: Path, edit, fragment: str, gains: str) -> None:
    data = copy.deepcopy(FULL)
    edit(data)
    path = write_experiment(case_dir, data)
    refused(case_dir, ["run", str(path), "--gains", gains, "--out", str(case_dir / "out"),
                       "--duration", DURATION], fragment)


@pytest.mark.parametrize("key, value, gains", _edge_successes())
def test_experiment_edge_value_runs(case_dir: Path, key: str, value: Any, gains: str) -> None:
    data = copy.deepcopy(FULL)
    set_key(data, key, value)
    if key == "simulation.duration":  # the file's duration is replaced by --duration
        value = float(DURATION)
    path = write_experiment(case_dir, data)
    out = case_dir / "out"
    o = succeeded(["run", str(path), "--gains", gains, "--out", str(out), "--duration", DURATION])
    assert o.out.startswith(f"wrote {out}: ")
    metrics = check_run_folder(out, key if key != "name" else "experiment", value)
    assert metrics["config"]["gains"] == gains


# --- CSV targets ----------------------------------------------------------------------------
CSV_HEADER = "t,x,y,z,roll,pitch,yaw\n"
CSV_ROWS = "0,0.6,0,0.5,0,0,0\n1,0.6,0.05,0.5,0,0,0.1\n2,0.6,0.1,0.5,0,0,0.2\n"
CSV_KEY = "levels[1].tasks[0].target.csv"
BAD_CSV = {
    "empty": b"",
    "header only": CSV_HEADER.encode(),
    "one row": (CSV_HEADER + "0,0,0,0,0,0,0\n").encode(),
    "a column missing": b"t,x,y,z,roll,pitch\n0,0,0,0,0,0\n1,0,0,0,0,0\n",
    "a column twice": b"t,x,y,z,roll,pitch,pitch\n0,0,0,0,0,0,0\n1,0,0,0,0,0,0\n",
    "an eighth column": (CSV_HEADER[:-1] + ",w\n" + "0,0,0,0,0,0,0,0\n1,0,0,0,0,0,0,0\n").encode(),
    "upper-case header": (CSV_HEADER.upper() + CSV_ROWS).encode(),
    "a byte-order mark": ("\ufeff" + CSV_HEADER + CSV_ROWS).encode(),
    "a short row": (CSV_HEADER + "0,0,0,0,0,0,0\n1,0,0,0,0,0\n").encode(),
    "t decreasing": (CSV_HEADER + "1,0,0,0,0,0,0\n0,0,0,0,0,0,0\n").encode(),
    "t repeated": (CSV_HEADER + "0,0,0,0,0,0,0\n0,0,0,0,0,0,0\n").encode(),
    "a step of 1e-7 s": (CSV_HEADER + "0,0,0,0,0,0,0\n1e-7,0,0,0,0,0,0\n").encode(),
    "nan": (CSV_HEADER + "0,nan,0,0,0,0,0\n1,0,0,0,0,0,0\n").encode(),
    "-inf": (CSV_HEADER + "0,0,0,0,0,0,0\n1,0,0,0,0,-inf,0\n").encode(),
    "1e400": (CSV_HEADER + "0,0,0,0,0,0,0\n1,0,1e400,0,0,0,0\n").encode(),
    "an underscore": (CSV_HEADER + "0,0,0,0,0,0,0\n1_0,0,0,0,0,0,0\n").encode(),
    "Arabic-Indic digits": (CSV_HEADER + "0,0,0,0,0,0,0\n\u0661,0,0,0,0,0,0\n").encode(),
    "full-width digits": (CSV_HEADER + "0,0,0,0,0,0,0\n\uff11,0,0,0,0,0,0\n").encode(),
    "hexadecimal": (CSV_HEADER + "0,0,0,0,0,0,0\n0x1,0,0,0,0,0,0\n").encode(),
    "an empty cell": (CSV_HEADER + "0,0,0,0,0,0,0\n1,,0,0,0,0,0\n").encode(),
    "a position beyond 100 m": (CSV_HEADER + "0,0,0,0,0,0,0\n1,0,0,100.5,0,0,0\n").encode(),
    "an angle beyond 2 pi": (CSV_HEADER + "0,0,0,0,0,0,0\n1,0,0,0,6.3,0,0\n").encode(),
    "a NUL byte": (CSV_HEADER + "0,0,0,0,0,0,0\n1,0\x00,0,0,0,0,0\n").encode(),
    "not UTF-8": CSV_HEADER.encode() + b"0,0,0,0,0,0,\xff\n1,0,0,0,0,0,0\n",
    "a field beyond csv's limit": (CSV_HEADER + "0,0,0,0,0,0,0\n1," + "0" * 200_000
                                   + ",0,0,0,0,0\n").encode(),
    "an unterminated quote": (CSV_HEADER + '0,0,0,0,0,0,0\n1,"0,0,0,0,0,0\n').encode(),
    "semicolons": CSV_HEADER.replace(",", ";").encode() + b"0;0;0;0;0;0;0\n1;0;0;0;0;0;0\n",
    "100 000 columns": (CSV_HEADER[:-1] + ",x" * 100_000 + "\n").encode(),
    "the header of another file": b"time,q0,q1\n0,0,0\n1,0,0\n",
    "larger than 64 MiB": None,  # written sparse, see below
}
GOOD_CSV = {
    "CRLF line ends": (CSV_HEADER + CSV_ROWS).replace("\n", "\r\n").encode(),
    "columns in another order": (b"yaw,pitch,roll,z,y,x,t\n0,0,0,0.5,0,0.6,0\n"
                                 b"0.1,0,0,0.5,0.05,0.6,1\n"),
    "blanks and tabs around numbers": (b" t , x ,y,z,roll,pitch,yaw\n 0 ,\t0.6,0,0.5,0,0,0\n"
                                       b"1,0.6 ,0.05,0.5,0,0,0.1\n"),
    "blank lines": (CSV_HEADER + "\n0,0.6,0,0.5,0,0,0\n\n\n1,0.6,0,0.5,0,0,0\n\n").encode(),
    "forms .5, 5. and +1e-3": (CSV_HEADER + "0,.5,5.,+1e-3,0,0,0\n1,.5,5.,+1e-3,0,0,0\n").encode(),
    "quoted numbers": (CSV_HEADER + '"0","0.6",0,0.5,0,0,0\n"1",0.6,0,0.5,0,0,0\n').encode(),
    "exactly two rows": (CSV_HEADER + "0,0.6,0,0.5,0,0,0\n1,0.6,0.1,0.5,0,0,0\n").encode(),
    "the minimum step of 1e-6 s": (CSV_HEADER + "0,0.6,0,0.5,0,0,0\n1e-6,0.6,0,0.5,0,0,0\n")
    .encode(),
    "positions at 100 m and angles at 2 pi": (
        CSV_HEADER + "0,100,-100,100,6.283185307179586,0,0\n"
        "1,100,-100,100,-6.283185307179586,0,0\n").encode(),
    "no newline at the end": (CSV_HEADER + CSV_ROWS).rstrip("\n").encode(),
    "20 000 samples": (CSV_HEADER + "".join(f"{i * 1e-4!r},0.6,0,0.5,0,0,0\n"
                                            for i in range(20_000))).encode(),
}


def _csv_experiment(folder: Path, csv: Path) -> Path:
    data = copy.deepcopy(FULL)
    set_key(data, "levels[1].tasks[0].target", {"csv": str(csv)})
    return write_experiment(folder, data)


@pytest.fixture(scope="module")
def big_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Huge sparse files (outside every snapshotted folder)."""
    folder = tmp_path_factory.mktemp("big")
    for name, size in (("70MiB.csv", 70 << 20), ("2GiB.toml", 2 << 30),
                       ("300MiB-timeseries.csv", 300 << 20), ("40MiB.urdf", 40 << 20)):
        with (folder / name).open("wb") as fh:
            fh.truncate(size)
    return folder


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_csv_target_refused(case_dir: Path, big_dir: Path, case: str) -> None:
    body = BAD_CSV[case]
    if body is None:
        csv = big_dir / "70MiB.csv"
    else:
        csv = case_dir / "target.csv"
        csv.write_bytes(body)
    path = _csv_experiment(case_dir, csv)
    line = refused(case_dir, ["run", str(path), "--gains", "fixed", "--out",
                              str(case_dir / "out"), "--duration", DURATION],
                   f"'{CSV_KEY}'", big=[big_dir / "70MiB.csv"])
    assert str(csv) in line
    assert "0" * 50 not in line and "\\x00" not in line  # never the file's text


@pytest.mark.parametrize("case", sorted(GOOD_CSV))
def test_csv_target_accepted(case_dir: Path, case: str) -> None:
    csv = case_dir / "target.csv"
    csv.write_bytes(GOOD_CSV[case])
    out = case_dir / "out"
    succeeded(["run", str(_csv_experiment(case_dir, csv)), "--gains", "fixed", "--out", str(out),
               "--duration", DURATION])
    metrics = check_run_folder(out)
    assert get_key(metrics["config"], CSV_KEY) == str(csv)


# --- robots ---------------------------------------------------------------------------------
def _baxter_table_text() -> str:
    from pinodual.models.dh import baxter_table

    return baxter_table().to_toml()


JOINT = "[[joints]]\na = 0.069\nalpha = -1.5707963267948966\nd = 0.27\n"
DOCTYPE = ('<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
           '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>\n<robot name="r">&b;</robot>\n')


def _chain_urdf(n: int) -> str:
    links = "".join(f'<link name="l{i}"/>' for i in range(n + 1))
    joints = "".join(f'<joint name="j{i}" type="fixed"><parent link="l{i}"/>'
                     f'<child link="l{i + 1}"/></joint>' for i in range(n))
    return f'<?xml version="1.0"?>\n<robot name="chain">{links}{joints}</robot>\n'


def _urdf_robot(folder: Path, text: str | None = None, **keys: Any) -> dict[str, Any]:
    urdf = folder / "robot.urdf"
    if text is None:
        shutil.copyfile(DUAL_BAXTER, urdf)
    else:
        urdf.write_text(text)
    return {"urdf": str(urdf), "q0_a": Q0, "q0_b": Q0, **keys}


def _dh_robot(folder: Path, text: str | None = None, **keys: Any) -> dict[str, Any]:
    table = folder / "table.toml"
    table.write_text(_baxter_table_text() if text is None else text)
    return {"dh": str(table), "q0": Q0, **keys}


ROBOT_REFUSALS: dict[str, tuple[Callable[[Path], dict[str, Any]], str]] = {
    "urdf: an empty file": (lambda f: _urdf_robot(f, ""), "'robot.urdf'"),
    "urdf: not XML": (lambda f: _urdf_robot(f, "this is no robot"), "'robot.urdf'"),
    "urdf: entity expansion": (lambda f: _urdf_robot(f, DOCTYPE), "'robot.urdf'"),
    "urdf: 300 joints": (lambda f: _urdf_robot(f, _chain_urdf(300)), "'robot.urdf'"),
    "urdf: a chain without the frames": (lambda f: _urdf_robot(f, _chain_urdf(3)),
                                         "'robot.urdf'"),
    "urdf: a missing file": (lambda f: {**_urdf_robot(f), "urdf": str(f / "none.urdf")},
                             "'robot.urdf'"),
    "urdf: a folder": (lambda f: {**_urdf_robot(f), "urdf": str(f)}, "'robot.urdf'"),
    "urdf: an empty path": (lambda f: {**_urdf_robot(f), "urdf": ""}, "'robot.urdf'"),
    "urdf: a path with a NUL": (lambda f: {**_urdf_robot(f), "urdf": "a\u0000.urdf"},
                                "'robot.urdf'"),
    "a_joints: a prefix no joint has": (lambda f: _urdf_robot(f, a_joints="zz_"), "'robot.urdf'"),
    "a_joints: a joint the URDF lacks": (
        lambda f: _urdf_robot(f, a_joints=[f"a_joint{i}" for i in range(1, 7)] + ["a_joint9"]),
        "'robot.urdf'"),
    "a_joints: empty": (lambda f: _urdf_robot(f, a_joints=[]), "'robot.a_joints'"),
    "a_joints: 257 names": (lambda f: _urdf_robot(f, a_joints=["a_joint1"] * 257),
                            "'robot.a_joints'"),
    "a_joints: a number": (lambda f: _urdf_robot(f, a_joints=7), "'robot.a_joints'"),
    "a_ee: a frame the URDF lacks": (lambda f: _urdf_robot(f, a_ee="a_hand"), "'robot.urdf'"),
    "b_base: a number": (lambda f: _urdf_robot(f, b_base=4), "'robot.b_base'"),
    "locked: a joint the URDF lacks": (lambda f: _urdf_robot(f, locked={"a_joint9": 0.0}),
                                       "'robot.urdf'"),
    "locked: nan": (lambda f: _urdf_robot(f, locked={"a_joint7": NAN}),
                    "'robot.locked.a_joint7'"),
    "locked: a string": (lambda f: _urdf_robot(f, locked="a_joint7"), "'robot.locked'"),
    "package_dirs: a string": (lambda f: _urdf_robot(f, package_dirs=str(f)),
                               "'robot.package_dirs'"),
    "package_dirs: an empty path": (lambda f: _urdf_robot(f, package_dirs=[""]),
                                    "'robot.package_dirs[0]'"),
    "package_dirs: a number": (lambda f: _urdf_robot(f, package_dirs=[5]),
                               "'robot.package_dirs[0]'"),
    "q0_a: 6 values": (lambda f: {**_urdf_robot(f), "q0_a": Q0[:6]}, "'robot.q0_a'"),
    "q0: outside the limits": (lambda f: {"urdf": _urdf_robot(f)["urdf"], "q0": [3.0] * 14},
                               "'robot.q0'"),
    "an unknown key of a URDF robot": (lambda f: _urdf_robot(f, offset=[0.0, 0.0, 0.0]),
                                       "unknown key 'robot.offset'"),
    "dh: a missing file": (lambda f: {**_dh_robot(f), "dh": str(f / "none.toml")}, "'robot.dh'"),
    "dh: a = nan": (lambda f: _dh_robot(f, JOINT.replace("0.069", "nan")), "'robot.dh'"),
    "dh: a table of 65 joints": (lambda f: _dh_robot(f, JOINT * 65), "'robot.dh'"),
    "dh: an empty path": (lambda f: {**_dh_robot(f), "dh": ""}, "'robot.dh'"),
    "dh: offset beyond 100 m": (lambda f: _dh_robot(f, offset=[0.0, 0.0, 100.5]),
                                "'robot.offset[2]'"),
    "dh: rpy beyond 2 pi": (lambda f: _dh_robot(f, rpy=[7.0, 0.0, 0.0]), "'robot.rpy[0]'"),
    "dh: a_offset of 2 numbers": (lambda f: _dh_robot(f, a_offset=[0.0, 0.0]),
                                  "'robot.a_offset'"),
    "dh: a_rpy a string": (lambda f: _dh_robot(f, a_rpy="0 0 0"), "'robot.a_rpy'"),
    "dh: a key of URDF robots": (lambda f: _dh_robot(f, a_joints="a_"), "unknown key"),
    "dh: q0 of 8 values": (lambda f: {**_dh_robot(f), "q0": [*Q0, 0.0]}, "'robot.q0'"),
}
ROBOT_SUCCESSES: dict[str, Callable[[Path], dict[str, Any]]] = {
    "urdf: the generator's dual Baxter": lambda f: _urdf_robot(f),
    "urdf: every mapping keyword at its default": lambda f: _urdf_robot(
        f, a_joints="a_", b_joints=[f"b_joint{i}" for i in range(1, 8)], a_base="a_base",
        a_ee="a_ee", b_ee="b_ee", b_base="b_base", package_dirs=[str(f)]),
    "dh: the paper's table with B facing A": lambda f: {
        "dh": "baxter", "offset": [1.0, 0.0, 0.0], "rpy": [0.0, 0.0, math.pi], "q0": Q0},
    "dh: a table file, bases 100 m from the origin": lambda f: _dh_robot(
        f, a_offset=[0.0, 0.0, 100.0], offset=[0.0, 0.5, 100.0], a_rpy=[0.0, 0.0, -math.tau]),
}


@pytest.mark.parametrize("case", sorted(ROBOT_REFUSALS))
def test_robot_refused(case_dir: Path, case: str) -> None:
    make, fragment = ROBOT_REFUSALS[case]
    data = copy.deepcopy(FULL)
    data["robot"] = make(case_dir)
    path = write_experiment(case_dir, data)
    refused(case_dir, ["run", str(path), "--gains", "fixed", "--out", str(case_dir / "out"),
                       "--duration", DURATION], fragment)


@pytest.mark.parametrize("case", sorted(ROBOT_SUCCESSES))
def test_robot_runs(case_dir: Path, case: str) -> None:
    data = copy.deepcopy(FULL)
    data["robot"] = ROBOT_SUCCESSES[case](case_dir)
    out = case_dir / "out"
    succeeded(["run", str(write_experiment(case_dir, data)), "--gains", "fixed", "--out",
               str(out), "--duration", DURATION])
    metrics = check_run_folder(out)
    assert metrics["config"]["robot"] == {
        k: (str(Path(v)) if k in ("urdf", "dh") and v != "baxter" else v)
        for k, v in data["robot"].items()}


# --- DH tables: pinodual urdf --dh FILE -------------------------------------------------------
BAD_DH = {
    "missing a": JOINT.replace("a = 0.069\n", ""),
    "missing alpha": JOINT.replace("alpha = -1.5707963267948966\n", ""),
    "missing d": JOINT.replace("d = 0.27\n", ""),
    "an unknown key": JOINT + "b = 1.0\n",
    "a a string": JOINT.replace("0.069", '"0.069"'),
    "a true": JOINT.replace("0.069", "true"),
    "alpha nan": JOINT.replace("-1.5707963267948966", "nan"),
    "d inf": JOINT.replace("0.27", "inf"),
    "a a 400-digit integer": JOINT.replace("0.069", "9" * 400),
    "a an integer beyond Python's digit limit": JOINT.replace("0.069", "9" * 5000),
    "a 1e300": JOINT.replace("0.069", "1e300") * 7,
    "d beyond 100 m": JOINT.replace("0.27", "-100.5"),
    "flange d 1e300": "[flange]\nd = 1e300\n" + JOINT,
    "lower above upper": JOINT + "lower = 1.0\nupper = -1.0\n",
    "lower equal to upper": JOINT + "lower = 0.5\nupper = 0.5\n",
    "lower only": JOINT + "lower = -1.0\n",
    "velocity zero": JOINT + "velocity = 0.0\n",
    "velocity negative": JOINT + "velocity = -1.0\n",
    "velocity nan": JOINT + "velocity = nan\n",
    "effort zero": JOINT + "effort = 0.0\n",
    "65 joints": JOINT * 65,
    "joints empty": "joints = []\n",
    "no joints": 'name = "arm"\n',
    "joints numbers": "joints = [1, 2]\n",
    "joints a string": 'joints = "abc"\n',
    "convention craig": 'convention = "craig"\n' + JOINT,
    "convention upper case": 'convention = "Modified"\n' + JOINT,
    "convention a number": "convention = 5\n" + JOINT,
    "name not an identifier": 'name = "my arm"\n' + JOINT,
    "name a number": "name = 5\n" + JOINT,
    "name empty": 'name = ""\n' + JOINT,
    "an unknown top-level key": "colour = 1\n" + JOINT,
    "flange an unknown key": "[flange]\ne = 1.0\n" + JOINT,
    "flange a nan": "[flange]\na = nan\n" + JOINT,
    "flange a number": "flange = 5\n" + JOINT,
    "arrays nested 50 000 deep": "x = " + "[" * 50_000 + "]" * 50_000 + "\n",
    "a byte-order mark": "\ufeff" + JOINT,
    "invalid TOML": JOINT + "a = \n",
    "an empty file": "",
}
GOOD_DH = {
    "modified convention with a flange": 'convention = "modified"\n' + JOINT * 7
    + "[flange]\na = 0.1\nalpha = 0.5\nd = 0.107\ntheta = -0.785\n",
    "64 joints": JOINT * 64,
    "lengths of 100 m": JOINT.replace("0.069", "100.0").replace("0.27", "-100.0") * 7,
    "CRLF line ends": (JOINT * 7).replace("\n", "\r\n"),
    "limits, speeds, efforts and offsets": (JOINT + "theta_offset = 6.283185307179586\n"
                                            "lower = -1e300\nupper = 1e300\nvelocity = 1e300\n"
                                            "effort = 5e-324\n") * 7,
    "integers for every number": "[[joints]]\na = 0\nalpha = 1\nd = 0\nlower = -1\nupper = 1\n"
    * 7,
}


def _dh_file(folder: Path, text: str | bytes) -> Path:
    path = folder / "table.toml"
    path.write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    return path


@pytest.mark.parametrize("case", [*sorted(BAD_DH), "not UTF-8", "larger than 1 MiB"])
def test_dh_table_refused(case_dir: Path, case: str) -> None:
    if case == "not UTF-8":
        text: str | bytes = JOINT.encode() + b"# \xff\xfe\n"
    elif case == "larger than 1 MiB":
        text = JOINT + "#" * (1 << 20) + "\n"
    else:
        text = BAD_DH[case]
    path = _dh_file(case_dir, text)
    line = refused(case_dir, ["urdf", "--dh", str(path), "--out", str(case_dir / "out.urdf")],
                   str(path))
    assert "\\xff" not in line and "#" * 20 not in line


@pytest.mark.parametrize("case", sorted(GOOD_DH))
@pytest.mark.parametrize("single", [False, True], ids=["dual", "single"])
def test_dh_table_written(case_dir: Path, case: str, single: bool) -> None:
    import pinocchio as pin

    from pinodual.models.dh import DHTable

    path = _dh_file(case_dir, GOOD_DH[case])
    out = case_dir / "out.urdf"
    o = succeeded(["urdf", "--dh", str(path), "--out", str(out)] + (["--single"] * single))
    assert o.out == f"wrote {out}\n"
    text = out.read_text()
    assert not re.search(r"\b(nan|inf)\b", text)
    model = pin.buildModelFromXML(text)
    n = len(DHTable.from_toml(path).joints)
    assert model.nq == n * (1 if single else 2)
    assert np.all(np.isfinite(model.lowerPositionLimit))


# --- flags of every command -------------------------------------------------------------------
SHIPPED = str(DATA / "constant.toml")
BAD_NUMBERS = (("negative", "-1"), ("nan", "nan"), ("-inf", "-inf"), ("1e400", "1e400"),
               ("30 digits", "1" + "0" * 29), ("an underscore", "1_0"),
               ("Arabic-Indic digits", "\u0661"), ("full-width digits", "\uff11"),
               ("hexadecimal", "0x1"), ("empty", ""), ("a unit", "1s"),
               ("a fraction sign", "\u00bd"))


def _flag_cases() -> list[Any]:
    out = []

    def add(id_: str, args: list[str], fragment: str) -> None:
        out.append(pytest.param(args, fragment, id=id_))

    for what, value in BAD_NUMBERS:
        add(f"run --duration {what}", ["run", SHIPPED, "--gains", "fixed", "--out", "{out}",
                                       "--duration", value], "--duration")
        if what not in ("negative", "30 digits"):
            add(f"run --seed {what}", ["run", SHIPPED, "--gains", "nipid", "--out", "{out}",
                                       "--seed", value], "--seed")
        add(f"animate --fps {what}", ["animate", "{run}", "--out", "{out}.html", "--fps", value],
            "fps")
        if what not in ("negative", "30 digits"):  # both are positions
            add(f"urdf --offset {what}", ["urdf", "--offset", "0", value, "0", "--out",
                                          "{out}.urdf"], "--offset")
        if what != "30 digits":
            add(f"sweep --workers {what}", ["sweep", "{sweep}", "--out", "{out}", "--workers",
                                            value], "--workers")
        add(f"reproduce --seeds {what}", ["reproduce", "--out", "{out}", "--seeds", value,
                                          "--duration", DURATION, "--no-animation"], "seeds")
        add(f"view --port {what}", ["view", "--port", value], "--port")
    for id_, args, fragment in (
        ("run --seed 2**64", ["run", SHIPPED, "--gains", "nipid", "--out", "{out}", "--seed",
                              str(2**64)], "--seed"),
        ("run --seed 1.5", ["run", SHIPPED, "--gains", "nipid", "--out", "{out}", "--seed",
                            "1.5"], "--seed"),
        ("run --seed of 5000 digits", ["run", SHIPPED, "--gains", "nipid", "--out", "{out}",
                                       "--seed", "9" * 5000], "--seed"),
        ("run --duration 0", ["run", SHIPPED, "--gains", "fixed", "--out", "{out}",
                              "--duration", "0"], "--duration"),
        ("run --duration below dt", ["run", SHIPPED, "--gains", "fixed", "--out", "{out}",
                                     "--duration", "0.001"], "--duration"),
        ("run --duration the smallest subnormal", ["run", SHIPPED, "--gains", "fixed", "--out",
                                                  "{out}", "--duration", "5e-324"], "--duration"),
        ("run --duration of 1e30 s", ["run", SHIPPED, "--gains", "fixed", "--out", "{out}",
                                      "--duration", "1e30"], "--duration"),
        ("run --gains pid", ["run", SHIPPED, "--gains", "pid", "--out", "{out}"], "--gains"),
        ("run --gains FIXED", ["run", SHIPPED, "--gains", "FIXED", "--out", "{out}"], "--gains"),
        ("run without --gains", ["run", SHIPPED, "--out", "{out}"], "--gains"),
        ("run without --out", ["run", SHIPPED, "--gains", "fixed"], "--out"),
        ("run with two files", ["run", SHIPPED, SHIPPED, "--gains", "fixed", "--out", "{out}"],
         "unrecognized"),
        ("run with an unknown flag", ["run", SHIPPED, "--gains", "fixed", "--out", "{out}",
                                      "--durations", "1"], "--durations"),
        ("run --duration twice", ["run", SHIPPED, "--gains", "fixed", "--out", "{out}",
                                  "--duration", "1", "--duration", "x"], "--duration"),
        ("reproduce --seeds 10001", ["reproduce", "--out", "{out}", "--seeds", "10001"], "seeds"),
        ("reproduce --workers 257", ["reproduce", "--out", "{out}", "--workers", "257",
                                     "--duration", DURATION], "workers"),
        ("reproduce --workers and --scheduler", ["reproduce", "--out", "{out}", "--workers", "1",
                                                 "--scheduler", "tcp://127.0.0.1:1"],
         "not allowed with"),
        ("sweep --workers 1e30 digits", ["sweep", "{sweep}", "--out", "{out}", "--workers",
                                         "1" + "0" * 29], "workers"),
        ("sweep --duration below dt", ["sweep", "{sweep}", "--out", "{out}", "--duration",
                                       "0.001", "--workers", "0"], "--duration"),
        ("sweep --duration nan", ["sweep", "{sweep}", "--out", "{out}", "--duration", "nan"],
         "--duration"),
        ("sweep without --out", ["sweep", "{sweep}"], "--out"),
        ("animate --fps 0.5", ["animate", "{run}", "--out", "{out}.html", "--fps", "0.5"], "fps"),
        ("animate --fps 241", ["animate", "{run}", "--out", "{out}.html", "--fps", "241"], "fps"),
        ("animate --fps 1e300", ["animate", "{run}", "--out", "{out}.html", "--fps", "1e300"],
         "fps"),
        ("urdf --rpy of two numbers", ["urdf", "--rpy", "0", "0", "--out", "{out}.urdf"],
         "--rpy"),
        ("urdf --single with --offset", ["urdf", "--single", "--offset", "0", "0", "0", "--out",
                                         "{out}.urdf"], "--single"),
        ("urdf --a-rpy inf", ["urdf", "--a-rpy", "inf", "0", "0", "--out", "{out}.urdf"],
         "--a-rpy"),
        ("view --port 1023", ["view", "--port", "1023"], "--port"),
        ("view --port 65536", ["view", "--port", "65536"], "--port"),
        ("view --host localhost", ["view", "--host", "localhost"], "--host"),
        ("view --host empty", ["view", "--host", ""], "--host"),
        ("view --host 1.2.3.4.5", ["view", "--host", "1.2.3.4.5"], "--host"),
        ("view --gains without a file", ["view", "--gains", "fixed"], "--gains"),
        ("presets with an argument", ["presets", "baxter"], "unrecognized"),
        ("an unknown command", ["simulate"], "invalid choice"),
        ("a command in upper case", ["RUN"], "invalid choice"),
        ("--version with a value", ["--version=1"], "--version"),
    ):
        add(id_, args, fragment)
    return out


def _fill(args: list[str], **values: str) -> list[str]:
    return [a.format(**values) if "{" in a else a for a in args]


@pytest.mark.parametrize("args, fragment", _flag_cases())
def test_flag_refused(case_dir: Path, run_folder: Path, tiny_sweep: Path, args: list[str],
                      fragment: str) -> None:
    refused(case_dir, _fill(args, out=str(case_dir / "out"), run=str(run_folder),
                            sweep=str(tiny_sweep)), fragment)


FLAG_SUCCESSES = [
    pytest.param(["--duration", "0.01"], id="--duration of one step"),
    pytest.param(["--duration", " 5E-2 "], id="--duration with blanks and a capital E"),
    pytest.param(["--dur", ".05"], id="--duration abbreviated and without a leading zero"),
    pytest.param(["--duration", DURATION, "--seed", str(2**64 - 1)], id="--seed 2**64 - 1"),
    pytest.param(["--duration", DURATION, "--seed", "007"], id="--seed with leading zeros"),
]


@pytest.mark.parametrize("flags", FLAG_SUCCESSES)
def test_flag_accepted(case_dir: Path, flags: list[str]) -> None:
    out = case_dir / "out"
    succeeded(["run", SHIPPED, "--gains", "nipid", "--out", str(out), *flags])
    metrics = check_run_folder(out)
    if "--seed" in flags:
        assert metrics["config"]["seed"] == int(flags[-1])


# --- input paths ------------------------------------------------------------------------------
def _special_path(kind: str, folder: Path, big: Path) -> str:
    """A path of the given kind, made in ``folder`` (huge files in ``big``)."""
    p = folder / "input"
    if kind == "missing":
        return str(p)
    if kind == "a folder":
        p.mkdir()
    elif kind == "a FIFO":
        os.mkfifo(p)
    elif kind == "a link to /dev/zero":
        p.symlink_to("/dev/zero")
    elif kind == "/dev/null":
        return "/dev/null"
    elif kind == "a dangling link":
        p.symlink_to(folder / "nothing")
    elif kind == "a link loop":
        p.symlink_to(p)
    elif kind == "below a file":
        p.write_text("x")
        return str(p / "x.toml")
    elif kind == "a name of 300 characters":
        return str(folder / ("a" * 300))
    elif kind == "/proc/self/mem":
        return "/proc/self/mem"
    elif kind == "a sparse 2 GiB file":
        return str(big / "2GiB.toml")
    elif kind == "a socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(p))
        s.close()
    elif kind == "an empty path":
        return ""
    return str(p)


INPUT_KINDS = ("missing", "a folder", "a FIFO", "a link to /dev/zero", "/dev/null",
               "a dangling link", "a link loop", "below a file", "a name of 300 characters",
               "/proc/self/mem", "a sparse 2 GiB file", "a socket", "an empty path")
INPUT_COMMANDS = {
    "run": lambda p, out: ["run", p, "--gains", "fixed", "--out", out, "--duration", DURATION],
    "sweep": lambda p, out: ["sweep", p, "--out", out, "--workers", "0"],
    "urdf --dh": lambda p, out: ["urdf", "--dh", p, "--out", out + ".urdf"],
    "view": lambda p, out: ["view", p, "--gains", "fixed"],
}


@pytest.mark.parametrize("kind", INPUT_KINDS)
@pytest.mark.parametrize("command", sorted(INPUT_COMMANDS))
def test_input_path_refused(case_dir: Path, big_dir: Path, command: str, kind: str) -> None:
    path = _special_path(kind, case_dir, big_dir)
    fragment = "empty path" if kind == "an empty path" else path
    refused(case_dir, INPUT_COMMANDS[command](path, str(case_dir / "out")), fragment,
            big=[big_dir / "2GiB.toml"])


@pytest.mark.parametrize("kind", [k for k in INPUT_KINDS if k not in ("an empty path",)])
def test_reproduce_experiments_folder_refused(case_dir: Path, big_dir: Path, kind: str) -> None:
    path = _special_path(kind, case_dir, big_dir)
    refused(case_dir, ["reproduce", "--experiments", path, "--out", str(case_dir / "out"),
                       "--duration", DURATION, "--seeds", "1", "--no-animation"], path,
            big=[big_dir / "2GiB.toml"])


REPRODUCE_FOLDERS = {
    "an empty folder": lambda f: None,
    "constant.toml only": lambda f: shutil.copy(DATA / "constant.toml", f),
    "sinusoidal.toml a FIFO": lambda f: (shutil.copy(DATA / "constant.toml", f),
                                         os.mkfifo(f / "sinusoidal.toml")),
    "constant.toml a link to /dev/zero": lambda f: (
        (f / "constant.toml").symlink_to("/dev/zero"), shutil.copy(DATA / "sinusoidal.toml", f)),
    "constant.toml a folder": lambda f: ((f / "constant.toml").mkdir(),
                                         shutil.copy(DATA / "sinusoidal.toml", f)),
    "sinusoidal.toml invalid": lambda f: (shutil.copy(DATA / "constant.toml", f),
                                          (f / "sinusoidal.toml").write_text("name = 5\n")),
    "constant.toml with a dt above --duration": lambda f: (
        (f / "constant.toml").write_text((DATA / "constant.toml").read_text().replace(
            "dt = 0.01 ", "dt = 0.1 ")), shutil.copy(DATA / "sinusoidal.toml", f)),
}


@pytest.mark.parametrize("case", sorted(REPRODUCE_FOLDERS))
def test_reproduce_experiments_refused(case_dir: Path, case: str) -> None:
    folder = case_dir / "exps"
    folder.mkdir()
    REPRODUCE_FOLDERS[case](folder)
    refused(case_dir, ["reproduce", "--experiments", str(folder), "--out", str(case_dir / "out"),
                       "--duration", DURATION, "--seeds", "1", "--no-animation"], str(folder))


# --- output paths -----------------------------------------------------------------------------
def _out_path(kind: str, folder: Path) -> str:
    p = folder / "target"
    if kind == "a file":
        p.write_text("keep me")
    elif kind == "a FIFO":
        os.mkfifo(p)
    elif kind == "a link to /dev/zero":
        p.symlink_to("/dev/zero")
    elif kind == "/dev/null":
        return "/dev/null"
    elif kind == "a folder with a file pinodual did not write":
        p.mkdir()
        (p / "notes.txt").write_text("mine")
    elif kind == "below a file":
        p.write_text("x")
        return str(p / "out")
    elif kind == "in a missing folder":
        return str(folder / "missing" / "deeper" / "out")
    elif kind == "an empty path":
        return ""
    elif kind == "a link to a folder":
        (folder / "real").mkdir()
        p.symlink_to(folder / "real")
    return str(p)


OUT_KINDS = ("a file", "a FIFO", "a link to /dev/zero", "/dev/null",
             "a folder with a file pinodual did not write", "below a file", "an empty path",
             "a link to a folder")
OUT_COMMANDS = {
    "run": lambda out: ["run", SHIPPED, "--gains", "fixed", "--out", out, "--duration", DURATION],
    "sweep": lambda out: ["sweep", "{sweep}", "--out", out, "--workers", "0"],
    "reproduce": lambda out: ["reproduce", "--out", out, "--duration", DURATION, "--seeds", "1",
                              "--no-animation"],
}
FILE_OUT_KINDS = ("a folder", "a trailing slash", "a FIFO", "a link to /dev/zero", "/dev/null",
                  "in a missing folder", "below a file", "an empty path")
FILE_OUT_COMMANDS = {
    "urdf": lambda out: ["urdf", "--out", out],
    "animate": lambda out: ["animate", "{run}", "--out", out],
}


@pytest.mark.parametrize("kind", OUT_KINDS)
@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
def test_results_folder_refused(case_dir: Path, tiny_sweep: Path, command: str,
                                kind: str) -> None:
    out = _out_path(kind, case_dir)
    args = _fill(OUT_COMMANDS[command](out), sweep=str(tiny_sweep))
    refused(case_dir, args, "empty path" if kind == "an empty path" else out)


@pytest.mark.parametrize("kind", FILE_OUT_KINDS)
@pytest.mark.parametrize("command", sorted(FILE_OUT_COMMANDS))
def test_output_file_refused(case_dir: Path, run_folder: Path, command: str, kind: str) -> None:
    if kind == "a folder":
        (case_dir / "target").mkdir()
        out = str(case_dir / "target")
    elif kind == "a trailing slash":
        out = str(case_dir / "new") + "/"
    else:
        out = _out_path(kind, case_dir)
    args = _fill(FILE_OUT_COMMANDS[command](out), run=str(run_folder))
    refused(case_dir, args, "empty path" if kind == "an empty path" else out.rstrip("/"))


# --- sweep files ------------------------------------------------------------------------------
SWEEP: dict[str, Any] = {
    "name": "adv-sweep",
    "set": {"simulation.duration": 0.05},
    "objective": {"metric": "secondary.iae_translation", "experiments": "sum",
                  "seeds": "median", "require": [{"metric": "samples", "min": 1}]},
    "grid": [{"name": "g", "experiments": ["constant"], "gains": ["fixed", "nipid"],
              "seeds": 2, "set": {"nipid.history": "first"},
              "parameters": {"K": {"keys": ["levels[0].tasks[0].K"], "values": [1.0, 2.0]}}}],
}
SWEEP_RUNS = 2 + 2 * 2  # fixed: one run per point; nipid: two seeds per point
G = "grid[0]"


def _sweep_file(folder: Path, data: dict[str, Any], name: str = "s.toml") -> Path:
    path = folder / name
    path.write_text(toml(data))
    return path


@pytest.fixture(scope="module")
def tiny_sweep(module_dir: Path) -> Path:
    return _sweep_file(module_dir, SWEEP, "tiny.toml")


SWEEP_REFUSALS = [
    (f"{G}.gains", ["pid"], f"'{G}.gains[0]'"),
    (f"{G}.gains", [], f"'{G}.gains'"),
    (f"{G}.gains", ["fixed", "fixed"], f"'{G}.gains'"),
    (f"{G}.gains", "fixed", f"'{G}.gains'"),
    (f"{G}.experiments", ["nosuch"], f"'{G}.experiments[0]'"),
    (f"{G}.experiments", ["missing.toml"], f"{G}.experiments[0]"),
    (f"{G}.experiments", ["constant", "constant"], f"'{G}.experiments'"),
    (f"{G}.experiments", [""], f"'{G}.experiments'"),
    (f"{G}.experiments", [5], f"'{G}.experiments'"),
    (f"{G}.seeds", 0, f"'{G}.seeds'"),
    (f"{G}.seeds", -1, f"'{G}.seeds'"),
    (f"{G}.seeds", 1_000_001, f"'{G}.seeds'"),
    (f"{G}.seeds", [], f"'{G}.seeds'"),
    (f"{G}.seeds", [1, 1], f"'{G}.seeds'"),
    (f"{G}.seeds", [-1], f"'{G}.seeds[0]'"),
    (f"{G}.seeds", [2**64], f"'{G}.seeds[0]'"),
    (f"{G}.seeds", "3", f"'{G}.seeds'"),
    (f"{G}.seeds", 1.5, f"'{G}.seeds'"),
    (f"{G}.seeds", True, f"'{G}.seeds'"),
    (f"{G}.name", "a b", f"'{G}.name'"),
    (f"{G}.name", "", f"'{G}.name'"),
    (f"{G}.name", "g" * 65, f"'{G}.name'"),
    (f"{G}.name", "../up", f"'{G}.name'"),
    (f"{G}.name", 5, f"'{G}.name'"),
    (f"{G}.seed", 3, "unknown key"),
    (f"{G}.parameters", [1.0], f"'{G}.parameters'"),
    (f"{G}.parameters.K.values", [], f"'{G}.parameters.K'"),
    (f"{G}.parameters.K.values", 1.0, f"'{G}.parameters.K'"),
    (f"{G}.parameters.K.values", [0.0] * 10_001, f"'{G}.parameters.K'"),
    (f"{G}.parameters.K.keys", [], f"'{G}.parameters.K.keys'"),
    (f"{G}.parameters.K.keys", ["levels[0].tasks[0].K", "levels.0.tasks.0.K"],
     f"'{G}.parameters.K.keys'"),
    (f"{G}.parameters.K.keys", ["levels[0].tasks[0]", "levels[0].tasks[0].K"],
     f"'{G}.parameters.K.keys'"),
    (f"{G}.parameters.K.keys", ["levels[9].tasks[0].K"], "is an array of 2"),
    (f"{G}.parameters.K.keys", ["nipid.etap"], "unknown key 'nipid.etap'"),
    (f"{G}.parameters.K.keys", [""], f"'{G}.parameters.K.keys'"),
    (f"{G}.parameters.K.keys", ["."], "not a dotted key"),
    (f"{G}.parameters.K.keys", ["simulation..dt"], "not a dotted key"),
    (f"{G}.parameters.K.keys", ["simulation.dt.x"], "is a value"),
    (f"{G}.parameters.K.values", [1.0, -1.0], "'levels[0].tasks[0].K'"),
    (f"{G}.parameters.K.values", [1.0, NAN], "'levels[0].tasks[0].K'"),
    (f"{G}.parameters.K.values", [1.0, "x" * 4000], "'levels[0].tasks[0].K'"),
    (f"{G}.parameters.converged", [1.0], f"'{G}.parameters.converged'"),
    (f"{G}.parameters.tasks.R.K", [1.0], f"'{G}.parameters.tasks"),
    (f"{G}.parameters.K.extra", 1, "unknown key"),
    (f"{G}.parameters.K2", {"keys": ["levels[0].tasks[0].K"], "values": [3.0]},
     "both set"),
    (f"{G}.parameters.eta", {"keys": ["nipid.eta_i"], "values": [float(i) for i in range(10_000)]},
     "more than 1000000 runs"),
    (f"{G}.set", 5, f"'{G}.set'"),
    (f"{G}.set", {"simulation": {"dt": 0.01}}, f"'{G}.set.simulation'"),
    (f"{G}.set", {"simulation.dt": "x"}, "'simulation.dt'"),
    (f"{G}.set", {"robot.urdf": "/dev/zero"}, "give exactly one of preset, urdf or dh"),
    (f"{G}.set", {"robot": {"urdf": "/dev/zero"}}, f"'{G}.set.robot'"),
    (f"{G}.set", {"robot.preset": "panda-pair"}, "'robot.q0': q0 entries [3, 10]"),
    (f"{G}.set", {"nosuch.key": 1}, "no key 'nosuch'"),
    ("set", {"simulation.duration": 1e300}, "'simulation.dt'"),
    ("set", {"simulation.duration": 0.001}, "'simulation.dt'"),
    ("set", [1], "'set'"),
    ("name", "", "'name'"),
    ("name", 5, "'name'"),
    ("description", 5, "'description'"),
    ("colour", 1, "unknown key"),
    ("grid", [], "'grid'"),
    ("grid", {"experiments": ["constant"], "gains": ["fixed"]}, "'grid'"),
    ("grid[1]", {"name": "g", "experiments": ["constant"], "gains": ["fixed"]}, "used twice"),
    ("objective", 5, "'objective'"),
    ("objective.metric", "nosuch.column", "'objective.metric'"),
    ("objective.metric", "", "'objective.metric'"),
    ("objective.experiments", "median", "'objective.experiments'"),
    ("objective.seeds", "sum", "'objective.seeds'"),
    ("objective.require", {"metric": "samples"}, "'objective.require'"),
    ("objective.require[0]", {"metric": "samples"}, "'objective.require[0]'"),
    ("objective.require[0]", {"metric": "samples", "max": NAN}, "'objective.require[0].max'"),
    ("objective.require[0]", {"metric": "samples", "min": "1"}, "'objective.require[0].min'"),
    ("objective.require[0]", {"metric": "samples", "equals": [1]},
     "'objective.require[0].equals'"),
    ("objective.require[0]", {"metric": "samples", "equals": 1, "max": 2},
     "'objective.require[0]'"),
    ("objective.require[0]", {"metric": "samples", "max": 1, "experiments": ["nosuch"]},
     "'objective.require[0].experiments'"),
    ("objective.require[0]", {"metric": "nosuch", "max": 1}, "'objective.require[0].metric'"),
]


def _sweep_edit(key: str, value: Any) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        label = key.removeprefix(f"{G}.parameters.")
        if key == f"{G}.parameters.eta":  # 10 000 x 2 points x (1 + 50 seeds) runs
            d["grid"][0]["parameters"]["eta"] = value
            d["grid"][0]["seeds"] = 50
        elif label != key and not label.startswith("K."):  # another label
            d["grid"][0]["parameters"][label] = value
        elif key == "grid[1]":
            d["grid"].append(value)
        else:
            set_key(d, key, copy.deepcopy(value))
    return edit


@pytest.mark.parametrize("key, value, fragment", [
    pytest.param(k, v, f, id=f"{k} = {str(v)[:30]!r}") for k, v, f in SWEEP_REFUSALS])
def test_sweep_file_refused(case_dir: Path, key: str, value: Any, fragment: str) -> None:
    data = copy.deepcopy(SWEEP)
    _sweep_edit(key, value)(data)
    path = _sweep_file(case_dir, data)
    refused(case_dir, ["sweep", str(path), "--out", str(case_dir / "out"), "--workers", "0"],
            fragment)


SWEEP_SUCCESSES = {
    "seeds 0 and 2**64 - 1": ({f"{G}.seeds": [0, 2**64 - 1]}, 2 + 2 * 2),
    "one value that is an array": ({f"{G}.parameters.K.keys": ["levels[0].tasks[0].target."
                                                               "translation"],
                                    f"{G}.parameters.K.values": [[0.0, -0.5, 0.25]]}, 1 + 2),
    "a unicode label and a long name": ({f"{G}.parameters.K.keys": ["levels[1].tasks[0].K"],
                                         "name": "\u00e9" * 200}, 2 + 2 * 2),
    "a requirement no run meets": ({"objective.require[0]": {"metric": "samples", "max": 0}},
                                   2 + 2 * 2),
}


@pytest.mark.parametrize("case", sorted(SWEEP_SUCCESSES))
def test_sweep_edge_runs(case_dir: Path, case: str) -> None:
    edits, runs = SWEEP_SUCCESSES[case]
    data = copy.deepcopy(SWEEP)
    for key, value in edits.items():
        set_key(data, key, value)
    out = case_dir / "out"
    o = succeeded(["sweep", str(_sweep_file(case_dir, data)), "--out", str(out), "--workers",
                   "0"])
    assert f"({runs} runs, {runs} run now" in o.out
    import csv as csv_module

    rows = list(csv_module.DictReader((out / "runs.csv").open()))
    assert len(rows) == runs and all(r["error"] == "" for r in rows)
    assert all(math.isfinite(float(r["secondary.iae_translation"])) for r in rows)
    assert not list(case_dir.glob(".out.*"))


# --- journals of interrupted sweeps -------------------------------------------------------------
STOP_AT = 3


def stop_at_3(spec: Any) -> dict:
    """run_point, but Ctrl-C when run 3 starts: runs 0..2 are journaled."""
    if spec.index == STOP_AT:
        raise KeyboardInterrupt
    return run_point(spec)


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture(scope="module")
def journaled(module_dir: Path, tiny_sweep: Path) -> tuple[Path, bytes]:
    """(the partial folder of the tiny sweep stopped at run 3, the runs.csv of a whole sweep)."""
    base = module_dir / "journaled"
    base.mkdir()
    with pytest.raises(KeyboardInterrupt):
        run_sweep(load_sweep(tiny_sweep), base / "out", run=stop_at_3)
    (partial,) = base.glob(".out.*.partial")
    marker = partial / INCOMPLETE_MARKER
    text = marker.read_text()
    marker.write_text(text.replace(f"pid {os.getpid()}\n", f"pid {_dead_pid()}\n"))
    assert len((partial / JOURNAL).read_text().splitlines()) == 1 + STOP_AT
    fresh = module_dir / "fresh"
    run_sweep(load_sweep(tiny_sweep), fresh)
    return partial, (fresh / "runs.csv").read_bytes()


def _lines(journal: Path) -> list[str]:
    return journal.read_text().splitlines()


def _rewrite(journal: Path, lines: list[str]) -> None:
    journal.write_text("".join(line + "\n" for line in lines))


def _swap_keys(journal: Path) -> None:
    head, *rows = _lines(journal)
    a, b = json.loads(rows[0]), json.loads(rows[2])
    a["key"], b["key"] = b["key"], a["key"]
    _rewrite(journal, [head, json.dumps(a), rows[1], json.dumps(b)])


def _edit_row0(journal: Path, **changes: Any) -> None:
    head, *rows = _lines(journal)
    entry = json.loads(rows[0])
    entry["row"].update(changes)
    _rewrite(journal, [head, json.dumps(entry), *rows[1:]])


def _split(p: Path) -> None:
    """Two partial folders: this one keeps runs 0 and 1, a second one holds run 2."""
    other = p.parent / ".out.second.partial"
    shutil.copytree(p, other)
    head, *rows = _lines(p / JOURNAL)
    _rewrite(p / JOURNAL, [head, *rows[:2]])
    _rewrite(other / JOURNAL, [head, rows[2]])


def _marker_lists(p: Path, rel: str) -> None:
    with (p / INCOMPLETE_MARKER).open("a") as fh:
        fh.write(f"file {json.dumps(rel)}\n")


# case -> (tampering of the copied partial folder, runs run again, notes, the partial stays)
JOURNAL_CASES: dict[str, tuple[Callable[[Path], Any], int, tuple[str, ...], bool]] = {
    "untouched": (lambda p: None, 3, (), False),
    "the writer is alive (this process)": (
        lambda p: (p / INCOMPLETE_MARKER).write_text(re.sub(
            r"pid \d+", f"pid {os.getpid()}", (p / INCOMPLETE_MARKER).read_text())),
        SWEEP_RUNS, (), True),
    "the writer ran on another host": (
        lambda p: (p / INCOMPLETE_MARKER).write_text(re.sub(
            r"host \S+", "host elsewhere.invalid", (p / INCOMPLETE_MARKER).read_text())),
        SWEEP_RUNS, (), True),
    "no marker": (lambda p: (p / INCOMPLETE_MARKER).unlink(), SWEEP_RUNS, (), True),
    "the marker is a FIFO": (lambda p: ((p / INCOMPLETE_MARKER).unlink(),
                                        os.mkfifo(p / INCOMPLETE_MARKER)), SWEEP_RUNS, (), True),
    "the marker is a link to /dev/zero": (
        lambda p: ((p / INCOMPLETE_MARKER).unlink(),
                   (p / INCOMPLETE_MARKER).symlink_to("/dev/zero")), SWEEP_RUNS, (), True),
    "the marker lists ../victim.txt": (lambda p: _marker_lists(p, "../victim.txt"), 3, (),
                                       False),
    "the marker lists a file behind a link": (
        lambda p: ((p / "link").symlink_to(p.parent / "victims"),
                   _marker_lists(p, "link/victim.txt"), _marker_lists(p, "link")), 3, (), True),
    "a file pinodual did not write in the partial folder": (
        lambda p: (p / "notes.txt").write_text("mine"), 3, (), True),
    "the journal is a link to a journal": (
        lambda p: (shutil.move(p / JOURNAL, p.parent / "victims" / "j.jsonl"),
                   (p / JOURNAL).symlink_to(p.parent / "victims" / "j.jsonl")),
        SWEEP_RUNS, ("is a symbolic link, not a regular file",), True),
    "the journal is a hard link to a file elsewhere": (
        lambda p: (shutil.move(p / JOURNAL, p.parent / "victims" / "j.jsonl"),
                   os.link(p.parent / "victims" / "j.jsonl", p / JOURNAL)), 3, (), False),
    "the journal of another version": (
        lambda p: _rewrite(p / JOURNAL, ['{"pinodual_sweep_journal": 1, "pinodual": "0.0.1"}',
                                         *_lines(p / JOURNAL)[1:]]),
        SWEEP_RUNS, ("was not written by this pinodual version",), False),
    "an empty journal": (lambda p: (p / JOURNAL).write_bytes(b""), SWEEP_RUNS,
                         ("was not written by this pinodual version",), False),
    "the journal with CRLF line ends": (
        lambda p: (p / JOURNAL).write_bytes((p / JOURNAL).read_bytes().replace(b"\n", b"\r\n")),
        SWEEP_RUNS, ("was not written by this pinodual version",), False),
    "two rows under each other's keys": (lambda p: _swap_keys(p / JOURNAL), 3 + 2,
                                         ("2 journal rows were invalid",), False),
    "a row whose run is true": (lambda p: _edit_row0(p / JOURNAL, run=True), 3 + 1,
                                ("1 journal row was invalid",), False),
    "a row with a 30-digit run": (lambda p: _edit_row0(p / JOURNAL, run=10**30), 3, (), False),
    "a row holding a value nested 100 000 deep": (
        lambda p: _rewrite(p / JOURNAL, [*_lines(p / JOURNAL),
                                         '{"key": "x", "row": {"v": ' + "[" * 100_000
                                         + "]" * 100_000 + "}}"]),
        3, ("1 journal row was invalid",), False),
    "100 000 rows of runs no longer in the grid": (
        lambda p: _rewrite(p / JOURNAL, [*_lines(p / JOURNAL)] + [
            json.dumps({"key": f"{i:064x}", "row": {"run": i}}) for i in range(100_000)]),
        3, (), False),
    "a line with a NUL byte": (lambda p: _rewrite(p / JOURNAL, [*_lines(p / JOURNAL), "\x00"]),
                               3, ("1 journal row was invalid",), False),
    "the rows split over two partial folders": (_split, 3, (), False),
}


@pytest.mark.parametrize("case", sorted(JOURNAL_CASES))
def test_interrupted_sweep_resumes(case_dir: Path, tiny_sweep: Path, journaled, case: str) -> None:
    partial, fresh = journaled
    tamper, ran, notes, stays = JOURNAL_CASES[case]
    copy_ = case_dir / ".out.copy0001.partial"
    shutil.copytree(partial, copy_, symlinks=True)
    victims = case_dir / "victims"
    victims.mkdir()
    (victims / "victim.txt").write_text("mine")
    (case_dir / "victim.txt").write_text("mine")
    tamper(copy_)
    kept = {p.name: p.read_bytes() for p in victims.iterdir() if p.is_file()}
    out = case_dir / "out"
    o = measure(["sweep", str(tiny_sweep), "--out", str(out), "--workers", "0"], traced=False)
    _bounded(o)
    assert o.code == 0, o.err[-3000:]
    said = [line for line in o.err.splitlines() if line.startswith("pinodual: ")]
    resumed = SWEEP_RUNS - ran
    expect = ([f"pinodual: resuming {out}: {resumed} of {SWEEP_RUNS} runs already done"]
              if resumed else [])
    assert said[: len(expect)] == expect, said
    rest = said[len(expect):]
    assert len(rest) == (1 if notes else 0), said
    for note in notes:
        assert rest[0].startswith("pinodual: note: ") and note in rest[0], rest
    assert f"({SWEEP_RUNS} runs, {ran} run now" in o.out, o.out
    assert (out / "runs.csv").read_bytes() == fresh
    # nothing lost: files pinodual did not write stay where they were
    assert (case_dir / "victim.txt").read_text() == "mine"
    assert {p.name: p.read_bytes() for p in victims.iterdir() if p.is_file()} == kept
    assert copy_.exists() == stays or os.path.lexists(copy_) == stays


# --- run folders read by pinodual animate -------------------------------------------------------
@pytest.fixture(scope="module")
def run_folder(module_dir: Path) -> Path:
    """A run of FULL (a DH robot: the folder holds model.urdf), fixed gains, five steps."""
    folder = module_dir / "runs"
    folder.mkdir()
    out = folder / "run"
    code, _, err = cli("run", str(write_experiment(folder, FULL)), "--gains", "fixed", "--out",
                       str(out), "--duration", DURATION)
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def zeros_csv(big_dir: Path) -> Path:
    """A 200 MiB timeseries.csv of zeros: 100 million values of two bytes each."""
    path = big_dir / "zeros.csv"
    header = ",".join(["t"] + [f"q{i}" for i in range(14)]) + "\n"
    row = ",".join(["0"] * 15) + "\n"
    rows = (200 << 20) // len(row)
    with path.open("w") as fh:
        fh.write(header)
        for _ in range(rows // 10_000):
            fh.write(row * 10_000)
    return path


def _ts(run: Path) -> tuple[list[str], list[str]]:
    header, *rows = (run / "timeseries.csv").read_text().splitlines()
    return header.split(","), rows


def _put_ts(run: Path, header: list[str], rows: list[str]) -> None:
    (run / "timeseries.csv").write_text("\n".join([",".join(header), *rows]) + "\n")


def _edit_cell(column: str, value: str, row: int = 1) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        header, rows = _ts(run)
        cells = rows[row].split(",")
        cells[header.index(column)] = value
        rows[row] = ",".join(cells)
        _put_ts(run, header, rows)
    return edit


def _drop_column(column: str) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        header, rows = _ts(run)
        i = header.index(column)
        _put_ts(run, header[:i] + header[i + 1:],
                [",".join(c for j, c in enumerate(r.split(",")) if j != i) for r in rows])
    return edit


def _replace(name: str, make: Callable[[Path], Any]) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        path = run / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif os.path.lexists(path):
            path.unlink()
        make(path)
    return edit


def _text(text: str | bytes) -> Callable[[Path], Any]:
    return lambda p: p.write_bytes(text.encode() if isinstance(text, str) else text)


def _metrics_only(section: Any) -> Callable[[Path], None]:
    """No model.urdf: the arms come from metrics.json's config.model, here ``section``."""
    def edit(run: Path) -> None:
        (run / "model.urdf").unlink()
        data = json.loads((run / "metrics.json").read_text())
        data["config"]["model"] = section
        (run / "metrics.json").write_text(json.dumps(data))
    return edit


def _metrics_text(text: str | bytes) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        (run / "model.urdf").unlink()
        (run / "metrics.json").write_bytes(text.encode() if isinstance(text, str) else text)
    return edit


MESH_URDF = ('<?xml version="1.0"?>\n<robot name="r"><link name="a"><visual><geometry>'
             '<mesh filename="/etc/passwd"/></geometry></visual></link></robot>\n')
ANIMATE_REFUSALS: dict[str, tuple[Callable[[Path], Any], str]] = {
    "timeseries.csv missing": (_replace("timeseries.csv", lambda p: None), "timeseries.csv"),
    "timeseries.csv empty": (_replace("timeseries.csv", _text("")), "timeseries.csv"),
    "timeseries.csv header only": (lambda r: _put_ts(r, _ts(r)[0], []), "timeseries.csv"),
    "timeseries.csv not ASCII": (_edit_cell("t", "\u00e9"), "timeseries.csv"),
    "timeseries.csv a FIFO": (_replace("timeseries.csv", os.mkfifo), "timeseries.csv"),
    "timeseries.csv a link to /dev/zero": (
        _replace("timeseries.csv", lambda p: p.symlink_to("/dev/zero")), "timeseries.csv"),
    "timeseries.csv a folder": (_replace("timeseries.csv", Path.mkdir), "timeseries.csv"),
    "timeseries.csv a link to a sparse 300 MiB file": (
        _replace("timeseries.csv", lambda p: p.symlink_to(p.parents[3] / "big0"
                                                          / "300MiB-timeseries.csv")),
        "timeseries.csv"),
    "t nan": (_edit_cell("t", "nan"), "timeseries.csv"),
    "t decreasing": (_edit_cell("t", "-1"), "timeseries.csv"),
    "t repeated": (_edit_cell("t", "0"), "timeseries.csv"),
    "t from 0 to 1e9 s": (_edit_cell("t", "1e9", row=-1), "frames"),
    "q inf": (_edit_cell("q3", "inf"), "timeseries.csv"),
    "q 1e400": (_edit_cell("q3", "1e400"), "timeseries.csv"),
    "q hexadecimal": (_edit_cell("q3", "0x1"), "timeseries.csv"),
    "q an empty cell": (_edit_cell("q3", ""), "timeseries.csv"),
    "a q column missing": (_drop_column("q13"), "timeseries.csv"),
    "no t column": (_drop_column("t"), "timeseries.csv"),
    "a 15th q column": (lambda r: _put_ts(r, [*_ts(r)[0], "q14"],
                                          [row + ",0" for row in _ts(r)[1]]), "timeseries.csv"),
    "a header with a blank": (lambda r: _put_ts(r, ["t ", *_ts(r)[0][1:]], _ts(r)[1]),
                              "timeseries.csv"),
    "a short row": (lambda r: _put_ts(r, _ts(r)[0], [*_ts(r)[1], "0,0"]), "timeseries.csv"),
    "model.urdf empty": (_replace("model.urdf", _text("")), "model.urdf"),
    "model.urdf not XML": (_replace("model.urdf", _text("{}")), "model.urdf"),
    "model.urdf entity expansion": (_replace("model.urdf", _text(DOCTYPE)), "model.urdf"),
    "model.urdf a folder": (_replace("model.urdf", Path.mkdir), "model.urdf"),
    "model.urdf a FIFO": (_replace("model.urdf", os.mkfifo), "model.urdf"),
    "model.urdf a link to /dev/zero": (_replace("model.urdf", lambda p: p.symlink_to(
        "/dev/zero")), "model.urdf"),
    "model.urdf one arm": (_replace("model.urdf", _text(_chain_urdf(7))), "model.urdf"),
    "model.urdf 300 joints": (_replace("model.urdf", _text(_chain_urdf(300))), "model.urdf"),
    "model.urdf a mesh at /etc/passwd": (_replace("model.urdf", _text(MESH_URDF)),
                                         "model.urdf"),
    "model.urdf a link to a sparse 40 MiB file": (
        _replace("model.urdf", lambda p: p.symlink_to(p.parents[3] / "big0" / "40MiB.urdf")),
        "model.urdf"),
    "metrics.json missing as well": (_replace("model.urdf", lambda p: (
        (p.parent / "metrics.json").unlink())), "model.urdf"),
    "metrics.json not JSON": (_metrics_text("{"), "metrics.json"),
    "metrics.json a list": (_metrics_text("[]"), "metrics.json"),
    "metrics.json not UTF-8": (_metrics_text(b'{"config": "\xff"}'), "metrics.json"),
    "metrics.json nested 100 000 deep": (_metrics_text("[" * 100_000 + "]" * 100_000),
                                         "metrics.json"),
    "metrics.json a 5000-digit integer": (_metrics_text('{"config": ' + "9" * 5000 + "}"),
                                          "metrics.json"),
    "config.model a string": (_metrics_only("baxter"), "metrics.json"),
    "config.model an offset of NaN": (_metrics_only({"dh": "baxter", "offset": [NAN, 0, 0]}),
                                      "metrics.json"),
    "config.model a URDF at /dev/zero": (_metrics_only({"urdf": "/dev/zero"}), "metrics.json"),
    "config.model an unknown preset": (_metrics_only({"preset": "r2d2"}), "metrics.json"),
    "config.model a q0 outside the limits": (
        _metrics_only({"preset": "baxter-dh", "q0": [6.0] * 7}), "metrics.json"),
}


def _copy_run(run_folder: Path, case_dir: Path) -> Path:
    run = case_dir / "run"
    shutil.copytree(run_folder, run)
    return run


@pytest.mark.parametrize("case", sorted(ANIMATE_REFUSALS))
def test_animate_refused(case_dir: Path, run_folder: Path, big_dir: Path, case: str) -> None:
    assert big_dir.name == "big0"  # the links above point there
    run = _copy_run(run_folder, case_dir)
    edit, fragment = ANIMATE_REFUSALS[case]
    edit(run)
    refused(case_dir, ["animate", str(run), "--out", str(case_dir / "a.html")], fragment)


@pytest.mark.parametrize("name", ["timeseries.csv", "metrics.json", "model.urdf", MANIFEST])
def test_animate_out_is_an_input_refused(case_dir: Path, run_folder: Path, name: str) -> None:
    run = _copy_run(run_folder, case_dir)
    refused(case_dir, ["animate", str(run), "--out", str(run / name)], name)


def test_animate_200_mib_of_zeros_is_bounded(case_dir: Path, run_folder: Path,
                                             zeros_csv: Path) -> None:
    run = _copy_run(run_folder, case_dir)
    (run / "timeseries.csv").unlink()
    (run / "timeseries.csv").symlink_to(zeros_csv)
    o = measure(["animate", str(run), "--out", str(case_dir / "a.html")], traced=False)
    _bounded(o)
    assert o.code == 2 and len(o.err.splitlines()) == 1, o.err
    assert not (case_dir / "a.html").exists()


ANIMATE_SUCCESSES: dict[str, Callable[[Path], Any]] = {
    "untouched": lambda r: None,
    "CRLF line ends": lambda r: (r / "timeseries.csv").write_bytes(
        (r / "timeseries.csv").read_bytes().replace(b"\n", b"\r\n")),
    "no manifest": lambda r: (r / MANIFEST).unlink(),
    "no metrics.json (model.urdf is read)": lambda r: (r / "metrics.json").unlink(),
    "metrics.json nested 100 000 deep beside model.urdf": lambda r: (
        r / "metrics.json").write_text("[" * 100_000 + "]" * 100_000),
    "times shifted to -5 s": lambda r: _put_ts(r, _ts(r)[0], [
        ",".join([repr(float(row.split(",")[0]) - 5.0), *row.split(",")[1:]])
        for row in _ts(r)[1]]),
}


@pytest.mark.parametrize("case", sorted(ANIMATE_SUCCESSES))
def test_animate_records(case_dir: Path, run_folder: Path, case: str) -> None:
    run = _copy_run(run_folder, case_dir)
    ANIMATE_SUCCESSES[case](run)
    out = case_dir / "a.html"
    o = succeeded(["animate", str(run), "--out", str(out), "--fps", "10"])
    assert o.out.startswith(f"wrote {out} (")
    html = out.read_text()
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:2000]
    assert len(html) > 10_000


# --- --scheduler --------------------------------------------------------------------------
SCHEDULERS = ("", "tcp://", "tcp://127.0.0.1", "tcp://127.0.0.1:0", "tcp://127.0.0.1:65536",
              "tcp://127.0.0.1:999999", "udp://127.0.0.1:8786", "127.0.0.1:8786",
              "tcp://[::1:8786", "tcp://127.0.0.1:8786/x", "tcp://a..b:8786",
              "tcp://" + "a" * 64 + ":8786", "tcp://-x:8786", "tcp://x_y:8786",
              "tcp://127.0.0.1:\u0668\u0667\u0668\u0666", "tcp://\u00e9:8786",
              "tcp://" + "a." * 130 + "b:8786")


@pytest.mark.parametrize("address", SCHEDULERS, ids=[repr(a)[:40] for a in SCHEDULERS])
@pytest.mark.parametrize("command", ["sweep", "reproduce"])
def test_scheduler_address_refused(case_dir: Path, tiny_sweep: Path, command: str,
                                   address: str) -> None:
    args = (["sweep", str(tiny_sweep)] if command == "sweep" else
            ["reproduce", "--duration", DURATION, "--seeds", "1", "--no-animation"])
    refused(case_dir, [*args, "--out", str(case_dir / "out"), "--scheduler", address],
            "--scheduler")


def test_scheduler_on_a_closed_port_is_refused(case_dir: Path, tiny_sweep: Path) -> None:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    refused(case_dir, ["sweep", str(tiny_sweep), "--out", str(case_dir / "out"), "--scheduler",
                       f"tcp://127.0.0.1:{port}"], "Connection refused")
