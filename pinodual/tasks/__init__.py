"""Tasks: one file per task type; the interface is :class:`Task`."""

from pinodual.tasks.frame_pose import FramePoseTask
from pinodual.tasks.pose_task import PoseTask
from pinodual.tasks.posture import PostureTask
from pinodual.tasks.relative_pose import RelativePoseTask
from pinodual.tasks.targets import ConstantPose, SinusoidalPose, TargetSample, Trajectory
from pinodual.tasks.task import Task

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
