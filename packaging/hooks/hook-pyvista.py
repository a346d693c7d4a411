"""PyInstaller hook for pyvista, replacing the contributed one (which it extends).

pyvista imports VTK lazily: ``pyvista._vtk`` maps every VTK class it uses to the
``vtkmodules`` submodule that defines it and imports that module on first use, which
PyInstaller cannot see. Its only static reference to VTK is ``from vtk import *`` (under
``TYPE_CHECKING``), which would pull in all of VTK (about 150 modules and the Viskores
accelerator libraries, some 400 MB). So this hook lists, as hidden imports, exactly the
modules that mapping (and its special loaders) can import, and the spec excludes the ``vtk``
shim: the bundle holds every VTK module pyvista can ever load, and no other.
"""

from PyInstaller import isolated
from PyInstaller.utils.hooks import collect_entry_point


@isolated.decorate
def _pyvista_vtk_modules():
    import pyvista._vtk as v

    names = set(v._VTK_CLASS_TO_MODULE.values())
    names |= set(getattr(v, "_OPENGL_MODULES", {}))
    # the special loaders' modules (pyvista._vtk._SPECIAL_LOADERS)
    names |= {"vtkPythonContext2D", "vtkCommonDataModel", "vtkRenderingCore"}
    names |= {"vtkRenderingOpenGL2"}
    return sorted(f"vtkmodules.{n}" for n in names)


# Entry points register plugins such as trame-pyvista (as the contributed hook does).
datas, hiddenimports = collect_entry_point("pyvista.plotter_components")
hiddenimports = list(hiddenimports) + _pyvista_vtk_modules()
