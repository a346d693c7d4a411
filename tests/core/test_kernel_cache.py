"""numba's on-disk cache of the kernels is keyed on every file of savo_gui/core.

numba checks a cached function against the source file of that function only: when a helper in
kernels.py changed, a cached kernel of loop.py that calls it was loaded unchanged (stale).
``core/_config.py`` therefore caches every kernel under ``<base>/savo-<digest of core>/``. These
tests edit a helper of kernels.py in a copy of the package and check, in fresh processes, that
the kernel of loop.py calling it sees the change, and that an unchanged package reuses its
cache. A probe (a helper of kernels.py returning a constant and a kernel of loop.py calling
it) is appended to the copy, so that the compile takes a second and the edit does not depend
on the engine's code of the day.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from savo_gui.core import _config

PACKAGE = Path(__file__).resolve().parents[2] / "savo_gui"

_HELPER = """

@njit_helper
def _cache_probe_value():
    return {value}
"""

_KERNEL = """

from .kernels import _cache_probe_value  # noqa: E402


@njit_kernel
def _cache_probe():
    return _cache_probe_value()
"""

_SCRIPT = """
import json
from savo_gui.core import _config, loop

value = loop._cache_probe()
stats = loop._cache_probe.stats
print(json.dumps({
    "value": value,
    "hits": sum(stats.cache_hits.values()),
    "misses": sum(stats.cache_misses.values()),
    "cache_dir": str(_config.CACHE_DIR),
}))
"""


def _copy_package(dest: Path) -> Path:
    shutil.copytree(PACKAGE, dest / "savo_gui", ignore=shutil.ignore_patterns("__pycache__"))
    core = dest / "savo_gui" / "core"
    with (core / "kernels.py").open("a", encoding="utf-8") as f:
        f.write(_HELPER.format(value="1.0"))
    with (core / "loop.py").open("a", encoding="utf-8") as f:
        f.write(_KERNEL)
    return core


def _run(pkg: Path, env_extra: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(env_extra, PYTHONPATH=str(pkg))
    r = subprocess.run(
        [sys.executable, "-c", _SCRIPT],
        cwd=pkg,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _files(base: Path) -> set[str]:
    return {str(p.relative_to(base)) for p in base.rglob("*") if p.is_file()}


def test_a_changed_helper_in_another_file_recompiles_the_kernel_calling_it(tmp_path):
    core = _copy_package(tmp_path / "pkg")
    base = tmp_path / "numba-cache"
    env = {"NUMBA_CACHE_DIR": str(base)}

    first = _run(tmp_path / "pkg", env)
    assert first["value"] == 1.0
    assert first["misses"] == 1 and first["hits"] == 0  # compiled, then saved
    assert Path(first["cache_dir"]).parent == base
    assert Path(first["cache_dir"]).name.startswith("savo-")
    files = _files(base)
    assert any(f.endswith(".nbi") for f in files)

    again = _run(tmp_path / "pkg", env)  # nothing changed: loaded from the cache
    assert again == dict(first, hits=1, misses=0)
    assert _files(base) == files

    kernels = core / "kernels.py"
    kernels.write_text(
        kernels.read_text(encoding="utf-8").replace(
            "def _cache_probe_value():\n    return 1.0", "def _cache_probe_value():\n    return 2.0"
        ),
        encoding="utf-8",
    )
    edited = _run(tmp_path / "pkg", env)
    assert edited["value"] == 2.0, "a stale kernel was loaded from the cache"
    assert edited["misses"] == 1
    assert edited["cache_dir"] != first["cache_dir"]


def test_without_numba_cache_dir_the_kernels_go_to_the_users_cache_folder(tmp_path):
    _copy_package(tmp_path / "pkg")
    got = _run(tmp_path / "pkg", {"XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert got["value"] == 1.0
    assert Path(got["cache_dir"]).parent == tmp_path / "xdg" / "savo-studio" / "numba"
    assert list(Path(got["cache_dir"]).rglob("*.nbi"))
    # numba's own default (__pycache__ beside the source) is not used
    assert not list((tmp_path / "pkg").rglob("*.nbi"))


def test_the_digest_covers_every_file_of_core(tmp_path):
    for name in ("kernels.py", "loop.py"):
        (tmp_path / name).write_text("x = 1\n", encoding="utf-8")
    d = _config.source_digest(tmp_path)
    (tmp_path / "loop.py").write_text("x = 2\n", encoding="utf-8")
    assert _config.source_digest(tmp_path) != d
    (tmp_path / "loop.py").write_text("x = 1\n", encoding="utf-8")
    assert _config.source_digest(tmp_path) == d
    (tmp_path / "new.py").write_text("", encoding="utf-8")
    assert _config.source_digest(tmp_path) != d


def test_folders_of_other_versions_are_pruned_when_old(tmp_path):
    now = time.time()
    old = []
    for i in range(_config.KEEP + 3):
        p = tmp_path / f"savo-{i:016x}"
        p.mkdir()
        (p / "f.nbi").write_bytes(b"")
        t = now - 2 * _config.GRACE_S - i
        os.utime(p, (t, t))
        old.append(p)
    recent = tmp_path / "savo-recent"
    recent.mkdir()  # used a moment ago (another checkout): kept whatever its rank
    t = now - _config.GRACE_S / 2
    os.utime(recent, (t, t))
    other = tmp_path / "not-ours"
    other.mkdir()
    current = tmp_path / "savo-current"
    _config._mark_used_and_prune(current)
    assert current.is_dir() and other.is_dir() and recent.is_dir()
    kept = [p.is_dir() for p in old]
    # the KEEP most recently used (recent among them) stay; the older ones go
    assert kept == [True] * (_config.KEEP - 1) + [False] * 4
