"""The bundle, built and started as a user would (opt-in: it builds for many minutes).

    SAVO_TEST_BUNDLE=1 .venv/bin/python -m pytest tests/packaging/test_packaging_bundle.py -v

clones the committed HEAD of this repository into a temporary folder, runs
``bash packaging/build`` there (a fresh virtual environment, PyInstaller, the bundle and its
.tar.gz: docs/packaging.md gives the measured time), unpacks the .tar.gz into another folder
(whose name has a space) and runs the bundle from it with an environment that has no Python
on PATH and a fresh home: ``savo --version``, the GUI's first start (splash, the shipped
kernels loaded, main window on the demo) under its own Xvfb, a second start, a demo anneal
from the command line, and a first start of the command line in another fresh home (time to
the tree). ``SAVO_TEST_BUNDLE=path/to/SAVO-Studio-*.tar.gz`` tests a built .tar.gz
instead of building one.

Screenshots and a summary (sizes, times) go to ``SAVO_TEST_BUNDLE_OUT`` (default
``packaging/dist/bundle-check/``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import numpy as np
import pytest
from packaging_helpers import ROOT

from savo_gui import __version__

WHAT = os.environ.get("SAVO_TEST_BUNDLE", "")
OUT = Path(os.environ.get("SAVO_TEST_BUNDLE_OUT", ROOT / "packaging" / "dist" / "bundle-check"))
SCREEN = (1600, 1000)

pytestmark = [
    pytest.mark.skipif(
        not WHAT,
        reason="builds the bundle (about 13 min): set SAVO_TEST_BUNDLE=1 (docs/packaging.md)",
    ),
    pytest.mark.slow,
    pytest.mark.gui,
    pytest.mark.timeout(3600),
]

SUMMARY: dict = {}


def _save_summary() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "summary.json").write_text(json.dumps(SUMMARY, indent=2) + "\n", encoding="utf-8")


# --- building and unpacking -----------------------------------------------------------------


@pytest.fixture(scope="module")
def tarball(tmp_path_factory) -> Path:
    if WHAT != "1":
        path = Path(WHAT).resolve()
        assert path.is_file() and path.name.endswith(".tar.gz"), f"not a .tar.gz: {WHAT}"
        return path
    src = tmp_path_factory.mktemp("clone") / "savo"
    subprocess.run(["git", "clone", "--quiet", "--no-local", str(ROOT), str(src)], check=True)
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    venv_bin = str(ROOT / ".venv" / "bin")
    env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep) if p != venv_bin)
    t0 = time.monotonic()
    r = subprocess.run(
        ["bash", "packaging/build"], cwd=src, env=env, capture_output=True, text=True
    )
    SUMMARY["build_seconds"] = round(time.monotonic() - t0)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "build.log").write_text(r.stdout + r.stderr, encoding="utf-8")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-5000:]
    report = json.loads((src / "packaging" / "dist" / "build-report.json").read_text())
    SUMMARY["build_report"] = report
    _save_summary()
    return src / report["tarball"]


@pytest.fixture(scope="module")
def bundle(tarball, tmp_path_factory) -> Path:
    dest = tmp_path_factory.mktemp("unpacked") / "Applications folder"
    dest.mkdir()
    with tarfile.open(tarball) as tf:
        tf.extractall(dest, filter="tar")
    folder = dest / "SAVO-Studio"
    SUMMARY["tarball_bytes"] = tarball.stat().st_size
    SUMMARY["bundle_bytes"] = sum(
        p.lstat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink()
    )
    _save_summary()
    return folder


@pytest.fixture(scope="module")
def user(tmp_path_factory) -> dict:
    """A user's environment with no Python anywhere on PATH and an empty home."""
    base = tmp_path_factory.mktemp("user")
    (base / "bin").mkdir()
    (base / "home").mkdir()
    run = base / "run"
    run.mkdir(mode=0o700)
    env = {
        "HOME": str(base / "home"),
        "PATH": str(base / "bin"),
        "LANG": "C.UTF-8",
        "XDG_RUNTIME_DIR": str(run),
    }
    for name in ("python", "python3"):
        assert shutil.which(name, path=env["PATH"]) is None
    return env


@pytest.fixture(scope="module")
def display():
    """A display of our own, big enough for the main window, on a number far from those
    other sessions on the machine use (-displayfd hands out the lowest free one, which a
    neighbour's cleanup may pull away)."""
    if shutil.which("Xvfb") is None:
        pytest.skip("no Xvfb")
    free = [
        n
        for n in range(300, 400)
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists()
    ]
    number = free[os.getpid() % len(free)]
    proc = subprocess.Popen(
        ["Xvfb", f":{number}", "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24", "-nolisten", "tcp"],
        stderr=subprocess.DEVNULL,
    )
    t0 = time.monotonic()
    while not Path(f"/tmp/.X11-unix/X{number}").exists():
        assert proc.poll() is None, f"Xvfb :{number} did not start"
        assert time.monotonic() - t0 < 30, f"Xvfb :{number} did not start in 30 s"
        time.sleep(0.2)
    yield f":{number}"
    proc.terminate()
    proc.wait(10)


def _screenshot(display: str, path: Path) -> np.ndarray:
    from PIL import Image

    subprocess.run(
        ["import", "-display", display, "-window", "root", str(path)],
        check=True,
        capture_output=True,
    )
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _demo_slices_shown(img: np.ndarray) -> bool:
    """The slice views show the demo: many grey-matter (orange) and white-matter (blue)
    overlay pixels, far more than the splash screen's icon holds."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange = (r - b > 60) & (r > 90) & (g > b)
    blue = (b - r > 60) & (b > 90)
    return orange.sum() > 20_000 and blue.sum() > 8_000


def _3d_view_drawn(img: np.ndarray) -> int:
    """Pixels of the demo hemisphere's shaded surface in the 3-D view's place (drawn by VTK
    through OpenGL): grey shades away from the view's background colour (its most frequent
    colour, whatever the theme). A view VTK could not draw is one flat colour: 0."""
    h, w, _ = img.shape
    region = img[int(0.05 * h) : int(0.92 * h), int(0.46 * w) : int(0.84 * w)]
    colours, counts = np.unique(region.reshape(-1, 3), axis=0, return_counts=True)
    background = colours[counts.argmax()].mean()
    grey = region.mean(-1)
    sat = region.max(-1) - region.min(-1)
    return int(((np.abs(grey - background) > 8) & (sat < 25)).sum())


def _start_gui(bundle: Path, user: dict, display: str, log: Path, cwd: Path):
    env = dict(user, DISPLAY=display)
    fh = log.open("w")
    proc = subprocess.Popen(
        [str(bundle / "savo-gui")], env=env, cwd=cwd, stdout=fh, stderr=subprocess.STDOUT
    )
    return proc, fh


def _wait_for_demo_window(proc, display: str, shot: Path, timeout_s: float):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        assert proc.poll() is None, f"savo-gui exited with {proc.returncode}"
        img = _screenshot(display, shot)
        if _demo_slices_shown(img):
            time.sleep(3)  # let the 3-D view finish its first render
            return time.monotonic() - t0, _screenshot(display, shot)
        time.sleep(2)
    raise AssertionError(f"no main window on the demo after {timeout_s:.0f} s")


def _stop(proc, fh) -> None:
    proc.terminate()
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)
    fh.close()


# --- the checks ---------------------------------------------------------------------------------


def test_bundle_holds_both_programs_the_demo_its_notices_and_the_desktop_entry(bundle):
    assert os.access(bundle / "savo", os.X_OK)
    assert (bundle / "savo-gui").is_symlink() and os.readlink(bundle / "savo-gui") == "savo"
    demo = bundle / "_internal" / "resources" / "demo"
    for name in ("demo.json", "LICENSE-MNI.txt", "LICENSE-angiogram.txt"):
        assert (demo / name).is_file(), name
    desktop = bundle / "share" / "applications" / "savo-studio.desktop"
    if shutil.which("desktop-file-validate"):
        subprocess.run(["desktop-file-validate", str(desktop)], check=True)
    for size in (16, 32, 48, 128, 256):
        assert (bundle / f"share/icons/hicolor/{size}x{size}/apps/savo-studio.png").is_file()
    assert os.access(bundle / "install-desktop-entry", os.X_OK)
    # the kernels, compiled at build time for a generic CPU (packaging/build)
    assert list((bundle / "_internal" / "kernel-cache").glob("savo-*/core_*/loop.anneal-*.nbi"))


def test_bundle_is_lean_no_test_suites_no_unused_qt(bundle):
    internal = bundle / "_internal"
    test_suites = [
        str(p.relative_to(internal))
        for p in internal.rglob("test_*.py")
        if "tests" in p.relative_to(internal).parts
    ]
    assert not test_suites, test_suites[:10]
    names = {p.name for p in internal.rglob("*")}
    for unwanted in (
        "libQt6WebEngineCore.so.6",
        "libQt6Quick.so.6",
        "libQt6Qml.so.6",
        "libQt6Pdf.so.6",
        "libqwayland.so",
        "libqgtk3.so",
        "QtQml.abi3.so",
    ):
        assert unwanted not in names, unwanted
    assert not any(n.startswith("libviskores") for n in names), "VTK's accelerators came in"
    assert SUMMARY["bundle_bytes"] < 1300 * 2**20, "the bundle grew past 1.3 GiB"


def test_savo_version_runs_from_the_bundle_without_python_on_path(bundle, user, tmp_path):
    for program in ("savo", "savo-gui"):
        r = subprocess.run(
            [str(bundle / program), "--version"],
            env=user,
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip() == f"{program} {__version__}"
        assert "First start" not in r.stderr  # printing a version compiles nothing


@pytest.fixture(scope="module")
def first_start(bundle, user, display, tmp_path_factory):
    """The GUI's first start: its log, the time to the main window, and the screenshots."""
    OUT.mkdir(parents=True, exist_ok=True)
    cwd = tmp_path_factory.mktemp("cwd1")
    log = OUT / "first-start.log"
    proc, fh = _start_gui(bundle, user, display, log, cwd)
    t0 = time.monotonic()
    try:
        while "First start" not in log.read_text() and time.monotonic() - t0 < 120:
            assert proc.poll() is None, log.read_text()[-3000:]
            time.sleep(0.5)
        time.sleep(2)
        splash = _screenshot(display, OUT / "first-start-splash.png")
        _, main = _wait_for_demo_window(proc, display, OUT / "main-window.png", 900)
    finally:
        _stop(proc, fh)
    SUMMARY["first_start_to_window_seconds"] = round(time.monotonic() - t0)
    _save_summary()
    return {"log": log.read_text(), "splash": splash, "main": main}


def _shipped(bundle: Path) -> list[str]:
    return sorted(p.name for p in (bundle / "_internal" / "kernel-cache").rglob("*.nbc"))


def test_first_start_loads_the_shipped_kernels_with_a_splash_then_opens_the_demo(
    first_start, bundle, user
):
    log = first_start["log"]
    assert "First start: loading the optimisation kernels compiled with SAVO Studio" in log
    ready = re.search(r"kernels ready in (\d+) s", log)
    assert ready, log[-3000:]
    SUMMARY["first_start_kernels_seconds"] = int(ready.group(1))
    _save_summary()
    splash = first_start["splash"]
    h, w, _ = splash.shape
    centre = splash[h // 2 - 40 : h // 2 + 40, w // 2 - 100 : w // 2 + 100]
    assert (np.abs(centre - [0x14, 0x23, 0x3A]).sum(-1) < 30).mean() > 0.5, "no splash"
    assert _demo_slices_shown(first_start["main"])
    assert _3d_view_drawn(first_start["main"]) > 20_000, "the 3-D view shows no hemisphere"
    for problem in ("Traceback", "Could not load the Qt platform plugin", "Cannot load library"):
        assert problem not in log, log[-3000:]
    cache = Path(user["HOME"]) / ".cache" / "savo-studio" / "numba"
    assert list(cache.glob("warm-*.json"))
    # the shipped kernels, copied; nothing compiled besides
    assert sorted(p.name for p in cache.rglob("*.nbc")) == _shipped(bundle)


def test_second_start_opens_without_compiling(first_start, bundle, user, display, tmp_path):
    log = OUT / "second-start.log"
    proc, fh = _start_gui(bundle, user, display, log, tmp_path)
    try:
        seconds, _ = _wait_for_demo_window(proc, display, OUT / "second-start.png", 300)
    finally:
        _stop(proc, fh)
    SUMMARY["second_start_to_window_seconds"] = round(seconds)
    _save_summary()
    assert "First start" not in log.read_text()


def test_demo_anneal_from_the_bundle_uses_the_warm_cache(first_start, bundle, user, tmp_path):
    cache = Path(user["HOME"]) / ".cache" / "savo-studio" / "numba"
    before = sorted(p.name for p in cache.rglob("*.nbc"))
    r = subprocess.run(
        [
            str(bundle / "savo"),
            "run",
            "--demo",
            "--n-end",
            "32",
            "--steps",
            "2e4",
            "--out",
            str(tmp_path / "run"),
        ],
        env=user,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "First start" not in r.stderr
    assert (tmp_path / "run" / "tree.csv").is_file()
    assert sorted(p.name for p in cache.rglob("*.nbc")) == before, "the run compiled kernels"


def test_a_first_start_of_the_command_line_shows_a_tree_in_seconds(bundle, tmp_path):
    """Another machine, as it were: a fresh home, ``savo run --demo`` straight away."""
    home = tmp_path / "home"
    home.mkdir()
    env = {"HOME": str(home), "PATH": str(tmp_path), "LANG": "C.UTF-8"}
    t0 = time.monotonic()
    r = subprocess.run(
        [str(bundle / "savo"), "run", "--demo", "--n-end", "64", "--steps", "1e5"]
        + ["--out", str(tmp_path / "run"), "--quiet"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    seconds = time.monotonic() - t0
    SUMMARY["cli_first_start_to_tree_seconds"] = round(seconds, 1)
    _save_summary()
    assert r.returncode == 0, r.stderr[-3000:]
    assert "First start: loading the optimisation kernels compiled with SAVO Studio" in r.stderr
    assert (tmp_path / "run" / "tree.csv").is_file()
    cache = home / ".cache" / "savo-studio" / "numba"
    assert sorted(p.name for p in cache.rglob("*.nbc")) == _shipped(bundle), "it compiled"


def test_summary_is_written(bundle):
    _save_summary()
    print(json.dumps(SUMMARY, indent=2), file=sys.stderr)
    assert (OUT / "summary.json").is_file()
