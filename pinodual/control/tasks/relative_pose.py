"""The primary coordination task: pose of frame {3} relative to frame {2}."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pinodual._deprecation import keyword_options
from pinodual.control.gains.provider import GainProvider
from pinodual.control.tasks.frame import ErrorType, FrameTask
from pinodual.control.tasks.targets import TargetLike
from pinodual.control.tasks.task import Mode

if TYPE_CHECKING:
    from pinodual.models.dual_arm import DualArm

__all__ = ["RelativePoseTask"]


class RelativePoseTask(FrameTask):
    """Relative pose T_23 of arm B's end effector {3} in arm A's end effector {2}.

    ``FrameTask(arm, frame=arm.frames[3], reference=arm.frames[2], ...)``:
    error (in {2}) ``e_R = [t*_23 - t_23; orientation_error(R_23, R*_23)]``;
    Jacobian the relative Jacobian J_R of eq. (2) (twist of {3} relative to
    {2}, in {2}); feed-forward the target's velocity ``[d/dt t*_23; w*_23]`` in {2}.

    Args:
        arm: The dual-arm model.
        target: T*_23, a ``pin.SE3`` (constant) or a trajectory, in frame {2}.
        gain: Gain provider (:class:`~pinodual.FixedGain`, :class:`~pinodual.NIPID` ...).
        mode: ``"pose"`` (6 rows), ``"position"`` (3) or ``"orientation"`` (3).
        error: ``"paper"`` (eq. 10) or ``"log"`` (see :class:`FrameTask`).
        name: Name in results (default ``"R"``).
        weight: Weight inside the task's priority level.

    The options used to be positional too, in the order ``mode, name, error,
    weight``: such calls still bind as they did, with a DeprecationWarning.
    """

    @keyword_options("mode", "name", "error", "weight")
    def __init__(
        self, arm: DualArm, target: TargetLike, gain: GainProvider, *, mode: Mode = "pose",
        error: ErrorType = "paper", name: str | None = None, weight: float = 1.0,
    ) -> None:
        super().__init__(arm, arm.frames[3], target, gain, reference=arm.frames[2], mode=mode,
                         error=error, name="R" if name is None else name, weight=weight)
