"""The kinematics layer: one configuration's frame placements and Jacobians, and their algebra.

- :mod:`pinodual.kinematics.state`: :class:`~pinodual.kinematics.state.KinematicState`,
  the placements and ``LOCAL_WORLD_ALIGNED`` Jacobians of named frames at one q;
- :mod:`pinodual.kinematics.frames`: the pose of any frame in any other and its
  Jacobian (the paper's eq. 2 for the relative task);
- :mod:`pinodual.kinematics.spatial`: skew matrices and twist changes;
- :mod:`pinodual.kinematics.kernels`: their compiled (numba) kernels.

It depends on Pinocchio, numpy and numba, and of pinodual only on
:mod:`pinodual.exceptions` and :mod:`pinodual._validate`: :mod:`pinodual.models`
and :mod:`pinodual.control` build on it (``tests/test_architecture.py`` checks that).
Nothing is imported with the package, so importing one module does not load the
others; :class:`KinematicState`, :class:`StateBuffers`, :func:`frame_pose` and
:func:`frame_relative_jacobian` are loaded from here on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pinodual._lazy import lazy_namespace

_EXPORTS = {
    "KinematicState": "pinodual.kinematics.state",
    "StateBuffers": "pinodual.kinematics.state",
    "frame_pose": "pinodual.kinematics.frames",
    "frame_relative_jacobian": "pinodual.kinematics.frames",
}

__all__ = [
    "KinematicState",
    "StateBuffers",
    "frame_pose",
    "frame_relative_jacobian",
]


__getattr__, __dir__ = lazy_namespace(__name__, _EXPORTS)


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from pinodual.kinematics.frames import frame_pose, frame_relative_jacobian
    from pinodual.kinematics.state import KinematicState, StateBuffers
