"""meshcat visualisation: a live viewer and self-contained recorded animations.

Both show a robot's visual geometry (the generated URDF's primitives, or a
URDF's real meshes, simplified and cached by :mod:`pinodual.viz.meshes`),
frames {1}..{4} as small triads, the task targets as markers (a red sphere at
the primary target, where frame {3} should be, i.e. ``T_w2 t*_23``, and a
green one at the secondary target, ``T_w1 t*``) and a floor grid in the plane
z = const of the world frame under the robot.

- :func:`record` / :func:`record_run` write one HTML file holding meshcat's
  viewer, the scene and an animation clip; it plays in any browser from disk,
  with no server and no network. Each mesh is embedded once, however many
  visuals use it, and the clip holds only transforms (float32).
- :func:`show` starts a meshcat server (on 127.0.0.1 unless told otherwise) and
  plays a run in real time.
"""

from __future__ import annotations

import base64
import html
import itertools
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from pinocchio.visualize import MeshcatVisualizer

from pinodual.exceptions import ModelError, ResultsError, VisualizationError
from pinodual.io import atomic_write_text
from pinodual.models.dual_arm import DualArm
from pinodual.viz.meshes import MeshData, load_mesh

__all__ = ["MAX_FRAMES", "Recorder", "record", "record_run", "show", "targets_from_errors"]

MAX_FRAMES = 100_000
"""Most frames an animation clip may have (about 55 min at 30 frames/s)."""

_MAX_METRICS_BYTES = 64 << 20

_TRIAD = 0.08  # [m]
_MARKER = 0.025  # [m]
_CAMERA_POSITION = (2.0, -1.3, 1.1)  # [m], world axes; the camera looks at the origin
_PRIMARY_RGB = 0xD62728
_SECONDARY_RGB = 0x2CA02C
_GRID_HALF = 3.0  # [m], half the floor grid's side
_GRID_CELL = 0.25  # [m]
_GRID_RGB = (0.53, 0.53, 0.53)
_GRID_AXIS_RGB = (0.27, 0.27, 0.27)


class _SceneWindow:
    """A meshcat 'window' that keeps the scene in memory instead of sending it to a server.

    Objects are remembered with a digest of their content (the path aside):
    a node whose object equals one seen before is written into the page as a
    copy of that node (three.js ``clone``: shared geometry and material), so
    each mesh is embedded once.
    """

    web_url = None

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.object_keys: dict[tuple[str, ...], str] = {}

    def send(self, command: Any) -> None:
        import hashlib

        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        kind = data["type"]
        node = find_node(self.tree, path)
        if kind == "set_transform":
            node.transform = packed
        elif kind == "set_object":
            node.object = packed
            node.properties = []
            self.object_keys[tuple(path)] = hashlib.sha256(
                umsgpack.packb(data["object"])).hexdigest()
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            gone = tuple(path)
            self.object_keys = {k: v for k, v in self.object_keys.items()
                                if k[:len(gone)] != gone}

    def get_image(self) -> Any:
        raise VisualizationError("a recorded scene cannot take screenshots")

    def get_scene(self) -> str:
        return self.html()

    def html(self, title: str = "pinodual") -> str:
        import json
        import os

        import meshcat

        viewer_root = os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist")
        entries: list[str] = []
        first: dict[str, str] = {}

        def visit(node: Any, path: tuple[str, ...]) -> None:
            if node.object is not None:
                key = self.object_keys.get(path)
                shown = "/" + "/".join(path)
                if key is not None and key in first:
                    entries.append(json.dumps([first[key], shown]))
                else:
                    if key is not None:
                        first[key] = shown
                    entries.append(f'"{base64.b64encode(node.object).decode("ascii")}"')
            blobs = list(node.properties)
            if node.transform is not None:
                blobs.append(node.transform)
            if node.animation is not None:
                blobs.append(node.animation)
            entries.extend(f'"{base64.b64encode(b).decode("ascii")}"' for b in blobs)
            for name, child in node.items():
                visit(child, (*path, name))

        visit(self.tree, ())
        with open(os.path.join(viewer_root, "main.min.js"), encoding="utf-8") as fh:
            viewer_js = fh.read()
        return _PAGE.format(title=html.escape(title), viewer_js=viewer_js,
                            commands=",\n".join(entries))


# The page replays the recorded commands; an entry [from, to] sets node `to`'s
# object to a clone of node `from`'s (geometry and material shared). Once the
# first frame with the scene has been drawn, window.pinodualFirstFrame holds
# its time [ms] since navigation start.
_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #scene {{ width: 100vw; height: 100vh; overflow: hidden; }}</style>
</head>
<body>
<div id="scene"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("scene"));
var pinodualCommands = [
{commands}
];
(function () {{
  function split(path) {{
    return path.split("/").filter(function (x) {{ return x.length > 0; }});
  }}
  for (var i = 0; i < pinodualCommands.length; i++) {{
    var entry = pinodualCommands[i];
    if (typeof entry !== "string") {{
      var source = viewer.scene_tree.find(split(entry[0]).concat(["<object>"])).object;
      viewer.set_object(split(entry[1]), source.clone());
      continue;
    }}
    var raw = atob(entry);
    var bytes = new Uint8Array(raw.length);
    for (var j = 0; j < raw.length; j++) {{ bytes[j] = raw.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
  pinodualCommands = null;
  viewer.set_dirty();
  requestAnimationFrame(function () {{
    requestAnimationFrame(function () {{ window.pinodualFirstFrame = performance.now(); }});
  }});
}})();
</script>
</body>
</html>
"""


def _allowed_roots(urdf_path: str | Path | None, extra: Sequence[Path] = ()) -> list[Path]:
    from pinodual.models.loading import package_dirs, package_folder

    roots = [Path(urdf_path).resolve().parent] if urdf_path is not None else []
    return roots + [package_folder(p) for p in extra] + package_dirs()


def _visual_model(model: pin.Model, urdf: str | bytes | None,
                  urdf_path: str | Path | None = None,
                  extra_packages: Sequence[Path] = ()) -> pin.GeometryModel:
    """The visual geometry of URDF text ``urdf``, every mesh checked by :func:`resolve_meshes`.

    Mesh filenames are replaced by the files they were checked as, so Pinocchio
    (and assimp) open exactly those.
    """
    from pinodual.models.loading import urdf_with_checked_meshes

    if urdf is None:
        raise VisualizationError("this model has no URDF text to take visual geometry from")
    source = str(urdf_path) if urdf_path is not None else "the model's URDF"
    xml, meshes = urdf_with_checked_meshes(urdf, source, urdf_path, extra_packages)
    for resolved in dict.fromkeys(meshes.values()):
        load_mesh(resolved)  # a mesh that cannot be read is named before Pinocchio sees it
    from pinodual.models.native_stderr import parse_quietly

    try:
        return parse_quietly(
            lambda: pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL),
            "the visual model")
    except ModelError as exc:
        raise VisualizationError(f"cannot build {exc}") from None


def _merged_visual_model(arm: DualArm) -> pin.GeometryModel:
    """The visual geometry of a model merged by ``DualArm.from_arms``, built the same way.

    Each arm's URDF is loaded again, its geometry built (meshes checked by
    :func:`_visual_model`), reduced with the same locked joints, renamed with the
    arm's prefix and appended at the same placement, so the geometry's parent
    joints and frames are those of ``arm.model``.
    """
    from pinodual.models.geometry import merged_geometry

    return merged_geometry(
        arm, lambda single, raw, path: _visual_model(single, raw, path, arm.package_dirs),
        VisualizationError, "visual")


def _mesh_file(obj: pin.GeometryObject) -> Path | None:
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
        path = _mesh_file(obj)
        if path is None:
            continue
        resolved = path.resolve()
        if not any(resolved == r or r in resolved.parents for r in roots):
            raise ModelError(f"visual '{obj.name}': mesh {path} resolves to {resolved}, "
                             f"outside the allowed folders ({shown})")
        check_mesh_extension(resolved, f"visual '{obj.name}': mesh {path}")


def targets_from_errors(
    arm: DualArm, q: NDArray[np.float64], eR: NDArray[np.float64], ek: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World positions [m] of the primary and secondary targets at each sample.

    The primary target is where {3} should be: ``p_w2 + R_w2 (t_23 + e_R,t)``
    (the error is t*_23 - t_23 in {2}); the secondary is
    ``p_w1 + R_w1 (t_12 + e_k,t)``.
    """
    n = q.shape[0]
    prim = np.empty((n, 3))
    sec = np.empty((n, 3))
    for i in range(n):
        T2 = arm.placement(q[i], 2)
        T1 = arm.placement(q[i], 1)
        t23 = arm.relative_placement(q[i]).translation
        t12 = arm.absolute_placement(q[i]).translation
        prim[i] = T2.translation + T2.rotation @ (t23 + eR[i, :3])
        sec[i] = T1.translation + T1.rotation @ (t12 + ek[i, :3])
    return prim, sec


class _PackedMesh(mg.Object):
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


class _Clip:
    """An animation: per node, position and quaternion tracks as float32 arrays.

    meshcat's own clip stores every key as a map; this one hands three.js the
    ``times``/``values`` arrays it builds its tracks from.
    """

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.tracks: dict[str, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}

    def lower(self) -> list[dict[str, Any]]:
        import umsgpack

        def track(name: str, kind: str, values: NDArray[np.float32]) -> dict[str, Any]:
            times = np.arange(values.shape[0], dtype=np.float32)
            return {"name": name, "type": kind,
                    "times": umsgpack.Ext(0x17, times.tobytes()),
                    "values": umsgpack.Ext(0x17, np.ascontiguousarray(values).tobytes())}

        return [{"path": path, "clip": {"fps": self.fps, "name": "default", "tracks": [
                    track(".position", "vector3", p), track(".quaternion", "quaternion", q)]}}
                for path, (p, q) in self.tracks.items()]


def _floor_grid(z: float) -> Any:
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


class _Visualizer(MeshcatVisualizer):
    """Pinocchio's meshcat visualiser, with mesh files drawn from simplified, cached meshes."""

    def loadViewerGeometryObject(self, geometry_object: pin.GeometryObject,
                                 geometry_type: pin.GeometryType, color: Any = None) -> None:
        path = _mesh_file(geometry_object)
        if path is None:
            super().loadViewerGeometryObject(geometry_object, geometry_type, color)
            return
        rgba = None
        if geometry_object.overrideMaterial or not _has_own_colours(path):
            rgba = list(geometry_object.meshColor)
        obj = _PackedMesh(load_mesh(path), np.asarray(geometry_object.meshScale), rgba)
        self.viewer[self.getViewerNodeName(geometry_object, geometry_type)].set_object(obj)


def _has_own_colours(path: Path) -> bool:
    """True for mesh formats that carry materials (COLLADA, OBJ, glTF)."""
    return path.suffix.lower() in (".dae", ".obj", ".gltf", ".glb")


class Recorder:
    """A robot in a meshcat scene (recorded to memory, or sent to a live server).

    The scene builder takes a Pinocchio model and its visual geometry, whether
    they come from a generated dual-arm model or from any URDF.

    Args:
        arm: A :class:`DualArm` (it must carry its URDF text, as generated
            models do), or a Pinocchio model with ``visual`` or ``urdf_path``.
        viewer: A ``meshcat.Visualizer``; ``None`` records to memory.
        urdf_path: The file the URDF was read from. Its folder is where
            relative mesh paths are looked up, and with the package folders
            the only place meshes may come from; ``None`` allows only the
            package folders (generated models have no meshes).
        visual: The visual geometry; ``None`` builds it from the URDF (the
            DualArm's text, else the file ``urdf_path``). Its mesh files must
            lie in the allowed folders too.
        frames: Frames drawn as triads; ``None`` for {1}..{4} of a
            :class:`DualArm` (its ``frames`` mapping where it has one) and none
            for a plain model.

    Raises:
        ModelError: A mesh is outside those folders, missing or unreadable
            (see :func:`pinodual.models.loading.resolve_meshes`), or the
            URDF file is invalid.
        VisualizationError: No visual geometry can be had, Pinocchio cannot
            build it, or a mesh cannot be read (the message names the mesh).
        FrameNotFound: A name in ``frames`` is not a frame of the model.
    """

    def __init__(self, arm: DualArm | pin.Model, viewer: Any = None,
                 urdf_path: str | Path | None = None, *,
                 visual: pin.GeometryModel | None = None,
                 frames: Sequence[str] | None = None) -> None:
        import meshcat

        from pinodual.models.loading import frame_id

        self.arm = arm
        model = arm.model if isinstance(arm, DualArm) else arm
        if not isinstance(model, pin.Model):
            raise VisualizationError(f"need a DualArm or a pinocchio.Model, got "
                                     f"{type(arm).__name__}")
        self.model = model
        extra = arm.package_dirs if isinstance(arm, DualArm) else ()
        if isinstance(arm, DualArm) and urdf_path is None:
            urdf_path = arm.urdf_path
        if visual is None and isinstance(arm, DualArm) and arm.urdf is None and arm.parts:
            visual = _merged_visual_model(arm)
        if visual is None:
            urdf: str | bytes | None
            if isinstance(arm, DualArm):
                urdf = arm.urdf
            elif urdf_path is not None:
                urdf = _read_urdf(urdf_path)
            else:
                raise VisualizationError("a plain model needs its visual geometry or the "
                                         "URDF file it was read from")
            visual = _visual_model(model, urdf, urdf_path, extra)
        else:
            _check_visual(visual, urdf_path, extra)
            for obj in visual.geometryObjects:
                path = _mesh_file(obj)
                if path is not None:
                    load_mesh(path)
        if frames is None:
            frames = _paper_frames(arm) if isinstance(arm, DualArm) else []
        self.frame_ids = [frame_id(model, name) for name in frames]
        self.window = _SceneWindow() if viewer is None else None
        self.vis = viewer if viewer is not None else meshcat.Visualizer(window=self.window)
        self.viz = _Visualizer(model, visual, visual)
        self.viz.initViewer(viewer=self.vis)
        self.viz.loadViewerModel(rootNodeName="pinodual")
        self.viz.displayFrames(bool(self.frame_ids), frame_ids=self.frame_ids,
                               axis_length=_TRIAD, axis_width=3)
        for name, colour in (("primary", _PRIMARY_RGB), ("secondary", _SECONDARY_RGB)):
            self.vis[f"targets/{name}"].set_object(
                mg.Sphere(_MARKER), mg.MeshLambertMaterial(color=colour, opacity=0.8))
        # Look at the workspace from the front, above the arms. meshcat takes the
        # camera position in its y-up axes: world (x, y, z) is (x, z, -y) there.
        x, y, z = _CAMERA_POSITION
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])
        self.floor = self._floor_height(pin.neutral(model))
        self.vis["/Grid"].set_object(_floor_grid(self.floor))

    def _floor_height(self, q: NDArray[np.float64]) -> float:
        """Height [m] of the floor: 0, or the lowest mesh point at ``q`` if that is lower."""
        lowest = 0.0
        poses = dict(self._node_poses(q))
        for obj in self.viz.visual_model.geometryObjects:
            path = _mesh_file(obj)
            if path is None:
                continue
            mesh = load_mesh(path)
            corners = np.array([[i, j, k, 1.0] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
            T = (poses[self.viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)]
                 @ np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
                 @ mesh.dequantisation())
            lowest = min(lowest, float((corners @ T.T)[:, 2].min()))
        return lowest

    def _node_poses(self, q: NDArray[np.float64]) -> list[tuple[str, NDArray[np.float64]]]:
        viz = self.viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateFramePlacements(viz.model, viz.data)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        out = []
        for obj in viz.visual_model.geometryObjects:
            gid = viz.visual_model.getGeometryId(obj.name)
            out.append((viz.getViewerNodeName(obj, pin.GeometryType.VISUAL),
                        viz.visual_data.oMg[gid].homogeneous))
        for fid in self.frame_ids:
            name = f"{viz.viewerFramesGroupName}/{viz.model.frames[fid].name}"
            out.append((name, viz.data.oMf[fid].homogeneous))
        return out

    def display(self, q: NDArray[np.float64], primary: NDArray[np.float64] | None = None,
                secondary: NDArray[np.float64] | None = None) -> None:
        """Show configuration ``q`` [rad] and the target markers (world positions [m])."""
        for name, T in self._node_poses(q):
            self.vis[name].set_transform(T)
        for name, p in (("primary", primary), ("secondary", secondary)):
            if p is not None:
                self.vis[f"targets/{name}"].set_transform(pin.SE3(np.eye(3), p).homogeneous)

    def animate(self, t: NDArray[np.float64], q: NDArray[np.float64],
                primary: NDArray[np.float64] | None = None,
                secondary: NDArray[np.float64] | None = None, fps: float = 30.0) -> float:
        """Add an animation clip of the samples (t [s], q [rad]) resampled at ``fps``.

        The clip holds, per node, its world position [m] and orientation
        (quaternion x, y, z, w) at each frame, as float32; no geometry.

        Returns:
            The clip's duration [s].

        Raises:
            VisualizationError: ``fps`` is outside [1, 240] frames/s, ``t`` is
                empty, not finite or not strictly increasing, or the clip would
                have more than :data:`MAX_FRAMES` frames (checked before any
                frame is computed).
        """
        n_frames = _frame_count(t, fps)
        times = t[0] + np.arange(n_frames) / fps
        idx = np.minimum(np.searchsorted(t, times - 1e-9), t.size - 1)
        names = [name for name, _ in self._node_poses(q[0])]
        positions = {name: np.empty((n_frames, 3), dtype=np.float32) for name in names}
        quats = {name: np.empty((n_frames, 4), dtype=np.float32) for name in names}
        for f, k in enumerate(idx):
            for name, T in self._node_poses(q[k]):
                positions[name][f] = T[:3, 3]
                quats[name][f] = pin.Quaternion(T[:3, :3]).coeffs()  # x, y, z, w
        for name, p in (("primary", primary), ("secondary", secondary)):
            if p is not None:
                node = f"targets/{name}"
                positions[node] = np.asarray(p, dtype=np.float32)[idx]
                quats[node] = np.tile(np.array([0, 0, 0, 1], dtype=np.float32), (n_frames, 1))
        clip = _Clip(fps)
        for node in positions:
            clip.tracks[self.vis[node].path.lower()] = (positions[node], quats[node])
        self.display(q[0], None if primary is None else primary[0],
                     None if secondary is None else secondary[0])
        self.vis.set_animation(clip, play=True, repetitions=1)
        return (n_frames - 1) / fps

    def html(self, title: str = "pinodual") -> str:
        """The recorded scene as one self-contained HTML page."""
        if self.window is None:
            raise VisualizationError("a live viewer has no recorded scene")
        return self.window.html(title)


def _paper_frames(arm: DualArm) -> list[str]:
    """Names of frames {1}..{4}, from the arm's own mapping ``arm.frames``."""
    return [str(arm.frames[k]) for k in sorted(arm.frames)]


def _read_urdf(urdf_path: str | Path) -> bytes:
    """The bytes of URDF file ``urdf_path`` (at most MAX_URDF_BYTES)."""
    from pinodual.exceptions import ModelError
    from pinodual.io import read_input_file
    from pinodual.models.loading import MAX_URDF_BYTES

    try:
        return read_input_file(urdf_path, MAX_URDF_BYTES)
    except OSError as exc:
        raise ModelError(f"{urdf_path}: {exc.strerror}") from None


def _frame_count(t: NDArray[np.float64], fps: float) -> int:
    """Frames of a clip of samples ``t`` [s] at ``fps``, checked against :data:`MAX_FRAMES`."""
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise VisualizationError(f"fps must be between 1 and 240, got {fps!r}")
    if t.ndim != 1 or t.size < 1:
        raise VisualizationError(f"t must be a non-empty 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise VisualizationError("t must be finite")
    if not np.all(np.diff(t) > 0):
        raise VisualizationError("t must be strictly increasing")
    duration = float(t[-1] - t[0])
    if not duration * fps + 1 <= MAX_FRAMES:
        raise VisualizationError(
            f"the clip would have {duration * fps + 1:.3g} frames ({duration:.3g} s at "
            f"{fps:g} frames/s); at most {MAX_FRAMES} are allowed")
    return max(2, round(duration * fps) + 1)


def record(arm: DualArm | pin.Model, t: Sequence[float] | NDArray[np.float64],
           q: NDArray[np.float64], path: str | Path, fps: float = 30.0,
           primary: NDArray[np.float64] | None = None,
           secondary: NDArray[np.float64] | None = None, title: str = "pinodual",
           urdf_path: str | Path | None = None, *,
           visual: pin.GeometryModel | None = None,
           frames: Sequence[str] | None = None) -> float:
    """Write an HTML animation of configurations ``q`` (N x nq) at times ``t`` (N) [s].

    ``primary`` and ``secondary`` are the target positions (N x 3) [m];
    ``arm``, ``urdf_path``, ``visual`` and ``frames`` are passed to
    :class:`Recorder` (a plain Pinocchio model and a URDF file with real
    meshes work as well as a generated dual arm).

    Returns:
        The clip's duration [s]. The file is written atomically.

    Raises:
        VisualizationError: Wrong shapes, non-finite values, ``t`` not strictly
            increasing, or a clip of more than :data:`MAX_FRAMES` frames; nothing
            is written then.
        ModelError: A mesh is refused (see :class:`Recorder`).
    """
    tt = np.asarray(t, dtype=float)
    qq = np.asarray(q, dtype=float)
    nq = arm.nq if isinstance(arm, DualArm | pin.Model) else -1
    if tt.ndim != 1 or qq.shape != (tt.size, nq) or tt.size < 1:
        raise VisualizationError(f"need t of shape (N,) and q of shape (N, {nq}), "
                                 f"got {tt.shape} and {qq.shape}")
    if not np.all(np.isfinite(qq)):
        raise VisualizationError("q must be finite")
    for name, p in (("primary", primary), ("secondary", secondary)):
        if p is not None:
            pa = np.asarray(p, dtype=float)
            if pa.shape != (tt.size, 3) or not np.all(np.isfinite(pa)):
                raise VisualizationError(f"{name} targets must be finite, of shape "
                                         f"({tt.size}, 3), got {pa.shape}")
    _frame_count(tt, fps)
    rec = Recorder(arm, urdf_path=urdf_path, visual=visual, frames=frames)
    duration = rec.animate(tt, qq, primary, secondary, fps)
    atomic_write_text(path, rec.html(title))
    return duration


def _arm_for_run(folder: Path) -> tuple[DualArm, Path | None]:
    """The arms of a run: from its ``model.urdf``, else from ``metrics.json``'s configuration.

    Folders written before ``model.urdf`` was part of a run hold the arms'
    placement only in ``metrics.json`` (``config.model``, validated like an
    experiment file's ``[model]`` section). There is no default robot.
    """
    import json

    from pinodual.exceptions import ConfigError, ModelError
    from pinodual.io import read_input_file
    from pinodual.study.experiments import arm_from_model_section

    urdf = folder / "model.urdf"
    if urdf.exists():
        try:
            return DualArm.from_urdf(urdf), urdf
        except ModelError as exc:
            raise ResultsError(f"invalid model.urdf: {exc}") from None
    metrics = folder / "metrics.json"
    missing = f"{folder}: no model.urdf in this folder (the arms' URDF that pinodual run writes)"
    if not metrics.exists():
        raise ResultsError(f"{missing}; the arms cannot be drawn without it")
    try:
        data = json.loads(read_input_file(metrics, _MAX_METRICS_BYTES))
        section = data["config"]["model"]
    except OSError as exc:
        raise ResultsError(f"{missing}, and {metrics}: {exc.strerror}") from None
    except RecursionError:
        raise ResultsError(f"{missing}, and {metrics} is nested too deeply") from None
    except (ValueError, KeyError, TypeError, IndexError):
        raise ResultsError(f"{missing}, and {metrics} has no config.model section") from None
    try:
        return arm_from_model_section(section, f"{metrics}: config"), None
    except ConfigError as exc:
        raise ResultsError(f"{missing}, and {exc}") from None


def record_run(folder: str | Path, path: str | Path, fps: float = 30.0) -> float:
    """Record the run in ``folder`` (its ``timeseries.csv`` and ``model.urdf``) as HTML.

    The arms are rebuilt from ``model.urdf``, never from a default robot; a
    folder without ``model.urdf`` (written before it was part of a run) is read
    through the arm placement in ``metrics.json``'s configuration instead.

    Raises:
        ResultsError: No (valid) timeseries in the folder, an invalid model.urdf,
            neither model.urdf nor a valid ``metrics.json`` configuration, joint
            columns that do not match the model, or times that are not finite
            and strictly increasing.
        VisualizationError: The clip would be too long (see :func:`record`).
    """
    from pinodual.study.results import read_timeseries

    run = Path(folder)
    header, table = read_timeseries(run)
    csv_path = run / "timeseries.csv"
    col = {n: i for i, n in enumerate(header)}
    arm, urdf_path = _arm_for_run(run)
    q_columns = [n for n in header if n[:1] == "q" and n[1:].isdigit()]
    if "t" not in col or len(q_columns) != arm.nq:
        raise ResultsError(f"{csv_path}: needs a column t and the columns q0..q{arm.nq - 1} "
                           f"of model.urdf's {arm.nq} joints, got {len(q_columns)} q columns")
    try:
        t = table[:, col["t"]]
        q = table[:, [col[f"q{i}"] for i in range(arm.nq)]]
    except KeyError as exc:
        raise ResultsError(f"{csv_path}: missing column {exc}") from None
    if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise ResultsError(f"{csv_path}: column t must be finite and strictly increasing")
    if not np.all(np.isfinite(q)):
        raise ResultsError(f"{csv_path}: joint columns must be finite")
    primary = secondary = None
    if all(f"eR{i}" in col for i in range(3)) and all(f"ek{i}" in col for i in range(3)):
        eR = table[:, [col[f"eR{i}"] for i in range(3)]]
        ek = table[:, [col[f"ek{i}"] for i in range(3)]]
        if np.all(np.isfinite(eR)) and np.all(np.isfinite(ek)):
            pad = np.zeros((t.size, 3))
            primary, secondary = targets_from_errors(arm, q, np.hstack([eR, pad]),
                                                     np.hstack([ek, pad]))
    return record(arm, t, q, path, fps, primary, secondary, title=f"pinodual: {run.name}",
                  urdf_path=urdf_path)


def show(arm: DualArm | pin.Model, t: NDArray[np.float64] | None = None,
         q: NDArray[np.float64] | None = None, primary: NDArray[np.float64] | None = None,
         secondary: NDArray[np.float64] | None = None, port: int | None = None,
         loop: bool = False, host: str = "127.0.0.1",
         urdf_path: str | Path | None = None, *,
         visual: pin.GeometryModel | None = None,
         frames: Sequence[str] | None = None) -> None:
    """Open a live meshcat viewer, print its URL and play a run in real time.

    With no ``q`` it shows ``arm.q0`` (a plain model's neutral configuration)
    and waits. Returns on Ctrl-C.

    Args:
        arm: The model (see :class:`Recorder`).
        t: Sample times [s], shape (N,).
        q: Configurations [rad], shape (N, nq).
        primary: Primary target positions [m], shape (N, 3).
        secondary: Secondary target positions [m], shape (N, 3).
        port: Web port (1024-65535); ``None`` for the first free one from 7000.
        loop: Replay the run until Ctrl-C.
        host: Address the web server listens on. The default 127.0.0.1 keeps
            the viewer on this machine; another address (``0.0.0.0``: all
            IPv4 interfaces) exposes it. The ZMQ command socket always stays
            on 127.0.0.1.
        urdf_path: Passed to :class:`Recorder`.
        visual: Passed to :class:`Recorder`.
        frames: Passed to :class:`Recorder`.

    Raises:
        VisualizationError: The host is not an IP address, the port is in use,
            meshcat cannot start, or a mesh cannot be read.
        ModelError: A mesh is refused (see :class:`Recorder`).
    """
    from pinodual.viz._meshcat_server import start_server

    server = start_server(port, host)
    try:
        import meshcat

        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        rec = Recorder(arm, viewer=vis, urdf_path=urdf_path, visual=visual, frames=frames)
        print(f"meshcat viewer: {server.web_url}", flush=True)
        if q is None or t is None:
            rec.display(arm.q0 if isinstance(arm, DualArm) else pin.neutral(rec.model))
            while True:
                time.sleep(0.5)
        while True:
            start = time.perf_counter()
            for k in range(t.size):
                delay = (t[k] - t[0]) - (time.perf_counter() - start)
                if delay > 0:
                    time.sleep(delay)
                elif k % 3:
                    continue  # behind real time: skip frames
                rec.display(q[k], None if primary is None else primary[k],
                            None if secondary is None else secondary[k])
            if not loop:
                while True:
                    time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
