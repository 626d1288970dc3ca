"""Results folders under attack: a swapped partial folder, files dropped into it, stale partials.

Every write into a results folder being built is made relative to its open
descriptor, and its manifest lists exactly what pinodual wrote. Each case
states the files on disk before and after.
"""

import json
import os
import socket
import subprocess

import pytest
from cli_util import assert_one_line, cli, snapshot

from pinodual import ResultsError
from pinodual.io import (
    INCOMPLETE_MARKER,
    MANIFEST,
    atomic_dir,
    atomic_write_text,
    check_output_dir,
    create_stream,
)
from pinodual.io import folders as folders_mod
from pinodual.study.reproduce import default_experiment_dir

DATA = default_experiment_dir()


def _user_folder(tmp_path):
    user = tmp_path / "user"
    user.mkdir()
    (user / "thesis.tex").write_text("mine")
    return user


def _swap_for_link(partial, target, aside):
    """Move the partial folder away and put a link to ``target`` under its name."""
    os.rename(partial, aside)
    os.symlink(target, partial)


def test_a_partial_folder_swapped_for_a_link_sends_nothing_through_the_link(tmp_path):
    user = _user_folder(tmp_path)
    before = snapshot(user)
    out = tmp_path / "out"
    with pytest.raises(ResultsError, match="moved or replaced while it was written"):
        with atomic_dir(out) as tmp:
            atomic_write_text(tmp / "a.txt", "1")
            _swap_for_link(tmp, user, tmp_path / "aside")
            atomic_write_text(tmp / "b.txt", "2")
            atomic_write_text(tmp / "sub" / "c.txt", "3")
    assert snapshot(user) == before
    assert not out.exists()
    # what pinodual wrote went into its own folder (moved aside) and was removed again
    assert sorted(os.listdir(tmp_path / "aside")) == []
    # the link is not pinodual's: left as it is
    links = [p for p in tmp_path.iterdir() if p.is_symlink()]
    assert len(links) == 1 and os.readlink(links[0]) == str(user)
    with pytest.raises(ResultsError, match="holds files pinodual did not write"):
        check_output_dir(user)


def test_a_subfolder_swapped_for_a_link_is_not_followed(tmp_path):
    user = _user_folder(tmp_path)
    before = snapshot(user)
    with pytest.raises(ResultsError, match=r"cannot write .*sub/d.txt"):
        with atomic_dir(tmp_path / "out") as tmp:
            atomic_write_text(tmp / "sub" / "c.txt", "3")
            _swap_for_link(tmp / "sub", user, tmp_path / "aside")
            atomic_write_text(tmp / "sub" / "d.txt", "4")
    assert snapshot(user) == before
    assert not (tmp_path / "out").exists()


def test_the_cli_refuses_a_partial_folder_swapped_after_its_creation(tmp_path, monkeypatch):
    user = _user_folder(tmp_path)
    before = snapshot(user)
    real = folders_mod._begin

    def swapping(*args, **kwargs):
        b = real(*args, **kwargs)
        if b.owner is None:
            _swap_for_link(b.path, user, tmp_path / "aside")
        return b

    monkeypatch.setattr(folders_mod, "_begin", swapping)
    out = tmp_path / "out"
    code, stdout, err = cli("run", str(DATA / "constant.toml"), "--gains", "fixed",
                            "--duration", "0.05", "--out", str(out))
    assert (code, stdout) == (2, "")
    assert_one_line(err, fragment="was moved or replaced while it was written")
    assert snapshot(user) == before
    assert not out.exists()
    monkeypatch.setattr(folders_mod, "_begin", real)
    # the next run into the user's folder refuses it: nothing of it is ever claimed
    code, _, err = cli("run", str(DATA / "constant.toml"), "--gains", "fixed",
                       "--duration", "0.05", "--out", str(user))
    assert code == 2
    assert_one_line(err, fragment="holds files pinodual did not write (e.g. thesis.tex)")
    assert snapshot(user) == before


def test_a_file_dropped_into_the_partial_folder_is_never_claimed(tmp_path):
    out = tmp_path / "out"
    with atomic_dir(out) as tmp:
        atomic_write_text(tmp / "a.txt", "1")
        (tmp / "notes.txt").write_text("mine")
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["files"] == ["a.txt"]
    assert (out / "notes.txt").read_text() == "mine"
    with pytest.raises(ResultsError, match=r"\(e.g. notes.txt\)"):
        check_output_dir(out)
    with pytest.raises(ResultsError, match=r"\(e.g. notes.txt\)"):
        with atomic_dir(out) as tmp:
            atomic_write_text(tmp / "a.txt", "2")
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "a.txt").read_text() == "1"


def test_a_failed_body_removes_only_what_pinodual_wrote(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="boom"), atomic_dir(out) as tmp:
        atomic_write_text(tmp / "a.txt", "1")
        atomic_write_text(tmp / "sub" / "b.txt", "2")
        (tmp / "notes.txt").write_text("mine")
        partial = tmp
        raise RuntimeError("boom")
    assert sorted(os.listdir(partial)) == ["notes.txt"]
    assert (partial / "notes.txt").read_text() == "mine"
    assert not out.exists()


def test_a_file_taken_by_someone_else_is_not_replaced(tmp_path):
    with pytest.raises(ResultsError, match="a file that pinodual did not write is in its place"):
        with atomic_dir(tmp_path / "out") as tmp:
            (tmp / "a.txt").write_text("mine")
            atomic_write_text(tmp / "a.txt", "ours")
    (partial,) = [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    assert (partial / "a.txt").read_text() == "mine"


def test_nested_results_folders_are_listed_in_the_outer_manifest(tmp_path):
    out = tmp_path / "out"
    with atomic_dir(out) as tmp:
        atomic_write_text(tmp / "summary.md", "s")
        with atomic_dir(tmp / "run") as run:
            atomic_write_text(run / "metrics.json", "{}")
            with create_stream(run / "journal.jsonl") as fh:
                fh.write("row\n")
    outer = json.loads((out / MANIFEST).read_text())["files"]
    inner = json.loads((out / "run" / MANIFEST).read_text())["files"]
    assert outer == ["run/.pinodual-manifest.json", "run/journal.jsonl", "run/metrics.json",
                     "summary.md"]
    assert inner == ["journal.jsonl", "metrics.json"]
    assert sorted(snapshot(out)) == [MANIFEST, "run", f"run/{MANIFEST}", "run/journal.jsonl",
                                     "run/metrics.json", "summary.md"]


def test_create_stream_refuses_paths_outside_a_folder_being_built(tmp_path):
    with pytest.raises(ResultsError, match="not inside a results folder being written"):
        create_stream(tmp_path / "journal.jsonl")
    assert list(tmp_path.iterdir()) == []


def _dead_pid():
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def test_a_stale_partial_loses_only_the_files_its_marker_lists(tmp_path):
    partial = tmp_path / ".out.dead5678.partial"
    (partial / "sub").mkdir(parents=True)
    (partial / "a.txt").write_text("ours")
    (partial / "sub" / "b.txt").write_text("ours")
    (partial / "notes.txt").write_text("mine")
    (partial / INCOMPLETE_MARKER).write_text(
        f"pinodual: this folder was not completely written\npid {_dead_pid()}\n"
        f"host {socket.gethostname()}\nfiles written so far:\nfile \"a.txt\"\n"
        "file \"sub/b.txt\"\n")
    with atomic_dir(tmp_path / "out") as tmp:
        atomic_write_text(tmp / "x.txt", "x")
    assert sorted(snapshot(partial)) == ["notes.txt"]
    assert (partial / "notes.txt").read_text() == "mine"


def test_a_stale_partial_whose_marker_lists_nothing_yet_keeps_other_files(tmp_path):
    partial = tmp_path / ".out.dead5678.partial"
    partial.mkdir()
    (partial / "notes.txt").write_text("mine")
    (partial / INCOMPLETE_MARKER).write_text(
        f"pinodual: this folder was not completely written\npid {_dead_pid()}\n"
        f"host {socket.gethostname()}\nfiles written so far:\n")
    with atomic_dir(tmp_path / "out") as tmp:
        atomic_write_text(tmp / "x.txt", "x")
    assert sorted(snapshot(partial)) == ["notes.txt"]


def test_an_interrupted_folder_lists_its_files_in_its_marker(tmp_path):
    with pytest.raises(KeyboardInterrupt), atomic_dir(tmp_path / "out") as tmp:
        atomic_write_text(tmp / "a.txt", "1")
        with atomic_dir(tmp / "run") as run:
            atomic_write_text(run / "m.json", "{}")
        raise KeyboardInterrupt
    text = (tmp / INCOMPLETE_MARKER).read_text()
    listed = [json.loads(line[5:]) for line in text.splitlines() if line.startswith("file ")]
    assert listed == ["a.txt", "run/.pinodual-manifest.json", "run/m.json"]
