"""The paper's secondary task: pose of arm A's end effector {2} in its base frame {1}."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pinodual._deprecation import keyword_options
from pinodual.control.gains.provider import GainProvider
from pinodual.control.tasks.frame import ErrorType, FrameTask
from pinodual.control.tasks.targets import TargetLike
from pinodual.control.tasks.task import Mode

if TYPE_CHECKING:
    from pinodual.models.dual_arm import DualArm

__all__ = ["FramePoseTask"]


class FramePoseTask(FrameTask):
    """Pose T_12 of arm A's end effector {2} in arm A's base {1}.

    ``FrameTask(arm, frame=arm.frames[2], reference=arm.frames[1], ...)``:
    error (in {1}) ``e_k = [t* - t_12; orientation_error(R_12, R*)]``;
    Jacobian ``J_k = [J_A, 0]`` (twist of {2}'s origin, in {1} axes);
    feed-forward the target's velocity in {1}.

    Args:
        arm: The dual-arm model.
        target: T*_12 as ``pin.SE3`` or a trajectory, expressed in frame {1}.
        gain: Gain provider.
        mode: ``"pose"``, ``"position"`` or ``"orientation"``.
        error: ``"paper"`` (eq. 10) or ``"log"`` (see :class:`FrameTask`).
        name: Name in results (default ``"k"``).
        weight: Weight inside the task's priority level.

    The options used to be positional too, in the order ``mode, name, error,
    weight``: such calls still bind as they did, with a DeprecationWarning.
    """

    @keyword_options("mode", "name", "error", "weight")
    def __init__(
        self, arm: DualArm, target: TargetLike, gain: GainProvider, *, mode: Mode = "pose",
        error: ErrorType = "paper", name: str | None = None, weight: float = 1.0,
    ) -> None:
        super().__init__(arm, arm.frames[2], target, gain, reference=arm.frames[1], mode=mode,
                         error=error, name="k" if name is None else name, weight=weight)
