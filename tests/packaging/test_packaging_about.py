"""Help > About: the application's name and version and the licences of its bundled data."""

from __future__ import annotations

import sys

import pytest
from packaging_helpers import ROOT

from savo_gui import __version__
from savo_gui.gui import about


@pytest.fixture
def dialog(qtbot):
    d = about.AboutDialog()
    qtbot.addWidget(d)
    return d


def _tab_texts(d) -> dict[str, str]:
    from PySide6.QtWidgets import QPlainTextEdit

    out = {}
    for i in range(d.tabs.count()):
        w = d.tabs.widget(i)
        if isinstance(w, QPlainTextEdit):
            out[d.tabs.tabText(i)] = w.toPlainText()
    return out


def test_about_names_the_application_and_its_version(dialog):
    assert dialog.windowTitle() == "About SAVO Studio"
    text = dialog.title.text()
    assert "SAVO Studio" in text and f"Version {__version__}" in text


def test_every_demo_licence_notice_is_shown_in_full_in_a_tab_of_its_own(dialog):
    tabs = _tab_texts(dialog)
    files = sorted((ROOT / "resources" / "demo").glob("LICENSE-*.txt"))
    assert len(files) == 2
    for f in files:
        name = f.stem.removeprefix("LICENSE-")
        assert tabs[f"Data: {name}"] == f.read_text(encoding="utf-8")


def test_the_project_licence_is_named_by_its_spdx_expression(dialog):
    spdx, _ = about.project_licence()
    assert spdx == "BSD-3-Clause"  # pyproject.toml: license
    assert f"distributed under the licence {spdx}" in _tab_texts(dialog)["SAVO Studio"]


def test_components_list_the_libraries_the_bundle_redistributes_with_licences(dialog):
    from PySide6.QtWidgets import QTableWidget

    table = dialog.findChild(QTableWidget, "about-components")
    rows = {table.item(i, 0).text(): table.item(i, 2).text() for i in range(table.rowCount())}
    assert rows["Python"] == "PSF-2.0"
    assert rows["vtk"] == "BSD-3-Clause"
    assert rows["PySide6-Essentials"].startswith("LGPL-3.0")
    versions = {table.item(i, 0).text(): table.item(i, 1).text() for i in range(table.rowCount())}
    import numpy

    assert versions["numpy"] == numpy.__version__


def test_in_a_bundle_the_notices_and_licence_are_read_from_its_data_folder(tmp_path, monkeypatch):
    demo = tmp_path / "resources" / "demo"
    demo.mkdir(parents=True)
    (demo / "demo.json").write_text("{}", encoding="utf-8")
    (demo / "LICENSE-X.txt").write_text("notice of X", encoding="utf-8")
    (tmp_path / "LICENSE").write_text("BSD text", encoding="utf-8")
    monkeypatch.setattr(sys, "frozen", True, raising=False)
    monkeypatch.setattr(sys, "_MEIPASS", str(tmp_path), raising=False)
    assert about.resource_root() == tmp_path
    assert about.data_notices() == {"X": "notice of X"}
    assert about.project_licence()[1] == "BSD text"


def test_a_copy_without_demo_data_says_so_instead_of_failing(qtbot, monkeypatch):
    monkeypatch.setattr(about, "data_notices", lambda directory=None: {})
    d = about.AboutDialog()
    qtbot.addWidget(d)
    assert "missing" in _tab_texts(d)["Data"]
