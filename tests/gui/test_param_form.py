"""The parameter form: one row per engine parameter from Params' metadata, units, tooltips,
invalid values marked with the reason and Start disabled until fixed, presets."""

from __future__ import annotations

from PySide6.QtCore import Qt

from savo_gui.core.params import PRESETS, Params, preset


def _type(qtbot, edit, text):
    edit.selectAll()
    qtbot.keyClicks(edit, text)


def test_every_parameter_has_a_row_with_unit_and_the_papers_meaning(window):
    form = window.form
    assert set(form.edits) == set(Params.names())
    for name, edit in form.edits.items():
        md = Params.describe(name)
        assert md["doc"] in edit.toolTip()
        if md["unit"]:
            assert f"{md['unit']}" in edit.toolTip()
        if md["display_unit"]:  # the row shows the unit the value is in (mm, not m)
            units = [c.text() for c in edit.parentWidget().findChildren(type(form.summary))]
            assert md["display_unit"] in units, name
    assert "paper: 3.2" in form.edits["gamma"].toolTip()
    assert form.edits["r_root_m"].text() == "1.5"  # mm (tests/gui/test_param_names.py)


def test_an_invalid_value_is_marked_with_its_reason_and_start_waits(demo_window, qtbot):
    w = demo_window
    form = w.form
    assert w.run_panel.start_button.isEnabled()
    _type(qtbot, form.edits["gamma"], "0.5")
    assert not form.valid
    assert form.reasons["gamma"].isVisibleTo(form)
    assert "at least 1" in form.reasons["gamma"].text()
    assert "ffd6d6" in form.edits["gamma"].styleSheet()
    assert not w.run_panel.start_button.isEnabled()
    assert not w.menu_actions["start"].isEnabled()
    assert "fix the marked parameters" in w.run_panel.why_label.text()
    _type(qtbot, form.edits["n_end"], "ten")
    assert "must be a number" in form.reasons["n_end"].text()
    _type(qtbot, form.edits["gamma"], "3.2")
    _type(qtbot, form.edits["n_end"], "256")
    assert form.valid and w.run_panel.start_button.isEnabled()
    assert not form.reasons["gamma"].isVisibleTo(form)
    assert w.doc.params.gamma == 3.2


def test_cross_field_problems_are_reported_on_the_field(window, qtbot):
    form = window.form
    form.select_preset("paper")  # the schedule that uses t_init and t_final
    _type(qtbot, form.edits["t_final"], "1e13")
    assert "must not exceed initial temperature" in form.reasons["t_final"].text()
    _type(qtbot, form.edits["t_final"], "1e-10")
    assert form.valid


def test_presets_fill_the_form_and_editing_makes_it_custom(window, qtbot):
    form = window.form
    assert set(form.preset_box.itemData(i) for i in range(form.preset_box.count())) >= set(PRESETS)
    idx = form.preset_box.findData("quick-preview")
    form.preset_box.setCurrentIndex(idx)
    form.preset_box.activated.emit(idx)
    assert form.params().to_dict() == preset("quick-preview").to_dict()
    assert window.doc.params.n_end == preset("quick-preview").n_end
    _type(qtbot, form.edits["n_end"], "300")
    qtbot.keyClick(form.edits["n_end"], Qt.Key.Key_Tab)
    assert form.preset_box.currentText() == "(custom)"
    form.select_preset("paper")
    assert form.preset_box.currentData() == "paper"
    assert form.params().to_dict() == Params().to_dict()


def test_a_new_window_starts_from_the_benchmarks_winner_and_offers_the_papers_method(window):
    form = window.form
    assert form.preset_box.currentData() == "savo-fast"
    assert form.preset_box.currentText() == "SAVO fast (default)"
    assert window.doc.params == preset("savo-fast")
    labels = {form.preset_box.itemData(i): form.preset_box.itemText(i) for i in range(3)}
    assert labels["paper"] == "Paper" and labels["quick-preview"] == "Quick preview"
    form.select_preset("paper")
    assert window.doc.params == Params()  # the paper's method exactly
