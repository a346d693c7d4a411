"""The bundle recipe is consistent, checked without building it (fast, always on).

The slow check that builds the bundle and starts it is test_packaging_bundle.py (opt-in).
"""

from __future__ import annotations

import ast
import configparser
import re
import shutil
import struct
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from packaging_helpers import PACKAGING, ROOT, load_script

SPEC = PACKAGING / "savo-studio.spec"
BUILD = PACKAGING / "build"
DESKTOP = PACKAGING / "savo-studio.desktop"
ICONS = ROOT / "resources" / "icons"


def _spec_tree() -> ast.Module:
    return ast.parse(SPEC.read_text(encoding="utf-8"), filename=str(SPEC))


def _assigned(name: str):
    """The literal value of ``name = ...`` in the spec (for ``a = [...] + [...]``, the
    literal list on the right)."""
    for node in _spec_tree().body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == name for t in node.targets
        ):
            value = node.value.right if isinstance(node.value, ast.BinOp) else node.value
            return ast.literal_eval(value)
    raise AssertionError(f"the spec assigns no {name}")


def _spec_paths() -> list[Path]:
    """Every path the spec spells as ``HERE / "a" / "b"`` or ``ROOT / "a"``."""
    bases = {"HERE": PACKAGING, "ROOT": ROOT}

    def resolve(node):
        if isinstance(node, ast.Name) and node.id in bases:
            return bases[node.id]
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
            left = resolve(node.left)
            if left is not None and isinstance(node.right, ast.Constant):
                return left / node.right.value
        return None

    return sorted({p for node in ast.walk(_spec_tree()) if (p := resolve(node)) is not None})


def _imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def _png_header(path: Path) -> tuple[int, int, int]:
    """(width, height, colour type) from a PNG's IHDR chunk."""
    data = path.read_bytes()[:26]
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    return width, height, data[25]


# --- the spec -------------------------------------------------------------------------------


def test_spec_is_valid_python_and_names_only_files_that_exist():
    paths = _spec_paths()
    names = {p.relative_to(ROOT).as_posix() for p in paths}
    assert {"packaging/savo_launcher.py", "packaging/rthooks/pyi_rth_savo.py"} <= names
    assert {"resources/demo", "resources/icons"} <= names
    missing = [str(p) for p in paths if not p.exists()]
    assert not missing, f"the spec names missing files: {missing}"


def test_bundled_demo_folder_holds_the_data_and_every_licence_notice():
    from savo_gui.io.demo import DEMO_FILES

    demo = ROOT / "resources" / "demo"
    for name in DEMO_FILES.values():
        assert (demo / name).is_file(), name
    assert sorted(p.name for p in demo.glob("LICENSE-*.txt")) == sorted(
        v for k, v in DEMO_FILES.items() if k.startswith("notice_")
    )


def test_demo_is_bundled_where_the_loader_looks_in_a_frozen_app():
    # savo_gui.io.demo looks in sys._MEIPASS / "resources" / "demo"
    dests = dict((src, dest) for src, dest in _data_pairs())
    assert dests["resources/demo"] == "resources/demo"
    assert dests["resources/icons"] == "resources/icons"


def _data_pairs():
    for node in _spec_tree().body:
        target = node.targets[0] if isinstance(node, ast.Assign) else None
        if isinstance(target, ast.Name) and target.id == "DATA":
            for elt in node.value.elts:
                src, dest = elt.elts
                chain = []
                while isinstance(src, ast.BinOp):
                    chain.append(src.right.value)
                    src = src.left
                yield "/".join(reversed(chain)), dest.value


def test_nothing_the_application_imports_is_excluded_from_the_bundle():
    excluded = set(_assigned("EXCLUDES")) | {f"PySide6.{m}" for m in _assigned("UNUSED_QT")}
    assert "PySide6.QtWebEngineWidgets" in excluded
    sources = [*(ROOT / "savo_gui").rglob("*.py"), PACKAGING / "savo_launcher.py"]
    offenders = {}
    for path in sources:
        for name in _imports_of(path):
            hit = [e for e in excluded if name == e or name.startswith(e + ".")]
            if hit:
                offenders[f"{path.relative_to(ROOT)}: {name}"] = hit
    assert not offenders, f"modules the spec leaves out are imported: {offenders}"


def test_qt_modules_the_application_uses_are_not_in_the_unused_list():
    unused = set(_assigned("UNUSED_QT"))
    used = set()
    for path in (ROOT / "savo_gui").rglob("*.py"):
        used |= {n.split(".")[1] for n in _imports_of(path) if n.startswith("PySide6.Qt")}
    assert used, "the GUI imports no PySide6 module?"
    assert not used & unused


def test_the_xcb_platform_plugin_is_not_among_the_dropped_qt_files():
    dropped = _assigned("DROP_QT")
    kept = ["PySide6/Qt/plugins/platforms/libqxcb.so", "PySide6/Qt/plugins/xcbglintegrations/x"]
    kept += ["PySide6/Qt/plugins/imageformats/libqsvg.so", "PySide6/Qt/lib/libQt6XcbQpa.so.6"]
    for dest in kept:
        assert not any(pattern in dest for pattern in dropped), dest


def test_savo_sources_travel_as_files_for_numbas_cache():
    # module_collection_mode={"savo_gui": "py"}: numba's cache needs each kernel's source
    # file on disk at a stable absolute path
    text = SPEC.read_text(encoding="utf-8")
    assert re.search(r"module_collection_mode=\{\s*\"savo_gui\":\s*\"py\"", text)


# --- the build script and its outputs ---------------------------------------------------------


def test_build_script_is_valid_bash_and_prints_its_usage():
    subprocess.run(["bash", "-n", str(BUILD)], check=True)
    out = subprocess.run(
        ["bash", str(BUILD), "--help"], check=True, capture_output=True, text=True
    ).stdout
    assert "packaging/dist/SAVO-Studio" in out
    bad = subprocess.run(["bash", str(BUILD), "--bogus"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown option" in bad.stderr


def test_build_script_uses_only_files_that_exist():
    text = BUILD.read_text(encoding="utf-8")
    named = set(re.findall(r"\b((?:packaging|resources)/[\w.\-/*]+)", text))
    outputs = ("packaging/dist", "packaging/work")
    named = {n.rstrip("/.") for n in named if not n.startswith(outputs)}
    missing = sorted(
        n for n in named if not ((ROOT / n).exists() if "*" not in n else list(ROOT.glob(n)))
    )
    assert not missing, f"packaging/build names missing files: {missing}"


def test_build_outputs_are_ignored_by_git():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    for path in ("packaging/dist/SAVO-Studio/savo", "packaging/work/savo-studio/x"):
        r = subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT)
        assert r.returncode == 0, f"{path} is not ignored by git"


def test_report_counts_files_once_and_groups_parts_by_top_folder(tmp_path):
    report = load_script("report")
    internal = tmp_path / "b" / "_internal"
    (internal / "big" / "sub").mkdir(parents=True)
    (internal / "big" / "sub" / "x.so").write_bytes(b"x" * 3000)
    (internal / "big" / "y.so").write_bytes(b"y" * 1000)
    (internal / "small.so").write_bytes(b"z" * 10)
    (tmp_path / "b" / "savo").write_bytes(b"e" * 5)
    (tmp_path / "b" / "savo-gui").symlink_to("savo")
    assert report.bundle_size(tmp_path / "b") == 4015
    assert report.largest_parts(tmp_path / "b") == [("big", 4000), ("small.so", 10)]


# --- desktop entry and icons ------------------------------------------------------------------


def _desktop_entry() -> dict:
    cp = configparser.ConfigParser(interpolation=None)
    cp.optionxform = str
    cp.read(DESKTOP, encoding="utf-8")
    return dict(cp["Desktop Entry"])


def test_desktop_entry_validates():
    if shutil.which("desktop-file-validate"):
        r = subprocess.run(["desktop-file-validate", str(DESKTOP)], capture_output=True, text=True)
        assert r.returncode == 0 and not r.stdout.strip(), r.stdout + r.stderr
    entry = _desktop_entry()
    for key in ("Type", "Name", "Exec", "Icon", "Categories"):
        assert entry.get(key), f"no {key}="
    assert entry["Type"] == "Application" and entry["Categories"].endswith(";")


def test_desktop_entry_starts_the_gui_name_of_the_bundle_with_the_shipped_icon(launcher):
    entry = _desktop_entry()
    program = entry["Exec"].split()[0]
    assert launcher.program(program) == "gui"
    assert entry["TryExec"] == program
    assert (ICONS / f"{entry['Icon']}.svg").is_file()
    assert entry["Name"] == "SAVO Studio"


def test_icon_svg_is_square_svg():
    root = ET.parse(ICONS / "savo-studio.svg").getroot()
    assert root.tag.endswith("svg")
    _, _, w, h = (float(v) for v in root.get("viewBox").split())
    assert w == h


def _icon_sizes() -> tuple[int, ...]:
    tree = ast.parse((ICONS / "make_icons.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == "SIZES":
            return ast.literal_eval(node.value)
    raise AssertionError("make_icons.py has no SIZES")


def test_icon_pngs_exist_in_every_listed_size_with_transparency():
    sizes = _icon_sizes()
    assert {16, 32, 48, 64, 128, 256} <= set(sizes)
    for n in sizes:
        w, h, colour_type = _png_header(ICONS / f"savo-studio-{n}.png")
        assert (w, h) == (n, n)
        assert colour_type == 6, f"savo-studio-{n}.png has no alpha channel"
    listed = {int(p.stem.rsplit("-", 1)[1]) for p in ICONS.glob("savo-studio-*.png")}
    assert listed == set(sizes), "PNG files not in make_icons.SIZES (or the reverse)"


def test_icon_pngs_are_rendered_from_the_current_svg(qapp, tmp_path):
    import numpy as np
    from PySide6.QtGui import QImage

    make_icons = _load_make_icons()

    def pixels(path):
        img = QImage(str(path)).convertToFormat(QImage.Format.Format_RGBA8888)
        bits = np.frombuffer(img.constBits(), np.uint8)  # a view: copy while img lives
        return bits.reshape(img.height(), img.width(), 4).copy()

    for n in (32, 128):
        make_icons.render(n, tmp_path / f"{n}.png")
        fresh, committed = pixels(tmp_path / f"{n}.png"), pixels(ICONS / f"savo-studio-{n}.png")
        diff = np.abs(fresh.astype(int) - committed.astype(int)).mean()
        assert diff < 2.0, f"savo-studio-{n}.png is stale: run resources/icons/make_icons.py"


def _load_make_icons():
    import importlib.util

    spec = importlib.util.spec_from_file_location("_make_icons", ICONS / "make_icons.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
