"""Mesh files converted once into compact, simplified triangle meshes for meshcat.

A URDF's visual meshes (COLLADA, STL, OBJ, anything trimesh reads) are often
far denser than a viewer needs: Baxter's arm meshes hold about 340 000
triangles in 26 MB of COLLADA text. :func:`load_mesh` reads one file, merges
its parts (with their node transforms, in the file's own units), simplifies it
by vertex clustering and quantises the vertices to 16 bits on the mesh's
bounding box:

1. the box is cut into cubic cells, ``resolution`` of them along its longest
   side; every vertex moves to the mean of the vertices in its cell;
2. triangles whose corners fell into fewer than three cells are dropped, and so
   are repeated triangles (the same three cells);
3. if more than ``max_triangles`` remain, the cells are made coarser and step 1
   starts again;
4. each coordinate is stored as ``round(65535 (x - lower) / extent)``.

Each part keeps its material's colour as a per-vertex colour (averaged over a
cell). The result is cached in :func:`cache_dir` under a hash of the file's
bytes and the conversion parameters, so a file is converted once per machine;
when the cache folder cannot be written the mesh is only kept in memory.
"""

from __future__ import annotations

import hashlib
import io
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinodual.exceptions import VisualizationError

__all__ = [
    "DEFAULT_MAX_TRIANGLES",
    "DEFAULT_RESOLUTION",
    "MAX_MESH_BYTES",
    "MeshData",
    "cache_dir",
    "load_mesh",
]

MAX_MESH_BYTES = 256 << 20
"""Largest mesh file read [bytes]."""

DEFAULT_RESOLUTION = 160
"""Clustering cells along the longest side of a mesh's bounding box."""

DEFAULT_MAX_TRIANGLES = 20_000
"""Most triangles kept per mesh file."""

_FORMAT = 1  # bump when the conversion changes: old cache entries are then ignored
_QUANT = 65535
_DEFAULT_RGB = (180, 180, 180)
_MEMORY: dict[str, MeshData] = {}


@dataclass(frozen=True)
class MeshData:
    """A simplified triangle mesh, its vertices quantised on its bounding box.

    Coordinates are in the mesh file's units and frame (URDF ``scale`` is
    applied by the caller). A vertex is ``lower + extent * positions / 65535``.

    Attributes:
        positions: Quantised vertices, shape (n, 3), uint16.
        faces: Vertex indices of each triangle, shape (m, 3), uint32,
            counter-clockwise seen from outside as in the file.
        colors: Per-vertex RGB colours, shape (n, 3), uint8.
        lower: Bounding-box corner, shape (3,), in file units.
        extent: Bounding-box size, shape (3,), in file units (0 along a flat axis).
        key: The cache key (hash of the file's bytes and the parameters).
        source_triangles: Triangles in the file before simplification.
    """

    positions: NDArray[np.uint16]
    faces: NDArray[np.uint32]
    colors: NDArray[np.uint8]
    lower: NDArray[np.float64]
    extent: NDArray[np.float64]
    key: str
    source_triangles: int

    def vertices(self) -> NDArray[np.float64]:
        """The dequantised vertices, shape (n, 3), in file units."""
        return self.lower + self.extent * (self.positions.astype(np.float64) / _QUANT)

    def dequantisation(self) -> NDArray[np.float64]:
        """The 4x4 matrix taking quantised coordinates in [0, 1] to file units."""
        T = np.eye(4)
        T[:3, :3] = np.diag(self.extent)
        T[:3, 3] = self.lower
        return T


def cache_dir() -> Path:
    """The mesh cache folder: ``$XDG_CACHE_HOME/pinodual/meshes`` (default ``~/.cache``).

    As the XDG base directory specification says, a relative ``XDG_CACHE_HOME``
    is invalid and ignored: the cache never lands in the current folder.
    """
    base = os.environ.get("XDG_CACHE_HOME", "")
    if not os.path.isabs(base):
        base = os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pinodual" / "meshes"


def load_mesh(path: str | Path, resolution: int = DEFAULT_RESOLUTION,
              max_triangles: int = DEFAULT_MAX_TRIANGLES,
              cache: str | Path | None = None) -> MeshData:
    """Read, simplify and quantise the mesh file ``path`` (see the module docstring).

    Args:
        path: The mesh file, already checked (see
            :func:`pinodual.models.loading.resolve_meshes`).
        resolution: Clustering cells along the bounding box's longest side (8-4096).
        max_triangles: Most triangles kept (at least 12).
        cache: The cache folder; ``None`` for :func:`cache_dir`.

    Raises:
        VisualizationError: The file is missing, larger than
            :data:`MAX_MESH_BYTES`, not a mesh trimesh can read, or has no
            triangles; the message names the file.
    """
    if not 8 <= resolution <= 4096:
        raise VisualizationError(f"mesh resolution must be between 8 and 4096, got {resolution}")
    if max_triangles < 12:
        raise VisualizationError(f"max_triangles must be at least 12, got {max_triangles}")
    file = Path(path)
    from pinodual.io import read_input_file

    try:
        raw = read_input_file(file, MAX_MESH_BYTES)
    except OSError as exc:
        if str(exc.strerror).startswith("file is larger than"):
            raise VisualizationError(f"mesh {file}: larger than {MAX_MESH_BYTES} bytes") \
                from None
        raise VisualizationError(f"mesh {file}: cannot be read ({exc.strerror})") from None
    digest = hashlib.sha256(raw).hexdigest()
    key = hashlib.sha256(
        f"{digest}:{file.suffix.lower()}:v{_FORMAT}:{resolution}:{max_triangles}".encode()
    ).hexdigest()[:32]
    if key in _MEMORY:
        return _MEMORY[key]
    folder = Path(cache) if cache is not None else cache_dir()
    entry = folder / f"{key}.npz"
    mesh = _read_cache(entry, key)
    if mesh is None:
        vertices, faces, colors = _read_mesh(file, raw)
        mesh = _simplify(vertices, faces, colors, resolution, max_triangles, key)
        _write_cache(entry, mesh)
    _MEMORY[key] = mesh
    return mesh


def _read_mesh(file: Path, raw: bytes) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                                NDArray[np.float64]]:
    """All triangles of the file, its parts merged: vertices, faces, RGB in [0, 255]."""
    import io

    import trimesh

    kind = file.suffix.lower().lstrip(".")
    try:
        scene: Any = trimesh.load(io.BytesIO(raw), file_type=kind, force="scene",
                                  process=False)
        parts = scene.dump()
    except Exception as exc:  # trimesh and its readers raise anything
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VisualizationError(f"mesh {file}: cannot be read as {kind or 'a mesh'} "
                                 f"({message[:200]})") from None
    vertices, faces, colors = [], [], []
    offset = 0
    for part in parts:
        v = np.asarray(getattr(part, "vertices", np.empty((0, 3))), dtype=float)
        f = np.asarray(getattr(part, "faces", np.empty((0, 3))), dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or not len(f):
            continue
        if not np.all(np.isfinite(v)) or f.min() < 0 or f.max() >= len(v):
            raise VisualizationError(f"mesh {file}: has invalid vertices or faces")
        vertices.append(v)
        faces.append(f + offset)
        colors.append(_part_colors(part, len(v)))
        offset += len(v)
    if not faces:
        raise VisualizationError(f"mesh {file}: has no triangles")
    return np.vstack(vertices), np.vstack(faces), np.vstack(colors)


def _part_colors(part: Any, n: int) -> NDArray[np.float64]:
    """RGB [0, 255] of each of the part's ``n`` vertices: its material's colour, else grey."""
    visual: Any = getattr(part, "visual", None)
    rgb: Any = None
    try:
        material = getattr(visual, "material", None)
        if material is not None:
            main = getattr(material, "main_color", None)
            if main is not None:
                rgb = np.asarray(main, dtype=np.float64)[:3]
        elif getattr(visual, "kind", None) in ("vertex", "face"):
            rgb = np.asarray(visual.vertex_colors, dtype=np.float64)[:, :3]
    except Exception:  # a visual trimesh cannot convert: fall back to grey
        rgb = None
    if rgb is None or (rgb.ndim == 2 and rgb.shape != (n, 3)):
        rgb = np.asarray(_DEFAULT_RGB, dtype=float)
    return np.broadcast_to(rgb, (n, 3)).astype(float)


def _simplify(vertices: NDArray[np.float64], faces: NDArray[np.int64],
              colors: NDArray[np.float64], resolution: int, max_triangles: int,
              key: str) -> MeshData:
    """Vertex clustering (module docstring, steps 1-4)."""
    used = np.unique(faces)
    lower = vertices[used].min(axis=0)
    extent = vertices[used].max(axis=0) - lower
    longest = float(extent.max())
    if longest <= 0.0:
        longest = 1.0
    cells = resolution
    while True:
        v, f, c = _cluster(vertices, faces, colors, lower, longest / cells)
        if len(f) <= max_triangles or cells <= 4:
            break
        cells = max(4, int(cells / 1.4))
    safe = np.where(extent > 0, extent, 1.0)
    q = np.clip(np.rint((v - lower) / safe * _QUANT), 0, _QUANT).astype(np.uint16)
    return MeshData(positions=q, faces=f.astype(np.uint32),
                    colors=np.clip(np.rint(c), 0, 255).astype(np.uint8),
                    lower=lower, extent=np.where(extent > 0, extent, 0.0), key=key,
                    source_triangles=len(faces))


def _cluster(vertices: NDArray[np.float64], faces: NDArray[np.int64],
             colors: NDArray[np.float64], lower: NDArray[np.float64],
             cell: float) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """One clustering pass with cubic cells of side ``cell`` (file units)."""
    used = np.unique(faces)
    index = np.floor((vertices[used] - lower) / cell).astype(np.int64)
    dims = index.max(axis=0) + 1
    flat = (index[:, 0] * dims[1] + index[:, 1]) * dims[2] + index[:, 2]
    _, cluster = np.unique(flat, return_inverse=True)
    cluster = cluster.ravel()
    n = int(cluster.max()) + 1
    count = np.bincount(cluster, minlength=n).astype(float)
    v = np.stack([np.bincount(cluster, vertices[used, k], n) for k in range(3)],
                 axis=1).astype(np.float64) / count[:, None]
    c = np.stack([np.bincount(cluster, colors[used, k], n) for k in range(3)],
                 axis=1).astype(np.float64) / count[:, None]
    remap = np.zeros(len(vertices), dtype=np.int64)
    remap[used] = cluster
    f = remap[faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    if len(f):
        _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
        f = f[np.sort(first)]
    return v, f, c


_CACHE_ENTRY_BYTES = 64 << 20
"""Largest mesh cache entry read (bytes, also the most its arrays may unpack to)."""

_CACHE_DTYPES = {"positions": np.uint16, "faces": np.uint32, "colors": np.uint8,
                 "lower": np.float64, "extent": np.float64, "source_triangles": np.int64}


def _read_cache(entry: Path, key: str) -> MeshData | None:
    """The cached mesh, or ``None`` if absent, damaged, oversized or inconsistent.

    The entry is read as a regular file of at most :data:`_CACHE_ENTRY_BYTES`
    (a FIFO or device is never opened for reading), its archive members may
    unpack to at most as much, and every array must have the dtype pinodual
    writes; anything else is treated as a damaged entry and converted again.
    """
    from pinodual.io import read_input_file

    try:
        raw = read_input_file(entry, _CACHE_ENTRY_BYTES)
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            if sum(info.file_size for info in archive.infolist()) > _CACHE_ENTRY_BYTES:
                return None
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            arrays = {name: z[name] for name in _CACHE_DTYPES}
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile,
            zipfile.LargeZipFile, NotImplementedError, RuntimeError):
        return None
    if any(arrays[name].dtype != dtype for name, dtype in _CACHE_DTYPES.items()) \
            or arrays["source_triangles"].shape != ():
        return None
    mesh = MeshData(positions=arrays["positions"], faces=arrays["faces"],
                    colors=arrays["colors"], lower=arrays["lower"], extent=arrays["extent"],
                    key=key, source_triangles=int(arrays["source_triangles"]))
    n = len(mesh.positions) if mesh.positions.ndim else 0
    ok = (mesh.positions.ndim == 2 and mesh.positions.shape[1:] == (3,) and n > 0
          and mesh.colors.shape == (n, 3) and mesh.faces.ndim == 2
          and mesh.faces.shape[1:] == (3,) and mesh.lower.shape == (3,)
          and mesh.extent.shape == (3,) and bool(np.all(np.isfinite(mesh.lower)))
          and bool(np.all(np.isfinite(mesh.extent)))
          and (len(mesh.faces) == 0 or int(mesh.faces.max()) < n))
    return mesh if ok else None


def _write_cache(entry: Path, mesh: MeshData) -> None:
    """Store ``mesh`` atomically; a folder that cannot be written is skipped silently."""
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=entry.parent)
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, positions=mesh.positions, faces=mesh.faces, colors=mesh.colors,
                     lower=mesh.lower, extent=mesh.extent,
                     source_triangles=np.int64(mesh.source_triangles))
        os.replace(tmp, entry)
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass
