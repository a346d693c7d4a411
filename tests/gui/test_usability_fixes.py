"""What the usability pass found (issue 16's closing note): the state line after a stopped run
whose settings change, the run-time estimate before Start, the form locked while running."""

from __future__ import annotations

from gui_helpers import quick

from savo_gui.gui.run_panel import format_duration

LONG = 120_000


def _stopped_run(w, qtbot):
    w.form.set_params(quick(steps=10**9))
    w.run_panel.start_button.click()
    qtbot.waitUntil(lambda: w.controller.state == "running", timeout=LONG)
    assert not w.form.isEnabled()  # the run's parameters cannot change under it
    qtbot.waitUntil(
        lambda: (w.controller.last_report or 0) and w.controller.last_report.step > 20_000,
        timeout=LONG,
    )
    w.controller.stop()
    qtbot.waitUntil(lambda: w.controller.state == "stopped", timeout=LONG)
    assert w.form.isEnabled()


def test_after_a_stop_the_state_line_says_what_start_now_does(demo_window, qtbot):
    w = demo_window
    _stopped_run(w, qtbot)
    assert w.resumable() and w.run_panel.start_button.text() == "Resume run"
    assert "Resume run continues it" in w.run_panel.state_label.text()
    w.run_panel.seed_spin.setValue(w.doc.seed + 1)  # other settings: Start makes a new run
    assert not w.resumable() and w.run_panel.start_button.text() == "Start"
    line = w.run_panel.state_label.text()
    assert "Start begins a new run" in line and "resumes" not in line


def test_start_estimates_the_run_time_from_the_last_run(demo_window, qtbot):
    w = demo_window
    assert w.settings.last_rate() is None
    assert "About" not in w.run_panel.state_label.text()  # nothing measured yet: no guess
    _stopped_run(w, qtbot)
    rate, n_end = w.settings.last_rate()
    assert rate > 0 and n_end == 256
    w.form.set_params(quick(steps=10**8))
    w._update_start()
    line = w.run_panel.state_label.text()
    assert f"About {format_duration(10**8 / rate)} for 100,000,000 steps" in line, line
    assert "256 terminals" in line
