# PyInstaller recipe of the SAVO Studio bundle (one folder): run by packaging/build.
#
#   pyinstaller --noconfirm --distpath packaging/dist --workpath packaging/work \
#       packaging/savo-studio.spec
#
# gives packaging/dist/SAVO-Studio/ with the executable `savo` and, beside it, `savo-gui`
# (a symbolic link made by packaging/build; savo_launcher.py says why one executable).
# docs/packaging.md explains every choice below.
# ruff: noqa: F821  (Analysis, PYZ, EXE, COLLECT, SPECPATH, workpath: given by PyInstaller)

import shutil
import subprocess
import sys
from pathlib import Path

from PyInstaller.utils.hooks import collect_submodules, copy_metadata

HERE = Path(SPECPATH).resolve()
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
from savo_gui import __version__  # noqa: E402  (the package's __init__ imports nothing)

APP_NAME = "SAVO-Studio"

# --- what the bundle carries besides code ---------------------------------------------------
#: (source, folder inside the bundle's _internal/) pairs; savo_gui.io.demo looks for the demo
#: in sys._MEIPASS/resources/demo, the About dialog for the licences beside it and the splash
#: screen and window for the icons in resources/icons
DATA = [
    (ROOT / "resources" / "demo", "resources/demo"),
    (ROOT / "resources" / "icons", "resources/icons"),
]
datas = [(str(src), dest) for src, dest in DATA]
# SAVO Studio's licence file, when the tree has one (the About dialog shows it)
for name in ("LICENSE", "LICENSE.txt", "LICENCE", "COPYING"):
    if (ROOT / name).is_file():
        datas.append((str(ROOT / name), "."))
# package metadata: some packages ask importlib.metadata for their own version at import
# time (pyvistaqt, superqt, dask, distributed); the About dialog lists the versions and the
# .dist-info folders carry the licence files of what the bundle redistributes
METADATA = (
    "savo_gui", "pyvista", "pyvistaqt", "superqt", "dask", "distributed", "numba",
    "llvmlite", "numpy", "scipy", "matplotlib", "nibabel", "SimpleITK", "vtk",
    "PySide6-Essentials", "shiboken6",
)
for dist in METADATA:
    datas += copy_metadata(dist)

# The subcommands (savo_gui.commands.*) are imported by name at run time, so list them all.
hiddenimports = collect_submodules("savo_gui")
# numba's dispatcher imports this C extension from C, out of PyInstaller's sight (it came in
# only through numba.cuda, which is left out below)
hiddenimports += ["numba._devicearray"]

# --- kept out: what the application never imports, but a hook or a try-import would bring ---
#: Qt modules SAVO Studio does not use (it needs QtCore, QtGui, QtWidgets, QtOpenGL,
#: QtOpenGLWidgets, QtSvg for the icons); WebEngine is not even in PySide6-Essentials, but is
#: listed so that an environment with the full PySide6 still builds a lean bundle
UNUSED_QT = [
    "Qt3DAnimation", "Qt3DCore", "Qt3DExtras", "Qt3DInput", "Qt3DLogic", "Qt3DRender",
    "QtBluetooth", "QtCharts", "QtConcurrent", "QtDataVisualization", "QtDesigner", "QtGraphs",
    "QtGraphsWidgets", "QtHelp", "QtHttpServer", "QtLocation", "QtMultimedia",
    "QtMultimediaWidgets", "QtNetworkAuth", "QtNfc", "QtPdf", "QtPdfWidgets", "QtPositioning",
    "QtQml", "QtQuick", "QtQuick3D", "QtQuickControls2", "QtQuickTest", "QtQuickWidgets",
    "QtRemoteObjects", "QtScxml", "QtSensors", "QtSerialBus", "QtSerialPort", "QtSpatialAudio",
    "QtSql", "QtStateMachine", "QtTest", "QtTextToSpeech", "QtUiTools", "QtWebChannel",
    "QtWebEngineCore", "QtWebEngineQuick", "QtWebEngineWidgets", "QtWebSockets", "QtXml",
]
EXCLUDES = [f"PySide6.{m}" for m in UNUSED_QT] + [
    # other Qt bindings (qtpy and matplotlib try them all)
    "PyQt5", "PyQt6", "PySide2", "tkinter", "_tkinter",
    # development tools and notebooks
    "IPython", "ipykernel", "jupyter_client", "notebook", "pytest", "_pytest", "pytestqt",
    "setuptools", "pip", "PyInstaller", "nilearn", "sklearn",
    # all of VTK at once: pyvista names it only for type checkers (hooks/hook-pyvista.py lists
    # the VTK modules it really loads)
    "vtk", "vtkmodules.all",
    # pyvista's web and notebook back ends
    "trame", "trame_client", "trame_server", "trame_vtk", "trame_vuetify", "pyvista.trame",
    "vtkmodules.web",
    # GPU back ends of numba (no CUDA here)
    "numba.cuda",
]

a = Analysis(
    [str(HERE / "savo_launcher.py")],
    pathex=[str(ROOT)],
    binaries=[],
    datas=datas,
    hiddenimports=hiddenimports,
    hookspath=[str(HERE / "hooks")],
    runtime_hooks=[str(HERE / "rthooks" / "pyi_rth_savo.py")],
    excludes=EXCLUDES,
    # SAVO's own modules travel as .py files, imported from the folder: numba's cache needs
    # each kernel's source file on disk, with a stable absolute path (from the PYZ archive
    # the path would be relative, resolved against whatever the current folder is).
    module_collection_mode={"savo_gui": "py"},
    noarchive=False,
    optimize=0,
)

#: Qt plugins (and the libraries only they use) left out. The runtime hook starts Qt on X11
#: (xcb; XWayland on a Wayland desktop) because VTK's render window is an X11 window, so the
#: Wayland, EGLFS, framebuffer and VNC platforms are dead weight; the GTK3 theme plugin would
#: drag GTK's whole stack in (Qt falls back to its own Fusion look, and file dialogs still go
#: through the desktop portal); no network status nor TLS is ever asked for.
DROP_QT = (
    "plugins/platforms/libqwayland",
    "plugins/platforms/libqeglfs",
    "plugins/platforms/libqminimalegl",
    "plugins/platforms/libqlinuxfb",
    "plugins/platforms/libqvnc",
    "plugins/platforms/libqvkkhrdisplay",
    "plugins/wayland-",
    "plugins/egldeviceintegrations/",
    "plugins/generic/",
    "plugins/platformthemes/libqgtk3",
    "plugins/networkinformation/",
    "plugins/tls/",
    "libQt6WaylandClient",
    "libQt6WlShellIntegration",
    "libQt6EglFS",
    "libQt6EglFs",
)


def _kept(entry) -> bool:
    return not any(pattern in entry[0] for pattern in DROP_QT)


a.binaries = [e for e in a.binaries if _kept(e)]
a.datas = [e for e in a.datas if _kept(e)]

# --- symbol tables stripped where it is safe and pays ---------------------------------------
#: VTK's libraries carry their full symbol tables (a third of their 400 MB); llvmlite's too.
#: PyInstaller's own strip=True would strip every library, which breaks those that
#: auditwheel patched (numpy's and scipy's OpenBLAS: "ELF load command address/offset not
#: page-aligned"), so only these are stripped, into copies under the work folder.
STRIP = ("vtkmodules/", "llvmlite/binding/libllvmlite.so")


def _stripped(entry):
    dest, src, kind = entry
    if kind not in ("BINARY", "EXTENSION") or not any(s in src.replace("\\", "/") for s in STRIP):
        return entry
    out = Path(workpath) / "stripped" / dest
    if not out.is_file() or out.stat().st_mtime < Path(src).stat().st_mtime:
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, out)
        subprocess.run(["strip", "--strip-unneeded", str(out)], check=True)
    return (dest, str(out), kind)


if shutil.which("strip"):
    a.binaries = [_stripped(e) for e in a.binaries]

pyz = PYZ(a.pure)

exe = EXE(
    pyz,
    a.scripts,
    [],
    exclude_binaries=True,
    name="savo",
    debug=False,
    strip=False,
    upx=False,
    console=True,
    contents_directory="_internal",
)

coll = COLLECT(
    exe,
    a.binaries,
    a.datas,
    strip=False,
    upx=False,
    name=APP_NAME,
)
