"""PyInstaller hook for pyvista, replacing the contributed one (which it extends).

pyvista imports VTK lazily: ``pyvista._vtk`` maps every VTK class it uses to the
``vtkmodules`` submodule that defines it and imports that module on first use, which
PyInstaller cannot see. Its only static reference to VTK is ``from vtk import *`` (under
``TYPE_CHECKING``), which would pull in all of VTK (about 150 modules and the Viskores
accelerator libraries, some 400 MB). So this hook lists, as hidden imports, exactly the
modules that mapping can import, plus every VTK module pyvista's sources name in a string
(``f"{_vtk._VTK_ROOT}.vtkRenderingFreeType"``: the rendering factories it imports for their
side effects), and the spec excludes the ``vtk`` shim: the bundle holds every VTK module
pyvista can load, and no other.
"""

from PyInstaller import isolated
from PyInstaller.utils.hooks import collect_entry_point


@isolated.decorate
def _pyvista_vtk_modules():
    import importlib.util
    import re
    from pathlib import Path

    import pyvista._vtk as v

    names = set(v._VTK_CLASS_TO_MODULE.values())
    names |= set(getattr(v, "_OPENGL_MODULES", {}))
    # modules named in strings: the special loaders of pyvista._vtk and the side-effect
    # imports (pyvista/plotting/_rendering_imports.py); tests and examples are not bundled
    pattern = re.compile(r"(?:_VTK_ROOT\}\.|vtkmodules\.|_import_from\(\s*['\"])(vtk\w+)")
    root = Path(v.__file__).parent
    for py in root.rglob("*.py"):
        if {"tests", "examples", "ext"} & set(py.relative_to(root).parts):
            continue
        names |= set(pattern.findall(py.read_text(encoding="utf-8", errors="replace")))
    found = {n for n in names if importlib.util.find_spec(f"vtkmodules.{n}") is not None}
    return sorted(f"vtkmodules.{n}" for n in found)


# Entry points register plugins such as trame-pyvista (as the contributed hook does).
datas, hiddenimports = collect_entry_point("pyvista.plotter_components")
hiddenimports = list(hiddenimports) + _pyvista_vtk_modules()
