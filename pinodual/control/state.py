"""The kinematic state of one control step: placements and Jacobians of named frames at q.

A :class:`KinematicState` is computed from a configuration ``q`` in one
Pinocchio pass (``computeJointJacobians``, then one ``updateFramePlacement``
and ``getFrameJacobian`` per frame asked for) and then handed to every task of
the step, so that all tasks read the same numbers and nothing is recomputed.
It owns its Pinocchio ``Data``: whatever a user does to another ``Data`` of the
same model (``arm.data`` included) cannot change it.

Conventions (docs/conventions.md): ``H_wf`` is the 4x4 homogeneous placement
of frame f in the world (``T_wf``; a point with coordinates ``p_f`` in f has
coordinates ``H_wf @ [p_f; 1]`` in the world). ``J_f`` is Pinocchio's
``LOCAL_WORLD_ALIGNED`` frame Jacobian, 6 x nv: ``J_f @ qdot = [v; w]``, the
linear velocity of f's origin and the angular velocity of f, both in world
axes [m/s, rad/s].

The state is explicit: it changes only when :meth:`KinematicState.update` is
called with a new q, and its arrays are read-only views. An update replaces the
per-frame placement and Jacobian arrays instead of writing into them, so one
read before an update keeps its values; ``q`` is refreshed in place.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.control._kernels import copy_finite
from pinodual.exceptions import DimensionError, FrameNotFound

__all__ = ["KinematicState"]


def _read_only(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    view = arr.view()
    view.setflags(write=False)
    return view


class KinematicState:
    """Placements and ``LOCAL_WORLD_ALIGNED`` Jacobians of chosen frames at one q.

    Args:
        model: The Pinocchio model.
        frames: Names of the frames to compute (order kept, duplicates dropped).
        q: Configuration to compute at [rad]; ``None`` leaves the state at the
            model's neutral configuration until :meth:`update` is called.

    Attributes:
        model: The Pinocchio model (not copied; do not modify it).
        frames: The frame names, in the order of :attr:`H` and :attr:`J`.
        q: The configuration of the state, shape (nq,) [rad] (a read-only view that
            :meth:`update` refreshes in place; copy it to keep it).

    Raises:
        FrameNotFound: A frame is not in the model.

    """

    def __init__(
        self, model: pin.Model, frames: Iterable[str], q: NDArray[np.float64] | None = None
    ) -> None:
        if isinstance(frames, str):
            frames = [frames]
        names = list(dict.fromkeys(str(f) for f in frames))
        existing = [f.name for f in model.frames]
        ids = []
        for name in names:
            if not model.existFrame(name):
                raise FrameNotFound(name, existing)
            ids.append(model.getFrameId(name))
        self.model = model
        self.frames: tuple[str, ...] = tuple(names)
        self._index = {name: i for i, name in enumerate(names)}
        self._data = model.createData()
        self._fids = ids
        # Frames whose every ancestor joint is the universe never move: compute them once.
        self._moving = [self._moves(fid) for fid in ids]
        self._q = np.array(pin.neutral(model), dtype=float)
        self.q = self._q.view()
        self.q.setflags(write=False)
        pin.framesForwardKinematics(model, self._data, self._q)
        # One array per frame, replaced (never written into) at every update; the
        # accessors hand out read-only views of them.
        self._Hs: list[NDArray[np.float64]] = [self._data.oMf[fid].homogeneous for fid in ids]
        self._Js: list[NDArray[np.float64]] = [np.zeros((6, model.nv)) for _ in ids]
        self._update_moving = [(i, fid) for i, fid in enumerate(ids) if self._moving[i]]
        self.update(self._q if q is None else q)

    def _moves(self, fid: int) -> bool:
        joint = self.model.frames[fid].parentJoint
        return bool(joint != 0)

    def update(self, q: NDArray[np.float64]) -> KinematicState:
        """Recompute every placement and Jacobian at ``q`` [rad]; returns ``self``.

        Raises:
            DimensionError: q has the wrong shape or is not finite.

        """
        if type(q) is np.ndarray and q.dtype == np.float64:
            qa = q
        else:
            try:
                qa = np.asarray(q, dtype=float)
            except (TypeError, ValueError):
                raise DimensionError(f"q must be {self._q.shape[0]} numbers, got "
                                     f"{type(q).__name__}") from None
        if qa.shape != self._q.shape:
            raise DimensionError(f"q must have shape {self._q.shape}, got {qa.shape}")
        if not copy_finite(qa, self._q):
            raise DimensionError("q must be finite")
        if not self._update_moving:
            return self
        model, data = self.model, self._data
        pin.computeJointJacobians(model, data, self._q)
        Hs, Js, lwa = self._Hs, self._Js, pin.LOCAL_WORLD_ALIGNED
        for i, fid in self._update_moving:
            Hs[i] = pin.updateFramePlacement(model, data, fid).homogeneous
            Js[i] = pin.getFrameJacobian(model, data, fid, lwa)
        return self

    @property
    def H(self) -> NDArray[np.float64]:
        """World placements H_wf of :attr:`frames`, shape (k, 4, 4) (a new array)."""
        return np.array(self._Hs).reshape(len(self._Hs), 4, 4)

    @property
    def J(self) -> NDArray[np.float64]:
        """``LOCAL_WORLD_ALIGNED`` Jacobians of :attr:`frames`, shape (k, 6, nv) (a new array)."""
        return np.array(self._Js).reshape(len(self._Js), 6, self.model.nv)

    def index(self, frame: str) -> int:
        """Position of ``frame`` in :attr:`frames` (and in :attr:`H`, :attr:`J`).

        Raises:
            FrameNotFound: The state does not hold this frame.

        """
        try:
            return self._index[frame]
        except KeyError:
            raise FrameNotFound(frame, self.frames) from None

    def homogeneous(self, frame: str) -> NDArray[np.float64]:
        """H_wf of ``frame``, 4x4 (read-only; the next update replaces it, never changes it)."""
        return _read_only(self._Hs[self.index(frame)])

    def placement(self, frame: str) -> pin.SE3:
        """T_wf of ``frame`` as a new ``pin.SE3``."""
        return pin.SE3(np.array(self._Hs[self.index(frame)]))

    def jacobian(self, frame: str) -> NDArray[np.float64]:
        """J_f, 6 x nv, [v; w] in world axes (read-only; the next update replaces it)."""
        return _read_only(self._Js[self.index(frame)])

    def moves(self, frame: str) -> bool:
        """False when ``frame`` is fixed to the world (its Jacobian is zero at every q)."""
        return self._moving[self.index(frame)]

    def __repr__(self) -> str:
        return f"KinematicState(frames={list(self.frames)})"
