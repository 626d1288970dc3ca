"""pinodual: dual-arm kinematics and task-priority control on Pinocchio.

The public names below are loaded on first use, so ``import pinodual`` costs
little more than ``import pinocchio``: the compiled kernels (numba), the URDF
generator (yourdfpy, trimesh) and the figures (matplotlib) load only when a
name that needs them is used.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    # models
    "DHJoint": "pinodual.models.dh",
    "DHTable": "pinodual.models.dh",
    "Flange": "pinodual.models.dh",
    "ModifiedDHJoint": "pinodual.models.dh",
    "panda_table": "pinodual.models.dh",
    "baxter_table": "pinodual.models.dh",
    "dual_arm_urdf": "pinodual.models.urdf",
    "multi_arm_urdf": "pinodual.models.urdf",
    "single_arm_urdf": "pinodual.models.urdf",
    "FRAMES": "pinodual.models.dual_arm",
    "DualArm": "pinodual.models.dual_arm",
    "presets": "pinodual.models.presets",
    # kinematics
    "KinematicState": "pinodual.kinematics.state",
    # control
    "orientation_error": "pinodual.control.pose_error",
    "PseudoInverse": "pinodual.control.linalg",
    "pseudo_inverse": "pinodual.control.linalg",
    "NIPID": "pinodual.control.gains",
    "AdaptiveGain": "pinodual.control.gains",
    "FixedGain": "pinodual.control.gains",
    "GainProvider": "pinodual.control.gains",
    "ConstantPose": "pinodual.control.tasks",
    "FramePoseTask": "pinodual.control.tasks",
    "FrameTask": "pinodual.control.tasks",
    "JointTask": "pinodual.control.tasks",
    "TaskTerms": "pinodual.control.tasks",
    "PostureTask": "pinodual.control.tasks",
    "RelativePoseTask": "pinodual.control.tasks",
    "SinusoidalPose": "pinodual.control.tasks",
    "TargetSample": "pinodual.control.tasks",
    "Task": "pinodual.control.tasks",
    "Trajectory": "pinodual.control.tasks",
    "TaskStack": "pinodual.control.stack",
    "ArmDistance": "pinodual.control.constraints",
    "Constraint": "pinodual.control.constraints",
    "ConstraintRows": "pinodual.control.constraints",
    "JointPositionLimits": "pinodual.control.constraints",
    "JointVelocityLimits": "pinodual.control.constraints",
    "HierarchyResult": "pinodual.control.hierarchy",
    "solve_box_hierarchy": "pinodual.control.hierarchy",
    "solve_hierarchy": "pinodual.control.hierarchy",
    "Result": "pinodual.control.simulate",
    "simulate": "pinodual.control.simulate",
    # errors
    "ArgumentTypeError": "pinodual.exceptions",
    "ConfigError": "pinodual.exceptions",
    "OptionError": "pinodual.exceptions",
    "DHTableError": "pinodual.exceptions",
    "DimensionError": "pinodual.exceptions",
    "FrameNotFound": "pinodual.exceptions",
    "GainError": "pinodual.exceptions",
    "ModelError": "pinodual.exceptions",
    "PinodualError": "pinodual.exceptions",
    "ResultsError": "pinodual.exceptions",
    "VisualizationError": "pinodual.exceptions",
}
_SUBMODULES = ("viz", "kinematics", "models", "control", "study", "testing")

__all__ = [
    "FRAMES",
    "NIPID",
    "AdaptiveGain",
    "ArgumentTypeError",
    "ArmDistance",
    "ConfigError",
    "ConstantPose",
    "Constraint",
    "ConstraintRows",
    "DHJoint",
    "DHTable",
    "DHTableError",
    "DimensionError",
    "DualArm",
    "FixedGain",
    "Flange",
    "FrameNotFound",
    "FramePoseTask",
    "FrameTask",
    "GainError",
    "GainProvider",
    "HierarchyResult",
    "JointPositionLimits",
    "JointTask",
    "JointVelocityLimits",
    "KinematicState",
    "ModelError",
    "ModifiedDHJoint",
    "OptionError",
    "PinodualError",
    "PostureTask",
    "PseudoInverse",
    "RelativePoseTask",
    "Result",
    "ResultsError",
    "SinusoidalPose",
    "TargetSample",
    "Task",
    "TaskStack",
    "TaskTerms",
    "Trajectory",
    "VisualizationError",
    "__version__",
    "baxter_table",
    "dual_arm_urdf",
    "multi_arm_urdf",
    "orientation_error",
    "panda_table",
    "presets",
    "pseudo_inverse",
    "simulate",
    "single_arm_urdf",
    "solve_box_hierarchy",
    "solve_hierarchy",
    "testing",
    "viz",
]


def __getattr__(name: str) -> Any:
    """Load a public name (or the ``viz`` module) on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"pinodual.{name}")
    raise AttributeError(f"module 'pinodual' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS, *_SUBMODULES])


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from pinodual import testing, viz
    from pinodual.control.constraints import (
        ArmDistance,
        Constraint,
        ConstraintRows,
        JointPositionLimits,
        JointVelocityLimits,
    )
    from pinodual.control.gains import NIPID, AdaptiveGain, FixedGain, GainProvider
    from pinodual.control.hierarchy import HierarchyResult, solve_box_hierarchy, solve_hierarchy
    from pinodual.control.linalg import PseudoInverse, pseudo_inverse
    from pinodual.control.pose_error import orientation_error
    from pinodual.control.simulate import Result, simulate
    from pinodual.control.stack import TaskStack
    from pinodual.control.tasks import (
        ConstantPose,
        FramePoseTask,
        FrameTask,
        JointTask,
        PostureTask,
        RelativePoseTask,
        SinusoidalPose,
        TargetSample,
        Task,
        TaskTerms,
        Trajectory,
    )
    from pinodual.exceptions import (
        ArgumentTypeError,
        ConfigError,
        DHTableError,
        DimensionError,
        FrameNotFound,
        GainError,
        ModelError,
        OptionError,
        PinodualError,
        ResultsError,
        VisualizationError,
    )
    from pinodual.kinematics.state import KinematicState
    from pinodual.models.dh import (
        DHJoint,
        DHTable,
        Flange,
        ModifiedDHJoint,
        baxter_table,
        panda_table,
    )
    from pinodual.models.dual_arm import FRAMES, DualArm
    from pinodual.models.presets import presets
    from pinodual.models.urdf import dual_arm_urdf, multi_arm_urdf, single_arm_urdf
