"""render_povray reports POV-Ray's progress as it renders, can be cancelled (POV-Ray stopped,
no picture left), and says how to install POV-Ray when it is missing."""

from __future__ import annotations

import os
import threading

import psutil
import pytest

from savo_gui.io.povray import (
    PovRayCancelled,
    PovRayError,
    find_povray,
    render_povray,
    write_povray_scene,
)


def _children() -> list[psutil.Process]:
    return [p for p in psutil.Process(os.getpid()).children(recursive=True) if p.name() == "povray"]


def test_progress_rises_to_one_as_povray_renders(tmp_path, y_tree, povray_exe):
    # large enough that the render outlasts several of render_povray's 0.1 s polls even on an
    # idle machine (at 1200 x 900 POV-Ray's 2 threads render in under 0.1 s: 0, then 1)
    scene = write_povray_scene(tmp_path / "y", y_tree, width=3000, height=2250)
    seen: list[float] = []
    png, _ = render_povray(scene, progress=seen.append)
    assert png.is_file()
    assert seen == sorted(seen) and seen[-1] == 1.0
    assert any(0.0 < f < 1.0 for f in seen)  # POV-Ray's own counts, not just the end


def test_a_cancelled_render_stops_povray_and_leaves_no_picture(tmp_path, y_tree, povray_exe):
    scene = write_povray_scene(tmp_path / "y", y_tree, width=6000, height=4500)
    scene.png_path.write_bytes(b"an older picture")
    cancel = threading.Event()
    started = threading.Event()

    def progress(fraction):
        if _children():
            started.set()

    t = threading.Thread(target=lambda: started.wait(60) and cancel.set())
    t.start()
    with pytest.raises(PovRayCancelled, match="cancelled"):
        render_povray(scene, progress=progress, cancel=cancel)
    t.join()
    assert started.is_set() and not _children()
    assert not scene.png_path.exists()


def test_a_missing_povray_names_the_package(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(PovRayError, match="apt-get install povray"):
        find_povray()
