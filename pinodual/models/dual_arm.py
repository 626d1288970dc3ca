"""The dual-arm model: frames {1}..{4}, placements, arm and relative Jacobians.

Frames (the paper's Fig. 1), each a frame of the Pinocchio model:

=====  ==========  ==========================================
frame  name        what
=====  ==========  ==========================================
{1}    ``a_base``  base of arm A (DH frame 0 of arm A)
{2}    ``a_ee``    end effector of arm A (DH frame 7 of arm A)
{3}    ``b_ee``    end effector of arm B
{4}    ``b_base``  base of arm B
=====  ==========  ==========================================

``T_ij`` is the pose of frame {j} in frame {i} (a point ``p_j`` in {j} has
coordinates ``T_ij p_j`` in {i}); ``R_ij`` and ``t_ij`` are its rotation and
translation. Twists are ordered [v; w] (linear, then angular), as in Pinocchio.

Every method computes from its own ``q`` argument, on a Pinocchio ``Data`` of
its own: nothing is cached between calls, and what a user does to
``arm.data`` (which is there for other libraries) cannot change a result.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.control.state import KinematicState
from pinodual.control.tasks.frame import frame_pose, frame_relative_jacobian
from pinodual.exceptions import DimensionError, ModelError
from pinodual.models.dh import DHTable
from pinodual.models.loading import frame_id, load_model_from_string, load_urdf_file

__all__ = ["BAXTER_Q0_ARM", "FRAMES", "DualArm"]

FRAMES = {1: "a_base", 2: "a_ee", 3: "b_ee", 4: "b_base"}
"""The paper's frame numbers and the model frame names they map to."""

BAXTER_Q0_ARM = (0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0)
"""Start joint angles of each Baxter arm [rad] (Table 1 coordinates).

Elbow and wrist bent (theta_4 = 1.2 rad, theta_6 = 0.9 rad) so neither the
stretched-elbow nor the aligned-wrist singularity is near, inside the real
arm's limits; see docs/reproduction.md for how it was chosen.
"""


class DualArm:
    """Two arms in one Pinocchio model, with frames {1}..{4}.

    Holds the immutable Pinocchio ``model``; every method takes the
    configuration ``q`` (shape (nq,), [rad]) and computes from it.

    Attributes:
        model: The Pinocchio model.
        data: A Pinocchio data of the model for the user (to hand to other
            libraries); pinodual never reads it.
        frames: Paper frame number -> model frame name ({1}..{4}).
        q0: Start configuration of the experiments, shape (nq,) [rad].
        urdf: The URDF text the model was built from (for visual geometry), or None.
        a_idx: Velocity indices of arm A's joints (``a_*``), in order.
        b_idx: Velocity indices of arm B's joints (``b_*``), in order.

    """

    def __init__(
        self, model: pin.Model, q0: Sequence[float] | None = None, urdf: bytes | None = None
    ) -> None:
        """Wrap a Pinocchio model that has frames {1}..{4} and ``a_``/``b_`` joints.

        Raises:
            ModelError: A frame is missing, a joint is not one-dimensional, or
                arm A or arm B has no joints.
            DimensionError: ``q0`` has the wrong shape or is not finite.

        """
        missing = [n for n in FRAMES.values() if not model.existFrame(n)]
        if missing:
            have = ", ".join(f.name for f in model.frames)
            raise ModelError(
                f"the model lacks frame(s) {', '.join(missing)} "
                f"(needed as frames {{1}}..{{4}}); frames are: {have}"
            )
        a_idx, b_idx = [], []
        for j in range(1, model.njoints):
            joint = model.joints[j]
            name = model.names[j]
            if joint.nq != 1 or joint.nv != 1:
                raise ModelError(
                    f"joint '{name}' has nq={joint.nq}; only 1-DoF joints are supported"
                )
            if name.startswith("a_"):
                a_idx.append(joint.idx_v)
            elif name.startswith("b_"):
                b_idx.append(joint.idx_v)
        if not a_idx or not b_idx:
            raise ModelError("the model needs joints named a_* (arm A) and b_* (arm B)")
        self.model = model
        self.urdf = urdf
        self.data = model.createData()
        self.frames = dict(FRAMES)
        self.a_idx = np.array(a_idx, dtype=int)
        self.b_idx = np.array(b_idx, dtype=int)
        self._data = model.createData()
        if q0 is None:
            self.q0 = pin.neutral(model)
        else:
            self.q0 = self.check_q(np.asarray(q0, dtype=float))
        self.q0.setflags(write=False)

    # -- construction ----------------------------------------------------
    @classmethod
    def baxter(
        cls,
        offset: Sequence[float] | None = None,
        rpy: Sequence[float] = (0.0, 0.0, 0.0),
        a_offset: Sequence[float] = (0.0, 0.0, 0.0),
        a_rpy: Sequence[float] = (0.0, 0.0, 0.0),
        table: DHTable | None = None,
    ) -> DualArm:
        """The paper's dual Baxter, built by the generator (same placements as the CLI).

        Args:
            offset: Arm B's base position in the world [m] (default: 0.5 m along y,
                the CLI's default).
            rpy: Arm B's base roll-pitch-yaw in the world [rad].
            a_offset: Arm A's base position in the world [m].
            a_rpy: Arm A's base roll-pitch-yaw in the world [rad].
            table: DH table of both arms (default: Table 1 with Baxter's limits).

        """
        from pinodual.models.dh import baxter_table
        from pinodual.models.urdf import PAPER_B_OFFSET, dual_arm_urdf

        t = table if table is not None else baxter_table()
        text = dual_arm_urdf(t, offset=PAPER_B_OFFSET if offset is None else offset, rpy=rpy,
                             a_offset=a_offset, a_rpy=a_rpy)
        model = load_model_from_string(text, source="<generated dual_baxter>")
        q0 = None
        if t.n == 7 and table is None:
            q0 = list(BAXTER_Q0_ARM) * 2
        return cls(model, q0=q0, urdf=text)

    @classmethod
    def from_urdf(cls, path: str | Path, q0: Sequence[float] | None = None) -> DualArm:
        """Load any URDF with frames {1}..{4} and ``a_``/``b_`` joints.

        Raises:
            ModelError: The file cannot be loaded or lacks what is needed.

        """
        model, text = load_urdf_file(path)
        return cls(model, q0=q0, urdf=text)

    # -- basic queries ----------------------------------------------------
    @property
    def nq(self) -> int:
        """Number of configuration coordinates (14 for the dual Baxter)."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of velocity coordinates."""
        return int(self.model.nv)

    def check_q(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return ``q`` as a float array of shape (nq,), or raise DimensionError."""
        try:
            qa = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise DimensionError(f"q must be {self.model.nq} numbers, got {q!r}") from None
        if qa.shape != (self.model.nq,):
            raise DimensionError(f"q must have shape ({self.model.nq},), got {qa.shape}")
        if not np.all(np.isfinite(qa)):
            raise DimensionError("q must be finite")
        return qa

    def state(self, q: NDArray[np.float64], frames: Sequence[str] | None = None
              ) -> KinematicState:
        """A new :class:`KinematicState` at ``q`` of ``frames`` (default: {1}..{4}).

        Raises:
            DimensionError: Bad q.
            FrameNotFound: A frame is not in the model.

        """
        names = list(self.frames.values()) if frames is None else list(frames)
        return KinematicState(self.model, names, self.check_q(q))

    def _frame(self, frame: str | int) -> str:
        if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
            if int(frame) not in self.frames:
                raise ModelError(f"paper frame number must be 1, 2, 3 or 4, got {frame}")
            return self.frames[int(frame)]
        return str(frame)

    def placement(self, q: NDArray[np.float64], frame: str | int) -> pin.SE3:
        """World placement T_wf of ``frame`` (a name, or a paper frame number 1..4)."""
        fid = frame_id(self.model, self._frame(frame))
        pin.framesForwardKinematics(self.model, self._data, self.check_q(q))
        return self._data.oMf[fid].copy()

    def relative_placement(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_23: frame {3} (``b_ee``) in frame {2} (``a_ee``)."""
        return frame_pose(self.state(q), self.frames[3], self.frames[2])

    def absolute_placement(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_12: frame {2} (``a_ee``) in frame {1} (``a_base``)."""
        return frame_pose(self.state(q), self.frames[2], self.frames[1])

    # -- Jacobians ----------------------------------------------------------
    def jacobian_a(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_A: 6 x nA Jacobian of arm A, twist [v; w] of {2}'s origin in {1} axes.

        ``v = d/dt t_12`` and ``w`` is the angular velocity of {2}, both
        expressed in frame {1}.
        """
        return self.absolute_jacobian(q)[:, self.a_idx]

    def jacobian_b(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_B: 6 x nB Jacobian of arm B, twist [v; w] of {3}'s origin in {4} axes."""
        J = frame_relative_jacobian(self.state(q), self.frames[3], self.frames[4])
        return J[:, self.b_idx]

    def relative_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_R of eqs. (2)-(3): 6 x nv, [-psi_23 Omega_21 J_A, Omega_24 J_B].

        ``J_R @ qdot`` is the twist of frame {3} relative to frame {2},
        expressed in frame {2}: linear part ``d/dt t_23``, angular part ``w``
        with ``d/dt R_23 = S(w) R_23``. ``J_A`` is expressed in {1}, ``J_B`` in
        {4}; ``psi_23 = [[I, -S(t_23)], [0, I]]`` with ``t_23`` in {2};
        ``Omega_ij = blkdiag(R_ij, R_ij)``. Computed as the frame-pair Jacobian
        of :mod:`pinodual.control.tasks.frame` (f = {3}, r = {2}), which equals
        eq. (2) for bases fixed anywhere in the world (docs/conventions.md).
        """
        return frame_relative_jacobian(self.state(q), self.frames[3], self.frames[2])

    def absolute_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_k = [J_A, 0]: 6 x nv, twist of {2} in {1} axes (the secondary task's Jacobian)."""
        return frame_relative_jacobian(self.state(q), self.frames[2], self.frames[1])
