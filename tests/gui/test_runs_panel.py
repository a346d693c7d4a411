"""Runs are easy to find again: the Runs panel lists every run with its state, size, steps
and best terms (read off the GUI thread), reopens one with everything (angiogram and cost
history too), resumes, compares and deletes runs; a stopped run is offered on relaunch;
File > Recent lists runs; new runs get short folder names, also when started from a
reopened run."""

from __future__ import annotations

import csv
import json
import re
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import tomllib
from gui_helpers import hue_mask, quick
from PySide6.QtCore import QElapsedTimer, QTimer
from PySide6.QtGui import QImage

from savo_gui.gui.menus import _fill_recent
from savo_gui.gui.runs_panel import COLUMNS
from savo_gui.gui.settings import AppSettings
from savo_gui.io import runlist
from savo_gui.io.demo import DEMO_FILES, load_demo
from savo_gui.io.lock import DirectoryLock, LockOwner
from savo_gui.io.rundir import RunDirectory, execute

LONG = 120_000  # ms: generous, the machine is shared
STOP_AT = 30_000  # where the template run was stopped
NAME = re.compile(r"\d{8}-\d{4}-[a-z0-9-]{1,20}-256(-\d+)?")


@pytest.fixture(scope="session")
def stopped_template(tmp_path_factory):
    """A demo run stopped part-way by a real anneal (no GUI), as the application writes it:
    its tissue's name and the demo's angiogram recorded in params.toml's [source]."""
    demo = load_demo()
    out = tmp_path_factory.mktemp("template") / "20261217-0900-demo-256"
    rd = RunDirectory.create(
        out,
        demo.tissue,
        demo.root_mm,
        quick(steps=2_000_000),
        seed=5,
        source={"tissue_name": demo.tissue.name, "angiogram": "demo"},
    )
    result = execute(rd, max_steps=STOP_AT, chunk_steps=10_000)
    assert result["state"] == "stopped" and result["step"] == STOP_AT
    return out


def _copy(template: Path, folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copytree(template, folder / name))


def _set_status(run: Path, **fields) -> None:
    st = json.loads((run / "status.json").read_text())
    st.update(fields)
    (run / "status.json").write_text(json.dumps(st))


def _rows(panel) -> dict[str, dict[str, str]]:
    """The panel's table: run name -> {column: text}."""
    m = panel.model
    names = [name for name, _ in COLUMNS]
    return {
        m.item(r, 0).text(): {names[c]: m.item(r, c).text() for c in range(len(names))}
        for r in range(m.rowCount())
    }


def _scanned(w, qtbot, after: int | None = None) -> None:
    n = w.runs_panel.n_scans if after is None else after
    qtbot.waitUntil(lambda: w.runs_panel.n_scans > n, timeout=LONG)


# --------------------------------------------------------------------------- the offer
def test_a_stopped_run_is_offered_on_relaunch_and_start_resumes_from_its_step(
    make_window, settings, stopped_template, tmp_path, qtbot
):
    runs = tmp_path / "runs"
    older = _copy(stopped_template, runs, "20261217-0900-demo-256")
    newer = _copy(stopped_template, runs, "20261217-0930-demo-256")
    # the newer run is the newest stopped one, but the previous session's last run was the
    # older one: that is offered
    for run, when in ((older, "09:00"), (newer, "09:30")):
        toml = (run / "params.toml").read_text()
        toml = re.sub(r'created_utc = ".*"', f'created_utc = "2026-12-17T{when}:00+00:00"', toml)
        (run / "params.toml").write_text(toml)
    AppSettings(settings).set_last_run(older)

    w = make_window()
    qtbot.waitUntil(lambda: w.resume_offer.isVisible(), timeout=LONG)
    offer = w.resume_offer.label.text()
    assert older.name in offer and f"step {STOP_AT:,}" in offer, offer
    assert "Your last run" in offer
    assert offer in w.notifier.texts("status")  # the status bar says it too
    w.resume_offer.open_button.click()  # accept: the run reopens with everything
    assert not w.resume_offer.isVisible()
    assert w.doc.run_dir == older, w.notifier.texts()
    assert w.doc.angiogram is not None  # the demo's vessel map, as when it was made
    assert w.doc.tissue.name == load_demo().tissue.name
    assert w.plots.steps == [10_000, 20_000, 30_000]  # its cost history, from progress.csv
    assert w.resumable() and w.run_panel.start_button.text() == "Resume run"
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.last_report is not None, timeout=LONG)
    first = w.controller.last_report
    assert STOP_AT < first.step < STOP_AT + 50_000, first.step  # from its step, not from 0
    assert w.plots.steps[:4] == [10_000, 20_000, 30_000, first.step]
    assert w.doc.run_dir == older
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)


def test_the_offer_resumes_at_once_and_a_declined_offer_is_not_made_again(
    make_window, settings, stopped_template, tmp_path, qtbot
):
    run = _copy(stopped_template, tmp_path / "runs", "20261217-0900-demo-256")
    _set_status(run, state="running")  # killed while it ran: no lock, so interrupted
    w = make_window()
    qtbot.waitUntil(lambda: w.resume_offer.isVisible(), timeout=LONG)
    assert "was interrupted at step 30,000" in w.resume_offer.label.text()
    w.resume_offer.resume_button.click()
    qtbot.waitUntil(lambda: w.controller.last_report is not None, timeout=LONG)
    assert w.controller.last_report.step > STOP_AT and w.doc.run_dir == run
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)
    w.close()

    w2 = make_window()  # the same settings: that run (now stopped) is offered again
    qtbot.waitUntil(lambda: w2.resume_offer.isVisible(), timeout=LONG)
    w2.resume_offer.dismiss_button.click()
    assert w2.doc.run_dir is None
    w3 = make_window()
    _scanned(w3, qtbot, after=0)
    qtbot.wait(100)
    assert not w3.resume_offer.isVisible()  # declined: not asked again


# --------------------------------------------------------------------------- the panel
def test_the_runs_panel_lists_every_run_with_state_size_steps_and_best_terms(
    make_window, stopped_template, tmp_path, qtbot, monkeypatch
):
    runs = tmp_path / "runs"
    states = ["stopped", "finished", "failed", "created", "interrupted"] * 10
    made = []
    for i, state in enumerate(states):
        run = _copy(stopped_template, runs, f"run-{i:02d}")
        _set_status(run, state="running" if state == "interrupted" else state)
        made.append(run)
    held = DirectoryLock(made[0], LockOwner.current("a test"))  # this process runs it
    held.acquire()
    _set_status(made[0], state="running")
    states[0] = "running"
    cost = json.loads((stopped_template / "cost.json").read_text())

    # every run's files are read in a worker thread, never the GUI thread: with each
    # summary made slow, the event loop still turns
    readers = set()
    real = runlist.summarise_run

    def slow(path):
        readers.add(threading.get_ident())
        time.sleep(0.01)
        return real(path)

    monkeypatch.setattr(runlist, "summarise_run", slow)
    w = make_window()
    w.runs_dock.show()
    w.runs_dock.raise_()
    # the window's first paint (its 3-D view's first render, a few hundred ms on llvmpipe) is
    # not the reading of the runs: let it happen before the event loop is timed
    qtbot.waitExposed(w)
    qtbot.wait(300)
    before = w.runs_panel.n_scans
    gaps, clock = [], QElapsedTimer()
    clock.start()
    tick = QTimer()
    tick.setInterval(5)
    tick.timeout.connect(lambda: gaps.append(clock.restart()))
    tick.start()
    w.runs_panel.refresh()
    _scanned(w, qtbot, after=before)
    tick.stop()
    held.release()
    assert threading.get_ident() not in readers and readers
    assert max(gaps) < 250, f"the GUI thread stalled {max(gaps)} ms while the runs were read"

    rows = _rows(w.runs_panel)
    assert len(rows) == 50
    words = {
        "running": "Running",
        "stopped": "Stopped",
        "finished": "Finished",
        "failed": "Failed",
        "created": "Not started",
        "interrupted": "Interrupted",
    }
    for i, state in enumerate(states):
        assert rows[f"run-{i:02d}"]["State"] == words[state], i
    r = rows["run-01"]  # finished: cost.json's terms
    assert r["Terminals"] == "256"
    assert r["Steps done"] == f"{STOP_AT:,} / 2,000,000"
    n, total = cost["uncovered_voxels"], cost["n_tissue_voxels"]
    assert r["Unsupplied tissue"] == f"{n:,} voxels ({100 * n / total:.1f} %)"
    assert r["Supply score"] == f"{cost['C_s']:,}"
    assert r["Pumping power"] == f"{cost['C_w'] * 1e3:.3g} mW"
    params = tomllib.loads((stopped_template / "params.toml").read_text())["params"]
    assert r["Blood volume"] == f"{cost['C_v'] / params['m_b_w_per_m3'] * 1e6:.3g} ml"
    # a running (or killed) run: the best terms so far, from the last progress row
    assert rows["run-04"]["Supply score"] != "-" and rows["run-04"]["Unsupplied tissue"] == "-"
    resumable = sum(s in ("stopped", "interrupted") for s in states)
    assert f"50 runs, {resumable} can be resumed" in w.runs_panel.note_label.text()
    # the View menu lists the panel
    assert w.menu_actions["runs"].text() == "Runs"


def test_a_run_opened_from_the_panel_brings_its_angiogram_file_and_history(
    make_window, stopped_template, tmp_path, qtbot
):
    run = _copy(stopped_template, tmp_path / "elsewhere", "a-run")
    angio = load_demo().directory / DEMO_FILES["angiogram"]
    toml = (run / "params.toml").read_text()
    (run / "params.toml").write_text(toml.replace('angiogram = "demo"', f"angiogram = '{angio}'"))
    w = make_window()
    w.settings.add_recent("run", [run])  # recently opened, outside the runs folder
    w.runs_panel.refresh()
    qtbot.waitUntil(lambda: "a-run" in _rows(w.runs_panel), timeout=LONG)
    w.runs_panel.select([run])
    assert w.runs_panel.resume_button.isEnabled()
    w.runs_panel.open_button.click()
    assert w.doc.run_dir == run, w.notifier.texts()
    assert w.doc.angiogram_path == str(angio)
    assert len(w.plots.steps) == 3
    # File > Recent: the run, in words
    _fill_recent(w)
    texts = [a.text() for a in w.recent_menu.actions()]
    assert f"Run a-run (stopped, step {STOP_AT:,} of 2,000,000)" in texts, texts


def test_compare_shows_the_runs_terms_side_by_side_and_their_history_overlaid(
    make_window, stopped_template, tmp_path, qtbot
):
    runs = tmp_path / "runs"
    a = _copy(stopped_template, runs, "run-a")
    b = _copy(stopped_template, runs, "run-b")
    cost = json.loads((b / "cost.json").read_text())
    cost.update(C_s=1234, uncovered_voxels=100, C_w=0.5)
    (b / "cost.json").write_text(json.dumps(cost))
    with open(b / "progress.csv", newline="") as fh:  # another history: a line of its own
        rows = list(csv.DictReader(fh))
    for row in rows:
        row["best_C_s"] = str(int(float(row["best_C_s"]) // 2))
        row["best_C_w"] = str(2 * float(row["best_C_w"]))
    with open(b / "progress.csv", "w", newline="") as fh:
        out = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        out.writeheader()
        out.writerows(rows)
    w = make_window()
    _scanned(w, qtbot, after=0)
    w.runs_panel.select([a, b])
    assert w.runs_panel.compare_button.isEnabled()
    w.runs_panel.compare_button.click()
    dlg = w.runs_panel.compare_dialog
    assert dlg.isVisible()
    col_b = dlg.column("run-b")
    assert col_b["Supply score"] == "1,234" and col_b["Pumping power"] == "500 mW"
    assert col_b["Unsupplied tissue"].startswith("100 voxels")
    assert dlg.column("run-a")["Supply score"] != "1,234"
    assert col_b["Tissue"] == load_demo().tissue.name
    qtbot.waitUntil(lambda: dlg.image is not None, timeout=LONG)
    img = dlg.image.convertToFormat(QImage.Format.Format_RGB888)
    arr = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())
    arr = arr[:, : 3 * img.width()].reshape(img.height(), img.width(), 3)
    for rgb in ((31, 119, 180), (255, 127, 14)):  # matplotlib's C0 and C1: one line a run
        assert hue_mask(arr, rgb, tol_deg=6).sum() > 50, rgb
    dlg.close()


def test_delete_names_the_folder_refuses_a_running_run_and_moves_it_to_the_trash(
    make_window, stopped_template, tmp_path, qtbot, monkeypatch
):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))  # the test's own trash
    runs = tmp_path / "runs"
    keep = _copy(stopped_template, runs, "run-running")
    gone = _copy(stopped_template, runs, "run-old")
    held = DirectoryLock(keep, LockOwner.current("a test"))
    held.acquire()
    _set_status(keep, state="running")
    w = make_window()
    _scanned(w, qtbot, after=0)
    try:
        w.runs_panel.select([keep])
        assert w.runs_panel.delete_selected() == []
        assert "is running" in w.notifier.messages("error")[-1].text and keep.is_dir()
    finally:
        held.release()
    w.runs_panel.select([gone])
    w.notifier.answers = [False]
    assert w.runs_panel.delete_selected() == [] and gone.is_dir()
    assert str(gone) in w.notifier.messages("question")[-1].text  # it names the folder
    w.notifier.answers = [True]
    n = w.runs_panel.n_scans
    assert w.runs_panel.delete_selected() == [gone]
    assert not gone.exists()
    trashed = list((tmp_path / "data").rglob("run-old"))
    assert trashed and (trashed[0] / "params.toml").is_file()  # in the trash, not erased
    assert "moved to the trash" in w.notifier.texts("status")
    _scanned(w, qtbot, after=n)
    assert "run-old" not in _rows(w.runs_panel)


# --------------------------------------------------------------------------- folder names
def test_a_new_run_from_a_reopened_run_gets_a_short_folder_name(make_window, finished_run, qtbot):
    """Before: the reopened run's tissue was named after its tissue.nii.gz path, and the new
    run's folder after that path, flattened into one long name."""
    w = make_window()
    assert w.inputs.open_run_dir(finished_run)
    assert not w.resumable()  # finished: Start makes a new run
    w.form.set_params(quick(steps=20_000))
    w.start_run()
    qtbot.waitUntil(lambda: w.controller.state == "finished", timeout=LONG)
    first = w.doc.run_dir
    assert first.parent == Path(w.run_panel.folder_edit.text())
    assert NAME.fullmatch(first.name) and "demo-run" in first.name, first.name
    assert "tissue" not in first.name and "pytest" not in first.name
    # what the new run was made from is recorded, and reopening it names its tissue so
    src = tomllib.loads((first / "params.toml").read_text())["source"]
    assert src == {"tissue_name": "demo-run"}  # (no angiogram was shown)

    w.inputs.open_demo()
    w.form.set_params(quick(steps=20_000))
    w.start_run()
    qtbot.waitUntil(lambda: w.controller.state == "finished", timeout=LONG)
    demo_run = w.doc.run_dir
    assert NAME.fullmatch(demo_run.name) and "-demo-256" in demo_run.name, demo_run.name
    src = tomllib.loads((demo_run / "params.toml").read_text())["source"]
    assert src == {
        "tissue_name": load_demo().tissue.name,
        "angiogram": "demo",
        "tissue_kind": "demo",
    }
    assert w.inputs.open_run_dir(demo_run)
    w.run_panel.seed_spin.setValue(9)  # another seed: a new run, not a resumed one
    w.start_run()
    qtbot.waitUntil(lambda: w.controller.state == "finished", timeout=LONG)
    again = w.doc.run_dir
    assert again != demo_run and NAME.fullmatch(again.name) and "-demo-256" in again.name
    # File > Recent lists the runs started
    _fill_recent(w)
    texts = [a.text() for a in w.recent_menu.actions()]
    assert any(t.startswith(f"Run {again.name} (finished") for t in texts), texts
