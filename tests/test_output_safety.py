"""Output safety: no user file is ever deleted, moved or hidden; inputs are read safely.

Every case states the exact outcome: exit status, the one line on stderr, and
the files on disk before and after (contents and modes, hidden entries too).
"""

import errno
import json
import os
import shutil
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from cli_util import assert_one_line, cli, snapshot

from pinodual import DualArm, ModelError, dual_arm_urdf
from pinodual.io import INCOMPLETE_MARKER, MANIFEST, check_output_dir, read_input_file
from pinodual.study.reproduce import default_experiment_dir

DATA = default_experiment_dir()
STUDY_RUN_FILES = {MANIFEST, "metrics.json", "model.urdf", "timeseries.csv"}
RUN_FILES = STUDY_RUN_FILES | {"errors.png"}  # pinodual run also draws the errors


def _run_args(cfg, out):
    return ["run", str(cfg), "--gains", "fixed", "--duration", "0.05", "--out", str(out)]


def _reproduce_args(exp_dir, out):
    return ["reproduce", "--experiments", str(exp_dir), "--out", str(out), "--duration", "0.05",
            "--seeds", "1", "--no-animation"]


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A run folder written by pinodual, copied into each test that needs one."""
    out = tmp_path_factory.mktemp("template") / "run"
    code, _, err = cli(*_run_args(DATA / "constant.toml", out))
    assert code == 0, err
    return out


@pytest.fixture
def scene(tmp_path, monkeypatch):
    """tmp_path as the working folder, with the experiments in proj/exp/."""
    exp = tmp_path / "proj" / "exp"
    exp.mkdir(parents=True)
    for name in ("constant.toml", "sinusoidal.toml"):
        shutil.copy(DATA / name, exp / name)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _mkfifo(path):
    os.mkfifo(path)
    return path


def _socket_file(path):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(path))
    s.close()
    return path


def _at(name, dir_fd):
    """The path of ``name`` relative to an open folder (what os.replace(src_dir_fd=) sees)."""
    return Path(name) if dir_fd is None else Path(f"/proc/self/fd/{dir_fd}") / name


def _copy(template, dest):
    shutil.copytree(template, dest, symlinks=True)
    return dest


def _manifest(folder, data):
    (folder / MANIFEST).write_text(data if isinstance(data, str) else json.dumps(data))


# --- results folders that must be refused -------------------------------------------
def _user_dir(t, tpl, files):
    d = t / "out"
    d.mkdir()
    for name, text in files.items():
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).write_text(text)
    return "out"


def _pinodual_plus(t, tpl, extra):
    d = _copy(tpl, t / "out")
    extra(d)
    return "out"


REFUSED_DIRS = {
    "user_file": (lambda t, p: _user_dir(t, p, {"thesis.tex": "chapter 1"}),
                  "--out out holds files pinodual did not write (e.g. thesis.tex); "
                  "choose a new folder or remove it"),
    "user_file_nested": (lambda t, p: _user_dir(t, p, {"sub/notes.txt": "x"}), "(e.g. sub)"),
    "hidden_user_file": (lambda t, p: _user_dir(t, p, {".notes": "x"}), "(e.g. .notes)"),
    "user_file_named_like_ours": (lambda t, p: _user_dir(t, p, {"metrics.json": "{}"}),
                                  "(e.g. metrics.json)"),
    "pinodual_plus_user_file": (
        lambda t, p: _pinodual_plus(t, p, lambda d: (d / "thesis.tex").write_text("x")),
        "(e.g. thesis.tex)"),
    "pinodual_plus_empty_dir": (lambda t, p: _pinodual_plus(t, p, lambda d: (d / "figs").mkdir()),
                                "(e.g. figs)"),
    "pinodual_plus_nested_file": (
        lambda t, p: _pinodual_plus(t, p, lambda d: ((d / "figs").mkdir(),
                                                     (d / "figs" / "a.png").write_bytes(b"png"))),
        "(e.g. figs)"),
    "pinodual_plus_symlink": (
        lambda t, p: _pinodual_plus(t, p, lambda d: (d / "link").symlink_to("/etc/hostname")),
        "(e.g. link)"),
    "pinodual_plus_fifo": (lambda t, p: _pinodual_plus(t, p, lambda d: _mkfifo(d / "pipe")),
                           "(e.g. pipe)"),
    "pinodual_plus_foreign_incomplete": (
        lambda t, p: _pinodual_plus(t, p, lambda d: (d / INCOMPLETE_MARKER).write_text("notes")),
        "(e.g. INCOMPLETE)"),
    "manifest_misses_a_file": (
        lambda t, p: _pinodual_plus(t, p, lambda d: _manifest(
            d, {"pinodual": "0.1.0", "files": ["errors.png", "metrics.json", "model.urdf"]})),
        "(e.g. timeseries.csv)"),
    # with no valid manifest every file is foreign; the first is the run's errors.png
    "manifest_not_json": (lambda t, p: _pinodual_plus(t, p, lambda d: _manifest(d, "{")),
                          "(e.g. errors.png)"),
    "manifest_a_list": (lambda t, p: _pinodual_plus(t, p, lambda d: _manifest(d, [])),
                        "(e.g. errors.png)"),
    "manifest_without_version": (
        lambda t, p: _pinodual_plus(t, p, lambda d: _manifest(
            d, {"files": ["errors.png", "metrics.json", "model.urdf", "timeseries.csv"]})),
        "(e.g. errors.png)"),
    "manifest_files_not_a_list": (
        lambda t, p: _pinodual_plus(t, p, lambda d: _manifest(
            d, {"pinodual": "0.1.0", "files": "metrics.json"})),
        "(e.g. errors.png)"),
    "manifest_escapes_with_dotdot": (
        lambda t, p: _pinodual_plus(t, p, lambda d: (
            (d / "x.txt").write_text("mine"),
            _manifest(d, {"pinodual": "0.1.0",
                          "files": ["errors.png", "metrics.json", "model.urdf", "timeseries.csv",
                                    "a/../x.txt"]}))),
        "(e.g. x.txt)"),
    "manifest_is_a_folder": (
        lambda t, p: (_user_dir(t, p, {}), (t / "out" / MANIFEST).mkdir())[0],
        f"(e.g. {MANIFEST})"),
    "experiment_folder": (lambda t, p: "proj/exp", "(e.g. constant.toml)"),
    "parent_of_experiment_folder": (lambda t, p: "proj", "(e.g. exp)"),
    "dot": (lambda t, p: ".", "--out .: give the results folder a name of its own"),
    "dot_slash": (lambda t, p: "./", "not '.', '..' or '/'"),
    "dotdot": (lambda t, p: "..", "not '.', '..' or '/'"),
    "sub_dotdot": (lambda t, p: "proj/..", "--out proj/..: give the results folder"),
    "exp_dotdot_slash": (lambda t, p: "proj/exp/../", "not '.', '..' or '/'"),
    "root": (lambda t, p: "/", "not '.', '..' or '/'"),
    "empty": (lambda t, p: "", "argument --out: empty path"),
    "regular_file": (lambda t, p: ((t / "notes.txt").write_text("x"), "notes.txt")[1],
                     "--out notes.txt is a file, not a folder; choose a new folder"),
    "the_experiment_file": (lambda t, p: "proj/exp/constant.toml", "is a file, not a folder"),
    "symlink_to_pinodual_folder": (
        lambda t, p: (_copy(p, t / "real"), (t / "out").symlink_to("real"), "out")[2],
        "--out out is a symbolic link"),
    "symlink_to_empty_folder": (
        lambda t, p: ((t / "real").mkdir(), (t / "out").symlink_to("real"), "out")[2],
        "is a symbolic link"),
    "dangling_symlink": (lambda t, p: ((t / "out").symlink_to("nowhere"), "out")[1],
                         "is a symbolic link"),
    "fifo": (lambda t, p: (_mkfifo(t / "out"), "out")[1], "--out out is a FIFO, not a folder"),
    "socket": (lambda t, p: (_socket_file(t / "out"), "out")[1], "is a socket, not a folder"),
    "dev_null": (lambda t, p: "/dev/null", "--out /dev/null is a device, not a folder"),
    "below_a_file": (lambda t, p: ((t / "notes.txt").write_text("x"), "notes.txt/run")[1],
                     "--out notes.txt/run: Not a directory (ENOTDIR)"),
}


@pytest.mark.parametrize("command", ["run", "reproduce"])
@pytest.mark.parametrize("case", sorted(REFUSED_DIRS))
def test_results_folder_refused_and_left_untouched(scene, template, command, case):
    setup, fragment = REFUSED_DIRS[case]
    out = setup(scene, template)
    before = snapshot(scene)
    null_before = os.stat("/dev/null").st_mode
    args = (_run_args("proj/exp/constant.toml", out) if command == "run"
            else _reproduce_args("proj/exp", out))
    code, stdout, err = cli(*args)
    assert code == 2
    assert stdout == ""
    assert_one_line(err, fragment=fragment)
    assert snapshot(scene) == before
    assert os.stat("/dev/null").st_mode == null_before


# --- results folders that may be used -----------------------------------------------
def _drop_files(t, p):
    d = _copy(p, t / "out")
    (d / "timeseries.csv").unlink()
    return "out"


ACCEPTED_DIRS = {
    "new": (lambda t, p: "out", "out"),
    "new_with_parents": (lambda t, p: "a/b/out", "a/b/out"),
    "new_trailing_slash": (lambda t, p: "out/", "out"),
    "empty_folder": (lambda t, p: ((t / "out").mkdir(), "out")[1], "out"),
    "empty_folder_trailing_slash": (lambda t, p: ((t / "out").mkdir(), "out/")[1], "out"),
    "pinodual_run_folder": (lambda t, p: (_copy(p, t / "out"), "out")[1], "out"),
    "pinodual_folder_missing_a_file": (_drop_files, "out"),
}


@pytest.mark.parametrize("case", sorted(ACCEPTED_DIRS))
def test_results_folder_written_with_a_manifest(scene, template, case):
    setup, folder = ACCEPTED_DIRS[case]
    out = setup(scene, template)
    top = folder.split("/")[0]
    before = {k: v for k, v in snapshot(scene).items() if k.split("/")[0] != top}
    code, stdout, err = cli(*_run_args("proj/exp/constant.toml", out))
    assert (code, err) == (0, "")
    assert stdout.startswith(f"wrote {folder}: primary final")
    target = scene / folder
    assert {p.name for p in target.iterdir()} == RUN_FILES
    manifest = json.loads((target / MANIFEST).read_text())
    assert manifest == {"pinodual": "0.1.0", "files": sorted(RUN_FILES - {MANIFEST})}
    after = {k: v for k, v in snapshot(scene).items() if k.split("/")[0] != top}
    assert after == before  # no .partial, no .old, nothing else touched
    model = DualArm.from_urdf(target / "model.urdf")
    assert model.nq == 14


def test_reproduce_replaces_its_own_folder_and_keeps_user_files(tmp_path):
    from pinodual.study.experiments import load_experiment, make_arm
    from pinodual.study.reproduce import reproduce

    out = tmp_path / "results"
    reproduce(out, duration=0.05, seeds=1, animate=False, gains=("fixed",))
    listed = set(json.loads((out / MANIFEST).read_text())["files"])
    on_disk = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    assert on_disk - listed == {MANIFEST}
    for run in ("constant-fixed", "sinusoidal-fixed"):
        assert {p.name for p in (out / run).iterdir()} == STUDY_RUN_FILES
        cfg = json.loads((out / run / "metrics.json").read_text())["config"]
        assert (out / run / "model.urdf").read_bytes() == make_arm(cfg).urdf
    assert cfg == load_experiment(DATA / "sinusoidal.toml").resolved("fixed") | {
        "duration": 0.05, "simulation": cfg["simulation"]}
    # a run into one of its run folders, then the study again over the whole
    code, _, err = cli(*_run_args(DATA / "constant.toml", out / "constant-fixed"))
    assert (code, err) == (0, "")
    reproduce(out, duration=0.05, seeds=1, animate=False, gains=("fixed",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]
    (out / "constant-fixed" / "my-plot.png").write_bytes(b"mine")
    before = snapshot(tmp_path)
    code, stdout, err = cli(*_reproduce_args(DATA, out))
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment="--out " + str(out) + " holds files pinodual did not write "
                                   "(e.g. constant-fixed/my-plot.png)")
    assert snapshot(tmp_path) == before


# --- stale partial folders of interrupted runs ----------------------------------------
def _dead_pid():
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def _partial(t, name=".out.dead1234.partial", marker=None):
    d = t / name
    d.mkdir()
    (d / "timeseries.csv").write_text("t\n0\n")
    if marker is not None:
        (d / INCOMPLETE_MARKER).write_text(marker)
    return d


def _ours(pid, host=None):
    return (f"pinodual: this folder was not completely written\npid {pid}\n"
            f"host {host or socket.gethostname()}\n")


STALE = {
    "dead_writer": (lambda t: _partial(t, marker=_ours(_dead_pid())), False),
    "older_pinodual_marker": (
        lambda t: _partial(t, marker="this folder was not completely written\n"), False),
    "live_writer": (lambda t: _partial(t, marker=_ours(1)), True),
    "this_process": (lambda t: _partial(t, marker=_ours(os.getpid())), True),
    "other_host": (lambda t: _partial(t, marker=_ours(_dead_pid(), "elsewhere.example")), True),
    "unreadable_pid": (lambda t: _partial(t, marker=_ours("x")), True),
    "no_marker": (lambda t: _partial(t), True),
    "foreign_marker": (lambda t: _partial(t, marker="my own notes\n"), True),
    "marker_is_a_folder": (lambda t: (_partial(t), (t / ".out.dead1234.partial"
                                                    / INCOMPLETE_MARKER).mkdir())[0], True),
    "symlink_named_like_a_partial": (
        lambda t: (_partial(t, "real", _ours(_dead_pid())),
                   (t / ".out.x.partial").symlink_to("real"))[0], True),
    "file_named_like_a_partial": (lambda t: (t / ".out.x.partial").write_text("x"), True),
    "other_results_name": (lambda t: _partial(t, ".other.x.partial", _ours(_dead_pid())), True),
    "user_folder_named_old": (lambda t: _partial(t, ".out.old"), True),
    "user_folder_named_like_ours_old": (lambda t: _partial(t, ".out.ab12cd34.old"), True),
}


@pytest.mark.parametrize("case", sorted(STALE))
def test_stale_partials_of_dead_pinodual_runs_are_removed_and_nothing_else(tmp_path, case):
    setup, kept = STALE[case]
    setup(tmp_path)
    before = snapshot(tmp_path)
    code, _, err = cli(*_run_args(DATA / "constant.toml", tmp_path / "out"))
    assert (code, err) == (0, "")
    after = {k: v for k, v in snapshot(tmp_path).items() if k != "out" and
             not k.startswith("out/")}
    if kept:
        assert after == before
    else:
        assert after == {k: v for k, v in before.items()
                         if not k.startswith(".out.dead1234.partial")}


# --- failures while writing or committing -------------------------------------------
def _oserror(code, text="default"):
    if code is None:
        return OSError()
    exc = OSError(code, os.strerror(code) if text == "default" else text)
    return exc


REASONS = {
    "enospc": (_oserror(errno.ENOSPC), "No space left on device (ENOSPC)"),
    "enospc_without_strerror": (_oserror(errno.ENOSPC, None), "No space left on device (ENOSPC)"),
    "eacces": (_oserror(errno.EACCES), "Permission denied (EACCES)"),
    "erofs": (_oserror(errno.EROFS), "Read-only file system (EROFS)"),
    "exdev": (_oserror(errno.EXDEV), "Invalid cross-device link (EXDEV)"),
    "ebusy": (_oserror(errno.EBUSY), "Device or resource busy (EBUSY)"),
    "bare_oserror": (_oserror(None), "OSError"),
}


@pytest.mark.parametrize("previous", ["absent", "absent_with_parents", "pinodual_folder"])
@pytest.mark.parametrize("reason", sorted(REASONS))
def test_failed_commit_leaves_no_partial_and_the_previous_folder(tmp_path, template,
                                                                 monkeypatch, reason, previous):
    exc, text = REASONS[reason]
    out = tmp_path / ("a/b/out" if previous == "absent_with_parents" else "out")
    if previous == "pinodual_folder":
        _copy(template, out)
    before = snapshot(tmp_path)
    real = os.replace

    def fake(src, dst, **kw):
        if str(src).endswith(".partial"):
            raise exc
        return real(src, dst, **kw)

    monkeypatch.setattr(os, "replace", fake)
    code, stdout, err = cli(*_run_args(DATA / "constant.toml", out))
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment=f"cannot write {out}: {text}")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("step", ["move_previous_aside", "rename_new_into_place"])
def test_failure_while_replacing_restores_the_previous_folder(tmp_path, template, monkeypatch,
                                                              step):
    out = _copy(template, tmp_path / "out")
    before = snapshot(tmp_path)
    real = os.replace
    calls = {"partial": 0}

    def fake(src, dst, **kw):
        if step == "move_previous_aside" and str(dst).endswith(".old"):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        if step == "rename_new_into_place" and str(src).endswith(".partial"):
            calls["partial"] += 1
            if calls["partial"] == 2:
                raise OSError(errno.EIO, os.strerror(errno.EIO))
        return real(src, dst, **kw)

    monkeypatch.setattr(os, "replace", fake)
    code, _, err = cli(*_run_args(DATA / "constant.toml", out))
    assert code == 2
    assert_one_line(err, fragment=f"cannot write {out}: Input/output error (EIO)")
    assert snapshot(tmp_path) == before


WRITE_FAILURES = {
    "fsync_enospc": ("fsync", _oserror(errno.ENOSPC, None), "No space left on device (ENOSPC)"),
    "fsync_edquot": ("fsync", _oserror(errno.EDQUOT), "Disk quota exceeded (EDQUOT)"),
    "fsync_eio": ("fsync", _oserror(errno.EIO), "Input/output error (EIO)"),
    "mkdir_eacces": ("mkdir", _oserror(errno.EACCES), "Permission denied (EACCES)"),
    "mkdir_erofs": ("mkdir", _oserror(errno.EROFS, None), "Read-only file system (EROFS)"),
}


@pytest.mark.parametrize("case", sorted(WRITE_FAILURES))
def test_write_failures_name_the_reason_and_leave_nothing(tmp_path, monkeypatch, case):
    name, exc, text = WRITE_FAILURES[case]
    real = getattr(os, name)

    def fake(*args, **kwargs):
        if name == "fsync" or str(args[0]).endswith(".partial"):
            raise exc
        return real(*args, **kwargs)

    monkeypatch.setattr(os, name, fake)
    code, _, err = cli(*_run_args(DATA / "constant.toml", tmp_path / "out"))
    assert code == 2
    line = assert_one_line(err, fragment=text)
    assert line.startswith("pinodual: error: cannot ")
    assert snapshot(tmp_path) == {}


@pytest.mark.parametrize("reason", sorted(REASONS))
def test_urdf_write_failure_keeps_the_previous_file(tmp_path, monkeypatch, reason):
    exc, text = REASONS[reason]
    out = tmp_path / "m.urdf"
    out.write_text("previous")
    before = snapshot(tmp_path)
    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(exc))
    code, _, err = cli("urdf", "--out", str(out))
    assert code == 2
    assert_one_line(err, fragment=f"cannot write {out}: {text}")
    assert snapshot(tmp_path) == before


# --- permissions follow the umask -------------------------------------------------
@pytest.mark.parametrize(("umask", "file_mode", "dir_mode"),
                         [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700), (0o002, 0o664, 0o775)])
def test_outputs_respect_the_umask(tmp_path, umask, file_mode, dir_mode):
    old = os.umask(umask)
    try:
        assert cli(*_run_args(DATA / "constant.toml", tmp_path / "run"))[0] == 0
        assert cli("urdf", "--out", str(tmp_path / "m.urdf"))[0] == 0
    finally:
        os.umask(old)
    tree = snapshot(tmp_path)
    assert tree["run"] == ("dir", dir_mode)
    for rel, entry in tree.items():
        if entry[0] == "file":
            assert entry[1] == file_mode, rel


def test_reproduce_folders_respect_the_umask(tmp_path):
    from pinodual.study.reproduce import reproduce

    old = os.umask(0o022)
    try:
        reproduce(tmp_path / "res", duration=0.05, seeds=1, animate=False, gains=("fixed",))
    finally:
        os.umask(old)
    for rel, entry in snapshot(tmp_path).items():
        assert entry[1] == (0o755 if entry[0] == "dir" else 0o644), rel


# --- reading inputs ------------------------------------------------------------------
def _big(t):
    p = t / "big"
    p.write_bytes(b"x" * 1001)
    return p


INPUTS = {
    "dev_zero": (lambda t: Path("/dev/zero"), "is a device, not a regular file"),
    "dev_null": (lambda t: Path("/dev/null"), "is a device, not a regular file"),
    "link_to_dev_zero": (lambda t: ((t / "l").symlink_to("/dev/zero"), t / "l")[1],
                         "is a device, not a regular file"),
    "folder": (lambda t: t, "is a directory, not a file"),
    "link_to_folder": (lambda t: ((t / "l").symlink_to(t), t / "l")[1],
                       "is a directory, not a file"),
    "missing": (lambda t: t / "none.toml", "file not found"),
    "dangling_link": (lambda t: ((t / "l").symlink_to("nowhere"), t / "l")[1], "file not found"),
    "socket": (lambda t: _socket_file(t / "s"), "is a socket, not a regular file"),
    "too_large": (_big, "file is larger than 1000 bytes"),
    "proc_file_with_size_0": (lambda t: Path("/proc/self/status"),
                              "file is larger than 1000 bytes"),
    "below_a_file": (lambda t: ((t / "f").write_text("x"), t / "f" / "x")[1],
                     "cannot read file (Not a directory (ENOTDIR))"),
}


@pytest.mark.parametrize("case", sorted(INPUTS))
def test_read_input_file_refuses(tmp_path, case):
    setup, text = INPUTS[case]
    path = setup(tmp_path)
    with pytest.raises(OSError) as info:
        read_input_file(path, 1000)
    assert info.value.strerror == text


@pytest.mark.parametrize("size", [0, 1, 999, 1000])
def test_read_input_file_reads_up_to_the_cap(tmp_path, size):
    path = tmp_path / "f"
    path.write_bytes(b"y" * size)
    assert read_input_file(path, 1000) == b"y" * size


def test_read_input_file_never_reads_more_than_the_cap_plus_one(tmp_path, monkeypatch):
    path = tmp_path / "f"
    path.write_bytes(b"z" * (10 << 20))
    real, total = os.read, {"n": 0}

    def counting(fd, n):
        data = real(fd, n)
        total["n"] += len(data)
        return data

    monkeypatch.setattr(os, "read", counting)
    with pytest.raises(OSError, match="larger than 1000 bytes"):
        read_input_file(path, 1000)
    assert total["n"] == 1001


def _in_thread(fn, fifo, guard=300.0):
    """Run ``fn`` in a thread; fail if it opens ``fifo`` for reading (there it would block).

    The kernel says whether a reader holds the FIFO open: a non-blocking open for
    writing fails (ENXIO) while nobody reads, and succeeds, releasing a reader
    blocked in its open, as soon as one does. So the verdict does not depend on
    how fast the machine is; ``guard`` [s] only ends a test that hangs otherwise.
    """
    box = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as exc:  # handed to the test
            box["error"] = exc

    th = threading.Thread(target=target, daemon=True)
    th.start()
    deadline = time.monotonic() + guard
    while th.is_alive():
        try:
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:  # ENXIO: no reader; ENOENT: no FIFO in this case
            pass
        else:
            os.close(fd)  # the reader gets end of file and returns
            th.join(guard)
            pytest.fail("a FIFO was opened for reading (it blocks until a writer comes)")
        if time.monotonic() > deadline:
            pytest.fail(f"did not return within {guard} s")
        th.join(0.02)
    return box


@pytest.mark.parametrize("via", ["direct", "symlink"])
@pytest.mark.parametrize("reader", ["read_input_file", "from_urdf", "dh", "experiment"])
def test_fifo_inputs_are_refused_without_blocking(tmp_path, reader, via):
    from pinodual import DHTable
    from pinodual.study.experiments import load_experiment

    fifo = _mkfifo(tmp_path / "pipe")
    path = fifo
    if via == "symlink":
        path = tmp_path / "link"
        path.symlink_to(fifo)
    fn = {"read_input_file": lambda: read_input_file(path, 1000),
          "from_urdf": lambda: DualArm.from_urdf(path),
          "dh": lambda: DHTable.from_toml(path),
          "experiment": lambda: load_experiment(path)}[reader]
    box = _in_thread(fn, fifo)
    assert "value" not in box
    assert "is a FIFO, not a regular file" in str(box["error"].strerror
                                                  if reader == "read_input_file"
                                                  else box["error"])


@pytest.mark.parametrize("command", ["urdf", "run"])
def test_cli_refuses_a_fifo_input_without_blocking(tmp_path, command):
    fifo = _mkfifo(tmp_path / "pipe")
    args = (["urdf", "--dh", str(fifo), "--out", str(tmp_path / "m.urdf")] if command == "urdf"
            else _run_args(fifo, tmp_path / "out"))
    proc = subprocess.run([sys.executable, "-m", "pinodual", *args], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert_one_line(proc.stderr, fragment=f"{fifo}: is a FIFO, not a regular file")
    assert sorted(os.listdir(tmp_path)) == ["pipe"]


CLI_INPUTS = {
    "dev_zero": (lambda t: "/dev/zero", "is a device, not a regular file"),
    "link_to_dev_zero": (lambda t: ((t / "l").symlink_to("/dev/zero"), str(t / "l"))[1],
                         "is a device, not a regular file"),
    "folder": (lambda t: str(t), "is a directory, not a file"),
    "socket": (lambda t: str(_socket_file(t / "s")), "is a socket, not a regular file"),
    "too_large": (lambda t: ((t / "big.toml").write_bytes(b"#" * (2 << 20)),
                             str(t / "big.toml"))[1], "file is larger than"),
    "empty_path": (lambda t: "", "empty path"),
}


@pytest.mark.parametrize("command", ["urdf", "run"])
@pytest.mark.parametrize("case", sorted(CLI_INPUTS))
def test_cli_refuses_bad_input_files(tmp_path, command, case):
    setup, fragment = CLI_INPUTS[case]
    src = setup(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    before = snapshot(tmp_path)
    args = (["urdf", "--dh", src, "--out", str(work / "m.urdf")] if command == "urdf"
            else _run_args(src, work / "out"))
    code, stdout, err = cli(*args)
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment=fragment)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("case", ["dev_zero", "folder", "socket", "missing"])
def test_from_urdf_refuses_bad_files(tmp_path, case):
    setup, text = INPUTS[case]
    with pytest.raises(ModelError, match=text):
        DualArm.from_urdf(setup(tmp_path))


# --- single output files: urdf --out, animate --out -----------------------------------
def _hardlink(src, dst):
    os.link(src, dst)
    return dst


URDF_OUT = {
    "folder": (lambda t: ((t / "d").mkdir(), "d")[1], "--out d is a directory; give a file name"),
    "folder_trailing_slash": (lambda t: ((t / "d").mkdir(), "d/")[1],
                              "--out d/: names a folder; give a file name inside it"),
    "new_folder_trailing_slash": (lambda t: "newdir/", "--out newdir/: names a folder"),
    "symlink_to_file": (lambda t: ((t / "real.urdf").write_text("mine"),
                                   (t / "m.urdf").symlink_to("real.urdf"), "m.urdf")[2],
                        "--out m.urdf is a symbolic link; pinodual only replaces regular files"),
    "dangling_symlink": (lambda t: ((t / "m.urdf").symlink_to("nowhere"), "m.urdf")[1],
                         "is a symbolic link"),
    "fifo": (lambda t: (_mkfifo(t / "m.urdf"), "m.urdf")[1], "--out m.urdf is a FIFO"),
    "socket": (lambda t: (_socket_file(t / "m.urdf"), "m.urdf")[1], "is a socket"),
    "dev_null": (lambda t: "/dev/null", "--out /dev/null is a device"),
    "the_dh_input": (lambda t: "t.toml", "--out t.toml is the input file t.toml"),
    "hardlink_to_the_dh_input": (lambda t: (_hardlink(t / "t.toml", t / "h.toml"), "h.toml")[1],
                                 "--out h.toml is the input file t.toml"),
    "empty": (lambda t: "", "argument --out: empty path"),
    "missing_folder": (lambda t: "no/m.urdf", "--out no/m.urdf: folder no does not exist"),
    "below_a_file": (lambda t: ((t / "f").write_text("x"), "f/m.urdf")[1],
                     "Not a directory (ENOTDIR)"),
}

DH = "[[joints]]\na = 0.3\nalpha = 0.0\nd = 0.1\n"


@pytest.mark.parametrize("case", sorted(URDF_OUT))
def test_urdf_out_refused(tmp_path, monkeypatch, case):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.toml").write_text(DH)
    setup, fragment = URDF_OUT[case]
    out = setup(tmp_path)
    before = snapshot(tmp_path)
    code, stdout, err = cli("urdf", "--dh", "t.toml", "--out", out)
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment=fragment)
    assert snapshot(tmp_path) == before
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("existing", [None, "old text", ""])
def test_urdf_out_replaces_a_regular_file(tmp_path, existing):
    out = tmp_path / "m.urdf"
    if existing is not None:
        out.write_text(existing)
    code, stdout, err = cli("urdf", "--out", str(out))
    assert (code, stdout, err) == (0, f"wrote {out}\n", "")
    assert out.read_bytes() == dual_arm_urdf()
    assert sorted(os.listdir(tmp_path)) == ["m.urdf"]


ANIMATE_OUT = {
    "timeseries": (lambda t: "run/timeseries.csv", "--out run/timeseries.csv is the input file"),
    "metrics": (lambda t: "run/metrics.json", "is the input file run/metrics.json"),
    "model": (lambda t: "run/model.urdf", "is the input file run/model.urdf"),
    "manifest": (lambda t: f"run/{MANIFEST}", "is the input file"),
    "dotdot_path_to_timeseries": (lambda t: "run/../run/timeseries.csv", "is the input file"),
    "hardlink_to_timeseries": (
        lambda t: (_hardlink(t / "run" / "timeseries.csv", t / "h.csv"), "h.csv")[1],
        "--out h.csv is the input file run/timeseries.csv"),
    "symlink_to_timeseries": (
        lambda t: ((t / "l.html").symlink_to("run/timeseries.csv"), "l.html")[1],
        "--out l.html is a symbolic link"),
    "the_run_folder": (lambda t: "run", "--out run is a directory"),
    "trailing_slash": (lambda t: "x.html/", "--out x.html/: names a folder"),
    "fifo": (lambda t: (_mkfifo(t / "a.html"), "a.html")[1], "is a FIFO"),
    "dev_null": (lambda t: "/dev/null", "is a device"),
    "empty": (lambda t: "", "argument --out: empty path"),
}


@pytest.mark.parametrize("case", sorted(ANIMATE_OUT))
def test_animate_out_refused(tmp_path, template, monkeypatch, case):
    monkeypatch.chdir(tmp_path)
    _copy(template, tmp_path / "run")
    setup, fragment = ANIMATE_OUT[case]
    out = setup(tmp_path)
    before = snapshot(tmp_path)
    code, stdout, err = cli("animate", "run", "--out", out)
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment=fragment)
    assert snapshot(tmp_path) == before


def test_check_output_dir_accepts_what_the_cli_accepts(tmp_path, template):
    _copy(template, tmp_path / "run")
    (tmp_path / "empty").mkdir()
    for name in ("run", "empty", "new", "a/b"):
        assert check_output_dir(tmp_path / name) == tmp_path / name


# --- concurrent writers and races -------------------------------------------------------
def test_concurrent_writers_both_commit_and_leave_no_partial(tmp_path):
    from pinodual.io import atomic_dir, atomic_write_text

    out = tmp_path / "out"
    with atomic_dir(out) as first:
        atomic_write_text(first / "x.txt", "first")
        with atomic_dir(out) as second:
            atomic_write_text(second / "x.txt", "second")
        assert (out / "x.txt").read_text() == "second"
    assert (out / "x.txt").read_text() == "first"
    assert sorted(os.listdir(tmp_path)) == ["out"]
    assert sorted(os.listdir(out)) == [MANIFEST, "x.txt"]


def test_user_folder_created_while_writing_is_kept(tmp_path):
    from pinodual import ResultsError
    from pinodual.io import atomic_dir, atomic_write_text

    out = tmp_path / "out"
    with pytest.raises(ResultsError, match="holds files pinodual did not write"), \
            atomic_dir(out) as tmp:
        atomic_write_text(tmp / "x.txt", "ours")
        out.mkdir()
        (out / "thesis.tex").write_text("mine")
    assert sorted(snapshot(tmp_path)) == ["out", "out/thesis.tex"]
    assert (out / "thesis.tex").read_text() == "mine"


def test_user_file_arriving_during_the_replacement_is_put_back(tmp_path, template,
                                                               monkeypatch):
    from pinodual import ResultsError
    from pinodual.io import atomic_dir, atomic_write_text

    out = _copy(template, tmp_path / "out")
    real = os.replace

    def racing(src, dst, **kw):
        if str(dst).endswith(".old"):
            (_at(src, kw.get("src_dir_fd")) / "thesis.tex").write_text("mine")
        return real(src, dst, **kw)

    with pytest.raises(ResultsError, match=r"\(e.g. thesis.tex\)"):
        with atomic_dir(out) as tmp:
            atomic_write_text(tmp / "x.txt", "ours")
            monkeypatch.setattr(os, "replace", racing)
    assert (out / "thesis.tex").read_text() == "mine"
    assert sorted(os.listdir(tmp_path)) == ["out"]
    assert sorted(os.listdir(out)) == sorted(RUN_FILES | {"thesis.tex"})


@pytest.mark.parametrize("kind", ["fifo", "link_to_dev_zero"])
def test_a_special_file_named_like_a_marker_is_never_opened(tmp_path, kind):
    partial = tmp_path / ".out.ab12cd34.partial"
    partial.mkdir()
    marker = partial / INCOMPLETE_MARKER
    if kind == "fifo":
        _mkfifo(marker)
    else:
        marker.symlink_to("/dev/zero")
    before = snapshot(tmp_path)
    box = _in_thread(lambda: cli(*_run_args(DATA / "constant.toml", tmp_path / "out")),
                     marker if kind == "fifo" else tmp_path / "unused")
    assert box["value"][0] == 0, box
    assert {k: v for k, v in snapshot(tmp_path).items() if not k.startswith("out")} == before


def test_an_interrupted_body_keeps_its_marked_partial(tmp_path):
    from pinodual.io import atomic_dir, atomic_write_text

    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt), atomic_dir(out) as tmp:
        atomic_write_text(tmp / "timeseries.csv", "t\n0\n")
        raise KeyboardInterrupt
    (partial,) = tmp_path.iterdir()
    assert partial.name.startswith(".out.") and partial.name.endswith(".partial")
    assert (partial / INCOMPLETE_MARKER).read_text() == (
        f"pinodual: this folder was not completely written\npid {os.getpid()}\n"
        f"host {socket.gethostname()}\nfiles written so far:\nfile \"timeseries.csv\"\n")
    assert sorted(os.listdir(partial)) == [INCOMPLETE_MARKER, "timeseries.csv"]


def test_marker_is_removed_only_after_the_final_rename(tmp_path, monkeypatch):
    real, seen = os.replace, []

    def watching(src, dst, **kw):
        if str(src).endswith(".partial"):
            seen.append(sorted(os.listdir(_at(src, kw.get("src_dir_fd")))))
        return real(src, dst, **kw)

    monkeypatch.setattr(os, "replace", watching)
    code, _, err = cli(*_run_args(DATA / "constant.toml", tmp_path / "out"))
    assert (code, err) == (0, "")
    assert seen == [sorted(RUN_FILES | {INCOMPLETE_MARKER})]
    assert sorted(os.listdir(tmp_path / "out")) == sorted(RUN_FILES)
