"""Three.js objects that meshcat's own do not give: packed meshes and the floor grid.

- :class:`PackedMesh`: a :class:`~pinodual.viz.meshes.MeshData` (simplified,
  16-bit quantised vertices) as a three.js mesh, whose uuids derive from its
  content, so equal visuals lower to equal objects (the recorded page embeds
  them once).
- :func:`floor_grid`: a floor grid in a plane z = const of the world frame.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import meshcat.geometry as mg
import numpy as np
from numpy.typing import NDArray

from pinodual.viz.meshes import MeshData

__all__ = ["PackedMesh", "floor_grid"]

_GRID_HALF = 3.0  # [m], half the floor grid's side
_GRID_CELL = 0.25  # [m]
_GRID_RGB = (0.53, 0.53, 0.53)
_GRID_AXIS_RGB = (0.27, 0.27, 0.27)


class PackedMesh(mg.Object):
    """A :class:`~pinodual.viz.meshes.MeshData` as a three.js mesh (uint16 vertices).

    The object's own matrix maps the quantised vertices to the geometry
    object's frame: ``diag(scale) * dequantisation``. The uuids derive from the
    mesh's key and the material, so equal visuals lower to equal objects.
    """

    def __init__(self, mesh: MeshData, scale: NDArray[np.float64],
                 rgba: Sequence[float] | None) -> None:
        self.mesh = mesh
        self.scale = np.asarray(scale, dtype=float)
        self.rgba = None if rgba is None else [float(c) for c in rgba]

    def lower(self) -> dict[str, Any]:
        """The mesh as a three.js JSON object (geometry, material, object matrix)."""
        import hashlib

        import umsgpack

        mesh = self.mesh
        tag = hashlib.sha256(
            f"{mesh.key}:{self.scale.tolist()}:{self.rgba}".encode()).hexdigest()
        uuid = [f"{tag[:8]}-{tag[8:12]}-4{tag[13:16]}-8{tag[17:20]}-{tag[20 + 12 * k:32 + 12 * k]}"
                for k in range(3)]
        index = mesh.faces.astype(np.uint16 if len(mesh.positions) <= 65535 else np.uint32)
        index_type, index_code = (("Uint16Array", 0x14) if index.dtype == np.uint16
                                  else ("Uint32Array", 0x16))
        material: dict[str, Any] = {"uuid": uuid[1], "type": "MeshPhongMaterial",
                                    "side": 2, "shininess": 30, "specular": 0x222222}
        if self.rgba is None:
            material.update(color=0xFFFFFF, vertexColors=True)
        else:
            r, g, b, a = (min(max(c, 0.0), 1.0) for c in self.rgba)
            material["color"] = (int(r * 255) << 16) + (int(g * 255) << 8) + int(b * 255)
            if a < 1.0:
                material.update(transparent=True, opacity=a)
        attributes: dict[str, Any] = {
            "position": {"itemSize": 3, "type": "Uint16Array", "normalized": True,
                         "array": umsgpack.Ext(0x14, mesh.positions.tobytes())}}
        if self.rgba is None:
            attributes["color"] = {"itemSize": 3, "type": "Uint8Array", "normalized": True,
                                   "array": umsgpack.Ext(0x12, mesh.colors.tobytes())}
        matrix = np.diag([*self.scale, 1.0]) @ mesh.dequantisation()
        return {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [{"uuid": uuid[0], "type": "BufferGeometry", "data": {
                "attributes": attributes,
                "index": {"itemSize": 1, "type": index_type,
                          "array": umsgpack.Ext(index_code, index.tobytes())}}}],
            "materials": [material],
            "object": {"uuid": uuid[2], "type": "Mesh", "geometry": uuid[0],
                       "material": uuid[1], "matrix": matrix.T.flatten().tolist()},
        }


def floor_grid(z: float) -> Any:
    """Grid lines in the plane z = ``z`` [m] of the world, as short segments.

    A square of side 2 * :data:`_GRID_HALF` centred under the origin, cells of
    :data:`_GRID_CELL`; every line is cut at each crossing so that no segment
    is longer than a cell (long lines that pass near or behind the camera are
    clipped wrongly by some WebGL implementations).
    """
    n = round(2 * _GRID_HALF / _GRID_CELL)
    ticks = np.linspace(-_GRID_HALF, _GRID_HALF, n + 1)
    points = []
    colours = []
    for i, c in enumerate(ticks):
        shade = _GRID_AXIS_RGB if i == n // 2 else _GRID_RGB
        for a, b in itertools.pairwise(ticks):
            points += [(a, c, z), (b, c, z), (c, a, z), (c, b, z)]
            colours += [shade] * 4
    position = np.asarray(points, dtype=np.float32).T
    colour = np.asarray(colours, dtype=np.float32).T
    return mg.LineSegments(mg.PointsGeometry(position, colour),
                           mg.LineBasicMaterial(vertexColors=True))
