"""`methods.fsutil`: atomic file writes and the atomic folder swap."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from methods.fsutil import atomic_dir, atomic_open, atomic_save_npz, atomic_write_bytes, atomic_write_text


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_file_writes_replace_the_content_with_mode_0644_and_leave_no_temp_file(tmp_path, umask_022):
    path = tmp_path / "sub" / "a.txt"
    assert atomic_write_text(path, "one") == path
    atomic_write_text(path, "two", fsync=True)
    assert path.read_text() == "two" and _mode(path) == 0o644
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01" and _mode(tmp_path / "b.bin") == 0o644
    atomic_save_npz(tmp_path / "c.npz", x=np.arange(3))
    with np.load(tmp_path / "c.npz") as z:
        np.testing.assert_array_equal(z["x"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.bin", "c.npz", "sub"]
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["a.txt"]


def test_a_failed_file_write_keeps_the_old_file_and_no_temp_file(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_open(path, "w") as handle:
            handle.write("half")
            raise RuntimeError("boom")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_folder_swap_replaces_the_content_with_mode_0755(tmp_path, umask_022):
    target = tmp_path / "ds"
    with atomic_dir(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".ds.tmp-") and not target.exists()
        (tmp / "new.txt").write_text("new")
    assert [p.name for p in target.iterdir()] == ["new.txt"] and _mode(target) == 0o755
    with atomic_dir(target) as tmp:
        (tmp / "newer.txt").write_text("newer")
    assert [p.name for p in target.iterdir()] == ["newer.txt"]  # replaced whole, old files gone
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]  # no temp or trash folder left


def test_a_failed_folder_write_leaves_the_old_folder_intact_and_no_temp_folder(tmp_path):
    target = tmp_path / "ds"
    target.mkdir()
    (target / "keep.txt").write_text("previous")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_dir(target) as tmp:
            (tmp / "partial.txt").write_text("half")
            raise RuntimeError("disk full")
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]
    assert [p.name for p in target.iterdir()] == ["keep.txt"] and (target / "keep.txt").read_text() == "previous"
    with pytest.raises(RuntimeError):
        with atomic_dir(tmp_path / "fresh"):
            raise RuntimeError("no")
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]  # a failed new folder leaves nothing


def test_a_failed_swap_puts_the_old_folder_back(tmp_path, monkeypatch):
    target = tmp_path / "ds"
    target.mkdir()
    (target / "keep.txt").write_text("previous")
    real_replace = os.replace

    def fail_second(src, dst):
        if ".tmp-" in str(src) and not str(src).endswith("-old") and str(dst) == str(target):  # tmp -> target
            raise OSError("rename failed")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", fail_second)
    with pytest.raises(OSError, match="rename failed"):
        with atomic_dir(target) as tmp:
            (tmp / "new.txt").write_text("new")
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["ds"] and [p.name for p in target.iterdir()] == ["keep.txt"]
