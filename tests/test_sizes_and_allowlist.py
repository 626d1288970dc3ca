"""Sizes checked before anything is allocated, and the folders meshes may come from.

Each size case is one test: the refusal (or the read) must stay under 1 GiB, measured on
a child process of its own (``resource.getrusage(RUSAGE_CHILDREN)`` read by a wrapper that
runs only that command), or under a bound well below what building the refused object would
take, measured with ``tracemalloc`` in this process. No case bounds the time it takes (a
loaded machine may take any time); where a time bound stood for "before anything is built",
the case checks the work instead: the memory, what was computed or drawn, what was
written.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from pinodual import ConfigError, DualArm, ModelError, dual_arm_urdf
from pinodual.models.loading import (
    MESH_EXTENSIONS,
    load_model_from_string,
    package_dirs,
    package_folder,
)
from pinodual.study.csv_target import MAX_CSV_BYTES, CsvPose
from pinodual.study.experiments import MAX_NAME_CHARS, load_experiment
from pinodual.study.reproduce import default_experiment_dir
from pinodual.study.sweep import MAX_INDEX, MAX_RUNS, MAX_VALUE_CHARS, sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
GIB = 1 << 30
CONSTANT = (default_experiment_dir() / "constant.toml").read_text()
SECONDARY = 'translation = [0.7, 0.0, 0.5]\nrotation = "initial"   # R* = R_12(q0)'
ERD = package_dirs()[0] / "example-robot-data"
SMALL_MESH = ERD / "robots" / "panda_description" / "meshes" / "collision" / "link7.stl"
WRAPPER = """
import resource, subprocess, sys
proc = subprocess.run(sys.argv[1:], capture_output=True, text=True)
use = resource.getrusage(resource.RUSAGE_CHILDREN)
sys.stdout.write(repr((proc.returncode, proc.stdout, proc.stderr, use.ru_maxrss * 1024)))
"""


def _measured(*command: str, cwd: Path | None = None) -> tuple[int, str, str, int]:
    """(exit status, stdout, stderr, peak resident bytes) of one command.

    A wrapper process runs only ``command``, so its RUSAGE_CHILDREN holds that
    command alone (not the other children this test session has waited for).
    """
    out = subprocess.run([sys.executable, "-c", WRAPPER, *command], capture_output=True,
                         text=True, timeout=600, cwd=cwd)
    assert out.returncode == 0, out.stderr
    code, stdout, stderr, rss = eval(out.stdout)  # the wrapper's own repr
    return code, stdout, stderr, rss


def _pinodual(*args: str, cwd: Path | None = None) -> tuple[int, str, str, int]:
    return _measured(sys.executable, "-m", "pinodual", *[str(a) for a in args], cwd=cwd)


FIGURES_CHILD = """
import sys
import matplotlib.figure
figures = 0
init = matplotlib.figure.Figure.__init__
def counted(self, *args, **kwargs):
    global figures
    figures += 1
    init(self, *args, **kwargs)
matplotlib.figure.Figure.__init__ = counted
from pinodual.cli import main
code = main(sys.argv[1:])
print("figures made:", figures)
raise SystemExit(code)
"""
"""``pinodual ARGS``, then one stdout line with the number of matplotlib figures it made."""


def _one_error_line(stderr: str, fragment: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pinodual: error: "), stderr
    assert "Traceback" not in stderr and fragment in lines[0], lines[0]
    return lines[0]


def _grid(parameters: dict[str, list[float]]) -> dict:
    return {"name": "big", "grid": [{"experiments": ["constant"], "gains": ["fixed"],
                                     "parameters": parameters}]}


def _in_process(call):
    """(the exception ``call`` raised, tracemalloc peak bytes)."""
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as info:
            call()
        return info.value, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


# --- the run count -----------------------------------------------------------------------
@pytest.mark.parametrize("labels", [2, 3])
def test_a_grid_beyond_the_run_cap_is_refused_before_it_is_built(labels):
    """2 x 10 000 values (10^8 runs) took 29 s and 7 GB, 3 x 10 000 ended in a MemoryError."""
    params = {f"levels[{i}].tasks[0].K": [float(v) for v in range(10_000)]
              for i in range(labels - 1)}
    params["nipid.eta_p"] = [float(v) for v in range(10_000)]
    error, peak = _in_process(lambda: sweep_from_dict(_grid(params), "big.toml"))
    assert str(error) == f"big.toml: 'grid[0]': the sweep would have more than {MAX_RUNS} runs"
    # expanding the 10^8 runs took 7 GB before they were counted first; building runs takes
    # about 2 kB each (test_a_parameter_of_more_than_10000_values_is_refused), so 64 MiB holds
    # far fewer than the cap of a million
    assert peak < 64 << 20, peak


def test_the_cli_refuses_a_grid_of_10_to_the_12_runs_before_building_it(tmp_path):
    values = ", ".join(f"{v}.0" for v in range(10_000))
    text = ('[[grid]]\nexperiments = ["constant"]\ngains = ["fixed"]\n[grid.parameters]\n'
            + "".join(f'"levels[{i}].tasks[0].K" = [{values}]\n' for i in range(2))
            + f'"nipid.eta_p" = [{values}]\n')
    sweep = tmp_path / "big.toml"
    sweep.write_text(text)
    code, _, err, rss = _pinodual("sweep", sweep, "--out", tmp_path / "out")
    assert code == 2
    _one_error_line(err, f"the sweep would have more than {MAX_RUNS} runs")
    assert rss < GIB, rss  # expanding 10^8 runs took 7 GB; these are 10^12
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.toml"]


# --- a 64 MiB CSV target -------------------------------------------------------------------
def _big_csv(path: Path, size: int) -> int:
    """A CSV target of at most ``size`` bytes (a slow circle, 1 ms apart); its row count."""
    n = size // 66  # the longest line has 66 bytes
    t = np.arange(n) * 1e-3
    y, z = 0.05 * np.cos(t), 0.25 + 0.05 * np.sin(t)
    with path.open("w") as fh:
        fh.write("t,x,y,z,roll,pitch,yaw\n")
        for lo in range(0, n, 200_000):
            fh.write("".join(f"{t[i]:.3f},0.75,{y[i]:.9f},{z[i]:.9f},3.141593,0.441593,"
                             f"3.141593\n" for i in range(lo, min(lo + 200_000, n))))
    return n


CSV_CHILD = """
import sys
import pinodual.study.csv_target as csv_target
from pinodual.study.csv_target import CsvPose, read_pose_csv
rotations = 0
rpy_matrix = csv_target.rpy_matrix
def counted(*rpy):
    global rotations
    rotations += 1
    return rpy_matrix(*rpy)
csv_target.rpy_matrix = counted
data = read_pose_csv(sys.argv[1])
target = CsvPose(data)
made = rotations
samples = [target(0.01 * k) for k in range(1001)]
print(data.shape[0])
print(repr(data[123457].tolist()))
print(repr(samples[500].pose.translation.tolist()))
print(made, rotations)
"""


def test_a_64_mib_csv_target_is_read_lazily_and_under_a_gib(tmp_path):
    path = tmp_path / "big.csv"
    n = _big_csv(path, MAX_CSV_BYTES)
    assert MAX_CSV_BYTES - (4 << 20) < path.stat().st_size <= MAX_CSV_BYTES
    code, out, err, rss = _measured(sys.executable, "-c", CSV_CHILD, str(path))
    assert code == 0, err
    rows, row, at_5s, rotations = out.splitlines()
    with path.open() as fh:  # the file's own text of rows 123457 and 5000 (t = 5 s)
        lines = [line for k, line in enumerate(fh) if k - 1 in (5000, 123457)]
    assert int(rows) == n
    assert eval(row) == [float(x) for x in lines[1].split(",")]
    # at t = 5 s exactly the target is sample 5000 (s = 0 in the interpolation)
    assert eval(at_5s) == [float(x) for x in lines[0].split(",")[1:4]]
    # it took > 115 s and 1.5 GB; numpy's reader and a target computed lazily: no rotation
    # is made by reading and constructing, and each of the 1001 samples needs those of
    # four CSV rows (k - 1 to k + 2; a few are made again after the bounded cache is
    # cleared), against n (about a million) for all of them
    made, reached = map(int, rotations.split())
    assert made == 0 and 1001 <= reached <= 8 * 1001, (made, reached, n)
    assert rss < GIB, rss


def test_csv_target_rotations_are_computed_for_the_samples_reached(tmp_path):
    """The lazy feed-forward equals the module docstring's formulas at every sample."""
    rng = np.random.default_rng(3)
    n = 400
    t = np.cumsum(rng.uniform(1e-3, 0.02, n))
    p = rng.uniform(-1, 1, (n, 3))
    rpy = rng.uniform(-3, 3, (n, 3))
    target = CsvPose(np.column_stack([t, p, rpy]))
    import pinocchio as pin

    from pinodual.models.urdf import rpy_matrix

    R = [rpy_matrix(*row) for row in rpy]
    velocity = target.velocity
    for k in (0, 1, 57, n - 2, n - 1):
        lo, hi = max(k - 1, 0), min(k + 1, n - 1)
        w = pin.log3(R[hi] @ R[lo].T) / (t[hi] - t[lo])
        np.testing.assert_array_equal(velocity[k, 3:], w)
        if 0 < k < n - 1:  # the three-point formula, second order for uneven steps
            hm, hp = t[k] - t[k - 1], t[k + 1] - t[k]
            v = (hm**2 * p[k + 1] - hp**2 * p[k - 1] + (hp**2 - hm**2) * p[k]) \
                / (hm * hp * (hm + hp))
            np.testing.assert_allclose(velocity[k, :3], v, rtol=1e-12)
    for x in rng.uniform(t[0], t[-1], 50):
        k = int(np.searchsorted(t, x, side="right")) - 1
        s = (x - t[k]) / (t[k + 1] - t[k])
        want = R[k] @ pin.exp3(s * pin.log3(R[k].T @ R[k + 1]))
        np.testing.assert_allclose(target(x).pose.rotation, want, rtol=0, atol=1e-15)


# --- names, strings and keys ---------------------------------------------------------------
def test_a_900_kb_experiment_name_is_refused_before_the_run(tmp_path):
    """It took over 110 s: matplotlib laid out the name in every figure title."""
    config = tmp_path / "long.toml"
    config.write_text(CONSTANT.replace('name = "constant"', f'name = "{"x" * 900_000}"'))
    code, out, err, rss = _measured(sys.executable, "-c", FIGURES_CHILD, "run", str(config),
                                    "--gains", "fixed", "--out", str(tmp_path / "out"),
                                    "--duration", "0.05")
    assert code == 2
    line = _one_error_line(err, f"'name': must be at most {MAX_NAME_CHARS} characters, "
                                "got 900000")
    assert "xxxxxxxxxx" not in line
    # refused before the run: no figure was made, so no title laid out
    assert out.splitlines()[-1] == "figures made: 0", out
    assert rss < GIB, rss
    assert not (tmp_path / "out").exists()
    config.write_text(CONSTANT.replace('name = "constant"', f'name = "{"x" * MAX_NAME_CHARS}"'))
    assert load_experiment(config).name == "x" * MAX_NAME_CHARS


@pytest.mark.parametrize("old, new, key", [
    ('name = "R"', f'name = "{"R" * 201}"', "levels[0].tasks[0].name"),
    ("frame = 3 ", f'frame = "{"f" * 201}" ', "levels[0].tasks[0].frame"),
    ('description = "Constant', f'description = "{"d" * 10_001}', "description"),
    ('preset = "baxter-dh"', f'urdf = "{"u" * 4097}"', "robot.urdf"),
])
def test_long_strings_in_an_experiment_are_refused_naming_the_key(tmp_path, old, new, key):
    config = tmp_path / "e.toml"
    config.write_text(CONSTANT.replace(old, new, 1))
    error, peak = _in_process(lambda: load_experiment(config))
    assert error.key == key and "characters, got" in error.problem, str(error)
    # the file is at most 13 kB: a refusal that copies it a few times stays far below 16 MiB
    assert len(str(error)) < 300 and peak < 16 << 20, (str(error), peak)


def test_a_sweep_key_with_a_5000_digit_index_is_refused_before_any_conversion():
    digits = "7" * 5000  # int() of it raises beyond Python's 4300-digit limit
    for where, data in (
        ("set", {"set": {f"levels[{digits}].tasks[0].K": 1.0}}),
        ("parameters", {"parameters": {f"levels.{digits}.tasks.0.K": [1.0, 2.0]}}),
    ):
        grid = {"experiments": ["constant"], "gains": ["fixed"]}
        top = {"grid": [grid]}
        (top if where == "set" else grid).update(data)
        error, peak = _in_process(lambda top=top: sweep_from_dict(top, "s.toml"))
        assert "is beyond 10000" in str(error), str(error)
        assert len(str(error)) < 300 and peak < 16 << 20, str(error)


@pytest.mark.parametrize("key, fragment", [
    (f"levels[{MAX_INDEX + 1}].tasks[0].K", f"index '{MAX_INDEX + 1}'"),
    ("levels[123456].tasks[0].K", "index '123456'"),
    ("levels[\u00b2].tasks[0].K", "no key 'levels[\u00b2]'"),  # a superscript digit
    ("levels.\u0661.tasks.0.K", "is not an index of it"),  # an Arabic-Indic digit
    ("simulation." + "d" * 200, "must be at most 200 characters, got 211"),
])
def test_sweep_keys_are_checked_on_their_text(key, fragment):
    top = {"set": {key: 1.0}, "grid": [{"experiments": ["constant"], "gains": ["fixed"]}]}
    with pytest.raises(ConfigError) as info:
        sweep_from_dict(top, "s.toml")
    assert fragment in str(info.value) and len(str(info.value)) < 300, str(info.value)


@pytest.mark.parametrize("change, fragment", [
    ({"name": "n" * 201}, "'name': must be at most 200 characters"),
    ({"description": "d" * 10_001}, "'description': must be at most 10000 characters"),
    ({"parameters": {"l" * 201: [1.0]}}, "must be at most 200 characters, got 201"),
    ({"parameters": {"robot.preset": ["p" * (MAX_VALUE_CHARS + 1)]}},
     f"'grid[0].parameters.robot.preset': must be at most {MAX_VALUE_CHARS} characters"),
    ({"experiments": ["e" * 5000 + ".toml"]}, "'grid[0].experiments[0]': must be at most 4096"),
    ({"objective": {"metric": "m" * 201}}, "'objective.metric': must be at most 200"),
])
def test_long_names_and_strings_in_a_sweep_are_refused(change, fragment):
    grid = {"experiments": ["constant"], "gains": ["fixed"]}
    top: dict = {"grid": [grid]}
    for k, v in change.items():
        (grid if k in ("parameters", "experiments") else top)[k] = v
    with pytest.raises(ConfigError) as info:
        sweep_from_dict(top, "s.toml")
    assert fragment in str(info.value) and len(str(info.value)) < 300, str(info.value)


# --- the folders meshes may come from ---------------------------------------------------------
def _urdf_with_mesh(folder: Path, filename: str) -> Path:
    """The study arm's URDF with arm A's tip sphere replaced by a mesh, in ``folder``."""
    text = dual_arm_urdf().decode().replace('<sphere radius="0.025"/>',
                                            f'<mesh filename="{filename}"/>', 1)
    assert filename in text
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "robot.urdf"
    path.write_text(text)
    return path


def _tampered_run(tmp_path: Path, urdf: Path, package_dir: str) -> Path:
    """A run folder without model.urdf whose metrics.json names ``urdf`` and a package folder."""
    run = tmp_path / "run"
    run.mkdir()
    q = [0.0] * 14
    (run / "timeseries.csv").write_text(
        ",".join(["t"] + [f"q{i}" for i in range(len(q))]) + "\n"
        + "".join(",".join(repr(x) for x in [t, *q]) + "\n" for t in (0.0, 0.5)))
    robot = {"urdf": str(urdf), "package_dirs": [package_dir]}
    (run / "metrics.json").write_text(json.dumps({"config": {"robot": robot, "model": robot}}))
    return run


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("package_dir, mesh, fragment", [
    ("/", "package://etc/passwd", "package folder / is the filesystem root"),
    ("/etc", "package://passwd", "package folder /etc is inside /etc, a system folder"),
    ("/etc/ssl", "package://openssl.cnf", "is inside /etc, a system folder"),
    ("/proc/self", "package://environ", "is inside /proc, a system folder"),
    ("/usr", "package://lib/os-release", "package folder /usr is a top-level folder"),
    ("link-to-root", "package://etc/passwd", "(resolves to /) is the filesystem root"),
])
def test_animate_refuses_a_run_folder_whose_package_folder_widens_the_allow_list(
        tmp_path, package_dir, mesh, fragment):
    """A tampered metrics.json made animate open /etc/passwd as a mesh."""
    urdf = _urdf_with_mesh(tmp_path / "robot", mesh)
    if package_dir == "link-to-root":
        os.symlink("/", tmp_path / "link-to-root")
        package_dir = str(tmp_path / "link-to-root")
    run = _tampered_run(tmp_path, urdf, package_dir)
    before = _files(tmp_path)
    code, out, err, rss = _pinodual("animate", run, "--out", tmp_path / "a.html")
    assert code == 2
    line = _one_error_line(err, fragment)
    assert "'robot.package_dirs[0]'" in line and "root:" not in line + out
    assert _files(tmp_path) == before  # no HTML, nothing else
    assert rss < GIB, rss


def test_package_folders_are_checked_wherever_they_are_given(tmp_path, monkeypatch):
    urdf = _urdf_with_mesh(tmp_path / "robot", "package://etc/passwd")
    with pytest.raises(ModelError, match=r"^package folder / is the filesystem root"):
        DualArm.from_urdf(urdf, package_dirs=["/"])
    with pytest.raises(ModelError, match=r"^package folder /etc is inside /etc"):
        load_model_from_string(urdf.read_text(), extra_packages=["/etc"])
    config = tmp_path / "e.toml"
    config.write_text(CONSTANT.replace('preset = "baxter-dh"',
                                       f'urdf = "{urdf}"\npackage_dirs = ["/dev"]'))
    with pytest.raises(ConfigError) as info:
        load_experiment(config)
    assert info.value.key == "robot.package_dirs[0]" and "inside /dev" in str(info.value)
    # the rule, on its own: two folders below / at least, outside the system folders
    deep = tmp_path / "pkgs"
    deep.mkdir()
    assert package_folder(deep) == deep.resolve()
    for refused in ("/", "/tmp", "/home", "/boot/grub", "/run/user", "/sys/kernel"):
        with pytest.raises(ModelError):
            package_folder(refused)
    # ROS_PACKAGE_PATH entries that break the rule are left out, the others kept
    monkeypatch.setenv("ROS_PACKAGE_PATH", os.pathsep.join(["/", "/etc", str(deep)]))
    dirs = package_dirs()
    assert Path("/") not in dirs and Path("/etc") not in dirs and deep.resolve() in dirs


@pytest.mark.parametrize("name", ["secret.txt", "id_rsa", "notes.stl.bak", "mesh"])
def test_a_mesh_file_needs_a_mesh_extension(tmp_path, name):
    pkg = tmp_path / "pkgs" / "robot_description"
    pkg.mkdir(parents=True)
    (pkg / name).write_bytes(SMALL_MESH.read_bytes())  # a real STL under another name
    urdf = _urdf_with_mesh(tmp_path / "robot", f"package://robot_description/{name}")
    arm = DualArm.from_urdf(urdf, package_dirs=[tmp_path / "pkgs"])  # the model needs no mesh
    out = tmp_path / "a.html"
    from pinodual.viz import record

    with pytest.raises(ModelError) as info:
        record(arm, [0.0, 0.5], np.tile(arm.q0, (2, 1)), out, urdf_path=urdf)
    message = str(info.value)
    assert f"{pkg / name} is not a mesh file" in message, message
    assert all(ext in message for ext in MESH_EXTENSIONS)
    assert not out.exists()


def test_mesh_extensions_are_taken_in_any_case(tmp_path):
    pkg = tmp_path / "pkgs" / "robot_description"
    pkg.mkdir(parents=True)
    (pkg / "LINK7.StL").write_bytes(SMALL_MESH.read_bytes())
    urdf = _urdf_with_mesh(tmp_path / "robot", "package://robot_description/LINK7.StL")
    arm = DualArm.from_urdf(urdf, package_dirs=[tmp_path / "pkgs"])
    from pinodual.viz import Recorder

    visual = Recorder(arm, urdf_path=urdf).viz.visual_model
    paths = [Path(o.meshPath) for o in visual.geometryObjects if o.meshPath]
    assert pkg / "LINK7.StL" in paths, paths


# --- counts and file sizes ----------------------------------------------------------------
POSTURE = '[[levels.tasks]]\ntype = "posture"\nname = "p{}"\nK = 1.0\n'
VELOCITY = '[[constraints]]\ntype = "joint-velocity"\nname = "c{}"\n'


@pytest.mark.parametrize("extra, key, fragment", [
    ("# " + "x" * (1 << 20) + "\n", None, "file is larger than 1048576 bytes"),
    ("[[levels]]\n" + "".join(POSTURE.format(i) for i in range(63)), "levels[2].tasks[62]",
     "more than 64 tasks"),
    ("".join(VELOCITY.format(i) for i in range(17)), "constraints",
     "must be an array of at most 16 tables"),
])
def test_experiment_files_are_capped_in_size_and_counts(tmp_path, extra, key, fragment):
    config = tmp_path / "e.toml"
    config.write_text(CONSTANT.replace("[nipid]", extra + "[nipid]", 1))
    error, peak = _in_process(lambda: load_experiment(config))
    assert error.key == key and fragment in str(error), str(error)
    # of the file over 1 MiB at most 1 MiB + 1 byte is read; decoding or parsing it would
    # hold a second copy and pass 2 MiB (the other two files are 6 kB)
    assert peak < 2 << 20, peak
    # one fewer is accepted
    if key == "levels[2].tasks[62]":
        config.write_text(CONSTANT.replace(
            "[nipid]", "[[levels]]\n" + "".join(POSTURE.format(i) for i in range(62))
            + "[nipid]", 1))
        assert sum(len(level["tasks"]) for level in load_experiment(config).data["levels"]) \
            == 64


def test_a_parameter_of_more_than_10000_values_is_refused():
    params = {"nipid.eta_p": [float(v) for v in range(10_001)]}
    error, peak = _in_process(lambda: sweep_from_dict(_grid(params), "s.toml"))
    assert "'grid[0].parameters.nipid.eta_p': must be a list of 1 to 10000 values" in str(error)
    # refused before the runs are built: building the 10 000 runs of one value fewer takes
    # about 22 MB (a refusal about 0.1 MB)
    tracemalloc.start()
    try:
        built = sweep_from_dict(_grid({"nipid.eta_p": params["nipid.eta_p"][:-1]}), "s.toml")
        building = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(built.runs) == 10_000
    assert peak < 2 << 20 and peak < building / 8, (peak, building)


def test_a_mesh_file_over_256_mib_is_refused(tmp_path):
    from pinodual import VisualizationError
    from pinodual.viz.meshes import MAX_MESH_BYTES, load_mesh

    big = tmp_path / "big.stl"
    with big.open("wb") as fh:
        fh.truncate(MAX_MESH_BYTES + 1)  # sparse: nothing of it is on the disk
    with pytest.raises(VisualizationError) as info:
        load_mesh(big, cache=tmp_path / "cache")
    assert str(info.value) == f"mesh {big}: larger than {MAX_MESH_BYTES} bytes"
