"""How long does the GUI's event loop stall while the anneal runs? (target: under 50 ms)

Opens the main window on the demo, starts an anneal of ``--n-end`` terminals (4096, the
paper's) and measures, for ``--seconds`` of running, the gaps between ticks of a 5 ms QTimer:
a gap longer than the interval is time the event loop could not answer the user. The 3-D
view, the live plots and the progress bar update as they do for a user. Prints the longest
stall, percentiles, how many stalls exceeded 50 ms and what the anneal did meanwhile.

Run under a display (Xvfb is fine)::

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" \\
        .venv/bin/python bench/gui_stall.py --seconds 30
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-end", type=int, default=4096)
    ap.add_argument("--seconds", type=float, default=30.0, help="time to measure while running")
    ap.add_argument("--interval-ms", type=float, default=5.0)
    ap.add_argument("--profile", action="store_true", help="also time the GUI-thread slots")
    ap.add_argument("--no-3d", action="store_true", help="diagnosis: no live 3-D meshes")
    args = ap.parse_args(argv)
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from PySide6.QtCore import QElapsedTimer, QSettings, Qt, QTimer
    from PySide6.QtWidgets import QApplication

    QApplication.instance() or QApplication(sys.argv[:1])
    tmp = tempfile.mkdtemp(prefix="savo-gui-stall-")
    settings = QSettings(os.path.join(tmp, "settings.ini"), QSettings.Format.IniFormat)
    from savo_gui.core.params import preset
    from savo_gui.gui.main_window import MainWindow

    slot_times = _instrument() if args.profile else {}

    win = MainWindow(settings=settings, interactive=False)
    win.resize(1500, 950)
    win.show()
    if not win.inputs.open_demo():
        print(win.notifier.texts())
        return 1
    win.form.set_params(preset("paper").replace(n_end=args.n_end, steps=10**10))
    if args.no_3d:
        win.recipe = None
    win.run_panel.folder_edit.setText(os.path.join(tmp, "runs"))

    clock = QElapsedTimer()
    clock.start()
    ticks: list[float] = []
    timer = QTimer()
    timer.setTimerType(Qt.TimerType.PreciseTimer)
    timer.setInterval(int(args.interval_ms))
    timer.timeout.connect(lambda: ticks.append(clock.nsecsElapsed() * 1e-9))
    timer.start()

    from PySide6.QtCore import QEventLoop

    def spin(cond, limit):
        """Run the real event loop (not processEvents) until cond() or limit seconds."""
        loop = QEventLoop()
        t0 = time.perf_counter()
        poll = QTimer()
        poll.setInterval(20)
        poll.timeout.connect(
            lambda: loop.quit() if cond() or time.perf_counter() - t0 >= limit else None
        )
        poll.start()
        loop.exec()
        poll.stop()

    spin(lambda: False, 1.0)  # settle
    t_start = clock.nsecsElapsed() * 1e-9
    win.start_run()
    spin(lambda: win.controller.state == "running", 600)
    t_run = clock.nsecsElapsed() * 1e-9
    cpu0, proc0 = time.thread_time(), os.times()
    r0 = win.controller.last_report
    u0 = win.view3d.n_updates
    spin(lambda: False, args.seconds)
    t_end = clock.nsecsElapsed() * 1e-9
    cpu1, proc1 = time.thread_time(), os.times()
    r1 = win.controller.last_report
    u1 = win.view3d.n_updates
    win.controller.stop()
    spin(lambda: win.controller.worker is None, 600)
    timer.stop()

    t = np.asarray(ticks)

    def stalls(a, b):
        sel = t[(t >= a) & (t <= b)]
        gaps = np.diff(sel) * 1e3 - args.interval_ms
        return np.maximum(gaps, 0.0)

    run = stalls(t_run, t_end)
    start = stalls(t_start, t_run)
    steps = r1.step - r0.step
    secs = t_end - t_run
    print(f"SAVO GUI event-loop stall benchmark: demo hemisphere, N_end = {args.n_end}")
    print(
        f"  building the initial tree (worker): {t_run - t_start:.1f} s, longest stall "
        f"{start.max() if start.size else 0:.1f} ms"
    )
    print(
        f"  running {secs:.1f} s: {steps:,} steps ({steps / secs:,.0f} steps/s with the GUI "
        f"live), {u1 - u0} 3-D updates ({(u1 - u0) / secs:.1f}/s), "
        f"{len(win.plots.steps)} plot points"
    )
    print(
        f"  stall (timer gap beyond {args.interval_ms:g} ms): longest {run.max():.1f} ms, "
        f"p99 {np.percentile(run, 99):.1f} ms, p90 {np.percentile(run, 90):.1f} ms, "
        f"median {np.median(run):.1f} ms"
    )
    print(
        f"  stalls over 50 ms: {int((run > 50).sum())} of {run.size} ticks; target: longest "
        f"under 50 ms -> {'met' if run.max() < 50 else 'NOT met'}"
    )
    proc_cpu = (proc1.user + proc1.system) - (proc0.user + proc0.system)
    print(
        f"  CPU time while running: GUI thread {cpu1 - cpu0:.1f} s, whole process "
        f"{proc_cpu:.1f} s, of {secs:.1f} s wall"
    )
    print(f"  machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    for name, v in sorted(slot_times.items(), key=lambda kv: -max(kv[1], default=0)):
        v = np.asarray(v) * 1e3
        print(f"  slot {name}: n={v.size} median {np.median(v):.1f} ms, max {v.max():.1f} ms")
    win.close()
    return 0


def _instrument() -> dict:
    """Wrap the GUI-thread slots that do work with timers (diagnostics only)."""
    import functools

    from savo_gui.gui import main_window, plots, run_panel, view3d

    times: dict[str, list[float]] = {}
    targets = [
        (main_window.MainWindow, "_on_update"),
        (view3d.TreeView3D, "_render_now"),
        (view3d.TreeView3D, "set_tree_mesh"),
        (plots.LivePlots, "_tick"),
        (plots.LivePlots, "append"),
        (run_panel.RunPanel, "show_report"),
    ]
    for cls, name in targets:
        fn = getattr(cls, name)

        def timed(*a, _fn=fn, _key=f"{cls.__name__}.{name}", **k):
            t0 = time.perf_counter()
            try:
                return _fn(*a, **k)
            finally:
                times.setdefault(_key, []).append(time.perf_counter() - t0)

        setattr(cls, name, functools.wraps(fn)(timed))
    return times


if __name__ == "__main__":
    sys.exit(main())
