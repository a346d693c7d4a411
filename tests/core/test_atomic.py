"""One atomic write: a reader sees the old file or the new one, never half of one."""

from __future__ import annotations

import os
import stat

import pytest

from savo_gui.core.atomic import atomic_open, atomic_path, atomic_write


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "cost.json"
    p.write_text("old")
    for writer in ("bytes", "path", "open"):
        with pytest.raises(RuntimeError), monkeypatch.context() as m:
            if writer == "bytes":  # the disk fills as the data is flushed

                def full(fd):
                    raise RuntimeError("no space")

                m.setattr(os, "fsync", full)
                atomic_write(p, b"new")
            elif writer == "path":
                with atomic_path(p) as tmp:
                    tmp.write_text("half")
                    raise RuntimeError
            else:
                with atomic_open(p) as fh:
                    fh.write("half")
                    raise RuntimeError
        assert p.read_text() == "old", writer
        assert sorted(x.name for x in tmp_path.iterdir()) == ["cost.json"], writer


def test_a_temporary_path_keeps_the_suffixes_writers_pick_formats_by(tmp_path):
    with atomic_path(tmp_path / "tree_territories.nii.gz") as tmp:
        assert tmp.name.endswith(".nii.gz") and tmp.parent == tmp_path
        tmp.write_bytes(b"x")
    assert (tmp_path / "tree_territories.nii.gz").read_bytes() == b"x"


def test_new_files_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write(tmp_path / "a", b"1")
        with atomic_path(tmp_path / "b.png") as tmp:
            tmp.write_bytes(b"2")
        with atomic_open(tmp_path / "c.csv") as fh:
            fh.write("3")
    finally:
        os.umask(old)
    for name in ("a", "b.png", "c.csv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o640, name
