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
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.control._kernels import all_finite
from pinodual.exceptions import DimensionError, ModelError
from pinodual.io import read_input_file
from pinodual.models.dh import DHTable, baxter_table
from pinodual.models.loading import MAX_URDF_BYTES, frame_id, load_model_from_string
from pinodual.models.urdf import PAPER_B_OFFSET, dual_arm_urdf

__all__ = ["BAXTER_Q0_ARM", "FRAMES", "DualArm", "skew"]

FRAMES = {1: "a_base", 2: "a_ee", 3: "b_ee", 4: "b_base"}
"""The paper's frame numbers and the model frame names they map to."""

BAXTER_Q0_ARM = (0.0, 0.6, 0.0, 1.2, 0.0, 0.9, 0.0)
"""Start joint angles of each Baxter arm [rad] (Table 1 coordinates).

Elbow and wrist bent (theta_4 = 1.2 rad, theta_6 = 0.9 rad) so neither the
stretched-elbow nor the aligned-wrist singularity is near, inside the real
arm's limits; see docs/reproduction.md for how it was chosen.
"""


def skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 3x3 matrix S(v) with S(v) x = v x x."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class DualArm:
    """Two arms in one Pinocchio model, with frames {1}..{4}.

    Holds the immutable Pinocchio ``model`` and a scratch ``data``; every
    method takes the configuration ``q`` (shape (nq,), [rad]) and recomputes the
    kinematics only when ``q`` changed since the last call.

    Attributes:
        model: The Pinocchio model.
        data: Pinocchio data used by this object's computations.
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
        self.a_idx = np.array(a_idx, dtype=int)
        self.b_idx = np.array(b_idx, dtype=int)
        self._fid = {k: frame_id(model, n) for k, n in FRAMES.items()}
        if q0 is None:
            self.q0 = pin.neutral(model)
        else:
            self.q0 = self.check_q(np.asarray(q0, dtype=float))
        self.q0.setflags(write=False)
        self._qshape = (model.nq,)
        self._qkey = b""
        # World quantities refreshed by forward(); constant for bases fixed to the world.
        self.H_w1 = np.eye(4)
        self.H_w2 = np.eye(4)
        self.H_w3 = np.eye(4)
        self.H_w4 = np.eye(4)
        self.J2 = np.zeros((6, model.nv))
        self.J3 = np.zeros((6, model.nv))
        self._moving_bases = any(
            model.frames[self._fid[k]].parentJoint != 0 for k in (1, 4)
        )
        self._read_bases()

    # -- construction ----------------------------------------------------
    @classmethod
    def baxter(
        cls,
        offset: Sequence[float] = PAPER_B_OFFSET,
        rpy: Sequence[float] = (0.0, 0.0, 0.0),
        a_offset: Sequence[float] = (0.0, 0.0, 0.0),
        a_rpy: Sequence[float] = (0.0, 0.0, 0.0),
        table: DHTable | None = None,
    ) -> DualArm:
        """The paper's dual Baxter, built by the generator (same placements as the CLI).

        Args:
            offset: Arm B's base position in the world [m].
            rpy: Arm B's base roll-pitch-yaw in the world [rad].
            a_offset: Arm A's base position in the world [m].
            a_rpy: Arm A's base roll-pitch-yaw in the world [rad].
            table: DH table of both arms (default: Table 1 with Baxter's limits).

        """
        t = table if table is not None else baxter_table()
        text = dual_arm_urdf(t, offset=offset, rpy=rpy, a_offset=a_offset, a_rpy=a_rpy)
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
        try:
            text = read_input_file(path, MAX_URDF_BYTES)
        except OSError as exc:
            raise ModelError(f"{path}: {exc.strerror}") from None
        return cls(load_model_from_string(text, source=str(path)), q0=q0, urdf=text)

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
        qa = np.asarray(q, dtype=float)
        if qa.shape != (self.model.nq,):
            raise DimensionError(f"q must have shape ({self.model.nq},), got {qa.shape}")
        if not np.all(np.isfinite(qa)):
            raise DimensionError("q must be finite")
        return qa

    def _read_bases(self) -> None:
        if self._moving_bases:
            pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        else:
            pin.updateFramePlacements(self.model, self.data)
        self.H_w1 = np.array(self.data.oMf[self._fid[1]].homogeneous)
        self.H_w4 = np.array(self.data.oMf[self._fid[4]].homogeneous)

    def forward(self, q: NDArray[np.float64]) -> None:
        """Run forward kinematics and joint Jacobians at ``q`` (cached until q changes).

        Afterwards the world placements ``H_w1`` .. ``H_w4`` (4x4) of frames
        {1}..{4} and the ``LOCAL_WORLD_ALIGNED`` Jacobians ``J2`` (of {2}) and
        ``J3`` (of {3}), 6 x nv, [v; w] in world axes at the frame origins, hold
        the values at q (read them, do not write them).

        Raises:
            DimensionError: q has the wrong shape or is not finite.

        """
        if type(q) is np.ndarray and q.dtype == np.float64:
            key = q.tobytes()
            if key == self._qkey:
                return
            if q.shape != self._qshape or not all_finite(q):
                self.check_q(q)
            qa = q
        else:
            qa = self.check_q(q)
            key = qa.tobytes()
        model, data = self.model, self.data
        fid = self._fid
        pin.computeJointJacobians(model, data, qa)
        self.H_w2 = pin.updateFramePlacement(model, data, fid[2]).homogeneous
        self.H_w3 = pin.updateFramePlacement(model, data, fid[3]).homogeneous
        self.J2 = pin.getFrameJacobian(model, data, fid[2], pin.LOCAL_WORLD_ALIGNED)
        self.J3 = pin.getFrameJacobian(model, data, fid[3], pin.LOCAL_WORLD_ALIGNED)
        if self._moving_bases:
            self.H_w1 = pin.updateFramePlacement(model, data, fid[1]).homogeneous
            self.H_w4 = pin.updateFramePlacement(model, data, fid[4]).homogeneous
        self._qkey = key

    def placement(self, q: NDArray[np.float64], frame: str | int) -> pin.SE3:
        """World placement of ``frame`` (a name, or a paper frame number 1..4)."""
        self.forward(q)
        if isinstance(frame, int) and not isinstance(frame, bool):
            if frame not in self._fid:
                raise ModelError(f"paper frame number must be 1, 2, 3 or 4, got {frame}")
            fid = self._fid[frame]
        else:
            fid = frame_id(self.model, str(frame))
        return pin.updateFramePlacement(self.model, self.data, fid).copy()

    def relative_placement(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_23: frame {3} (``b_ee``) in frame {2} (``a_ee``)."""
        self.forward(q)
        return pin.SE3(self.H_w2).actInv(pin.SE3(self.H_w3))

    def absolute_placement(self, q: NDArray[np.float64]) -> pin.SE3:
        """T_12: frame {2} (``a_ee``) in frame {1} (``a_base``)."""
        self.forward(q)
        return pin.SE3(self.H_w1).actInv(pin.SE3(self.H_w2))

    # -- Jacobians ----------------------------------------------------------
    def _world_jacobian(self, k: int) -> NDArray[np.float64]:
        """6 x nv Jacobian of paper frame k at its origin, world axes (LOCAL_WORLD_ALIGNED)."""
        return self.J2 if k == 2 else self.J3

    def jacobian_a(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_A: 6 x nA Jacobian of arm A, twist [v; w] of {2}'s origin in {1} axes.

        ``v = d/dt t_12`` and ``w`` is the angular velocity of {2}, both
        expressed in frame {1}.
        """
        self.forward(q)
        R_1w = self.H_w1[:3, :3].T
        J = self._world_jacobian(2)[:, self.a_idx]
        return np.vstack((R_1w @ J[:3], R_1w @ J[3:]))

    def jacobian_b(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_B: 6 x nB Jacobian of arm B, twist [v; w] of {3}'s origin in {4} axes."""
        self.forward(q)
        R_4w = self.H_w4[:3, :3].T
        J = self._world_jacobian(3)[:, self.b_idx]
        return np.vstack((R_4w @ J[:3], R_4w @ J[3:]))

    def relative_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_R of eqs. (2)-(3): 6 x nv, [-psi_23 Omega_21 J_A, Omega_24 J_B].

        ``J_R @ qdot`` is the twist of frame {3} relative to frame {2},
        expressed in frame {2}: linear part ``d/dt t_23``, angular part ``w``
        with ``d/dt R_23 = S(w) R_23``. ``J_A`` is expressed in {1}, ``J_B`` in
        {4}; ``psi_23 = [[I, -S(t_23)], [0, I]]`` with ``t_23`` in {2};
        ``Omega_ij = blkdiag(R_ij, R_ij)``. R_21 and R_24 come from the actual
        base placements, so rotated bases are handled.
        """
        self.forward(q)
        R_w1, R_w2, R_w4 = (H[:3, :3] for H in (self.H_w1, self.H_w2, self.H_w4))
        R_2w = R_w2.T
        R_21 = R_2w @ R_w1
        R_24 = R_2w @ R_w4
        t_23 = R_2w @ (self.H_w3[:3, 3] - self.H_w2[:3, 3])
        JA = self.jacobian_a(q)
        JB = self.jacobian_b(q)
        psi_Omega_21 = np.zeros((6, 6))
        psi_Omega_21[:3, :3] = R_21
        psi_Omega_21[:3, 3:] = -skew(t_23) @ R_21
        psi_Omega_21[3:, 3:] = R_21
        Omega_24 = np.zeros((6, 6))
        Omega_24[:3, :3] = R_24
        Omega_24[3:, 3:] = R_24
        JR = np.zeros((6, self.nv))
        JR[:, self.a_idx] = -psi_Omega_21 @ JA
        JR[:, self.b_idx] = Omega_24 @ JB
        return JR

    def absolute_jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """J_k = [J_A, 0]: 6 x nv, twist of {2} in {1} axes (the secondary task's Jacobian)."""
        J = np.zeros((6, self.nv))
        J[:, self.a_idx] = self.jacobian_a(q)
        return J
