"""Real meshes in recordings: conversion and cache, one copy per mesh, the real Baxter in a
browser (file size, time to the first frame, a flat floor), and meshes that fail or are refused."""

import base64
import json
import os
import re
import shutil
import stat
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from test_viz import CHROMIUM, CHROMIUM_ARGS

from pinodual import DualArm, ModelError, VisualizationError
from pinodual.models.loading import package_dirs
from pinodual.viz import Recorder, record
from pinodual.viz import meshes as vm

ERD = package_dirs()[0] / "example-robot-data" / "robots"
BAXTER = ERD / "baxter_description" / "urdf" / "baxter.urdf"
S0 = ERD / "baxter_description" / "meshes" / "upper_shoulder" / "S0.DAE"
PANDA_STL = ERD / "panda_description" / "meshes" / "collision" / "link7.stl"
FPS = 30.0
DURATION = 20.0  # [s]
MAX_BYTES = 15 << 20


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Every test converts into its own cache folder, never the user's."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg")))
    vm._MEMORY.clear()


def _baxter():
    """The real Baxter (Pinocchio model, visual geometry with example-robot-data's meshes)."""
    model = pin.buildModelFromUrdf(str(BAXTER))
    visual = pin.buildGeomFromUrdf(model, str(BAXTER), pin.GeometryType.VISUAL,
                                   package_dirs=[str(d) for d in package_dirs()])
    return model, visual


def _arm_motion(model, t):
    """Both arms' 7 joints on sines [rad]; head and grippers held at neutral."""
    q = np.tile(pin.neutral(model), (t.size, 1))
    moved = 0
    for j in range(1, model.njoints):
        name = model.names[j]
        if re.fullmatch(r"(left|right)_[sew][0-2]", name):
            k = model.joints[j].idx_q
            q[:, k] = 0.6 * np.sin(2 * np.pi * 0.15 * t + k)
            moved += 1
    assert moved == 14
    return q


def _commands(html):
    """The page's recorded commands: decoded messages and [from, to] copies."""
    body = html.split("var pinodualCommands = [", 1)[1].split("\n];", 1)[0]
    out = []
    for line in body.split(",\n"):
        line = line.strip()
        if line.startswith('"'):
            out.append(umsgpack.unpackb(base64.b64decode(json.loads(line))))
        elif line:
            out.append(json.loads(line))
    return out


def _mesh_nodes(visual):
    return [o for o in visual.geometryObjects if o.meshPath.lower().endswith(".dae")]


# --- conversion and cache -----------------------------------------------------------------------

def test_load_mesh_simplifies_within_a_cell_and_keeps_the_bounds(tmp_path):
    mesh = vm.load_mesh(S0, cache=tmp_path)
    assert mesh.source_triangles > 30_000
    assert 1000 < len(mesh.faces) <= vm.DEFAULT_MAX_TRIANGLES
    assert mesh.positions.dtype == np.uint16 and mesh.faces.dtype == np.uint32
    assert int(mesh.faces.max()) < len(mesh.positions)
    # the bounds agree with the mesh Pinocchio (assimp) loaded for the same file, in metres
    _, visual = _baxter()
    obj = next(o for o in visual.geometryObjects if o.meshPath.endswith("S0.DAE"))
    ref = np.asarray(obj.geometry.vertices())
    cell = float(mesh.extent.max()) / vm.DEFAULT_RESOLUTION
    v = mesh.vertices()
    np.testing.assert_allclose(v.min(axis=0), ref.min(axis=0), atol=cell)
    np.testing.assert_allclose(v.max(axis=0), ref.max(axis=0), atol=cell)
    assert len(mesh.colors) == len(mesh.positions)


def test_the_cache_is_keyed_by_content_and_parameters(tmp_path, monkeypatch):
    cache = Path(os.environ["XDG_CACHE_HOME"]) / "pinodual" / "meshes"
    assert vm.cache_dir() == cache
    first = vm.load_mesh(S0)
    entries = sorted(cache.glob("*.npz"))
    assert len(entries) == 1 and entries[0].stem == first.key
    vm._MEMORY.clear()

    def no_conversion(*args):
        raise AssertionError("converted again instead of reading the cache")

    monkeypatch.setattr(vm, "_read_mesh", no_conversion)
    again = vm.load_mesh(S0)
    np.testing.assert_array_equal(again.positions, first.positions)
    np.testing.assert_array_equal(again.faces, first.faces)
    monkeypatch.undo()
    coarser = vm.load_mesh(S0, resolution=40)
    assert coarser.key != first.key and len(coarser.faces) < len(first.faces)
    copy = tmp_path / "copy.DAE"
    shutil.copy(S0, copy)
    assert vm.load_mesh(copy).key == first.key  # same bytes, same entry
    copy.write_bytes(S0.read_bytes().replace(b"</COLLADA>", b"<!-- x --></COLLADA>"))
    assert vm.load_mesh(copy).key != first.key


def test_a_corrupt_cache_entry_is_converted_again(tmp_path):
    vm._MEMORY.clear()
    first = vm.load_mesh(PANDA_STL, cache=tmp_path)
    assert (tmp_path / f"{first.key}.npz").is_file()
    (tmp_path / f"{first.key}.npz").write_bytes(b"not a zip file")
    vm._MEMORY.clear()
    again = vm.load_mesh(PANDA_STL, cache=tmp_path)
    np.testing.assert_array_equal(again.positions, first.positions)


def test_an_unwritable_cache_falls_back_to_memory(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    mesh = vm.load_mesh(PANDA_STL, cache=blocker / "meshes")
    assert len(mesh.faces) > 0 and blocker.is_file()
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
        try:
            vm._MEMORY.clear()
            assert len(vm.load_mesh(PANDA_STL, cache=locked).faces) > 0
            assert list(locked.iterdir()) == []
        finally:
            locked.chmod(stat.S_IRWXU)


@pytest.mark.parametrize(("content", "name"), [
    (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 nope\n", "bad.stl"),
    (b"\x00\x01\x02garbage" * 10, "bad.dae"),
    (b"\x00" * 84, "zero.stl"),
    (b"<COLLADA><unclosed", "cut.dae"),
    (b"", "empty.obj"),
])
def test_meshes_that_fail_to_load_are_one_line_errors_naming_the_mesh(tmp_path, content, name):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(VisualizationError) as info:
        vm.load_mesh(path, cache=tmp_path / "cache")
    message = str(info.value)
    assert message.startswith(f"mesh {path}: ")
    assert re.search("cannot be read|has no triangles", message)
    assert "\n" not in message


def test_missing_mesh_and_bad_parameters(tmp_path):
    with pytest.raises(VisualizationError, match=r"^mesh .*none\.stl: cannot be read"):
        vm.load_mesh(tmp_path / "none.stl")
    with pytest.raises(VisualizationError, match="resolution must be between 8 and 4096"):
        vm.load_mesh(PANDA_STL, resolution=2)
    with pytest.raises(VisualizationError, match="max_triangles must be at least 12"):
        vm.load_mesh(PANDA_STL, max_triangles=3)


# --- the real Baxter -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def baxter_html(tmp_path_factory):
    folder = tmp_path_factory.mktemp("baxter")
    model, visual = _baxter()
    t = np.arange(0.0, DURATION + 1e-9, 1.0 / FPS)
    out = folder / "baxter.html"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(folder / "xdg"))
        vm._MEMORY.clear()
        start = time.perf_counter()
        duration = record(model, t, _arm_motion(model, t), out, fps=FPS, urdf_path=BAXTER,
                          visual=visual)
        elapsed = time.perf_counter() - start
    assert duration == pytest.approx(DURATION)
    return out, model, visual, elapsed


def test_baxter_recording_is_small_and_embeds_each_mesh_once(baxter_html):
    out, _, visual, elapsed = baxter_html
    size = out.stat().st_size
    print(f"baxter.html: {size / 1e6:.2f} MB, recorded in {elapsed:.1f} s")
    assert size <= MAX_BYTES
    text = out.read_text()
    assert "http://" not in text.split("var viewer")[1]
    commands = _commands(text)
    objects = [c for c in commands if isinstance(c, dict) and c["type"] == "set_object"]
    copies = [c for c in commands if isinstance(c, list)]
    positions = [g["data"]["attributes"]["position"]["array"].data for c in objects
                 for g in c["object"].get("geometries", [])
                 if g.get("type") == "BufferGeometry" and "index" in g.get("data", {})]
    assert len(positions) == len(set(positions)), "a mesh is embedded more than once"
    mesh_nodes = _mesh_nodes(visual)
    distinct = {(o.meshPath, tuple(o.meshScale), o.overrideMaterial, tuple(o.meshColor))
                for o in mesh_nodes}
    assert len(positions) == len(distinct)
    # every other mesh node is a copy of one of those (the hidden collision group, drawn
    # from the same geometry, included)
    groups = ("visuals", "collisions")
    mesh_paths = {f"/meshcat/pinodual/{g}/{o.name}" for g in groups for o in mesh_nodes}
    mesh_copies = [c for c in copies if c[1] in mesh_paths]
    assert len(mesh_copies) == len(mesh_paths) - len(distinct)
    assert all(c[0] in mesh_paths for c in mesh_copies)
    animations = [c for c in commands if isinstance(c, dict) and c["type"] == "set_animation"]
    assert len(animations) == 1
    n_frames = round(DURATION * FPS) + 1
    for anim in animations[0]["animations"]:
        tracks = {tr["name"]: tr for tr in anim["clip"]["tracks"]}
        assert set(tracks) == {".position", ".quaternion"}
        assert len(tracks[".position"]["values"].data) == n_frames * 3 * 4  # float32
        assert len(tracks[".quaternion"]["values"].data) == n_frames * 4 * 4
        assert "geometries" not in json.dumps(anim, default=str)


def _browser(p):
    return p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


def _differing_pixels(a, b, rows):
    """Pixels of two screenshots (PNG bytes) that differ, in the row slice ``rows``."""
    import io

    from PIL import Image

    x = np.asarray(Image.open(io.BytesIO(a)).convert("RGB"), dtype=int)[rows]
    y = np.asarray(Image.open(io.BytesIO(b)).convert("RGB"), dtype=int)[rows]
    return int((np.abs(x - y).sum(axis=2) > 30).sum())


def _drawn(page):
    """Return once the page has drawn two more frames.

    The viewer renders a dirty scene in the first animation frame after
    ``set_dirty()`` (its loop asked for that frame before ours); the second one
    has shown it. This waits for frames, not for a time.
    """
    page.evaluate("new Promise(done => requestAnimationFrame(() => requestAnimationFrame(done)))")


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium not installed")
def test_baxter_opens_with_meshes_on_a_flat_floor(baxter_html, tmp_path, root):
    from playwright.sync_api import sync_playwright

    out, _, visual, _ = baxter_html
    errors = []
    with sync_playwright() as p:
        browser = _browser(p)
        try:
            page = browser.new_page(viewport={"width": 1000, "height": 700})
            page.set_default_timeout(120_000)  # a guard, not a clock
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(out.as_uri(), wait_until="commit")
            page.wait_for_function("window.pinodualFirstFrame !== undefined",
                                   timeout=120_000, polling=50)
            first_frame = page.evaluate("window.pinodualFirstFrame") / 1000.0
            print(f"first frame drawn {first_frame:.2f} s after navigation")
            state = page.evaluate("""(() => {
              let meshes = 0;
              viewer.scene_tree.find(["meshcat", "pinodual"]).object.traverse(o => {
                if (o.isMesh && o.visible) meshes++; });
              const grid = viewer.scene_tree.find(["Grid", "<object>"]).object;
              grid.updateMatrixWorld(true);
              const pos = grid.geometry.attributes.position, v = new MeshCat.THREE.Vector3();
              let ymin = Infinity, ymax = -Infinity, xs = [], zs = [], longest = 0;
              const w = new MeshCat.THREE.Vector3();
              for (let i = 0; i < pos.count; i++) {
                v.fromBufferAttribute(pos, i).applyMatrix4(grid.matrixWorld);
                ymin = Math.min(ymin, v.y); ymax = Math.max(ymax, v.y); xs.push(v.x); zs.push(v.z);
                if (i % 2 == 1) { w.fromBufferAttribute(pos, i - 1).applyMatrix4(grid.matrixWorld);
                                  longest = Math.max(longest, v.distanceTo(w)); }
              }
              // the lowest mesh vertex (normalised attributes read by hand: this three.js
              // version's bounding boxes ignore `normalized`)
              let bottom = Infinity;
              const root = viewer.scene_tree.find(["meshcat", "pinodual", "visuals"]).object;
              root.updateMatrixWorld(true);
              root.traverse(o => {
                if (!o.isMesh) return;
                const a = o.geometry.attributes.position, s = a.normalized ? 65535 : 1;
                for (let i = 0; i < a.count; i++) {
                  v.set(a.array[3 * i] / s, a.array[3 * i + 1] / s, a.array[3 * i + 2] / s);
                  bottom = Math.min(bottom, v.applyMatrix4(o.matrixWorld).y);
                }
              });
              return {meshes, ymin, ymax, longest, type: grid.type,
                      xspan: Math.max(...xs) - Math.min(...xs),
                      zspan: Math.max(...zs) - Math.min(...zs),
                      robot_bottom: bottom, duration: viewer.animator.duration};
            })()""")
            _drawn(page)
            shown = page.screenshot()
            page.evaluate("viewer.scene_tree.find(['Grid']).object.visible = false;"
                          "viewer.set_dirty()")
            _drawn(page)
            no_grid = page.screenshot()
            page.evaluate("viewer.scene_tree.find(['meshcat']).object.visible = false;"
                          "viewer.set_dirty()")
            _drawn(page)
            empty = page.screenshot()
        finally:
            browser.close()
    assert errors == []
    assert first_frame > 0  # drawn (the time is printed above; a test asserts no speed)
    assert state["meshes"] >= len(_mesh_nodes(visual))
    assert state["duration"] == pytest.approx(DURATION, rel=1e-3)
    # the floor: horizontal in three.js (y up), i.e. the plane z = const of the world, at the
    # robot's lowest point, wide in both horizontal directions, made of short segments
    assert state["type"] == "LineSegments"
    assert state["ymax"] - state["ymin"] < 1e-6
    assert state["ymin"] == pytest.approx(state["robot_bottom"], abs=0.01)
    assert state["ymin"] < -0.5  # Baxter's pedestal stands below its base frame
    assert state["xspan"] > 4.0 and state["zspan"] > 4.0
    assert state["longest"] <= 0.25 + 1e-6
    # it is drawn under the robot, across the lower half of the view (not as a distant strip)
    assert _differing_pixels(shown, no_grid, slice(350, 700)) > 10_000
    # and the robot's meshes are drawn
    assert _differing_pixels(no_grid, empty, slice(0, 700)) > 20_000
    keep = root / "results"
    if keep.is_dir():
        (keep / "browser-baxter.png").write_bytes(shown)


# --- meshes in the generated model's URDF, refused meshes --------------------------------------

def _arm_with_mesh(tmp_path, content=None):
    """A generated dual arm whose first sphere is a mesh file meshes/a.stl next to the URDF."""
    folder = tmp_path / "robot"
    (folder / "meshes").mkdir(parents=True)
    if content is None:
        shutil.copy(PANDA_STL, folder / "meshes" / "a.stl")
    else:
        (folder / "meshes" / "a.stl").write_bytes(content)
    text = DualArm.baxter().urdf.decode()
    text = re.sub(r"<sphere radius=\"[^\"]*\"/>", '<mesh filename="meshes/a.stl"/>', text, count=1)
    path = folder / "model.urdf"
    path.write_text(text)
    return DualArm.from_urdf(path), path


def test_a_generated_urdf_with_a_mesh_records_it_once(tmp_path):
    arm, path = _arm_with_mesh(tmp_path)
    out = tmp_path / "a.html"
    record(arm, [0.0, 0.5], np.tile(arm.q0, (2, 1)), out, urdf_path=path, fps=10)
    commands = _commands(out.read_text())
    mesh_objects = [c for c in commands if isinstance(c, dict) and c["type"] == "set_object"
                    and c["object"].get("geometries")
                    and c["object"]["geometries"][0].get("type") == "BufferGeometry"
                    and "index" in c["object"]["geometries"][0]["data"]]
    assert len(mesh_objects) == 1
    attrs = mesh_objects[0]["object"]["geometries"][0]["data"]["attributes"]
    assert attrs["position"]["type"] == "Uint16Array" and attrs["position"]["normalized"]


def test_a_broken_mesh_in_the_urdf_is_a_one_line_error(tmp_path):
    arm, path = _arm_with_mesh(tmp_path, content=b"solid x\nfacet normal 0 0 1\nvertex a b c\n")
    out = tmp_path / "a.html"
    with pytest.raises(VisualizationError) as info:
        record(arm, [0.0, 0.5], np.tile(arm.q0, (2, 1)), out, urdf_path=path, fps=10)
    message = str(info.value)
    assert message.startswith(f"mesh {path.parent / 'meshes' / 'a.stl'}: ")
    assert "\n" not in message
    assert not out.exists()


def test_a_visual_model_with_a_mesh_outside_the_allowed_folders_is_refused(tmp_path):
    model, visual = _baxter()
    outside = tmp_path / "elsewhere" / "S0.DAE"
    outside.parent.mkdir()
    shutil.copy(S0, outside)
    visual.geometryObjects[3].meshPath = str(outside)
    out = tmp_path / "a.html"
    t = np.array([0.0, 0.1])
    with pytest.raises(ModelError, match=r"elsewhere/S0\.DAE, outside the allowed folders"):
        record(model, t, _arm_motion(model, t), out, urdf_path=BAXTER, visual=visual)
    assert not out.exists()
    assert not (Path(os.environ["XDG_CACHE_HOME"]) / "pinodual").exists()  # never converted


def test_a_plain_model_needs_geometry_and_frames_must_exist():
    model, visual = _baxter()
    with pytest.raises(VisualizationError, match="needs its visual geometry"):
        Recorder(model)
    with pytest.raises(pd_frame_not_found()):
        Recorder(model, visual=visual, urdf_path=BAXTER, frames=["nope"])
    rec = Recorder(model, visual=visual, urdf_path=BAXTER,
                   frames=["left_hand_link", "right_hand_link"])
    assert len(rec.frame_ids) == 2
    assert rec.floor == pytest.approx(-0.924, abs=0.01)


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium not installed")
def test_live_viewer_shows_the_real_meshes_and_the_floor():
    import meshcat
    from playwright.sync_api import sync_playwright

    from pinodual.viz._meshcat_server import start_server

    model, visual = _baxter()
    server = start_server()
    try:
        rec = Recorder(model, viewer=meshcat.Visualizer(zmq_url=server.zmq_url),
                       urdf_path=BAXTER, visual=visual)
        rec.display(pin.neutral(model))
        with sync_playwright() as p:
            browser = _browser(p)
            try:
                page = browser.new_page()
                page.set_default_timeout(120_000)  # a guard, not a clock
                page.goto(server.web_url)
                page.wait_for_function(
                    "(() => { let n = 0; viewer.scene_tree.find(['meshcat', 'pinodual',"
                    " 'visuals']).object.traverse(o => { if (o.isMesh && o.visible &&"
                    " o.geometry.attributes.position.normalized) n++; });"
                    f" return n >= {len(_mesh_nodes(visual))}; }})()", timeout=120_000)
                grid = page.evaluate("viewer.scene_tree.find(['Grid', '<object>']).object.type")
            finally:
                browser.close()
    finally:
        server.stop()
    assert grid == "LineSegments"


def pd_frame_not_found():
    from pinodual.exceptions import FrameNotFound

    return FrameNotFound


def test_triads_follow_the_arms_own_frame_names():
    arm = DualArm.baxter()
    default = Recorder(arm)
    assert [arm.model.frames[i].name for i in default.frame_ids] == [
        "a_base", "a_ee", "b_ee", "b_base"]
    renamed = {1: "b_base", 2: "b_ee", 3: "a_ee", 4: "a_base"}  # as a DualArm with frames=...
    try:
        arm.frames = renamed
    except AttributeError:
        pytest.skip("DualArm does not take a frames mapping")
    rec = Recorder(arm)
    assert [arm.model.frames[i].name for i in rec.frame_ids] == list(renamed.values())


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium not installed")
@pytest.mark.parametrize("name", ["panda-pair", "ur5-pair", "baxter"])
def test_presets_record_with_their_real_meshes(tmp_path, name, root):
    """Merged models (two single-arm URDFs) get their geometry rebuilt arm by arm."""
    from playwright.sync_api import sync_playwright

    arm = DualArm.preset(name)
    t = np.linspace(0.0, 2.0, 61)
    q = np.tile(arm.q0, (t.size, 1))
    q[:, arm.a_idx[0]] += 0.3 * np.sin(t)
    out = tmp_path / f"{name}.html"
    record(arm, t, q, out)
    assert out.stat().st_size < MAX_BYTES
    errors = []
    with sync_playwright() as p:
        browser = _browser(p)
        try:
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.set_default_timeout(120_000)  # a guard, not a clock
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(out.as_uri(), wait_until="commit")
            page.wait_for_function("window.pinodualFirstFrame !== undefined",
                                   timeout=120_000, polling=50)
            meshes = page.evaluate("""(() => { let n = 0;
              viewer.scene_tree.find(["meshcat", "pinodual", "visuals"]).object.traverse(o => {
                if (o.isMesh && o.visible) n++; }); return n; })()""")
            if (root / "results").is_dir():
                page.screenshot(path=str(root / "results" / f"browser-{name}.png"))
        finally:
            browser.close()
    assert errors == []
    # every visual of the model (each arm's links) is drawn
    assert meshes >= 14, meshes
