"""The bundle's entry point: which program a name starts, when the kernels are compiled
first, and the runtime hook that puts numba's cache in the user's cache folder."""

from __future__ import annotations

import json
import os
import runpy
import subprocess
import sys

import pytest
from packaging_helpers import PACKAGING, ROOT


@pytest.mark.parametrize(
    ("argv0", "program"),
    [
        ("savo-gui", "gui"),
        ("/opt/SAVO-Studio/savo-gui", "gui"),
        ("/home/u/.local/bin/savo-gui", "gui"),
        ("savo", "cli"),
        ("/opt/SAVO-Studio/savo", "cli"),
        ("./anything-else", "cli"),
    ],
)
def test_the_name_the_bundle_is_started_by_picks_gui_or_cli(launcher, argv0, program):
    assert launcher.program(argv0) == program


@pytest.mark.parametrize(
    ("argv", "warm"),
    [
        ([], False),  # savo alone prints its help
        (["--version"], False),
        (["--help"], False),
        (["run", "--help"], False),
        (["run", "--demo"], True),
        (["--demo"], True),
        (["bench"], True),
    ],
)
def test_kernels_are_compiled_first_except_for_calls_that_only_print(
    launcher, tmp_path, argv, warm
):
    assert launcher.needs_warm_up(argv, tmp_path / "no-stamp.json") is warm


def test_no_warm_up_once_the_stamp_of_this_executable_exists(launcher, tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    exe = tmp_path / "savo"
    exe.write_bytes(b"build 1")
    stamp = launcher.warm_stamp(str(exe))
    assert stamp.parent == tmp_path / "cache"
    assert launcher.needs_warm_up(["run", "--demo"], stamp)
    launcher._write_stamp(stamp, 12.3)
    assert not launcher.needs_warm_up(["run", "--demo"], stamp)
    assert json.loads(stamp.read_text())["seconds"] == 12.3


def test_a_new_build_or_another_folder_warms_up_again(launcher, tmp_path, monkeypatch):
    # numba keys its cache on the executable's content and the kernels' folder
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    a = tmp_path / "a" / "savo"
    b = tmp_path / "b" / "savo"
    for exe in (a, b):
        exe.parent.mkdir()
        exe.write_bytes(b"build 1")
    first = launcher.warm_stamp(str(a))
    assert launcher.warm_stamp(str(b)) != first
    a.write_bytes(b"build 2, longer")
    assert launcher.warm_stamp(str(a)) != first


def test_skip_variable_turns_the_warm_up_off(launcher, tmp_path, monkeypatch):
    monkeypatch.setenv("SAVO_SKIP_WARM_UP", "1")
    assert not launcher.needs_warm_up(["run", "--demo"], tmp_path / "none.json")


def _run_hook(monkeypatch, env: dict) -> dict:
    for key in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "QT_QPA_PLATFORM"):
        monkeypatch.delenv(key, raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    runpy.run_path(str(PACKAGING / "rthooks" / "pyi_rth_savo.py"))
    return {k: os.environ.get(k) for k in ("NUMBA_CACHE_DIR", "QT_QPA_PLATFORM")}


def test_runtime_hook_puts_numbas_cache_in_the_users_cache_folder(monkeypatch, tmp_path):
    got = _run_hook(monkeypatch, {"XDG_CACHE_HOME": str(tmp_path), "HOME": str(tmp_path)})
    assert got["NUMBA_CACHE_DIR"] == str(tmp_path / "savo-studio" / "numba")
    got = _run_hook(monkeypatch, {"HOME": str(tmp_path)})
    assert got["NUMBA_CACHE_DIR"] == str(tmp_path / ".cache" / "savo-studio" / "numba")
    assert got["QT_QPA_PLATFORM"] == "xcb"


def test_runtime_hook_keeps_what_the_user_set(monkeypatch, tmp_path):
    got = _run_hook(
        monkeypatch, {"NUMBA_CACHE_DIR": str(tmp_path / "mine"), "QT_QPA_PLATFORM": "offscreen"}
    )
    assert got == {"NUMBA_CACHE_DIR": str(tmp_path / "mine"), "QT_QPA_PLATFORM": "offscreen"}


_SIGNATURES = """
import json, sys
sys.path.insert(0, {packaging!r})
import savo_launcher
from numba.core.registry import CPUDispatcher


def signatures():
    out = {{}}
    for name, mod in list(sys.modules.items()):
        if name.startswith("savo_gui."):
            for attr, obj in vars(mod).items():
                if isinstance(obj, CPUDispatcher):
                    out[name + "." + attr] = sorted(str(s) for s in obj.signatures)
    return out


savo_launcher.warm_up()
after_warm_up = signatures()
# what `savo run --demo` and the GUI's Start do with the kernels, with every preset (the
# default, savo-fast, has kernels of its own: the constructive tree, the measured schedule)
from savo_gui.core.annealer import Annealer
from savo_gui.core.params import PRESETS, preset
from savo_gui.io.demo import load_demo

d = load_demo()
for name in PRESETS:
    ann = Annealer(d.tissue, d.root_mm, preset(name, 64).replace(steps=10_000), seed=1)
    while not ann.done:
        ann.run(5_000)
    ann.best_tree()
print(json.dumps({{"warm_up": after_warm_up, "demo": signatures()}}))
"""


def test_warm_up_compiles_every_kernel_signature_a_demo_run_needs(tmp_path):
    """After the warm-up, an anneal of the demo needs no new compiled specialisation of any
    kernel: the first real run does not compile (what the first-start message promises).
    Run in a fresh process (numba's cache makes it quick once the kernels were compiled)."""
    script = tmp_path / "signatures.py"
    script.write_text(_SIGNATURES.format(packaging=str(PACKAGING)))
    out = subprocess.run(
        [sys.executable, str(script)], cwd=ROOT, capture_output=True, text=True, timeout=900
    )
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert any("anneal" in k for k in got["warm_up"]), got["warm_up"].keys()
    assert got["demo"] == got["warm_up"]


@pytest.mark.parametrize("name", ["savo", "savo-gui"])
def test_version_prints_without_a_display(tmp_path, name):
    code = (
        f"import sys; sys.path.insert(0, {str(PACKAGING)!r}); sys.argv = [{name!r}, '--version']"
        "; import savo_launcher; sys.exit(savo_launcher.main())"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(QT_QPA_PLATFORM="xcb", HOME=str(tmp_path))
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True
    )
    from savo_gui import __version__

    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == f"{name} {__version__}"
