"""A minimum distance between the two arms, from Pinocchio's collision support (coal).

The geometry is the model's URDF collision geometry (``<collision>``); a model
without any (the generated DH models, whose links are spheres and cylinders
given as ``<visual>``) uses its visual geometry, which is made of these simple
shapes. Models merged by :meth:`DualArm.from_arms` rebuild each arm's geometry
from its URDF file with the same locked joints and placement.

Pairs: every geometry object moved by one of arm A's joints against every
object moved by one of arm B's joints (objects fixed to the world, such as
bases, pedestals and torsos, are in no pair); or the pairs given by name.

For pair (a, b) at distance d [m] with witness points p_a, p_b (world
coordinates [m]) and unit normal n = (p_b - p_a) / d, the distance changes at
``d_dot = n^T (J_pb - J_pa) qdot`` where ``J_p = J_v - [p - o]_x J_w`` is the
linear Jacobian of the point p attached to its object's parent joint (origin o;
``J_v``, ``J_w`` the joint's ``LOCAL_WORLD_ALIGNED`` Jacobian rows). While
d < d_i (influence distance) the pair gets the velocity damper row of
Faverjon and Tournassoud (ICRA 1987; Kanoun, Lamiraux, Wieber, T-RO 2011)::

    n^T (J_pb - J_pa) qdot >= -xi (d - d_s) / (d_i - d_s)        [m/s]

with d_s the minimum distance [m] and xi [m/s] the approach speed allowed at
d = d_i; the allowed approach speed falls linearly to 0 at d = d_s, so (to first
order, with xi dt < d_i - d_s) d never falls below d_s.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual._deprecation import deprecated, keyword_options
from pinodual._validate import finite_float, integer, shown
from pinodual.control.constraints.constraint import (
    Constraint,
    ConstraintRows,
    check_step,
    require_arm,
)
from pinodual.exceptions import ArgumentTypeError, ModelError, OptionError
from pinodual.kinematics.spatial import skew
from pinodual.kinematics.state import KinematicState
from pinodual.models.dual_arm import DualArm

__all__ = ["GJK_TOLERANCE", "ArmDistance", "collision_model"]

GJK_TOLERANCE = 1e-10
"""Tolerance of coal's GJK distance iterations [m] (coal's default, 1e-6, leaves noise of
that size in the distances and witness points, hence in the rows' bounds)."""


def collision_model(arm: DualArm) -> pin.GeometryModel:
    """The geometry :class:`ArmDistance` measures on (see the module docstring).

    Built by :func:`pinodual.models.geometry.build_geometry` (``kind="collision"``),
    the builder the viewer uses for the visual geometry.

    Raises:
        ModelError: The model has neither URDF text nor arm parts, a mesh is
            missing or outside the URDF's folder and the package folders, or the
            geometry cannot be built.

    """
    from pinodual.models.geometry import build_geometry

    return build_geometry(require_arm(arm), "collision")


class ArmDistance(Constraint):
    """Keep arm A's and arm B's links at least ``min_distance`` apart.

    Args:
        arm: The robot.
        min_distance: d_s [m], >= 0.
        influence_distance: d_i [m], > d_s: pairs closer than this get a row.
        rate: xi [m/s], > 0: the approach speed allowed at d = d_i (the keyword
            used to be ``gain=``, which still works with a DeprecationWarning).
        pairs: Pairs of geometry object names (arm A's, arm B's), a list or tuple
            of distinct pairs of exactly two names each; default every A object
            against every B object.
        geometry: The geometry model to use (of ``arm.model``); default
            :func:`collision_model`.
        name: Name in the stack.

    The options are keyword-only; the former positional calls (``min_distance,
    influence_distance, gain, pairs, geometry, name``) still bind as they did,
    with a DeprecationWarning.

    Attributes:
        geometry: The Pinocchio geometry model (a copy, with exactly :attr:`pairs`).
        pairs: The (A object, B object) names of the collision pairs.
        min_distance, influence_distance: d_s and d_i [m].
        rate: xi [m/s] (``gain`` is its deprecated name).

    Raises:
        ArgumentTypeError: ``arm`` is not a :class:`DualArm`, ``geometry`` not a
            ``pinocchio.GeometryModel``, ``pairs`` not a list or tuple (a ``set``
            is refused: its order is not fixed), or a pair not two names (str).
        OptionError: Bad distances or rate, an unknown object name, a pair not
            of one A and one B object, a pair given twice, or no pair at all.
        ModelError: The geometry cannot be built, or ``geometry`` is of another
            model (an object on a joint the model does not have).

    """

    unit = "m"

    @keyword_options("min_distance", "influence_distance", "gain", "pairs", "geometry", "name",
                     renamed={"gain": "rate"})
    def __init__(self, arm: DualArm, *, min_distance: float = 0.05,
                 influence_distance: float = 0.2, rate: float = 0.5,
                 pairs: Sequence[tuple[str, str]] | None = None,
                 geometry: pin.GeometryModel | None = None,
                 name: str = "arm-distance") -> None:
        self.arm = require_arm(arm)
        self.name = str(name)
        self.min_distance = finite_float(min_distance, "min_distance", lo=0.0, unit="m")
        self.influence_distance = finite_float(influence_distance, "influence_distance",
                                               lo=self.min_distance, lo_open=True, unit="m")
        self.rate = finite_float(rate, "rate", lo=0.0, lo_open=True, unit="m/s")
        model = arm.model
        if geometry is not None and not isinstance(geometry, pin.GeometryModel):
            raise ArgumentTypeError(f"geometry must be a pinocchio.GeometryModel or None, "
                                    f"got {type(geometry).__name__}")
        geom = collision_model(arm) if geometry is None else pin.GeometryModel(geometry)
        for obj in geom.geometryObjects:
            if not 0 <= int(obj.parentJoint) < model.njoints:
                raise ModelError(f"geometry: object {obj.name!r} is on joint "
                                 f"{int(obj.parentJoint)}, which the model does not have "
                                 "(a geometry of another model?)")
        a_v, b_v = set(int(i) for i in arm.a_idx), set(int(i) for i in arm.b_idx)

        def side(obj: pin.GeometryObject) -> str:
            jid = int(obj.parentJoint)
            if jid == 0:
                return ""
            iv = int(model.joints[jid].idx_v)
            # an object is on the arm of its parent joint, or of the closest arm joint above
            while jid != 0:
                iv = int(model.joints[jid].idx_v)
                if iv in a_v:
                    return "A"
                if iv in b_v:
                    return "B"
                jid = int(model.parents[jid])
            return ""

        sides = {obj.name: side(obj) for obj in geom.geometryObjects}
        if pairs is None:
            a_objs = [n for n, s in sides.items() if s == "A"]
            b_objs = [n for n, s in sides.items() if s == "B"]
            chosen = [(a, b) for a in a_objs for b in b_objs]
        else:
            if not isinstance(pairs, (list, tuple)):
                raise ArgumentTypeError(f"pairs must be a list or tuple of (A object, B object) "
                                        f"name pairs, got {type(pairs).__name__}")
            chosen = []
            for k, pair in enumerate(pairs):
                if not isinstance(pair, (list, tuple)) or len(pair) != 2 or not all(
                        isinstance(nm, str) for nm in pair):
                    raise ArgumentTypeError(f"pairs[{k}] must be exactly two geometry object "
                                            f"names (str), got {shown(pair)}")
                a, b = str(pair[0]), str(pair[1])
                if (a, b) in chosen:
                    raise OptionError(f"pairs[{k}]: the pair ({a!r}, {b!r}) is given twice")
                for nm, want in ((a, "A"), (b, "B")):
                    if nm not in sides:
                        raise OptionError(f"pairs[{k}]: no geometry object {nm!r}; objects: "
                                          f"{', '.join(sides)}")
                    if sides[nm] != want:
                        raise OptionError(f"pairs[{k}]: {nm!r} is not moved by arm {want}")
                chosen.append((a, b))
        if not chosen:
            raise OptionError("no collision pair between arm A's and arm B's geometry")
        geom.removeAllCollisionPairs()  # exactly the pairs chosen, in their order
        for a, b in chosen:
            geom.addCollisionPair(pin.CollisionPair(geom.getGeometryId(a),
                                                    geom.getGeometryId(b)))
        self.geometry = geom
        self.pairs: tuple[tuple[str, str], ...] = tuple(chosen)
        self._data = model.createData()
        self._gdata = pin.GeometryData(geom)
        for request in self._gdata.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE
        self._ids = [(int(geom.getGeometryId(a)), int(geom.getGeometryId(b))) for a, b in chosen]
        self._ids_a = np.array([a for a, _ in self._ids], dtype=int)
        self._ids_b = np.array([b for _, b in self._ids], dtype=int)
        self._centres: list[NDArray[np.float64]] = []
        radii = []
        for obj in geom.geometryObjects:  # bounding sphere of each object's local box
            obj.geometry.computeLocalAABB()
            self._centres.append(np.array(obj.geometry.aabb_center, dtype=float))
            radii.append(float(obj.geometry.aabb_radius))
        self._radii = np.array(radii)
        self._joints = [(int(geom.geometryObjects[geom.getGeometryId(a)].parentJoint),
                         int(geom.geometryObjects[geom.getGeometryId(b)].parentJoint))
                        for a, b in chosen]

    @property
    def gain(self) -> float:
        """Deprecated name of :attr:`rate`."""
        deprecated("ArmDistance.gain is deprecated; use ArmDistance.rate")
        return self.rate

    def distances(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance of every pair at q [m] (negative: penetration depth), shape (npairs,)."""
        pin.computeDistances(self.arm.model, self._data, self.geometry, self._gdata,
                             self.arm.check_q(q))
        return np.array([r.min_distance for r in self._gdata.distanceResults])

    def witnesses(self, q: NDArray[np.float64], pairs: Sequence[int] | None = None
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                             NDArray[np.float64]]:
        """Per pair at q: distances, witness points and the rows of d_dot.

        Args:
            q: Configuration [rad].
            pairs: Indices into :attr:`pairs` to compute (default: all).

        Returns:
            d [m] (k,); p_a, p_b [m] (k, 3) in world coordinates; the rows
            ``n^T (J_pb - J_pa)`` (k, nv), d_dot = rows @ qdot [m/s].
        """
        model, data, geom, gdata = self.arm.model, self._data, self.geometry, self._gdata
        q = self.arm.check_q(q)
        chosen = range(len(self.pairs)) if pairs is None else self._pair_indices(pairs)
        pin.computeJointJacobians(model, data, q)  # also the joint placements
        pin.updateGeometryPlacements(model, data, geom, gdata)
        n_p = len(chosen)
        d = np.empty(n_p)
        pa = np.empty((n_p, 3))
        pb = np.empty((n_p, 3))
        rows = np.empty((n_p, model.nv))
        lwa = pin.LOCAL_WORLD_ALIGNED
        for i, k in enumerate(chosen):
            res = pin.computeDistance(geom, gdata, k)
            ja, jb = self._joints[k]
            d[i] = res.min_distance
            pa[i] = res.getNearestPoint1()
            pb[i] = res.getNearestPoint2()
            diff = pb[i] - pa[i]
            norm = float(np.linalg.norm(diff))
            if d[i] > 1e-9 and norm > 1e-12:
                nrm = diff / norm
            else:  # touching or penetrating: coal's normal points from object a to b
                nrm = np.asarray(res.normal, dtype=float)
            Jpa = self._point_jacobian(ja, pa[i], lwa)
            Jpb = self._point_jacobian(jb, pb[i], lwa)
            rows[i] = nrm @ (Jpb - Jpa)
        return d, pa, pb, rows

    def candidates(self, q: NDArray[np.float64]) -> list[int]:
        """Pairs that may be closer than the influence distance at q (indices into :attr:`pairs`).

        A pair is left out when the distance between the bounding spheres of its
        objects' local bounding boxes exceeds the influence distance: the objects
        are then at least that far apart, so the pair gets no row.
        """
        model, data, geom, gdata = self.arm.model, self._data, self.geometry, self._gdata
        pin.forwardKinematics(model, data, self.arm.check_q(q))
        pin.updateGeometryPlacements(model, data, geom, gdata)
        centres = np.array([gdata.oMg[i].act(c) for i, c in enumerate(self._centres)])
        ia, ib = self._ids_a, self._ids_b
        gaps = (np.linalg.norm(centres[ia] - centres[ib], axis=1)
                - self._radii[ia] - self._radii[ib])
        return [int(k) for k in np.flatnonzero(gaps < self.influence_distance)]

    def _pair_indices(self, pairs: Sequence[int]) -> list[int]:
        if isinstance(pairs, (str, bytes)) or not hasattr(pairs, "__iter__"):
            raise ArgumentTypeError(f"pairs must be indices into the constraint's pairs, "
                                    f"got {type(pairs).__name__}")
        n = len(self.pairs)
        out = [integer(k, f"pairs[{i}]", lo=0) for i, k in enumerate(pairs)]
        for i, k in enumerate(out):
            if k >= n:
                raise OptionError(f"pairs[{i}] = {k} is not a pair index (0..{n - 1})")
        return out

    def _point_jacobian(self, jid: int, p: NDArray[np.float64], frame: pin.ReferenceFrame
                        ) -> NDArray[np.float64]:
        J = pin.getJointJacobian(self.arm.model, self._data, jid, frame)
        o = self._data.oMi[jid].translation
        return np.asarray(J[:3] - skew(p - o) @ J[3:])

    def rows(self, state: KinematicState, dt: float) -> ConstraintRows:
        """One damper row per pair closer than the influence distance at ``state.q``."""
        check_step(self, state, dt)
        q = np.array(state.q)
        d, _, _, rows = self.witnesses(q, self.candidates(q))
        near = d < self.influence_distance
        ds, di = self.min_distance, self.influence_distance
        lower = -self.rate * (d[near] - ds) / (di - ds)
        return ConstraintRows(rows[near], lower, np.full(int(near.sum()), np.inf))

    def margin(self, q: NDArray[np.float64], qdot: NDArray[np.float64]) -> float:
        """Smallest pair distance minus ``min_distance`` [m] (< 0: closer than allowed)."""
        return float(np.min(self.distances(q)) - self.min_distance)
