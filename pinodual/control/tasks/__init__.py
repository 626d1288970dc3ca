"""Tasks: one file per task type; the interface is :class:`Task`."""

from pinodual.control.tasks.frame_pose import FramePoseTask
from pinodual.control.tasks.pose_task import PoseTask
from pinodual.control.tasks.posture import PostureTask
from pinodual.control.tasks.relative_pose import RelativePoseTask
from pinodual.control.tasks.targets import ConstantPose, SinusoidalPose, TargetSample, Trajectory
from pinodual.control.tasks.task import Task

__all__ = [
    "ConstantPose",
    "FramePoseTask",
    "PoseTask",
    "PostureTask",
    "RelativePoseTask",
    "SinusoidalPose",
    "TargetSample",
    "Task",
    "Trajectory",
]
