"""The visual geometry a scene shows: built from the model's URDF, or given and checked.

Built by :func:`pinodual.models.geometry.build_geometry` (``kind="visual"``, the
builder of the distance constraint's collision geometry too), with every mesh
read by :func:`pinodual.viz.meshes.load_mesh` before Pinocchio opens it, so a
mesh that cannot be read is named. A given ``GeometryModel`` is accepted only
when its mesh files lie in the allowed folders: the URDF's folder, the model's
extra package folders and the package folders.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import pinocchio as pin

from pinodual.exceptions import VisualizationError
from pinodual.models.dual_arm import DualArm
from pinodual.viz.meshes import load_mesh

__all__ = ["mesh_file", "visual_model"]


def visual_model(arm: DualArm | pin.Model, urdf_path: str | Path | None = None,
                 visual: pin.GeometryModel | None = None) -> pin.GeometryModel:
    """The visual geometry of ``arm``: ``visual`` once checked, else built from its URDF.

    Args:
        arm: A :class:`DualArm` (its URDF text, or the arms' URDF files of a
            model merged by ``from_arms``), or a Pinocchio model with
            ``visual`` or ``urdf_path``.
        urdf_path: The file the URDF was read from (default ``arm.urdf_path``
            for a :class:`DualArm`): relative meshes are looked up in its folder.
        visual: A visual geometry to check instead of building one.

    Raises:
        ModelError: A mesh is outside the allowed folders, missing or
            unreadable, or the URDF file is invalid.
        VisualizationError: No visual geometry can be had, Pinocchio cannot
            build it, or a mesh cannot be read (the message names the mesh).
    """
    from pinodual.models.geometry import build_geometry

    extra = arm.package_dirs if isinstance(arm, DualArm) else ()
    if isinstance(arm, DualArm) and urdf_path is None:
        urdf_path = arm.urdf_path
    if visual is not None:
        _check_visual(visual, urdf_path, extra)
        for obj in visual.geometryObjects:
            path = mesh_file(obj)
            if path is not None:
                load_mesh(path)
        return visual
    if not isinstance(arm, DualArm) and urdf_path is None:
        raise VisualizationError("a plain model needs its visual geometry or the "
                                 "URDF file it was read from")
    return build_geometry(arm, "visual", urdf_path=urdf_path, check_meshes=_read_meshes,
                          error=VisualizationError)


def _read_meshes(files: list[Path]) -> None:
    """Read each mesh once, so that one that cannot be read is named before Pinocchio sees it."""
    for path in files:
        load_mesh(path)


def _allowed_roots(urdf_path: str | Path | None, extra: Sequence[Path] = ()) -> list[Path]:
    from pinodual.models.loading import package_dirs, package_folder

    roots = [Path(urdf_path).resolve().parent] if urdf_path is not None else []
    return roots + [package_folder(p) for p in extra] + package_dirs()


def mesh_file(obj: pin.GeometryObject) -> Path | None:
    """The mesh file a geometry object was loaded from, ``None`` for primitives."""
    try:
        import coal

        if isinstance(obj.geometry, coal.ShapeBase):
            return None
    except ImportError:  # pragma: no cover - Pinocchio is built with coal
        pass
    path = str(obj.meshPath or "")
    if not path or not os.path.isfile(path):
        return None
    return Path(path)


def _check_visual(visual: pin.GeometryModel, urdf_path: str | Path | None,
                  extra_packages: Sequence[Path] = ()) -> None:
    """Refuse a given visual model whose meshes lie outside the allowed folders."""
    from pinodual.exceptions import ModelError
    from pinodual.models.loading import check_mesh_extension

    roots = _allowed_roots(urdf_path, extra_packages)
    shown = ", ".join(str(r) for r in roots) or "none"
    for obj in visual.geometryObjects:
        path = mesh_file(obj)
        if path is None:
            continue
        resolved = path.resolve()
        if not any(resolved == r or r in resolved.parents for r in roots):
            raise ModelError(f"visual '{obj.name}': mesh {path} resolves to {resolved}, "
                             f"outside the allowed folders ({shown})")
        check_mesh_extension(resolved, f"visual '{obj.name}': mesh {path}")
