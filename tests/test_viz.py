"""meshcat recording and viewer: the HTML file in a real browser, and the error paths."""

import shutil
import socket
from pathlib import Path

import numpy as np
import pytest
from cli_util import assert_usage_error, files_under, run_cli

from pinodual import DualArm, VisualizationError
from pinodual.study.experiments import load_experiment, make_arm, run_experiment
from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.results import write_run
from pinodual.viz import record, targets_from_errors

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    exp = load_experiment(default_experiment_dir() / "sinusoidal.toml")
    result, cfg = run_experiment(exp, "fixed", duration=3.0)
    folder = tmp_path_factory.mktemp("runs") / "sinusoidal-fixed"
    write_run(folder, result, cfg)
    if not (folder / "model.urdf").exists():  # written by write_run once it records the model
        (folder / "model.urdf").write_bytes(make_arm(cfg).urdf)
    return folder


def test_targets_from_errors_recover_target_positions():
    arm = DualArm.baxter(offset=(0, -0.5, 0))
    q = np.array([arm.q0, arm.q0 + 0.1])
    eR = np.zeros((2, 6))
    eR[:, :3] = [0.0, 0.0, 0.2]
    ek = np.zeros((2, 6))
    ek[:, :3] = [0.1, 0.0, 0.0]
    prim, sec = targets_from_errors(arm, q, eR, ek)
    for i in range(2):
        T2 = arm.placement(q[i], 2)
        np.testing.assert_allclose(prim[i], arm.placement(q[i], 3).translation
                                   + T2.rotation @ [0.0, 0.0, 0.2], atol=1e-12)
        np.testing.assert_allclose(sec[i], arm.placement(q[i], 2).translation
                                   + np.array([0.1, 0, 0]), atol=1e-12)


def test_record_is_self_contained(tmp_path):
    arm = DualArm.baxter()
    t = np.linspace(0.0, 1.0, 11)
    q = np.tile(arm.q0, (11, 1))
    out = tmp_path / "a.html"
    assert record(arm, t, q, out, fps=10) == pytest.approx(1.0)
    text = out.read_text()
    assert "MeshCat" in text and "http://" not in text.split("var viewer")[1]
    with pytest.raises(VisualizationError):
        record(arm, t, q[:, :5], tmp_path / "b.html")
    assert not (tmp_path / "b.html").exists()


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium not installed")
def test_recorded_animation_plays_in_chromium(run_dir, tmp_path, root):
    from playwright.sync_api import sync_playwright

    html = tmp_path / "animation.html"
    proc = run_cli("animate", str(run_dir), "--out", str(html), "--fps", "20")
    assert proc.returncode == 0, proc.stderr
    errors = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 700})
        page.set_default_timeout(120_000)  # a guard, not a clock
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(html.as_uri())
        page.wait_for_function("typeof viewer !== 'undefined' && viewer.animator.duration > 0"
                               " && window.pinodualFirstFrame !== undefined", timeout=120_000)
        page.wait_for_function(  # the meshes counted below, however long they take to load
            "(() => { let n = 0; viewer.scene.traverse(o => {"
            " if (o.isMesh && o.visible) n++; }); return n >= 40; })()", timeout=120_000)
        meshes = page.evaluate(
            "(() => { let n = 0; viewer.scene.traverse(o => {"
            " if (o.isMesh && o.visible) n++; }); return n; })()")
        duration = page.evaluate("viewer.animator.duration")
        grid = page.evaluate("""(() => {
          const g = viewer.scene_tree.find(["Grid", "<object>"]).object;
          g.updateMatrixWorld(true);
          const a = g.geometry.attributes.position, v = new MeshCat.THREE.Vector3();
          let lo = Infinity, hi = -Infinity;
          for (let i = 0; i < a.count; i++) {
            v.fromBufferAttribute(a, i).applyMatrix4(g.matrixWorld);
            lo = Math.min(lo, v.y); hi = Math.max(hi, v.y);
          }
          return [lo, hi, window.pinodualFirstFrame];
        })()""")
        shot = tmp_path / "screenshot.png"
        page.screenshot(path=str(shot))
        browser.close()
    assert errors == []
    # 2 arms x (7 links with joint spheres and offset cylinders + base plate + tip) + 2 markers
    assert meshes >= 40
    assert duration == pytest.approx(3.0, rel=0.1)
    # the floor grid is horizontal (three.js y up is the world's z) at z = 0 under the arms
    assert grid[0] == pytest.approx(0.0, abs=1e-6) and grid[1] == pytest.approx(0.0, abs=1e-6)
    assert grid[2] is not None and grid[2] > 0  # first frame drawn (a test asserts no speed)
    assert shot.stat().st_size > 10_000
    keep = root / "results"
    if keep.is_dir():
        shutil.copy(shot, keep / "browser-screenshot.png")


def test_record_run_draws_the_arrays_of_the_run_folder(tmp_path, run_dir):
    """study.animation.record_run gives the page viz.record draws from the folder's arrays."""
    from test_relative_paths import _scene

    from pinodual.study.animation import record_run

    csv = run_dir / "timeseries.csv"
    header = csv.read_text().split("\n", 1)[0].split(",")
    table = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    arm = DualArm.from_urdf(run_dir / "model.urdf")

    def columns(prefix, n):
        return table[:, [header.index(f"{prefix}{i}") for i in range(n)]]

    q = columns("q", arm.nq)
    pad = np.zeros((q.shape[0], 3))
    prim, sec = targets_from_errors(arm, q, np.hstack([columns("eR", 3), pad]),
                                    np.hstack([columns("ek", 3), pad]))
    expected = tmp_path / "expected.html"
    record(arm, table[:, header.index("t")], q, expected, 10, prim, sec,
           title=f"pinodual: {run_dir.name}", urdf_path=run_dir / "model.urdf")
    page = tmp_path / "a.html"
    record_run(run_dir, page, fps=10)
    assert _scene(page) == _scene(expected)
    outside = [p.read_text().split("var pinodualCommands = [")[0] for p in (page, expected)]
    assert outside[0] == outside[1] and f"<title>pinodual: {run_dir.name}</title>" in outside[0]


def test_viz_record_run_is_the_study_layers_behind_a_deprecation_warning(tmp_path, run_dir):
    """The old name still records a run folder: the same function, asked for with a warning."""
    import pinodual.viz as viz
    from pinodual.study import animation

    with pytest.warns(DeprecationWarning, match=r"use pinodual\.study\.animation\.record_run"):
        old = viz.record_run
    assert old is animation.record_run
    t = np.loadtxt(run_dir / "timeseries.csv", delimiter=",", skiprows=1, usecols=0)
    out = tmp_path / "a.html"
    assert old(run_dir, out, fps=10) == pytest.approx(round((t[-1] - t[0]) * 10) / 10)
    assert "MeshCat" in out.read_text()
    with pytest.raises(AttributeError, match="has no attribute 'recordrun'"):
        viz.recordrun  # noqa: B018


def test_animate_errors_exit_2(tmp_path, run_dir):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "out.html"
    assert_usage_error(run_cli("animate", str(empty), "--out", str(out)), "no timeseries.csv")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "timeseries.csv").write_text("t,q0\n0.0,abc\n")
    assert_usage_error(run_cli("animate", str(bad), "--out", str(out)),
                       "line 2, column 2: expected 2 numbers separated by commas")
    assert_usage_error(run_cli("animate", str(run_dir), "--out", str(tmp_path / "no" / "x.html")),
                       "does not exist")
    assert_usage_error(run_cli("animate", str(run_dir), "--out", str(out), "--fps", "0"),
                       "must be a finite number > 0")
    assert not out.exists()
    assert files_under(empty) == []


def test_view_port_in_use_exits_2():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        if port < 1024:
            pytest.skip("ephemeral port below 1024")
        proc = run_cli("view", "--port", str(port), timeout=120)
    assert_usage_error(proc, "already in use")


def test_view_flag_errors():
    assert_usage_error(run_cli("view", "--gains", "fixed"), "needs a CONFIG.toml")
    assert_usage_error(run_cli("view", "--port", "80"), "between 1024 and 65535")


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_viewer_serves_the_scene_and_exits_on_ctrl_c():
    import signal
    import subprocess
    import sys
    import time
    import urllib.request

    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "pinodual", "view", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        url = None
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("meshcat viewer: "):
                url = line.split(": ", 1)[1].strip()
                break
        assert url == f"http://127.0.0.1:{port}/static/", url
        with urllib.request.urlopen(url, timeout=120) as resp:
            assert resp.status == 200
            assert b"meshcat" in resp.read().lower()
        if Path(CHROMIUM).exists():
            from playwright.sync_api import sync_playwright

            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                page = browser.new_page()
                page.set_default_timeout(120_000)  # a guard, not a clock
                page.goto(url)
                page.wait_for_function(
                    "(() => { let n = 0; viewer.scene.traverse(o => {"
                    " if (o.isMesh && o.visible) n++; }); return n >= 40; })()",
                    timeout=120_000)
                browser.close()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
