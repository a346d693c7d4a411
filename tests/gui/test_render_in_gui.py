"""Export > Render with POV-Ray: the scene is written and rendered by POV-Ray in the
background (the window stays live), the picture is shown with its path, a render can be
cancelled (POV-Ray is stopped, no picture is left), and without POV-Ray the message says which
package to install."""

from __future__ import annotations

import os
import shutil

import psutil
import pytest
from gui_helpers import hue_mask

from savo_gui.gui.povray_render import VIEW_WORDS
from savo_gui.gui.view3d import read_png
from savo_gui.io.povray import TERRITORY_COLOURS, VIEWS

pytestmark = pytest.mark.skipif(shutil.which("povray") is None, reason="POV-Ray not installed")
LONG = 120_000


@pytest.fixture
def run_window(window, finished_run):
    assert window.inputs.open_run_dir(finished_run), window.notifier.texts()
    yield window
    if window.exports.render_dialog is not None:
        window.exports.render_dialog.close()


def _povray_children() -> list[psutil.Process]:
    return [p for p in psutil.Process(os.getpid()).children(recursive=True) if p.name() == "povray"]


def test_every_povray_view_has_words():
    assert set(VIEW_WORDS) == set(VIEWS)


def test_render_with_povray_shows_the_rendered_picture(run_window, finished_run, tmp_path, qtbot):
    w = run_window
    w.menu_actions["export_render"].trigger()
    d = w.exports.render_dialog
    assert d is not None and d.isVisible()
    assert d.path_edit.text() == str(finished_run / "demo-run.png")  # in the run's folder
    d.path_edit.setText(str(tmp_path / "picture"))  # typed without the suffix
    d.width_spin.setValue(160)
    d.height_spin.setValue(120)
    d.render_button.click()
    assert d.busy and not d.render_button.isEnabled() and d.cancel_button.isEnabled()
    qtbot.waitUntil(lambda: not d.busy, timeout=LONG)
    assert d.outcome is not None and d.outcome.error is None, d.state_label.text()
    png = tmp_path / "picture.png"
    assert d.outcome.picture == png
    assert (tmp_path / "picture.pov").is_file() and (tmp_path / "picture.ini").is_file()
    img = read_png(png)
    assert img.shape == (120, 160, 3)
    # the vessels in the largest territory's colour, on the white background
    assert hue_mask(img, TERRITORY_COLOURS[0] * 255).sum() > 20
    assert (img.reshape(-1, 3) == 255).all(axis=1).mean() > 0.5
    shown = d.preview.pixmap()
    assert not shown.isNull() and (shown.width(), shown.height()) == (160, 120)
    assert str(png) in d.path_label.text()
    assert "Rendered 160 x 120 pixels" in d.state_label.text()
    assert str(png) in w.notifier.messages("status")[-1].text
    assert not _povray_children()


def test_a_render_can_be_cancelled_and_povray_is_stopped(run_window, tmp_path, qtbot):
    w = run_window
    w.menu_actions["export_render"].trigger()
    d = w.exports.render_dialog
    d.path_edit.setText(str(tmp_path / "big.png"))
    d.width_spin.setValue(6000)  # minutes of work for POV-Ray
    d.height_spin.setValue(4500)
    d.render_button.click()
    qtbot.waitUntil(lambda: bool(_povray_children()), timeout=LONG)
    qtbot.waitUntil(lambda: "Rendering 6000 x 4500 pixels" in d.state_label.text(), timeout=5000)
    d.cancel_button.click()
    qtbot.waitUntil(lambda: not d.busy, timeout=30_000)
    assert d.outcome.cancelled and d.outcome.picture is None
    assert not _povray_children()
    assert not (tmp_path / "big.png").exists()
    assert "cancelled" in d.state_label.text() and d.render_button.isEnabled()
    assert not w.notifier.messages("error")


def test_without_povray_the_message_names_the_package_to_install(run_window, tmp_path, monkeypatch):
    w = run_window
    monkeypatch.setenv("PATH", str(tmp_path))  # no povray on it
    w.menu_actions["export_render"].trigger()
    err = w.notifier.messages("error")[-1]
    assert err.title == "Export > Render with POV-Ray"
    assert "POV-Ray is not installed" in err.text and "apt-get install povray" in err.text
    assert w.exports.render_dialog is None
