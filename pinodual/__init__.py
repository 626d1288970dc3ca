"""pinodual: dual-arm kinematics and task-priority control on Pinocchio."""

from pinodual.dh import DHJoint, DHTable, baxter_table
from pinodual.exceptions import (
    ConfigError,
    DHTableError,
    DimensionError,
    FrameNotFound,
    GainError,
    ModelError,
    PinodualError,
    ResultsError,
    VisualizationError,
)
from pinodual.model import FRAMES, DualArm
from pinodual.pose_error import orientation_error, pose_error
from pinodual.urdf import dual_arm_urdf, multi_arm_urdf, single_arm_urdf

__version__ = "0.1.0"

__all__ = [
    "FRAMES",
    "ConfigError",
    "DHJoint",
    "DHTable",
    "DHTableError",
    "DimensionError",
    "DualArm",
    "FrameNotFound",
    "GainError",
    "ModelError",
    "PinodualError",
    "ResultsError",
    "VisualizationError",
    "__version__",
    "baxter_table",
    "dual_arm_urdf",
    "multi_arm_urdf",
    "orientation_error",
    "pose_error",
    "single_arm_urdf",
]
