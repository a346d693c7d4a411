"""The layer rule holds: core, io and analysis never import Qt or VTK rendering.

import-linter (run by the test command) enforces the package-level contracts in
pyproject.toml; it cannot name submodules of an external package, so this test also refuses
``vtkmodules.vtkRendering*`` and ``vtkmodules.qt`` anywhere below those layers, and proves the
check can fail.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "savo_gui"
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
