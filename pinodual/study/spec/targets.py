"""Target kinds of a frame task's ``target`` table (docs/experiments.md).

A target is a pose of the task's frame in its reference frame: translation [m]
and roll-pitch-yaw rotation [rad], either of them ``"initial"`` (the frame's
pose at ``q0``); with a ``sinusoid`` table ([m], [Hz], [rad]) the translation
moves along ``p(t) = p0 + amplitude sin(2 pi frequency t + phase)``; with
``csv = "FILE"`` the pose follows the samples of a file
(:mod:`pinodual.study.csv_target`). Each kind is one entry of :data:`TARGETS`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pinodual.control.tasks import SinusoidalPose
from pinodual.control.tasks.targets import TargetLike
from pinodual.exceptions import ConfigError
from pinodual.models.urdf import rpy_matrix
from pinodual.study.csv_target import CsvPose, read_pose_csv
from pinodual.study.spec.registry import Kind, Registry
from pinodual.study.spec.values import (
    MAX_ANGLE_RAD,
    MAX_FREQUENCY_HZ,
    MAX_POSITION_M,
    check_table,
    file_path,
    number,
    one_of,
    vector,
)

__all__ = ["TARGETS", "TargetKind", "build_target", "read_pose_target", "read_target",
           "target_kind"]


@dataclass(frozen=True)
class TargetKind(Kind):
    """A target kind: how its table is told apart, and the target it builds.

    Attributes:
        given_by: Whether a checked target table is of this kind.
        build: The target (a pose, a trajectory) of a checked table, given the
            frame's pose in its reference at ``q0`` (for ``"initial"`` parts).
        needs_initial: Whether ``build`` reads that pose (else it is given the
            identity, and the frame's pose is not computed).

    """

    given_by: Callable[[Mapping[str, Any]], bool]
    build: Callable[[Mapping[str, Any], pin.SE3], TargetLike]
    needs_initial: bool = True


TARGETS: Registry[TargetKind] = Registry("target kind")
"""The target kinds, tried in order: ``csv``, ``sinusoid``, ``constant``."""


def read_pose_target(data: Any, key: str, src: str, dt: float) -> dict[str, Any]:
    """A constant or sinusoidal target table (also the first format's ``[primary]``)."""
    t = check_table(data, key, src, ("translation", "rotation"), ("sinusoid",))
    out: dict[str, Any] = {"translation": vector(t["translation"], f"{key}.translation", src,
                                                 bound=MAX_POSITION_M)}
    rot = t["rotation"]
    if isinstance(rot, str):
        out["rotation"] = one_of(rot, f"{key}.rotation", src, ("initial",))
    else:
        out["rotation"] = vector(rot, f"{key}.rotation", src, bound=MAX_ANGLE_RAD)
    if "sinusoid" in t:
        s = check_table(t["sinusoid"], f"{key}.sinusoid", src, ("amplitude", "frequency"),
                        ("phase",))
        f_key = f"{key}.sinusoid.frequency"
        frequency = float(number(s["frequency"], f_key, src, lo=0.0, hi=MAX_FREQUENCY_HZ))
        if frequency > 0.5 / dt:
            raise ConfigError(f"must not exceed the Nyquist frequency 1/(2 dt) = {0.5 / dt:g} Hz"
                              f" of simulation.dt, got {frequency!r}", src, f_key)
        phase = float(number(s.get("phase", 0.0), f"{key}.sinusoid.phase", src))
        if abs(phase) > MAX_ANGLE_RAD:
            raise ConfigError(f"must be within +-{MAX_ANGLE_RAD:.6g}, got {phase!r}", src,
                              f"{key}.sinusoid.phase")
        out["sinusoid"] = {
            "amplitude": vector(s["amplitude"], f"{key}.sinusoid.amplitude", src,
                                bound=MAX_POSITION_M),
            "frequency": frequency,
            "phase": phase,
        }
    return out


def read_target(data: Any, key: str, src: str, dt: float, base: Path) -> dict[str, Any]:
    """A frame task's ``target`` table, checked; a CSV file's path absolute (from ``base``).

    A CSV file is read now, so that a bad one is refused when the experiment
    is loaded; ``rotation`` defaults to ``"initial"``.
    """
    if isinstance(data, Mapping) and "csv" in data:
        t = check_table(data, key, src, ("csv",))
        path = file_path(t["csv"], f"{key}.csv", src, base)
        read_pose_csv(path, f"{key}.csv", MAX_POSITION_M, MAX_ANGLE_RAD)  # refuse early
        return {"csv": path}
    if isinstance(data, Mapping) and "rotation" not in data:
        data = {**data, "rotation": "initial"}
    if isinstance(data, Mapping) and data.get("translation") == "initial":
        out = read_pose_target({**data, "translation": [0.0, 0.0, 0.0]}, key, src, dt)
        out["translation"] = "initial"
        return out
    return read_pose_target(data, key, src, dt)


def target_kind(spec: Mapping[str, Any]) -> TargetKind:
    """The kind of a checked target table."""
    return next(kind for kind in TARGETS if kind.given_by(spec))


def build_target(spec: Mapping[str, Any], initial: pin.SE3) -> TargetLike:
    """The target of a checked table; ``initial`` is the frame's pose at ``q0``."""
    return target_kind(spec).build(spec, initial)


def _pose(spec: Mapping[str, Any], initial: pin.SE3) -> pin.SE3:
    rot = initial.rotation if spec["rotation"] == "initial" else rpy_matrix(*spec["rotation"])
    trans = initial.translation if spec["translation"] == "initial" else spec["translation"]
    return pin.SE3(np.array(rot), np.array(trans, dtype=float))


def _sinusoid(spec: Mapping[str, Any], initial: pin.SE3) -> TargetLike:
    s = spec["sinusoid"]
    return SinusoidalPose(_pose(spec, initial), s["amplitude"], s["frequency"], s["phase"])


TARGETS.add(TargetKind(
    "csv", "samples of a CSV file (t, x, y, z, roll, pitch, yaw), interpolated",
    given_by=lambda spec: "csv" in spec,
    build=lambda spec, _initial: CsvPose(read_pose_csv(spec["csv"], None, MAX_POSITION_M,
                                                       MAX_ANGLE_RAD)),
    needs_initial=False))
TARGETS.add(TargetKind(
    "sinusoid", "a pose whose translation moves along a sinusoid per axis",
    given_by=lambda spec: "sinusoid" in spec, build=_sinusoid))
TARGETS.add(TargetKind(
    "constant", "a constant pose (translation and rotation, either may be \"initial\")",
    given_by=lambda spec: True, build=_pose))
