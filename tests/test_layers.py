"""The layer rule holds: model < core < analysis < io < ensemble | gui < commands | cli.

import-linter (run by the test command) enforces the package-level contracts in
pyproject.toml, the ``layers`` contract among them; :func:`test_the_layers_contract_can_fail`
runs it on a copy of the package with one import that breaks it. import-linter cannot name
submodules of an external package, so this test also refuses ``vtkmodules.vtkRendering*`` and
``vtkmodules.qt`` anywhere below those layers, and proves the check can fail; and the tree
model (``savo_gui/model``) imports numpy and the standard library only.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "savo_gui"
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
FORBIDDEN_PREFIXES = (
    "PySide6",
    "pyvistaqt",
    "pyvista",
    "vtk",
    "vtkmodules.vtkRendering",
    "vtkmodules.qt",
    "vtkmodules.vtkInteraction",
    "superqt",
    "savo_gui.gui",
    "matplotlib.pyplot",
    "matplotlib.backends.backend_qt",
)
ALLOWED = (
    "vtkmodules.vtkIOXML",
    "vtkmodules.vtkCommonDataModel",
    "vtkmodules.vtkCommonCore",
    "vtkmodules.util",
)


def imported_modules(source: str):
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def violations(source: str) -> list[str]:
    bad = []
    for m in imported_modules(source):
        if m.startswith(ALLOWED):
            continue
        if any(
            m == p or m.startswith(p + ".") or (p.endswith("vtkRendering") and m.startswith(p))
            for p in FORBIDDEN_PREFIXES
        ):
            bad.append(m)
    return bad


@pytest.mark.parametrize("layer", ["core", "io", "analysis"])
def test_lower_layers_import_no_qt_and_no_vtk_rendering(layer):
    found = {}
    for f in (PKG / layer).rglob("*.py"):
        v = violations(f.read_text())
        if v:
            found[str(f.relative_to(PKG))] = v
    assert not found, f"layer rule broken: {found}"


def test_the_layer_check_can_fail():
    assert violations("import vtkmodules.vtkRenderingOpenGL2\nfrom PySide6 import QtCore")
    assert violations("from vtkmodules.vtkRenderingCore import vtkActor")
    assert not violations("from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter")


def test_the_tree_model_imports_numpy_and_the_standard_library_only():
    found = {}
    for f in (PKG / "model").rglob("*.py"):
        tree = ast.parse(f.read_text())
        bad = [
            m
            for m in imported_modules(f.read_text())
            if m.split(".")[0] not in sys.stdlib_module_names and m.split(".")[0] != "numpy"
        ]
        bad += [
            "." * n.level + (n.module or "")
            for n in ast.walk(tree)
            if isinstance(n, ast.ImportFrom) and n.level > 1  # above savo_gui.model
        ]
        if bad:
            found[str(f.relative_to(PKG))] = bad
    assert not found, f"the model imports more than numpy and the standard library: {found}"


def _importlinter_config(contract_type: str) -> str:
    """The project's own contracts of ``contract_type`` as a TOML config of their own."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
    contracts = [c for c in cfg["contracts"] if c["type"] == contract_type]
    assert contracts, f"pyproject.toml has no {contract_type} contract"
    lines = ["[tool.importlinter]", 'root_packages = ["savo_gui"]', ""]
    for c in contracts:
        lines.append("[[tool.importlinter.contracts]]")
        lines += [f"{k} = {_toml(v)}" for k, v in c.items()]
        lines.append("")
    return "\n".join(lines)


def _toml(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


@pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter is not installed")
@pytest.mark.parametrize(
    "module, source, chain",
    [
        (None, None, None),  # the copy as it is keeps the contract
        ("model/_uses_core.py", "import savo_gui.core.params\n", "savo_gui.model._uses_core"),
        ("core/_uses_io.py", "from savo_gui.io import treecsv\n", "savo_gui.core._uses_io"),
    ],
)
def test_the_layers_contract_can_fail(tmp_path, module, source, chain):
    """A copy of the package with one upward import breaks pyproject.toml's layers contract."""
    shutil.copytree(PKG, tmp_path / "savo_gui", ignore=shutil.ignore_patterns("__pycache__"))
    if module is not None:
        (tmp_path / "savo_gui" / module).write_text(source)
    cfg = tmp_path / "importlinter.toml"
    cfg.write_text(_importlinter_config("layers"))
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    run = subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--no-logo", str(cfg)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    out = run.stdout + run.stderr
    if module is None:
        assert run.returncode == 0 and "BROKEN" not in out, out
        return
    assert run.returncode != 0, out
    assert "BROKEN" in out and chain in out, out
