"""The bundle's entry point: which program a name starts, when the kernels are compiled or
loaded first, the kernels shipped compiled for a generic CPU, and the runtime hook that puts
numba's cache in the user's cache folder."""

from __future__ import annotations

import json
import os
import runpy
import shutil
import subprocess
import sys
from pathlib import Path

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


_HOOK_VARS = ("NUMBA_CACHE_DIR", "NUMBA_CPU_NAME", "QT_QPA_PLATFORM")


def _run_hook(monkeypatch, env: dict) -> dict:
    """Run the runtime hook on a copy of the environment: what it sets must not leak into
    later tests (a NUMBA_CACHE_DIR or NUMBA_CPU_NAME left behind made every later subprocess
    compile the kernels again)."""
    environ = {k: v for k, v in os.environ.items() if k not in (*_HOOK_VARS, "XDG_CACHE_HOME")}
    environ.update(env)
    monkeypatch.setattr(os, "environ", environ)
    runpy.run_path(str(PACKAGING / "rthooks" / "pyi_rth_savo.py"))
    return {k: environ.get(k) for k in _HOOK_VARS}


def test_runtime_hook_puts_numbas_cache_in_the_users_cache_folder(monkeypatch, tmp_path):
    got = _run_hook(monkeypatch, {"XDG_CACHE_HOME": str(tmp_path), "HOME": str(tmp_path)})
    assert got["NUMBA_CACHE_DIR"] == str(tmp_path / "savo-studio" / "numba")
    got = _run_hook(monkeypatch, {"HOME": str(tmp_path)})
    assert got["NUMBA_CACHE_DIR"] == str(tmp_path / ".cache" / "savo-studio" / "numba")
    assert got["QT_QPA_PLATFORM"] == "xcb"
    # the CPU the shipped kernels were compiled for (packaging/build)
    assert got["NUMBA_CPU_NAME"] == "generic"


def test_runtime_hook_keeps_what_the_user_set(monkeypatch, tmp_path):
    mine = {
        "NUMBA_CACHE_DIR": str(tmp_path / "mine"),
        "NUMBA_CPU_NAME": "skylake",
        "QT_QPA_PLATFORM": "offscreen",
    }
    assert _run_hook(monkeypatch, mine) == mine


def test_the_runtime_hook_leaves_the_tests_environment_alone(monkeypatch, tmp_path):
    before = {k: os.environ.get(k) for k in _HOOK_VARS}
    with monkeypatch.context() as m:
        _run_hook(m, {"HOME": str(tmp_path)})
    assert {k: os.environ.get(k) for k in _HOOK_VARS} == before


def test_the_build_compiles_the_shipped_kernels_for_the_cpu_the_runtime_hook_sets(launcher):
    build = (PACKAGING / "build").read_text(encoding="utf-8")
    assert "SAVO_BUILD_KERNEL_CACHE=1 NUMBA_CPU_NAME=generic" in build
    shipped = f'NUMBA_CACHE_DIR="$here/$bundle/_internal/{launcher.SHIPPED_DIR}" "$bundle/savo"'
    assert shipped in build
    hook = (PACKAGING / "rthooks" / "pyi_rth_savo.py").read_text(encoding="utf-8")
    assert 'os.environ.setdefault("NUMBA_CPU_NAME", "generic")' in hook


def test_no_shipped_kernels_outside_a_bundle(launcher, monkeypatch):
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")
    assert launcher.shipped_kernels() is None  # not frozen


def test_shipped_kernels_are_copied_where_numba_looks_for_them_here(launcher, tmp_path):
    from savo_gui.core import _config

    built = tmp_path / "shipped" / _config.CACHE_DIR.name / "core_0123456789abcdef"
    built.mkdir(parents=True)
    for name in ("loop.anneal-107.py311.nbi", "loop.anneal-107.py311.1.nbc"):
        (built / name).write_bytes(name.encode())
    (tmp_path / "shipped" / "savo-0000000000000000" / "core_x").mkdir(parents=True)  # another
    base = tmp_path / "user"
    assert launcher.install_shipped_kernels(tmp_path / "shipped", base) == 2
    dest = _config.kernel_folder(base)
    assert dest.parent == base / _config.CACHE_DIR.name
    assert dest.name == _config.kernel_folder().name  # numba's name for this folder
    assert sorted(p.name for p in dest.iterdir()) == [
        "loop.anneal-107.py311.1.nbc",
        "loop.anneal-107.py311.nbi",
    ]
    assert launcher.install_shipped_kernels(tmp_path / "shipped", base) == 0  # there already
    assert launcher.install_shipped_kernels(tmp_path / "nothing", tmp_path / "u2") == 0


def test_the_first_start_message_says_which_case_and_how_long(launcher):
    assert launcher.EXPECTED_SHIPPED in launcher._message(True)
    assert "compiled with SAVO Studio" in launcher._message(True)
    assert launcher.EXPECTED_COMPILE in launcher._message(False)
    assert "compiling" in launcher._message(False)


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


_FIRST_START = """
import json, sys, time
sys.path.insert(0, {packaging!r})
import savo_launcher
from numba.core.registry import CPUDispatcher

t0 = time.perf_counter()
copied = savo_launcher.install_shipped_kernels(__import__("pathlib").Path({shipped!r}))
savo_launcher.warm_up()
from savo_gui.core.annealer import Annealer
from savo_gui.core.params import PRESETS, preset
from savo_gui.io.demo import load_demo

d = load_demo()
for name in PRESETS:
    ann = Annealer(d.tissue, d.root_mm, preset(name, 64).replace(steps=10_000), seed=1)
    while not ann.done:
        ann.run(5_000)
    ann.best_tree()
seconds = time.perf_counter() - t0
misses = {{}}
for name, mod in list(sys.modules.items()):
    if name.startswith("savo_gui."):
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and sum(obj.stats.cache_misses.values()):
                misses[name + "." + attr] = dict(obj.stats.cache_misses)
print(json.dumps({{"copied": copied, "misses": misses, "seconds": seconds}}, default=str))
"""


def test_kernels_compiled_elsewhere_for_a_generic_cpu_spare_a_first_start_any_compile(
    request, tmp_path
):
    """packaging/build's step (the launcher with SAVO_BUILD_KERNEL_CACHE=1 and
    NUMBA_CPU_NAME=generic, into a folder kept between test runs: quick once compiled), then a
    first start of the package from another folder (numba files the kernels under another
    name) with an empty cache: after copying the shipped kernels, the warm-up and a demo
    anneal of every preset compile nothing."""
    shipped = Path(request.config.cache.mkdir("savo-generic-kernels"))
    env = {k: v for k, v in os.environ.items() if k != "XDG_CACHE_HOME"}
    env.update(NUMBA_CPU_NAME="generic", NUMBA_CACHE_DIR=str(shipped))
    code = (
        f"import sys; sys.path.insert(0, {str(PACKAGING)!r}); import savo_launcher"
        "; sys.exit(savo_launcher.main())"
    )
    build = subprocess.run(
        [sys.executable, "-c", code],
        env=dict(env, SAVO_BUILD_KERNEL_CACHE="1"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert build.returncode == 0, build.stderr[-3000:]
    assert "kernels compiled in" in build.stderr

    elsewhere = tmp_path / "elsewhere"
    shutil.copytree(
        ROOT / "savo_gui", elsewhere / "savo_gui", ignore=shutil.ignore_patterns("__pycache__")
    )
    (elsewhere / "resources").symlink_to(ROOT / "resources")
    script = tmp_path / "first_start.py"
    script.write_text(_FIRST_START.format(packaging=str(PACKAGING), shipped=str(shipped)))
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "user-cache"), PYTHONPATH=str(elsewhere))
    out = subprocess.run(
        [sys.executable, str(script)],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["copied"] > 0
    assert got["misses"] == {}, "compiled on the first start despite the shipped kernels"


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
