"""meshcat visualisation: a live viewer and self-contained recorded animations.

Both show Pinocchio's ``MeshcatVisualizer`` on the generated URDF's visual
geometry, frames {1}..{4} as small triads, and the task targets as markers:
a red sphere at the primary target (where frame {3} should be, i.e.
``T_w2 t*_23``) and a green one at the secondary target (``T_w1 t*``).

- :func:`record` / :func:`record_run` write one HTML file holding meshcat's
  viewer, the scene and an animation clip; it plays in any browser from disk,
  with no server and no network.
- :func:`show` starts a meshcat server (on 127.0.0.1 unless told otherwise) and
  plays a run in real time.
"""

from __future__ import annotations

import base64
import html
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pinodual.exceptions import ResultsError, VisualizationError
from pinodual.io import atomic_write_text
from pinodual.models.dual_arm import FRAMES, DualArm

__all__ = ["MAX_FRAMES", "Recorder", "record", "record_run", "show", "targets_from_errors"]

MAX_FRAMES = 100_000
"""Most frames an animation clip may have (about 55 min at 30 frames/s)."""

_MAX_METRICS_BYTES = 64 << 20

_TRIAD = 0.08  # [m]
_MARKER = 0.025  # [m]
_CAMERA_POSITION = (2.0, -1.3, 1.1)  # [m], world axes; the camera looks at the origin
_PRIMARY_RGB = 0xD62728
_SECONDARY_RGB = 0x2CA02C


class _SceneWindow:
    """A meshcat 'window' that keeps the scene in memory instead of sending it to a server."""

    web_url = None

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command: Any) -> None:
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

    def get_image(self) -> Any:
        raise VisualizationError("a recorded scene cannot take screenshots")

    def get_scene(self) -> str:
        return self.html()

    def html(self, title: str = "pinodual") -> str:
        import os

        import meshcat
        from meshcat.servers.tree import walk

        viewer_root = os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist")

        blobs: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                blobs.append(node.object)
            blobs.extend(node.properties)
            if node.transform is not None:
                blobs.append(node.transform)
            if node.animation is not None:
                blobs.append(node.animation)
        with open(os.path.join(viewer_root, "main.min.js"), encoding="utf-8") as fh:
            viewer_js = fh.read()
        commands = ",\n".join(f'"{base64.b64encode(b).decode("ascii")}"' for b in blobs)
        return _PAGE.format(title=html.escape(title), viewer_js=viewer_js, commands=commands)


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
for (var i = 0; i < pinodualCommands.length; i++) {{
  var raw = atob(pinodualCommands[i]);
  var bytes = new Uint8Array(raw.length);
  for (var j = 0; j < raw.length; j++) {{ bytes[j] = raw.charCodeAt(j); }}
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


def _visual_model(arm: DualArm, urdf_path: str | Path | None = None) -> pin.GeometryModel:
    """The arm's visual geometry, every mesh checked by :func:`resolve_meshes` first.

    Mesh filenames are replaced by the files they were checked as, so Pinocchio
    (and assimp) open exactly those.
    """
    from lxml import etree

    from pinodual.models.loading import decode_urdf, parse_urdf, resolve_meshes

    if arm.urdf is None:
        raise VisualizationError("this model has no URDF text to take visual geometry from")
    source = str(urdf_path) if urdf_path is not None else "the model's URDF"
    root = parse_urdf(arm.urdf, source)
    folder = Path(urdf_path).parent if urdf_path is not None else None
    meshes = resolve_meshes(root, source, folder, strict=True)
    if meshes:
        for element in root.iter("mesh"):
            name = element.get("filename")
            if name is not None:
                element.set("filename", str(meshes[name]))
        xml = etree.tostring(root, encoding="unicode")
    else:
        xml = decode_urdf(arm.urdf, source)
    try:
        return pin.buildGeomFromUrdfString(arm.model, xml, pin.GeometryType.VISUAL)
    except Exception as exc:  # Pinocchio raises RuntimeError/ValueError
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VisualizationError(f"cannot build the visual model ({first})") from None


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


class Recorder:
    """The dual arm in a meshcat scene (recorded to memory, or sent to a live server).

    Args:
        arm: The model (it must carry its URDF text, as generated models do).
        viewer: A ``meshcat.Visualizer``; ``None`` records to memory.
        urdf_path: The file ``arm.urdf`` was read from. Its folder is where
            relative mesh paths are looked up, and with the package folders
            the only place meshes may come from; ``None`` allows only the
            package folders (generated models have no meshes).

    Raises:
        ModelError: A mesh is outside those folders, missing or unreadable
            (see :func:`pinodual.models.loading.resolve_meshes`).
        VisualizationError: The model has no URDF text or Pinocchio cannot
            build its visual geometry.
    """

    def __init__(self, arm: DualArm, viewer: Any = None,
                 urdf_path: str | Path | None = None) -> None:
        import meshcat
        import meshcat.geometry as mg
        from pinocchio.visualize import MeshcatVisualizer

        self.arm = arm
        self.window = _SceneWindow() if viewer is None else None
        self.vis = viewer if viewer is not None else meshcat.Visualizer(window=self.window)
        visual = _visual_model(arm, urdf_path)
        self.viz = MeshcatVisualizer(arm.model, visual, visual)
        self.viz.initViewer(viewer=self.vis)
        self.viz.loadViewerModel(rootNodeName="pinodual")
        self.frame_ids = [arm.model.getFrameId(name) for name in FRAMES.values()]
        self.viz.displayFrames(True, frame_ids=self.frame_ids, axis_length=_TRIAD, axis_width=3)
        for name, colour in (("primary", _PRIMARY_RGB), ("secondary", _SECONDARY_RGB)):
            self.vis[f"targets/{name}"].set_object(
                mg.Sphere(_MARKER), mg.MeshLambertMaterial(color=colour, opacity=0.8))
        # Look at the workspace from the front, above the arms. meshcat takes the
        # camera position in its y-up axes: world (x, y, z) is (x, z, -y) there.
        x, y, z = _CAMERA_POSITION
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])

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

        Returns:
            The clip's duration [s].

        Raises:
            VisualizationError: ``fps`` is outside [1, 240] frames/s, ``t`` is
                empty, not finite or not strictly increasing, or the clip would
                have more than :data:`MAX_FRAMES` frames (checked before any
                frame is computed).
        """
        from meshcat.animation import Animation, AnimationClip, AnimationTrack

        n_frames = _frame_count(t, fps)
        times = t[0] + np.arange(n_frames) / fps
        idx = np.minimum(np.searchsorted(t, times - 1e-9), t.size - 1)
        names = [name for name, _ in self._node_poses(q[0])]
        positions: dict[str, list[list[float]]] = {name: [] for name in names}
        quats: dict[str, list[list[float]]] = {name: [] for name in names}
        for k in idx:
            for name, T in self._node_poses(q[k]):
                positions[name].append(T[:3, 3].tolist())
                quats[name].append(pin.Quaternion(T[:3, :3]).coeffs().tolist())  # x, y, z, w
        for name, p in (("primary", primary), ("secondary", secondary)):
            if p is not None:
                node = f"targets/{name}"
                positions[node] = [p[k].tolist() for k in idx]
                quats[node] = [[0.0, 0.0, 0.0, 1.0]] * n_frames
        frames = list(range(n_frames))
        anim = Animation(default_framerate=fps)
        for node in positions:
            anim.clips[self.vis[node].path] = AnimationClip(
                tracks={
                    "position": AnimationTrack("position", "vector3", frames, positions[node]),
                    "quaternion": AnimationTrack("quaternion", "quaternion", frames, quats[node]),
                },
                fps=fps,
            )
        self.display(q[0], None if primary is None else primary[0],
                     None if secondary is None else secondary[0])
        self.vis.set_animation(anim, play=True, repetitions=1)
        return (n_frames - 1) / fps

    def html(self, title: str = "pinodual") -> str:
        """The recorded scene as one self-contained HTML page."""
        if self.window is None:
            raise VisualizationError("a live viewer has no recorded scene")
        return self.window.html(title)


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


def record(arm: DualArm, t: Sequence[float] | NDArray[np.float64],
           q: NDArray[np.float64], path: str | Path, fps: float = 30.0,
           primary: NDArray[np.float64] | None = None,
           secondary: NDArray[np.float64] | None = None, title: str = "pinodual",
           urdf_path: str | Path | None = None) -> float:
    """Write an HTML animation of configurations ``q`` (N x nq) at times ``t`` (N) [s].

    ``primary`` and ``secondary`` are the target positions (N x 3) [m];
    ``urdf_path`` is passed to :class:`Recorder`.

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
    if tt.ndim != 1 or qq.shape != (tt.size, arm.nq) or tt.size < 1:
        raise VisualizationError(f"need t of shape (N,) and q of shape (N, {arm.nq}), "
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
    rec = Recorder(arm, urdf_path=urdf_path)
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


def show(arm: DualArm, t: NDArray[np.float64] | None = None,
         q: NDArray[np.float64] | None = None, primary: NDArray[np.float64] | None = None,
         secondary: NDArray[np.float64] | None = None, port: int | None = None,
         loop: bool = False, host: str = "127.0.0.1",
         urdf_path: str | Path | None = None) -> None:
    """Open a live meshcat viewer, print its URL and play a run in real time.

    With no ``q`` it shows ``arm.q0`` and waits. Returns on Ctrl-C.

    Args:
        arm: The model.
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

    Raises:
        VisualizationError: The host is not an IP address, the port is in use,
            or meshcat cannot start.
        ModelError: A mesh is refused (see :class:`Recorder`).
    """
    from pinodual.viz._meshcat_server import start_server

    server = start_server(port, host)
    try:
        import meshcat

        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        rec = Recorder(arm, viewer=vis, urdf_path=urdf_path)
        print(f"meshcat viewer: {server.web_url}", flush=True)
        if q is None or t is None:
            rec.display(arm.q0)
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
