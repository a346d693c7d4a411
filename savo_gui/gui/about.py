"""Help > About SAVO Studio: the name, the version, and every licence that travels with it.

:class:`AboutDialog` shows, in tabs:

* *SAVO Studio* - the version (:data:`savo_gui.__version__`), what the program does, and its
  own licence: the SPDX expression of the package metadata and, where the ``LICENSE`` file
  is found (beside the package in a source tree, or in a bundle's data folder), its text;
* one tab per licence notice of the bundled demo data, ``resources/demo/LICENSE-*.txt``
  (read from :func:`savo_gui.io.demo.demo_directory`, so in a PyInstaller bundle too);
* *Components* - the main libraries the application runs on, with their versions and
  licences (a one-folder bundle redistributes them).

The dialog reads files only; it computes nothing and changes no state::

    AboutDialog(parent).exec()
"""

from __future__ import annotations

import platform
import sys
from importlib import metadata
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QFontDatabase, QPixmap
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QHBoxLayout,
    QLabel,
    QPlainTextEdit,
    QTableWidget,
    QTableWidgetItem,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from savo_gui import __version__

__all__ = [
    "AboutDialog",
    "data_notices",
    "project_licence",
    "components",
    "resource_root",
    "APP_NAME",
]

APP_NAME = "SAVO Studio"
#: the package's licence when its metadata cannot be read (pyproject.toml: ``license``)
DEFAULT_LICENCE = "BSD-3-Clause"

#: (import name, distribution, licence) of the libraries shown under "Components"
_COMPONENTS = (
    ("python", None, "PSF-2.0"),
    ("PySide6", "PySide6-Essentials", "LGPL-3.0-only (Qt 6 and Qt for Python)"),
    ("vtkmodules", "vtk", "BSD-3-Clause"),
    ("pyvista", "pyvista", "MIT"),
    ("pyvistaqt", "pyvistaqt", "MIT"),
    ("numpy", "numpy", "BSD-3-Clause"),
    ("scipy", "scipy", "BSD-3-Clause"),
    ("numba", "numba", "BSD-2-Clause"),
    ("llvmlite", "llvmlite", "BSD-2-Clause; LLVM: Apache-2.0 WITH LLVM-exception"),
    ("matplotlib", "matplotlib", "Matplotlib licence (PSF-based)"),
    ("nibabel", "nibabel", "MIT"),
    ("SimpleITK", "SimpleITK", "Apache-2.0"),
    ("dask", "dask", "BSD-3-Clause"),
    ("superqt", "superqt", "BSD-3-Clause"),
)


def resource_root() -> Path:
    """The folder that holds ``resources/``: a PyInstaller bundle's data folder
    (``sys._MEIPASS``) when frozen, else the source tree."""
    if getattr(sys, "frozen", False) and hasattr(sys, "_MEIPASS"):
        return Path(sys._MEIPASS)
    return Path(__file__).resolve().parents[2]


def data_notices(directory: Path | None = None) -> dict[str, str]:
    """The licence notices of the bundled demo data: ``{"MNI": text, ...}``, one entry per
    ``LICENSE-<name>.txt`` in ``directory`` (default: the demo folder), sorted by name.

    Empty when the demo folder is missing (the dialog then says so)."""
    if directory is None:
        from savo_gui.io.demo import demo_directory
        from savo_gui.io.errors import InputError

        try:
            directory = demo_directory()
        except InputError:
            return {}
    out = {}
    for p in sorted(Path(directory).glob("LICENSE-*.txt")):
        out[p.stem.removeprefix("LICENSE-")] = p.read_text(encoding="utf-8", errors="replace")
    return out


def project_licence() -> tuple[str, str | None]:
    """SAVO Studio's own licence: (SPDX expression, full text or None when no ``LICENSE``
    file travels with this copy)."""
    spdx = DEFAULT_LICENCE
    try:
        md = metadata.metadata("savo_gui")
        spdx = md.get("License-Expression") or md.get("License") or spdx
    except metadata.PackageNotFoundError:
        pass
    for name in ("LICENSE", "LICENSE.txt", "LICENCE", "COPYING"):
        p = resource_root() / name
        if p.is_file():
            return spdx, p.read_text(encoding="utf-8", errors="replace")
    return spdx, None


def _version_of(module: str, dist: str | None) -> str:
    if module == "python":
        return platform.python_version()
    mod = sys.modules.get(module)
    if module == "vtkmodules":
        try:
            from vtkmodules.vtkCommonCore import vtkVersion

            return vtkVersion.GetVTKVersion()
        except ImportError:
            pass
    version = getattr(mod, "__version__", None) if mod is not None else None
    if version is None and dist is not None:
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            version = None
    return str(version) if version else "not loaded"


def components() -> list[tuple[str, str, str]]:
    """(name, version, licence) of the main libraries under the application."""
    rows = []
    for module, dist, licence in _COMPONENTS:
        name = "Python" if module == "python" else (dist or module)
        if module == "PySide6":
            from PySide6 import QtCore

            version = f"{_version_of(module, dist)} (Qt {QtCore.qVersion()})"
        else:
            version = _version_of(module, dist)
        rows.append((name, version, licence))
    return rows


def _text_view(text: str, name: str) -> QPlainTextEdit:
    view = QPlainTextEdit(text)
    view.setObjectName(name)
    view.setReadOnly(True)
    view.setFont(QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont))
    view.setLineWrapMode(QPlainTextEdit.LineWrapMode.WidgetWidth)
    return view


class AboutDialog(QDialog):
    """Help > About: name, version, licences of SAVO Studio and of its bundled data.

    Attributes
    ----------
    tabs : QTabWidget
        "SAVO Studio", one tab per demo data notice (titled "Data: <name>"), "Components".
    """

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("about-dialog")
        self.setWindowTitle(f"About {APP_NAME}")
        self.resize(720, 560)

        header = QHBoxLayout()
        icon = QLabel()
        pm = QPixmap(str(resource_root() / "resources" / "icons" / "savo-studio-128.png"))
        if not pm.isNull():
            icon.setPixmap(
                pm.scaled(
                    96,
                    96,
                    Qt.AspectRatioMode.KeepAspectRatio,
                    Qt.TransformationMode.SmoothTransformation,
                )
            )
        header.addWidget(icon, 0, Qt.AlignmentFlag.AlignTop)
        self.title = QLabel(
            f"<h2>{APP_NAME}</h2><p>Version {__version__}</p>"
            "<p>Simulated Annealing Vascular Optimisation: globally optimised arterial trees "
            "grown in real organs (Keelan, Chung &amp; Hague).</p>"
        )
        self.title.setObjectName("about-title")
        self.title.setWordWrap(True)
        self.title.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        header.addWidget(self.title, 1)

        self.tabs = QTabWidget()
        spdx, text = project_licence()
        own = f"{APP_NAME} {__version__} is distributed under the licence {spdx}.\n\n" + (
            text or "(The full licence text is not part of this copy.)"
        )
        self.tabs.addTab(_text_view(own, "about-licence"), APP_NAME)
        notices = data_notices()
        if notices:
            for name, notice in notices.items():
                self.tabs.addTab(_text_view(notice, f"about-notice-{name}"), f"Data: {name}")
        else:
            self.tabs.addTab(
                _text_view(
                    "The demo data and their notices are missing from this copy.",
                    "about-notice-missing",
                ),
                "Data",
            )
        self.tabs.addTab(self._components_table(), "Components")

        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.reject)
        buttons.accepted.connect(self.accept)

        layout = QVBoxLayout(self)
        layout.addLayout(header)
        layout.addWidget(self.tabs, 1)
        layout.addWidget(buttons)

    def _components_table(self) -> QTableWidget:
        rows = components()
        table = QTableWidget(len(rows), 3)
        table.setObjectName("about-components")
        table.setHorizontalHeaderLabels(["Component", "Version", "Licence"])
        table.verticalHeader().setVisible(False)
        table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        for i, row in enumerate(rows):
            for j, value in enumerate(row):
                table.setItem(i, j, QTableWidgetItem(value))
        table.resizeColumnsToContents()
        table.horizontalHeader().setStretchLastSection(True)
        return table
