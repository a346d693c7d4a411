"""Parameters in words: every field of Params has a display name, a unit and a display scale
in its metadata (one place), which the form, the command line's help and the docs read; the
form shows values in display units that round-trip to the SI value exactly; what the chosen
settings do not use is greyed with the reason and never blocks Start."""

from __future__ import annotations

import random
import re
from pathlib import Path

import pytest
from PySide6.QtWidgets import QComboBox, QLabel

from savo_gui.core import params as params_mod
from savo_gui.core.params import PRESETS, Params, preset

ROOT = Path(__file__).resolve().parents[2]
#: what a unit in words may not look like: code spellings of units
_CODE_UNITS = re.compile(r"\^|_|\*\*|\bum\b|\bPa s\b|\bm3\b|\bJ/s\b|\bper_")


def _type(qtbot, edit, text):
    edit.selectAll()
    qtbot.keyClicks(edit, text)


def test_every_parameter_has_a_display_name_unit_and_scale_in_its_metadata():
    for name in Params.names():
        md = Params.describe(name)
        label, unit, scale = md.get("label"), md.get("display_unit"), md.get("scale")
        assert isinstance(label, str) and label.strip(), name
        assert "_" not in label and label != name and label.lower() != name.lower(), (name, label)
        assert isinstance(unit, str) and not _CODE_UNITS.search(unit), (name, unit)
        assert not _CODE_UNITS.search(md["unit"]), (name, md["unit"])
        assert isinstance(scale, int | float) and scale > 0, (name, scale)
        assert md.get("level") in ("basic", "advanced"), name
        assert md.get("section"), name
    assert len({Params.describe(n)["label"] for n in Params.names()}) == len(Params.names())
    # the units a reader expects (Unicode, no ASCII stand-ins)
    assert Params.describe("r_ex_m")["display_unit"] == "µm"
    assert Params.describe("mu_pa_s")["display_unit"] == "mPa·s"
    assert Params.describe("m_b_w_per_m3")["display_unit"] == "W/m³"
    assert Params.describe("r_root_m")["display_unit"] == "mm"


@pytest.mark.parametrize("name", [n for n in Params.names() if n not in ("t_schedule",)])
def test_display_values_round_trip_to_the_si_value_exactly(name):
    md = Params.describe(name)
    if md.get("choices"):
        return
    rng = random.Random(name)
    values = {getattr(preset(p), name) for p in PRESETS}
    if md["type"] in (float, "float"):
        lo = md.get("lo") or 1e-9
        hi = md.get("hi") or lo * 1e6 + 1.0
        values |= {rng.uniform(max(lo, 1e-12), hi) for _ in range(200)}
        values |= {float(f"{rng.uniform(1, 9):.3g}e{rng.randint(-8, 8)}") for _ in range(200)}
    else:
        values |= {rng.randint(md.get("lo") or 0, md.get("hi") or 10**12) for _ in range(50)}
    for v in values:
        text = params_mod.display_value(name, v)
        assert "_" not in text and "e+" not in text, text
        back = params_mod.parse_display(name, text)
        assert back == v and type(back) is type(v), (name, v, text, back)


def _row_texts(form, name) -> list[str]:
    return [lab.text() for lab in form.edits[name].parentWidget().findChildren(QLabel)]


def test_the_form_shows_display_names_and_values_in_display_units(window):
    form = window.form
    form.select_preset("paper")
    for name in form.edits:
        md = Params.describe(name)
        label = form.labels[name]
        assert label.text() == md["label"] and label.text() != name, name
        if md["display_unit"]:
            assert md["display_unit"] in _row_texts(form, name), name
    shown = {n: form.edits[n].text() for n in ("r_ex_m", "r_root_m", "mu_pa_s", "m_b_w_per_m3")}
    assert shown == {"r_ex_m": "150", "r_root_m": "1.5", "mu_pa_s": "3.6", "m_b_w_per_m3": "648"}
    assert "µm" in _row_texts(form, "r_ex_m") and "mPa·s" in _row_texts(form, "mu_pa_s")
    assert "W/m³" in _row_texts(form, "m_b_w_per_m3")
    # typing in display units sets the SI value exactly
    form.edits["r_ex_m"].setText("120")
    form.edits["r_ex_m"].textEdited.emit("120")
    assert form.params().r_ex_m == 120e-6
    # and a value out of range is explained in them too
    form.edits["r_ex_m"].setText("-3")
    form.edits["r_ex_m"].textEdited.emit("-3")
    assert form.reasons["r_ex_m"].text() == "must be at least 0 µm, got -3 µm"
    assert "Exclusion radius must be at least 0 µm" in form.summary.text()
    for p in (*PRESETS, "paper"):
        form.select_preset(p)
        assert form.params().to_dict() == preset(p).to_dict(), p
        assert form.preset_box.currentData() == p


def test_basic_and_advanced_groups_and_no_other(window, qtbot):
    form = window.form
    titles = [b.title() for b in form.group_boxes.values()]
    assert "Other" not in titles
    placed = [n for names in form.groups.values() for n in names]
    assert sorted(placed) == sorted(Params.names())  # each parameter exactly once
    levels = {Params.describe(n)["level"] for n in Params.names()}
    assert levels == {"basic", "advanced"}
    assert not form.advanced_box.isVisibleTo(form)  # expert settings folded away
    form.advanced_button.click()
    assert form.advanced_box.isVisibleTo(form)
    for name in Params.names():
        inside = form.advanced_box.isAncestorOf(form.edits[name])
        assert inside == (Params.describe(name)["level"] == "advanced"), name


def test_unused_parameters_are_greyed_with_the_reason_and_never_block_start(demo_window, qtbot):
    w = demo_window
    form = w.form
    form.select_preset("savo-fast")  # the default preset: the measured schedule
    assert form.params().t_schedule == "measured"
    assert w.run_panel.start_button.isEnabled()
    # an invalid value there (as a session or a script could set it) does not block Start
    for name, text in (("t_final", "1e13"), ("t_init", "-5")):
        form.edits[name].setText(text)
        form.edits[name].textEdited.emit(text)
    assert form.valid, form.problems
    assert w.run_panel.start_button.isEnabled() and w.menu_actions["start"].isEnabled()
    assert form.params().t_init == preset("savo-fast").t_init  # the last valid value is run
    for name in ("t_init", "t_final"):  # greyed, saying why
        assert not form.edits[name].isEnabled(), name
        assert form.reasons[name].isVisibleTo(form)
        assert "measured" in form.reasons[name].text(), form.reasons[name].text()

    # under the paper's schedule they are used: typed wrong, Start waits
    form.select_preset("paper")
    box = form.edits["t_schedule"]
    assert isinstance(box, QComboBox) and form.edits["t_final"].isEnabled()
    assert not form.edits["t_init_accept"].isEnabled()  # the measured schedule's own
    _type(qtbot, form.edits["t_final"], "1e13")
    assert not form.valid and not w.run_panel.start_button.isEnabled()
    assert "must not exceed" in form.reasons["t_final"].text()
    box.setCurrentIndex(box.findText("measured"))  # the measured schedule ignores it
    assert form.valid and w.run_panel.start_button.isEnabled()
    assert not form.edits["t_final"].isEnabled()


def test_the_command_line_and_the_docs_read_the_same_names(capsys):
    from savo_gui import cli

    with pytest.raises(SystemExit) as e:
        cli.main(["run", "--help"])
    assert e.value.code == 0
    helptext = capsys.readouterr().out
    assert "--list-params" in helptext
    with pytest.raises(SystemExit) as e:
        cli.main(["run", "--list-params"])
    assert e.value.code == 0
    listing = capsys.readouterr().out
    for name in Params.names():
        md = Params.describe(name)
        line = next(ln for ln in listing.splitlines() if ln.split()[:1] == [name])
        assert md["label"] in line, (name, line)
        if md["unit"]:
            assert md["unit"] in line, (name, line)
    assert "Exclusion radius" in listing and "µm" in listing
    table = params_mod.parameter_table()
    assert table in (ROOT / "docs" / "gui.md").read_text(encoding="utf-8"), (
        "docs/gui.md's parameter table is out of date: paste savo_gui.core.params."
        "parameter_table() into it"
    )
