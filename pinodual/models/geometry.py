"""Geometry of a model merged by :meth:`DualArm.from_arms`, rebuilt arm by arm.

A merged model has no URDF text of its own. Its visual or collision geometry is
rebuilt the way the model was: each arm's URDF is loaded again, its geometry built
by the caller's ``build`` (which checks the meshes), reduced with the same locked
joints, renamed with the arm's prefix and appended at the same placement [m, rad]
in the world frame, so every geometry object's parent joint and frame are those
of ``arm.model``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pinocchio as pin

from pinodual.exceptions import PinodualError

if TYPE_CHECKING:
    from pinodual.models.dual_arm import DualArm

__all__ = ["merged_geometry"]

BuildGeometry = Callable[[pin.Model, bytes, Path], pin.GeometryModel]
"""``build(model, urdf_text, urdf_path)``: one arm's geometry on its own model."""


def merged_geometry(arm: DualArm, build: BuildGeometry, error: type[PinodualError],
                    kind: str) -> pin.GeometryModel:
    """The ``kind`` (``"visual"``, ``"collision"``) geometry of a merged model.

    Args:
        arm: A model built by :meth:`DualArm.from_arms` (``arm.parts`` not empty).
        build: Builds one arm's geometry from its model, URDF text and path.
        error: The exception raised when the rebuilt joints differ from the model's.
        kind: What the geometry is, for the message.

    Raises:
        PinodualError: Of class ``error``, when the arms' rebuilt joints are not
            the model's (or whatever ``build`` raises).

    """
    from pinodual.models.dual_arm import _prefixed
    from pinodual.models.loading import load_urdf_file

    model = pin.Model()
    geometry = pin.GeometryModel()
    for part in arm.parts:
        single, raw = load_urdf_file(part.urdf_path, allow_mimic=True,
                                     extra_packages=arm.package_dirs)
        geom = build(single, raw, Path(part.urdf_path))
        if part.locked_ids:
            single, geom = pin.buildReducedModel(single, geom, list(part.locked_ids),
                                                 part.q_ref)
        for obj in geom.geometryObjects:
            obj.name = part.prefix + obj.name
        model, geometry = pin.appendModel(model, _prefixed(single, part.prefix), geometry,
                                          geom, 0, part.placement)
    if list(model.names) != list(arm.model.names):
        raise error(f"the arms' {kind} geometry does not match the model's joints")
    return geometry
