"""pinodual: dual-arm kinematics and task-priority control on Pinocchio."""

from pinodual import viz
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
from pinodual.gains import NIPID, FixedGain, GainProvider
from pinodual.linalg import PseudoInverse, pseudo_inverse
from pinodual.model import FRAMES, DualArm
from pinodual.pose_error import orientation_error, pose_error
from pinodual.simulate import Result, simulate
from pinodual.stack import TaskStack
from pinodual.tasks import (
    ConstantPose,
    FramePoseTask,
    PostureTask,
    RelativePoseTask,
    SinusoidalPose,
    TargetSample,
    Task,
    Trajectory,
)
from pinodual.urdf import dual_arm_urdf, multi_arm_urdf, single_arm_urdf

__version__ = "0.1.0"

__all__ = [
    "FRAMES",
    "NIPID",
    "ConfigError",
    "ConstantPose",
    "DHJoint",
    "DHTable",
    "DHTableError",
    "DimensionError",
    "DualArm",
    "FixedGain",
    "FrameNotFound",
    "FramePoseTask",
    "GainError",
    "GainProvider",
    "ModelError",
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
    "Trajectory",
    "VisualizationError",
    "__version__",
    "baxter_table",
    "dual_arm_urdf",
    "multi_arm_urdf",
    "orientation_error",
    "pose_error",
    "pseudo_inverse",
    "simulate",
    "single_arm_urdf",
    "viz",
]
