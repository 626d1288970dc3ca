"""The mesh cache under damage: every bad entry is converted again, quickly and quietly."""

import io
import os
import threading
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pinodual.models.loading import package_dirs
from pinodual.viz import meshes as vm

ERD = package_dirs()[0] / "example-robot-data" / "robots"
PANDA_STL = ERD / "panda_description" / "meshes" / "collision" / "link7.stl"


@pytest.fixture
def converted(tmp_path):
    """A cache folder with the Panda's link 7 converted once, and the entry's path."""
    vm._MEMORY.clear()
    mesh = vm.load_mesh(PANDA_STL, cache=tmp_path)
    entry = tmp_path / f"{mesh.key}.npz"
    assert entry.is_file()
    return mesh, entry


def _npz(**arrays):
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _with(mesh, **changes):
    arrays = {"positions": mesh.positions, "faces": mesh.faces, "colors": mesh.colors,
              "lower": mesh.lower, "extent": mesh.extent,
              "source_triangles": np.int64(mesh.source_triangles)}
    arrays.update(changes)
    return _npz(**arrays)


DAMAGE = {
    "empty": lambda m, e: e.write_bytes(b""),
    "truncated": lambda m, e: e.write_bytes(e.read_bytes()[: len(e.read_bytes()) // 2]),
    "starts_like_a_zip": lambda m, e: e.write_bytes(b"PK\x03\x04" + b"\0" * 40),
    "not_a_zip": lambda m, e: e.write_bytes(b"not a zip file"),
    "fifo": lambda m, e: (e.unlink(), os.mkfifo(e)),
    "link_to_dev_zero": lambda m, e: (e.unlink(), e.symlink_to("/dev/zero")),
    "a_folder": lambda m, e: (e.unlink(), e.mkdir()),
    "huge_array_in_a_small_file": lambda m, e: e.write_bytes(_npz_bomb(m)),
    "float_positions_with_nan": lambda m, e: e.write_bytes(
        _with(m, positions=np.full(m.positions.shape, np.nan))),
    "nan_bounds": lambda m, e: e.write_bytes(_with(m, lower=np.full(3, np.nan))),
    "face_index_out_of_range": lambda m, e: e.write_bytes(
        _with(m, faces=m.faces + np.uint32(len(m.positions)))),
    "missing_member": lambda m, e: e.write_bytes(_npz(positions=m.positions)),
    "object_array": lambda m, e: e.write_bytes(_object_npz()),
}


def _npz_bomb(mesh):
    """A small compressed entry whose positions would unpack to about 2.4 GB."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            header, {"descr": "<u2", "fortran_order": False, "shape": (400_000_000, 3)})
        with z.open("positions.npy", "w", force_zip64=True) as fh:
            fh.write(header.getvalue())
            chunk = bytes(1 << 20)
            for _ in range(2400):
                fh.write(chunk)
    return buf.getvalue()


def _object_npz():
    buf = io.BytesIO()
    np.savez(buf, positions=np.array([object()] * 3, dtype=object))
    return buf.getvalue()


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_cache_entry_is_converted_again(converted, case):
    first, entry = converted
    DAMAGE[case](first, entry)
    vm._MEMORY.clear()
    box = {}

    def load():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            box["mesh"] = vm.load_mesh(PANDA_STL, cache=entry.parent)

    worker = threading.Thread(target=load, daemon=True)
    worker.start()
    worker.join(60)
    assert not worker.is_alive(), "reading the damaged entry blocked"
    again = box["mesh"]
    np.testing.assert_array_equal(again.positions, first.positions)
    np.testing.assert_array_equal(again.faces, first.faces)
    np.testing.assert_allclose(again.lower, first.lower, rtol=0, atol=0)


@pytest.mark.parametrize("value", ["relative/cache", ".", "cache"])
def test_a_relative_xdg_cache_home_is_ignored(tmp_path, monkeypatch, value):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", value)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert vm.cache_dir() == tmp_path / "home" / ".cache" / "pinodual" / "meshes"


def test_an_absolute_xdg_cache_home_is_used(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "c"))
    assert vm.cache_dir() == Path(tmp_path / "c" / "pinodual" / "meshes")
