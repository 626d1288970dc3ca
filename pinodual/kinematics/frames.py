"""The pose of any frame in any other, and its Jacobian, from one kinematic state.

Notation (docs/conventions.md): f is ``frame``, r is ``reference`` (the world
when ``None``), ``T_rf = (R_rf, t_rf)`` the pose of f in r [m]. From the world
``LOCAL_WORLD_ALIGNED`` Jacobians J_f, J_r of the state (``J qdot = [v; w]``,
world axes), the relative Jacobian ``J_rf`` (6 x nv) maps qdot to
``[d/dt t_rf; w_rf]``, the rate of f's origin and the angular velocity of f
relative to r, both in r axes [m/s, rad/s]::

    J_rf = blkdiag(R_rw, R_rw) (J_f - J_r) + [[S(t_rf) R_rw J_r,w]; [0]]

which is the paper's eq. (2) ``[-psi_23 Omega_21 J_A, Omega_24 J_B]`` for
f = {3}, r = {2}, and ``[J_A, 0]`` for f = {2}, r = {1}. It holds for any two
frames of the model, including two frames of one chain. The Jacobian is formed by
the compiled :func:`~pinodual.kinematics.kernels.frame_terms`, the same kernel the
pose tasks of :mod:`pinodual.control` use.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._validate import require_type
from pinodual.kinematics.kernels import frame_terms
from pinodual.kinematics.state import KinematicState

__all__ = ["frame_pose", "frame_relative_jacobian"]

_EYE4 = np.eye(4)
_EYE4.setflags(write=False)


def frame_pose(state: KinematicState, frame: str, reference: str | None = None) -> pin.SE3:
    """T_rf: the pose of ``frame`` in ``reference`` (the world when ``None``) at the state [m].

    Raises:
        ArgumentTypeError: ``state`` is not a :class:`KinematicState`.
        FrameNotFound: The state does not hold a frame.

    """
    require_type(state, "state", KinematicState, "a KinematicState")
    H_f = state.homogeneous(frame)
    if reference is None:
        return pin.SE3(np.array(H_f))
    return pin.SE3(np.array(state.homogeneous(reference))).actInv(pin.SE3(np.array(H_f)))


def frame_relative_jacobian(
    state: KinematicState, frame: str, reference: str | None = None
) -> NDArray[np.float64]:
    """J_rf (6 x nv): qdot -> [d/dt t_rf; w_rf] in r axes (the module docstring's formula).

    Raises:
        ArgumentTypeError: ``state`` is not a :class:`KinematicState`.
        FrameNotFound: The state does not hold a frame.

    """
    require_type(state, "state", KinematicState, "a KinematicState")
    nv = state.model.nv
    if reference is None:
        H_r, J_r, moves = _EYE4, np.zeros((6, nv)), False
    else:
        H_r, J_r, moves = (state.homogeneous(reference), state.jacobian(reference),
                           state.moves(reference))
    J = np.empty((6, nv))
    frame_terms(H_r, state.homogeneous(frame), J_r, state.jacobian(frame), moves, _EYE4,
                np.zeros(6), 0, 6,
                np.empty(6), J, np.empty(6), np.eye(4))
    return J
