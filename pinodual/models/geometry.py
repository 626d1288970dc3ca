"""A model's visual or collision geometry, built from its URDF by one function.

:func:`build_geometry` serves the viewer (``kind="visual"``) and the distance
constraint (``kind="collision"``). Before Pinocchio sees the URDF, every mesh is
checked by :func:`pinodual.models.loading.urdf_with_checked_meshes` (inside the
URDF's folder or a package folder, symbolic links resolved, the file there) and
its filename replaced by the file it was checked as, so Pinocchio (and assimp)
open exactly those files.

A model merged by :meth:`DualArm.from_arms` has no URDF text of its own. Its
geometry is rebuilt the way the model was: each arm's URDF is loaded again, its
geometry built as above, reduced with the same locked joints, renamed with the
arm's prefix and appended at the same placement [m, rad] in the world frame, so
every geometry object's parent joint and frame are those of ``arm.model``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import pinocchio as pin

from pinodual.exceptions import ModelError, PinodualError

if TYPE_CHECKING:
    from pinodual.models.dual_arm import DualArm

__all__ = ["GeometryKind", "build_geometry"]

GeometryKind = Literal["visual", "collision"]
"""``"visual"``: the URDF's ``<visual>`` elements. ``"collision"``: its ``<collision>``
elements, or its ``<visual>`` ones when it has none (the generated DH models give
their spheres and cylinders as ``<visual>`` only)."""

CheckMeshes = Callable[[list[Path]], object]
"""``check(files)``: called with the checked mesh files of one URDF (each once, in the
order the URDF names them) before Pinocchio opens any of them."""


def build_geometry(arm: DualArm | pin.Model, kind: GeometryKind, *,
                   urdf: str | bytes | None = None,
                   urdf_path: str | Path | None = None,
                   check_meshes: CheckMeshes | None = None,
                   error: type[PinodualError] = ModelError) -> pin.GeometryModel:
    """The ``kind`` geometry of ``arm``, its objects on the joints of ``arm``'s model.

    Where the URDF comes from:

    - a :class:`DualArm` with URDF text (generated, or read by ``from_urdf``):
      that text (or ``urdf``), relative meshes looked up in the folder of
      ``urdf_path`` (default ``arm.urdf_path``), ``package://`` meshes in
      ``arm.package_dirs`` and then the package folders;
    - a :class:`DualArm` merged by ``from_arms`` (no text, ``arm.parts``): each
      arm's URDF file, rebuilt as the module docstring says (``urdf`` and
      ``urdf_path`` are not used);
    - a ``pinocchio.Model``: the URDF text ``urdf``, else the file ``urdf_path``.

    Args:
        arm: The model the geometry belongs to.
        kind: ``"visual"`` or ``"collision"`` (see :data:`GeometryKind`).
        urdf: The URDF text, instead of the model's own.
        urdf_path: The file the URDF was read from (its folder holds relative meshes).
        check_meshes: Called with each URDF's mesh files before Pinocchio opens them
            (the viewer reads every mesh first, so that a broken one is named).
        error: The class of the error raised when Pinocchio cannot build the
            geometry or a merged model's rebuilt joints differ from its own.

    Raises:
        ModelError: The URDF file cannot be read, is not a URDF, or a mesh is
            missing or outside the URDF's folder and the package folders.
        PinodualError: Of class ``error``: the model has no URDF text, no arm parts
            and no ``urdf_path``; Pinocchio refuses the geometry (``"<URDF>: the
            <kind> geometry: the URDF parser refused it: ..."``); or a merged
            model's rebuilt joints are not its own.

    """
    if isinstance(arm, pin.Model):
        if urdf is None:
            if urdf_path is None:
                raise error(f"a plain model needs its URDF text or file for its {kind} geometry")
            urdf = _read_urdf(urdf_path)
        return _from_text(arm, urdf, kind, urdf_path, (), check_meshes, error)
    text = arm.urdf if urdf is None else urdf
    if text is None:
        if not arm.parts:
            raise error(f"this model has no URDF text and no arm parts to take the {kind} "
                        "geometry from")
        return _merged(arm, kind, check_meshes, error)
    path = arm.urdf_path if urdf_path is None else urdf_path
    return _from_text(arm.model, text, kind, path, arm.package_dirs, check_meshes, error)


def _read_urdf(urdf_path: str | Path) -> bytes:
    """The bytes of URDF file ``urdf_path`` (at most MAX_URDF_BYTES)."""
    from pinodual.io import read_input_file
    from pinodual.models.loading import MAX_URDF_BYTES

    try:
        return read_input_file(urdf_path, MAX_URDF_BYTES)
    except OSError as exc:
        raise ModelError(f"{urdf_path}: {exc.strerror}") from None


def _from_text(model: pin.Model, text: str | bytes, kind: GeometryKind,
               urdf_path: str | Path | None, extra: Sequence[Path],
               check_meshes: CheckMeshes | None,
               error: type[PinodualError]) -> pin.GeometryModel:
    """The ``kind`` geometry of URDF text ``text`` on ``model``, every mesh checked first.

    Pinocchio is given no package folders: every mesh filename it reads is the
    absolute file the check resolved.
    """
    from pinodual.models.loading import urdf_with_checked_meshes
    from pinodual.models.native_stderr import parse_quietly

    source = str(urdf_path) if urdf_path is not None else "the model's URDF"
    xml, meshes = urdf_with_checked_meshes(text, source, urdf_path, extra)
    if check_meshes is not None:
        check_meshes(list(dict.fromkeys(meshes.values())))

    def build(geometry_type: pin.GeometryType) -> pin.GeometryModel:
        try:
            return parse_quietly(lambda: pin.buildGeomFromUrdfString(model, xml, geometry_type),
                                 f"{source}: the {kind} geometry")
        except ModelError as exc:
            if error is ModelError:
                raise
            raise error(str(exc)) from None

    if kind == "visual":
        return build(pin.GeometryType.VISUAL)
    geometry = build(pin.GeometryType.COLLISION)
    return geometry if geometry.ngeoms else build(pin.GeometryType.VISUAL)


def _merged(arm: DualArm, kind: GeometryKind, check_meshes: CheckMeshes | None,
            error: type[PinodualError]) -> pin.GeometryModel:
    """The ``kind`` geometry of a model merged by :meth:`DualArm.from_arms`.

    Raises:
        PinodualError: Of class ``error``, when the arms' rebuilt joints are not
            the model's (or whatever building one arm's geometry raises).

    """
    from pinodual.models.loading import load_urdf_file
    from pinodual.models.merge import prefixed

    model = pin.Model()
    geometry = pin.GeometryModel()
    for part in arm.parts:
        single, raw = load_urdf_file(part.urdf_path, allow_mimic=True,
                                     extra_packages=arm.package_dirs)
        geom = _from_text(single, raw, kind, Path(part.urdf_path), arm.package_dirs,
                          check_meshes, error)
        if part.locked_ids:
            single, geom = pin.buildReducedModel(single, geom, list(part.locked_ids),
                                                 part.q_ref)
        for obj in geom.geometryObjects:
            obj.name = part.prefix + obj.name
        model, geometry = pin.appendModel(model, prefixed(single, part.prefix), geometry,
                                          geom, 0, part.placement)
    if list(model.names) != list(arm.model.names):
        raise error(f"the arms' {kind} geometry does not match the model's joints")
    return geometry
